// Test helper: how often a piece of text occurs in another (an SVG's elements
// of one class, a CSV's rows). Header-only, pure.
#ifndef GAGA_TESTS_CORE_TEXT_COUNT_H_
#define GAGA_TESTS_CORE_TEXT_COUNT_H_

#include <string>

namespace gaga {

// Occurrences of `what` in `text`, overlapping ones included; `what` non-empty.
inline int CountOccurrences(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

}  // namespace gaga

#endif  // GAGA_TESTS_CORE_TEXT_COUNT_H_
