// The range of one job parameter, stated once in core: core checks its own
// parameters against it, and the job spec's validation (server/spec/
// job_spec.cc) maps it onto the spec's fields, so both refuse the same values
// with the same interval. `name` is the parameter's name in its spec message
// (the spec field is "<message>.<name>", e.g. "ga.population"). Header-only,
// constexpr values; thread-safe.
#ifndef GAGA_CORE_PARAM_RANGE_H_
#define GAGA_CORE_PARAM_RANGE_H_

#include <cstdint>
#include <string>

#include "absl/strings/str_cat.h"

namespace gaga {

struct ParamRange {
  const char* name;
  double lo, hi;
  bool lo_closed, hi_closed;
  const char* why = "";  // appended to core's message
  bool integer = false;  // an integer parameter: the interval prints its bounds as integers

  bool Contains(double v) const {  // false for NaN
    return (lo_closed ? v >= lo : v > lo) && (hi_closed ? v <= hi : v < hi);
  }
  bool AboveLow(double v) const { return lo_closed ? v >= lo : v > lo; }  // the lower end alone
  // "(0.5, 1)", "[2, 1000000]", ...
  std::string Interval() const {
    return integer ? absl::StrCat(lo_closed ? "[" : "(", static_cast<int64_t>(lo), ", ", static_cast<int64_t>(hi),
                                  hi_closed ? "]" : ")")
                   : absl::StrCat(lo_closed ? "[" : "(", lo, ", ", hi, hi_closed ? "]" : ")");
  }
  // Core's message for a value outside: "<prefix><name>: must be in <interval><why>".
  std::string OutOfRange(const std::string& prefix) const {
    return absl::StrCat(prefix, name, ": must be in ", Interval(), why);
  }
};

}  // namespace gaga

#endif  // GAGA_CORE_PARAM_RANGE_H_
