// Test helper: the field paths an INVALID_ARGUMENT status names in its field
// violations (ViolationsFromStatus, server/spec/job_spec.h), in their order;
// empty for a status without violations. Header-only, pure.
#ifndef GAGA_TESTS_SERVER_VIOLATED_FIELDS_H_
#define GAGA_TESTS_SERVER_VIOLATED_FIELDS_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "server/spec/job_spec.h"

namespace gaga::testing {

inline std::vector<std::string> ViolatedFields(const absl::Status& s) {
  std::vector<std::string> out;
  for (const auto& v : ViolationsFromStatus(s)) out.push_back(v.field());
  return out;
}

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_VIOLATED_FIELDS_H_
