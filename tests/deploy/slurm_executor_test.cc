// `gaga-server serve --executor slurm` on the real one-node Slurm cluster
// (ctest fixture "slurm", deploy/slurm/start-local.sh), through REST like any
// client:
//   - a job gives the same result and exports, bit for bit, as on a server
//     with the local executor (same spec and seed), and a second job reuses
//     the spaces the first task computed (ingested into the server's cache);
//   - cancelling a running job runs scancel;
//   - a task killed with `scancel --signal=KILL` is submitted again and the
//     job completes with the right result;
//   - a server killed (SIGKILL) while tasks run and started again reattaches:
//     no task is submitted twice, each result is ingested once;
//   - bad settings (partition, spool, missing Slurm commands) stop the server
//     with an error naming the setting.
// Skips when Slurm is not installed.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <map>
#include <regex>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "gaga/v1/service.pb.h"
#include "google/protobuf/util/json_util.h"
#include "tests/server/http_client.h"
#include "tests/server/rest_json.h"
#include "tests/deploy/slurm_test_util.h"
#include "tests/server/process_util.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;
using namespace gaga::testing;  // the shared server and Slurm test helpers


// The Slurm job id in "Slurm job 123 running on vm".
std::string SlurmIdIn(const std::string& detail) {
  std::smatch m;
  static const std::regex re("Slurm job ([0-9_]+)");
  return std::regex_search(detail, m, re) ? m[1].str() : "";
}

v1::JobResult Result(int port, const std::string& id) {
  const auto r = HttpCall(port, "GET", "/v1/jobs/" + id + "/result");
  EXPECT_EQ(r.status, 200) << r.body;
  return Parse<v1::JobResult>(r.body);
}

class SlurmExecutorTest : public gaga::testing::SlurmTest {
 protected:
  SlurmExecutorTest() : SlurmTest("gaga_slurm_exec_") {}
};

TEST_F(SlurmExecutorTest, AJobMatchesTheLocalExecutorBitForBitAndItsSpacesAreIngested) {
  ServerProcess local(GAGA_SERVER_BIN, Db("local.db"), {"--threads-per-job", "1", "--workers", "1"});
  ASSERT_TRUE(local.Start()) << local.stderr_text();
  const std::string local_id = Submit(local.port(), TyrannosaurusSpec(7));
  ASSERT_EQ(WaitEnded(local.port(), local_id).state(), v1::SUCCEEDED) << local.stderr_text();
  const v1::JobResult local_result = Result(local.port(), local_id);

  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  const std::string id = Submit(slurm.port(), TyrannosaurusSpec(7));
  // It runs in Slurm: the detail names the Slurm job.
  const v1::Job seen = WaitUntil(slurm.port(), id, 60, [](const v1::Job& j) {
    return Ended(j.state()) || j.progress().detail().find("Slurm job") != std::string::npos;
  });
  // Seen while in Slurm (the outcome is read a poll interval after the task
  // ends, so the detail shows for at least that long).
  ASSERT_FALSE(Ended(seen.state())) << "ended before its detail named a Slurm job: " << seen.ShortDebugString();
  const std::string seen_slurm_id = SlurmIdIn(seen.progress().detail());
  ASSERT_FALSE(seen_slurm_id.empty()) << seen.progress().detail();
  const v1::Job job = WaitEnded(slurm.port(), id);
  ASSERT_EQ(job.state(), v1::SUCCEEDED) << job.error().message() << "\n" << slurm.stderr_text();
  EXPECT_NE(slurm.stderr_text().find("slurm: submitted task " + id + " as Slurm job " + seen_slurm_id),
            std::string::npos)
      << slurm.stderr_text();
  // The Slurm job the detail named ran the task to its end.
  EXPECT_EQ(SlurmState(seen_slurm_id), "COMPLETED");
  EXPECT_EQ(job.progress().fraction(), 1.0);
  EXPECT_EQ(job.progress().stage(), GetJob(local.port(), local_id).progress().stage());
  EXPECT_TRUE(job.progress().detail().empty()) << job.progress().detail();

  // Bit for bit: the same bytes once wall times are cleared (same threads).
  const v1::JobResult slurm_result = Result(slurm.port(), id);
  ASSERT_TRUE(slurm_result.has_gait());
  EXPECT_EQ(Stripped(slurm_result).SerializeAsString(), Stripped(local_result).SerializeAsString())
      << Stripped(slurm_result).ShortDebugString().substr(0, 400);
  EXPECT_EQ(slurm_result.gait().fitness(), local_result.gait().fitness());
  ASSERT_EQ(job.stages_size(), GetJob(local.port(), local_id).stages_size());
  ASSERT_GT(slurm_result.exports_size(), 0);
  for (const std::string& name : slurm_result.exports()) {
    const auto a = HttpCall(slurm.port(), "GET", "/v1/jobs/" + id + "/exports/" + name);
    const auto b = HttpCall(local.port(), "GET", "/v1/jobs/" + local_id + "/exports/" + name);
    ASSERT_EQ(a.status, 200) << name << ": " << a.body;
    EXPECT_EQ(a.body, b.body) << name;
  }

  // The spaces the task computed are in the server's cache now, and the next
  // job's task gets them from the spool instead of computing them.
  const v1::CacheStats stats = Parse<v1::CacheStats>(HttpCall(slurm.port(), "GET", "/v1/cache").body);
  int64_t entries = 0;
  for (const auto& s : stats.stages()) entries += s.entries();
  EXPECT_EQ(entries, 2) << stats.ShortDebugString();
  const std::string second = Submit(slurm.port(), TyrannosaurusSpec(8));
  const v1::Job job2 = WaitEnded(slurm.port(), second);
  ASSERT_EQ(job2.state(), v1::SUCCEEDED) << job2.error().message();
  int cached = 0;
  for (const auto& s : job2.stages()) cached += s.cached();
  EXPECT_EQ(cached, 2) << job2.ShortDebugString();
  // Ingested tasks leave nothing in the spool but the shared blobs.
  EXPECT_FALSE(fs::exists(fs::path(spool()) / "tasks" / id));
}

TEST_F(SlurmExecutorTest, AnUploadedModelGoesToTheNodesAndKeepsItsUploadName) {
  // The file calls itself rex_file; it is uploaded as rex_slurm.
  std::string rex = ReadText(std::string(GAGA_SOURCE_DIR) + "/models/tyrannosaurus.textproto");
  const std::string from = "name: \"tyrannosaurus\"";
  ASSERT_NE(rex.find(from), std::string::npos);
  rex.replace(rex.find(from), from.size(), "name: \"rex_file\"");
  const std::string spec = R"({"model": "rex_slurm", "explore": {"angular_resolution_deg": 8},
                               "ga": {"population": 200, "iterations": 300, "seed": 11}})";
  ServerProcess local(GAGA_SERVER_BIN, Db("local.db"), {"--threads-per-job", "1"});
  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(local.Start()) << local.stderr_text();
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  std::map<std::string, std::string> ids;
  for (ServerProcess* s : {&local, &slurm}) {
    const auto up = HttpCall(s->port(), "POST", "/v1/models?name=rex_slurm", rex);
    ASSERT_EQ(up.status, 200) << up.body;
    ids[s == &local ? "local" : "slurm"] = Submit(s->port(), spec);
  }
  const v1::Job job = WaitEnded(slurm.port(), ids["slurm"]);
  ASSERT_EQ(job.state(), v1::SUCCEEDED) << job.error().message() << slurm.stderr_text();
  ASSERT_EQ(WaitEnded(local.port(), ids["local"]).state(), v1::SUCCEEDED);
  const v1::JobResult a = Result(slurm.port(), ids["slurm"]), b = Result(local.port(), ids["local"]);
  EXPECT_EQ(a.model(), "rex_slurm");
  EXPECT_EQ(Stripped(a).SerializeAsString(), Stripped(b).SerializeAsString());
  for (const std::string& name : a.exports()) {
    EXPECT_EQ(HttpCall(slurm.port(), "GET", "/v1/jobs/" + ids["slurm"] + "/exports/" + name).body,
              HttpCall(local.port(), "GET", "/v1/jobs/" + ids["local"] + "/exports/" + name).body)
        << name;
  }
  // The node read the model from the spool.
  int spooled = 0;
  for (const auto& e : fs::directory_iterator(fs::path(spool()) / "models")) spooled += e.path().extension() == ".textproto";
  EXPECT_EQ(spooled, 1);
}

TEST_F(SlurmExecutorTest, TheCliWatchesASlurmJobAsALocalOne) {
  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  int grpc_port = 0;
  {
    std::istringstream in(ReadText(Db("slurm.db") + ".log"));
    std::string word;
    while (in >> word)
      if (word == "grpc") in >> grpc_port;
  }
  ASSERT_GT(grpc_port, 0);
  const fs::path spec = dir_ / "spec.json";
  std::ofstream(spec) << TyrannosaurusSpec(5);
  const std::string log = (dir_ / "cli.log").string();
  const std::string server = "127.0.0.1:" + std::to_string(grpc_port);
  // submit --wait follows WatchJob to the end: progress bar, then the job line.
  ASSERT_EQ(RunProgram({GAGA_CLIENT_BIN, "--server", server, "submit", spec.string(), "--wait"}, log), 0)
      << ReadText(log) << ReadText(log + ".err");
  const std::string out = ReadText(log) + ReadText(log + ".err");
  EXPECT_NE(out.find("SUCCEEDED"), std::string::npos) << out;
  EXPECT_NE(out.find("] 100.0%"), std::string::npos) << "no progress bar: " << out;
  const size_t at = out.find("submitted ");
  ASSERT_NE(at, std::string::npos) << out;
  const std::string id = out.substr(at + 10, 16);
  ASSERT_EQ(RunProgram({GAGA_CLIENT_BIN, "--server", server, "result", id, "--summary"}, log), 0);
  EXPECT_NE(ReadText(log).find("gait      fitness"), std::string::npos) << ReadText(log);
  EXPECT_NE(slurm.stderr_text().find("slurm: submitted task " + id), std::string::npos);
}

TEST_F(SlurmExecutorTest, CancellingARunningJobRunsScancel) {
  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  const std::string id = Submit(slurm.port(), TyrannosaurusSpec(1, 1000, 2000000));
  const v1::Job running = WaitUntil(slurm.port(), id, 60, [](const v1::Job& j) {
    return Ended(j.state()) || j.progress().detail().find("running") != std::string::npos;
  });
  ASSERT_EQ(running.state(), v1::RUNNING) << running.ShortDebugString() << slurm.stderr_text();
  const std::string slurm_id = SlurmIdIn(running.progress().detail());
  ASSERT_FALSE(slurm_id.empty()) << running.progress().detail();
  EXPECT_EQ(SlurmState(slurm_id), "RUNNING");

  const auto t0 = std::chrono::steady_clock::now();
  const auto r = HttpCall(slurm.port(), "POST", "/v1/jobs/" + id + ":cancel");
  ASSERT_EQ(r.status, 200) << r.body;
  const v1::Job cancelled = WaitEnded(slurm.port(), id, 30);
  EXPECT_EQ(cancelled.state(), v1::CANCELLED);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  // Slurm ended the job (it was scancelled, not left to run to the end).
  std::string state;
  PollUntil(10, [&] {
    state = SlurmState(slurm_id);
    return state != "RUNNING" && state != "COMPLETING";
  });
  EXPECT_EQ(state, "CANCELLED");
  EXPECT_NE(slurm.stderr_text().find("cancelled Slurm job(s) " + slurm_id), std::string::npos) << slurm.stderr_text();
}

TEST_F(SlurmExecutorTest, ATaskKilledWithScancelSignalKillIsRetriedAndCompletes) {
  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  const std::string spec = TyrannosaurusSpec(4, 1000, 150000);
  const std::string id = Submit(slurm.port(), spec);
  const v1::Job running = WaitUntil(slurm.port(), id, 60, [](const v1::Job& j) {
    return Ended(j.state()) || j.progress().detail().find("running") != std::string::npos;
  });
  ASSERT_EQ(running.state(), v1::RUNNING) << running.ShortDebugString() << slurm.stderr_text();
  const std::string first = SlurmIdIn(running.progress().detail());
  ASSERT_FALSE(first.empty());
  ASSERT_EQ(RunProgram({"/usr/bin/scancel", "--signal=KILL", first}, (dir_ / "scancel.log").string()), 0)
      << ReadText((dir_ / "scancel.log.err").string());

  const v1::Job job = WaitEnded(slurm.port(), id);
  ASSERT_EQ(job.state(), v1::SUCCEEDED) << job.error().message() << "\n" << slurm.stderr_text();
  const std::string log = slurm.stderr_text();
  EXPECT_NE(log.find("Slurm job " + first + " ended"), std::string::npos) << log;
  EXPECT_NE(log.find("submitting it again (attempt 2 of 3)"), std::string::npos) << log;
  EXPECT_EQ(CountOf(log, "resubmitted task " + id), 1) << log;
  EXPECT_EQ(CountOf(log, "ingested the result"), 1) << log;

  // The retried task's result is the job's: the same as on a local server.
  ServerProcess local(GAGA_SERVER_BIN, Db("local.db"), {"--threads-per-job", "1"});
  ASSERT_TRUE(local.Start()) << local.stderr_text();
  const std::string local_id = Submit(local.port(), spec);
  ASSERT_EQ(WaitEnded(local.port(), local_id).state(), v1::SUCCEEDED);
  EXPECT_EQ(Stripped(Result(slurm.port(), id)).SerializeAsString(),
            Stripped(Result(local.port(), local_id)).SerializeAsString());
}

TEST_F(SlurmExecutorTest, AServerKilledWhileTasksRunReattachesAndIngestsEachResultOnce) {
  std::vector<std::string> ids;
  std::string first_log, at_kill;
  {
    ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
    ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
    // Three jobs on two CPUs: two run, one waits in Slurm's queue.
    for (int seed = 1; seed <= 3; ++seed) ids.push_back(Submit(slurm.port(), TyrannosaurusSpec(seed, 1000, 100000)));
    for (const std::string& id : ids) {
      const v1::Job j = WaitUntil(slurm.port(), id, 60, [](const v1::Job& k) {
        return Ended(k.state()) || !SlurmIdIn(k.progress().detail()).empty();
      });
      ASSERT_EQ(j.state(), v1::RUNNING) << j.ShortDebugString();
    }
    EXPECT_EQ(slurm.Stop(SIGKILL), 128 + SIGKILL);
    first_log = slurm.stderr_text();
    at_kill = TaskFiles(ids);
  }
  // The tasks go on without the server.
  ASSERT_TRUE(SomeTaskMovesOn(ids, at_kill)) << "no task moved on without the server: " << at_kill;
  ServerProcess again(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(again.Start()) << again.stderr_text();
  for (const std::string& id : ids) {
    const v1::Job j = WaitEnded(again.port(), id);
    EXPECT_EQ(j.state(), v1::SUCCEEDED) << j.error().message();
    EXPECT_TRUE(Result(again.port(), id).has_gait());
  }
  const std::string second_log = again.stderr_text();
  for (const std::string& id : ids) {
    // Submitted once, by the first server; the second reattached to it.
    EXPECT_EQ(CountOf(first_log + second_log, "slurm: submitted task " + id), 1) << first_log << second_log;
    EXPECT_EQ(CountOf(second_log, "resubmitted task " + id), 0) << second_log;
    EXPECT_NE(second_log.find("task " + id + ": reattached to Slurm job"), std::string::npos) << second_log;
    // Ingested exactly once (the first server was killed before any ingest).
    EXPECT_EQ(CountOf(first_log + second_log, "task " + id + ": ingested the result"), 1) << first_log << second_log;
    // Slurm ran one job for it.
    const std::string log = (dir_ / "squeue.log").string();
    ASSERT_EQ(RunProgram({"/usr/bin/squeue", "-h", "-t", "all", "--name=gaga-" + id, "-o", "%i"}, log), 0);
    EXPECT_EQ(CountOf(ReadText(log), "\n"), 1) << ReadText(log);
  }
}

TEST_F(SlurmExecutorTest, BadSettingsStopTheServerWithAnErrorNamingTheSetting) {
  auto start = [&](std::vector<std::string> extra, std::vector<std::pair<std::string, std::string>> env = {}) {
    std::vector<std::string> argv = {"/usr/bin/timeout", "60", GAGA_SERVER_BIN, "serve", "--grpc-listen",
                                     "127.0.0.1:0", "--http-listen", "127.0.0.1:0", "--db", Db("bad.db")};
    argv.insert(argv.end(), extra.begin(), extra.end());
    const std::string log = (dir_ / "bad.log").string();
    const int rc = RunProgram(argv, log, env);
    return std::make_pair(rc, ReadText(log + ".err"));
  };
  auto [rc, err] = start({"--executor", "slurm", "--slurm-spool", spool(), "--slurm-partition", "nosuchpartition"});
  EXPECT_EQ(rc, 2) << err;
  EXPECT_NE(err.find("slurm-partition: sbatch refused the job (slurm-partition = 'nosuchpartition')"),
            std::string::npos)
      << err;
  EXPECT_NE(err.find("invalid partition"), std::string::npos) << err;

  std::tie(rc, err) = start({"--executor", "slurm", "--slurm-spool", "/proc"});
  EXPECT_EQ(rc, 2) << err;
  EXPECT_NE(err.find("slurm-spool: the spool directory '/proc/tasks' is not writable"), std::string::npos) << err;

  std::tie(rc, err) = start({"--executor", "slurm"});
  EXPECT_EQ(rc, 2) << err;
  EXPECT_NE(err.find("slurm-spool: the spool directory is not set"), std::string::npos) << err;

  std::tie(rc, err) = start({"--executor", "slurm", "--slurm-spool", spool()}, {{"PATH", "/nonexistent"}});
  EXPECT_EQ(rc, 2) << err;
  EXPECT_NE(err.find("'sbatch' and it is not in PATH"), std::string::npos) << err;

  std::tie(rc, err) = start({"--executor", "slurm", "--slurm-spool", spool(), "--slurm-time", "soon"});
  EXPECT_EQ(rc, 2) << err;
  EXPECT_NE(err.find("slurm-time"), std::string::npos) << err;

  std::tie(rc, err) = start({"--executor", "slurm", "--slurm-spool", spool(), "--slurm-cpus-per-task", "1000"});
  EXPECT_EQ(rc, 2) << err;
  EXPECT_NE(err.find("slurm-cpus-per-task"), std::string::npos) << err;
}

}  // namespace
}  // namespace gaga
