#include "server/run/provenance.h"

#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>

#include "common/proto_json.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/match.h"
#include "absl/strings/str_split.h"
#include "core/model_ops.h"
#include "server/run/cache_keys.h"
#include "gaga_build_info.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "server/run/job_runner.h"
#include "server/spec/model_io.h"
#include "storage/stage_cache.h"

namespace gaga {
namespace {

void AppendJsonString(std::string_view s, std::string* out) {
  out->push_back('"');
  for (const char c : s) {
    switch (c) {
      case '"': *out += "\\\""; break;
      case '\\': *out += "\\\\"; break;
      case '\n': *out += "\\n"; break;
      case '\r': *out += "\\r"; break;
      case '\t': *out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(c)));
          *out += buf;
        } else {
          out->push_back(c);
        }
    }
  }
  out->push_back('"');
}

void AppendCanonical(const google::protobuf::Value& v, std::string* out) {
  using google::protobuf::Value;
  switch (v.kind_case()) {
    case Value::kNullValue: *out += "null"; break;
    case Value::kNumberValue: *out += ShortestNumber(v.number_value()); break;
    case Value::kStringValue: AppendJsonString(v.string_value(), out); break;
    case Value::kBoolValue: *out += v.bool_value() ? "true" : "false"; break;
    case Value::kStructValue: {
      std::vector<std::string_view> keys;
      for (const auto& [k, unused] : v.struct_value().fields()) keys.push_back(k);
      std::sort(keys.begin(), keys.end());
      out->push_back('{');
      for (size_t i = 0; i < keys.size(); ++i) {
        if (i) out->push_back(',');
        AppendJsonString(keys[i], out);
        out->push_back(':');
        AppendCanonical(v.struct_value().fields().at(std::string(keys[i])), out);
      }
      out->push_back('}');
      break;
    }
    case Value::kListValue: {
      out->push_back('[');
      for (int i = 0; i < v.list_value().values_size(); ++i) {
        if (i) out->push_back(',');
        AppendCanonical(v.list_value().values(i), out);
      }
      out->push_back(']');
      break;
    }
    default: *out += "null";
  }
}

const Limb* LimbOf(const Model& m, LimbKind kind) {
  if (kind == LimbKind::kHind) return &m.hind;
  return m.fore ? &*m.fore : nullptr;
}

// The limb holding joint `name` (hind first), or "" when none does.
std::string LimbHolding(const Model& m, const std::string& name) {
  for (const LimbKind k : {LimbKind::kHind, LimbKind::kFore}) {
    const Limb* limb = LimbOf(m, k);
    if (!limb) continue;
    for (const Joint& j : limb->joints)
      if (j.name == name) return std::string(LimbKindName(k));
  }
  return "";
}

// Every OrganizeSpec field; the tolerance default (the angular resolution)
// and, with `limb`, the step-length multiple default are filled in.
void WriteOrganize(const OrganizeSpec& o, const SamplingParams& sampling, const Limb* limb, v1::OrganizeParams* out) {
  out->set_duty_factor(o.duty_factor);
  out->set_tolerance_deg(o.tolerance_deg.value_or(sampling.angular_resolution_deg));
  if (o.step_length_cm) {
    out->set_step_length_cm(*o.step_length_cm);
  } else if (o.step_length_hip_heights) {
    out->set_step_length_hip_heights(*o.step_length_hip_heights);
  } else if (limb) {
    out->set_step_length_hip_heights(limb->default_step_length_hip_heights);
  }
  if (o.step_width_cm) out->set_step_width_cm(*o.step_width_cm);
  out->set_box_count(o.box_count);
}

void WriteFindPath(const FindPathSpec& f, v1::GaParams* g) {
  g->set_population(f.ga.population);
  g->set_iterations(f.ga.iterations);
  g->set_crossover(f.ga.crossover);
  g->set_mutation(f.ga.mutation);
  g->set_tournament_probability(f.ga.tournament);
  g->set_best_selection(f.ga.best_selection);
  g->set_seed(f.ga.seed);
  g->set_optimizer(f.optimizer == Optimizer::kExact ? "exact" : "ga");
  g->set_stop_after_stale_iterations(static_cast<uint32_t>(f.ga.stop_after_stale_iterations));
  g->set_report_optimum(f.report_optimum);
  if (f.target_height_cm) g->set_target_height_cm(*f.target_height_cm);
  v1::FitnessWeights* w = g->mutable_weights();
  w->set_pitch(f.weights.pitch);
  w->set_yaw(f.weights.yaw);
  w->set_roll(f.weights.roll);
  w->set_vertical(f.weights.vertical);
  w->set_lateral(f.weights.lateral);
  w->set_fdof(f.weights.fdof);
}

// The §12 operations of the source spec, with their defaults filled in.
void WriteModelOptions(const ResolvedJob& job, v1::JobSpec* s) {
  const v1::JobSpec& src = job.source_spec;
  for (const v1::ScaleElement& e : src.scale()) {
    v1::ScaleElement* d = s->add_scale();
    *d = e;
    if (d->limb().empty()) d->set_limb(LimbHolding(job.source_model, e.joint()));
  }
  if (src.has_ankle_height()) {
    v1::AnkleHeight* a = s->mutable_ankle_height();
    *a = src.ankle_height();
    if (a->limb().empty()) a->set_limb("hind");
    if (a->joint().empty()) a->set_joint(a->limb() == "fore" ? "wrist" : "ankle");
    if (!a->has_tolerance_cm()) a->set_tolerance_cm(kAnkleHipHeightToleranceCm);
  }
  *s->mutable_remove_fdofs() = src.remove_fdofs();
  if (src.has_rom_perturbation()) {  // one ROM-uncertainty member (core/rom_perturb.h), defaults filled in
    v1::RomPerturbation* r = s->mutable_rom_perturbation();
    *r = src.rom_perturbation();
    if (!r->has_seed()) r->set_seed(1);
    if (!r->has_member()) r->set_member(0);
  }
}

std::string OperationLine(const v1::ScaleElement& e) {
  const std::string f = e.has_factor() ? absl::StrCat("x", ShortestNumber(e.factor()))
                                       : absl::StrCat("x(", absl::StrJoin(e.factors(), ", ", [](std::string* o, double v) {
                                                        o->append(ShortestNumber(v));
                                                      }),
                                                      ")");
  return absl::StrCat("scale ", e.limb(), ".", e.joint(), " ", f);
}

std::vector<std::string> OperationLines(const v1::JobSpec& resolved) {
  std::vector<std::string> out;
  for (const v1::ScaleElement& e : resolved.scale()) out.push_back(OperationLine(e));
  if (resolved.has_ankle_height()) {
    const v1::AnkleHeight& a = resolved.ankle_height();
    out.push_back(absl::StrCat("ankle_height ", a.limb(), ".", a.joint(), " k=", ShortestNumber(a.factor()),
                               " tolerance ", ShortestNumber(a.tolerance_cm()), " cm"));
  }
  for (const std::string& f : resolved.remove_fdofs()) out.push_back(absl::StrCat("remove_fdofs ", f));
  if (resolved.has_rom_perturbation()) {
    const v1::RomPerturbation& r = resolved.rom_perturbation();
    out.push_back(absl::StrCat("rom_perturbation f=", ShortestNumber(r.fraction()), " seed ", r.seed(), " member ",
                               r.member()));
  }
  return out;
}

std::string ModelSourceKind(const v1::JobSpec& spec, const Model& model) {
  const std::string& ref = spec.model();
  if (ref.find('/') != std::string::npos || ref.find('.') != std::string::npos) return "file";
  return BuiltinModelText(model.name).ok() ? "built-in" : "uploaded";
}

// The stage cache keys, from the result (the explore_trunk key, which the
// result does not hold, from its inputs).
void AddStages(const ResolvedJob& job, const v1::JobResult& r, v1::Provenance* p) {
  for (const v1::StageTiming& t : r.stages()) {
    std::string key;
    const std::string& s = t.stage();
    if (s == "explore") key = r.explore().cache_key();
    else if (s == "organize") key = r.organize().cache_key();
    else if (s == "explore_fore") key = r.quad().fore_explore().cache_key();
    else if (s == "organize_fore") key = r.quad().fore_organize().cache_key();
    else if (s == "trunk_constraint") key = r.quad().trunk().cache_key();
    else if (s == "explore_trunk" && job.model.trunk) {
      key = TrunkKey(*job.model.trunk, r.explore().hip_height_cm(), r.quad().fore_explore().hip_height_cm(),
                     job.quad.trunk_sampling);
    } else {
      continue;  // computed every run (find_path, refine, animate, export)
    }
    v1::StageProvenance* st = p->add_stages();
    st->set_stage(s);
    st->set_cache_key(key);
    st->set_reused(t.cached());
  }
}

std::string SlurmJobId() {
  const char* array = std::getenv("SLURM_ARRAY_JOB_ID");
  const char* task = std::getenv("SLURM_ARRAY_TASK_ID");
  if (array && task) return absl::StrCat(array, "_", task);
  const char* job = std::getenv("SLURM_JOB_ID");
  return job ? job : "";
}

std::string HostName() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "";
  return buf;
}

// The flags that can change floating-point results.
std::string FloatingPointFlags(absl::string_view flags) {
  std::vector<absl::string_view> kept;
  for (absl::string_view f : absl::StrSplit(flags, ' ', absl::SkipEmpty())) {
    for (absl::string_view p : {"-O", "-ffast-math", "-march", "-mtune", "-ffp-", "-funsafe-math", "-fno-math-errno",
                               "-ffinite-math", "-fno-trapping-math", "-frounding-math", "-fexcess-precision",
                               "-mfma", "-mavx", "-msse", "-mfpmath", "-fassociative-math", "-freciprocal-math"}) {
      if (absl::StartsWith(f, p)) {
        kept.push_back(f);
        break;
      }
    }
  }
  return absl::StrJoin(kept, " ");
}

std::string Indented(const std::string& text, absl::string_view prefix) {
  std::string out;
  for (absl::string_view line : absl::StrSplit(text, '\n')) absl::StrAppend(&out, prefix, line, "\n");
  return out;
}

std::string XmlEscaped(std::string_view s) {
  std::string out;
  for (const char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      default: out.push_back(c);
    }
  }
  return out;
}

// The header lines of a text export (without comment markers).
std::string HeaderText(const v1::Provenance& p) {
  const v1::BuildInfo& b = p.build();
  std::string s = absl::StrCat("made by GAGA ", b.project_version(), b.git_commit().empty() ? "" : " git ",
                               b.git_commit().substr(0, 12), b.git_dirty() ? " (modified)" : "", ", ", b.compiler(),
                               " ", b.fp_flags(), "; engine ", p.engine_version(), "\n");
  absl::StrAppend(&s, "model ", p.model().name(), " (", p.model().source(), ") sha256 ", p.model().sha256());
  for (const std::string& op : p.model().operations()) absl::StrAppend(&s, "; ", op);
  absl::StrAppend(&s, "\nseeds ", absl::StrJoin(p.seeds(), ","), "; resolved spec sha256 ", p.resolved_spec_sha256(),
                  "\nresolved spec ", p.resolved_spec_json());
  return s;
}

// A binary glTF (12-byte header "glTF", version 2, total length; then
// chunks of 4-byte length, 4-byte type and data padded to 4 bytes, the JSON
// chunk first) with the provenance in its asset's extras
// ({"asset":{"extras":{"provenance":...},...}}). Anything else is returned
// unchanged.
std::string GlbWithProvenance(const std::string& glb, const std::string& json) {
  constexpr uint32_t kMagic = 0x46546C67, kJsonChunk = 0x4E4F534A;
  auto u32 = [&](size_t at) {
    uint32_t v = 0;
    std::memcpy(&v, glb.data() + at, 4);
    return v;
  };
  if (glb.size() < 20 || u32(0) != kMagic || u32(8) != glb.size() || u32(16) != kJsonChunk) return glb;
  const uint32_t json_length = u32(12);
  if (20 + static_cast<size_t>(json_length) > glb.size()) return glb;
  std::string chunk = glb.substr(20, json_length);
  const size_t asset = chunk.find("\"asset\":{");
  if (asset == std::string::npos) return glb;
  chunk.insert(asset + 9, absl::StrCat("\"extras\":{\"provenance\":", json, "},"));
  while (chunk.size() % 4 != 0) chunk.push_back(' ');
  auto put = [](std::string* out, uint32_t v) { out->append(reinterpret_cast<const char*>(&v), 4); };
  const std::string rest = glb.substr(20 + json_length);
  std::string out = glb.substr(0, 8);
  put(&out, static_cast<uint32_t>(12 + 8 + chunk.size() + rest.size()));
  put(&out, static_cast<uint32_t>(chunk.size()));
  put(&out, kJsonChunk);
  out += chunk;
  out += rest;
  return out;
}

std::string AnnotateOne(const std::string& name, const std::string& text, const v1::Provenance& p,
                        const std::string& json) {
  // The data CSVs start with "# " lines (pandas: comment="#", R: comment.char="#"); the column
  // dictionary stays plain CSV, so that any reader opens it with its defaults.
  if (name == "animation_columns.csv") return text;
  if (name.ends_with(".csv")) return absl::StrCat(Indented(HeaderText(p), "# "), text);
  if (name.ends_with(".svg")) {
    const size_t open = text.find("<svg");
    const size_t end = open == std::string::npos ? open : text.find('>', open);
    if (end == std::string::npos) return text;
    return absl::StrCat(text.substr(0, end + 1), "\n<metadata id=\"gaga-provenance\">", XmlEscaped(json),
                        "</metadata>", text.substr(end + 1));
  }
  if (name.ends_with(".json")) {
    const size_t open = text.find('{');
    if (open == std::string::npos) return text;
    const size_t next = text.find_first_not_of(" \n\r\t", open + 1);
    const bool empty = next != std::string::npos && text[next] == '}';
    return absl::StrCat(text.substr(0, open + 1), "\"provenance\":", json, empty ? "" : ",", text.substr(open + 1));
  }
  if (name.ends_with(".glb")) return GlbWithProvenance(text, json);
  return text;  // BVH and others: provenance.json is their sidecar
}

}  // namespace

std::string ShortestNumber(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

std::string CanonicalJson(const google::protobuf::Message& message) {
  const absl::StatusOr<std::string> json = ProtoToJson(message);
  google::protobuf::Value value;
  if (!json.ok() || !google::protobuf::util::JsonStringToMessage(*json, &value).ok()) return "{}";
  std::string out;
  AppendCanonical(value, &out);
  return out;
}

std::string ModelContentSha256(const Model& model) { return Sha256Hex(CanonicalJson(ModelToProto(model))); }

v1::JobSpec ResolvedSpec(const ResolvedJob& job) {
  v1::JobSpec s;
  s.set_model(job.source_spec.model());
  v1::ExploreParams* e = s.mutable_explore();
  e->set_angular_resolution_deg(job.sampling.angular_resolution_deg);
  e->set_translational_resolution_cm(job.sampling.translational_resolution_cm);
  e->set_sampling_rule(job.sampling.rule == SamplingRule::kDissertation ? "dissertation" : "spec");
  const Limb* walking = job.is_quad ? &job.source_model.hind : LimbOf(job.source_model, job.limb);
  WriteOrganize(job.biped.organize, job.sampling, walking, s.mutable_organize());
  WriteFindPath(job.biped.find_path, s.mutable_ga());
  v1::AnimateParams* a = s.mutable_animate();
  a->set_frames_per_cycle(job.biped.animate.frames_per_cycle);
  a->set_step_height_hip_heights(job.biped.animate.step_height_hip_heights);
  a->set_cycle_seconds(job.cycle_seconds);
  if (job.is_quad) {
    const QuadSpec& q = job.quad;
    v1::QuadParams* qp = s.mutable_quad();
    qp->set_ipsilateral_phase(q.ipsilateral_phase);
    qp->set_trunk_tolerance_deg(q.trunk_tolerance_deg.value_or(q.sampling.angular_resolution_deg));
    if (q.trunk_box_cm) qp->set_trunk_box_cm(*q.trunk_box_cm);
    qp->set_trunk_mediolateral_samples(q.trunk_sampling.mediolateral_samples);
    qp->set_trunk_dorsoventral_samples(q.trunk_sampling.dorsoventral_samples);
    WriteOrganize(q.hind_organize, q.sampling, &job.source_model.hind, qp->mutable_hind());
    // The fore step length stays unset unless given: its default is the hind stride (QuadSpec).
    WriteOrganize(q.fore_organize, q.sampling, nullptr, qp->mutable_fore());
    if (q.fore_target_height_cm) qp->set_fore_target_height_cm(*q.fore_target_height_cm);
    qp->set_pose_grid(q.pose_grid);
  } else {
    s.set_limb(std::string(LimbKindName(job.limb)));
  }
  s.set_explore_only(job.explore_only);
  WriteModelOptions(job, &s);
  if (job.refine) {
    v1::RefineParams* r = s.mutable_refine();
    r->set_resolution_deg(job.refine->resolution_deg);
    r->set_translational_resolution_cm(job.refine->translational_resolution_cm);
    for (const std::string& f : job.refine->fdofs) r->add_fdofs(f);
  }
  return s;
}

const v1::BuildInfo& ThisBuild() {
  static const v1::BuildInfo* const build = [] {
    auto* b = new v1::BuildInfo;
    b->set_project_version(GAGA_PROJECT_VERSION);
    b->set_git_commit(GAGA_GIT_COMMIT);
    b->set_git_dirty(GAGA_GIT_DIRTY != 0);
    b->set_compiler(GAGA_COMPILER);
    b->set_build_type(GAGA_BUILD_TYPE);
    b->set_fp_flags(FloatingPointFlags(GAGA_CXX_FLAGS));
    return b;
  }();
  return *build;
}

std::string Rfc3339(absl::Time t) { return absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", t, absl::UTCTimeZone()); }

v1::Provenance BuildProvenance(const ResolvedJob& job, const v1::JobResult& result, const RunFacts& facts) {
  v1::Provenance p;
  const v1::JobSpec resolved = ResolvedSpec(job);
  p.set_resolved_spec_json(CanonicalJson(resolved));
  p.set_resolved_spec_sha256(Sha256Hex(p.resolved_spec_json()));
  v1::ModelProvenance* m = p.mutable_model();
  m->set_name(job.model.name);
  m->set_display_name(job.model.display_name);
  m->set_reference(job.source_spec.model());
  m->set_source(ModelSourceKind(job.source_spec, job.source_model));
  m->set_sha256(ModelContentSha256(job.source_model));
  m->set_effective_sha256(ModelContentSha256(job.model));
  for (std::string& line : OperationLines(resolved)) m->add_operations(std::move(line));
  m->set_citation(job.source_model.source);
  p.set_engine_version(kEngineVersion);
  *p.mutable_build() = ThisBuild();
  p.add_seeds(job.is_quad ? job.quad.find_path.ga.seed : job.biped.find_path.ga.seed);
  p.set_threads(static_cast<uint32_t>(facts.threads));
  p.set_executor(facts.executor);
  if (facts.executor == "slurm") p.set_executor_job_id(SlurmJobId());
  p.set_host(HostName());
  p.set_started_at(Rfc3339(facts.started));
  p.set_ended_at(Rfc3339(facts.ended));
  AddStages(job, result, &p);
  return p;
}

v1::Provenance ReproducibleProvenance(const v1::Provenance& provenance) {
  v1::Provenance p = provenance;
  p.clear_threads();
  p.clear_executor();
  p.clear_executor_job_id();
  p.clear_host();
  p.clear_started_at();
  p.clear_ended_at();
  for (v1::StageProvenance& s : *p.mutable_stages()) s.clear_reused();
  p.clear_reproduction();
  return p;
}

void AnnotateExports(const v1::Provenance& provenance, std::vector<std::pair<std::string, std::string>>* exports,
                     v1::JobResult* result) {
  const v1::Provenance p = ReproducibleProvenance(provenance);
  const std::string json = CanonicalJson(p);
  for (auto& [name, text] : *exports) text = AnnotateOne(name, text, p, json);
  exports->emplace_back(kProvenanceExport, json + "\n");
  result->add_exports(kProvenanceExport);
}

void AttachProvenance(const ResolvedJob& job, const RunFacts& facts, JobOutput* out) {
  *out->result.mutable_provenance() = BuildProvenance(job, out->result, facts);
  AnnotateExports(out->result.provenance(), &out->exports, &out->result);
}

}  // namespace gaga
