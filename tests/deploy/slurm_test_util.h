// Shared by the tests on the one-node Slurm cluster (ctest fixture "slurm"):
// a per-test directory with a spool, skipped when Slurm is not installed and
// failed when it is not running; the Slurm jobs a test leaves behind are
// cancelled in TearDown so they do not hold the CPUs.
#ifndef GAGA_TESTS_DEPLOY_SLURM_TEST_UTIL_H_
#define GAGA_TESTS_DEPLOY_SLURM_TEST_UTIL_H_

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "tests/server/process_util.h"
#include "tests/server/rest_json.h"

namespace gaga::testing {

// A small Tyrannosaurus job spec (8 deg space, a short GA with this seed).
inline std::string TyrannosaurusSpec(int seed, int population = 200, int iterations = 300) {
  return R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8}, "ga": {"population": )" +
         std::to_string(population) + R"(, "iterations": )" + std::to_string(iterations) +
         R"(, "seed": )" + std::to_string(seed) + "}}";
}

inline bool Ended(v1::JobState s) { return s == v1::SUCCEEDED || s == v1::FAILED || s == v1::CANCELLED; }

// Polls `done()` every 100 ms until it holds (true) or `timeout_s` passes (false).
template <typename F>
bool PollUntil(double timeout_s, F done) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!done()) {
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() >= timeout_s) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return true;
}

// Polls the job every 100 ms until `done(job)` or the timeout; returns the last job seen.
template <typename F>
v1::Job WaitUntil(int port, const std::string& id, double timeout_s, F done) {
  const auto t0 = std::chrono::steady_clock::now();
  v1::Job job;
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < timeout_s) {
    job = GetJob(port, id);
    if (done(job)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return job;
}
inline v1::Job WaitEnded(int port, const std::string& id, double timeout_s = 150) {
  return WaitUntil(port, id, timeout_s, [](const v1::Job& j) { return Ended(j.state()); });
}

// Occurrences of `needle` in `text` (log lines, say).
inline int CountOf(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

// Cancels the Slurm jobs whose working directory is under `dir`.
inline void CancelJobsUnder(const std::filesystem::path& dir) {
  const std::string log = (dir / "squeue_left.log").string();
  if (RunProgram({"/usr/bin/squeue", "-h", "-o", "%i|%Z"}, log) != 0) return;
  std::istringstream in(ReadText(log));
  std::vector<std::string> argv = {"/usr/bin/scancel"};
  for (std::string line; std::getline(in, line);) {
    const size_t bar = line.find('|');
    if (bar != std::string::npos && line.compare(bar + 1, dir.string().size(), dir.string()) == 0)
      argv.push_back(line.substr(0, bar));
  }
  if (argv.size() > 1) RunProgram(argv, log);
}

class SlurmTest : public ::testing::Test {
 protected:
  // `prefix` names the test's directory under the temp directory.
  explicit SlurmTest(std::string prefix) : prefix_(std::move(prefix)) {}
  void SetUp() override {
    namespace fs = std::filesystem;
    if (!fs::exists("/usr/bin/sbatch") || !fs::exists("/usr/bin/sinfo")) {
      GTEST_SKIP() << "Slurm is not installed (apt-get install slurm-wlm munge)";
    }
    dir_ = fs::temp_directory_path() / (prefix_ + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(spool());
    ASSERT_EQ(RunProgram({"/usr/bin/sinfo", "-h", "-o", "%T"}, (dir_ / "sinfo.log").string()), 0)
        << "Slurm is installed but not running: deploy/slurm/start-local.sh (ctest runs it as slurm_start)";
  }
  void TearDown() override {
    if (dir_.empty()) return;
    CancelJobsUnder(dir_);
    std::filesystem::remove_all(dir_);
  }
  std::string spool() const { return (dir_ / "spool").string(); }
  std::string Db(const std::string& name) const { return (dir_ / name).string(); }
  // scontrol's view of a Slurm job: its state ("" when Slurm does not know it).
  std::string SlurmState(const std::string& slurm_id) const {
    const std::string log = (dir_ / "scontrol.log").string();
    if (RunProgram({"/usr/bin/scontrol", "show", "job", slurm_id}, log) != 0) return "";
    std::smatch m;
    const std::string text = ReadText(log);
    static const std::regex re("JobState=([A-Z_]+)");
    return std::regex_search(text, m, re) ? m[1].str() : "";
  }
  // What tasks `ids` have left in the spool: each one's progress.json (a task
  // rewrites it at most once a second while it runs) and whether it wrote
  // its outcome.
  std::string TaskFiles(const std::vector<std::string>& ids) const {
    std::string all;
    for (const std::string& id : ids) {
      const std::filesystem::path task = std::filesystem::path(spool()) / "tasks" / id;
      all += ReadText((task / "progress.json").string()) +
             (std::filesystem::exists(task / "outcome.json") ? "|ended\n" : "\n");
    }
    return all;
  }
  // True once one of tasks `ids` moves on from what TaskFiles read as
  // `before` (within `timeout_s`): the tasks run without a server.
  bool SomeTaskMovesOn(const std::vector<std::string>& ids, const std::string& before, double timeout_s = 60) const {
    return PollUntil(timeout_s, [&] { return TaskFiles(ids) != before; });
  }
  // `gaga-server serve` flags for the Slurm executor on this test's spool.
  std::vector<std::string> SlurmArgs() const {
    return {"--executor", "slurm", "--slurm-spool", spool(), "--slurm-cpus-per-task", "1", "--slurm-poll-ms", "200",
            "--threads-per-job", "1"};
  }

  std::filesystem::path dir_;

 private:
  std::string prefix_;
};

}  // namespace gaga::testing

#endif  // GAGA_TESTS_DEPLOY_SLURM_TEST_UTIL_H_
