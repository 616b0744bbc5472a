// GET /v1/jobs/{id}/space and JobService.GetJobSpace against a real gaga-server
// process on loopback ports (a real SQLite file): the downsampled space of a
// finished job matches its result, REST and gRPC agree, a bad limit names the
// field, and an evicted space is NOT_FOUND.
#include <algorithm>
#include <chrono>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "common/rich_status.h"
#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "tests/server/http_client.h"
#include "tests/server/server_process.h"
#include "tests/server/temp_dir_test.h"

namespace gaga {
namespace {

using testing::HttpCall;
using testing::HttpReply;
using testing::ServerProcess;

template <typename M>
M Parse(const std::string& json) {
  M m;
  google::protobuf::util::JsonParseOptions o;
  o.ignore_unknown_fields = false;
  const auto st = google::protobuf::util::JsonStringToMessage(json, &m, o);
  EXPECT_TRUE(st.ok()) << st.ToString() << ": " << json.substr(0, 300);
  return m;
}

class SpaceRouteTest : public testing::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    server_ = std::make_unique<ServerProcess>(Db(), "", std::vector<std::string>{"--workers", "1"});
    server_->Start();  // a test failure when it does not
    http_port_ = server_->port();
    stub_ = v1::JobService::NewStub(grpc::CreateChannel(server_->grpc_address(), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    server_.reset();
    TempDirTest::TearDown();
  }

  // Submits the small Tyrannosaurus job and waits for SUCCEEDED.
  std::string RunSmallJob() {
    const HttpReply r = HttpCall(http_port_, "POST", "/v1/jobs",
                                 R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                     "ga": {"population": 200, "iterations": 300, "seed": 1}})");
    EXPECT_EQ(r.status, 200) << r.body;
    const std::string id = Parse<v1::Job>(r.body).id();
    for (int i = 0; i < 1200; ++i) {
      const v1::Job j = Parse<v1::Job>(HttpCall(http_port_, "GET", "/v1/jobs/" + id).body);
      if (j.state() == v1::SUCCEEDED) return id;
      if (j.state() == v1::FAILED || j.state() == v1::CANCELLED) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "job " << id << " did not succeed";
    return id;
  }

  std::unique_ptr<ServerProcess> server_;
  int http_port_ = 0;
  std::unique_ptr<v1::JobService::Stub> stub_;
};

TEST_F(SpaceRouteTest, ServesADownsampledSpaceThatMatchesTheResultOverRestAndGrpc) {
  const std::string id = RunSmallJob();
  const v1::JobResult result = Parse<v1::JobResult>(HttpCall(http_port_, "GET", "/v1/jobs/" + id + "/result").body);
  const uint64_t explored = result.explore().sample_count(), constrained = result.organize().constrained_count();
  ASSERT_GT(explored, 1000u);
  ASSERT_GT(constrained, 0u);

  const HttpReply r = HttpCall(http_port_, "GET", "/v1/jobs/" + id + "/space?limit=1000");
  ASSERT_EQ(r.status, 200) << r.body.substr(0, 300);
  const v1::JobSpace s = Parse<v1::JobSpace>(r.body);
  EXPECT_EQ(s.job_id(), id);
  EXPECT_EQ(s.model(), "tyrannosaurus");
  EXPECT_EQ(s.explored_count(), explored);
  EXPECT_EQ(s.constrained_count(), constrained);
  EXPECT_TRUE(s.has_constrained());
  ASSERT_EQ(s.samples_size(), 1000);
  EXPECT_EQ(s.positions_cm_size(), 3000);
  EXPECT_EQ(s.angles_deg_size(), 3000);
  EXPECT_EQ(s.kept_size(), 1000);
  EXPECT_EQ(s.kept_shown() + s.pruned_shown(), 1000u);
  EXPECT_EQ(s.kept_shown(), std::min<uint64_t>(constrained, 500));
  int kept = 0;
  for (bool k : s.kept()) kept += k;
  EXPECT_EQ(static_cast<uint32_t>(kept), s.kept_shown());
  // Samples are distinct explored indices; boxes are the organize grid's.
  const std::set<uint32_t> distinct(s.samples().begin(), s.samples().end());
  EXPECT_EQ(distinct.size(), 1000u);
  EXPECT_LT(*distinct.rbegin(), explored);
  ASSERT_EQ(s.box_counts_size(), 3);
  EXPECT_EQ(s.box_counts(0), result.organize().box_counts(0));
  EXPECT_EQ(s.box_counts(2), result.organize().box_counts(2));
  EXPECT_DOUBLE_EQ(s.box_cm(), result.organize().box_cm());
  uint64_t box_explored = 0, box_kept = 0;
  for (const v1::SpaceBox& b : s.boxes()) {
    box_explored += b.explored_count();
    box_kept += b.kept_count();
    EXPECT_GE(b.min_rms_deg(), 0.0f);
    if (b.kept_count() > 0) {
      EXPECT_GE(b.kept_min_rms_deg(), b.min_rms_deg() - 0.1f);
    }
  }
  EXPECT_EQ(box_explored, explored);  // every explored sample is in exactly one listed box
  EXPECT_EQ(box_kept, constrained);
  for (int i = 0; i < s.samples_size(); ++i) {
    ASSERT_GE(s.box(i), 0);
    ASSERT_LT(s.box(i), s.boxes_size());
    const v1::SpaceBox& b = s.boxes(s.box(i));
    // The sample's position lies in its box (within the 0.1 cm rounding).
    const double z0 = s.grid_min_cm(2) + b.iz() * s.box_cm();
    EXPECT_GE(s.positions_cm(3 * i + 2), z0 - 0.06);
    EXPECT_LE(s.positions_cm(3 * i + 2), z0 + s.box_cm() + 0.06);
    if (s.kept(i)) {
      EXPECT_GT(b.kept_count(), 0u);
    }
  }

  // gRPC returns the same view.
  grpc::ClientContext ctx;
  v1::GetJobSpaceRequest req;
  req.set_id(id);
  req.set_limit(1000);
  v1::JobSpace g;
  ASSERT_TRUE(stub_->GetJobSpace(&ctx, req, &g).ok());
  EXPECT_EQ(std::vector<uint32_t>(g.samples().begin(), g.samples().end()),
            std::vector<uint32_t>(s.samples().begin(), s.samples().end()));
  EXPECT_EQ(g.boxes_size(), s.boxes_size());

  // The default limit is 20000 (all samples when fewer).
  const v1::JobSpace d = Parse<v1::JobSpace>(HttpCall(http_port_, "GET", "/v1/jobs/" + id + "/space").body);
  EXPECT_EQ(static_cast<uint64_t>(d.samples_size()), std::min<uint64_t>(explored, 20000));
  EXPECT_EQ(d.limit(), 20000u);

  // Bad limits name the field, over REST and gRPC.
  for (const char* bad : {"abc", "200001", "-3", ""}) {
    const HttpReply e = HttpCall(http_port_, "GET", "/v1/jobs/" + id + "/space?limit=" + bad);
    EXPECT_EQ(e.status, 400) << bad;
    EXPECT_NE(e.body.find("\"field\": \"limit\""), std::string::npos) << e.body;
  }
  grpc::ClientContext ctx2;
  req.set_limit(300000);
  const grpc::Status bad = stub_->GetJobSpace(&ctx2, req, &g);
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::BadRequest details;
  for (const v1::FieldViolation& v : ViolationsFromGrpcStatus(bad)) *details.add_field_violations() = v;  // the rich error model
  ASSERT_EQ(details.field_violations_size(), 1);
  EXPECT_EQ(details.field_violations(0).field(), "limit");

  EXPECT_EQ(HttpCall(http_port_, "GET", "/v1/jobs/0123456789abcdef/space").status, 404);
}

TEST_F(SpaceRouteTest, AnEvictedSpaceIsNotFoundWithAClearMessage) {
  const std::string id = RunSmallJob();
  ASSERT_EQ(HttpCall(http_port_, "GET", "/v1/jobs/" + id + "/space?limit=10").status, 200);
  ASSERT_EQ(HttpCall(http_port_, "POST", "/v1/cache:evict").status, 200);
  const HttpReply r = HttpCall(http_port_, "GET", "/v1/jobs/" + id + "/space?limit=10");
  EXPECT_EQ(r.status, 404);
  EXPECT_NE(r.body.find("NOT_FOUND"), std::string::npos) << r.body;
  EXPECT_NE(r.body.find("evicted"), std::string::npos) << r.body;
  // The job itself and its result are untouched.
  EXPECT_EQ(HttpCall(http_port_, "GET", "/v1/jobs/" + id + "/result").status, 200);
}

}  // namespace
}  // namespace gaga
