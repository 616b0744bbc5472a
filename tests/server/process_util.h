// Test helpers: run a program to completion with its output in a file, and
// keep a `gaga-server serve` child process on ports it picks itself (read from
// its "listening grpc N http M" line). Real processes, no mocks.
// Not thread-safe; one test thread uses them.
#ifndef GAGA_TESTS_SERVER_PROCESS_UTIL_H_
#define GAGA_TESTS_SERVER_PROCESS_UTIL_H_

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace gaga::testing {

inline std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Exit code of a process whose status waitpid gave (128 + signal if killed).
inline int ExitCode(int status) { return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status); }

// Starts argv[0] with stdout and stderr in `log` (and `log`.err); returns the pid.
inline pid_t Spawn(const std::vector<std::string>& argv, const std::string& log,
                   const std::vector<std::pair<std::string, std::string>>& env = {}) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (!std::freopen(log.c_str(), "w", stdout)) _exit(126);
    if (!std::freopen((log + ".err").c_str(), "w", stderr)) _exit(126);
    for (const auto& [k, v] : env) setenv(k.c_str(), v.c_str(), 1);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  return pid;
}

// Runs a program to completion; returns its exit code.
inline int RunProgram(const std::vector<std::string>& argv, const std::string& log,
                      const std::vector<std::pair<std::string, std::string>>& env = {}) {
  const pid_t pid = Spawn(argv, log, env);
  int status = 0;
  waitpid(pid, &status, 0);
  return ExitCode(status);
}

// A gaga-server serve child on 127.0.0.1 ports of its choosing.
class ServerProcess {
 public:
  ServerProcess(std::string binary, std::string db, std::vector<std::string> extra = {})
      : binary_(std::move(binary)), db_(std::move(db)), extra_(std::move(extra)) {}
  ~ServerProcess() { Stop(SIGTERM); }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // True once the server printed its ports (within ~10 s).
  bool Start() {
    log_ = db_ + ".log";
    std::vector<std::string> argv = {binary_, "serve", "--grpc-listen", "127.0.0.1:0", "--http-listen",
                                     "127.0.0.1:0", "--db", db_};
    argv.insert(argv.end(), extra_.begin(), extra_.end());
    pid_ = Spawn(argv, log_);
    for (int i = 0; i < 400 && http_port_ == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
      std::istringstream in(ReadText(log_));
      std::string word;
      while (in >> word) {
        if (word == "http") in >> http_port_;
      }
    }
    return http_port_ > 0;
  }
  // Signals the server and waits for it; returns its exit code (-1 if not running).
  int Stop(int sig) {
    if (pid_ <= 0) return -1;
    kill(pid_, sig);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    http_port_ = 0;
    return ExitCode(status);
  }
  int port() const { return http_port_; }
  std::string stderr_text() const { return ReadText(log_ + ".err"); }

 private:
  std::string binary_, db_, log_;
  std::vector<std::string> extra_;
  pid_t pid_ = -1;
  int http_port_ = 0;
};

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_PROCESS_UTIL_H_
