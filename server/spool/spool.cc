#include "server/spool/spool.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "common/proto_json.h"
#include "core/pipeline.h"
#include "core/stage_keys.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/text_format.h"
#include "google/protobuf/util/json_util.h"
#include "server/run/exception_status.h"
#include "server/run/job_runner.h"
#include "server/spec/model_io.h"
#include "spdlog/spdlog.h"
#include "storage/stage_cache.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;
using google::protobuf::Struct;
using google::protobuf::Value;

constexpr char kBlobMagic[] = "GAGA-SPOOL-BLOB 1";
constexpr char kSpooledModelDir[] = "models/";
constexpr char kSpooledModelSuffix[] = ".textproto";
// tasks/<id>/model_ref: the model reference as submitted, when the task's
// spec names a spooled model instead (WriteSpoolTask).
constexpr char kModelReferenceFile[] = "model_ref";
constexpr size_t kMaxHeaderBytes = 4096;

std::string HostName() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "unknown";
  return buf;
}

absl::Status IoError(const std::string& what, const fs::path& path) {
  return absl::UnavailableError(absl::StrCat("spool: ", what, " '", path.string(), "': ", std::strerror(errno)));
}

absl::Status FsyncDir(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return IoError("cannot open directory", dir);
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return IoError("cannot sync directory", dir);
  return absl::OkStatus();
}

// Writes `parts` (concatenated) to `path` through a temporary file in the
// same directory: write, fsync, rename, fsync the directory.
absl::Status AtomicWrite(const fs::path& path, std::initializer_list<std::string_view> parts) {
  static std::atomic<uint64_t> counter{0};
  const fs::path dir = path.parent_path();
  const fs::path tmp = dir / absl::StrCat(".", path.filename().string(), ".tmp.", HostName(), ".", ::getpid(), ".",
                                          counter.fetch_add(1));
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return IoError("cannot create", tmp);
  for (std::string_view part : parts) {
    const char* p = part.data();
    size_t left = part.size();
    while (left > 0) {
      const ssize_t n = ::write(fd, p, left);
      if (n < 0) {
        if (errno == EINTR) continue;
        const absl::Status s = IoError("cannot write", tmp);
        ::close(fd);
        ::unlink(tmp.c_str());
        return s;
      }
      p += n;
      left -= static_cast<size_t>(n);
    }
  }
  if (::fsync(fd) != 0) {
    const absl::Status s = IoError("cannot sync", tmp);
    ::close(fd);
    ::unlink(tmp.c_str());
    return s;
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const absl::Status s = IoError("cannot rename into place", path);
    ::unlink(tmp.c_str());
    return s;
  }
  return FsyncDir(dir);
}

// The whole file, or nullopt when it does not exist.
absl::StatusOr<std::optional<std::string>> ReadFile(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return std::nullopt;
    return IoError("cannot open", path);
  }
  std::string data;
  char buf[1 << 16];
  while (true) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n == 0) break;
    if (n < 0) {
      if (errno == EINTR) continue;
      const absl::Status s = IoError("cannot read", path);
      ::close(fd);
      return s;
    }
    data.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
  return data;
}

// A spooled model reference ("models/<sha256>.textproto", relative to the
// spool) becomes the file's path, once the file matches the SHA-256 in its
// name; any other model reference is left as it is.
absl::StatusOr<v1::JobSpec> WithSpooledModel(const Spool& spool, v1::JobSpec spec) {
  const std::string& ref = spec.model();
  if (!ref.starts_with(kSpooledModelDir)) return spec;
  const size_t prefix = sizeof kSpooledModelDir - 1, suffix = sizeof kSpooledModelSuffix - 1;
  const std::string hash = ref.size() > prefix + suffix ? ref.substr(prefix, ref.size() - prefix - suffix) : "";
  if (!ref.ends_with(kSpooledModelSuffix) || !ValidateCacheKey(hash, "model").ok()) {
    v1::FieldViolation v;
    v.set_field("model");
    v.set_description(absl::StrCat("'", ref, "' is not a spooled model (models/<sha256>.textproto)"));
    return InvalidArgumentWithViolations({v});
  }
  const fs::path path = spool.root() / ref;
  absl::StatusOr<std::optional<std::string>> text = ReadFile(path);
  if (!text.ok()) return text.status();
  if (!text->has_value()) {
    return absl::NotFoundError(absl::StrCat("model: the spooled model file '", path.string(), "' does not exist"));
  }
  if (Sha256Hex(**text) != hash) {
    return absl::DataLossError(
        absl::StrCat("model: the spooled model file '", path.string(), "' fails its SHA-256 checksum"));
  }
  spec.set_model(path.string());
  return spec;
}

std::string ToJson(const google::protobuf::Message& m) { return ProtoToJsonOrEmpty(m, {.pretty = true}); }

Value Str(const std::string& s) {
  Value v;
  v.set_string_value(s);
  return v;
}
Value Num(double d) {
  Value v;
  v.set_number_value(d);
  return v;
}

std::string GetStr(const Struct& s, const std::string& field) {
  auto it = s.fields().find(field);
  return it == s.fields().end() ? "" : it->second.string_value();
}

std::string OutcomeJson(const TaskOutcome& o) {
  Struct s;
  auto& f = *s.mutable_fields();
  f["task_id"] = Str(o.task_id);
  f["state"] = Str(o.succeeded ? "SUCCEEDED" : "FAILED");
  if (!o.succeeded) {
    Struct err;
    (*err.mutable_fields())["code"] = Str(absl::StatusCodeToString(o.code));
    (*err.mutable_fields())["code_number"] = Num(static_cast<int>(o.code));
    (*err.mutable_fields())["message"] = Str(o.message);
    *f["error"].mutable_struct_value() = err;
  }
  if (o.succeeded) f["result"] = Str("result.pb");
  auto* exports = f["exports"].mutable_list_value();
  for (const auto& e : o.exports) *exports->add_values() = Str(e);
  auto* blobs = f["new_blobs"].mutable_list_value();
  for (const SpoolBlobInfo& b : o.new_blobs) {
    Struct bs;
    auto& bf = *bs.mutable_fields();
    bf["stage"] = Str(b.stage);
    bf["key"] = Str(b.key);
    bf["parent"] = Str(b.parent);
    bf["bytes"] = Num(static_cast<double>(b.bytes));
    bf["sha256"] = Str(b.sha256);
    *blobs->add_values()->mutable_struct_value() = bs;
  }
  auto* stages = f["stages"].mutable_list_value();
  for (const auto& [name, cached] : o.stages) {
    Struct st;
    (*st.mutable_fields())["stage"] = Str(name);
    (*st.mutable_fields())["cached"].set_bool_value(cached);
    *stages->add_values()->mutable_struct_value() = st;
  }
  f["host"] = Str(o.host);
  f["slurm_job_id"] = Str(o.slurm_job_id);
  f["seconds"] = Num(o.seconds);
  f["engine_version"] = Str(o.engine_version);
  return ToJson(s);
}

absl::StatusOr<TaskOutcome> ParseOutcome(const std::string& json, const fs::path& path) {
  Struct s;
  if (!google::protobuf::util::JsonStringToMessage(json, &s).ok()) {
    return absl::DataLossError(absl::StrCat("spool: unreadable outcome '", path.string(), "'"));
  }
  TaskOutcome o;
  o.task_id = GetStr(s, "task_id");
  const std::string state = GetStr(s, "state");
  if (state != "SUCCEEDED" && state != "FAILED") {
    return absl::DataLossError(absl::StrCat("spool: outcome '", path.string(), "' has no state"));
  }
  o.succeeded = state == "SUCCEEDED";
  if (auto it = s.fields().find("error"); it != s.fields().end()) {
    const Struct& e = it->second.struct_value();
    if (auto c = e.fields().find("code_number"); c != e.fields().end()) {
      o.code = static_cast<absl::StatusCode>(static_cast<int>(c->second.number_value()));
    }
    o.message = GetStr(e, "message");
  }
  if (auto it = s.fields().find("exports"); it != s.fields().end())
    for (const Value& v : it->second.list_value().values()) o.exports.push_back(v.string_value());
  if (auto it = s.fields().find("new_blobs"); it != s.fields().end()) {
    for (const Value& v : it->second.list_value().values()) {
      const Struct& b = v.struct_value();
      SpoolBlobInfo info;
      info.stage = GetStr(b, "stage");
      info.key = GetStr(b, "key");
      info.parent = GetStr(b, "parent");
      info.sha256 = GetStr(b, "sha256");
      if (auto n = b.fields().find("bytes"); n != b.fields().end()) info.bytes = static_cast<int64_t>(n->second.number_value());
      o.new_blobs.push_back(std::move(info));
    }
  }
  if (auto it = s.fields().find("stages"); it != s.fields().end()) {
    for (const Value& v : it->second.list_value().values()) {
      const Struct& st = v.struct_value();
      auto c = st.fields().find("cached");
      o.stages.emplace_back(GetStr(st, "stage"), c != st.fields().end() && c->second.bool_value());
    }
  }
  o.host = GetStr(s, "host");
  o.slurm_job_id = GetStr(s, "slurm_job_id");
  if (auto it = s.fields().find("seconds"); it != s.fields().end()) o.seconds = it->second.number_value();
  o.engine_version = GetStr(s, "engine_version");
  return o;
}

// Parses a blob header ("name value" lines up to a blank line); returns the
// payload offset, or 0 when the header is malformed.
size_t ParseBlobHeader(std::string_view file, SpoolBlobInfo* info, std::string* reason) {
  const size_t end = file.substr(0, kMaxHeaderBytes).find("\n\n");
  if (end == std::string_view::npos) {
    *reason = "no header";
    return 0;
  }
  std::istringstream lines{std::string(file.substr(0, end))};
  std::string line;
  if (!std::getline(lines, line) || line != kBlobMagic) {
    *reason = "not a spool blob";
    return 0;
  }
  while (std::getline(lines, line)) {
    const size_t sp = line.find(' ');
    if (sp == std::string::npos) continue;
    const std::string name = line.substr(0, sp), value = line.substr(sp + 1);
    if (name == "stage") info->stage = value;
    if (name == "key") info->key = value;
    if (name == "parent") info->parent = value == "-" ? "" : value;
    if (name == "sha256") info->sha256 = value;
    if (name == "bytes") info->bytes = std::strtoll(value.c_str(), nullptr, 10);
  }
  return end + 2;
}

}  // namespace

absl::Status ValidateTaskId(const std::string& task_id, const std::string& field) {
  bool ok = !task_id.empty() && task_id.size() <= 128 && task_id[0] != '.';
  for (char c : task_id) ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-');
  if (ok) return absl::OkStatus();
  v1::FieldViolation v;
  v.set_field(field);
  v.set_description(absl::StrCat("'", task_id, "' is not a task id (1-128 of A-Z a-z 0-9 . _ -, not starting with .)"));
  return InvalidArgumentWithViolations({v});
}

absl::Status ValidateCacheKey(const std::string& key, const std::string& field) {
  bool ok = key.size() == 64;
  for (char c : key) ok = ok && ((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'));
  if (ok) return absl::OkStatus();
  v1::FieldViolation v;
  v.set_field(field);
  v.set_description(absl::StrCat("'", key, "' is not a cache key (64 lower-case hex digits)"));
  return InvalidArgumentWithViolations({v});
}

absl::StatusOr<Spool> Spool::Open(const std::string& root, const std::string& setting) {
  if (root.empty()) return absl::FailedPreconditionError(absl::StrCat(setting, ": the spool directory is not set"));
  std::error_code ec;
  fs::path p = fs::absolute(root, ec);
  if (!fs::is_directory(p, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat(setting, ": the spool directory '", root, "' does not exist or is not a directory"));
  }
  for (const char* sub : {"tasks", "blobs", "arrays"}) {
    fs::create_directories(p / sub, ec);
    // Probe by writing: access(2) says yes to root even where NFS root
    // squashing or a read-only mount will refuse the write.
    const fs::path probe = p / sub / absl::StrCat(".probe.", HostName(), ".", ::getpid());
    const int fd = ec ? -1 : ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
      return absl::FailedPreconditionError(absl::StrCat(setting, ": the spool directory '", (p / sub).string(),
                                                        "' is not writable: ",
                                                        ec ? ec.message() : std::string(std::strerror(errno))));
    }
    ::close(fd);
    ::unlink(probe.c_str());
  }
  return Spool(std::move(p));
}

absl::Status Spool::WriteTaskSpec(const std::string& task_id, const v1::JobSpec& spec) const {
  if (absl::Status s = ValidateTaskId(task_id, "task_id"); !s.ok()) return s;
  std::error_code ec;
  fs::create_directories(TaskDir(task_id), ec);
  if (ec) return IoError("cannot create task directory", TaskDir(task_id));
  return AtomicWrite(TaskDir(task_id) / "spec.json", {ToJson(spec)});
}

absl::StatusOr<fs::path> Spool::WriteTaskList(const std::string& name, const std::vector<std::string>& task_ids) const {
  if (absl::Status s = ValidateTaskId(name, "array name"); !s.ok()) return s;
  std::string text;
  for (const std::string& id : task_ids) {
    if (absl::Status s = ValidateTaskId(id, "task_id"); !s.ok()) return s;
    absl::StrAppend(&text, id, "\n");
  }
  const fs::path path = root_ / "arrays" / (name + ".tasks");
  if (absl::Status s = AtomicWrite(path, {text}); !s.ok()) return s;
  return path;
}

absl::StatusOr<std::string> Spool::WriteModel(std::string_view textproto) const {
  const std::string ref = absl::StrCat(kSpooledModelDir, Sha256Hex(textproto), kSpooledModelSuffix);
  std::error_code ec;
  fs::create_directories(root_ / kSpooledModelDir, ec);
  if (ec) return IoError("cannot create", root_ / kSpooledModelDir);
  const fs::path path = root_ / ref;
  // Content-addressed: a file already there with these bytes is kept; a
  // damaged one is replaced.
  absl::StatusOr<std::optional<std::string>> existing = ReadFile(path);
  if (existing.ok() && existing->has_value() && **existing == textproto) return ref;
  if (absl::Status s = AtomicWrite(path, {textproto}); !s.ok()) return s;
  return ref;
}

absl::Status Spool::WriteBlob(const std::string& stage, const std::string& key, const std::string& parent,
                              std::string_view data) const {
  if (absl::Status s = ValidateCacheKey(key, "key"); !s.ok()) return s;
  const std::string header =
      absl::StrCat(kBlobMagic, "\nstage ", stage, "\nkey ", key, "\nparent ", parent.empty() ? "-" : parent,
                   "\nbytes ", data.size(), "\nsha256 ", Sha256Hex(data), "\nengine ", kEngineVersion, "\n\n");
  return AtomicWrite(BlobPath(key), {header, data});
}

absl::StatusOr<std::optional<std::string>> Spool::ReadBlob(const std::string& stage, const std::string& key,
                                                           SpoolBlobInfo* info_out) const {
  if (absl::Status s = ValidateCacheKey(key, "key"); !s.ok()) return s;
  absl::StatusOr<std::optional<std::string>> file = ReadFile(BlobPath(key));
  if (!file.ok() || !file->has_value()) return file;
  SpoolBlobInfo info;
  std::string reason;
  const size_t offset = ParseBlobHeader(**file, &info, &reason);
  if (offset > 0) {
    const int64_t payload = static_cast<int64_t>((*file)->size() - offset);
    if (info.key != key) {
      reason = "its header names another key";
    } else if (info.stage != stage) {
      reason = absl::StrCat("its header names stage '", info.stage, "', not '", stage, "'");
    } else if (info.bytes != payload) {
      reason = absl::StrCat("its header says ", info.bytes, " bytes but ", payload, " follow");
    } else if (Sha256Hex(std::string_view(**file).substr(offset)) != info.sha256) {
      reason = "its payload fails the SHA-256 checksum";
    }
  }
  if (!reason.empty()) {
    spdlog::warn("spool: {} blob {} is corrupt ({}); ignored", stage, key.substr(0, 12), reason);
    return std::nullopt;
  }
  if (info_out) *info_out = info;
  (*file)->erase(0, offset);
  return file;
}

absl::StatusOr<std::optional<TaskOutcome>> Spool::ReadOutcome(const std::string& task_id) const {
  if (absl::Status s = ValidateTaskId(task_id, "task_id"); !s.ok()) return s;
  const fs::path path = TaskDir(task_id) / "outcome.json";
  absl::StatusOr<std::optional<std::string>> text = ReadFile(path);
  if (!text.ok()) return text.status();
  if (!text->has_value()) return std::nullopt;
  absl::StatusOr<TaskOutcome> o = ParseOutcome(**text, path);
  if (!o.ok()) return o.status();
  return *std::move(o);
}

absl::StatusOr<v1::JobResult> Spool::ReadResult(const std::string& task_id) const {
  if (absl::Status s = ValidateTaskId(task_id, "task_id"); !s.ok()) return s;
  const fs::path path = TaskDir(task_id) / "result.pb";
  absl::StatusOr<std::optional<std::string>> bytes = ReadFile(path);
  if (!bytes.ok()) return bytes.status();
  if (!bytes->has_value()) return absl::NotFoundError(absl::StrCat("spool: no result '", path.string(), "'"));
  v1::JobResult r;
  if (!r.ParseFromString(**bytes)) return absl::DataLossError(absl::StrCat("spool: unreadable result '", path.string(), "'"));
  return r;
}

absl::StatusOr<std::string> Spool::ReadExport(const std::string& task_id, const std::string& name) const {
  if (absl::Status s = ValidateTaskId(task_id, "task_id"); !s.ok()) return s;
  if (absl::Status s = ValidateTaskId(name, "export"); !s.ok()) return s;
  const fs::path path = TaskDir(task_id) / "exports" / name;
  absl::StatusOr<std::optional<std::string>> data = ReadFile(path);
  if (!data.ok()) return data.status();
  if (!data->has_value()) return absl::NotFoundError(absl::StrCat("spool: no export '", path.string(), "'"));
  return **std::move(data);
}

absl::StatusOr<std::string> TaskIdFromList(const std::string& list_path, int64_t index) {
  std::ifstream in(list_path);
  if (!in) return absl::NotFoundError(absl::StrCat("--task-list: cannot read '", list_path, "'"));
  if (index < 0) return absl::OutOfRangeError(absl::StrCat("--index: ", index, " is negative"));
  std::string line;
  for (int64_t i = 0; std::getline(in, line); ++i) {
    if (i == index) {
      if (absl::Status s = ValidateTaskId(line, absl::StrCat(list_path, ":", index + 1)); !s.ok()) return s;
      return line;
    }
  }
  return absl::OutOfRangeError(absl::StrCat("--index: ", index, " is past the end of '", list_path, "'"));
}

absl::StatusOr<std::optional<std::string>> SpoolStageStore::Get(const std::string& stage, const std::string& key) {
  absl::StatusOr<std::optional<std::string>> blob = spool_->ReadBlob(stage, key);
  if (!blob.ok()) {
    spdlog::warn("spool: reading {} blob {}: {}; computing it instead", stage, key.substr(0, 12),
                 std::string(blob.status().message()));
    return std::nullopt;
  }
  return blob;
}

absl::Status SpoolStageStore::Put(const std::string& stage, const std::string& key, const std::string& parent_key,
                                  std::string_view blob) {
  if (absl::Status s = spool_->WriteBlob(stage, key, parent_key, blob); !s.ok()) {
    spdlog::warn("spool: writing {} blob {}: {}; the result goes on without it", stage, key.substr(0, 12),
                 std::string(s.message()));
    return absl::OkStatus();
  }
  std::lock_guard lock(mu_);
  written_.push_back({stage, key, parent_key, static_cast<int64_t>(blob.size()), Sha256Hex(blob)});
  return absl::OkStatus();
}

absl::StatusOr<bool> SpoolStageStore::Erase(const std::string& key) {
  if (absl::Status s = ValidateCacheKey(key, "key"); !s.ok()) return s;
  std::error_code ec;
  const bool removed = fs::remove(spool_->BlobPath(key), ec);
  if (ec) return IoError("cannot remove", spool_->BlobPath(key));
  return removed;
}

std::vector<SpoolBlobInfo> SpoolStageStore::written() const {
  std::lock_guard lock(mu_);
  return written_;
}

absl::StatusOr<int> PlaceStageBlobs(StageStore& cache, const ResolvedJob& job, const Spool& spool) {
  absl::StatusOr<JobStageKeys> keys = StageKeysForJob(job);
  if (!keys.ok()) return keys.status();
  int placed = 0;
  const std::pair<const char*, std::string> wanted[] = {{"explore", keys->explore}, {"organize", keys->organize}};
  for (const auto& [stage, key] : wanted) {
    if (key.empty()) continue;
    std::error_code ec;
    if (fs::exists(spool.BlobPath(key), ec)) continue;
    absl::StatusOr<std::optional<std::string>> blob = cache.Get(stage, key);
    if (!blob.ok()) return blob.status();
    if (!blob->has_value()) continue;
    const std::string parent = std::string(stage) == "organize" ? keys->explore : "";
    if (absl::Status s = spool.WriteBlob(stage, key, parent, **blob); !s.ok()) return s;
    ++placed;
  }
  return placed;
}

absl::StatusOr<int> IngestTaskBlobs(const Spool& spool, const TaskOutcome& outcome, StageStore& cache) {
  int ingested = 0;
  for (const SpoolBlobInfo& b : outcome.new_blobs) {
    absl::StatusOr<std::optional<std::string>> blob = spool.ReadBlob(b.stage, b.key);
    if (!blob.ok()) return blob.status();
    if (!blob->has_value()) {
      spdlog::warn("spool: task {}: {} blob {} missing or corrupt; not ingested", outcome.task_id, b.stage,
                   b.key.substr(0, 12));
      continue;
    }
    // Best effort, as when a local job stores a stage: the task's result does
    // not depend on it, only later reuse does.
    if (absl::Status s = cache.Put(b.stage, b.key, b.parent, **blob); !s.ok()) {
      spdlog::warn("spool: task {}: {} blob {} not ingested ({})", outcome.task_id, b.stage, b.key.substr(0, 12),
                   std::string(s.message()));
      continue;
    }
    ++ingested;
  }
  return ingested;
}

absl::StatusOr<v1::JobSpec> WriteSpoolTask(const Spool& spool, const std::string& task_id, const v1::JobSpec& spec,
                                           const ResolvedJob& job, const ModelRegistry& models, StageStore* cache) {
  v1::JobSpec out = spec;
  // Built-ins (by name or hash) resolve the same on every node; anything
  // else is resolved here, by the server's registry, and goes along.
  if (!ModelRegistry::BuiltinOnly().Resolve(spec.model()).ok()) {
    absl::StatusOr<Model> model = models.Resolve(spec.model());
    if (!model.ok()) return model.status();
    std::string text;
    if (!google::protobuf::TextFormat::PrintToString(ModelToProto(*model), &text)) {
      return absl::InternalError(absl::StrCat("spool: cannot write model '", model->name, "' as text"));
    }
    absl::StatusOr<std::string> ref = spool.WriteModel(text);
    if (!ref.ok()) return ref.status();
    out.set_model(*ref);
  }
  if (absl::Status s = spool.WriteTaskSpec(task_id, out); !s.ok()) return s;
  // The model as the user named it, for the result's provenance: the task
  // resolves the spooled file, but the job was made from this reference.
  if (out.model() != spec.model()) {
    if (absl::Status s = AtomicWrite(spool.TaskDir(task_id) / kModelReferenceFile, {spec.model()}); !s.ok()) return s;
  }
  if (cache) {
    absl::StatusOr<int> placed = PlaceStageBlobs(*cache, job, spool);
    if (!placed.ok()) spdlog::warn("spool: task {}: placing cached spaces: {}", task_id, placed.status().ToString());
  }
  return out;
}

absl::StatusOr<TaskOutcome> RunSpoolTask(const Spool& spool, const std::string& task_id,
                                         const TaskRunOptions& options) {
  if (absl::Status s = ValidateTaskId(task_id, "--task"); !s.ok()) return s;
  // A finished task is not run twice (Slurm may requeue one after it wrote
  // its outcome).
  absl::StatusOr<std::optional<TaskOutcome>> previous = spool.ReadOutcome(task_id);
  if (!previous.ok()) return previous.status();
  if (previous->has_value()) return **previous;

  const fs::path dir = spool.TaskDir(task_id);
  absl::StatusOr<std::optional<std::string>> spec_json = ReadFile(dir / "spec.json");
  if (!spec_json.ok()) return spec_json.status();
  if (!spec_json->has_value()) {
    return absl::NotFoundError(absl::StrCat("--task: no spec '", (dir / "spec.json").string(), "'"));
  }
  const auto t0 = std::chrono::steady_clock::now();
  TaskOutcome outcome;
  outcome.task_id = task_id;
  outcome.host = HostName();
  if (const char* j = std::getenv("SLURM_JOB_ID")) outcome.slurm_job_id = j;
  outcome.engine_version = kEngineVersion;
  auto finish = [&](absl::Status failure) -> absl::StatusOr<TaskOutcome> {
    outcome.succeeded = failure.ok();
    outcome.code = failure.code();
    outcome.message = std::string(failure.message());
    for (const auto& v : ViolationsFromStatus(failure))
      absl::StrAppend(&outcome.message, "\n  ", v.field(), ": ", v.description());
    outcome.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (absl::Status s = AtomicWrite(dir / "outcome.json", {OutcomeJson(outcome)}); !s.ok()) return s;
    return outcome;
  };

  // The same steps as `gaga-server run`.
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(**spec_json);
  if (!spec.ok()) return finish(spec.status());
  spec = WithSpooledModel(spool, *std::move(spec));
  if (!spec.ok() && spec.status().code() == absl::StatusCode::kUnavailable) return spec.status();  // spool I/O
  if (!spec.ok()) return finish(spec.status());
  absl::StatusOr<ResolvedJob> job = ResolveJobSpec(*spec, /*allow_model_paths=*/true);
  if (!job.ok()) return finish(job.status());
  absl::StatusOr<std::optional<std::string>> reference = ReadFile(dir / kModelReferenceFile);
  if (!reference.ok()) return reference.status();  // spool I/O: no outcome, retry
  if (reference->has_value()) job->source_spec.set_model(**reference);

  SpoolStageStore store(&spool);
  std::mutex progress_mu;
  std::string last_stage;
  auto last_write = std::chrono::steady_clock::now() - std::chrono::hours(1);
  RunOptions run;
  run.threads = options.threads;
  run.executor = "slurm";  // provenance: the Slurm job id from the environment (server/run/provenance.h)
  run.control.cancelled = options.cancelled;
  run.cache = &store;
  run.on_stage = [&](const char* stage, double fraction) {
    // At most about once a second, and at every stage change; best effort.
    std::lock_guard lock(progress_mu);
    const auto now = std::chrono::steady_clock::now();
    if (stage == last_stage && now - last_write < std::chrono::seconds(1)) return;
    last_stage = stage;
    last_write = now;
    Struct p;
    (*p.mutable_fields())["stage"] = Str(stage);
    (*p.mutable_fields())["fraction"] = Num(fraction);
    (void)AtomicWrite(dir / "progress.json", {ToJson(p)});
  };
  absl::StatusOr<JobOutput> out = absl::UnknownError("not run");
  try {  // the stages' exceptions are the job's failure (its outcome), as on the server
    out = RunJob(*job, run);
  } catch (...) {
    out = StatusFromCurrentException("job runner");
  }
  if (options.cancelled && options.cancelled->load()) {
    return absl::CancelledError(absl::StrCat("task ", task_id, ": cancelled (signal); no outcome written"));
  }
  outcome.new_blobs = store.written();
  if (!out.ok()) return finish(out.status());
  for (const auto& st : out->result.stages()) outcome.stages.emplace_back(st.stage(), st.cached());

  std::error_code ec;
  fs::create_directories(dir / "exports", ec);
  if (ec) return IoError("cannot create", dir / "exports");
  for (const auto& [name, text] : out->exports) {
    if (absl::Status s = AtomicWrite(dir / "exports" / name, {text}); !s.ok()) return s;
    outcome.exports.push_back(name);
  }
  std::string result_bytes;
  if (!out->result.SerializeToString(&result_bytes)) return absl::InternalError("task: cannot serialize the result");
  if (absl::Status s = AtomicWrite(dir / "result.pb", {result_bytes}); !s.ok()) return s;
  return finish(absl::OkStatus());
}

}  // namespace gaga
