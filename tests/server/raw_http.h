// Test helpers for hostile HTTP: send exact request bytes (no client-side
// normalisation of the target, like curl --path-as-is) to 127.0.0.1:port and
// read one response within a deadline; hold plain idle or half-sent
// connections; read a process's CPU time and open descriptors from /proc.
// Each call uses its own connection and io_context; not thread-safe by itself.
#ifndef GAGA_TESTS_SERVER_RAW_HTTP_H_
#define GAGA_TESTS_SERVER_RAW_HTTP_H_

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <utility>  // before Asio: boost 1.74 awaitable.hpp uses std::exchange

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <cctype>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "tests/server/http_client.h"

namespace gaga::testing {

struct RawReply {
  int status = 0;     // 0: no complete response (see error)
  std::string error;  // why not, e.g. "timeout"
  std::map<std::string, std::string> headers;  // names in lower case
  std::string body;
};

// Writes `request` as is and reads one response, all within `timeout`.
inline RawReply RawRequest(int port, const std::string& request,
                           std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
  namespace beast = boost::beast;
  namespace http = beast::http;
  namespace net = boost::asio;
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(512u << 20);
  RawReply out;
  stream.expires_after(timeout);
  const net::ip::tcp::endpoint endpoint = LoopbackEndpoint(port);
  stream.async_connect(endpoint, [&](beast::error_code ec) {
    if (ec) {
      out.error = "connect: " + ec.message();
      return;
    }
    net::async_write(stream, net::buffer(request), [&](beast::error_code, size_t) {
      // Read even after a write error: the server may answer early and close.
      http::async_read(stream, buffer, parser, [&](beast::error_code rec, size_t) {
        if (rec) out.error = "read: " + rec.message();
      });
    });
  });
  ioc.run();
  if (out.error.empty() && parser.is_done()) {
    const auto& res = parser.get();
    out.status = static_cast<int>(res.result_int());
    for (const auto& field : res) {
      std::string name(field.name_string());
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      out.headers[name] = std::string(field.value());
    }
    out.body = res.body();
  }
  return out;
}

// GET `target` exactly as given, on a connection closed after the response.
inline RawReply RawGet(int port, const std::string& target,
                       std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
  return RawRequest(port, "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n", timeout);
}

// A request with a body, on a connection closed after the response.
inline RawReply RawPost(int port, const std::string& target, const std::string& body,
                        std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
  return RawRequest(port,
                    "POST " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n" +
                        "Content-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
                        "\r\n\r\n" + body,
                    timeout);
}

// A plain TCP connection to 127.0.0.1:port that sends `first_bytes` (maybe
// none) and then nothing; closed on destruction. fd() < 0 if connect failed.
class HeldConnection {
 public:
  HeldConnection(int port, const std::string& first_bytes = "") {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a = {};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd_ >= 0 && ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
    if (fd_ >= 0 && !first_bytes.empty()) (void)!::write(fd_, first_bytes.data(), first_bytes.size());
  }
  ~HeldConnection() {
    if (fd_ >= 0) ::close(fd_);
  }
  HeldConnection(const HeldConnection&) = delete;
  HeldConnection& operator=(const HeldConnection&) = delete;
  int fd() const { return fd_; }

 private:
  int fd_ = -1;
};

// User plus system CPU time of a process, seconds (from /proc/PID/stat).
inline double ProcessCpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t close = stat.rfind(')');  // the command name may hold spaces
  if (close == std::string::npos) return -1;
  std::istringstream fields(stat.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; fields >> field; ++i) {  // field 3 is the state
    if (i == 14) utime = std::stod(field);
    if (i == 15) {
      stime = std::stod(field);
      break;
    }
  }
  return (utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

// How many of a process's open descriptors are sockets.
inline int ProcessSocketCount(pid_t pid) {
  int n = 0;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec)) {
    std::error_code lec;
    if (std::filesystem::read_symlink(e.path(), lec).string().rfind("socket:", 0) == 0) ++n;
  }
  return n;
}

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_RAW_HTTP_H_
