// A small Tyrannosaurus job spec (8 deg, population 200 x 300 iterations) for
// the job-manager tests: `seed` is its ga.seed, which the tests' executors
// also read to decide what the job does.
#ifndef GAGA_TESTS_SERVER_SMALL_JOB_H_
#define GAGA_TESTS_SERVER_SMALL_JOB_H_

#include <gtest/gtest.h>
#include <google/protobuf/util/json_util.h>

#include "absl/strings/str_cat.h"
#include "gaga/v1/job.pb.h"

namespace gaga {

inline v1::JobSpec SmallJobSpec(int seed) {
  v1::JobSpec spec;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(
                  absl::StrCat(R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                   "ga": {"population": 200, "iterations": 300, "seed": )",
                               seed, "}}"),
                  &spec)
                  .ok());
  return spec;
}

}  // namespace gaga

#endif  // GAGA_TESTS_SERVER_SMALL_JOB_H_
