// Test helper: a real gaga-server child process on loopback ports it picks
// itself (grpc-listen and http-listen 127.0.0.1:0 unless the arguments or a
// config file say otherwise), reading the ports from its "listening grpc P
// http Q" line. stdout goes to DB.log, stderr (the spdlog lines) to
// DB.log.err. The destructor sends SIGTERM and reaps the process.
#ifndef GAGA_TESTS_SERVER_SERVER_PROCESS_H_
#define GAGA_TESTS_SERVER_SERVER_PROCESS_H_

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace gaga::testing {

class ServerProcess {
 public:
  // `args` follow "serve"; without --config, --grpc-listen/--http-listen
  // default to port 0 and --db to `db`.
  explicit ServerProcess(std::string db, std::string token = "", std::vector<std::string> args = {})
      : db_(std::move(db)), token_(std::move(token)), args_(std::move(args)) {}
  ~ServerProcess() { Kill(SIGTERM); }
  // The next Start() runs the server with RLIMIT_FSIZE at `bytes`: a write
  // past that offset of any file fails (EFBIG), as on a full disk.
  void SetFileSizeLimit(rlim_t bytes) { fsize_limit_ = bytes; }

  // Starts the process and waits (up to 10 s) for its listening line.
  void Start() {
    log_ = db_ + ".log";
    std::remove(log_.c_str());
    std::vector<std::string> argv = {GAGA_SERVER_BIN, "serve"};
    bool has_config = false;
    for (const std::string& a : args_) has_config |= a == "--config";
    if (!has_config) {
      argv.insert(argv.end(), {"--grpc-listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0", "--db", db_,
                               "--threads-per-job", "2"});
    }
    argv.insert(argv.end(), args_.begin(), args_.end());
    pid_ = fork();
    if (pid_ == 0) {
      std::freopen(log_.c_str(), "w", stdout);
      std::freopen((log_ + ".err").c_str(), "w", stderr);
      if (!token_.empty()) setenv("GAGA_TOKEN", token_.c_str(), 1);
      if (fsize_limit_ != RLIM_INFINITY) {
        const rlimit limit{fsize_limit_, fsize_limit_};
        setrlimit(RLIMIT_FSIZE, &limit);
      }
      std::vector<char*> c;
      for (std::string& a : argv) c.push_back(a.data());
      c.push_back(nullptr);
      execv(GAGA_SERVER_BIN, c.data());
      _exit(127);
    }
    for (int i = 0; i < 400 && http_port_ == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
      std::ifstream in(log_);
      std::string word;
      while (in >> word) {
        if (word == "grpc") in >> grpc_port_;
        if (word == "http") in >> http_port_;
      }
    }
    ASSERT_GT(http_port_, 0) << "server did not start: " << Stderr();
  }
  // Sends `sig` and waits for the exit; returns the exit status (-1 if not running).
  int Kill(int sig) {
    if (pid_ <= 0) return -1;
    kill(pid_, sig);
    return Wait();
  }
  void Signal(int sig) {
    if (pid_ > 0) kill(pid_, sig);
  }
  // Waits for the process to exit; its wait status.
  int Wait() {
    if (pid_ <= 0) return -1;
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    http_port_ = grpc_port_ = 0;
    return status;
  }
  int port() const { return http_port_; }
  int grpc_port() const { return grpc_port_; }
  pid_t pid() const { return pid_; }
  std::string grpc_address() const { return "127.0.0.1:" + std::to_string(grpc_port_); }
  // The server's log lines so far.
  std::string Stderr() const {
    std::ifstream in(log_ + ".err");
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

 private:
  std::string db_, token_, log_;
  std::vector<std::string> args_;
  pid_t pid_ = -1;
  int http_port_ = 0, grpc_port_ = 0;
  rlim_t fsize_limit_ = RLIM_INFINITY;
};

// Runs a shell command; its exit code, with stdout+stderr in *output.
inline int RunCommand(const std::string& cmd, std::string* output) {
  const std::string file = std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") + "/gaga_cmd_" +
                           std::to_string(::getpid()) + ".out";
  const int status = std::system((cmd + " > " + file + " 2>&1").c_str());
  std::ifstream in(file);
  std::stringstream ss;
  ss << in.rdbuf();
  if (output) *output = ss.str();
  std::remove(file.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_SERVER_PROCESS_H_
