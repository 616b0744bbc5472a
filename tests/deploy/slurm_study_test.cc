// A study through `gaga-server serve --executor slurm` on the real one-node
// Slurm cluster (ctest fixture "slurm", deploy/slurm/start-local.sh): its
// children go in as one submission over one task list (one sbatch --array,
// after a one-element leader that computes the shared spaces), and the study
// runner mirrors the tasks into the child jobs (server/jobs/study_runner.cc).
//   - the table (study.csv and the JSON result) and every child's result are
//     the same as through the local executor; the children were elements of
//     arrays over one task list, and no child had an sbatch of its own;
//   - cancelling the study cancels its array: the Slurm jobs leave squeue and
//     the children are CANCELLED; while it ran, the children showed their
//     Slurm state (PENDING on the dependency, RUNNING with stage and detail);
//   - a child killed with `scancel --signal=KILL` is submitted again and the
//     study completes with the same table as the local executor's;
//   - a server killed (SIGKILL) while children run and started again on the
//     same database and spool reattaches (no new sbatch), the study
//     completes, each child's result is ingested once and no child row is
//     duplicated.
// Skips when Slurm is not installed.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "gaga/v1/service.pb.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "tests/server/http_client.h"
#include "tests/server/rest_json.h"
#include "tests/deploy/slurm_test_util.h"
#include "tests/server/process_util.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;
using namespace gaga::testing;  // the shared server and Slurm test helpers

// Two sweep values x `repeats` small Tyrannosaurus GA runs on one shared space.
std::string StudySpec(int population, int iterations, int repeats = 2) {
  return R"({"base": {"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                      "ga": {"population": )" +
         std::to_string(population) + R"(, "iterations": )" + std::to_string(iterations) + R"(}},
             "sweep": [{"field": "ga.mutation", "values": [0.5, 1.0]}],
             "repeats": )" +
         std::to_string(repeats) + R"(, "best_fitness_at": [10, 100]})";
}

// For polling: a child not created yet reads as an empty job (state unspecified).
v1::Job PollJob(int port, const std::string& id) {
  const auto r = HttpCall(port, "GET", "/v1/jobs/" + id);
  return r.status == 200 ? Parse<v1::Job>(r.body) : v1::Job();
}

std::string ChildId(const std::string& study, int i) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "-%05d", i);
  return study + buf;
}

// The Slurm job id in "Slurm job 123_4 running on vm".
std::string SlurmIdIn(const std::string& detail) {
  std::smatch m;
  static const std::regex re("Slurm job ([0-9_]+)");
  return std::regex_search(detail, m, re) ? m[1].str() : "";
}
std::string Master(const std::string& slurm_id) { return slurm_id.substr(0, slurm_id.find('_')); }

v1::JobResult Result(int port, const std::string& id) {
  const auto r = HttpCall(port, "GET", "/v1/jobs/" + id + "/result");
  EXPECT_EQ(r.status, 200) << id << ": " << r.body;
  return Parse<v1::JobResult>(r.body);
}
std::string Export(int port, const std::string& id, const std::string& name) {
  const auto r = HttpCall(port, "GET", "/v1/jobs/" + id + "/exports/" + name);
  EXPECT_EQ(r.status, 200) << id << " " << name << ": " << r.body;
  return r.body;
}

// A study's table without its child ids (they carry the study's id).
v1::StudyResult Table(v1::JobResult r) {
  v1::StudyResult t = r.study();
  for (auto& row : *t.mutable_rows()) row.clear_child_ids();
  return t;
}

// Field by field, doubles exactly (maps serialize in no fixed order); "" when equal.
std::string Difference(const google::protobuf::Message& a, const google::protobuf::Message& b) {
  google::protobuf::util::MessageDifferencer d;
  std::string report;
  d.ReportDifferencesToString(&report);
  return d.Compare(a, b) ? "" : report.empty() ? "differ" : report;
}

class SlurmStudyTest : public gaga::testing::SlurmTest {
 protected:
  SlurmStudyTest() : SlurmTest("gaga_slurm_study_") {}
  // The task lists in the spool: arrays/<batch>.tasks -> its lines.
  std::map<std::string, std::vector<std::string>> TaskLists() const {
    std::map<std::string, std::vector<std::string>> lists;
    for (const auto& e : fs::directory_iterator(fs::path(spool()) / "arrays")) {
      if (e.path().extension() != ".tasks") continue;
      std::istringstream in(ReadText(e.path().string()));
      for (std::string line; std::getline(in, line);)
        if (!line.empty()) lists[e.path().stem().string()].push_back(line);
    }
    return lists;
  }
  // Every Slurm job (array elements one a line) with this job name, in any state.
  std::vector<std::string> SlurmJobsNamed(const std::string& name) {
    const std::string log = (dir_ / "squeue_named.log").string();
    EXPECT_EQ(RunProgram({"/usr/bin/squeue", "-h", "-r", "-t", "all", "--name=" + name, "-o", "%i"}, log), 0);
    std::vector<std::string> ids;
    std::istringstream in(ReadText(log));
    for (std::string line; std::getline(in, line);)
      if (!line.empty()) ids.push_back(line);
    return ids;
  }
  // squeue's live view (queued, running, completing) of the jobs with this name.
  int LiveSlurmJobsNamed(const std::string& name) {
    const std::string log = (dir_ / "squeue_live.log").string();
    EXPECT_EQ(RunProgram({"/usr/bin/squeue", "-h", "-r", "-t", "PD,R,CG,CF", "--name=" + name, "-o", "%i"}, log), 0);
    return CountOf(ReadText(log), "\n");
  }
  // The same study on a server with the local executor: its result and its children's.
  void RunLocally(const std::string& spec, int n, v1::JobResult* table, std::string* csv,
                  std::vector<v1::JobResult>* children) {
    ServerProcess local(GAGA_SERVER_BIN, Db("local.db"), {"--threads-per-job", "1", "--workers", "2"});
    ASSERT_TRUE(local.Start()) << local.stderr_text();
    const std::string id = Submit(local.port(), spec);
    const v1::Job done = WaitEnded(local.port(), id);
    ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message() << local.stderr_text();
    *table = Result(local.port(), id);
    *csv = Export(local.port(), id, "study.csv");
    for (int i = 0; i < n; ++i) children->push_back(Stripped(Result(local.port(), ChildId(id, i))));
  }
};

TEST_F(SlurmStudyTest, AStudyGoesInAsOneArrayAndItsTableMatchesTheLocalExecutors) {
  const std::string spec = StudySpec(150, 250);
  const int n = 4;
  v1::JobResult local_result;
  std::string local_csv;
  std::vector<v1::JobResult> local_children;
  RunLocally(spec, n, &local_result, &local_csv, &local_children);
  ASSERT_EQ(local_result.study().succeeded(), static_cast<uint32_t>(n));

  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  const std::string id = Submit(slurm.port(), spec);
  const v1::Job done = WaitEnded(slurm.port(), id);
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message() << "\n" << slurm.stderr_text();
  EXPECT_EQ(done.progress().fraction(), 1.0);

  // The same table, byte for byte (CSV) and field for field (JSON), and the
  // same result for every child.
  EXPECT_EQ(Export(slurm.port(), id, "study.csv"), local_csv);
  const v1::JobResult result = Result(slurm.port(), id);
  EXPECT_EQ(result.study().succeeded(), static_cast<uint32_t>(n));
  EXPECT_EQ(Difference(Table(result), Table(local_result)), "");
  for (int i = 0; i < n; ++i) {
    const v1::Job child = GetJob(slurm.port(), ChildId(id, i));
    EXPECT_EQ(child.state(), v1::SUCCEEDED) << child.id();
    EXPECT_EQ(child.parent_id(), id);
    EXPECT_EQ(child.progress().fraction(), 1.0) << child.id();
    EXPECT_GT(child.start_time_ms(), 0) << child.id();
    EXPECT_GE(child.end_time_ms(), child.start_time_ms()) << child.id();
    EXPECT_EQ(Difference(Stripped(Result(slurm.port(), child.id())), local_children[i]), "") << child.id();
    // Its exports came along from the spool.
    EXPECT_FALSE(Export(slurm.port(), child.id(), "animation.csv").empty()) << child.id();
  }

  // One submission: one task list over all the children, in order ...
  const auto lists = TaskLists();
  ASSERT_EQ(lists.size(), 1u);
  const std::string batch = lists.begin()->first;
  std::vector<std::string> expected;
  for (int i = 0; i < n; ++i) expected.push_back(ChildId(id, i));
  EXPECT_EQ(lists.begin()->second, expected);
  // ... whose elements Slurm ran, each index once, from as many arrays as the
  // server logged sbatch calls: the leader that computes the shared spaces
  // and one array for the rest, after it. No child had a plain sbatch.
  const std::string log = slurm.stderr_text();
  std::set<std::string> masters, indices;
  for (const std::string& sid : SlurmJobsNamed("gaga-" + batch)) {
    ASSERT_NE(sid.find('_'), std::string::npos) << sid << " is not an array element";
    masters.insert(Master(sid));
    EXPECT_TRUE(indices.insert(sid.substr(sid.find('_') + 1)).second) << sid << " ran twice";
  }
  EXPECT_EQ(indices.size(), static_cast<size_t>(n));
  EXPECT_EQ(static_cast<int>(masters.size()), CountOf(log, "slurm: submitted ")) << log;
  EXPECT_EQ(static_cast<int>(masters.size()), CountOf(log, " of " + batch + " (--array=")) << log;
  EXPECT_LE(masters.size(), 2u) << log;
  EXPECT_EQ(CountOf(log, "slurm: submitted task "), 0) << log;
  EXPECT_EQ(CountOf(log, "ingested the result"), n) << log;
  EXPECT_NE(log.find("study: " + std::to_string(n) + " child jobs handed to the slurm executor as one batch"),
            std::string::npos)
      << log;
}

TEST_F(SlurmStudyTest, CancellingTheStudyCancelsItsArray) {
  // GA runs that do not end by themselves.
  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  const std::string id = Submit(slurm.port(), StudySpec(1000, 2000000));
  const int n = 4;
  // The leader runs (stage and Slurm detail mirrored into the child); the
  // others wait in Slurm on its dependency, PENDING with Slurm's reason.
  v1::Job leader, follower;
  ASSERT_TRUE(PollUntil(60, [&] {
    leader = PollJob(slurm.port(), ChildId(id, 0));
    follower = PollJob(slurm.port(), ChildId(id, n - 1));
    return leader.state() == v1::RUNNING && leader.progress().detail().find(" running") != std::string::npos &&
           !leader.progress().stage().empty() && follower.progress().detail().find("pending") != std::string::npos;
  })) << leader.ShortDebugString() << "\n" << follower.ShortDebugString() << "\n" << slurm.stderr_text();
  EXPECT_EQ(follower.state(), v1::PENDING);
  EXPECT_NE(SlurmIdIn(leader.progress().detail()).find('_'), std::string::npos) << leader.progress().detail();
  const v1::Job parent = GetJob(slurm.port(), id);
  EXPECT_EQ(parent.state(), v1::RUNNING);
  EXPECT_NE(parent.progress().detail().find("0 of 4 child jobs done, 1 running"), std::string::npos)
      << parent.progress().detail();
  const auto lists = TaskLists();
  ASSERT_EQ(lists.size(), 1u);
  const std::string name = "gaga-" + lists.begin()->first;
  ASSERT_EQ(LiveSlurmJobsNamed(name), n);

  const auto t0 = std::chrono::steady_clock::now();
  const auto r = HttpCall(slurm.port(), "POST", "/v1/jobs/" + id + ":cancel");
  ASSERT_EQ(r.status, 200) << r.body;
  const v1::Job cancelled = WaitEnded(slurm.port(), id, 30);
  EXPECT_EQ(cancelled.state(), v1::CANCELLED) << cancelled.ShortDebugString();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  for (int i = 0; i < n; ++i) EXPECT_EQ(GetJob(slurm.port(), ChildId(id, i)).state(), v1::CANCELLED) << i;
  // Slurm no longer runs or queues any of them.
  EXPECT_TRUE(PollUntil(15, [&] { return LiveSlurmJobsNamed(name) == 0; })) << ReadText((dir_ / "squeue_live.log").string());
  EXPECT_NE(slurm.stderr_text().find("slurm: cancelled Slurm job(s) "), std::string::npos) << slurm.stderr_text();
}

TEST_F(SlurmStudyTest, AChildKilledWithScancelSignalKillIsRetriedAndTheStudyCompletes) {
  const std::string spec = StudySpec(1000, 40000, 1);
  const int n = 2;
  ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
  const std::string id = Submit(slurm.port(), spec);
  v1::Job running;
  ASSERT_TRUE(PollUntil(60, [&] {
    running = PollJob(slurm.port(), ChildId(id, 0));
    return Ended(running.state()) || (running.state() == v1::RUNNING && running.progress().stage() == "find_path");
  })) << running.ShortDebugString() << slurm.stderr_text();
  ASSERT_EQ(running.state(), v1::RUNNING) << "the child ended before the kill; make it longer";
  const std::string killed = SlurmIdIn(running.progress().detail());
  ASSERT_FALSE(killed.empty()) << running.progress().detail();
  ASSERT_EQ(RunProgram({"/usr/bin/scancel", "--signal=KILL", killed}, (dir_ / "scancel.log").string()), 0)
      << ReadText((dir_ / "scancel.log.err").string());

  const v1::Job done = WaitEnded(slurm.port(), id);
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message() << "\n" << slurm.stderr_text();
  const std::string log = slurm.stderr_text();
  EXPECT_NE(log.find("Slurm job " + killed + " ended"), std::string::npos) << log;
  EXPECT_NE(log.find("task " + ChildId(id, 0) + ": "), std::string::npos) << log;
  EXPECT_NE(log.find("submitting it again (attempt 2 of 3)"), std::string::npos) << log;
  EXPECT_EQ(CountOf(log, "slurm: resubmitted 1 task(s) of "), 1) << log;
  EXPECT_EQ(CountOf(log, "ingested the result"), n) << log;
  const v1::JobResult result = Result(slurm.port(), id);
  EXPECT_EQ(result.study().succeeded(), static_cast<uint32_t>(n));
  EXPECT_EQ(result.study().failed(), 0u);

  // The retried child's result is the one a local run gives.
  v1::JobResult local_result;
  std::string local_csv;
  std::vector<v1::JobResult> local_children;
  RunLocally(spec, n, &local_result, &local_csv, &local_children);
  EXPECT_EQ(Export(slurm.port(), id, "study.csv"), local_csv);
  EXPECT_EQ(Difference(Stripped(Result(slurm.port(), ChildId(id, 0))), local_children[0]), "");
}

TEST_F(SlurmStudyTest, AServerKilledWhileChildrenRunReattachesAndIngestsEachResultOnce) {
  const std::string spec = StudySpec(1000, 25000);
  const int n = 4;
  std::string id, first_log;
  {
    ServerProcess slurm(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
    ASSERT_TRUE(slurm.Start()) << slurm.stderr_text();
    id = Submit(slurm.port(), spec);
    // Every child is in Slurm, and one runs.
    ASSERT_TRUE(PollUntil(60, [&] {
      int in_slurm = 0, running = 0;
      for (int i = 0; i < n; ++i) {
        const v1::Job c = PollJob(slurm.port(), ChildId(id, i));
        in_slurm += !SlurmIdIn(c.progress().detail()).empty();
        running += c.state() == v1::RUNNING;
      }
      return in_slurm == n && running > 0;
    })) << slurm.stderr_text();
    EXPECT_EQ(slurm.Stop(SIGKILL), 128 + SIGKILL);
    first_log = slurm.stderr_text();
  }
  ASSERT_EQ(CountOf(first_log, "ingested the result"), 0) << "a child ended before the kill; make them longer";
  // The tasks go on without the server.
  std::vector<std::string> child_ids;
  for (int i = 0; i < n; ++i) child_ids.push_back(ChildId(id, i));
  const std::string at_kill = TaskFiles(child_ids);
  ASSERT_TRUE(SomeTaskMovesOn(child_ids, at_kill)) << "no child moved on without the server: " << at_kill;
  ServerProcess again(GAGA_SERVER_BIN, Db("slurm.db"), SlurmArgs());
  ASSERT_TRUE(again.Start()) << again.stderr_text();
  const v1::Job done = WaitEnded(again.port(), id);
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error().message() << "\n" << again.stderr_text();
  const std::string second_log = again.stderr_text();
  // No sbatch after the restart: every task was reattached.
  EXPECT_EQ(CountOf(second_log, "slurm: submitted "), 0) << second_log;
  EXPECT_EQ(CountOf(second_log, "slurm: resubmitted "), 0) << second_log;
  EXPECT_EQ(CountOf(second_log, ": reattached to Slurm job "), n) << second_log;
  for (int i = 0; i < n; ++i) {
    const std::string cid = ChildId(id, i);
    EXPECT_EQ(CountOf(first_log + second_log, "task " + cid + ": ingested the result"), 1) << cid;
    EXPECT_EQ(GetJob(again.port(), cid).state(), v1::SUCCEEDED) << cid;
    EXPECT_TRUE(Result(again.port(), cid).has_gait()) << cid;
  }
  const v1::JobResult result = Result(again.port(), id);
  EXPECT_EQ(result.study().succeeded(), static_cast<uint32_t>(n));
  // One row per child: nothing was created twice.
  const auto list = Parse<v1::ListJobsResponse>(HttpCall(again.port(), "GET", "/v1/jobs?page_size=100").body);
  std::map<std::string, int> rows;
  for (const v1::Job& j : list.jobs()) rows[j.id()] += 1;
  int children = 0;
  for (const v1::Job& j : list.jobs()) children += j.parent_id() == id;
  EXPECT_EQ(children, n);
  for (const auto& [jid, count] : rows) EXPECT_EQ(count, 1) << jid;
  EXPECT_EQ(list.jobs_size(), n + 1);
  // Slurm ran each element once: one task list, each index once.
  const auto lists = TaskLists();
  ASSERT_EQ(lists.size(), 1u);
  std::set<std::string> indices;
  for (const std::string& sid : SlurmJobsNamed("gaga-" + lists.begin()->first)) {
    EXPECT_TRUE(indices.insert(sid.substr(sid.find('_') + 1)).second) << sid << " ran twice";
  }
  EXPECT_EQ(indices.size(), static_cast<size_t>(n));
}

}  // namespace
}  // namespace gaga
