// Test helpers: blocking JobService calls on a stub of a real server (in this
// process or a child process, on loopback): read a job, follow it to its end,
// read its result and one export. A failed call is an EXPECT failure of the
// calling test (naming the job, the export and the status) and gives an empty
// message. Each call uses its own ClientContext; the stub is not owned.
#ifndef GAGA_TESTS_SERVER_JOB_STUB_H_
#define GAGA_TESTS_SERVER_JOB_STUB_H_

#include <chrono>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "gaga/v1/service.grpc.pb.h"
#include "grpcpp/grpcpp.h"

namespace gaga::testing {

// One unary call of `stub` (`rpc`, e.g. &v1::JobService::Stub::GetJob):
// its response; a test failure naming `what` when the call fails.
template <typename Request, typename Response>
Response UnaryCall(v1::JobService::Stub& stub,
                   grpc::Status (v1::JobService::Stub::*rpc)(grpc::ClientContext*, const Request&, Response*),
                   const Request& request, const std::string& what) {
  grpc::ClientContext ctx;
  Response response;
  const grpc::Status s = (stub.*rpc)(&ctx, request, &response);
  EXPECT_TRUE(s.ok()) << what << ": " << s.error_message();
  return response;
}

inline v1::Job FetchJob(v1::JobService::Stub& stub, const std::string& id) {
  v1::GetJobRequest req;
  req.set_id(id);
  return UnaryCall(stub, &v1::JobService::Stub::GetJob, req, id);
}

inline v1::JobResult FetchResult(v1::JobService::Stub& stub, const std::string& id) {
  v1::GetJobResultRequest req;
  req.set_id(id);
  return UnaryCall(stub, &v1::JobService::Stub::GetJobResult, req, id);
}

// The data of one export.
inline std::string FetchExport(v1::JobService::Stub& stub, const std::string& id, const std::string& name) {
  v1::GetExportRequest req;
  req.set_id(id);
  req.set_name(name);
  return UnaryCall(stub, &v1::JobService::Stub::GetExport, req, id + " " + name).data();
}

// Follows WatchJob to the end of the stream (at most `seconds`); the last job seen.
inline v1::Job WatchUntilEnd(v1::JobService::Stub& stub, const std::string& id, int seconds = 120) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
  v1::WatchJobRequest req;
  req.set_id(id);
  auto reader = stub.WatchJob(&ctx, req);
  v1::Job job, last;
  while (reader->Read(&job)) last = job;
  EXPECT_TRUE(reader->Finish().ok());
  return last;
}

// Polls GetJob every 50 ms until the job is SUCCEEDED, FAILED or CANCELLED
// (a test failure when it is not within `seconds`); the last job read.
inline v1::Job PollUntilEnd(v1::JobService::Stub& stub, const std::string& id, double seconds = 120) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  v1::Job job;
  while (std::chrono::steady_clock::now() < deadline) {
    job = FetchJob(stub, id);
    if (job.state() == v1::SUCCEEDED || job.state() == v1::FAILED || job.state() == v1::CANCELLED) return job;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ADD_FAILURE() << "job " << id << " did not end: " << job.DebugString();
  return job;
}

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_JOB_STUB_H_
