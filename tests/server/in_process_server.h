// Test fixture: the gRPC JobService and ModelService in this process on a
// loopback port (127.0.0.1:0), over a real SQLite file: a StageCache,
// JobStore and ModelStore on it, a ModelRegistry and a JobManager (2 threads
// per job). Stop() shuts everything down (the destructor does too); Start()
// brings it up again on the same file, as a restart does. Blocking client
// calls go through tests/server/job_stub.h. Not thread-safe: one test thread
// drives it (its stubs may be used from several threads).
#ifndef GAGA_TESTS_SERVER_IN_PROCESS_SERVER_H_
#define GAGA_TESTS_SERVER_IN_PROCESS_SERVER_H_

#include <chrono>
#include <memory>
#include <string>
#include <utility>

#include <gtest/gtest.h>

#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "server/api/grpc_service.h"
#include "server/jobs/job_manager.h"
#include "storage/model_store.h"
#include "tests/server/job_stub.h"

namespace gaga::testing {

class InProcessServer {
 public:
  // `workers` 0: nothing runs. `start_workers` false: the caller calls jobs().Start().
  explicit InProcessServer(std::string db, int workers = 1, int max_queue = 8, bool start_workers = true)
      : db_(std::move(db)), max_queue_(max_queue) {
    Start(workers, start_workers);
  }
  ~InProcessServer() { Stop(); }
  InProcessServer(const InProcessServer&) = delete;
  InProcessServer& operator=(const InProcessServer&) = delete;

  void Start(int workers, bool start_workers = true) {
    cache_ = *StageCache::Open(db_);
    store_ = *JobStore::Open(db_);
    model_store_ = *ModelStore::Open(db_);
    models_ = std::make_unique<ModelRegistry>(model_store_.get());
    JobManagerOptions o;
    o.workers = workers;
    o.threads_per_job = 2;
    o.max_queue = max_queue_;
    o.models = models_.get();
    jobs_ = *JobManager::Create(store_.get(), cache_.get(), o);
    if (workers > 0 && start_workers) jobs_->Start();
    service_ = std::make_unique<JobServiceImpl>(jobs_.get());
    model_service_ = std::make_unique<ModelServiceImpl>(models_.get());
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    b.RegisterService(service_.get());
    b.RegisterService(model_service_.get());
    server_ = b.BuildAndStart();
    channel_ = grpc::CreateChannel(address(), grpc::InsecureChannelCredentials());
    stub_ = v1::JobService::NewStub(channel_);
  }
  void Stop() {
    if (!server_) return;
    jobs_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    server_.reset();
    service_.reset();
    model_service_.reset();
    jobs_.reset();
    models_.reset();
    model_store_.reset();
    store_.reset();
    cache_.reset();
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  v1::JobService::Stub& stub() { return *stub_; }
  std::unique_ptr<v1::ModelService::Stub> model_stub() { return v1::ModelService::NewStub(channel_); }
  JobManager& jobs() { return *jobs_; }
  StageCache& cache() { return *cache_; }

  // SubmitJob of the spec in `json` (a test failure if it does not parse).
  grpc::Status Submit(const std::string& json, v1::Job* job, const std::string& request_id = "") {
    v1::SubmitJobRequest req;
    EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, req.mutable_spec()).ok())
        << "test spec does not parse: " << json;
    req.set_request_id(request_id);
    grpc::ClientContext ctx;
    return stub_->SubmitJob(&ctx, req, job);
  }
  // Follows WatchJob to the end; returns the last job seen.
  v1::Job WaitForEnd(const std::string& id) { return WatchUntilEnd(*stub_, id); }
  v1::JobResult Result(const std::string& id) { return FetchResult(*stub_, id); }
  std::string Export(const std::string& id, const std::string& name) { return FetchExport(*stub_, id, name); }

 private:
  std::string db_;
  int max_queue_;
  int port_ = 0;
  std::unique_ptr<StageCache> cache_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<ModelStore> model_store_;
  std::unique_ptr<ModelRegistry> models_;
  std::unique_ptr<JobManager> jobs_;
  std::unique_ptr<JobServiceImpl> service_;
  std::unique_ptr<ModelServiceImpl> model_service_;
  std::unique_ptr<grpc::Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::JobService::Stub> stub_;
};

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_IN_PROCESS_SERVER_H_
