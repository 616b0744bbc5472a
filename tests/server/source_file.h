// Test helpers for files of the source tree: a file's text by its path from
// the top (e.g. "models/dog.textproto"), an edit of it, and the built-in
// Tyrannosaurus model file under another name (a valid model to upload).
// Requires GAGA_SOURCE_DIR, the top of the source tree, which the test target
// defines. Header-only; thread-safe.
#ifndef GAGA_TESTS_SERVER_SOURCE_FILE_H_
#define GAGA_TESTS_SERVER_SOURCE_FILE_H_

#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

namespace gaga::testing {

// Empty when the file cannot be read.
inline std::string ReadSource(const std::string& rel) {
  std::ifstream in(std::string(GAGA_SOURCE_DIR) + "/" + rel);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// `text` with its first `from` replaced by `to`; a test failure (and `text`
// unchanged) when `from` is not in it.
inline std::string ReplaceFirst(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// models/tyrannosaurus.textproto with `name: "NAME"`.
inline std::string RenamedTyrannosaurus(const std::string& name) {
  return ReplaceFirst(ReadSource("models/tyrannosaurus.textproto"), "name: \"tyrannosaurus\"",
                      "name: \"" + name + "\"");
}

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_SOURCE_FILE_H_
