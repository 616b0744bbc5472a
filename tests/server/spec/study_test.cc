// Study jobs: planning (points, seeds, field paths and their
// violations), the metrics of a child, and a real gaga-server process on
// loopback ports with a real SQLite file: a small study end to end (gRPC,
// REST and the gaga CLI), the table against a recomputation from the child
// results, cancelling the parent, and a restart that resumes the study.
#include "server/spec/study.h"

#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>

#include <gtest/gtest.h>

#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "core/explore.h"
#include "core/rom_perturb.h"
#include "server/spec/job_spec.h"
#include "server/spec/model_io.h"
#include "server/run/provenance.h"
#include "tests/server/http_client.h"
#include "tests/server/job_stub.h"
#include "tests/server/server_process.h"
#include "tests/server/temp_dir_test.h"
#include "tests/server/violated_fields.h"

namespace gaga {
namespace {

using testing::HttpCall;
using testing::RunCommand;
using testing::ServerProcess;
using testing::ViolatedFields;

absl::StatusOr<StudyPlan> Plan(const std::string& json) {
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(json);
  if (!spec.ok()) return spec.status();
  return PlanStudy(*spec, nullptr);
}

constexpr char kBase[] = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                             "ga": {"population": 200, "iterations": 300}})";

std::string Study(const std::string& rest, const std::string& base = kBase) {
  return absl::StrCat(R"({"base": )", base, ", ", rest, "}");
}

TEST(StudyPlan, ExpandsEveryCombinationWithTheSeedScheme) {
  absl::StatusOr<StudyPlan> plan = Plan(Study(R"("sweep": [{"field": "ga.tournament_probability", "values": [0, 0.5]},
                                                            {"field": "ga.population", "values": [100, 150, 200]}],
                                                 "repeats": 3)",
                                              R"({"model": "tyrannosaurus", "ga": {"seed": 5}})"));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->points.size(), 6u);
  ASSERT_EQ(plan->children.size(), 18u);
  EXPECT_EQ(plan->repeats, 3);
  EXPECT_EQ(plan->models, std::vector<std::string>{"tyrannosaurus"});
  for (size_t i = 0; i < plan->children.size(); ++i) {
    const StudyChild& c = plan->children[i];
    EXPECT_EQ(c.point, static_cast<int>(i / 3));
    EXPECT_EQ(c.repeat, static_cast<int>(i % 3));
    EXPECT_EQ(c.spec.ga().seed(), 5u + i % 3) << i;  // the same seeds at every point
    // First axis slowest.
    EXPECT_EQ(c.spec.ga().tournament_probability(), c.point < 3 ? 0.0 : 0.5) << i;
    EXPECT_EQ(c.spec.ga().population(), (std::vector<int>{100, 150, 200})[c.point % 3]) << i;
    EXPECT_EQ(c.spec.model(), "tyrannosaurus");
    EXPECT_FALSE(c.spec.has_base());
  }
  EXPECT_EQ(plan->points[4].labels, (std::vector<std::string>{"0.5", "150"}));
  EXPECT_EQ(StudyChildId("abc", 7), "abc-00007");
}

TEST(StudyPlan, DefaultsModelsListFieldsAndLabels) {
  // No sweep: the base, repeated (default 10), seeds 1..10.
  absl::StatusOr<StudyPlan> plain = Plan(Study(R"("sweep": [])"));
  ASSERT_TRUE(plain.ok()) << plain.status();
  ASSERT_EQ(plain->children.size(), 10u);
  EXPECT_EQ(plain->children[9].spec.ga().seed(), 10u);
  // Models become the last axis; list- and message-valued fields; labels.
  absl::StatusOr<StudyPlan> plan = Plan(Study(
      R"("sweep": [{"field": "remove_fdofs", "values": [[], ["knee_flexion_extension"]], "labels": ["all", "no knee"]},
                   {"field": "scale", "values": [[{"joint": "knee", "factor": 1.2}]]}],
         "models": ["tyrannosaurus", "dog"], "repeats": 1)",
      R"({"explore": {"angular_resolution_deg": 8}})"));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->axes.size(), 3u);
  EXPECT_EQ(plan->axes[2].field(), "model");
  ASSERT_EQ(plan->children.size(), 4u);
  EXPECT_EQ(plan->children[1].spec.model(), "dog");
  EXPECT_EQ(plan->children[0].spec.remove_fdofs_size(), 0);
  ASSERT_EQ(plan->children[2].spec.remove_fdofs_size(), 1);
  EXPECT_EQ(plan->children[2].spec.remove_fdofs(0), "knee_flexion_extension");
  EXPECT_EQ(plan->children[3].spec.scale(0).factor(), 1.2);
  EXPECT_EQ(plan->points[2].labels[0], "no knee");
  EXPECT_EQ(plan->fdof_units.at("knee_flexion_extension"), "deg");
}

TEST(StudyPlan, ProblemsNameTheStudyField) {
  absl::StatusOr<StudyPlan> plan = Plan(R"({"model": "dog", "base": {"model": "tyrannosaurus", "ga": {"population": 1}},
      "sweep": [{"field": "ga.tournament", "values": [1]},
                {"field": "ga.tournament_probability", "values": [0.5, 1.5]},
                {"field": "repeats", "values": [1]},
                {"field": "ga.crossover", "values": [0.1], "labels": ["a", "b"]},
                {"field": "explore.angular_resolution_deg.x", "values": [1]},
                {"field": "ga.mutation", "values": []}],
      "repeats": 0})");
  ASSERT_FALSE(plan.ok());
  EXPECT_EQ(plan.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ViolatedFields(plan.status()), (std::vector<std::string>{"model", "repeats", "sweep[0].field", "sweep[2].field",
                                                             "sweep[3].labels", "sweep[4].field", "sweep[5].values"}));
  // Values and base fields, checked per point, mapped back to the study.
  plan = Plan(Study(R"("sweep": [{"field": "ga.tournament_probability", "values": [0.5, 1.5, "high"]}],
                       "models": ["tyrannosaurus", "unicorn"])",
                    R"({"ga": {"population": 1}})"));
  ASSERT_FALSE(plan.ok());
  const std::vector<std::string> fields = ViolatedFields(plan.status());
  const std::set<std::string> set(fields.begin(), fields.end());
  EXPECT_EQ(set, (std::set<std::string>{"sweep[0].values[1]", "sweep[0].values[2]", "base.ga.population", "models[1]"}))
      << plan.status();
  EXPECT_NE(plan.status().message().find("ga.tournament_probability: must be in [0, 1], got 1.5"), std::string::npos)
      << plan.status();
  // The model operations of a value are checked against the model.
  plan = Plan(Study(R"("sweep": [{"field": "remove_fdofs", "values": [[], ["tail_wag"]]},
                                 {"field": "scale", "values": [[{"joint": "knee", "factor": 1.1}], [{"joint": "knee"}]]}])"));
  EXPECT_EQ(ViolatedFields(plan.status()), (std::vector<std::string>{"sweep[1].values[1]", "sweep[0].values[1]"})) << plan.status();
  // A study in a study, and too many children.
  plan = Plan(R"({"base": {"base": {"model": "dog"}}})");
  EXPECT_EQ(ViolatedFields(plan.status()), (std::vector<std::string>{"base", "base.model"}));
  plan = Plan(Study(R"("sweep": [{"field": "ga.seed", "values": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]}], "repeats": 1000)"));
  EXPECT_EQ(ViolatedFields(plan.status()), std::vector<std::string>{"repeats"});
}

// ---- ROM uncertainty.

constexpr char kRomStudy[] = R"("rom_uncertainty": {"fraction": 0.1, "members": 4, "seed": 7})";

TEST(RomUncertaintyPlan, EveryMemberIsAChildWithItsPerturbationAndSeed) {
  absl::StatusOr<StudyPlan> plan = Plan(Study(absl::StrCat(
      R"("sweep": [{"field": "ga.tournament_probability", "values": [0.5, 0.9]}], )", kRomStudy)));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_TRUE(plan->rom_uncertainty.has_value());
  EXPECT_EQ(plan->repeats, 4);
  ASSERT_EQ(plan->children.size(), 8u);
  for (size_t i = 0; i < plan->children.size(); ++i) {
    const StudyChild& c = plan->children[i];
    EXPECT_EQ(c.repeat, static_cast<int>(i % 4));
    EXPECT_EQ(c.spec.ga().seed(), 1u + i % 4) << i;
    ASSERT_TRUE(c.spec.has_rom_perturbation()) << i;
    EXPECT_EQ(c.spec.rom_perturbation().fraction(), 0.1);
    EXPECT_EQ(c.spec.rom_perturbation().seed(), 7u);
    EXPECT_EQ(c.spec.rom_perturbation().member(), i % 4) << i;
    EXPECT_FALSE(c.spec.has_rom_uncertainty());
  }
  // The seed defaults to 1.
  plan = Plan(Study(R"("rom_uncertainty": {"fraction": 0.2, "members": 2})"));
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->children[1].spec.rom_perturbation().seed(), 1u);
}

// The one resolve path perturbs the model: a child resolves to the model
// PerturbModelRoms makes, and on the dog and the Apatosaurus every endpoint
// stays within f x W of its own and every neutral is kept.
TEST(RomUncertaintyPlan, TheResolvedChildModelIsThePerturbedModel) {
  for (const char* name : {"dog", "apatosaurus"}) {
    absl::StatusOr<StudyPlan> plan =
        Plan(Study(kRomStudy, absl::StrCat(R"({"model": ")", name, R"(", "quad": {}})")));
    ASSERT_TRUE(plan.ok()) << plan.status();
    const Model original = *LoadModel(name);
    for (const StudyChild& c : plan->children) {
      absl::StatusOr<ResolvedJob> job = ResolveJobSpec(c.spec, false);
      ASSERT_TRUE(job.ok()) << job.status();
      const Model expected = PerturbModelRoms(original, {0.1, 7, static_cast<uint32_t>(c.repeat)});
      int moved = 0;
      for (const auto& [a, b, e] : {std::tuple{&original.hind, &job->model.hind, &expected.hind},
                                    std::tuple{&*original.fore, &*job->model.fore, &*expected.fore}}) {
        for (size_t j = 0; j < a->joints.size(); ++j) {
          for (size_t k = 0; k < a->joints[j].fdofs.size(); ++k) {
            const Fdof &o = a->joints[j].fdofs[k], &q = b->joints[j].fdofs[k];
            EXPECT_EQ(q.min, e->joints[j].fdofs[k].min) << name << " " << q.name;
            EXPECT_EQ(q.max, e->joints[j].fdofs[k].max) << name << " " << q.name;
            EXPECT_EQ(q.neutral, o.neutral) << q.name;
            const FdofExcursion xo = ComputeExcursion(o), xq = ComputeExcursion(q);
            const double w = xo.below + xo.above;
            EXPECT_LE(std::abs(xq.below - xo.below), 0.1 * w + 1e-9) << name << " " << q.name;
            EXPECT_LE(std::abs(xq.above - xo.above), 0.1 * w + 1e-9) << name << " " << q.name;
            EXPECT_GT(xq.below + xq.above, 0.8 * w) << name << " " << q.name;
            moved += !(q.min == o.min) + !(q.max == o.max);
          }
        }
      }
      EXPECT_GT(moved, 10) << name;
      EXPECT_TRUE(ValidateModel(job->model).empty()) << name;
      // The provenance's resolved spec keeps the member: it resolves to the same model.
      absl::StatusOr<ResolvedJob> again = ResolveJobSpec(ResolvedSpec(*job), false);
      ASSERT_TRUE(again.ok()) << again.status();
      EXPECT_EQ(ModelContentSha256(again->model), ModelContentSha256(job->model)) << name << " member " << c.repeat;
    }
  }
}

// Without a sweep the table's one axis is the fraction, so the plot has its
// panels; a failed member counts against gait_found.
TEST(RomUncertaintyPlan, ATableWithoutASweepPlotsAgainstTheFraction) {
  absl::StatusOr<StudyPlan> plan = Plan(Study(kRomStudy));
  ASSERT_TRUE(plan.ok()) << plan.status();
  std::vector<StudyChildOutcome> outcomes(plan->children.size());
  for (size_t i = 0; i < outcomes.size(); ++i) {
    outcomes[i].id = StudyChildId("s", static_cast<int>(i));
    outcomes[i].succeeded = i != 2;
    if (i == 2) outcomes[i].error = "FAILED_PRECONDITION: no gait";
    outcomes[i].result.mutable_gait()->set_fitness(0.1 * static_cast<double>(i + 1));
  }
  const StudyOutput out = BuildStudyOutput(*plan, outcomes, "rom");
  const v1::StudyRow& row = out.result.study().rows(0);
  EXPECT_EQ(row.n(), 3u);
  EXPECT_EQ(row.failed(), 1u);
  EXPECT_DOUBLE_EQ(row.gait_found_fraction(), 0.75);
  EXPECT_DOUBLE_EQ(row.metrics().at("gait_found").mean(), 0.75);
  EXPECT_NEAR(row.metrics().at("fitness").p95(), 0.2 + 0.9 * 0.2, 1e-12);  // {0.1, 0.2, 0.4}: h = 1.9
  const std::string& csv = out.exports[0].second;
  EXPECT_EQ(csv.rfind("rom_uncertainty.fraction,n,failed,gait_found_mean,", 0), 0u) << csv;
  EXPECT_NE(csv.find("\n0.1,3,1,0.75,"), std::string::npos) << csv;
  EXPECT_NE(out.exports[1].second.find("class=\"p05-p95\""), std::string::npos);
}

TEST(RomUncertaintyPlan, ProblemsNameTheField) {
  auto fields = [](const std::string& rest, const std::string& base = kBase) {
    absl::StatusOr<StudyPlan> plan = Plan(Study(rest, base));
    EXPECT_FALSE(plan.ok()) << rest;
    EXPECT_EQ(plan.status().code(), absl::StatusCode::kInvalidArgument) << rest;
    return ViolatedFields(plan.status());
  };
  using V = std::vector<std::string>;
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.6, "members": 4})"), V{"rom_uncertainty.fraction"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": -0.1, "members": 4})"), V{"rom_uncertainty.fraction"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"members": 4})"), V{"rom_uncertainty.fraction"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.1, "members": 0})"), V{"rom_uncertainty.members"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.1, "members": 100000})"), V{"rom_uncertainty.members"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.1})"), V{"rom_uncertainty.members"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.1, "members": 4}, "repeats": 3)"), V{"repeats"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.1, "members": 1000},
                      "sweep": [{"field": "ga.seed", "values": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]}])"),
            V{"rom_uncertainty.members"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.1, "members": 2},
                      "sweep": [{"field": "rom_perturbation.member", "values": [1]}])"),
            V{"sweep[0].field"});
  EXPECT_EQ(fields(R"("rom_uncertainty": {"fraction": 0.1, "members": 2})",
                   R"({"model": "dog", "rom_perturbation": {"fraction": 0.1}})"),
            V{"base.rom_perturbation"});
  const absl::StatusOr<StudyPlan> plan = Plan(Study(R"("rom_uncertainty": {"fraction": 0.7, "members": 4})"));
  EXPECT_NE(plan.status().message().find("rom_uncertainty.fraction: must be in [0, 0.5], got 0.7"), std::string::npos)
      << plan.status();
  // A job: rom_perturbation is checked by the one resolve path; rom_uncertainty needs a study.
  auto job_fields = [](const std::string& json) {
    absl::StatusOr<ResolvedJob> job = ResolveJobSpec(*ParseJobSpecJson(json), false);
    EXPECT_EQ(job.status().code(), absl::StatusCode::kInvalidArgument) << json;
    return ViolatedFields(job.status());
  };
  EXPECT_EQ(job_fields(R"({"model": "dog", "rom_perturbation": {"fraction": 0.51}})"), V{"rom_perturbation.fraction"});
  EXPECT_EQ(job_fields(R"({"model": "dog", "rom_perturbation": {"seed": 3}})"), V{"rom_perturbation.fraction"});
  EXPECT_EQ(job_fields(R"({"model": "dog", "rom_perturbation": {"fraction": 0.1, "member": 2000000}})"),
            V{"rom_perturbation.member"});
  EXPECT_EQ(job_fields(R"({"model": "dog", "rom_uncertainty": {"fraction": 0.1, "members": 3}})"), V{"rom_uncertainty"});
  // Fraction 0 is the unperturbed model, bit for bit.
  absl::StatusOr<ResolvedJob> zero =
      ResolveJobSpec(*ParseJobSpecJson(R"({"model": "dog", "rom_perturbation": {"fraction": 0, "member": 5}})"), false);
  ASSERT_TRUE(zero.ok()) << zero.status();
  EXPECT_EQ(zero->model.hind.joints[0].fdofs[0].min, LoadModel("dog")->hind.joints[0].fdofs[0].min);
}

TEST(StudyMetrics, FitnessTermsObservablesExcursionsAndBestSoFar) {
  v1::JobResult r;
  v1::GaitResult* g = r.mutable_gait();
  g->set_fitness(0.5);
  g->mutable_error_terms()->set_pitch(3);
  g->mutable_observables()->set_yaw_deg(4);
  v1::FdofExcursion* x = g->mutable_observables()->add_fdof_excursions();
  x->set_fdof("knee_flexion_extension");
  x->set_excursion(0);
  x->set_unit("cm");  // a held FDOF looks translation-only in its result
  g->set_best_iteration(60);
  for (int it : {1, 2, 4, 10, 20, 40, 60, 80, 100}) {
    g->mutable_convergence()->add_iteration(it);
    g->mutable_convergence()->add_best_fitness(it >= 60 ? 0.5 : it / 200.0);
  }
  const auto m = StudyMetrics(r, {3, 10, 50, 60, 100, 101}, {{"knee_flexion_extension", "deg"}});
  std::map<std::string, double> map(m.begin(), m.end());
  EXPECT_EQ(m[0].first, "fitness");
  EXPECT_EQ(map.at("error_terms.pitch"), 3);
  EXPECT_EQ(map.at("observables.yaw_deg"), 4);
  EXPECT_EQ(map.at("excursion.knee_flexion_extension_deg"), 0);
  EXPECT_EQ(map.at("best_at.3"), 2 / 200.0);    // the last traced iteration before 3
  EXPECT_EQ(map.at("best_at.10"), 10 / 200.0);  // traced
  EXPECT_EQ(map.at("best_at.50"), 40 / 200.0);
  EXPECT_EQ(map.at("best_at.60"), 0.5);         // at or after the best's iteration
  EXPECT_EQ(map.at("best_at.100"), 0.5);
  EXPECT_FALSE(map.contains("best_at.101"));    // beyond the run
  EXPECT_EQ(StudyMetricUnit("observables.yaw_deg"), "deg");
  EXPECT_EQ(StudyMetricUnit("fitness"), "");
}

TEST(StudyMetrics, TheOptimumAndTheGapComeLastWhenComputed) {
  v1::JobResult r;
  v1::GaitResult* g = r.mutable_gait();
  g->set_fitness(0.25);
  const auto without = StudyMetrics(r, {}, {});
  for (const auto& [name, value] : without) EXPECT_EQ(name.find("optim"), std::string::npos) << name;
  g->set_optimum_fitness(0.5);
  g->set_optimality_gap(0.25);
  g->set_optimality_gap_relative(0.5);
  const auto m = StudyMetrics(r, {}, {});
  ASSERT_EQ(m.size(), without.size() + 3);
  EXPECT_EQ(m[m.size() - 3], (std::pair<std::string, double>{"optimum_fitness", 0.5}));
  EXPECT_EQ(m[m.size() - 2], (std::pair<std::string, double>{"optimality_gap", 0.25}));
  EXPECT_EQ(m[m.size() - 1], (std::pair<std::string, double>{"optimality_gap_relative", 0.5}));
}

TEST(StudyFiles, EveryDissertationStudyUnderStudiesIsAValidStudy) {
  int files = 0, rom_files = 0;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(std::string(GAGA_SOURCE_DIR) + "/studies")) {
    if (entry.path().extension() != ".json") continue;
    ++files;
    std::ifstream in(entry.path());
    std::stringstream ss;
    ss << in.rdbuf();
    absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(ss.str());
    ASSERT_TRUE(spec.ok()) << entry.path() << ": " << spec.status();
    EXPECT_TRUE(IsStudySpec(*spec)) << entry.path();
    absl::StatusOr<StudyPlan> plan = PlanStudy(*spec, nullptr);
    ASSERT_TRUE(plan.ok()) << entry.path() << ": " << plan.status();
    if (plan->rom_uncertainty) {  // studies/rom-uncertainty/: the Monte Carlo studies
      ++rom_files;
      EXPECT_EQ(plan->rom_uncertainty->fraction(), 0.1) << entry.path();
      continue;
    }
    EXPECT_EQ(plan->repeats, 10) << entry.path();  // the dissertation's 10 runs per point
    EXPECT_GE(plan->points.size(), 2u) << entry.path();
  }
  EXPECT_EQ(files, 29);
  EXPECT_EQ(rom_files, 2);
}

// ---- Through a real server.

class StudyServer : public testing::TempDirTest {
 protected:
  void TearDown() override {
    server_.reset();
    TempDirTest::TearDown();
  }
  void StartServer(int workers) {
    server_ = std::make_unique<ServerProcess>(Db(), "", std::vector<std::string>{"--workers", std::to_string(workers)});
    server_->Start();
    channel_ = grpc::CreateChannel(server_->grpc_address(), grpc::InsecureChannelCredentials());
    stub_ = v1::JobService::NewStub(channel_);
  }
  absl::StatusOr<v1::Job> Submit(const std::string& json) {
    v1::SubmitJobRequest req;
    if (!google::protobuf::util::JsonStringToMessage(json, req.mutable_spec()).ok()) return absl::InvalidArgumentError("json");
    grpc::ClientContext ctx;
    v1::Job job;
    grpc::Status s = stub_->SubmitJob(&ctx, req, &job);
    if (!s.ok()) return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
    return job;
  }
  v1::Job Get(const std::string& id) { return testing::FetchJob(*stub_, id); }
  v1::Job WaitForEnd(const std::string& id, double seconds = 120) { return testing::PollUntilEnd(*stub_, id, seconds); }
  v1::JobResult Result(const std::string& id) { return testing::FetchResult(*stub_, id); }
  std::string Export(const std::string& id, const std::string& name) { return testing::FetchExport(*stub_, id, name); }
  // Children not created yet count as not in `state`.
  int CountState(const std::string& study, int n, v1::JobState state) {
    int k = 0;
    for (int i = 0; i < n; ++i) {
      grpc::ClientContext ctx;
      v1::GetJobRequest r;
      r.set_id(StudyChildId(study, i));
      v1::Job job;
      k += stub_->GetJob(&ctx, r, &job).ok() && job.state() == state;
    }
    return k;
  }

  std::unique_ptr<ServerProcess> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::JobService::Stub> stub_;
};

TEST_F(StudyServer, ASmallStudyRunsEndToEndAndItsTableMatchesTheChildResults) {
  StartServer(2);
  const std::string spec = Study(R"("sweep": [{"field": "ga.tournament_probability", "values": [0.5, 0.9]}],
                                     "repeats": 3, "best_fitness_at": [10, 100])");
  absl::StatusOr<v1::Job> job = Submit(spec);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_TRUE(job->spec().has_base());
  EXPECT_EQ(job->model(), "tyrannosaurus");
  const v1::Job done = WaitForEnd(job->id());
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message();
  EXPECT_EQ(done.progress().fraction(), 1.0);
  const v1::JobResult result = Result(job->id());
  EXPECT_EQ(result.kind(), "study");
  const v1::StudyResult& t = result.study();
  ASSERT_EQ(t.rows_size(), 2);
  EXPECT_EQ(t.children(), 6u);
  EXPECT_EQ(t.succeeded(), 6u);
  EXPECT_EQ(t.metrics(0), "fitness");
  EXPECT_EQ(t.metrics(1), "best_at.10");
  EXPECT_EQ(t.units().at("observables.yaw_deg"), "deg");

  std::set<std::string> explore_keys;
  int explore_computed = 0;
  for (int p = 0; p < 2; ++p) {
    const v1::StudyRow& row = t.rows(p);
    EXPECT_EQ(row.point().at("ga.tournament_probability").number_value(), p == 0 ? 0.5 : 0.9);
    EXPECT_EQ(row.n(), 3u);
    ASSERT_EQ(row.child_ids_size(), 3);
    // Recompute every metric's M and SD from the children's own results.
    std::map<std::string, std::vector<double>> values;
    for (int r = 0; r < 3; ++r) {
      const std::string& cid = row.child_ids(r);
      EXPECT_EQ(cid, StudyChildId(job->id(), 3 * p + r));
      const v1::Job child = Get(cid);
      EXPECT_EQ(child.parent_id(), job->id());
      EXPECT_EQ(child.state(), v1::SUCCEEDED);
      EXPECT_EQ(child.spec().ga().seed(), 1u + r);
      EXPECT_EQ(child.spec().ga().tournament_probability(), p == 0 ? 0.5 : 0.9);
      const v1::JobResult cr = Result(cid);
      explore_keys.insert(cr.explore().cache_key());
      for (const v1::StageTiming& s : cr.stages()) explore_computed += s.stage() == "explore" && !s.cached();
      values["fitness"].push_back(cr.gait().fitness());
      values["error_terms.total"].push_back(cr.gait().error_terms().total());
      values["observables.yaw_deg"].push_back(cr.gait().observables().yaw_deg());
      for (const v1::FdofExcursion& x : cr.gait().observables().fdof_excursions()) {
        values[absl::StrCat("excursion.", x.fdof(), "_deg")].push_back(x.excursion());
      }
    }
    for (const auto& [name, v] : values) {
      double mean = 0;
      for (double x : v) mean += x;
      mean /= static_cast<double>(v.size());
      double ss = 0;
      for (double x : v) ss += (x - mean) * (x - mean);
      const double sd = std::sqrt(ss / static_cast<double>(v.size() - 1));
      ASSERT_TRUE(row.metrics().contains(name)) << name;
      EXPECT_NEAR(row.metrics().at(name).mean(), mean, 1e-12 * std::max(1.0, std::abs(mean))) << name;
      EXPECT_NEAR(row.metrics().at(name).sd(), sd, 1e-9 * std::max(1.0, sd)) << name;
      EXPECT_EQ(row.metrics().at(name).n(), 3u) << name;
    }
    EXPECT_LE(row.metrics().at("best_at.10").mean(), row.metrics().at("best_at.100").mean());
  }
  // Every child explores the same space: computed once, served from the cache after.
  EXPECT_EQ(explore_keys.size(), 1u);
  EXPECT_EQ(explore_computed, 1);

  // The exports and the CLI.
  const std::string csv = Export(job->id(), "study.csv");
  std::istringstream lines(csv);
  std::string header, row0, row1, extra;
  std::getline(lines, header);
  std::getline(lines, row0);
  std::getline(lines, row1);
  EXPECT_FALSE(std::getline(lines, extra));
  EXPECT_EQ(header.rfind("ga.tournament_probability,n,fitness_mean,fitness_sd,best_at.10_mean", 0), 0u) << header;
  EXPECT_EQ(row0.rfind("0.5,3,", 0), 0u) << row0;
  const std::string svg = Export(job->id(), "study.svg");
  int panels = 0;
  for (size_t at = svg.find("class=\"panel\""); at != std::string::npos; at = svg.find("class=\"panel\"", at + 1)) ++panels;
  EXPECT_EQ(panels, t.metrics_size());

  const std::string gaga = GAGA_CLIENT_BIN;
  const std::string server = " --server " + server_->grpc_address();
  std::string out;
  ASSERT_EQ(RunCommand(gaga + server + " study table " + job->id(), &out), 0) << out;
  EXPECT_EQ(out, csv);
  const std::string svg_file = (dir_ / "study.svg").string();
  ASSERT_EQ(RunCommand(gaga + server + " study plot " + job->id() + " -o " + svg_file, &out), 0) << out;
  std::ifstream in(svg_file);
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(ss.str(), svg);

  // REST shows the same job resource, with its study spec.
  testing::HttpReply r = HttpCall(server_->port(), "GET", "/v1/jobs/" + job->id());
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_NE(r.body.find("\"base\""), std::string::npos);
  EXPECT_NE(r.body.find("\"sweep\""), std::string::npos);
  r = HttpCall(server_->port(), "GET", "/v1/jobs/" + job->id() + "/exports/study.csv");
  EXPECT_EQ(r.body, csv);

  // Deleting the study deletes its children.
  {
    grpc::ClientContext ctx;
    v1::DeleteJobRequest del;
    del.set_id(job->id());
    v1::DeleteJobResponse resp;
    ASSERT_TRUE(stub_->DeleteJob(&ctx, del, &resp).ok());
    grpc::ClientContext ctx2;
    v1::GetJobRequest g;
    g.set_id(StudyChildId(job->id(), 0));
    v1::Job gone;
    EXPECT_EQ(stub_->GetJob(&ctx2, g, &gone).error_code(), grpc::StatusCode::NOT_FOUND);
  }
}

// A small ROM-uncertainty study through the real server's job manager: at 40
// boxes the unperturbed Tyrannosaurus (300 iterations) finds no gait, so
// failed members may occur there; whatever the draws, the table's gait-found fraction is the
// children's own count over all members, and its M, SD and percentiles are
// those of the members that found a gait.
TEST_F(StudyServer, ARomUncertaintyStudyReportsTheSpreadAndTheGaitFoundFraction) {
  StartServer(2);
  const int members = 3;
  const std::string spec = Study(R"("sweep": [{"field": "organize.box_count", "values": [40, 60]}],
                                     "rom_uncertainty": {"fraction": 0.1, "members": 3, "seed": 2})",
                                 R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                     "ga": {"population": 100, "iterations": 60}})");
  absl::StatusOr<v1::Job> job = Submit(spec);
  ASSERT_TRUE(job.ok()) << job.status();
  const v1::Job done = WaitForEnd(job->id(), 240);
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message();
  const v1::JobResult result = Result(job->id());
  const v1::StudyResult& t = result.study();
  ASSERT_TRUE(t.has_rom_uncertainty());
  EXPECT_EQ(t.rom_uncertainty().members(), members);
  EXPECT_EQ(t.children(), 6u);
  ASSERT_EQ(t.rows_size(), 2);
  ASSERT_GT(t.metrics_size(), 1);
  EXPECT_EQ(t.metrics(0), "gait_found");
  std::set<std::string> explore_keys;
  std::map<int, std::string> member_key;
  int found_total = 0;
  for (int p = 0; p < 2; ++p) {
    const v1::StudyRow& row = t.rows(p);
    ASSERT_EQ(row.child_ids_size(), members);
    EXPECT_EQ(row.n() + row.failed(), static_cast<uint32_t>(members));  // failed members are counted
    int found = 0;
    std::vector<double> fitness;
    for (int m = 0; m < members; ++m) {
      const v1::Job child = Get(row.child_ids(m));
      ASSERT_TRUE(child.spec().has_rom_perturbation());
      EXPECT_EQ(child.spec().rom_perturbation().member(), static_cast<uint32_t>(m));
      if (child.state() != v1::SUCCEEDED) continue;
      ++found;
      const v1::JobResult cr = Result(child.id());
      // A member's perturbed limb is the same at both points: one explore key per member.
      if (!member_key.contains(m)) member_key[m] = cr.explore().cache_key();
      EXPECT_EQ(cr.explore().cache_key(), member_key[m]) << m;
      explore_keys.insert(cr.explore().cache_key());
      fitness.push_back(cr.gait().fitness());
    }
    found_total += found;
    EXPECT_EQ(row.n(), static_cast<uint32_t>(found));
    EXPECT_DOUBLE_EQ(row.gait_found_fraction(), static_cast<double>(found) / members);
    ASSERT_TRUE(row.metrics().contains("gait_found"));
    EXPECT_EQ(row.metrics().at("gait_found").n(), static_cast<uint32_t>(members));
    EXPECT_DOUBLE_EQ(row.metrics().at("gait_found").mean(), static_cast<double>(found) / members);
    if (fitness.empty()) {
      EXPECT_FALSE(row.metrics().contains("fitness"));
      continue;
    }
    // Percentiles of the members' own fitnesses (linear between order statistics).
    std::sort(fitness.begin(), fitness.end());
    auto q = [&](double pr) {
      const double h = static_cast<double>(fitness.size() - 1) * pr;
      const size_t lo = static_cast<size_t>(h);
      return lo + 1 < fitness.size() ? fitness[lo] + (h - static_cast<double>(lo)) * (fitness[lo + 1] - fitness[lo])
                                     : fitness.back();
    };
    const v1::MetricStats& f = row.metrics().at("fitness");
    EXPECT_NEAR(f.p05(), q(0.05), 1e-12);
    EXPECT_NEAR(f.p95(), q(0.95), 1e-12);
    EXPECT_LE(f.min(), f.p05());
    EXPECT_LE(f.p95(), f.max());
  }
  ASSERT_GT(found_total, 0) << "no member found a gait at 60 boxes either";
  // Each member explored its own perturbed limb.
  EXPECT_EQ(explore_keys.size(), member_key.size());
  const std::string csv = Export(job->id(), "study.csv");
  EXPECT_EQ(csv.rfind("organize.box_count,n,failed,gait_found_mean,gait_found_sd,gait_found_p05,gait_found_p95,"
                      "fitness_mean,fitness_sd,fitness_p05,fitness_p95,",
                      0),
            0u)
      << csv;
  const std::string svg = Export(job->id(), "study.svg");
  EXPECT_NE(svg.find("class=\"p05-p95\""), std::string::npos);
  // Invalid ROM-uncertainty fields are INVALID_ARGUMENT naming the field, at submit.
  testing::HttpReply r = HttpCall(server_->port(), "POST", "/v1/jobs",
                                  Study(R"("rom_uncertainty": {"fraction": 0.9, "members": 0})"));
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("\"field\": \"rom_uncertainty.fraction\""), std::string::npos) << r.body;
  EXPECT_NE(r.body.find("\"field\": \"rom_uncertainty.members\""), std::string::npos) << r.body;
}

TEST_F(StudyServer, TheCliRunsAStudyAndRestValidatesStudySpecs) {
  StartServer(2);
  const std::string file = (dir_ / "study.json").string();
  {
    // 40 boxes leave the Tyrannosaurus at 8 deg without RLU candidates: that row fails
    // (as do 60, with the hip on the foot's side; 55 has them).
    std::ofstream(file) << Study(R"("sweep": [{"field": "organize.box_count", "values": [40, 55]}], "repeats": 2)");
  }
  const std::string gaga = std::string(GAGA_CLIENT_BIN) + " --server " + server_->grpc_address();
  std::string out;
  ASSERT_EQ(RunCommand(gaga + " --json study run " + file + " --wait", &out), 0) << out;
  // stdout is the final job resource; the progress bar went to stderr (merged here).
  const size_t json_at = out.find("\n{\n");
  ASSERT_NE(json_at, std::string::npos) << out;
  v1::Job job;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(out.substr(json_at + 1), &job).ok()) << out;
  EXPECT_EQ(job.state(), v1::SUCCEEDED);
  EXPECT_FALSE(job.id().empty());
  EXPECT_TRUE(job.spec().has_base());
  ASSERT_EQ(RunCommand(gaga + " study table " + job.id(), &out), 0) << out;
  EXPECT_EQ(out.rfind("organize.box_count,n,fitness_mean", 0), 0u) << out;
  EXPECT_NE(out.find("\n40,0,,"), std::string::npos) << out;
  EXPECT_NE(out.find("\n55,2,0."), std::string::npos) << out;
  ASSERT_EQ(RunCommand(gaga + " --json result " + job.id(), &out), 0) << out;
  v1::JobResult result;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(out, &result).ok()) << out;
  ASSERT_EQ(result.study().rows_size(), 2);
  EXPECT_EQ(result.study().rows(0).n(), 0u);
  EXPECT_EQ(result.study().rows(0).failed(), 2u);
  EXPECT_NE(result.study().rows(0).error().find("FAILED_PRECONDITION"), std::string::npos);
  EXPECT_EQ(result.study().rows(1).n(), 2u);
  EXPECT_EQ(result.study().failed(), 2u);
  // Not a study: the CLI refuses before submitting.
  const std::string plain = (dir_ / "plain.json").string();
  std::ofstream(plain) << kBase;
  EXPECT_EQ(RunCommand(gaga + " study run " + plain, &out), 2) << out;

  // POST /v1/jobs takes a study spec like any job spec; errors name the study fields.
  testing::HttpReply r = HttpCall(server_->port(), "POST", "/v1/jobs",
                                  Study(R"("sweep": [{"field": "ga.tournament_probability", "values": [2]}])"));
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("\"field\": \"sweep[0].values[0]\""), std::string::npos) << r.body;
  r = HttpCall(server_->port(), "POST", "/v1/jobs", Study(R"("sweep": [{"field": "ga.nope", "values": [2]}])"));
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("sweep[0].field"), std::string::npos) << r.body;
  r = HttpCall(server_->port(), "POST", "/v1/jobs", Study(R"("repeats": 1)"));
  EXPECT_EQ(r.status, 200) << r.body;
}

TEST_F(StudyServer, CancellingTheStudyCancelsItsChildren) {
  StartServer(1);
  // 30 children of ~0.1-0.2 s each on one worker.
  absl::StatusOr<v1::Job> job = Submit(Study(R"("sweep": [{"field": "ga.crossover", "values": [0.1, 0.5, 0.9]}], "repeats": 10)"));
  ASSERT_TRUE(job.ok()) << job.status();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (CountState(job->id(), 1, v1::SUCCEEDED) == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  {
    grpc::ClientContext ctx;
    v1::CancelJobRequest c;
    c.set_id(job->id());
    v1::Job cancelled;
    ASSERT_TRUE(stub_->CancelJob(&ctx, c, &cancelled).ok());
  }
  const v1::Job done = WaitForEnd(job->id(), 10);
  EXPECT_EQ(done.state(), v1::CANCELLED);
  int succeeded = 0, cancelled = 0;
  for (int i = 0; i < 30; ++i) {
    const v1::Job c = Get(StudyChildId(job->id(), i));
    EXPECT_TRUE(c.state() == v1::SUCCEEDED || c.state() == v1::CANCELLED) << i << " " << v1::JobState_Name(c.state());
    succeeded += c.state() == v1::SUCCEEDED;
    cancelled += c.state() == v1::CANCELLED;
  }
  EXPECT_GE(succeeded, 1);
  EXPECT_GE(cancelled, 10);  // most never ran
}

TEST_F(StudyServer, ARestartResumesTheStudyWithoutRerunningFinishedChildren) {
  StartServer(1);
  const int n = 24;
  absl::StatusOr<v1::Job> job = Submit(Study(R"("sweep": [{"field": "ga.mutation", "values": [0.5, 1.0]}], "repeats": 12)"));
  ASSERT_TRUE(job.ok()) << job.status();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (CountState(job->id(), 4, v1::SUCCEEDED) < 4 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  server_->Kill(SIGKILL);  // a crash: no drain, no requeue bookkeeping
  StartServer(1);
  std::map<std::string, v1::Job> finished;
  for (int i = 0; i < n; ++i) {
    const v1::Job c = Get(StudyChildId(job->id(), i));
    if (c.state() == v1::SUCCEEDED) finished[c.id()] = c;
  }
  ASSERT_GE(finished.size(), 4u);
  ASSERT_LT(finished.size(), static_cast<size_t>(n)) << "the study ended before the kill; make it longer";
  const v1::Job done = WaitForEnd(job->id());
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message();
  const v1::JobResult result = Result(job->id());
  EXPECT_EQ(result.study().succeeded(), static_cast<uint32_t>(n));
  for (const auto& [id, before] : finished) {
    const v1::Job after = Get(id);
    EXPECT_EQ(after.start_time_ms(), before.start_time_ms()) << id << " ran again";
    EXPECT_EQ(after.end_time_ms(), before.end_time_ms()) << id << " ran again";
  }
  // The restarted server ran only the unfinished children.
  const std::string log = server_->Stderr();
  for (const auto& [id, before] : finished) {
    EXPECT_EQ(log.find("[job=" + id + " stage=explore] running"), std::string::npos) << id;
  }
  int reran = 0;
  for (int i = 0; i < n; ++i) {
    reran += log.find("[job=" + StudyChildId(job->id(), i) + " stage=explore] running") != std::string::npos;
  }
  EXPECT_EQ(reran, n - static_cast<int>(finished.size()));
}

}  // namespace
}  // namespace gaga
