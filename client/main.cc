// gaga: the thin command-line client of gaga-server (proto and gRPC only).
//
//   gaga submit SPEC.json [--wait] [--request-id ID] [--priority N]
//   gaga get ID | list [--state S] [--model M] [--page-size N] [--page-token T]
//   gaga cancel ID | delete ID | watch ID
//   gaga result ID [--summary | --methods] [--export NAME] [-o FILE] [--out DIR]
//   gaga reproduce ID [--force] [--wait] [--priority N]
//   gaga models list | models show NAME | models validate FILE
//   gaga models upload FILE [--name N] | models delete NAME
//   gaga cache stats
//   gaga health
//   gaga study run FILE [--wait] [--request-id ID] [--priority N]   (--json: the study's job resource)
//   gaga study table ID [-o FILE] | study plot ID [-o FILE]         (study.csv / study.svg)
// Every subcommand takes --server HOST:PORT, --token, --tls / --tls-ca FILE and
// --json (machine-readable output).
// Exit codes: 0 success, 2 usage error (also an invalid model file), 3 server
// or transport error (also a server that is not SERVING), 4 the job failed or
// was cancelled, 5 a reproduction (reproduce --wait) differs from the original.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "CLI/CLI.hpp"
#include "common/proto_json.h"
#include "common/rich_status.h"
#include "common/summary.h"
#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"

namespace {

constexpr int kExitUsage = 2, kExitServer = 3, kExitJobFailed = 4, kExitDiffers = 5;

// The bearer token from --token or GAGA_TOKEN, sent with every call.
std::string g_token;

void AddToken(grpc::ClientContext* ctx) {
  if (!g_token.empty()) ctx->AddMetadata("authorization", "Bearer " + g_token);
}

// One unary call, `rpc` of `stub`, with the bearer token; its status.
template <typename Stub, typename Request, typename Response>
grpc::Status CallWithToken(Stub& stub, grpc::Status (Stub::*rpc)(grpc::ClientContext*, const Request&, Response*),
                           const Request& request, Response* response) {
  grpc::ClientContext ctx;
  AddToken(&ctx);
  return (stub.*rpc)(&ctx, request, response);
}

// A finished job's result, or the call's status.
grpc::Status FetchResult(gaga::v1::JobService::Stub& stub, const std::string& id, gaga::v1::JobResult* result) {
  gaga::v1::GetJobResultRequest r;
  r.set_id(id);
  return CallWithToken(stub, &gaga::v1::JobService::Stub::GetJobResult, r, result);
}

std::string Json(const google::protobuf::Message& m) { return gaga::ProtoToJsonOrEmpty(m, {.pretty = true}); }

int Fail(const grpc::Status& s) {
  std::cerr << "error: " << s.error_code() << " " << s.error_message() << "\n";
  for (const auto& v : gaga::ViolationsFromGrpcStatus(s)) {
    std::cerr << "  " << v.field();
    if (v.line() > 0) std::cerr << " (line " << v.line() << ", column " << v.column() << ")";
    std::cerr << ": " << v.description() << "\n";
  }
  return kExitServer;
}

bool ReadText(const std::string& path, std::string* out) {
  std::stringstream ss;
  if (path == "-") {
    ss << std::cin.rdbuf();
  } else {
    std::ifstream in(path, std::ios::binary);
    if (!in) return false;
    ss << in.rdbuf();
  }
  *out = ss.str();
  return true;
}

void PrintJob(const gaga::v1::Job& j, bool json) {
  if (json) {
    std::cout << Json(j);
    return;
  }
  std::printf("%s  %-9s  %-14s  %5.1f%%  %s\n", j.id().c_str(), gaga::v1::JobState_Name(j.state()).c_str(),
              j.model().c_str(), 100 * j.progress().fraction(), j.progress().stage().c_str());
  if (j.state() == gaga::v1::FAILED) {
    std::printf("  error %s: %s\n", j.error().code().c_str(), j.error().message().c_str());
    for (const auto& v : j.error().field_violations()) std::printf("    %s: %s\n", v.field().c_str(), v.description().c_str());
  }
}

int JobExit(const gaga::v1::Job& j) {
  return j.state() == gaga::v1::FAILED || j.state() == gaga::v1::CANCELLED ? kExitJobFailed : 0;
}

// Follows a job to its end with a progress bar on stderr (or JSON lines).
// With final_json, the bar is drawn even in JSON mode and only the final job
// resource is printed as JSON.
int Watch(gaga::v1::JobService::Stub& stub, const std::string& id, bool json, bool final_json = false) {
  grpc::ClientContext ctx;
  AddToken(&ctx);
  gaga::v1::WatchJobRequest req;
  req.set_id(id);
  auto reader = stub.WatchJob(&ctx, req);
  gaga::v1::Job job, last;
  bool any = false;
  while (reader->Read(&job)) {
    any = true;
    last = job;
    if (json && !final_json) {
      std::cout << gaga::ProtoToJsonOrEmpty(job) << "\n" << std::flush;
      continue;
    }
    const double f = job.progress().fraction();
    const int filled = static_cast<int>(f * 30 + 0.5);
    // On a terminal, redraw one line (\033[K clears what a longer detail left).
    std::fprintf(stderr, "\r[%s%s] %5.1f%%  %-10s ETA %5.1fs  %-9s%s%s", std::string(filled, '#').c_str(),
                 std::string(30 - filled, '-').c_str(), 100 * f, job.progress().stage().c_str(),
                 job.progress().eta_seconds(), gaga::v1::JobState_Name(job.state()).c_str(),
                 job.progress().detail().empty() ? "" : ("  " + job.progress().detail()).c_str(),
                 isatty(STDERR_FILENO) ? "\033[K" : "");
  }
  if (!json || final_json) std::fprintf(stderr, "\n");
  const grpc::Status s = reader->Finish();
  if (!s.ok()) return Fail(s);
  if (!any) return kExitServer;
  if (!json || final_json) PrintJob(last, json);
  return JobExit(last);
}

bool WriteFile(const std::filesystem::path& path, const std::string& data) {
  std::ofstream out(path, std::ios::binary);
  out << data;
  return static_cast<bool>(out);
}

// `gaga reproduce ID [--force] [--wait]`: submits the job's recorded resolved
// spec (JobService.ReproduceJob); with --wait, follows it and prints whether
// the new result is bit-identical (exit 5 when it differs).
int Reproduce(gaga::v1::JobService::Stub& stub, const std::string& id, bool force, bool wait, int priority, bool json) {
  gaga::v1::ReproduceJobRequest req;
  req.set_id(id);
  req.set_force(force);
  req.set_priority(priority);
  gaga::v1::Job job;
  {
    grpc::ClientContext ctx;
    AddToken(&ctx);
    if (auto s = stub.ReproduceJob(&ctx, req, &job); !s.ok()) return Fail(s);
  }
  if (!wait) {
    PrintJob(job, json);
    return 0;
  }
  if (int rc = Watch(stub, job.id(), json, /*final_json=*/true); rc != 0) return rc;
  gaga::v1::JobResult res;
  if (auto s = FetchResult(stub, job.id(), &res); !s.ok()) return Fail(s);
  const gaga::v1::Reproduction& rep = res.provenance().reproduction();
  if (json) {
    std::cout << Json(rep);
  } else if (!rep.error().empty()) {
    std::printf("%s: not compared with job %s: %s\n", job.id().c_str(), id.c_str(), rep.error().c_str());
  } else if (rep.identical()) {
    std::printf("%s: bit-identical to job %s (%d run-varying fields cleared)\n", job.id().c_str(), id.c_str(),
                rep.cleared_size());
  } else {
    std::printf("%s: differs from job %s first at %s: %s -> %s\n", job.id().c_str(), id.c_str(),
                rep.first_difference().c_str(), rep.original_value().c_str(), rep.new_value().c_str());
  }
  if (!json) {
    for (const auto& d : rep.provenance_differences()) std::printf("  made differently: %s\n", d.c_str());
  }
  return rep.identical() ? 0 : kExitDiffers;
}

// Writes `data` to `out_file`, or to stdout when it is empty; 0 or kExitUsage.
int Emit(const std::string& out_file, const std::string& data) {
  if (out_file.empty()) {
    std::cout << data;
  } else if (!WriteFile(out_file, data)) {
    std::cerr << "error: cannot write '" << out_file << "'\n";
    return kExitUsage;
  }
  return 0;
}

// `gaga result ID --methods`: the methods paragraph and BibTeX (GetJobMethods).
int Methods(gaga::v1::JobService::Stub& stub, const std::string& id, bool json, const std::string& out_file) {
  gaga::v1::GetJobMethodsRequest req;
  req.set_id(id);
  gaga::v1::JobMethods m;
  if (auto s = CallWithToken(stub, &gaga::v1::JobService::Stub::GetJobMethods, req, &m); !s.ok()) return Fail(s);
  return Emit(out_file, json ? Json(m) : m.text() + "\n\n" + m.bibtex());
}

// Every option and positional argument of every subcommand (CLI11 writes them).
struct Args {
  std::string server = "127.0.0.1:50051";
  bool json = false;
  std::string token, tls_ca;
  bool tls = false;
  std::string spec_file, id, request_id, export_name, out_file, out_dir, state, model, page_token;
  int priority = 0, page_size = 0;
  bool wait = false, summary = false, methods = false, force = false;
  std::string model_name, model_file, upload_name;
};

// The subcommands, as CLI11 parsed them (a subcommand is true when given).
struct Commands {
  CLI::App *submit, *get, *list, *cancel, *del, *watch, *result, *reproduce;
  CLI::App *models_list, *models_show, *models_validate, *models_upload, *models_delete;
  CLI::App *cache_stats, *health, *study_run, *study_table, *study_plot;
};

// The global options: server, output and credentials.
void DefineGlobalOptions(CLI::App& app, Args& a) {
  app.add_option("--server", a.server, "gaga-server gRPC address")->capture_default_str();
  app.add_flag("--json", a.json, "Machine-readable JSON output");
  app.add_option("--token", a.token, "Bearer token for state-changing calls")->envname("GAGA_TOKEN");
  app.add_option("--tls-ca", a.tls_ca, "Connect over TLS, trusting the CA certificate(s) in this PEM file")
      ->check(CLI::ExistingFile);
  app.add_flag("--tls", a.tls, "Connect over TLS, trusting the system's root certificates");
}

// --priority of a subcommand that submits a job.
void AddPriorityOption(CLI::App* cmd, Args& a) {
  cmd->add_option("--priority", a.priority, "Higher runs first")->check(CLI::Range(-10, 10));
}

// --wait (described by `wait_help`), --request-id and --priority of a
// subcommand that submits a spec.
void AddSubmitOptions(CLI::App* cmd, Args& a, const std::string& wait_help) {
  cmd->add_flag("--wait", a.wait, wait_help);
  cmd->add_option("--request-id", a.request_id, "Idempotency key");
  AddPriorityOption(cmd, a);
}

// -o,--output of a subcommand that prints a file.
void AddOutputOption(CLI::App* cmd, Args& a) {
  cmd->add_option("-o,--output", a.out_file, "Write to this file instead of stdout");
}

// The job subcommands: submit, get, list, cancel, delete, watch, result, reproduce.
void DefineJobCommands(CLI::App& app, Args& a, Commands& c) {
  c.submit = app.add_subcommand("submit", "Submit a job spec (JSON file, '-' for stdin)");
  c.submit->add_option("spec", a.spec_file)->required();
  AddSubmitOptions(c.submit, a, "Follow progress until the job ends (the last line starts with the job id)");
  c.get = app.add_subcommand("get", "Show a job");
  c.get->add_option("id", a.id)->required();
  c.list = app.add_subcommand("list", "List jobs, newest first");
  c.list->add_option("--state", a.state, "PENDING, RUNNING, SUCCEEDED, FAILED or CANCELLED");
  c.list->add_option("--model", a.model);
  c.list->add_option("--page-size", a.page_size)->check(CLI::Range(1, 1000));
  c.list->add_option("--page-token", a.page_token);
  c.cancel = app.add_subcommand("cancel", "Cancel a job");
  c.cancel->add_option("id", a.id)->required();
  c.del = app.add_subcommand("delete", "Delete a finished job");
  c.del->add_option("id", a.id)->required();
  c.watch = app.add_subcommand("watch", "Follow a job's progress");
  c.watch->add_option("id", a.id)->required();
  c.result = app.add_subcommand("result", "A finished job's result (JSON), its summary, or its exports");
  c.result->add_option("id", a.id)->required();
  c.result->add_flag("--summary", a.summary, "Print a short human-readable summary");
  c.result->add_option("--export", a.export_name, "One export, e.g. animation.bvh");
  AddOutputOption(c.result, a);
  c.result->add_option("--out", a.out_dir, "Write result.json and every export into this directory");
  c.result->add_flag("--methods", a.methods, "Print the methods paragraph and BibTeX generated from the provenance");
  c.reproduce = app.add_subcommand("reproduce", "Run a finished job's recorded resolved spec again and compare");
  c.reproduce->add_option("id", a.id)->required();
  c.reproduce->add_flag("--force", a.force, "Go ahead when the engine version or the model's SHA-256 differs");
  c.reproduce->add_flag("--wait", a.wait, "Follow it and print whether the result is bit-identical (exit 5 if not)");
  AddPriorityOption(c.reproduce, a);
}

// The other subcommands: models, cache, health, study.
void DefineServiceCommands(CLI::App& app, Args& a, Commands& c) {
  auto* models = app.add_subcommand("models", "Models: list, show, validate, upload, delete");
  models->require_subcommand(1);
  c.models_list = models->add_subcommand("list", "List the built-in and uploaded models");
  c.models_show = models->add_subcommand("show", "Print a model (by name or sha256)");
  c.models_show->add_option("name", a.model_name)->required();
  c.models_validate = models->add_subcommand("validate", "Validate a model file (.textproto or .json)");
  c.models_validate->add_option("file", a.model_file)->required();
  c.models_upload = models->add_subcommand("upload", "Upload a model file (.textproto or .json)");
  c.models_upload->add_option("file", a.model_file)->required();
  c.models_upload->add_option("--name", a.upload_name, "Name jobs use (default: the file's name field)");
  c.models_delete = models->add_subcommand("delete", "Delete an uploaded model (by name or sha256)");
  c.models_delete->add_option("name", a.model_name)->required();
  auto* cache = app.add_subcommand("cache", "The server's stage cache");
  cache->require_subcommand(1);
  c.cache_stats = cache->add_subcommand("stats", "Entries, bytes, hits and misses per stage");
  c.health = app.add_subcommand("health", "The standard gRPC health check (exit 0 when SERVING)");
  auto* study = app.add_subcommand("study", "Studies: run a sweep with repeats, its table (CSV) and plot (SVG)");
  study->require_subcommand(1);
  c.study_run = study->add_subcommand("run", "Submit a study spec (JSON with \"base\", \"sweep\", \"repeats\")");
  c.study_run->add_option("file", a.spec_file)->required();
  AddSubmitOptions(c.study_run, a, "Follow progress until the study ends");
  c.study_table =
      study->add_subcommand("table", "A finished study's table as CSV (header, one row per sweep point)");
  c.study_table->add_option("id", a.id)->required();
  AddOutputOption(c.study_table, a);
  c.study_plot = study->add_subcommand("plot", "A finished study's plot as SVG (M with SD error bars per metric)");
  c.study_plot->add_option("id", a.id)->required();
  AddOutputOption(c.study_plot, a);
}

// gaga health
int Health(const std::shared_ptr<grpc::Channel>& channel, bool json) {
  auto hs = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckResponse r;
  if (auto s = hs->Check(&ctx, {}, &r); !s.ok()) return Fail(s);
  if (json) {
    std::cout << Json(r);
  } else {
    std::printf("%s\n", grpc::health::v1::HealthCheckResponse::ServingStatus_Name(r.status()).c_str());
  }
  return r.status() == grpc::health::v1::HealthCheckResponse::SERVING ? 0 : kExitServer;
}

// gaga models list
int ModelsList(gaga::v1::ModelService::Stub& ms, grpc::ClientContext* ctx, bool json) {
  gaga::v1::ListModelsResponse r;
  if (auto s = ms.ListModels(ctx, {}, &r); !s.ok()) return Fail(s);
  if (json) {
    std::cout << Json(r);
    return 0;
  }
  for (const auto& m : r.models()) {
    const std::string fdofs = m.fdof_counts_size() > 1
                                  ? std::to_string(m.fdof_counts(0)) + "+" + std::to_string(m.fdof_counts(1))
                                  : m.fdof_counts_size() ? std::to_string(m.fdof_counts(0)) : "?";
    std::printf("%-14s %-8s %-10s FDOFs %-6s %.12s  %s\n", m.name().c_str(), m.builtin() ? "built-in" : "uploaded",
                m.quadruped() ? "quadruped" : "biped", fdofs.c_str(), m.sha256().c_str(), m.display_name().c_str());
  }
  return 0;
}

// gaga models upload FILE: an invalid file prints "FILE:LINE:COLUMN: field:
// reason" per problem, like validate.
int ModelsUpload(gaga::v1::ModelService::Stub& ms, grpc::ClientContext* ctx, const Args& a,
                 const std::string& content, bool is_json) {
  gaga::v1::UploadModelRequest req;
  req.set_content(content);
  req.set_name(a.upload_name);
  if (is_json) req.set_format("json");
  gaga::v1::ModelSummary r;
  if (auto s = ms.UploadModel(ctx, req, &r); !s.ok()) {
    if (s.error_code() != grpc::StatusCode::INVALID_ARGUMENT) return Fail(s);
    if (const auto violations = gaga::ViolationsFromGrpcStatus(s); !violations.empty()) {
      std::cerr << "error: " << a.model_file << " was not uploaded:\n";
      for (const auto& v : violations) {
        std::string reason = v.description();
        if (v.line() > 0 && reason.rfind("line ", 0) == 0) reason = reason.substr(reason.find(": ") + 2);
        std::cerr << a.model_file << ":" << v.line() << ":" << v.column() << ": " << v.field() << ": " << reason
                  << "\n";
      }
    } else {
      Fail(s);
    }
    return kExitUsage;
  }
  if (a.json) {
    std::cout << Json(r);
  } else {
    std::printf("uploaded %s (sha256 %s)\n", r.name().c_str(), r.sha256().c_str());
  }
  return 0;
}

// gaga models validate FILE
int ModelsValidate(gaga::v1::ModelService::Stub& ms, grpc::ClientContext* ctx, const Args& a,
                   const std::string& content, bool is_json) {
  gaga::v1::ValidateModelRequest req;
  req.set_content(content);
  if (is_json) req.set_format("json");
  gaga::v1::ValidateModelResponse r;
  if (auto s = ms.ValidateModel(ctx, req, &r); !s.ok()) return Fail(s);
  if (a.json) {
    std::cout << Json(r);
  } else {
    for (const auto& d : r.diagnostics())
      std::printf("%s:%d:%d: %s: %s\n", a.model_file.c_str(), d.line(), d.column(), d.field().c_str(),
                  d.reason().c_str());
    if (r.valid()) std::printf("%s: valid (%s)\n", a.model_file.c_str(), r.summary().name().c_str());
  }
  return r.valid() ? 0 : kExitUsage;
}

// gaga models list | show | delete | upload | validate
int Models(const std::shared_ptr<grpc::Channel>& channel, const Args& a, const Commands& c) {
  auto ms = gaga::v1::ModelService::NewStub(channel);
  grpc::ClientContext ctx;
  AddToken(&ctx);
  if (*c.models_list) return ModelsList(*ms, &ctx, a.json);
  if (*c.models_show) {
    gaga::v1::GetModelRequest req;
    req.set_name(a.model_name);
    gaga::v1::ModelResource m;
    if (auto s = ms->GetModel(&ctx, req, &m); !s.ok()) return Fail(s);
    std::cout << Json(m);
    return 0;
  }
  if (*c.models_delete) {
    gaga::v1::DeleteModelRequest req;
    req.set_name(a.model_name);
    gaga::v1::DeleteModelResponse r;
    if (auto s = ms->DeleteModel(&ctx, req, &r); !s.ok()) return Fail(s);
    if (!a.json) std::printf("deleted model %s\n", a.model_name.c_str());
    return 0;
  }
  std::string content;
  if (!ReadText(a.model_file, &content)) {
    std::cerr << "error: cannot read model file '" << a.model_file << "'\n";
    return kExitUsage;
  }
  const bool is_json = a.model_file.size() > 5 && a.model_file.substr(a.model_file.size() - 5) == ".json";
  if (*c.models_upload) return ModelsUpload(*ms, &ctx, a, content, is_json);
  return ModelsValidate(*ms, &ctx, a, content, is_json);
}

// gaga cache stats
int CacheStats(const std::shared_ptr<grpc::Channel>& channel, bool json) {
  auto cs = gaga::v1::CacheService::NewStub(channel);
  grpc::ClientContext ctx;
  AddToken(&ctx);
  gaga::v1::CacheStats r;
  if (auto s = cs->GetCacheStats(&ctx, {}, &r); !s.ok()) return Fail(s);
  if (json) {
    std::cout << Json(r);
  } else {
    for (const auto& st : r.stages())
      std::printf("%-10s %6lld entries %10.1f MB  %lld hits  %lld misses\n", st.stage().c_str(),
                  static_cast<long long>(st.entries()), static_cast<double>(st.bytes()) / 1e6,
                  static_cast<long long>(st.hits()), static_cast<long long>(st.misses()));
  }
  return 0;
}

// One export of a job or study: its data, or the call's status.
grpc::Status FetchExport(gaga::v1::JobService::Stub& stub, const std::string& id, const std::string& name,
                         std::string* data) {
  gaga::v1::GetExportRequest r;
  r.set_id(id);
  r.set_name(name);
  gaga::v1::Export e;
  grpc::Status s = CallWithToken(stub, &gaga::v1::JobService::Stub::GetExport, r, &e);
  *data = e.data();
  return s;
}

// gaga study table ID | study plot ID
int StudyExport(gaga::v1::JobService::Stub& stub, const Args& a, bool table) {
  std::string data;
  if (auto s = FetchExport(stub, a.id, table ? "study.csv" : "study.svg", &data); !s.ok()) return Fail(s);
  return Emit(a.out_file, data);
}

// gaga submit SPEC | study run FILE
int Submit(gaga::v1::JobService::Stub& stub, const Args& a, bool study) {
  std::string text;
  if (!ReadText(a.spec_file, &text)) {
    std::cerr << "error: cannot read spec file '" << a.spec_file << "'\n";
    return kExitUsage;
  }
  gaga::v1::SubmitJobRequest req;
  google::protobuf::util::JsonParseOptions po;
  if (auto st = google::protobuf::util::JsonStringToMessage(text, req.mutable_spec(), po); !st.ok()) {
    std::cerr << "error: " << a.spec_file << ": not a job spec: " << st.message() << "\n";
    return kExitUsage;
  }
  if (study && !req.spec().has_base()) {
    std::cerr << "error: " << a.spec_file << ": not a study spec (a study has \"base\", the job spec of its children)\n";
    return kExitUsage;
  }
  req.set_request_id(a.request_id);
  req.set_priority(a.priority);
  gaga::v1::Job job;
  if (auto s = CallWithToken(stub, &gaga::v1::JobService::Stub::SubmitJob, req, &job); !s.ok()) return Fail(s);
  if (!a.wait) {
    PrintJob(job, a.json);
    return 0;
  }
  if (!a.json || study) std::fprintf(stderr, "submitted %s\n", job.id().c_str());
  return Watch(stub, job.id(), a.json, /*final_json=*/study);
}

// gaga get ID | cancel ID
int GetOrCancel(gaga::v1::JobService::Stub& stub, const Args& a, bool get) {
  grpc::ClientContext ctx;
  AddToken(&ctx);
  gaga::v1::Job job;
  grpc::Status s;
  if (get) {
    gaga::v1::GetJobRequest r;
    r.set_id(a.id);
    s = stub.GetJob(&ctx, r, &job);
  } else {
    gaga::v1::CancelJobRequest r;
    r.set_id(a.id);
    s = stub.CancelJob(&ctx, r, &job);
  }
  if (!s.ok()) return Fail(s);
  PrintJob(job, a.json);
  return 0;
}

// gaga delete ID
int Delete(gaga::v1::JobService::Stub& stub, const Args& a) {
  gaga::v1::DeleteJobRequest r;
  r.set_id(a.id);
  gaga::v1::DeleteJobResponse resp;
  if (auto s = CallWithToken(stub, &gaga::v1::JobService::Stub::DeleteJob, r, &resp); !s.ok()) return Fail(s);
  if (!a.json) std::printf("deleted %s\n", a.id.c_str());
  return 0;
}

// gaga list
int List(gaga::v1::JobService::Stub& stub, const Args& a) {
  gaga::v1::ListJobsRequest r;
  if (!a.state.empty()) {
    gaga::v1::JobState st;
    if (!gaga::v1::JobState_Parse(a.state, &st)) {
      std::cerr << "error: --state: unknown state '" << a.state << "'\n";
      return kExitUsage;
    }
    r.set_state(st);
  }
  r.set_model(a.model);
  r.set_page_size(a.page_size);
  r.set_page_token(a.page_token);
  gaga::v1::ListJobsResponse resp;
  if (auto s = CallWithToken(stub, &gaga::v1::JobService::Stub::ListJobs, r, &resp); !s.ok()) return Fail(s);
  if (a.json) {
    std::cout << Json(resp);
  } else {
    for (const auto& j : resp.jobs()) PrintJob(j, false);
    if (!resp.next_page_token().empty()) std::printf("next page: --page-token %s\n", resp.next_page_token().c_str());
  }
  return 0;
}

// gaga result ID --out DIR: result.json and every export, as `gaga-server run
// --out DIR` writes them.
int WriteResultDir(gaga::v1::JobService::Stub& stub, const Args& a, const gaga::v1::JobResult& res) {
  std::error_code ec;
  std::filesystem::create_directories(a.out_dir, ec);
  const std::filesystem::path dir(a.out_dir);
  if (!WriteFile(dir / "result.json", Json(res))) {
    std::cerr << "error: cannot write into '" << a.out_dir << "'\n";
    return kExitUsage;
  }
  for (const std::string& name : res.exports()) {
    std::string data;
    if (auto s = FetchExport(stub, a.id, name, &data); !s.ok()) return Fail(s);
    if (!WriteFile(dir / name, data)) {
      std::cerr << "error: cannot write '" << (dir / name).string() << "'\n";
      return kExitUsage;
    }
  }
  if (!a.json && !a.summary) std::printf("wrote result.json and %d exports to %s/\n", res.exports_size(), a.out_dir.c_str());
  return 0;
}

// gaga result ID [--summary] [--export NAME] [-o FILE] [--out DIR]
int Result(gaga::v1::JobService::Stub& stub, const Args& a) {
  if (!a.export_name.empty() && a.out_dir.empty()) {
    std::string data;
    if (auto s = FetchExport(stub, a.id, a.export_name, &data); !s.ok()) return Fail(s);
    return Emit(a.out_file, data);
  }
  gaga::v1::JobResult res;
  if (auto s = FetchResult(stub, a.id, &res); !s.ok()) return Fail(s);
  if (!a.out_dir.empty()) {
    if (int rc = WriteResultDir(stub, a, res); rc != 0) return rc;
  }
  std::string text = a.summary ? gaga::ResultSummary(res) : a.out_dir.empty() ? Json(res) : "";
  if (a.summary && !a.out_dir.empty()) {
    text += "  exports   " + a.out_dir + "/ (result.json and " + std::to_string(res.exports_size()) + " files)\n";
  }
  return Emit(a.out_file, text);
}

// The channel to the server, plain or over TLS; null (after the error) when
// the CA file cannot be read.
std::shared_ptr<grpc::Channel> Connect(const Args& a) {
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (!a.tls_ca.empty() || a.tls) {
    grpc::SslCredentialsOptions ssl;
    if (!a.tls_ca.empty() && !ReadText(a.tls_ca, &ssl.pem_root_certs)) {
      std::cerr << "error: --tls-ca: cannot read '" << a.tls_ca << "'\n";
      return nullptr;
    }
    credentials = grpc::SslCredentials(ssl);
  }
  return grpc::CreateChannel(a.server, credentials);
}

// Runs the subcommand that was given.
int Dispatch(const std::shared_ptr<grpc::Channel>& channel, const Args& a, const Commands& c) {
  if (*c.health) return Health(channel, a.json);
  if (*c.models_list || *c.models_show || *c.models_validate || *c.models_upload || *c.models_delete) {
    return Models(channel, a, c);
  }
  if (*c.cache_stats) return CacheStats(channel, a.json);
  auto stub = gaga::v1::JobService::NewStub(channel);
  if (*c.study_table || *c.study_plot) return StudyExport(*stub, a, static_cast<bool>(*c.study_table));
  if (*c.submit || *c.study_run) return Submit(*stub, a, static_cast<bool>(*c.study_run));
  if (*c.watch) return Watch(*stub, a.id, a.json);
  if (*c.get || *c.cancel) return GetOrCancel(*stub, a, static_cast<bool>(*c.get));
  if (*c.del) return Delete(*stub, a);
  if (*c.list) return List(*stub, a);
  if (*c.reproduce) return Reproduce(*stub, a.id, a.force, a.wait, a.priority, a.json);
  if (*c.result && a.methods) return Methods(*stub, a.id, a.json, a.out_file);
  if (*c.result) return Result(*stub, a);
  return kExitUsage;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gaga: client of gaga-server"};
  app.require_subcommand(1);
  app.fallthrough();  // the global options may follow the subcommand
  Args a;
  Commands c;
  DefineGlobalOptions(app, a);
  DefineJobCommands(app, a, c);
  DefineServiceCommands(app, a, c);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitUsage;
  }
  g_token = a.token;
  std::shared_ptr<grpc::Channel> channel = Connect(a);
  if (!channel) return kExitUsage;
  return Dispatch(channel, a, c);
}
