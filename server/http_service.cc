#include "server/http_service.h"

#include <utility>  // before Asio: boost 1.74 awaitable.hpp uses std::exchange

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/json_util.h"
#include "core/space_view.h"
#include "server/catalog.h"
#include "server/job_space.h"
#include "server/job_spec.h"
#include "server/provenance_service.h"
#include "spdlog/spdlog.h"

namespace gaga {
namespace {

namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

int HttpStatusFor(absl::StatusCode c) {
  switch (c) {
    case absl::StatusCode::kOk: return 200;
    case absl::StatusCode::kInvalidArgument: return 400;
    case absl::StatusCode::kFailedPrecondition: return 409;
    case absl::StatusCode::kOutOfRange: return 400;
    case absl::StatusCode::kUnauthenticated: return 401;
    case absl::StatusCode::kPermissionDenied: return 403;
    case absl::StatusCode::kNotFound: return 404;
    case absl::StatusCode::kAlreadyExists: return 409;
    case absl::StatusCode::kAborted: return 409;
    case absl::StatusCode::kResourceExhausted: return 429;
    case absl::StatusCode::kCancelled: return 499;
    case absl::StatusCode::kUnimplemented: return 501;
    case absl::StatusCode::kUnavailable: return 503;
    case absl::StatusCode::kDeadlineExceeded: return 504;
    default: return 500;
  }
}

std::string ToJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  std::string s;
  (void)google::protobuf::util::MessageToJsonString(m, &s, o);
  return s;
}

std::string JsonEscape(const std::string& s) {
  static const char* kHex = "0123456789abcdef";
  std::string out;
  for (char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (u < 0x20) {
      out += "\\u00";
      out += kHex[u >> 4];
      out += kHex[u & 15];
    } else {
      out += c;
    }
  }
  return out;
}

template <typename T>
HttpResponse Json(const absl::StatusOr<T>& r) {
  if (!r.ok()) return ErrorResponse(r.status());
  return {200, "application/json", ToJson(*r)};
}

std::map<std::string, std::string> ParseQuery(const std::string& q) {
  std::map<std::string, std::string> out;
  std::stringstream ss(q);
  std::string kv;
  while (std::getline(ss, kv, '&')) {
    const size_t eq = kv.find('=');
    if (eq == std::string::npos) {
      out[kv] = "";
    } else {
      out[kv.substr(0, eq)] = kv.substr(eq + 1);
    }
  }
  return out;
}

HttpResponse Static(const HttpOptions& opts, std::string path) {
  if (opts.web_dir.empty()) return ErrorResponse(absl::NotFoundError("no web directory configured"));
  if (path == "/") path = "/index.html";
  if (path.find("..") != std::string::npos) return ErrorResponse(absl::InvalidArgumentError("bad path"));
  const std::filesystem::path file = std::filesystem::path(opts.web_dir) / path.substr(1);
  std::ifstream in(file, std::ios::binary);
  if (!in) return ErrorResponse(absl::NotFoundError(absl::StrCat("no such file: ", path)));
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string ext = file.extension().string();
  const std::string type = ext == ".html" ? "text/html; charset=utf-8"
                           : ext == ".js" ? "text/javascript"
                           : ext == ".css" ? "text/css"
                           : ext == ".svg" ? "image/svg+xml"
                                           : "application/octet-stream";
  return {200, type, ss.str()};
}

}  // namespace

HttpResponse ErrorResponse(const absl::Status& s) {
  const int http_status = HttpStatusFor(s.code());
  std::string body = absl::StrCat("{\"error\": {\"code\": ", http_status, ", \"status\": \"",
                                  absl::StatusCodeToString(s.code()), "\", \"message\": \"",
                                  JsonEscape(std::string(s.message())), "\", \"field_violations\": [");
  bool first = true;
  for (const v1::FieldViolation& v : ViolationsFromStatus(s)) {
    absl::StrAppend(&body, first ? "" : ", ", "{\"field\": \"", JsonEscape(v.field()), "\", \"description\": \"",
                    JsonEscape(v.description()), "\"");
    if (v.line() > 0) absl::StrAppend(&body, ", \"line\": ", v.line(), ", \"column\": ", v.column());
    absl::StrAppend(&body, "}");
    first = false;
  }
  absl::StrAppend(&body, "]}}");
  return {http_status, "application/json", body};
}

HttpResponse HandleHttp(JobManager& jobs, const HttpOptions& opts, const HttpRequest& req) {
  const size_t qpos = req.target.find('?');
  const std::string path = req.target.substr(0, qpos);
  const std::map<std::string, std::string> query =
      qpos == std::string::npos ? std::map<std::string, std::string>{} : ParseQuery(req.target.substr(qpos + 1));
  auto q = [&](const char* k) {
    auto it = query.find(k);
    return it == query.end() ? std::string() : it->second;
  };
  if (!opts.token.empty() && req.method != "GET" && req.method != "HEAD" &&
      req.authorization != "Bearer " + opts.token) {
    return ErrorResponse(absl::UnauthenticatedError("this call changes state and needs 'Authorization: Bearer <token>'"));
  }
  if (path == "/healthz") {
    // "status": whether it answers (NOT_SERVING, 503, while draining);
    // "accepting_work": whether new jobs and uploads can be stored, with the
    // reason when not. ?accepting_work=true makes that false a 503 too (a
    // load balancer's readiness check).
    const JobManagerHealth h = jobs.Health();
    const bool accepting = h.accepting_work && !opts.draining;
    std::string body = absl::StrCat("{\"status\": \"", opts.draining ? "NOT_SERVING" : "SERVING",
                                    "\", \"accepting_work\": ", accepting ? "true" : "false");
    if (!accepting) {
      const absl::Status why = h.reason.ok() ? absl::UnavailableError("the server is shutting down") : h.reason;
      absl::StrAppend(&body, ", \"code\": \"", absl::StatusCodeToString(why.code()), "\", \"reason\": \"",
                      JsonEscape(std::string(why.message())), "\"");
    }
    absl::StrAppend(&body, ", \"unrecorded_outcomes\": ", h.unrecorded_outcomes, "}");
    const bool ready_check = q("accepting_work") == "true";
    return {opts.draining || (ready_check && !accepting) ? 503 : 200, "application/json", body};
  }
  const ModelRegistry& models = opts.models ? *opts.models : ModelRegistry::BuiltinOnly();
  if (path == "/v1/models" && req.method == "GET") return Json(models.List());
  if (path == "/v1/models" && req.method == "POST") {
    v1::UploadModelRequest r;
    r.set_content(req.body);
    r.set_format(q("format"));
    r.set_name(q("name"));
    return Json(models.Upload(r));
  }
  if (path == "/v1/models:validate" && req.method == "POST") {
    v1::ValidateModelRequest r;
    r.set_content(req.body);
    r.set_format(q("format"));
    return Json(ValidateModel(r));
  }
  if (path.rfind("/v1/models/", 0) == 0 && req.method == "GET") return Json(models.Get(path.substr(11)));
  if (path.rfind("/v1/models/", 0) == 0 && req.method == "DELETE") {
    const absl::Status s = models.Delete(path.substr(11));
    return s.ok() ? HttpResponse{200, "application/json", "{}"} : ErrorResponse(s);
  }
  if (path == "/v1/cache" && req.method == "GET") {
    if (!opts.cache) return ErrorResponse(absl::UnavailableError("no stage cache"));
    return Json(GetCacheStats(opts.cache));
  }
  if (path == "/v1/cache:evict" && req.method == "POST") {
    if (!opts.cache) return ErrorResponse(absl::UnavailableError("no stage cache"));
    const absl::Status s = EvictCache(opts.cache);
    return s.ok() ? HttpResponse{200, "application/json", "{}"} : ErrorResponse(s);
  }
  if (path == "/v1/jobs") {
    if (req.method == "POST") {
      absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(req.body);
      if (!spec.ok()) return ErrorResponse(spec.status());
      v1::SubmitJobRequest r;
      *r.mutable_spec() = *spec;
      r.set_request_id(q("request_id"));
      if (!q("priority").empty()) {
        char* end = nullptr;
        const long p = std::strtol(q("priority").c_str(), &end, 10);
        if (*end != '\0') {
          v1::FieldViolation v;
          v.set_field("priority");
          v.set_description("must be an integer");
          return ErrorResponse(InvalidArgumentWithViolations({v}));
        }
        r.set_priority(static_cast<int32_t>(p));
      }
      return Json(jobs.Submit(r));
    }
    if (req.method == "GET") {
      v1::ListJobsRequest r;
      r.set_page_size(std::atoi(q("page_size").c_str()));
      r.set_page_token(q("page_token"));
      r.set_model(q("model"));
      if (!q("state").empty()) {
        v1::JobState st;
        if (!v1::JobState_Parse(q("state"), &st)) {
          v1::FieldViolation v;
          v.set_field("state");
          v.set_description("must be PENDING, RUNNING, SUCCEEDED, FAILED or CANCELLED");
          return ErrorResponse(InvalidArgumentWithViolations({v}));
        }
        r.set_state(st);
      }
      return Json(jobs.List(r));
    }
    return ErrorResponse(absl::UnimplementedError(absl::StrCat(req.method, " ", path, " is not supported")));
  }
  if (path.rfind("/v1/jobs/", 0) == 0) {
    std::string rest = path.substr(9);
    if (rest.size() > 7 && rest.ends_with(":cancel") && req.method == "POST") {
      return Json(jobs.Cancel(rest.substr(0, rest.size() - 7)));
    }
    if (rest.size() > 10 && rest.ends_with(":reproduce") && req.method == "POST") {  // server/provenance_service.h
      v1::ReproduceJobRequest r;
      r.set_id(rest.substr(0, rest.size() - 10));
      r.set_force(q("force") == "true" || q("force") == "1");
      return Json(ReproduceJob(jobs, r));
    }
    const size_t slash = rest.find('/');
    const std::string id = rest.substr(0, slash);
    if (slash == std::string::npos) {
      if (req.method == "GET") return Json(jobs.Get(id));
      if (req.method == "DELETE") {
        const absl::Status s = jobs.Delete(id);
        return s.ok() ? HttpResponse{200, "application/json", "{}"} : ErrorResponse(s);
      }
    } else if (rest.substr(slash) == "/result" && req.method == "GET") {
      return Json(jobs.Result(id));
    } else if (rest.substr(slash) == "/methods" && req.method == "GET") {
      return Json(GetJobMethods(jobs, id));
    } else if (rest.substr(slash) == "/space" && req.method == "GET") {
      // ?limit=N, N in [1, 200000] (default 20000): see server/job_space.h.
      int64_t limit = 0;
      if (query.count("limit")) {
        const std::string& text = query.at("limit");
        char* end = nullptr;
        limit = std::strtoll(text.c_str(), &end, 10);
        if (text.empty() || *end != '\0') {
          v1::FieldViolation v;
          v.set_field("limit");
          v.set_description(absl::StrCat("must be an integer in [1, ", kMaxSpaceViewLimit, "], got '", text, "'"));
          return ErrorResponse(InvalidArgumentWithViolations({v}));
        }
      }
      return Json(GetJobSpace(jobs, jobs.cache(), id, limit));
    } else if (rest.compare(slash, 9, "/exports/") == 0 && req.method == "GET") {
      absl::StatusOr<v1::Export> e = jobs.GetExport(id, rest.substr(slash + 9));
      if (!e.ok()) return ErrorResponse(e.status());
      return {200, e->content_type(), e->data()};
    }
    return ErrorResponse(absl::NotFoundError(absl::StrCat("no route for ", req.method, " ", path)));
  }
  if (req.method == "GET") return Static(opts, path);
  return ErrorResponse(absl::NotFoundError(absl::StrCat("no route for ", req.method, " ", path)));
}

// ---- The Beast server: async accept and keep-alive sessions on a thread pool.

struct HttpServer::Impl {
  JobManager* jobs;
  HttpOptions options;
  std::atomic<bool> draining{false};
  net::io_context ioc;
  tcp::acceptor acceptor{ioc};
  std::vector<std::thread> threads;

  class Session : public std::enable_shared_from_this<Session> {
   public:
    Session(tcp::socket socket, Impl* impl) : stream_(std::move(socket)), impl_(impl) {}
    void Start() { Read(); }

   private:
    void Read() {
      parser_.emplace();
      parser_->body_limit(impl_->options.max_body_bytes);
      stream_.expires_after(std::chrono::seconds(60));
      http::async_read(stream_, buffer_, *parser_,
                       [self = shared_from_this()](beast::error_code ec, size_t) { self->OnRead(ec); });
    }
    void OnRead(beast::error_code ec) {
      if (ec == http::error::end_of_stream || ec == net::error::operation_aborted || ec == beast::error::timeout) {
        stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
        return;
      }
      HttpResponse r;
      bool keep_alive = false;
      if (ec == http::error::body_limit) {
        r = ErrorResponse(absl::ResourceExhaustedError(
            absl::StrCat("request body larger than ", impl_->options.max_body_bytes, " bytes")));
        r.status = 413;  // Payload Too Large; the JSON keeps the canonical RESOURCE_EXHAUSTED
      } else if (ec) {
        r = ErrorResponse(absl::InvalidArgumentError(absl::StrCat("malformed HTTP request: ", ec.message())));
      } else {
        const auto& req = parser_->get();
        keep_alive = req.keep_alive();
        HttpOptions opts = impl_->options;
        opts.draining = impl_->draining.load();
        r = HandleHttp(*impl_->jobs, opts,
                       {std::string(req.method_string()), std::string(req.target()), req.body(),
                        std::string(req[http::field::authorization])});
      }
      auto res = std::make_shared<http::response<http::string_body>>(static_cast<http::status>(r.status), 11);
      res->set(http::field::server, "gaga-server");
      res->set(http::field::content_type, r.content_type);
      res->keep_alive(keep_alive);
      res->body() = std::move(r.body);
      res->prepare_payload();
      http::async_write(stream_, *res, [self = shared_from_this(), res, keep_alive](beast::error_code wec, size_t) {
        if (!wec && keep_alive) {
          self->Read();
        } else {
          beast::error_code ignored;
          self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
        }
      });
    }

    beast::tcp_stream stream_;
    beast::flat_buffer buffer_;
    std::optional<http::request_parser<http::string_body>> parser_;
    Impl* impl_;
  };

  void Accept() {
    acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec) {
        if (ec == net::error::operation_aborted) return;
      } else {
        std::make_shared<Session>(std::move(socket), this)->Start();
      }
      Accept();
    });
  }
};

HttpServer::HttpServer(JobManager* jobs, HttpOptions options) : impl_(std::make_unique<Impl>()) {
  impl_->jobs = jobs;
  impl_->options = std::move(options);
}

HttpServer::~HttpServer() { Stop(); }

absl::Status HttpServer::Start(const std::string& listen, int threads) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos) return absl::InvalidArgumentError("http-listen: expected host:port");
  beast::error_code ec;
  const auto address = net::ip::make_address(listen.substr(0, colon), ec);
  if (ec) return absl::InvalidArgumentError(absl::StrCat("http-listen: bad address '", listen, "'"));
  const tcp::endpoint endpoint(address, static_cast<unsigned short>(std::atoi(listen.substr(colon + 1).c_str())));
  impl_->acceptor.open(endpoint.protocol(), ec);
  if (!ec) impl_->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl_->acceptor.bind(endpoint, ec);
  if (!ec) impl_->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return absl::UnavailableError(absl::StrCat("http-listen: cannot listen on '", listen, "': ", ec.message()));
  port_ = impl_->acceptor.local_endpoint().port();
  impl_->Accept();
  for (int i = 0; i < std::max(1, threads); ++i) impl_->threads.emplace_back([this] { impl_->ioc.run(); });
  return absl::OkStatus();
}

void HttpServer::SetDraining(bool draining) { impl_->draining = draining; }

void HttpServer::Stop() {
  if (impl_->threads.empty()) return;
  net::post(impl_->ioc, [this] {
    beast::error_code ec;
    impl_->acceptor.close(ec);
  });
  impl_->ioc.stop();
  for (auto& t : impl_->threads) t.join();
  impl_->threads.clear();
}

}  // namespace gaga
