// The gRPC services against a real server on a loopback port and a real
// SQLite file: submit, watch, results and exports, cache reuse, computing a
// shared stage once, errors with field violations, idempotency, pagination,
// cancellation, restart, model upload and delete, 20 concurrent clients, and
// the gaga CLI end to end.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "common/rich_status.h"
#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "server/api/grpc_service.h"
#include "server/jobs/job_manager.h"
#include "storage/model_store.h"
#include "tests/server/in_process_server.h"
#include "tests/server/server_process.h"
#include "tests/server/source_file.h"
#include "tests/server/temp_dir_test.h"

namespace gaga {
namespace {

using Server = testing::InProcessServer;
using testing::ReadSource;
using testing::RenamedTyrannosaurus;
using testing::ReplaceFirst;

// Stages poll the cancel flag every block, chunk or GA iteration (~ms); the
// bound adds the watch stream's wake-up and the final SQLite write.
constexpr double kCancelLatencySeconds = 0.5;

// A small, fast Tyrannosaurus job (8 deg sampling, a short GA).
constexpr char kSmallJob[] = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                 "ga": {"population": 200, "iterations": 300, "seed": 1}})";

v1::JobSpec Spec(const std::string& json) {
  v1::JobSpec spec;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &spec).ok());
  return spec;
}

class ServiceTest : public testing::TempDirTest {};

bool Cached(const v1::Job& j, const std::string& stage) {
  for (const auto& s : j.stages())
    if (s.stage() == stage) return s.cached();
  return false;
}

TEST_F(ServiceTest, SubmitWatchResultExportAndCacheReuse) {
  Server server(Db());
  v1::Job job;
  ASSERT_TRUE(server.Submit(kSmallJob, &job).ok());
  EXPECT_EQ(job.state(), v1::PENDING);
  EXPECT_EQ(job.name(), "jobs/" + job.id());
  const v1::Job done = server.WaitForEnd(job.id());
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message();
  EXPECT_DOUBLE_EQ(done.progress().fraction(), 1.0);
  EXPECT_GT(done.end_time_ms(), 0);
  EXPECT_FALSE(Cached(done, "explore"));

  grpc::ClientContext ctx;
  v1::GetJobResultRequest rr;
  rr.set_id(job.id());
  v1::JobResult result;
  ASSERT_TRUE(server.stub().GetJobResult(&ctx, rr, &result).ok());
  EXPECT_GT(result.gait().fitness(), 0);
  grpc::ClientContext ctx2;
  v1::GetExportRequest er;
  er.set_id(job.id());
  er.set_name("animation.bvh");
  v1::Export bvh;
  ASSERT_TRUE(server.stub().GetExport(&ctx2, er, &bvh).ok());
  EXPECT_EQ(bvh.data().rfind("HIERARCHY", 0), 0u);
  // animation.json is valid JSON for the dashboard: one position array per
  // frame per chain, each with 3 numbers per point.
  grpc::ClientContext ctx3;
  er.set_name("animation.json");
  v1::Export anim;
  ASSERT_TRUE(server.stub().GetExport(&ctx3, er, &anim).ok());
  google::protobuf::Struct doc;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(anim.data(), &doc).ok());
  const auto& fields = doc.fields();
  EXPECT_EQ(fields.at("format").string_value(), "gaga-animation");
  const int frames = static_cast<int>(fields.at("frames").number_value());
  EXPECT_EQ(frames, static_cast<int>(result.gait().frames()));
  const auto& chains = fields.at("chains").list_value().values();
  ASSERT_EQ(chains.size(), 2);
  for (const auto& c : chains) {
    const auto& cf = c.struct_value().fields();
    const int points = cf.at("points").list_value().values_size();
    ASSERT_EQ(cf.at("positions_cm").list_value().values_size(), frames);
    EXPECT_EQ(cf.at("positions_cm").list_value().values(0).list_value().values_size(), 3 * points);
  }
  EXPECT_EQ(result.explore().cache_key().size(), 64u);
  EXPECT_EQ(result.organize().cache_key().size(), 64u);

  // Only a GA parameter differs: both spaces come from the cache, and the
  // stages that were cached took no compute (organize is read, not rerun).
  v1::Job second;
  ASSERT_TRUE(server.Submit(R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                               "ga": {"population": 200, "iterations": 300, "seed": 2}})",
                            &second)
                  .ok());
  const v1::Job second_done = server.WaitForEnd(second.id());
  ASSERT_EQ(second_done.state(), v1::SUCCEEDED);
  EXPECT_TRUE(Cached(second_done, "explore"));
  EXPECT_TRUE(Cached(second_done, "organize"));
}

TEST_F(ServiceTest, BadInputGetsPreciseErrorsAndTheServerKeepsWorking) {
  Server server(Db());
  v1::Job job;
  grpc::Status s = server.Submit(R"({"model": "dog", "organize": {"duty_factor": 0.4, "box_count": 1}})", &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::BadRequest details;
  for (const v1::FieldViolation& v : ViolationsFromGrpcStatus(s)) *details.add_field_violations() = v;  // the rich error model
  ASSERT_EQ(details.field_violations_size(), 2);
  EXPECT_EQ(details.field_violations(0).field(), "organize.duty_factor");
  EXPECT_EQ(details.field_violations(1).field(), "organize.box_count");
  EXPECT_EQ(server.Submit(R"({"model": "stegosaurus"})", &job).error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(server.Submit(R"({"model": "../models/dog.textproto"})", &job).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  grpc::ClientContext ctx;
  v1::GetJobRequest g;
  g.set_id("nope");
  EXPECT_EQ(server.stub().GetJob(&ctx, g, &job).error_code(), grpc::StatusCode::NOT_FOUND);
  // Still serving.
  ASSERT_TRUE(server.Submit(kSmallJob, &job).ok());
  EXPECT_EQ(server.WaitForEnd(job.id()).state(), v1::SUCCEEDED);
}

TEST_F(ServiceTest, IdempotentSubmitAndPaginationWithoutLossOrDuplicates) {
  Server server(Db(), /*workers=*/0);  // nothing runs: jobs stay PENDING
  v1::Job a, b;
  ASSERT_TRUE(server.Submit(kSmallJob, &a, "req-1").ok());
  ASSERT_TRUE(server.Submit(kSmallJob, &b, "req-1").ok());
  EXPECT_EQ(a.id(), b.id());
  std::set<std::string> ids{a.id()};
  for (int i = 0; i < 4; ++i) {
    v1::Job j;
    ASSERT_TRUE(server.Submit(kSmallJob, &j).ok());
    ids.insert(j.id());
  }
  std::set<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    grpc::ClientContext ctx;
    v1::ListJobsRequest req;
    req.set_page_size(2);
    req.set_page_token(token);
    v1::ListJobsResponse resp;
    ASSERT_TRUE(server.stub().ListJobs(&ctx, req, &resp).ok());
    for (const auto& j : resp.jobs()) EXPECT_TRUE(seen.insert(j.id()).second) << "duplicate " << j.id();
    token = resp.next_page_token();
    ++pages;
  } while (!token.empty() && pages < 10);
  EXPECT_EQ(seen, ids);
  EXPECT_EQ(pages, 3);
  // The queue is bounded (max_queue 8): the ninth pending job is refused.
  grpc::Status last;
  for (int i = 0; i < 5; ++i) {
    v1::Job j;
    last = server.Submit(kSmallJob, &j);
  }
  EXPECT_EQ(last.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(ServiceTest, CancelARunningJobEndsCancelledAndStaysListed) {
  Server server(Db());
  v1::Job job;
  // A large job: the Apatosaurus forelimb at 5 deg spends seconds in Organize Space.
  ASSERT_TRUE(server.Submit(R"({"model": "apatosaurus", "limb": "fore", "explore": {"angular_resolution_deg": 5}})",
                            &job)
                  .ok());
  // Cancel inside a stage's computation (Organize Space), not during the
  // one-piece write of the 250 MB explored space into the cache.
  for (int i = 0; i < 1000; ++i) {
    const v1::Job now = *server.jobs().Get(job.id());
    if (now.progress().stage() == "organize" && now.progress().fraction() > 0.16) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const auto t0 = std::chrono::steady_clock::now();
  grpc::ClientContext ctx;
  v1::CancelJobRequest req;
  req.set_id(job.id());
  v1::Job cancelled;
  ASSERT_TRUE(server.stub().CancelJob(&ctx, req, &cancelled).ok());
  const v1::Job end = server.WaitForEnd(job.id());
  const double latency = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("  cancel took effect in %.3f s (stage %s)\n", latency, end.progress().stage().c_str());
  EXPECT_EQ(end.state(), v1::CANCELLED);
  EXPECT_LT(latency, kCancelLatencySeconds);
  EXPECT_EQ(server.jobs().Get(job.id())->state(), v1::CANCELLED);
  // Cancelling again is an illegal transition.
  grpc::ClientContext ctx2;
  EXPECT_EQ(server.stub().CancelJob(&ctx2, req, &cancelled).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(ServiceTest, ATokenIsRequiredForMutatingRpcsWhenConfigured) {
  auto cache = *StageCache::Open(Db());
  auto store = *JobStore::Open(Db());
  auto jobs = *JobManager::Create(store.get(), cache.get(), {});
  JobServiceImpl service(jobs.get(), "s3cret");
  grpc::ServerBuilder b;
  int port = 0;
  b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  b.RegisterService(&service);
  auto server = b.BuildAndStart();
  auto stub = v1::JobService::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  v1::SubmitJobRequest req;
  *req.mutable_spec() = Spec(kSmallJob);
  v1::Job job;
  grpc::ClientContext anonymous;
  EXPECT_EQ(stub->SubmitJob(&anonymous, req, &job).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  grpc::ClientContext authed;
  authed.AddMetadata("authorization", "Bearer s3cret");
  ASSERT_TRUE(stub->SubmitJob(&authed, req, &job).ok());
  grpc::ClientContext read;
  v1::GetJobRequest g;
  g.set_id(job.id());
  EXPECT_TRUE(stub->GetJob(&read, g, &job).ok());  // reads stay open
  jobs->Shutdown();
  server->Shutdown();
}

TEST_F(ServiceTest, AJobQueuedWhenTheServerStopsRunsAfterRestart) {
  std::string id;
  {
    Server server(Db(), /*workers=*/0);
    v1::Job job;
    ASSERT_TRUE(server.Submit(kSmallJob, &job).ok());
    id = job.id();
  }  // the server goes away with the job still pending (recorded before the submit returned)
  Server server(Db());
  const v1::Job done = server.WaitForEnd(id);
  EXPECT_EQ(done.state(), v1::SUCCEEDED);
  // Finished jobs survive restarts and can be deleted.
  server.Stop();
  server.Start(1, true);
  grpc::ClientContext ctx;
  v1::DeleteJobRequest del;
  del.set_id(id);
  v1::DeleteJobResponse resp;
  EXPECT_TRUE(server.stub().DeleteJob(&ctx, del, &resp).ok());
  grpc::ClientContext ctx2;
  EXPECT_EQ(server.stub().DeleteJob(&ctx2, del, &resp).error_code(), grpc::StatusCode::NOT_FOUND);
}

void WriteText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

TEST_F(ServiceTest, ModelServiceUploadsListsGetsDeletesAndJobsRunOnUploadedModels) {
  Server server(Db());
  auto models = server.model_stub();
  const std::string rex = RenamedTyrannosaurus("my_rex");
  v1::UploadModelRequest up;
  up.set_content(rex);
  v1::ModelSummary summary;
  {
    grpc::ClientContext ctx;
    ASSERT_TRUE(models->UploadModel(&ctx, up, &summary).ok());
  }
  EXPECT_EQ(summary.name(), "my_rex");
  EXPECT_FALSE(summary.builtin());
  EXPECT_EQ(summary.sha256(), Sha256Hex(rex));  // stored under the content hash
  EXPECT_EQ(summary.fdof_counts(0), 7u);

  // Listed (built-ins first, marked so), and got by name and by hash.
  {
    grpc::ClientContext ctx;
    v1::ListModelsResponse list;
    ASSERT_TRUE(models->ListModels(&ctx, {}, &list).ok());
    ASSERT_EQ(list.models_size(), 6);
    for (int i = 0; i < 5; ++i) EXPECT_TRUE(list.models(i).builtin()) << list.models(i).name();
    EXPECT_EQ(list.models(5).name(), "my_rex");
    EXPECT_EQ(list.models(5).sha256(), summary.sha256());
    EXPECT_EQ(list.models(4).sha256(), Sha256Hex(ReadSource("models/tyrannosaurus.textproto")));
  }
  for (const std::string& key : {std::string("my_rex"), summary.sha256()}) {
    grpc::ClientContext ctx;
    v1::GetModelRequest g;
    g.set_name(key);
    v1::ModelResource m;
    ASSERT_TRUE(models->GetModel(&ctx, g, &m).ok()) << key;
    EXPECT_EQ(m.summary().name(), "my_rex");
    EXPECT_EQ(m.model().hind().joints_size(), 5);
  }

  // A job names the uploaded model; it runs through the same resolution.
  v1::Job job;
  ASSERT_TRUE(server.Submit(R"({"model": "my_rex", "explore": {"angular_resolution_deg": 8},
                               "ga": {"population": 200, "iterations": 300}})",
                            &job)
                  .ok());
  const v1::Job done = server.WaitForEnd(job.id());
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message();
  EXPECT_EQ(done.model(), "my_rex");

  // An invalid file: INVALID_ARGUMENT with one violation per problem, each
  // with the model field, the line and the column.
  std::string broken = ReplaceFirst(rex, "name: \"my_rex\"", "name: \"my_broken\"");
  broken = ReplaceFirst(broken, "neutral { r_deg: [0, 0, 0] t_cm: [0, 0, 0] }", "neutral { r_deg: [0, 0, 0] t_cm: [0, 0] }");
  const size_t at = broken.find("t_cm: [0, 0] }");
  const int line = 1 + static_cast<int>(std::count(broken.begin(), broken.begin() + static_cast<long>(at), '\n'));
  up.set_content(broken);
  grpc::Status bad;
  {
    grpc::ClientContext ctx;
    bad = models->UploadModel(&ctx, up, &summary);
  }
  ASSERT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::BadRequest details;
  for (const v1::FieldViolation& v : ViolationsFromGrpcStatus(bad)) *details.add_field_violations() = v;  // the rich error model
  ASSERT_EQ(details.field_violations_size(), 1) << bad.error_message();
  EXPECT_EQ(details.field_violations(0).field(), "hind.joints[0].fdofs[0].neutral.t_cm");
  EXPECT_EQ(details.field_violations(0).line(), line);
  EXPECT_GT(details.field_violations(0).column(), 0);
  EXPECT_NE(details.field_violations(0).description().find("3 values"), std::string::npos);

  // Delete: a built-in is FAILED_PRECONDITION, an unknown name NOT_FOUND.
  auto del = [&](const std::string& name) {
    grpc::ClientContext ctx;
    v1::DeleteModelRequest r;
    r.set_name(name);
    v1::DeleteModelResponse resp;
    return models->DeleteModel(&ctx, r, &resp).error_code();
  };
  EXPECT_EQ(del("tyrannosaurus"), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(del("my_broken"), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(del(summary.sha256()), grpc::StatusCode::OK);
  EXPECT_EQ(del("my_rex"), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(server.Submit(R"({"model": "my_rex"})", &job).error_code(), grpc::StatusCode::NOT_FOUND);
}

// Cache statistics of one stage.
StageCounters Counters(StageCache& cache, const std::string& stage) {
  absl::StatusOr<std::map<std::string, StageCounters>> stats = cache.Stats();
  EXPECT_TRUE(stats.ok());
  return stats.ok() && stats->contains(stage) ? stats->at(stage) : StageCounters{};
}

// `spec_format` (a JSON job spec with one %d for the GA seed) with `seed`.
std::string WithSeed(const char* spec_format, int seed) {
  char spec[512];
  std::snprintf(spec, sizeof spec, spec_format, seed);
  return spec;
}

// Two jobs with the same spaces (only the GA seed differs) start together:
// one computes each space, the other waits for it and is served it: from the
// server's memory, where the computing job keeps it before letting go of it,
// or (were it over the memory budget) from the SQLite stage cache.
TEST_F(ServiceTest, TwoJobsNeedingTheSameSpacesAtOnceComputeEachOnce) {
  Server server(Db(), /*workers=*/2, /*max_queue=*/8, /*start_workers=*/false);
  // 5 deg: 2.75 M samples, long enough (compute + a 66 MB write) for the two to overlap.
  const char* kSpec = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 5},
                          "ga": {"population": 200, "iterations": 300, "seed": %d}})";
  v1::Job a, b;
  ASSERT_TRUE(server.Submit(WithSeed(kSpec, 1), &a).ok());
  ASSERT_TRUE(server.Submit(WithSeed(kSpec, 2), &b).ok());
  server.jobs().Start();  // both queued: the two workers take them at once
  const v1::Job da = server.WaitForEnd(a.id()), db = server.WaitForEnd(b.id());
  ASSERT_EQ(da.state(), v1::SUCCEEDED) << da.error().message();
  ASSERT_EQ(db.state(), v1::SUCCEEDED) << db.error().message();
  // They ran at the same time.
  EXPECT_LT(std::max(da.start_time_ms(), db.start_time_ms()), std::min(da.end_time_ms(), db.end_time_ms()));
  for (const char* stage : {"explore", "organize"}) {
    EXPECT_NE(Cached(da, stage), Cached(db, stage)) << stage << ": exactly one job computed it";
    const StageCounters c = Counters(server.cache(), stage);
    EXPECT_EQ(c.misses, 1) << stage << " was computed more than once";
    EXPECT_LE(c.hits, 1) << stage << " was read back from SQLite more than once";
    EXPECT_EQ(c.entries, 1) << stage;
  }
}

// A job waiting for another job's stage output still honours cancel within 200 ms.
TEST_F(ServiceTest, AJobWaitingForAnotherJobsStageIsCancelledWithin200Ms) {
  Server server(Db(), /*workers=*/2, /*max_queue=*/8, /*start_workers=*/false);
  // The Apatosaurus forelimb at 5 deg: the holder spends about a second
  // computing and writing the 250 MB explored space.
  const char* kSpec = R"({"model": "apatosaurus", "limb": "fore", "explore": {"angular_resolution_deg": 5},
                          "ga": {"population": 200, "iterations": 300, "seed": %d}})";
  v1::Job holder, waiter;
  ASSERT_TRUE(server.Submit(WithSeed(kSpec, 1), &holder).ok());
  ASSERT_TRUE(server.Submit(WithSeed(kSpec, 2), &waiter).ok());
  server.jobs().Start();
  // Whichever of the two waits is the one to cancel.
  std::string waiting_id, other_id;
  for (int i = 0; i < 2000 && waiting_id.empty(); ++i) {
    for (const auto& [id, other] : {std::pair{holder.id(), waiter.id()}, std::pair{waiter.id(), holder.id()}}) {
      const v1::Job now = *server.jobs().Get(id);
      if (now.progress().detail().find("waiting for job " + other) != std::string::npos) {
        waiting_id = id;
        other_id = other;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ASSERT_FALSE(waiting_id.empty()) << "neither job waited for the other";
  // Until the holder has explored its space (it is writing it into SQLite,
  // or is on to Organize Space): the cancel must not wait for either.
  for (const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
       std::chrono::steady_clock::now() < deadline;) {
    const v1::Job now = *server.jobs().Get(other_id);
    if (now.state() != v1::RUNNING || now.progress().stage() != "explore" || now.progress().fraction() >= 1.0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(server.jobs().Cancel(waiting_id).ok());
  v1::Job end;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(5)) {
    end = *server.jobs().Get(waiting_id);
    if (end.state() == v1::CANCELLED || end.state() == v1::SUCCEEDED || end.state() == v1::FAILED) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  const double latency = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("  the waiting job was cancelled in %.3f s\n", latency);
  EXPECT_EQ(end.state(), v1::CANCELLED);
  EXPECT_LT(latency, 0.2);
  // The other job was not disturbed: it is still running (or done).
  const v1::JobState other_state = server.jobs().Get(other_id)->state();
  EXPECT_TRUE(other_state == v1::RUNNING || other_state == v1::SUCCEEDED) << v1::JobState_Name(other_state);
  (void)server.jobs().Cancel(other_id);
  server.WaitForEnd(other_id);
}

// 20 clients, each on its own channel and thread, submit at the same moment
// and poll until their jobs end. Every job is there exactly once; a
// request_id shared by all 20 yields one job.
TEST_F(ServiceTest, TwentyConcurrentClientsSubmitAndPollWithoutLossOrDuplicates) {
  Server server(Db(), /*workers=*/2, /*max_queue=*/256);
  constexpr int kClients = 20, kJobsEach = 2;
  struct ClientResult {
    std::string shared_id;
    std::vector<std::string> ids;
    std::vector<std::string> resubmitted_ids;  // the same request_id again
    std::vector<v1::JobState> final_states;
    std::string error;
  };
  std::vector<ClientResult> results(kClients);
  std::atomic<int> ready{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < kClients; ++c) {
    clients.emplace_back([&, c] {
      ClientResult& r = results[c];
      auto stub = v1::JobService::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
      auto submit = [&](const std::string& json, const std::string& request_id, std::string* id) {
        grpc::ClientContext ctx;
        v1::SubmitJobRequest req;
        *req.mutable_spec() = Spec(json);
        req.set_request_id(request_id);
        v1::Job job;
        const grpc::Status s = stub->SubmitJob(&ctx, req, &job);
        if (!s.ok()) r.error = s.error_message();
        *id = job.id();
      };
      ++ready;
      while (ready.load() < kClients) std::this_thread::yield();  // all submit at once
      submit(kSmallJob, "shared-request", &r.shared_id);
      for (int k = 0; k < kJobsEach; ++k) {
        const std::string spec = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                     "ga": {"population": 100, "iterations": 100, "seed": )" +
                                 std::to_string(1000 + c * kJobsEach + k) + "}}";
        const std::string request_id = "client-" + std::to_string(c) + "-job-" + std::to_string(k);
        std::string id, again;
        submit(spec, request_id, &id);
        submit(spec, request_id, &again);
        r.ids.push_back(id);
        r.resubmitted_ids.push_back(again);
      }
      // Poll every job until it ends (bounded).
      std::vector<std::string> mine = r.ids;
      mine.push_back(r.shared_id);
      for (const std::string& id : mine) {
        v1::Job job;
        for (int i = 0; i < 6000; ++i) {
          grpc::ClientContext ctx;
          v1::GetJobRequest g;
          g.set_id(id);
          if (const grpc::Status s = stub->GetJob(&ctx, g, &job); !s.ok()) {
            r.error = s.error_message();
            break;
          }
          if (job.state() == v1::SUCCEEDED || job.state() == v1::FAILED || job.state() == v1::CANCELLED) break;
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
        r.final_states.push_back(job.state());
      }
    });
  }
  for (std::thread& t : clients) t.join();

  std::set<std::string> all;
  for (const ClientResult& r : results) {
    EXPECT_EQ(r.error, "");
    EXPECT_EQ(r.shared_id, results[0].shared_id) << "one request_id, one job";
    EXPECT_EQ(r.ids, r.resubmitted_ids) << "a repeated request_id returns the original job";
    for (const v1::JobState s : r.final_states) EXPECT_EQ(s, v1::SUCCEEDED);
    for (const std::string& id : r.ids) EXPECT_TRUE(all.insert(id).second) << "duplicate job " << id;
  }
  all.insert(results[0].shared_id);
  EXPECT_EQ(all.size(), static_cast<size_t>(kClients * kJobsEach + 1));
  // The server lists exactly these jobs, each once.
  std::multiset<std::string> listed;
  std::string token;
  do {
    grpc::ClientContext ctx;
    v1::ListJobsRequest req;
    req.set_page_size(7);
    req.set_page_token(token);
    v1::ListJobsResponse resp;
    ASSERT_TRUE(server.stub().ListJobs(&ctx, req, &resp).ok());
    for (const auto& j : resp.jobs()) listed.insert(j.id());
    token = resp.next_page_token();
  } while (!token.empty());
  EXPECT_EQ(std::set<std::string>(listed.begin(), listed.end()), all);
  EXPECT_EQ(listed.size(), all.size());
}

TEST_F(ServiceTest, TheGagaCliEndToEnd) {
  using gaga::testing::RunCommand;
  Server server(Db());
  const std::string cli = std::string(GAGA_CLIENT_BIN) + " --server " + server.address();
  const std::filesystem::path spec = dir_ / "spec.json";
  WriteText(spec, kSmallJob);
  std::string out;

  // submit --wait: progress on stderr, the final job line (id first) on stdout.
  ASSERT_EQ(RunCommand(cli + " submit " + spec.string() + " --wait", &out), 0) << out;
  EXPECT_NE(out.find("SUCCEEDED"), std::string::npos) << out;
  EXPECT_NE(out.find("] 100.0%"), std::string::npos) << "no progress bar: " << out;
  const std::string id = out.substr(out.find("submitted ") + 10, 16);
  ASSERT_EQ(RunCommand(cli + " get " + id, &out), 0);
  EXPECT_EQ(out.rfind(id + "  SUCCEEDED", 0), 0u) << out;
  ASSERT_EQ(RunCommand(cli + " list --json --state SUCCEEDED", &out), 0);
  EXPECT_NE(out.find("\"id\": \"" + id + "\""), std::string::npos) << out;
  // result: the summary, one export, every export.
  ASSERT_EQ(RunCommand(cli + " result " + id + " --summary", &out), 0);
  EXPECT_NE(out.find("gait      fitness"), std::string::npos) << out;
  const std::filesystem::path bvh = dir_ / "a.bvh";
  ASSERT_EQ(RunCommand(cli + " result " + id + " --export animation.bvh -o " + bvh.string(), &out), 0) << out;
  {
    std::ifstream in(bvh);
    std::string first;
    std::getline(in, first);
    EXPECT_EQ(first, "HIERARCHY");
  }
  const std::filesystem::path exports = dir_ / "exports";
  ASSERT_EQ(RunCommand(cli + " result " + id + " --out " + exports.string(), &out), 0) << out;
  for (const char* name : {"result.json", "animation.csv", "animation.bvh", "key_poses.svg", "trackway.svg",
                           "convergence.svg", "space.svg"}) {
    EXPECT_TRUE(std::filesystem::exists(exports / name)) << name;
  }
  EXPECT_EQ(RunCommand(cli + " result " + id + " --export nope.txt", &out), 3);

  // cancel: a finished job cannot be (server error, 3); a pending one can,
  // and watching it then exits 4.
  EXPECT_EQ(RunCommand(cli + " cancel " + id, &out), 3);
  EXPECT_NE(out.find("already ended"), std::string::npos) << out;
  {
    Server idle((dir_ / "idle.db").string(), /*workers=*/0);
    const std::string idle_cli = std::string(GAGA_CLIENT_BIN) + " --server " + idle.address();
    ASSERT_EQ(RunCommand(idle_cli + " submit " + spec.string(), &out), 0);
    const std::string pending = out.substr(0, 16);
    EXPECT_NE(out.find("PENDING"), std::string::npos) << out;
    EXPECT_EQ(RunCommand(idle_cli + " cancel " + pending, &out), 0) << out;
    EXPECT_NE(out.find("CANCELLED"), std::string::npos) << out;
    EXPECT_EQ(RunCommand(idle_cli + " watch " + pending, &out), 4) << out;
    EXPECT_EQ(RunCommand(idle_cli + " delete " + pending, &out), 0) << out;
    EXPECT_EQ(RunCommand(idle_cli + " get " + pending, &out), 3) << out;
  }
  // A job that fails (an empty constrained space) exits 4 and says why.
  const std::filesystem::path failing = dir_ / "fail.json";
  WriteText(failing, R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                         "organize": {"step_length_hip_heights": 5}})");
  EXPECT_EQ(RunCommand(cli + " submit " + failing.string() + " --wait", &out), 4);
  EXPECT_NE(out.find("FAILED_PRECONDITION"), std::string::npos) << out;

  // models: upload (invalid: exit 2 with FILE:LINE:COLUMN; valid), a job on
  // it, delete (twice: the second is NOT_FOUND, 3).
  const std::filesystem::path bad_model = dir_ / "bad.textproto";
  WriteText(bad_model, "name: \"bad\"\nhind {\n  colour: 1\n}\n");
  EXPECT_EQ(RunCommand(cli + " models upload " + bad_model.string(), &out), 2);
  EXPECT_NE(out.find(bad_model.string() + ":3:"), std::string::npos) << out;
  const std::filesystem::path model = dir_ / "rex.textproto";
  WriteText(model, RenamedTyrannosaurus("file_rex"));
  ASSERT_EQ(RunCommand(cli + " models upload " + model.string() + " --name cli_rex", &out), 0) << out;
  EXPECT_NE(out.find("uploaded cli_rex"), std::string::npos) << out;
  ASSERT_EQ(RunCommand(cli + " models list", &out), 0);
  EXPECT_NE(out.find("cli_rex        uploaded"), std::string::npos) << out;
  const std::filesystem::path on_upload = dir_ / "upload_job.json";
  WriteText(on_upload, R"({"model": "cli_rex", "explore": {"angular_resolution_deg": 8},
                           "ga": {"population": 100, "iterations": 100}})");
  EXPECT_EQ(RunCommand(cli + " submit " + on_upload.string() + " --wait", &out), 0) << out;
  EXPECT_EQ(RunCommand(cli + " models delete cli_rex", &out), 0) << out;
  EXPECT_EQ(RunCommand(cli + " models delete cli_rex", &out), 3) << out;
  EXPECT_EQ(RunCommand(cli + " models delete dog", &out), 3) << out;

  // Usage errors (2) and server errors (3) differ.
  EXPECT_EQ(RunCommand(std::string(GAGA_CLIENT_BIN) + " get", &out), 2);
  EXPECT_EQ(RunCommand(cli + " submit " + (dir_ / "missing.json").string(), &out), 2);
  EXPECT_EQ(RunCommand(cli + " get nope", &out), 3);
  EXPECT_EQ(RunCommand(std::string(GAGA_CLIENT_BIN) + " --server 127.0.0.1:1 get " + id, &out), 3);
}


}  // namespace
}  // namespace gaga
