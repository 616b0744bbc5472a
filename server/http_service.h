// REST/JSON for the same JobService (Boost.Beast over Asio, in the gaga-server
// process) and the static dashboard files. Bodies are the proto JSON mapping
// with proto field names; errors are
//   {"error": {"code": <http>, "status": "INVALID_ARGUMENT", "message": "...",
//              "field_violations": [{"field": "...", "description": "...",
//                                    "line": 3, "column": 5}]}}   (line/column: uploaded files only)
// with the absl code mapped onto the matching HTTP status.
//
// Routes: POST /v1/jobs (body: a job spec; ?request_id=&priority=),
// GET /v1/jobs (?page_size=&page_token=&state=&model=), GET /v1/jobs/{id},
// POST /v1/jobs/{id}:cancel, DELETE /v1/jobs/{id}, GET /v1/jobs/{id}/result,
// GET /v1/jobs/{id}/exports/{name}, GET /v1/jobs/{id}/space (?limit=),
// GET /v1/models, GET /v1/models/{name},
// POST /v1/models (upload; body: the file; ?name=&format=json),
// DELETE /v1/models/{name}, POST /v1/models:validate (body: the file;
// ?format=json for JSON),
// GET /v1/cache, POST /v1/cache:evict, GET /healthz, and GET of files under the
// web directory at / (index.html for /).
//
// Thread safety: HandleHttp is thread-safe; HttpServer runs its own threads.
#ifndef GAGA_SERVER_HTTP_SERVICE_H_
#define GAGA_SERVER_HTTP_SERVICE_H_

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "server/job_manager.h"
#include "server/model_registry.h"

namespace gaga {

struct HttpRequest {
  std::string method;  // "GET", "POST", "DELETE", ...
  std::string target;  // path and query, e.g. "/v1/jobs?page_size=2"
  std::string body;
  std::string authorization;  // the Authorization header, if any
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
};

struct HttpOptions {
  std::string web_dir;                 // static files; empty: only the API
  size_t max_body_bytes = 1 << 20;     // larger bodies get 413 RESOURCE_EXHAUSTED
  bool draining = false;               // /healthz reports 503 while true
  StageCache* cache = nullptr;         // for /v1/cache (not owned)
  const ModelRegistry* models = nullptr;  // for /v1/models (not owned); nullptr: the built-ins only
  std::string token;                   // non-empty: POST and DELETE need "Authorization: Bearer <token>"
};

// Routes one request (no I/O; used by the server and by tests).
HttpResponse HandleHttp(JobManager& jobs, const HttpOptions& options, const HttpRequest& request);

// The HTTP error body for a status (exposed for the oversize-body path).
HttpResponse ErrorResponse(const absl::Status& status);

class HttpServer {
 public:
  HttpServer(JobManager* jobs, HttpOptions options);
  ~HttpServer();
  // Binds "host:port" (port 0 picks one) and serves on `threads` threads.
  absl::Status Start(const std::string& listen, int threads);
  int port() const { return port_; }
  void SetDraining(bool draining);
  void Stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
};

}  // namespace gaga

#endif  // GAGA_SERVER_HTTP_SERVICE_H_
