// The §12 job options on real models: JSON -> core translation and its
// field violations, cache keys, a removed FDOF through the job runner, the
// ankle-height helper on the dog and the Tyrannosaurus, and refinement
// through RunRefineStage.
#include "server/spec/job_options.h"

#include <gtest/gtest.h>

#include "core/model_ops.h"
#include "core/stage_keys.h"
#include "server/run/job_runner.h"
#include "storage/stage_cache.h"
#include "tests/server/violated_fields.h"

namespace gaga {
namespace {

using testing::ViolatedFields;

absl::StatusOr<ResolvedJob> Resolve(const std::string& json) {
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(json);
  if (!spec.ok()) return spec.status();
  return ResolveJobSpec(*spec, false);
}

std::string ExploreKey(const ResolvedJob& job) {
  return Sha256Hex(CanonicalExploreInputs(**job.model.GetLimb(job.limb), job.sampling));
}

constexpr char kSmall[] = R"("explore": {"angular_resolution_deg": 8}, "ga": {"population": 200, "iterations": 300})";

TEST(JobOptions, BadOptionsAreFieldViolations) {
  absl::StatusOr<ResolvedJob> job = Resolve(R"({"model": "tyrannosaurus",
      "scale": [{"joint": "knee"}, {"joint": "knee", "factor": 2, "factors": [1, 1, 1]}, {"joint": "knee", "factors": [1, 2]},
                {"factor": 1.5}, {"joint": "knee", "factor": -1}, {"joint": "knee", "limb": "middle", "factor": 1}],
      "ankle_height": {"tolerance_cm": 0},
      "remove_fdofs": [""],
      "refine": {"resolution_deg": 0, "translational_resolution_cm": 5000}})");
  ASSERT_FALSE(job.ok());
  EXPECT_EQ(job.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ViolatedFields(job.status()),
            (std::vector<std::string>{"scale[0].factor", "scale[1].factor", "scale[2].factors", "scale[3].joint",
                                      "scale[4].factor", "scale[5].limb", "ankle_height.factor",
                                      "ankle_height.tolerance_cm", "remove_fdofs[0]", "refine.resolution_deg",
                                      "refine.translational_resolution_cm"}));
}

TEST(JobOptions, NamesAreCheckedAgainstTheModel) {
  absl::StatusOr<ResolvedJob> job = Resolve(R"({"model": "tyrannosaurus", "scale": [{"joint": "elbow", "factor": 2}],
      "remove_fdofs": ["knee_flexion_extension", "fore.elbow_flexion_extension"], "refine": {"fdofs": ["tail"]}})");
  ASSERT_FALSE(job.ok());
  EXPECT_EQ(ViolatedFields(job.status()), (std::vector<std::string>{"scale[0].joint", "remove_fdofs[1]"}));
  job = Resolve(R"({"model": "tyrannosaurus", "refine": {"fdofs": ["knee_flexion_extension", "tail"]}})");
  EXPECT_EQ(ViolatedFields(job.status()), (std::vector<std::string>{"refine.fdofs[1]"}));
  job = Resolve(R"({"model": "apatosaurus", "quad": {}, "refine": {}})");
  EXPECT_EQ(ViolatedFields(job.status()), (std::vector<std::string>{"refine"}));
}

TEST(JobOptions, ScalingByOneKeepsTheCacheKeyAndScalingChangesIt) {
  absl::StatusOr<ResolvedJob> plain = Resolve(R"({"model": "tyrannosaurus"})");
  absl::StatusOr<ResolvedJob> one = Resolve(R"({"model": "tyrannosaurus", "scale": [{"joint": "knee", "factor": 1},
                                                 {"joint": "pes", "factors": [1, 1, 1]}]})");
  absl::StatusOr<ResolvedJob> longer = Resolve(R"({"model": "tyrannosaurus", "scale": [{"joint": "knee", "factor": 1.1}]})");
  absl::StatusOr<ResolvedJob> wider = Resolve(R"({"model": "tyrannosaurus", "scale": [{"joint": "knee", "factors": [1.1, 1, 1]}]})");
  ASSERT_TRUE(plain.ok() && one.ok() && longer.ok() && wider.ok());
  EXPECT_EQ(ExploreKey(*one), ExploreKey(*plain));
  EXPECT_NE(ExploreKey(*longer), ExploreKey(*plain));
  EXPECT_NE(ExploreKey(*wider), ExploreKey(*plain));
  EXPECT_NE(ExploreKey(*wider), ExploreKey(*longer));
}

TEST(JobOptions, ARemovedFdofHasZeroExcursionThroughTheJobRunner) {
  absl::StatusOr<ResolvedJob> job = Resolve(absl::StrCat(
      R"({"model": "tyrannosaurus", "remove_fdofs": ["hind.hip_medial_lateral_rotation"], )", kSmall, "}"));
  ASSERT_TRUE(job.ok()) << job.status();
  absl::StatusOr<JobOutput> out = RunJob(*job, {2});
  ASSERT_TRUE(out.ok()) << out.status();
  const v1::ExploreResult& e = out->result.explore();
  int held = -1;
  for (int i = 0; i < e.fdof_names_size(); ++i)
    if (e.fdof_names(i) == "hip_medial_lateral_rotation") held = i;
  ASSERT_GE(held, 0);
  EXPECT_EQ(e.fdof_sample_counts(held), 1u);
  const v1::Observables& o = out->result.gait().observables();
  ASSERT_EQ(o.fdof_excursions_size(), e.fdof_names_size());
  EXPECT_EQ(o.fdof_excursions(held).fdof(), "hip_medial_lateral_rotation");
  EXPECT_EQ(o.fdof_excursions(held).excursion(), 0.0);
  double others = 0;
  for (int i = 0; i < o.fdof_excursions_size(); ++i) others += i == held ? 0 : o.fdof_excursions(i).excursion();
  EXPECT_GT(others, 10.0);
  EXPECT_GT(out->result.gait().fitness(), 0);
}

TEST(JobOptions, TheAnkleHelperKeepsTheHipHeightOfTheDogAndTheTyrannosaurus) {
  for (const char* model : {"dog", "tyrannosaurus"}) {
    absl::StatusOr<ResolvedJob> plain = Resolve(absl::StrCat(R"({"model": ")", model, R"("})"));
    ASSERT_TRUE(plain.ok());
    const double hip = NeutralRootHeightCm(plain->model.hind);
    const double ankle = NeutralJointHeightCm(plain->model.hind, 2);
    for (double k : {0.5, 2.0}) {
      absl::StatusOr<ResolvedJob> job = Resolve(absl::StrCat(
          R"({"model": ")", model, R"(", "explore_only": true, "explore": {"angular_resolution_deg": 10},
              "ankle_height": {"factor": )", k, "}}"));
      ASSERT_TRUE(job.ok()) << model << " " << k << ": " << job.status();
      EXPECT_NEAR(NeutralRootHeightCm(job->model.hind), hip, kAnkleHipHeightToleranceCm) << model << " " << k;
      EXPECT_NEAR(NeutralJointHeightCm(job->model.hind, 2), k * ankle, 1e-6 * ankle) << model << " " << k;
      EXPECT_NE(ExploreKey(*job), ExploreKey(*plain));
      // The explored space stands at the same hip height.
      absl::StatusOr<JobOutput> out = RunJob(*job, {2});
      ASSERT_TRUE(out.ok()) << out.status();
      EXPECT_NEAR(out->result.explore().hip_height_cm(), hip, kAnkleHipHeightToleranceCm) << model << " " << k;
    }
  }
  // The Apatosaurus hindlimb ends at the ankle: nothing distal to scale.
  absl::StatusOr<ResolvedJob> apato = Resolve(R"({"model": "apatosaurus", "ankle_height": {"factor": 2}})");
  ASSERT_FALSE(apato.ok());
  EXPECT_EQ(ViolatedFields(apato.status()), std::vector<std::string>{"ankle_height.joint"});
}

TEST(JobOptions, RefineStageNeverLowersTheFitnessAndReportsEveryStep) {
  absl::StatusOr<ResolvedJob> job =
      Resolve(absl::StrCat(R"({"model": "tyrannosaurus", "refine": {"resolution_deg": 2}, )", kSmall, "}"));
  ASSERT_TRUE(job.ok()) << job.status();
  ASSERT_TRUE(job->refine.has_value());
  const Limb& limb = job->model.hind;
  LimbSpace space;
  ASSERT_TRUE(RunExploreStage(limb, job->sampling, 2, {}, &space).ok());
  absl::StatusOr<OrganizeParams> organize = ResolveOrganizeParams(limb, job->sampling, job->biped.organize);
  ASSERT_TRUE(organize.ok());
  OrganizeParams p = *organize;
  p.threads = 2;
  ConstrainedSpace cs;
  ASSERT_TRUE(OrganizeSpace(space, p, &cs).ok());
  absl::StatusOr<PathResult> path = RunFindPathStage(space, cs, job->biped.find_path, {});
  ASSERT_TRUE(path.ok()) << path.status();
  const double before = path->ga.best_fitness;
  v1::JobResult result;
  absl::Status st = RunRefineStage(*job, limb, *organize, 2, {}, &space, &cs, &*path, &result);
  ASSERT_TRUE(st.ok()) << st;
  const v1::RefineResult& r = result.refine();
  EXPECT_EQ(r.resolution_deg(), 2.0);
  EXPECT_EQ(r.fitness_before(), before);
  ASSERT_EQ(r.steps_size(), limb.FdofCount());
  double current = before;
  for (const v1::RefineStep& s : r.steps()) {
    EXPECT_EQ(s.fitness_before(), current) << s.fdof();
    EXPECT_GE(s.fitness_after(), s.fitness_before()) << s.fdof();
    current = s.fitness_after();
  }
  EXPECT_EQ(r.fitness_after(), current);
  EXPECT_EQ(path->ga.best_fitness, current);
  EXPECT_EQ(r.sample_count(), static_cast<uint64_t>(space.size()));
  ASSERT_EQ(result.stages_size(), 1);
  EXPECT_EQ(result.stages(0).stage(), "refine");
  // The refined gait animates on the refined space.
  EXPECT_TRUE(RunAnimateStage(limb, space, cs, *path, job->biped.animate).ok());
  // Without refine the stage does nothing.
  absl::StatusOr<ResolvedJob> plain = Resolve(R"({"model": "tyrannosaurus"})");
  v1::JobResult none;
  EXPECT_TRUE(RunRefineStage(*plain, limb, *organize, 2, {}, &space, &cs, &*path, &none).ok());
  EXPECT_FALSE(none.has_refine());
}

}  // namespace
}  // namespace gaga
