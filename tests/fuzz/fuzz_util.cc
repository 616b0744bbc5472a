#include "tests/fuzz/fuzz_util.h"

#include <stdlib.h>
#include <unistd.h>

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <set>
#include <vector>

namespace gaga::fuzz {

bool CheckEnabled(std::string_view name) {
  const char* skip = std::getenv("GAGA_FUZZ_SKIP_CHECKS");
  if (!skip) return true;
  std::string_view list(skip);
  while (!list.empty()) {
    const size_t comma = list.find(',');
    if (list.substr(0, comma) == name) return false;
    if (comma == std::string_view::npos) break;
    list.remove_prefix(comma + 1);
  }
  return true;
}

void Check(bool ok, std::string_view name, std::string_view why) {
  if (ok || !CheckEnabled(name)) return;
  std::fprintf(stderr, "gaga-fuzz: check '%.*s' failed: %.*s\n", static_cast<int>(name.size()), name.data(),
               static_cast<int>(why.size()), why.data());
  std::abort();
}

namespace {

// Length of the UTF-8 sequence at s[i], or 0 when it is not valid there.
size_t Utf8SequenceLength(std::string_view s, size_t i) {
  const auto b = [&](size_t k) { return static_cast<unsigned char>(s[i + k]); };
  const unsigned char c = b(0);
  if (c < 0x80) return 1;
  size_t n = 0;
  uint32_t cp = 0;
  if ((c & 0xE0) == 0xC0) {
    n = 2;
    cp = c & 0x1F;
  } else if ((c & 0xF0) == 0xE0) {
    n = 3;
    cp = c & 0x0F;
  } else if ((c & 0xF8) == 0xF0) {
    n = 4;
    cp = c & 0x07;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  for (size_t k = 1; k < n; ++k) {
    if ((b(k) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (b(k) & 0x3F);
  }
  static constexpr uint32_t kMin[] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return n;
}

class StrictJson {
 public:
  StrictJson(std::string_view text, int max_depth) : s_(text), max_depth_(max_depth) {}

  JsonVerdict Run(std::string* why) {
    Space();
    bool ok = Value(0);
    if (ok) {
      Space();
      if (i_ != s_.size()) ok = Fail("text after the value");
    }
    if (too_deep_) return JsonVerdict::kUnknown;
    if (!ok && why) *why = why_ + " at byte " + std::to_string(i_);
    return ok ? JsonVerdict::kValid : JsonVerdict::kInvalid;
  }

 private:
  bool Fail(const char* why) {
    if (why_.empty()) why_ = why;
    return false;
  }
  bool At(char c) const { return i_ < s_.size() && s_[i_] == c; }
  void Space() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r')) ++i_;
  }
  bool Literal(std::string_view word) {
    if (s_.substr(i_, word.size()) != word) return Fail("bad literal");
    i_ += word.size();
    return true;
  }
  bool Digits() {
    const size_t start = i_;
    while (i_ < s_.size() && s_[i_] >= '0' && s_[i_] <= '9') ++i_;
    return i_ > start || Fail("digit expected");
  }
  bool Number() {
    if (At('-')) ++i_;
    if (At('0')) {
      ++i_;
    } else if (!Digits()) {
      return false;
    }
    if (At('.')) {
      ++i_;
      if (!Digits()) return false;
    }
    if (At('e') || At('E')) {
      ++i_;
      if (At('+') || At('-')) ++i_;
      if (!Digits()) return false;
    }
    return true;
  }
  bool String(std::string* out) {
    ++i_;  // the opening quote
    while (i_ < s_.size() && s_[i_] != '"') {
      const unsigned char c = static_cast<unsigned char>(s_[i_]);
      if (c < 0x20) return Fail("control character in a string");
      if (c == '\\') {
        if (++i_ >= s_.size()) return Fail("unterminated escape");
        const char e = s_[i_];
        if (e == 'u') {
          for (int k = 1; k <= 4; ++k) {
            if (i_ + k >= s_.size() || !std::isxdigit(static_cast<unsigned char>(s_[i_ + k]))) {
              return Fail("bad \\u escape");
            }
          }
          if (out) out->append(s_.substr(i_ - 1, 6));
          i_ += 5;
          continue;
        }
        if (std::string_view("\"\\/bfnrt").find(e) == std::string_view::npos) return Fail("bad escape");
        if (out) out->append(s_.substr(i_ - 1, 2));
        ++i_;
        continue;
      }
      const size_t n = Utf8SequenceLength(s_, i_);
      if (n == 0) return Fail("invalid UTF-8 in a string");
      if (out) out->append(s_.substr(i_, n));
      i_ += n;
    }
    if (!At('"')) return Fail("unterminated string");
    ++i_;
    return true;
  }
  bool Value(int depth) {
    if (depth > max_depth_) {
      too_deep_ = true;
      return false;
    }
    if (i_ >= s_.size()) return Fail("value expected");
    switch (s_[i_]) {
      case '{': return Object(depth);
      case '[': return Array(depth);
      case '"': return String(nullptr);
      case 't': return Literal("true");
      case 'f': return Literal("false");
      case 'n': return Literal("null");
      default:
        if (s_[i_] == '-' || (s_[i_] >= '0' && s_[i_] <= '9')) return Number();
        return Fail("value expected");
    }
  }
  bool Array(int depth) {
    ++i_;
    Space();
    if (At(']')) {
      ++i_;
      return true;
    }
    while (true) {
      Space();
      if (!Value(depth + 1)) return false;
      Space();
      if (At(']')) {
        ++i_;
        return true;
      }
      if (!At(',')) return Fail("',' or ']' expected");
      ++i_;
    }
  }
  bool Object(int depth) {
    ++i_;
    Space();
    if (At('}')) {
      ++i_;
      return true;
    }
    std::set<std::string> keys;
    while (true) {
      Space();
      if (!At('"')) return Fail("a quoted key expected");
      std::string key;  // as written: escapes kept (two spellings of one key are not told apart)
      if (!String(&key)) return false;
      if (!keys.insert(key).second) return Fail("duplicate key");
      Space();
      if (!At(':')) return Fail("':' expected");
      ++i_;
      Space();
      if (!Value(depth + 1)) return false;
      Space();
      if (At('}')) {
        ++i_;
        return true;
      }
      if (!At(',')) return Fail("',' or '}' expected");
      ++i_;
    }
  }

  std::string_view s_;
  int max_depth_;
  size_t i_ = 0;
  bool too_deep_ = false;
  std::string why_;
};

std::vector<std::filesystem::path>& TempDirs() {
  static auto* dirs = new std::vector<std::filesystem::path>();
  return *dirs;
}

void RemoveTempDirs() {
  std::error_code ec;
  for (const auto& d : TempDirs()) std::filesystem::remove_all(d, ec);
}

}  // namespace

JsonVerdict CheckStrictJson(std::string_view text, std::string* why, int max_depth) {
  return StrictJson(text, max_depth).Run(why);
}

bool IsValidUtf8(std::string_view text) {
  for (size_t i = 0; i < text.size();) {
    const size_t n = Utf8SequenceLength(text, i);
    if (n == 0) return false;
    i += n;
  }
  return true;
}

std::filesystem::path MakeTempDir(const std::string& stem) {
  std::string tmpl = (std::filesystem::temp_directory_path() / (stem + "-XXXXXX")).string();
  if (::mkdtemp(tmpl.data()) == nullptr) {
    std::perror("gaga-fuzz: mkdtemp");
    std::abort();
  }
  static std::once_flag once;
  std::call_once(once, [] { std::atexit(RemoveTempDirs); });
  TempDirs().push_back(tmpl);
  return tmpl;
}

}  // namespace gaga::fuzz
