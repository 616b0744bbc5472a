// gaga-server: the GAGA service binary.
//
//   gaga-server serve [--config FILE] [flags]
//                                           the gRPC + REST service (README: The service)
//   gaga-server run SPEC.json [--out DIR] [--summary] [--db FILE]
//                                           run one job in-process, print the result JSON
//   gaga-server run --reproduce RESULT.json [--force] [--out DIR] [--summary] [--db FILE]
//                                           run a result's recorded spec again and compare
//   gaga-server stand-model FILE --lateral AXIS [--sprawl DEG]
//                                           derive a limb's world_from_root (§3)
//   gaga-server backup --db FILE --to FILE  online backup of the SQLite file (storage/backup.h)
//   gaga-server task --spool DIR (--task ID | --task-list FILE [--index N])
//                                           run one Slurm task from the spool (server/spool/spool.h)
//
// Exit codes: 0 success, 1 the job failed, 2 usage or invalid input (also a
// bad config file); run --reproduce 3 (the result differs from the original);
// task also 3 (spool I/O error, no outcome written: retry)
// and 143 (SIGTERM, e.g. scancel: no outcome written).
#include <atomic>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <csignal>
#include <cstring>
#include <pthread.h>
#include <sys/resource.h>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "common/proto_json.h"
#include "common/summary.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "server/run/exception_status.h"
#include "server/api/grpc_service.h"
#include "server/api/http_service.h"
#include "server/jobs/job_log.h"
#include "server/jobs/job_manager.h"
#include "server/spec/model_registry.h"
#include "spdlog/sinks/stdout_color_sinks.h"
#include "storage/job_store.h"
#include "storage/model_store.h"
#include "google/protobuf/util/json_util.h"
#include "server/spec/job_options.h"
#include "server/run/job_runner.h"
#include "server/spec/job_spec.h"
#include "server/spec/model_io.h"
#include "server/run/reproduce.h"
#include "server/slurm/slurm_executor.h"
#include "server/spool/spool.h"
#include "server/spec/study.h"
#include "spdlog/sinks/stdout_color_sinks.h"
#include "spdlog/spdlog.h"
#include "storage/backup.h"
#include "storage/stage_cache.h"

namespace {

constexpr int kExitFailed = 1;
constexpr int kExitUsage = 2;

std::string ToJson(const google::protobuf::Message& m) {
  return gaga::ProtoToJsonOrEmpty(m, {.pretty = true, .print_defaults = true});
}

int PrintStatus(const absl::Status& s, int code) {
  std::cerr << "error: " << absl::StatusCodeToString(s.code()) << ": " << s.message() << "\n";
  for (const auto& v : gaga::ViolationsFromStatus(s)) std::cerr << "  " << v.field() << ": " << v.description() << "\n";
  return code;
}

// Prints the result (summary or JSON) and writes --out; 0, or kExitFailed.
int EmitResult(const gaga::JobOutput& output, const std::string& out_dir, bool summary) {
  const std::string json = ToJson(output.result);
  if (summary) {
    std::cout << gaga::ResultSummary(output.result);
    if (!out_dir.empty()) {
      std::printf("  exports   %s/ (result.json and %d files)\n", out_dir.c_str(), output.result.exports_size());
    }
  } else {
    std::cout << json;
  }
  if (!out_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    const std::filesystem::path dir(out_dir);
    std::ofstream(dir / "result.json") << json;
    for (const auto& [name, text] : output.exports) std::ofstream(dir / name) << text;
    if (!std::filesystem::exists(dir / "result.json")) {
      std::cerr << "error: could not write into --out directory '" << out_dir << "'\n";
      return kExitFailed;
    }
  }
  return 0;
}

// `run --reproduce RESULT.json`: the recorded resolved spec, run in-process
// and compared with the recorded result (server/run/reproduce.h). Exit 0 when
// bit-identical, 3 when it differs, 2 when refused (engine version, model).
int RunReproduce(const std::string& result_path, const std::string& out_dir, int threads, bool summary, bool force,
                 gaga::StageCache* cache, const gaga::ModelRegistry& registry) {
  std::ifstream in(result_path);
  std::stringstream ss;
  ss << in.rdbuf();
  gaga::v1::JobResult original;
  google::protobuf::util::JsonParseOptions parse;
  parse.ignore_unknown_fields = false;
  if (!in || !google::protobuf::util::JsonStringToMessage(ss.str(), &original, parse).ok()) {
    std::cerr << "error: --reproduce: cannot read a job result (result.json) from '" << result_path << "'\n";
    return kExitUsage;
  }
  absl::StatusOr<gaga::ReproductionPlan> plan = gaga::PlanReproduction(original, force, true, &registry);
  if (!plan.ok()) return PrintStatus(plan.status(), kExitUsage);
  absl::StatusOr<gaga::JobOutput> output = gaga::RunJob(plan->job, {threads, {}, cache});
  if (!output.ok()) return PrintStatus(output.status(), kExitFailed);
  *output->result.mutable_provenance()->mutable_reproduction() = gaga::CompareReproduction(original, output->result);
  if (int rc = EmitResult(*output, out_dir, summary); rc != 0) return rc;
  std::cerr << gaga::ReproductionText(output->result.provenance().reproduction());
  return output->result.provenance().reproduction().identical() ? 0 : 3;
}

int Run(const std::string& spec_path, const std::string& out_dir, int threads, bool summary, const std::string& db,
        const std::string& reproduce, bool force, const gaga::JobLimits& limits) {
  std::stringstream ss;
  if (!reproduce.empty()) {
    ss << "{}";
  } else if (spec_path.empty()) {
    std::cerr << "error: run needs a spec file (or --reproduce RESULT.json)\n";
    return kExitUsage;
  } else if (spec_path == "-") {
    ss << std::cin.rdbuf();
  } else {
    std::ifstream in(spec_path);
    if (!in) {
      std::cerr << "error: cannot read spec file '" << spec_path << "'\n";
      return kExitUsage;
    }
    ss << in.rdbuf();
  }
  absl::StatusOr<gaga::v1::JobSpec> spec = gaga::ParseJobSpecJson(ss.str());
  if (!spec.ok()) return PrintStatus(spec.status(), kExitUsage);
  // With a database, uploaded models resolve too (the same registry as serve).
  std::unique_ptr<gaga::StageCache> cache;
  std::unique_ptr<gaga::ModelStore> model_store;
  if (!db.empty()) {
    absl::StatusOr<std::unique_ptr<gaga::StageCache>> opened = gaga::StageCache::Open(db);
    if (!opened.ok()) return PrintStatus(opened.status(), kExitFailed);
    cache = *std::move(opened);
    absl::StatusOr<std::unique_ptr<gaga::ModelStore>> models = gaga::ModelStore::Open(db);
    if (!models.ok()) return PrintStatus(models.status(), kExitFailed);
    model_store = *std::move(models);
  }
  const gaga::ModelRegistry registry(model_store.get());
  if (!reproduce.empty()) return RunReproduce(reproduce, out_dir, threads, summary, force, cache.get(), registry);
  if (gaga::IsStudySpec(*spec)) {
    std::cerr << "error: " << spec_path
              << " is a study spec (it has \"base\"); studies run on a server: gaga study run " << spec_path << "\n";
    return kExitUsage;
  }
  absl::StatusOr<gaga::ResolvedJob> job = gaga::ResolveJobSpec(*spec, /*allow_model_paths=*/true, &registry, limits);
  if (!job.ok()) return PrintStatus(job.status(), kExitUsage);
  absl::StatusOr<gaga::JobOutput> output = gaga::RunJob(*job, {threads, {}, cache.get()});
  if (!output.ok()) return PrintStatus(output.status(), kExitFailed);
  return EmitResult(*output, out_dir, summary);
}

int StandModel(const std::string& file, const std::string& axis, double sprawl_deg) {
  absl::StatusOr<gaga::Model> model = gaga::LoadModel(file);
  if (!model.ok()) return PrintStatus(model.status(), kExitUsage);
  const std::map<std::string, int> axes = {{"x", 0}, {"y", 1}, {"z", 2}};
  if (!axes.contains(axis)) {
    std::cerr << "error: --lateral must be one of x, y, z\n";
    return kExitUsage;
  }
  // The animal's right is the side of the root-frame lateral axis on which the
  // right foot stands at neutral (a print on its own side of the trackway);
  // when the foot is within 5 cm of the midline, the side of the first joint
  // (hip or scapula); -axis when that too is on the midline.
  auto print = [&](const char* name, const gaga::Limb& limb) {
    gaga::Vec3 rightward{};
    const std::vector<double> zeros(limb.FdofCount(), 0.0);
    const double foot = gaga::ChainTransform(limb, zeros).p[axes.at(axis)];
    const double side = std::fabs(foot) > 5.0 ? foot : limb.joints.front().base.t_cm[axes.at(axis)];
    rightward[axes.at(axis)] = side > 0 ? 1.0 : -1.0;
    absl::StatusOr<std::array<double, 3>> r = gaga::SolveStandingOrientation(limb, rightward);
    if (!r.ok()) {
      std::cout << name << ": " << r.status() << "\n";
      return;
    }
    if (sprawl_deg != 0) {
      // Sprawl: tilt the standing limb about the world forward axis so that the
      // foot moves outward (to -x for a right limb) by sprawl_deg.
      const gaga::Mat3 R0 = gaga::RotationFromEuler({(*r)[0] * gaga::kDegToRad, (*r)[1] * gaga::kDegToRad,
                                                      (*r)[2] * gaga::kDegToRad});
      const std::vector<double> zero_values(limb.FdofCount(), 0.0);
      const gaga::Vec3 d = gaga::ChainTransform(limb, zero_values).p;
      gaga::Mat3 best = R0;
      double best_x = 1e300;
      for (double sign : {1.0, -1.0}) {
        const gaga::Mat3 R = gaga::RotZ(sign * sprawl_deg * gaga::kDegToRad) * R0;
        if ((R * d).x < best_x) best_x = (R * d).x, best = R;
      }
      const gaga::Vec3 e = gaga::EulerFromRotation(best);
      *r = {e.x * gaga::kRadToDeg, e.y * gaga::kRadToDeg, e.z * gaga::kRadToDeg};
    }
    gaga::Limb stood = limb;
    stood.world_from_root_r_deg = *r;
    auto n = gaga::ComputeNeutralPlacement(stood);
    std::printf("%s: world_from_root_r_deg: [%.3f, %.3f, %.3f]  # right = %s%s, hip height %.2f cm\n", name, (*r)[0],
                (*r)[1], (*r)[2], side > 0 ? "+" : "-", axis.c_str(), n.ok() ? n->hip_height_cm : -1.0);
  };
  print("hind", model->hind);
  if (model->fore) print("fore", *model->fore);
  return 0;
}

int Backup(const std::string& db, const std::string& to, int pages_per_step) {
  gaga::BackupOptions options;
  options.pages_per_step = pages_per_step;
  absl::StatusOr<gaga::BackupReport> r = gaga::BackupDatabase(db, to, options);
  if (!r.ok()) {
    return PrintStatus(r.status(), r.status().code() == absl::StatusCode::kInvalidArgument ? kExitUsage : kExitFailed);
  }
  std::printf("backup: %s -> %s: %lld pages, %.1f MiB in %d steps, %.2f s%s, checked\n", db.c_str(), to.c_str(),
              static_cast<long long>(r->pages), static_cast<double>(r->bytes) / (1 << 20), r->steps, r->seconds,
              r->snapshot ? " (one WAL snapshot)" : "");
  return 0;
}

// Set by SIGTERM/SIGINT during `gaga-server task` (scancel sends SIGTERM
// before SIGKILL); the stages poll it.
std::atomic<bool> g_task_cancelled{false};
extern "C" void OnTaskSignal(int) { g_task_cancelled.store(true); }

struct TaskFlags {
  std::string spool, task, task_list;
  int64_t index = -1;
  int threads = 0;
};

int Task(const TaskFlags& f) {
  constexpr int kExitSpool = 3, kExitSignal = 143;
  absl::StatusOr<gaga::Spool> spool = gaga::Spool::Open(f.spool, "--spool");
  if (!spool.ok()) return PrintStatus(spool.status(), kExitUsage);
  std::string task_id = f.task;
  if (task_id.empty()) {
    if (f.task_list.empty()) {
      std::cerr << "error: give --task ID, or --task-list FILE with --index N or SLURM_ARRAY_TASK_ID\n";
      return kExitUsage;
    }
    if (f.index < 0) {
      std::cerr << "error: --index: not given and SLURM_ARRAY_TASK_ID is not set\n";
      return kExitUsage;
    }
    absl::StatusOr<std::string> id = gaga::TaskIdFromList(f.task_list, f.index);
    if (!id.ok()) return PrintStatus(id.status(), kExitUsage);
    task_id = *id;
  }
  struct sigaction sa = {};
  sa.sa_handler = OnTaskSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  gaga::TaskRunOptions options;
  options.threads = f.threads;
  options.cancelled = &g_task_cancelled;
  // The job's own exceptions become its FAILED outcome inside RunSpoolTask;
  // one from the spool around it is an error of this run (no outcome: retry).
  absl::StatusOr<gaga::TaskOutcome> o = absl::UnknownError("not run");
  try {
    o = gaga::RunSpoolTask(*spool, task_id, options);
  } catch (...) {
    o = gaga::StatusFromCurrentException(absl::StrCat("task ", task_id));
  }
  if (!o.ok()) {
    const absl::StatusCode c = o.status().code();
    const int code = c == absl::StatusCode::kCancelled               ? kExitSignal
                     : c == absl::StatusCode::kInvalidArgument || c == absl::StatusCode::kNotFound ? kExitUsage
                                                                    : kExitSpool;
    return PrintStatus(o.status(), code);
  }
  std::string stages;
  for (const auto& [name, cached] : o->stages) absl::StrAppend(&stages, " ", name, cached ? " (cached)" : "");
  std::printf("task %s: %s on %s in %.2f s;%s\n", task_id.c_str(), o->succeeded ? "SUCCEEDED" : "FAILED",
              o->host.c_str(), o->seconds, stages.c_str());
  if (!o->succeeded) {
    std::cerr << "error: " << absl::StatusCodeToString(o->code) << ": " << o->message << "\n";
    return o->code == absl::StatusCode::kInvalidArgument ? kExitUsage : kExitFailed;
  }
  return 0;
}

// Every serve setting: a flag, or a key of the same name in the --config file
// (deploy/gaga-server.example.toml lists them with their defaults).
struct ServeFlags {
  std::string grpc_listen = "127.0.0.1:50051";
  std::string http_listen = "127.0.0.1:8080";
  std::string db = "gaga.db";
  std::string web_dir = GAGA_WEB_DIR;
  std::string token;
  int workers = 0;
  int threads_per_job = 1;
  int max_queue = 256;
  int64_t cache_max_mb = 8192;
  int64_t memory_cache_mb = 0;
  int64_t max_job_memory_mb = 0;
  int http_threads = 2;
  int64_t max_body_kb = 1024;
  int max_connections = 1024;
  std::string tls_cert;
  std::string tls_key;
  double drain_seconds = 5;
  std::string log_level = "info";
  std::string executor = "local";
  gaga::SlurmSettings slurm;
};

// Config files: flat keys are serve settings (a [serve] section works too).
class ServeConfigFormat : public CLI::ConfigTOML {
 public:
  std::vector<CLI::ConfigItem> from_config(std::istream& input) const override {
    std::vector<CLI::ConfigItem> parsed = CLI::ConfigTOML::from_config(input);
    for (CLI::ConfigItem& item : parsed) {
      if (item.parents.empty() || item.parents.front() != "serve") item.parents.insert(item.parents.begin(), "serve");
    }
    return parsed;
  }
};

bool LooksNumeric(const std::string& v) {
  if (v.empty()) return false;
  char* end = nullptr;
  (void)std::strtod(v.c_str(), &end);
  return *end == '\0';
}

// The effective serve settings as TOML (flag > config file > default), the
// token masked.
std::string SettingsToml(const CLI::App& serve) {
  std::string out;
  for (const CLI::Option* opt : serve.get_options()) {
    if (!opt->get_configurable() || opt->get_lnames().empty() || opt->get_expected_min() == 0) continue;
    const std::string name = opt->get_lnames().front();
    std::string value = opt->count() > 0 ? opt->results().back() : opt->get_default_str();
    if (name == "token" && !value.empty()) value = "(set)";
    out += name + " = " + (LooksNumeric(value) ? value : "\"" + value + "\"") + "\n";
  }
  return out;
}

// The --config file named on the command line ("" if none), without
// re-running its validator.
std::string ConfigPath(CLI::App& app) {
  const CLI::Option* opt = app.get_config_ptr();
  return opt && !opt->results().empty() ? opt->results().front() : "";
}

int ConfigFail(CLI::App& app, std::string message) {
  const std::string kUnknown = "INI was not able to parse ";
  if (message.rfind(kUnknown, 0) == 0) {
    std::string key = message.substr(kUnknown.size());
    if (key.rfind("serve.", 0) == 0) key = key.substr(6);
    message = "unknown setting '" + key + "' (deploy/gaga-server.example.toml lists every setting)";
  }
  std::cerr << "error: config file '" << ConfigPath(app) << "': " << message << "\n";
  return kExitUsage;
}

absl::StatusOr<std::string> ReadFile(const std::string& path, const char* setting) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrCat(setting, ": cannot read '", path, "'"));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The serve command's stores over one SQLite file.
struct Database {
  std::unique_ptr<gaga::StageCache> cache;
  std::unique_ptr<gaga::JobStore> jobs;
  std::unique_ptr<gaga::ModelStore> models;
};

// `read_only_cause` non-OK: open for reading only, because of it.
absl::StatusOr<Database> OpenDatabase(const std::string& path, gaga::CacheOptions cache_options,
                                      const absl::Status& read_only_cause) {
  const bool read_only = !read_only_cause.ok();
  cache_options.read_only = read_only;
  Database db;
  auto cache = gaga::StageCache::Open(path, cache_options);
  if (!cache.ok()) return cache.status();
  db.cache = *std::move(cache);
  auto jobs = gaga::JobStore::Open(path, read_only, read_only_cause);
  if (!jobs.ok()) return jobs.status();
  db.jobs = *std::move(jobs);
  auto models = gaga::ModelStore::Open(path, read_only);
  if (!models.ok()) return models.status();
  db.models = *std::move(models);
  return db;
}

// Raises the soft RLIMIT_NOFILE to the hard limit: every connection, gRPC or
// REST, holds a descriptor, and the soft default (often 1024) is far below
// what the server may be asked to keep open.
void RaiseDescriptorLimit() {
  struct rlimit limit = {};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur >= limit.rlim_max) return;
  const rlim_t before = limit.rlim_cur;
  // Linux refuses "unlimited" for this one; 2^20 is its default ceiling (fs.nr_open).
  limit.rlim_cur = limit.rlim_max == RLIM_INFINITY ? rlim_t{1} << 20 : limit.rlim_max;
  if (setrlimit(RLIMIT_NOFILE, &limit) != 0) {
    spdlog::warn("gaga-server: cannot raise the open-file limit from {}: {}", before, std::strerror(errno));
    return;
  }
  spdlog::info("gaga-server: open-file limit raised from {} to {}", before, limit.rlim_cur);
}

// gaga-server serve: the gRPC and REST service over one SQLite file (jobs,
// stage cache, uploaded models) until SIGTERM or SIGINT, then a graceful
// shutdown: health NOT_SERVING, no new jobs, running jobs get drain-seconds to
// finish, then are interrupted and left queued for the next start.
int Serve(const ServeFlags& f) {
  RaiseDescriptorLimit();
  // Block the shutdown signals in every thread; one thread waits for them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (!f.tls_cert.empty() || !f.tls_key.empty()) {
    if (f.tls_cert.empty() || f.tls_key.empty()) {
      std::cerr << "error: tls-cert and tls-key go together (give both, or neither for plaintext)\n";
      return kExitUsage;
    }
    absl::StatusOr<std::string> cert = ReadFile(f.tls_cert, "tls-cert");
    if (!cert.ok()) return PrintStatus(cert.status(), kExitUsage);
    absl::StatusOr<std::string> key = ReadFile(f.tls_key, "tls-key");
    if (!key.ok()) return PrintStatus(key.status(), kExitUsage);
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({*key, *cert});
    credentials = grpc::SslServerCredentials(ssl);
  }

  // A file size limit (ulimit -f) fails the write (EFBIG, reported as a full
  // disk) instead of killing the server.
  std::signal(SIGXFSZ, SIG_IGN);
  gaga::CacheOptions cache_options;
  cache_options.max_bytes = f.cache_max_mb << 20;
  absl::StatusOr<Database> db = OpenDatabase(f.db, cache_options, absl::OkStatus());
  if (!db.ok() && (db.status().code() == absl::StatusCode::kResourceExhausted ||
                   db.status().code() == absl::StatusCode::kUnavailable)) {
    // A disk that takes no writes (full, read-only): serve what is stored.
    spdlog::error("gaga-server: cannot open {} for writing ({}); starting read-only: reads and health are served, "
                  "jobs and uploads are refused until a restart with the disk writable",
                  f.db, db.status().ToString());
    db = OpenDatabase(f.db, cache_options, db.status());
  }
  if (!db.ok()) return PrintStatus(db.status(), kExitFailed);
  const gaga::ModelRegistry models(db->models.get());
  // The Slurm executor is made (and its settings checked) before the job
  // manager, which recovers jobs through it, and destroyed after it.
  std::unique_ptr<gaga::SlurmExecutor> slurm;
  if (f.executor == "slurm") {
    gaga::SlurmSettings settings = f.slurm;
    if (settings.worker.empty()) {
      std::error_code ec;
      settings.worker = std::filesystem::canonical("/proc/self/exe", ec).string();
    }
    auto created = gaga::SlurmExecutor::Create(settings, f.db, db->cache.get(), db->jobs.get(), db->models.get());
    if (!created.ok()) {
      return PrintStatus(created.status(),
                         created.status().code() == absl::StatusCode::kUnavailable ? kExitFailed : kExitUsage);
    }
    slurm = *std::move(created);
  }
  gaga::JobManagerOptions jm;
  jm.workers = f.workers;
  // With Slurm, workers bounds the jobs handed to the cluster at once (each
  // waits on a thread of its own); 0 means 64.
  if (slurm && jm.workers == 0) jm.workers = 64;
  jm.executor = slurm.get();
  jm.threads_per_job = f.threads_per_job > 0 ? f.threads_per_job : 1;
  jm.max_queue = f.max_queue;
  jm.models = &models;
  jm.memory_cache_bytes = static_cast<size_t>(f.memory_cache_mb) << 20;
  jm.job_limits.max_job_memory_bytes = static_cast<uint64_t>(f.max_job_memory_mb) << 20;
  auto jobs = gaga::JobManager::Create(db->jobs.get(), db->cache.get(), jm);
  if (!jobs.ok()) return PrintStatus(jobs.status(), kExitFailed);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  gaga::JobServiceImpl service(jobs->get(), f.token);
  gaga::ModelServiceImpl model_service(&models, f.token);
  gaga::CacheServiceImpl cache_service(db->cache.get(), f.token);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(f.grpc_listen, credentials, &port);
  builder.RegisterService(&service);
  builder.RegisterService(&model_service);
  builder.RegisterService(&cache_service);
  builder.SetMaxReceiveMessageSize(8 << 20);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::cerr << "error: grpc-listen: cannot serve on '" << f.grpc_listen << "'"
              << (f.tls_cert.empty() ? "" : " (or tls-cert / tls-key do not hold a PEM certificate and its key)")
              << "\n";
    return kExitUsage;
  }
  gaga::HttpOptions http_options;
  http_options.web_dir = f.web_dir;
  http_options.cache = db->cache.get();
  http_options.models = &models;
  http_options.token = f.token;
  http_options.max_body_bytes = static_cast<size_t>(f.max_body_kb) << 10;
  http_options.max_connections = f.max_connections;
  gaga::HttpServer http(jobs->get(), http_options);
  if (absl::Status s = http.Start(f.http_listen, f.http_threads); !s.ok()) return PrintStatus(s, kExitUsage);
  // The standard health service: the server ("") and each API service by name.
  grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
  for (const char* name : {"gaga.v1.JobService", "gaga.v1.ModelService", "gaga.v1.CacheService"}) {
    health->SetServingStatus(name, true);
  }
  // Whether new work can be stored (a full or read-only disk says no).
  gaga::AcceptingWorkHealth accepting_work(jobs->get(), health);
  (*jobs)->Start();
  spdlog::info("gaga-server: gRPC on {} (port {}, {}), HTTP on {} (port {}), database {}, executor {}", f.grpc_listen,
               port, f.tls_cert.empty() ? "plaintext" : "TLS", f.http_listen, http.port(), f.db, f.executor);
  std::printf("listening grpc %d http %d\n", port, http.port());
  std::fflush(stdout);
  int sig = 0;
  sigwait(&signals, &sig);
  spdlog::info("gaga-server: signal {}; draining (up to {} s for running jobs)", sig, f.drain_seconds);
  accepting_work.Stop();
  health->SetServingStatus(false);  // every service, "" included
  http.SetDraining(true);
  const int still_running = (*jobs)->Drain(f.drain_seconds);
  if (still_running > 0) spdlog::info("gaga-server: interrupting {} running job(s); they stay queued", still_running);
  (*jobs)->Shutdown();
  http.Stop();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  spdlog::info("gaga-server: stopped");
  return 0;
}

// The help text of --max-job-memory-mb (run and serve).
constexpr const char* kMaxJobMemoryHelp =
    "Largest memory one job may need by its estimate, MiB; larger jobs are refused (0 = half of RAM)";

// `serve`'s listening, storage and job-pool options (the order --help and
// --print-config show).
void DefineServeOptions(CLI::App* serve, ServeFlags& serve_flags) {
  serve->fallthrough();  // --config may follow `serve`
  serve->add_option("--grpc-listen", serve_flags.grpc_listen, "gRPC address (host:port; port 0 picks one)")
      ->capture_default_str();
  serve->add_option("--http-listen", serve_flags.http_listen, "REST and dashboard address (host:port; port 0 picks one)")
      ->capture_default_str();
  serve->add_option("--db", serve_flags.db, "SQLite file for jobs, the stage cache and uploaded models")
      ->capture_default_str();
  serve->add_option("--web-dir", serve_flags.web_dir, "Dashboard files served at /")->capture_default_str();
  serve->add_option("--token", serve_flags.token,
                    "Bearer token required by every state-changing call (gRPC and REST); reads stay open")
      ->envname("GAGA_TOKEN")
      ->capture_default_str();
  serve->add_option("--workers", serve_flags.workers,
                    "Jobs computing at once, one core each; a job waiting for another's stage output lends its core "
                    "(0 = cores)")
      ->check(CLI::Range(0, 256))
      ->capture_default_str();
  serve->add_option("--threads-per-job", serve_flags.threads_per_job, "Threads inside one job")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  serve->add_option("--max-queue", serve_flags.max_queue, "Pending jobs before RESOURCE_EXHAUSTED")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  serve->add_option("--cache-max-mb", serve_flags.cache_max_mb, "Stage cache size cap, MiB")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 30))
      ->capture_default_str();
  serve->add_option("--memory-cache-mb", serve_flags.memory_cache_mb,
                    "Spaces kept decoded in memory between jobs, MiB (0 = a quarter of RAM, at most 4096)")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 30))
      ->capture_default_str();
  serve->add_option("--max-job-memory-mb", serve_flags.max_job_memory_mb, kMaxJobMemoryHelp)
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40))
      ->capture_default_str();
  serve->add_option("--http-threads", serve_flags.http_threads, "Threads serving REST and static files")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  serve->add_option("--max-body-kb", serve_flags.max_body_kb, "Largest REST request body, KiB (larger: 413)")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 20))
      ->capture_default_str();
  serve->add_option("--max-connections", serve_flags.max_connections,
                    "REST connections open at once (idle ones are closed to make room; then 503)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  serve->add_option("--tls-cert", serve_flags.tls_cert, "PEM certificate (chain) for gRPC over TLS; with --tls-key")
      ->capture_default_str();
  serve->add_option("--tls-key", serve_flags.tls_key, "PEM private key of --tls-cert")->capture_default_str();
  serve->add_option("--drain-seconds", serve_flags.drain_seconds,
                    "On SIGTERM, how long running jobs may go on before they are interrupted and requeued")
      ->check(CLI::Range(0.0, 86400.0))
      ->capture_default_str();
  serve->add_option("--log-level", serve_flags.log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}))
      ->capture_default_str();
  serve->add_option("--executor", serve_flags.executor,
                    "Where jobs run: local (the worker pool) or slurm (tasks of a Slurm cluster, see slurm-*)")
      ->check(CLI::IsMember({"local", "slurm"}))
      ->capture_default_str();
}

// `serve`'s Slurm executor options and --print-config.
void DefineSlurmOptions(CLI::App* serve, ServeFlags& serve_flags, bool* print_config) {
  gaga::SlurmSettings& sl = serve_flags.slurm;
  serve->add_option("--slurm-partition", sl.partition, "Slurm: the partition tasks are submitted to (empty: the cluster's default)")
      ->capture_default_str();
  serve->add_option("--slurm-account", sl.account, "Slurm: the account tasks are charged to (empty: the user's default)")
      ->capture_default_str();
  serve->add_option("--slurm-time", sl.time_limit, "Slurm: the time limit of one task (Slurm's time format)")
      ->capture_default_str();
  serve->add_option("--slurm-cpus-per-task", sl.cpus_per_task, "Slurm: CPUs per task, also the task's threads")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  serve->add_option("--slurm-worker", sl.worker,
                    "Slurm: gaga-server's absolute path on the compute nodes (empty: this binary's path)")
      ->capture_default_str();
  serve->add_option("--slurm-spool", sl.spool, "Slurm: the spool directory on the shared filesystem (required)")
      ->capture_default_str();
  serve->add_option("--slurm-array-limit", sl.array_limit, "Slurm: array elements of one submission running at once")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  serve->add_option("--slurm-retries", sl.retries, "Slurm: resubmissions of a task that ended without a result")
      ->check(CLI::Range(0, 100))
      ->capture_default_str();
  serve->add_option("--slurm-poll-ms", sl.poll_ms, "Slurm: how often squeue and the spool are polled, milliseconds")
      ->check(CLI::Range(10, 600000))
      ->capture_default_str();
  serve->add_flag("--print-config", *print_config, "Print the effective settings as TOML and exit")
      ->configurable(false);
}

// `backup`'s options.
CLI::App* DefineBackup(CLI::App& app, std::string* backup_db, std::string* backup_to, int* backup_pages) {
  CLI::App* backup = app.add_subcommand("backup", "Online backup of the SQLite file (jobs and stage cache), safe "
                                                  "while the server runs; restore by starting a server on the copy");
  backup->add_option("--db", *backup_db, "The server's SQLite file")->required();
  backup->add_option("--to", *backup_to, "The backup file (written as FILE.partial, checked, then renamed)")
      ->required();
  backup->add_option("--pages-per-step", *backup_pages, "Pages copied per backup step (16 KiB each)")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  return backup;
}

// `task`'s options.
CLI::App* DefineTask(CLI::App& app, TaskFlags& task_flags) {
  CLI::App* task = app.add_subcommand("task", "Run one Slurm task from a spool directory and write its result "
                                              "there (the same job runner as run)");
  task->add_option("--spool", task_flags.spool, "Spool directory on the shared filesystem")->required();
  task->add_option("--task", task_flags.task, "Task id (spool/tasks/<id>/spec.json)");
  task->add_option("--task-list", task_flags.task_list, "File of task ids, one a line (for sbatch --array)");
  task->add_option("--index", task_flags.index, "Line of --task-list, 0-based")
      ->envname("SLURM_ARRAY_TASK_ID")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40));
  task->add_option("--threads", task_flags.threads, "Worker threads (0 = all cores)")
      ->envname("SLURM_CPUS_PER_TASK")
      ->check(CLI::Range(0, 1024));
  return task;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gaga-server: Genetic Algorithm Gait Analysis service"};
  app.require_subcommand(1);
  std::string spec_path, out_dir, model_file, axis;
  int threads = 0;
  double sprawl = 0;
  bool summary = false;
  std::string db_path;
  CLI::App* run = app.add_subcommand("run", "Run one job in-process and print its result as JSON");
  std::string reproduce_path;
  bool force = false;
  run->add_option("spec", spec_path, "Job spec JSON file ('-' for stdin)");
  run->add_option("--reproduce", reproduce_path,
                  "Run the recorded resolved spec of this result.json again and compare (exit 0 bit-identical, "
                  "3 different)");
  run->add_flag("--force", force, "With --reproduce: go ahead when the engine version or the model differs");
  run->add_option("--out", out_dir, "Write result.json and the exports into this directory");
  run->add_option("--threads", threads, "Worker threads (0 = all cores)")->check(CLI::Range(0, 1024));
  run->add_flag("--summary", summary, "Print a short summary instead of the result JSON");
  run->add_option("--db", db_path, "SQLite file for the stage cache (explored and constrained spaces)");
  int64_t run_max_job_memory_mb = 0;
  run->add_option("--max-job-memory-mb", run_max_job_memory_mb, kMaxJobMemoryHelp)
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40));
  CLI::App* stand = app.add_subcommand("stand-model", "Derive world_from_root so each limb stands (§3)");
  stand->add_option("file", model_file, "Model file")->required();
  stand->add_option("--lateral", axis, "Root-frame lateral axis (x, y or z)")->required();
  stand->add_option("--sprawl", sprawl, "Tilt the standing limb outward about the forward axis, degrees")
      ->check(CLI::Range(0.0, 85.0));
  ServeFlags serve_flags;
  bool print_config = false;
  // Config files hold serve settings: `gaga-server serve --config FILE`.
  app.config_formatter(std::make_shared<ServeConfigFormat>());
  app.set_config("--config", "", "TOML (or INI) file of serve settings; flags override it")->check(CLI::ExistingFile);
  app.allow_config_extras(CLI::config_extras_mode::error);
  CLI::App* serve = app.add_subcommand("serve", "Run the gRPC and REST service");
  DefineServeOptions(serve, serve_flags);
  DefineSlurmOptions(serve, serve_flags, &print_config);
  std::string backup_db, backup_to;
  int backup_pages = 1024;
  CLI::App* backup = DefineBackup(app, &backup_db, &backup_to, &backup_pages);
  TaskFlags task_flags;
  CLI::App* task = DefineTask(app, task_flags);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ConfigError& e) {
    return ConfigFail(app, e.what());
  } catch (const CLI::ParseError& e) {
    if (!ConfigPath(app).empty() && e.get_exit_code() != 0) {
      // The error may come from the file (a bad value) or from a flag.
      std::cerr << "error: " << e.what() << " (from the flags or the config file '" << ConfigPath(app) << "')\n";
      return kExitUsage;
    }
    return app.exit(e) == 0 ? 0 : kExitUsage;
  }
  // Logs go to stderr (stdout carries the "listening" line and results).
  spdlog::set_default_logger(spdlog::stderr_color_mt("gaga"));
  gaga::InstallJobLogPattern();
  spdlog::set_level(spdlog::level::warn);
  if (*run) {
    return Run(spec_path, out_dir, threads, summary, db_path, reproduce_path, force,
               {static_cast<uint64_t>(run_max_job_memory_mb) << 20});
  }
  if (*stand) return StandModel(model_file, axis, sprawl);
  if (*backup) return Backup(backup_db, backup_to, backup_pages);
  if (*task) return Task(task_flags);
  if (*serve) {
    if (print_config) {
      std::cout << SettingsToml(*serve);
      return 0;
    }
    spdlog::set_level(spdlog::level::from_str(serve_flags.log_level));
    return Serve(serve_flags);
  }
  return kExitUsage;
}
