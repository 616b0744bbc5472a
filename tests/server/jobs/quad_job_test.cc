// Quadrupedal jobs through the real in-process service (JobManager, the gRPC
// JobService on a loopback port, a real SQLite file): a small dog walk
// succeeds with kind "quad" and a filled QuadResult; a second job that changes
// only quad.ipsilateral_phase is served every space from the stage cache; bad
// quadrupedal input is INVALID_ARGUMENT naming the field.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>

#include "common/rich_status.h"
#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "tests/server/in_process_server.h"
#include "tests/server/temp_dir_test.h"

namespace gaga {
namespace {

// A small dog walk: 8 deg sampling (the trunk constraint takes about a second
// on 2 cores there), a short GA, 60 frames.
std::string DogQuadJob(const std::string& quad) {
  return R"({"model": "dog", "explore": {"angular_resolution_deg": 8},
             "ga": {"population": 150, "iterations": 200, "seed": 1},
             "animate": {"frames_per_cycle": 60}, "quad": )" +
         quad + "}";
}

// The stages whose outputs are cached spaces.
const char* const kSpaceStages[] = {"explore",       "explore_fore",  "organize",
                                    "organize_fore", "explore_trunk", "trunk_constraint"};


class QuadJobTest : public testing::TempDirTest {};

const v1::StageTiming* Stage(const v1::Job& job, const std::string& name) {
  for (const auto& s : job.stages())
    if (s.stage() == name) return &s;
  return nullptr;
}

TEST_F(QuadJobTest, ADogWalkSucceedsAndAPhaseChangeReusesEverySpace) {
  testing::InProcessServer service(Db(), /*workers=*/1, /*max_queue=*/256);
  v1::Job job;
  ASSERT_TRUE(service.Submit(DogQuadJob("{}"), &job).ok());
  const v1::Job done = service.WaitForEnd(job.id());
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message();
  for (const char* stage : kSpaceStages) {
    const v1::StageTiming* s = Stage(done, stage);
    ASSERT_NE(s, nullptr) << stage;
    EXPECT_FALSE(s->cached()) << stage;  // a fresh database computes everything
  }
  const v1::JobResult r = service.Result(job.id());
  EXPECT_EQ(r.kind(), "quad");
  EXPECT_EQ(r.model(), "dog");
  ASSERT_TRUE(r.has_quad());
  const v1::QuadResult& q = r.quad();
  // Both systems explored and organized, each with its own cache key.
  EXPECT_GT(r.explore().sample_count(), 0u);
  EXPECT_GT(q.fore_explore().sample_count(), 0u);
  EXPECT_EQ(r.explore().cache_key().size(), 64u);
  EXPECT_EQ(q.fore_explore().cache_key().size(), 64u);
  EXPECT_NE(r.explore().cache_key(), q.fore_explore().cache_key());
  EXPECT_NE(r.organize().cache_key(), q.fore_organize().cache_key());
  // The trunk constraint: the default 21 x 21 samples, the resolved rule,
  // counts that only shrink and stay non-empty.
  EXPECT_EQ(q.trunk().samples(), 441u);
  EXPECT_DOUBLE_EQ(q.trunk().tolerance_deg(), 8.0);  // default: the angular resolution
  EXPECT_GT(q.trunk().box_cm(), 0.0);
  EXPECT_GT(q.trunk().hind_after(), 0u);
  EXPECT_LE(q.trunk().hind_after(), q.trunk().hind_before());
  EXPECT_GT(q.trunk().fore_after(), 0u);
  EXPECT_LE(q.trunk().fore_after(), q.trunk().fore_before());
  EXPECT_EQ(q.trunk().cache_key().size(), 64u);
  // Both gaits: the hind in gait, the fore in quad.fore_gait; the combined
  // fitness is 1 / (1 + e_hind + e_fore).
  EXPECT_GT(r.gait().fitness(), 0.0);
  EXPECT_NEAR(r.gait().fitness(), 1.0 / (1.0 + r.gait().error_terms().total() + q.fore_gait().error_terms().total()),
              1e-12);
  EXPECT_EQ(q.fore_gait().frames(), 60u);
  EXPECT_GT(q.fore_gait().trackway().stride_cm(), 0.0);
  EXPECT_GT(r.gait().trackway().stride_cm(), 0.0);
  EXPECT_DOUBLE_EQ(q.ipsilateral_phase(), 0.5);
  EXPECT_DOUBLE_EQ(q.pose_grid(), 0.5);  // the default
  EXPECT_GT(q.memoised_lists(), 0u);
  EXPECT_GT(q.trunk_observables().length_change_cm(), 0.0);
  // The four-limb animation export: five chains.
  google::protobuf::Struct doc;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(service.Export(job.id(), "animation.json"), &doc).ok());
  EXPECT_EQ(doc.fields().at("kind").string_value(), "quad");
  const auto& chains = doc.fields().at("chains").list_value().values();
  ASSERT_EQ(chains.size(), 5);
  const char* names[] = {"hind_right", "hind_left", "fore_right", "fore_left", "trunk"};
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(chains[i].struct_value().fields().at("name").string_value(), names[i]);
    EXPECT_EQ(chains[i].struct_value().fields().at("positions_cm").list_value().values_size(), 60);
  }
  EXPECT_EQ(service.Export(job.id(), "animation.bvh").rfind("HIERARCHY\nROOT hind_root", 0), 0u);
  EXPECT_EQ(service.Export(job.id(), "trackway.svg").rfind("<svg", 0), 0u);

  // Only the ipsilateral phase differs: every space comes from the cache
  // under the same keys, and the walk is at the new phase.
  v1::Job second;
  ASSERT_TRUE(service.Submit(DogQuadJob(R"({"ipsilateral_phase": 0.3})"), &second).ok());
  const v1::Job second_done = service.WaitForEnd(second.id());
  ASSERT_EQ(second_done.state(), v1::SUCCEEDED) << second_done.error().message();
  for (const char* stage : kSpaceStages) {
    const v1::StageTiming* s = Stage(second_done, stage);
    ASSERT_NE(s, nullptr) << stage;
    EXPECT_TRUE(s->cached()) << stage;
  }
  const v1::StageTiming* path = Stage(second_done, "find_path");
  ASSERT_NE(path, nullptr);
  EXPECT_FALSE(path->cached());
  const v1::JobResult r2 = service.Result(second.id());
  EXPECT_EQ(r2.kind(), "quad");
  EXPECT_DOUBLE_EQ(r2.quad().ipsilateral_phase(), 0.3);
  EXPECT_EQ(r2.explore().cache_key(), r.explore().cache_key());
  EXPECT_EQ(r2.quad().fore_explore().cache_key(), q.fore_explore().cache_key());
  EXPECT_EQ(r2.organize().cache_key(), r.organize().cache_key());
  EXPECT_EQ(r2.quad().fore_organize().cache_key(), q.fore_organize().cache_key());
  EXPECT_EQ(r2.quad().trunk().cache_key(), q.trunk().cache_key());
  // The cached constraint reports the same counts.
  EXPECT_EQ(r2.quad().trunk().hind_after(), q.trunk().hind_after());
  EXPECT_EQ(r2.quad().trunk().fore_after(), q.trunk().fore_after());
  EXPECT_GT(r2.gait().fitness(), 0.0);
  EXPECT_EQ(q.reused_lists(), 0u);
  EXPECT_EQ(r2.quad().reused_lists(), 0u);  // another phase: other lists

  // The first job again (a repeat of a study point, say): it starts from the
  // first job's fore lists and finds the same gait, bit for bit.
  v1::Job third;
  ASSERT_TRUE(service.Submit(DogQuadJob("{}"), &third).ok());
  const v1::Job third_done = service.WaitForEnd(third.id());
  ASSERT_EQ(third_done.state(), v1::SUCCEEDED) << third_done.error().message();
  const v1::JobResult r3 = service.Result(third.id());
  // It imports the first job's lists: its GA's and those its optimum search
  // added (so at least the GA's), and computes none.
  EXPECT_GE(r3.quad().reused_lists(), q.memoised_lists());
  EXPECT_EQ(r3.quad().memoised_lists(), 0u);  // the same seed visits the same lists
  EXPECT_EQ(r3.gait().fitness(), r.gait().fitness());
  EXPECT_EQ(r3.gait().best_iteration(), r.gait().best_iteration());
  auto untimed = [](v1::GaitResult g) {
    g.clear_find_path_seconds();
    g.clear_optimum_seconds();
    g.clear_animate_seconds();
    return g.SerializeAsString();
  };
  EXPECT_EQ(untimed(r3.gait()), untimed(r.gait()));
  EXPECT_EQ(untimed(r3.quad().fore_gait()), untimed(q.fore_gait()));

  // The second job's phase with exact lists (no pose grid): the spaces are
  // cached, the lists are not the grid's (another list key).
  v1::Job fourth;
  ASSERT_TRUE(service.Submit(DogQuadJob(R"({"ipsilateral_phase": 0.3, "pose_grid": 0})"), &fourth).ok());
  const v1::Job fourth_done = service.WaitForEnd(fourth.id());
  ASSERT_EQ(fourth_done.state(), v1::SUCCEEDED) << fourth_done.error().message();
  const v1::JobResult r4 = service.Result(fourth.id());
  EXPECT_DOUBLE_EQ(r4.quad().pose_grid(), 0.0);
  EXPECT_EQ(r4.quad().reused_lists(), 0u);
  EXPECT_GT(r4.quad().memoised_lists(), 0u);
  EXPECT_EQ(r4.quad().trunk().cache_key(), q.trunk().cache_key());
  EXPECT_GT(r4.gait().fitness(), 0.0);
}

TEST_F(QuadJobTest, BadQuadrupedalInputIsInvalidArgumentNamingTheField) {
  testing::InProcessServer service(Db(), /*workers=*/1, /*max_queue=*/256);
  auto expect_violation = [&](const std::string& json, const std::string& field) {
    SCOPED_TRACE(json);
    v1::Job job;
    const grpc::Status s = service.Submit(json, &job);
    ASSERT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
    v1::BadRequest details;
    for (const v1::FieldViolation& v : ViolationsFromGrpcStatus(s)) *details.add_field_violations() = v;  // the rich error model
    bool named = false;
    for (const auto& v : details.field_violations()) named |= v.field() == field;
    EXPECT_TRUE(named) << "no violation for " << field << " in: " << s.error_message();
    EXPECT_NE(s.error_message().find(field), std::string::npos) << s.error_message();
  };
  expect_violation(DogQuadJob(R"({"ipsilateral_phase": 1.5})"), "quad.ipsilateral_phase");
  expect_violation(DogQuadJob(R"({"ipsilateral_phase": -0.25})"), "quad.ipsilateral_phase");
  expect_violation(DogQuadJob(R"({"pose_grid": 1.5})"), "quad.pose_grid");
  expect_violation(DogQuadJob(R"({"pose_grid": -0.1})"), "quad.pose_grid");
  expect_violation(R"({"model": "tyrannosaurus", "quad": {}})", "quad");
  expect_violation(R"({"model": "dog", "limb": "hind", "quad": {}})", "limb");
  expect_violation(DogQuadJob(R"({"trunk_tolerance_deg": 50})"), "quad.trunk_tolerance_deg");
  expect_violation(DogQuadJob(R"({"trunk_mediolateral_samples": 0})"), "quad.trunk_mediolateral_samples");
  expect_violation(DogQuadJob(R"({"fore": {"duty_factor": 0.4}})"), "quad.fore.duty_factor");
  // The server keeps working: a valid quadrupedal spec is accepted.
  v1::Job ok;
  EXPECT_TRUE(service.Submit(DogQuadJob(R"({"ipsilateral_phase": 0.0})"), &ok).ok());
  EXPECT_EQ(service.WaitForEnd(ok.id()).state(), v1::SUCCEEDED);
}

}  // namespace
}  // namespace gaga
