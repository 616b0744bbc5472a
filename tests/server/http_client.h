// Test helper: one blocking HTTP/1.1 request to 127.0.0.1:port (Boost.Beast)
// with a JSON content type and an optional bearer token: the status, body and
// Content-Type of the reply. Not thread-safe by itself; each call uses its own
// connection.
#ifndef GAGA_TESTS_SERVER_HTTP_CLIENT_H_
#define GAGA_TESTS_SERVER_HTTP_CLIENT_H_

#include <utility>  // before Asio: boost 1.74 awaitable.hpp uses std::exchange

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <string>

namespace gaga::testing {

struct HttpReply {
  int status = 0;  // 0: no connection
  std::string body;
  std::string content_type;
};

// 127.0.0.1:`port`.
inline boost::asio::ip::tcp::endpoint LoopbackEndpoint(int port) {
  return {boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)};
}

// `method` e.g. "GET"; a non-empty `token` goes as "Authorization: Bearer TOKEN".
inline HttpReply HttpCall(int port, const std::string& method, const std::string& target,
                          const std::string& body = "", const std::string& token = "") {
  namespace beast = boost::beast;
  namespace http = beast::http;
  boost::asio::io_context ioc;
  beast::tcp_stream stream(ioc);
  beast::error_code ec;
  stream.connect(LoopbackEndpoint(port), ec);
  if (ec) return {};
  http::request<http::string_body> req{http::string_to_verb(method), target, 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::content_type, "application/json");
  if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
  req.body() = body;
  req.prepare_payload();
  http::write(stream, req, ec);  // an oversized body may be cut off by the server's early reply
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(stream, buf, res, ec);
  HttpReply r{static_cast<int>(res.result_int()), res.body(), std::string(res[http::field::content_type])};
  stream.socket().shutdown(boost::asio::ip::tcp::socket::shutdown_both, ec);
  return r;
}

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_HTTP_CLIENT_H_
