#include "server/catalog.h"

#include "server/model_io.h"

namespace gaga {
namespace {
v1::ModelSummary Summarize(const Model& m, bool builtin) {
  v1::ModelSummary s;
  s.set_name(m.name);
  s.set_display_name(m.display_name);
  s.set_quadruped(m.IsQuadruped());
  s.set_builtin(builtin);
  s.add_fdof_counts(static_cast<uint32_t>(m.hind.FdofCount()));
  if (m.fore) s.add_fdof_counts(static_cast<uint32_t>(m.fore->FdofCount()));
  return s;
}
}  // namespace

absl::StatusOr<v1::ListModelsResponse> ListModels() {
  v1::ListModelsResponse r;
  for (const std::string& name : BuiltinModelNames()) {
    absl::StatusOr<Model> m = LoadModel(name);
    if (!m.ok()) return m.status();
    *r.add_models() = Summarize(*m, true);
  }
  return r;
}

absl::StatusOr<v1::Model> GetModel(const std::string& name) {
  if (name.find('/') != std::string::npos || name.find('.') != std::string::npos) {
    return absl::InvalidArgumentError("name: a built-in model name, not a path");
  }
  absl::StatusOr<Model> m = LoadModel(name);
  if (!m.ok()) return m.status();
  return ModelToProto(*m);
}

absl::StatusOr<v1::ValidateModelResponse> ValidateModel(const v1::ValidateModelRequest& req) {
  if (req.content().size() > (4u << 20)) return absl::ResourceExhaustedError("content: larger than 4 MiB");
  if (!req.format().empty() && req.format() != "textproto" && req.format() != "json") {
    return absl::InvalidArgumentError("format: must be \"textproto\" or \"json\"");
  }
  const ParsedModel p =
      ParseModel(req.content(), "model", req.format() == "json" ? ModelFormat::kJson : ModelFormat::kTextProto);
  v1::ValidateModelResponse r;
  r.set_valid(p.errors.empty());
  for (const ModelDiagnostic& d : p.errors) {
    v1::ModelDiagnostic* o = r.add_diagnostics();
    o->set_line(d.line);
    o->set_column(d.column);
    o->set_field(d.field);
    o->set_reason(d.reason);
  }
  if (p.model) *r.mutable_summary() = Summarize(*p.model, false);
  return r;
}

absl::StatusOr<v1::CacheStats> GetCacheStats(StageCache* cache) {
  absl::StatusOr<std::map<std::string, StageCounters>> stats = cache->Stats();
  if (!stats.ok()) return stats.status();
  v1::CacheStats out;
  for (const auto& [stage, c] : *stats) {
    v1::StageCacheStats* s = out.add_stages();
    s->set_stage(stage);
    s->set_entries(c.entries);
    s->set_bytes(c.bytes);
    s->set_hits(c.hits);
    s->set_misses(c.misses);
  }
  return out;
}

absl::Status EvictCache(StageCache* cache) { return cache->Clear(); }

}  // namespace gaga
