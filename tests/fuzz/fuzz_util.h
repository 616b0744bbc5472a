// Shared pieces of the fuzz targets (tests/fuzz/fuzz_*.cc): the property
// checks a target asserts on top of "does not crash", a strict JSON checker
// for them, and a temporary directory.
//
// A failed check prints "gaga-fuzz: check '<name>' failed: <why>" and aborts,
// so libFuzzer records the input as a crasher and a replay test fails.
// GAGA_FUZZ_SKIP_CHECKS (comma-separated check names) turns named checks
// off, for local runs while a known fault is being fixed; nothing else does.
//
// Thread safety: single-threaded use (libFuzzer calls a target from one thread).
#ifndef GAGA_TESTS_FUZZ_FUZZ_UTIL_H_
#define GAGA_TESTS_FUZZ_FUZZ_UTIL_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace gaga::fuzz {

// The cache key fuzz_spool_blob stores its input under (the seeds use it too).
inline constexpr char kBlobKey[] = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

// The bearer token of fuzz_http's server (its seeds send it).
inline constexpr char kHttpToken[] = "fuzz-token";

// Whether check `name` runs (not listed in GAGA_FUZZ_SKIP_CHECKS).
bool CheckEnabled(std::string_view name);

// Aborts with the check's name and `why` unless `ok` or the check is skipped.
void Check(bool ok, std::string_view name, std::string_view why);

// RFC 8259 JSON: one value, optional whitespace around it, UTF-8 throughout
// (no overlongs, surrogates or code points above U+10FFFF), no duplicate key
// in one object. kUnknown when nesting exceeds `max_depth` (not judged).
enum class JsonVerdict { kValid, kInvalid, kUnknown };
JsonVerdict CheckStrictJson(std::string_view text, std::string* why, int max_depth = 512);

// Whether `text` is valid UTF-8 (the same rules).
bool IsValidUtf8(std::string_view text);

// A fresh directory under the system temp directory, removed at exit.
std::filesystem::path MakeTempDir(const std::string& stem);

}  // namespace gaga::fuzz

#endif  // GAGA_TESTS_FUZZ_FUZZ_UTIL_H_
