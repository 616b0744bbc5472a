// Job spec parsing and validation: every bad field is named with a reason.
#include "server/spec/job_spec.h"

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "tests/server/violated_fields.h"

namespace gaga {
namespace {

using testing::ViolatedFields;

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

TEST(JobSpec, OptimizerPatienceAndReportOptimum) {
  auto job = ResolveJobSpec(*ParseJobSpecJson(R"({"model": "dog"})"), false);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->biped.find_path.optimizer, Optimizer::kGa);
  EXPECT_TRUE(job->biped.find_path.report_optimum);
  EXPECT_EQ(job->biped.find_path.ga.stop_after_stale_iterations, 0);
  job = ResolveJobSpec(*ParseJobSpecJson(R"({"model": "dog", "ga": {"optimizer": "exact",
      "stop_after_stale_iterations": 200, "report_optimum": false}})"), false);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->biped.find_path.optimizer, Optimizer::kExact);
  EXPECT_FALSE(job->biped.find_path.report_optimum);
  EXPECT_EQ(job->biped.find_path.ga.stop_after_stale_iterations, 200);
  // Errors name the field: an unknown optimizer, a huge patience.
  const absl::Status bad = ResolveJobSpec(*ParseJobSpecJson(R"({"model": "dog", "ga": {"optimizer": "annealing",
      "stop_after_stale_iterations": 20000000}})"), false).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ViolatedFields(bad), (std::vector<std::string>{"ga.optimizer", "ga.stop_after_stale_iterations"}));
  // "exact" for a quadruped too (core/exact_quad.h).
  absl::StatusOr<ResolvedJob> quad =
      ResolveJobSpec(*ParseJobSpecJson(R"({"model": "dog", "quad": {}, "ga": {"optimizer": "exact"}})"), false);
  ASSERT_TRUE(quad.ok()) << quad.status();
  EXPECT_EQ(quad->quad.find_path.optimizer, Optimizer::kExact);
}

TEST(JobSpec, MalformedJsonIsInvalidArgument) {
  auto spec = ParseJobSpecJson(R"({"model": "dog",)");
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ViolatedFields(spec.status()).size(), 1u);
}

TEST(JobSpec, UnknownFieldIsNamed) {
  auto spec = ParseJobSpecJson(R"({"model": "dog", "explroe": {}})");
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ViolatedFields(spec.status()), std::vector<std::string>{"explroe"});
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
  EXPECT_EQ(ViolatedFields(s), (std::vector<std::string>{"limb", "explore.angular_resolution_deg", "explore.sampling_rule"}));
}

TEST(JobSpec, UnknownModelIsNotFoundAndBipedHasNoFore) {
  auto spec = ParseJobSpecJson(R"({"model": "stegosaurus"})");
  EXPECT_EQ(ResolveJobSpec(*spec, false).status().code(), absl::StatusCode::kNotFound);
  auto fore = ParseJobSpecJson(R"({"model": "tyrannosaurus", "limb": "fore"})");
  const absl::Status s = ResolveJobSpec(*fore, false).status();
  EXPECT_EQ(ViolatedFields(s), std::vector<std::string>{"limb"});
}

TEST(JobSpec, ModelPathsOnlyWhenAllowed) {
  auto spec = ParseJobSpecJson(R"({"model": "/etc/passwd"})");
  EXPECT_EQ(ViolatedFields(ResolveJobSpec(*spec, false).status()), std::vector<std::string>{"model"});
  auto ok = ParseJobSpecJson(std::string(R"({"model": ")") + GAGA_SOURCE_DIR + R"(/models/dog.textproto"})");
  EXPECT_TRUE(ResolveJobSpec(*ok, true).ok());
}

// Resolves `json` under `limits`; the spec itself must parse.
absl::Status ResolveUnder(const std::string& json, const JobLimits& limits = {}) {
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  if (!spec.ok()) return spec.status();
  return ResolveJobSpec(*spec, false, nullptr, limits).status();
}

constexpr uint64_t kGiB = uint64_t{1} << 30;

// Refused with RESOURCE_EXHAUSTED, one violation naming `field`, and the
// estimate in the message.
void ExpectRefused(const absl::Status& s, const std::string& field, const std::string& word) {
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted) << s;
  EXPECT_EQ(ViolatedFields(s), std::vector<std::string>{field}) << s;
  EXPECT_NE(s.message().find(word), std::string::npos) << s;
  EXPECT_NE(s.message().find("samples"), std::string::npos) << s;
}

// Every resolution that once crashed the server, ran out of memory or
// "succeeded" on an overflowed count is refused at resolve.
TEST(JobLimits, TinyResolutionsAreRefusedWithTheFieldAndTheEstimate) {
  for (const char* r : {"1e-7", "2e-8", "1e-9", "1e-300", "5e-324", "1e-6", "0.5"}) {
    const absl::Status s = ResolveUnder(
        absl::StrCat(R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": )", r, "}}"), {8 * kGiB});
    ExpectRefused(s, "explore.angular_resolution_deg", "more than the 268435456");
    std::printf("  %s deg: %s\n", r, std::string(s.message()).c_str());
  }
  const absl::Status refine = ResolveUnder(R"({"model": "tyrannosaurus", "refine": {"resolution_deg": 2e-8}})");
  ExpectRefused(refine, "refine.resolution_deg", "more than");
}

// Under the memory limit the estimate decides, naming the field that drives it.
TEST(JobLimits, TheMemoryLimitRefusesWhatExceedsIt) {
  const absl::Status t3 = ResolveUnder(R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 3}})",
                                       {8 * kGiB});
  ExpectRefused(t3, "explore.angular_resolution_deg", "the limit is 8.0 GiB (--max-job-memory-mb 8192)");
  std::printf("  %s\n", std::string(t3.message()).c_str());
  const std::string small = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 20}, )";
  EXPECT_TRUE(ResolveUnder(small + R"("ga": {"population": 1000}})", {64 << 20}).ok());
  const absl::Status ga = ResolveUnder(small + R"("ga": {"population": 1000000}})", {16 << 20});
  EXPECT_EQ(ga.code(), absl::StatusCode::kResourceExhausted) << ga;
  EXPECT_EQ(ViolatedFields(ga), std::vector<std::string>{"ga.population"}) << ga;
  EXPECT_NE(ga.message().find("1e+06 candidates"), std::string::npos) << ga;
}

// The shipped models at their defaults fit 8 GiB, bipedal and quadrupedal.
TEST(JobLimits, ShippedModelsAtTheDefaultsFit) {
  for (const char* model : {"dog", "reptile", "apatosaurus", "triceratops", "tyrannosaurus"}) {
    const absl::Status biped = ResolveUnder(absl::StrCat(R"({"model": ")", model, R"("})"), {8 * kGiB});
    EXPECT_TRUE(biped.ok()) << model << ": " << biped;
    if (std::string(model) == "tyrannosaurus") continue;
    const absl::Status quad = ResolveUnder(absl::StrCat(R"({"model": ")", model, R"(", "quad": {}})"), {8 * kGiB});
    EXPECT_TRUE(quad.ok()) << model << ": " << quad;
  }
  EXPECT_GE(JobLimits{}.MaxJobMemoryBytes(), uint64_t{1} << 30);  // half of this machine's memory
}

// Once Organize has found the constrained counts, the stages that scale with
// them are checked too, under the limits the job was resolved with.
TEST(JobLimits, AfterOrganizeTheConstrainedCountsAreChecked) {
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(R"({"model": "dog", "quad": {}})");
  ASSERT_TRUE(spec.ok());
  absl::StatusOr<ResolvedJob> job = ResolveJobSpec(*spec, false, nullptr, {8 * kGiB});
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_TRUE(CheckOrganizedJobLimits(*job, {1e4, 1e4}).ok());
  const absl::Status s = CheckOrganizedJobLimits(*job, {5e7, 5e7});
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted) << s;
  const std::string m(s.message());
  EXPECT_TRUE(m.find("at stage trunk_constraint") != std::string::npos || m.find("at stage find_path") != std::string::npos)
      << s;
  EXPECT_NE(s.message().find("--max-job-memory-mb 8192"), std::string::npos) << s;
  std::printf("  %s\n", std::string(s.message()).c_str());
}

}  // namespace
}  // namespace gaga
