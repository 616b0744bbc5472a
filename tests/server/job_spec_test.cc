// Job spec parsing and validation: every bad field is named with a reason.
#include "server/job_spec.h"

#include <gtest/gtest.h>

namespace gaga {
namespace {

std::vector<std::string> Fields(const absl::Status& s) {
  std::vector<std::string> out;
  for (const auto& v : ViolationsFromStatus(s)) out.push_back(v.field());
  return out;
}

TEST(JobSpec, DefaultsApplyToOmittedFields) {
  auto spec = ParseJobSpecJson(R"({"model": "dog"})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto job = ResolveJobSpec(*spec, false);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->limb, LimbKind::kHind);
  EXPECT_EQ(job->sampling.angular_resolution_deg, 5.0);
  EXPECT_EQ(job->sampling.translational_resolution_cm, 5.0);
  EXPECT_EQ(job->sampling.rule, SamplingRule::kSpec);
}

TEST(JobSpec, MalformedJsonIsInvalidArgument) {
  auto spec = ParseJobSpecJson(R"({"model": "dog",)");
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Fields(spec.status()).size(), 1u);
}

TEST(JobSpec, UnknownFieldIsNamed) {
  auto spec = ParseJobSpecJson(R"({"model": "dog", "explroe": {}})");
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Fields(spec.status()), std::vector<std::string>{"explroe"});
}

TEST(JobSpec, WrongTypeIsInvalidArgument) {
  auto spec = ParseJobSpecJson(R"({"model": "dog", "explore": {"angular_resolution_deg": "fine"}})");
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  std::printf("  %s\n", std::string(spec.status().message()).c_str());
}

TEST(JobSpec, OutOfRangeAndBadEnumsAreAllReported) {
  auto spec = ParseJobSpecJson(
      R"({"model": "dog", "limb": "middle", "explore": {"angular_resolution_deg": -1, "sampling_rule": "fast"}})");
  ASSERT_TRUE(spec.ok());
  const absl::Status s = ResolveJobSpec(*spec, false).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Fields(s), (std::vector<std::string>{"limb", "explore.angular_resolution_deg", "explore.sampling_rule"}));
}

TEST(JobSpec, UnknownModelIsNotFoundAndBipedHasNoFore) {
  auto spec = ParseJobSpecJson(R"({"model": "stegosaurus"})");
  EXPECT_EQ(ResolveJobSpec(*spec, false).status().code(), absl::StatusCode::kNotFound);
  auto fore = ParseJobSpecJson(R"({"model": "tyrannosaurus", "limb": "fore"})");
  const absl::Status s = ResolveJobSpec(*fore, false).status();
  EXPECT_EQ(Fields(s), std::vector<std::string>{"limb"});
}

TEST(JobSpec, ModelPathsOnlyWhenAllowed) {
  auto spec = ParseJobSpecJson(R"({"model": "/etc/passwd"})");
  EXPECT_EQ(Fields(ResolveJobSpec(*spec, false).status()), std::vector<std::string>{"model"});
  auto ok = ParseJobSpecJson(std::string(R"({"model": ")") + GAGA_SOURCE_DIR + R"(/models/dog.textproto"})");
  EXPECT_TRUE(ResolveJobSpec(*ok, true).ok());
}

}  // namespace
}  // namespace gaga
