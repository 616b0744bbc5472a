// The gRPC JobService against a real server on a loopback port and a real
// SQLite file: submit, watch, results and exports, cache reuse, errors with
// field violations, idempotency, pagination, cancellation, restart, and the
// gaga CLI end to end.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "server/grpc_service.h"
#include "server/job_manager.h"

namespace gaga {
namespace {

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

class Server {
 public:
  explicit Server(std::string db, int workers = 1) : db_(std::move(db)) { Start(workers); }
  ~Server() { Stop(); }

  void Start(int workers) {
    cache_ = *StageCache::Open(db_);
    store_ = *JobStore::Open(db_);
    JobManagerOptions o;
    o.workers = workers;
    o.threads_per_job = 2;
    o.max_queue = 8;
    jobs_ = *JobManager::Create(store_.get(), cache_.get(), o);
    if (workers > 0) jobs_->Start();
    service_ = std::make_unique<JobServiceImpl>(jobs_.get());
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    b.RegisterService(service_.get());
    server_ = b.BuildAndStart();
    stub_ = v1::JobService::NewStub(grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
  }
  void Stop() {
    if (!server_) return;
    jobs_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    server_.reset();
    service_.reset();
    jobs_.reset();
    store_.reset();
    cache_.reset();
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  v1::JobService::Stub& stub() { return *stub_; }
  JobManager& jobs() { return *jobs_; }

  grpc::Status Submit(const std::string& json, v1::Job* job, const std::string& request_id = "") {
    grpc::ClientContext ctx;
    v1::SubmitJobRequest req;
    *req.mutable_spec() = Spec(json);
    req.set_request_id(request_id);
    return stub_->SubmitJob(&ctx, req, job);
  }
  // Follows WatchJob to the end; returns the last job seen.
  v1::Job WaitForEnd(const std::string& id) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    v1::WatchJobRequest req;
    req.set_id(id);
    auto reader = stub_->WatchJob(&ctx, req);
    v1::Job job, last;
    while (reader->Read(&job)) last = job;
    EXPECT_TRUE(reader->Finish().ok());
    return last;
  }

 private:
  std::string db_;
  int port_ = 0;
  std::unique_ptr<StageCache> cache_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<JobManager> jobs_;
  std::unique_ptr<JobServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::JobService::Stub> stub_;
};

class ServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("gaga_service_test_" + std::to_string(::getpid()) + "_" +
                                                     ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Db() const { return (dir_ / "gaga.db").string(); }
  std::filesystem::path dir_;
};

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
  ASSERT_TRUE(details.ParseFromString(s.error_details()));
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
  server.Start(1);
  grpc::ClientContext ctx;
  v1::DeleteJobRequest del;
  del.set_id(id);
  v1::DeleteJobResponse resp;
  EXPECT_TRUE(server.stub().DeleteJob(&ctx, del, &resp).ok());
  grpc::ClientContext ctx2;
  EXPECT_EQ(server.stub().DeleteJob(&ctx2, del, &resp).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceTest, TheGagaCliSubmitsWaitsAndFetchesExports) {
  Server server(Db());
  const std::string spec = (dir_ / "spec.json").string();
  std::FILE* f = std::fopen(spec.c_str(), "w");
  std::fputs(kSmallJob, f);
  std::fclose(f);
  const std::string cli = GAGA_CLIENT_BIN;
  const std::string out = (dir_ / "out.txt").string();
  const std::string cmd = cli + " submit " + spec + " --wait --server " + server.address() + " > " + out + " 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream in(out);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("SUCCEEDED"), std::string::npos) << text;
  const std::string id = text.substr(text.find("submitted ") + 10, 16);
  const std::string bvh = (dir_ / "a.bvh").string();
  EXPECT_EQ(std::system((cli + " result " + id + " --export animation.bvh -o " + bvh + " --server " + server.address())
                            .c_str()),
            0);
  EXPECT_GT(std::filesystem::file_size(bvh), 1000u);
  // A usage error and a server error have distinct exit codes.
  EXPECT_EQ(WEXITSTATUS(std::system((cli + " get > /dev/null 2>&1").c_str())), 2);
  EXPECT_EQ(WEXITSTATUS(std::system((cli + " get nope --server " + server.address() + " > /dev/null 2>&1").c_str())), 3);
}

}  // namespace
}  // namespace gaga
