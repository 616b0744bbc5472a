// `gaga-server serve` as a real process under faults: killed with SIGKILL
// while a job runs (twice: the job is then FAILED at the next start, SIGTERM
// not counted), a disk that stops taking writes while it serves (RLIMIT_FSIZE
// set on the running process), a read-only database file, and a start on a
// full disk (a real 30 MiB tmpfs, when this machine lets the test mount one).
// Seen from outside: REST, /healthz and the gRPC health service.
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "tests/server/rest_json.h"
#include "tests/server/server_process.h"
#include "tests/server/source_file.h"
#include "tests/server/temp_dir_test.h"
#include "tests/storage/disk_faults.h"

namespace gaga {
namespace {

constexpr char kSmallJob[] = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                 "ga": {"population": 200, "iterations": 300}})";
// Runs for minutes: killed or stopped long before it ends.
constexpr char kLongJob[] = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                "ga": {"population": 5000, "iterations": 1000000}})";

using grpc::health::v1::HealthCheckResponse;
using testing::GetJob;
using testing::HttpCall;
using testing::HttpReply;
using testing::ServerProcess;
using testing::Submit;

class ServerFaultsTest : public testing::TempDirTest {};

// Polls `pred` every 20 ms for at most `seconds`; its last value.
template <typename Pred>
bool Eventually(Pred&& pred, double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!pred()) {
    if (std::chrono::steady_clock::now() > until) return pred();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

v1::JobState StateOf(int port, const std::string& id) { return GetJob(port, id).state(); }

bool Ended(v1::JobState s) { return s == v1::SUCCEEDED || s == v1::FAILED || s == v1::CANCELLED; }

HealthCheckResponse::ServingStatus GrpcHealth(const ServerProcess& server, const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(server.grpc_address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  HealthCheckResponse resp;
  return stub->Check(&ctx, req, &resp).ok() ? resp.status() : HealthCheckResponse::UNKNOWN;
}

bool Has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// What a server on a disk that takes no writes says and does: health tells
// why, submits and uploads are refused with `code` (never 500, never a 200
// that did not persist), reads go on.
void ExpectRefusesWork(const ServerProcess& server, int http_status, const std::string& code,
                       const std::string& reason, const std::string& readable_job) {
  const int port = server.port();
  const HttpReply submit = HttpCall(port, "POST", "/v1/jobs", kSmallJob);
  EXPECT_EQ(submit.status, http_status) << submit.body;
  EXPECT_TRUE(Has(submit.body, "\"" + code + "\"")) << submit.body;
  EXPECT_TRUE(Has(submit.body, reason)) << submit.body;
  const HttpReply upload = HttpCall(port, "POST", "/v1/models", testing::RenamedTyrannosaurus("tiny"));  // a valid model
  EXPECT_TRUE(upload.status == 429 || upload.status == 503) << upload.body;
  EXPECT_FALSE(Has(HttpCall(port, "GET", "/v1/models").body, "\"tiny\"")) << "nothing was stored";
  HttpReply health;
  EXPECT_TRUE(Eventually([&] {
    health = HttpCall(port, "GET", "/healthz");
    return Has(health.body, "\"accepting_work\": false");
  }, 5)) << health.body;
  EXPECT_EQ(health.status, 200) << "it still answers: " << health.body;
  EXPECT_TRUE(Has(health.body, "\"status\": \"SERVING\"")) << health.body;
  EXPECT_TRUE(Has(health.body, "\"code\": \"" + code + "\"")) << health.body;
  EXPECT_TRUE(Has(health.body, reason)) << health.body;
  EXPECT_EQ(HttpCall(port, "GET", "/healthz?accepting_work=true").status, 503);
  EXPECT_TRUE(Eventually([&] { return GrpcHealth(server, "gaga.v1.AcceptingWork") == HealthCheckResponse::NOT_SERVING; },
                         5));
  EXPECT_EQ(GrpcHealth(server, ""), HealthCheckResponse::SERVING);
  EXPECT_EQ(HttpCall(port, "GET", "/v1/jobs/" + readable_job).status, 200);
  EXPECT_EQ(HttpCall(port, "GET", "/v1/jobs").status, 200);
}

// The job that was running each time the server died is FAILED at the next
// start, saying so; a SIGTERM in between (the job handed back) is not counted;
// the job queued behind it runs.
TEST_F(ServerFaultsTest, AJobRunningWhenTheServerDiesTwiceIsFailedAtTheNextStart) {
  const std::vector<std::string> args = {"--workers", "1", "--drain-seconds", "0"};
  std::string poison, other;
  auto start_and_wait_running = [&](ServerProcess& server) {
    server.Start();
    ASSERT_TRUE(Eventually([&] { return StateOf(server.port(), poison) == v1::RUNNING; }, 30))
        << v1::JobState_Name(StateOf(server.port(), poison));
  };
  {
    ServerProcess server(Db(), "", args);
    server.Start();
    poison = Submit(server.port(), kLongJob, "?priority=5");
    other = Submit(server.port(), kSmallJob);
    ASSERT_TRUE(Eventually([&] { return StateOf(server.port(), poison) == v1::RUNNING; }, 30));
    server.Kill(SIGKILL);  // 1st death while it runs
  }
  {
    ServerProcess server(Db(), "", args);
    start_and_wait_running(server);  // requeued and run again
    EXPECT_TRUE(Has(server.Stderr(), "the server stopped while running it (1 of 2")) << server.Stderr();
    const int status = server.Kill(SIGTERM);  // a clean stop: handed back, not counted
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  }
  {
    ServerProcess server(Db(), "", args);
    start_and_wait_running(server);  // still run: one death so far
    server.Kill(SIGKILL);            // 2nd death while it runs
  }
  ServerProcess server(Db(), "", args);
  server.Start();
  const v1::Job failed = GetJob(server.port(), poison);
  EXPECT_EQ(failed.state(), v1::FAILED);
  EXPECT_EQ(failed.error().code(), "INTERNAL");
  EXPECT_TRUE(Has(failed.error().message(), "the server stopped twice while running this job; not run again"))
      << failed.error().message();
  EXPECT_TRUE(Eventually([&] { return Ended(StateOf(server.port(), other)); }, 120));
  EXPECT_EQ(StateOf(server.port(), other), v1::SUCCEEDED);
  // And it stays so.
  server.Kill(SIGTERM);
  server.Start();
  EXPECT_EQ(StateOf(server.port(), poison), v1::FAILED);
}

// RLIMIT_FSIZE of the running server at 1 byte: every write of the database
// fails (EFBIG), as when its disk fills up.
void SetFileSizeLimit(pid_t pid, rlim_t bytes) {
  const rlimit limit{bytes, RLIM_INFINITY};
  ASSERT_EQ(prlimit(pid, RLIMIT_FSIZE, &limit, nullptr), 0) << std::strerror(errno);
}

TEST_F(ServerFaultsTest, ADiskThatFillsUpWhileServingRefusesWorkAndLosesNoOutcome) {
  ServerProcess server(Db(), "", {"--workers", "1"});
  server.Start();
  const int port = server.port();
  const std::string done = Submit(port, kSmallJob);
  ASSERT_TRUE(Eventually([&] { return Ended(StateOf(port, done)); }, 120));
  // A job that ends while the disk is full.
  const std::string running = Submit(port, R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                                  "ga": {"population": 400, "iterations": 3000}})");
  ASSERT_TRUE(Eventually([&] { return StateOf(port, running) == v1::RUNNING; }, 30));
  SetFileSizeLimit(server.pid(), 1);
  ExpectRefusesWork(server, 429, "RESOURCE_EXHAUSTED", "the database " + Db() + " has reached the file size limit",
                    done);
  ASSERT_TRUE(Eventually([&] { return Ended(StateOf(port, running)); }, 120));
  const v1::Job held = GetJob(port, running);
  EXPECT_EQ(held.state(), v1::SUCCEEDED) << "not stuck RUNNING";
  EXPECT_TRUE(Has(held.progress().detail(), "not stored yet")) << held.progress().detail();
  EXPECT_EQ(HttpCall(port, "GET", "/v1/jobs/" + running + "/result").status, 200) << "served from memory";
  EXPECT_TRUE(Has(HttpCall(port, "GET", "/healthz").body, "\"unrecorded_outcomes\": 1"));

  SetFileSizeLimit(server.pid(), RLIM_INFINITY);  // room again
  HttpReply health;
  EXPECT_TRUE(Eventually([&] {
    health = HttpCall(port, "GET", "/healthz?accepting_work=true");
    return health.status == 200 && Has(health.body, "\"unrecorded_outcomes\": 0");
  }, 20)) << health.body;
  EXPECT_TRUE(Eventually([&] { return GrpcHealth(server, "gaga.v1.AcceptingWork") == HealthCheckResponse::SERVING; },
                         5));
  const std::string after = Submit(port, kSmallJob);
  EXPECT_TRUE(Eventually([&] { return StateOf(port, after) == v1::SUCCEEDED; }, 120));
  // Stored: a restart has the outcome and the result.
  server.Kill(SIGTERM);
  server.Start();
  EXPECT_EQ(StateOf(server.port(), running), v1::SUCCEEDED);
  EXPECT_EQ(HttpCall(server.port(), "GET", "/v1/jobs/" + running + "/result").status, 200);
}

TEST_F(ServerFaultsTest, AReadOnlyDatabaseIsReportedByHealthAndRefusesWorkAsUnavailable) {
  std::string done;
  {
    ServerProcess server(Db());
    server.Start();
    done = Submit(server.port(), kSmallJob);
    ASSERT_TRUE(Eventually([&] { return Ended(StateOf(server.port(), done)); }, 120));
  }
  testing::ReadOnlyFile read_only(Db());
  if (!read_only.ok()) GTEST_SKIP() << "cannot make a file read-only here (uid " << geteuid() << ")";
  ServerProcess server(Db());
  server.Start();
  ExpectRefusesWork(server, 503, "UNAVAILABLE", "is read-only", done);
  EXPECT_EQ(StateOf(server.port(), done), v1::SUCCEEDED);
  EXPECT_EQ(HttpCall(server.port(), "GET", "/v1/jobs/" + done + "/result").status, 200);
  server.Kill(SIGTERM);
}

// A tmpfs of `mib` MiB mounted at `dir` (needs CAP_SYS_ADMIN: root on CI);
// ok() false when mounting is not permitted here. Unmounted on destruction.
class ScopedTmpfs {
 public:
  ScopedTmpfs(const std::filesystem::path& dir, int mib) : dir_(dir) {
    std::filesystem::create_directories(dir_);
    ok_ = mount("tmpfs", dir_.c_str(), "tmpfs", 0, ("size=" + std::to_string(mib) + "m").c_str()) == 0;
  }
  ~ScopedTmpfs() {
    if (ok_) umount2(dir_.c_str(), MNT_DETACH);
  }
  bool ok() const { return ok_; }
  // Writes a file of zeros until the file system is full.
  void Fill(const std::string& name) const {
    std::ofstream out(dir_ / name, std::ios::binary);
    const std::string block(1 << 16, '\0');
    while (out.write(block.data(), static_cast<std::streamsize>(block.size())) && out.flush()) {
    }
  }

 private:
  std::filesystem::path dir_;
  bool ok_ = false;
};

// Stopped cleanly (its WAL and index files removed), the disk filled, a
// restart cannot even create the WAL index: the server starts read-only.
TEST_F(ServerFaultsTest, AServerRestartedOnAFullDiskStartsReadOnlyAndWorksAgainAfterARestartWithRoom) {
  // Room for the stored jobs and their stage cache with its WAL (each about
  // 16 MiB for this model), so that the first server stops cleanly.
  const ScopedTmpfs disk(dir_ / "disk", 80);
  if (!disk.ok()) GTEST_SKIP() << "cannot mount a tmpfs here: " << std::strerror(errno);
  // The database on the tmpfs, named through a symlink outside it (SQLite
  // follows it; its -wal and -shm go beside the real file), so that the
  // server's log files, named after the given path, are not on the full disk.
  std::filesystem::create_symlink(dir_ / "disk" / "gaga.db", Db());
  const std::vector<std::string> args = {"--workers", "1", "--drain-seconds", "0"};
  std::string done, queued;
  {
    ServerProcess server(Db(), "", args);
    server.Start();
    done = Submit(server.port(), kSmallJob);
    ASSERT_TRUE(Eventually([&] { return Ended(StateOf(server.port(), done)); }, 120));
    queued = Submit(server.port(), kLongJob);
    ASSERT_TRUE(Eventually([&] { return StateOf(server.port(), queued) == v1::RUNNING; }, 30));
  }  // SIGTERM: the long job goes back to PENDING
  // A clean stop checkpoints and removes the WAL and its index: the restart has to create them.
  ASSERT_FALSE(std::filesystem::exists(dir_ / "disk" / "gaga.db-wal")) << "the first server did not stop cleanly";
  ASSERT_FALSE(std::filesystem::exists(dir_ / "disk" / "gaga.db-shm")) << "the first server did not stop cleanly";
  disk.Fill("filler");
  {
    ServerProcess server(Db(), "", args);
    server.Start();  // starts, on a disk with no room
    ExpectRefusesWork(server, 429, "RESOURCE_EXHAUSTED", "is full", done);
    EXPECT_EQ(StateOf(server.port(), done), v1::SUCCEEDED);
    EXPECT_EQ(HttpCall(server.port(), "GET", "/v1/jobs/" + done + "/result").status, 200);
    EXPECT_EQ(StateOf(server.port(), queued), v1::PENDING) << "kept, not run";
    EXPECT_TRUE(Has(server.Stderr(), "starting read-only")) << server.Stderr();
  }
  std::filesystem::remove(dir_ / "disk" / "filler");
  ServerProcess server(Db(), "", args);
  server.Start();
  EXPECT_EQ(HttpCall(server.port(), "GET", "/healthz?accepting_work=true").status, 200);
  EXPECT_TRUE(Eventually([&] { return StateOf(server.port(), queued) == v1::RUNNING; }, 30));
}

}  // namespace
}  // namespace gaga
