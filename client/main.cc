// gaga: the thin command-line client of gaga-server (proto and gRPC only).
//
//   gaga submit SPEC.json [--wait] [--request-id ID] [--priority N]
//   gaga get ID | list [--state S] [--model M] [--page-size N] [--page-token T]
//   gaga cancel ID | delete ID | watch ID
//   gaga result ID [--export NAME] [-o FILE]
//   gaga models list | models show NAME | models validate FILE
//   gaga cache stats
// Every subcommand takes --server HOST:PORT and --json (machine-readable output).
// Exit codes: 0 success, 2 usage error, 3 server or transport error, 4 the job
// failed or was cancelled.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "CLI/CLI.hpp"
#include "gaga/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"

namespace {

constexpr int kExitUsage = 2, kExitServer = 3, kExitJobFailed = 4;

// The bearer token from --token or GAGA_TOKEN, sent with every call.
std::string g_token;

void AddToken(grpc::ClientContext* ctx) {
  if (!g_token.empty()) ctx->AddMetadata("authorization", "Bearer " + g_token);
}

std::string Json(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  o.add_whitespace = true;
  std::string s;
  (void)google::protobuf::util::MessageToJsonString(m, &s, o);
  return s;
}

int Fail(const grpc::Status& s) {
  std::cerr << "error: " << s.error_code() << " " << s.error_message() << "\n";
  gaga::v1::BadRequest details;
  if (!s.error_details().empty() && details.ParseFromString(s.error_details())) {
    for (const auto& v : details.field_violations()) std::cerr << "  " << v.field() << ": " << v.description() << "\n";
  }
  return kExitServer;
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
int Watch(gaga::v1::JobService::Stub& stub, const std::string& id, bool json) {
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
    if (json) {
      std::string line;
      google::protobuf::util::JsonPrintOptions o;
      o.preserve_proto_field_names = true;
      (void)google::protobuf::util::MessageToJsonString(job, &line, o);
      std::cout << line << "\n" << std::flush;
      continue;
    }
    const double f = job.progress().fraction();
    const int filled = static_cast<int>(f * 30 + 0.5);
    std::fprintf(stderr, "\r[%s%s] %5.1f%%  %-10s ETA %5.1fs  %-9s", std::string(filled, '#').c_str(),
                 std::string(30 - filled, '-').c_str(), 100 * f, job.progress().stage().c_str(),
                 job.progress().eta_seconds(), gaga::v1::JobState_Name(job.state()).c_str());
  }
  if (!json) std::fprintf(stderr, "\n");
  const grpc::Status s = reader->Finish();
  if (!s.ok()) return Fail(s);
  if (!any) return kExitServer;
  if (!json) PrintJob(last, false);
  return JobExit(last);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gaga: client of gaga-server"};
  app.require_subcommand(1);
  app.fallthrough();  // --server and --json may follow the subcommand
  std::string server = "127.0.0.1:50051";
  bool json = false;
  app.add_option("--server", server, "gaga-server gRPC address")->capture_default_str();
  app.add_flag("--json", json, "Machine-readable JSON output");
  std::string token;
  app.add_option("--token", token, "Bearer token for state-changing calls")->envname("GAGA_TOKEN");
  std::string spec_file, id, request_id, export_name, out_file, state, model, page_token;
  int priority = 0, page_size = 0;
  bool wait = false;
  auto* submit = app.add_subcommand("submit", "Submit a job spec (JSON file, '-' for stdin)");
  submit->add_option("spec", spec_file)->required();
  submit->add_flag("--wait", wait, "Follow progress until the job ends");
  submit->add_option("--request-id", request_id, "Idempotency key");
  submit->add_option("--priority", priority, "Higher runs first")->check(CLI::Range(-10, 10));
  auto* get = app.add_subcommand("get", "Show a job");
  get->add_option("id", id)->required();
  auto* list = app.add_subcommand("list", "List jobs, newest first");
  list->add_option("--state", state, "PENDING, RUNNING, SUCCEEDED, FAILED or CANCELLED");
  list->add_option("--model", model);
  list->add_option("--page-size", page_size)->check(CLI::Range(1, 1000));
  list->add_option("--page-token", page_token);
  auto* cancel = app.add_subcommand("cancel", "Cancel a job");
  cancel->add_option("id", id)->required();
  auto* del = app.add_subcommand("delete", "Delete a finished job");
  del->add_option("id", id)->required();
  auto* watch = app.add_subcommand("watch", "Follow a job's progress");
  watch->add_option("id", id)->required();
  auto* result = app.add_subcommand("result", "A finished job's result (JSON) or one export");
  result->add_option("id", id)->required();
  result->add_option("--export", export_name, "Export name, e.g. animation.bvh");
  result->add_option("-o,--output", out_file, "Write to this file instead of stdout");
  auto* models = app.add_subcommand("models", "Built-in models and model-file validation");
  models->require_subcommand(1);
  auto* models_list = models->add_subcommand("list", "List the built-in models");
  std::string model_name, model_file;
  auto* models_show = models->add_subcommand("show", "Print a model");
  models_show->add_option("name", model_name)->required();
  auto* models_validate = models->add_subcommand("validate", "Validate a model file (.textproto or .json)");
  models_validate->add_option("file", model_file)->required();
  auto* cache = app.add_subcommand("cache", "The server's stage cache");
  cache->require_subcommand(1);
  auto* cache_stats = cache->add_subcommand("stats", "Entries, bytes, hits and misses per stage");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitUsage;
  }
  g_token = token;
  auto channel = grpc::CreateChannel(server, grpc::InsecureChannelCredentials());
  auto stub = gaga::v1::JobService::NewStub(channel);
  if (*models_list || *models_show || *models_validate) {
    auto ms = gaga::v1::ModelService::NewStub(channel);
    grpc::ClientContext ctx;
    AddToken(&ctx);
    if (*models_list) {
      gaga::v1::ListModelsResponse r;
      if (auto s = ms->ListModels(&ctx, {}, &r); !s.ok()) return Fail(s);
      if (json) {
        std::cout << Json(r);
      } else {
        for (const auto& m : r.models()) {
          std::printf("%-14s %-10s FDOFs %s  %s\n", m.name().c_str(), m.quadruped() ? "quadruped" : "biped",
                      m.fdof_counts_size() > 1 ? (std::to_string(m.fdof_counts(0)) + "+" + std::to_string(m.fdof_counts(1))).c_str()
                                               : std::to_string(m.fdof_counts(0)).c_str(),
                      m.display_name().c_str());
        }
      }
      return 0;
    }
    if (*models_show) {
      gaga::v1::GetModelRequest req;
      req.set_name(model_name);
      gaga::v1::Model m;
      if (auto s = ms->GetModel(&ctx, req, &m); !s.ok()) return Fail(s);
      std::cout << Json(m);
      return 0;
    }
    std::ifstream in(model_file);
    if (!in) {
      std::cerr << "error: cannot read model file '" << model_file << "'\n";
      return kExitUsage;
    }
    std::stringstream ss;
    ss << in.rdbuf();
    gaga::v1::ValidateModelRequest req;
    req.set_content(ss.str());
    if (model_file.size() > 5 && model_file.substr(model_file.size() - 5) == ".json") req.set_format("json");
    gaga::v1::ValidateModelResponse r;
    if (auto s = ms->ValidateModel(&ctx, req, &r); !s.ok()) return Fail(s);
    if (json) {
      std::cout << Json(r);
    } else {
      for (const auto& d : r.diagnostics())
        std::printf("%s:%d:%d: %s: %s\n", model_file.c_str(), d.line(), d.column(), d.field().c_str(), d.reason().c_str());
      if (r.valid()) std::printf("%s: valid (%s)\n", model_file.c_str(), r.summary().name().c_str());
    }
    return r.valid() ? 0 : kExitUsage;
  }
  if (*cache_stats) {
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

  if (*submit) {
    std::stringstream ss;
    if (spec_file == "-") {
      ss << std::cin.rdbuf();
    } else {
      std::ifstream in(spec_file);
      if (!in) {
        std::cerr << "error: cannot read spec file '" << spec_file << "'\n";
        return kExitUsage;
      }
      ss << in.rdbuf();
    }
    gaga::v1::SubmitJobRequest req;
    google::protobuf::util::JsonParseOptions po;
    if (auto st = google::protobuf::util::JsonStringToMessage(ss.str(), req.mutable_spec(), po); !st.ok()) {
      std::cerr << "error: " << spec_file << ": not a job spec: " << st.message() << "\n";
      return kExitUsage;
    }
    req.set_request_id(request_id);
    req.set_priority(priority);
    grpc::ClientContext ctx;
    AddToken(&ctx);
    gaga::v1::Job job;
    if (auto s = stub->SubmitJob(&ctx, req, &job); !s.ok()) return Fail(s);
    if (!wait) {
      PrintJob(job, json);
      return 0;
    }
    if (!json) std::fprintf(stderr, "submitted %s\n", job.id().c_str());
    return Watch(*stub, job.id(), json);
  }
  if (*watch) return Watch(*stub, id, json);
  if (*get || *cancel) {
    grpc::ClientContext ctx;
    AddToken(&ctx);
    gaga::v1::Job job;
    grpc::Status s;
    if (*get) {
      gaga::v1::GetJobRequest r;
      r.set_id(id);
      s = stub->GetJob(&ctx, r, &job);
    } else {
      gaga::v1::CancelJobRequest r;
      r.set_id(id);
      s = stub->CancelJob(&ctx, r, &job);
    }
    if (!s.ok()) return Fail(s);
    PrintJob(job, json);
    return 0;
  }
  if (*del) {
    grpc::ClientContext ctx;
    AddToken(&ctx);
    gaga::v1::DeleteJobRequest r;
    r.set_id(id);
    gaga::v1::DeleteJobResponse resp;
    if (auto s = stub->DeleteJob(&ctx, r, &resp); !s.ok()) return Fail(s);
    if (!json) std::printf("deleted %s\n", id.c_str());
    return 0;
  }
  if (*list) {
    gaga::v1::ListJobsRequest r;
    if (!state.empty()) {
      gaga::v1::JobState st;
      if (!gaga::v1::JobState_Parse(state, &st)) {
        std::cerr << "error: --state: unknown state '" << state << "'\n";
        return kExitUsage;
      }
      r.set_state(st);
    }
    r.set_model(model);
    r.set_page_size(page_size);
    r.set_page_token(page_token);
    grpc::ClientContext ctx;
    AddToken(&ctx);
    gaga::v1::ListJobsResponse resp;
    if (auto s = stub->ListJobs(&ctx, r, &resp); !s.ok()) return Fail(s);
    if (json) {
      std::cout << Json(resp);
    } else {
      for (const auto& j : resp.jobs()) PrintJob(j, false);
      if (!resp.next_page_token().empty()) std::printf("next page: --page-token %s\n", resp.next_page_token().c_str());
    }
    return 0;
  }
  if (*result) {
    std::string data;
    if (export_name.empty()) {
      grpc::ClientContext ctx;
      AddToken(&ctx);
      gaga::v1::GetJobResultRequest r;
      r.set_id(id);
      gaga::v1::JobResult res;
      if (auto s = stub->GetJobResult(&ctx, r, &res); !s.ok()) return Fail(s);
      data = Json(res);
    } else {
      grpc::ClientContext ctx;
      AddToken(&ctx);
      gaga::v1::GetExportRequest r;
      r.set_id(id);
      r.set_name(export_name);
      gaga::v1::Export e;
      if (auto s = stub->GetExport(&ctx, r, &e); !s.ok()) return Fail(s);
      data = e.data();
    }
    if (out_file.empty()) {
      std::cout << data;
    } else {
      std::ofstream(out_file, std::ios::binary) << data;
    }
    return 0;
  }
  return kExitUsage;
}
