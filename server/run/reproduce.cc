#include "server/run/reproduce.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/stage_keys.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"
#include "google/protobuf/text_format.h"
#include "google/protobuf/util/message_differencer.h"
#include "server/run/provenance.h"
#include "storage/stage_cache.h"

namespace gaga {
namespace {

using google::protobuf::Message;
using google::protobuf::util::MessageDifferencer;
using Path = std::vector<MessageDifferencer::SpecificField>;

std::string DeterministicBytes(const Message& m) {
  std::string out;
  {
    google::protobuf::io::StringOutputStream stream(&out);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    m.SerializeToCodedStream(&coded);
  }
  return out;
}

std::string MapKey(const Message* entry) {
  if (!entry) return "?";
  std::string key;
  google::protobuf::TextFormat::PrintFieldValueToString(*entry, entry->GetDescriptor()->field(0), -1, &key);
  return key;
}

std::string PathText(const Path& path) {
  std::string out;
  for (const auto& f : path) {
    if (!out.empty()) out += ".";
    if (!f.field) {
      absl::StrAppend(&out, "(unknown field ", f.unknown_field_number, ")");
      continue;
    }
    out += f.field->name();
    if (f.field->is_map()) {
      absl::StrAppend(&out, "[", MapKey(f.map_entry1 ? f.map_entry1 : f.map_entry2), "]");
    } else if (f.field->is_repeated()) {
      absl::StrAppend(&out, "[", f.index >= 0 ? f.index : f.new_index, "]");
    }
  }
  return out;
}

// The value of the last field of `path` in `parent` (the differencer reports
// the message holding it), as text.
std::string ValueAt(const Message& parent, const Path& path, bool second) {
  if (path.empty() || !path.back().field) return "(unknown field)";
  const auto& f = path.back();
  const auto* r = parent.GetReflection();
  if (parent.GetDescriptor() != f.field->containing_type()) return "(?)";
  std::string out;
  if (f.field->is_map()) {
    const Message* entry = second ? f.map_entry2 : f.map_entry1;
    return entry ? entry->ShortDebugString() : "(absent)";
  }
  if (f.field->is_repeated()) {
    const int index = second ? f.new_index : f.index;
    if (index < 0 || index >= r->FieldSize(parent, f.field)) return "(absent)";
    google::protobuf::TextFormat::PrintFieldValueToString(parent, f.field, index, &out);
    return out;
  }
  if (f.field->has_presence() && !r->HasField(parent, f.field)) return "(absent)";
  google::protobuf::TextFormat::PrintFieldValueToString(parent, f.field, -1, &out);
  return out;
}

// Keeps the first reported difference.
class FirstDifference : public MessageDifferencer::Reporter {
 public:
  void ReportAdded(const Message& a, const Message& b, const Path& fields) override { Keep(a, b, fields); }
  void ReportDeleted(const Message& a, const Message& b, const Path& fields) override { Keep(a, b, fields); }
  void ReportModified(const Message& a, const Message& b, const Path& fields) override { Keep(a, b, fields); }
  bool found = false;
  std::string path, original, reproduced;

 private:
  void Keep(const Message& a, const Message& b, const Path& p) {
    if (found) return;
    found = true;
    path = PathText(p);
    original = ValueAt(a, p, false);
    reproduced = ValueAt(b, p, true);
  }
};

void ClearSystem(v1::ExploreResult* e, v1::OrganizeResult* o, v1::GaitResult* g) {
  e->clear_seconds();
  e->clear_threads();
  o->clear_seconds();
  g->clear_find_path_seconds();
  g->clear_optimum_seconds();
  g->clear_animate_seconds();
}

void AddDifference(const std::string& field, const std::string& a, const std::string& b,
                   std::vector<std::string>* out) {
  if (a != b) out->push_back(absl::StrCat(field, ": ", a.empty() ? "(none)" : a, " -> ", b.empty() ? "(none)" : b));
}

std::vector<std::string> ProvenanceDifferences(const v1::Provenance& a, const v1::Provenance& b) {
  std::vector<std::string> out;
  AddDifference("engine_version", a.engine_version(), b.engine_version(), &out);
  AddDifference("resolved_spec_sha256", a.resolved_spec_sha256(), b.resolved_spec_sha256(), &out);
  AddDifference("model.sha256", a.model().sha256(), b.model().sha256(), &out);
  AddDifference("model.effective_sha256", a.model().effective_sha256(), b.model().effective_sha256(), &out);
  AddDifference("build.project_version", a.build().project_version(), b.build().project_version(), &out);
  AddDifference("build.git_commit", a.build().git_commit(), b.build().git_commit(), &out);
  AddDifference("build.git_dirty", a.build().git_dirty() ? "true" : "false", b.build().git_dirty() ? "true" : "false",
                &out);
  AddDifference("build.compiler", a.build().compiler(), b.build().compiler(), &out);
  AddDifference("build.fp_flags", a.build().fp_flags(), b.build().fp_flags(), &out);
  AddDifference("seeds", absl::StrJoin(a.seeds(), ","), absl::StrJoin(b.seeds(), ","), &out);
  return out;
}

}  // namespace

absl::StatusOr<ReproductionPlan> PlanReproduction(const v1::JobResult& original, bool force, bool allow_model_paths,
                                                  const ModelRegistry* models) {
  if (original.kind() == "study") {
    return absl::FailedPreconditionError(
        "reproduce: a study has no single spec to reproduce; reproduce its child jobs (each has its provenance)");
  }
  const v1::Provenance& p = original.provenance();
  if (p.resolved_spec_json().empty()) {
    return absl::FailedPreconditionError(
        "reproduce: the result has no provenance (it was made by a version without provenance.resolved_spec_json)");
  }
  if (Sha256Hex(p.resolved_spec_json()) != p.resolved_spec_sha256()) {
    return absl::FailedPreconditionError(absl::StrCat("reproduce: provenance.resolved_spec_json does not match its "
                                                      "recorded SHA-256 ", p.resolved_spec_sha256(), " (edited?)"));
  }
  ReproductionPlan plan;
  if (p.engine_version() != kEngineVersion) {
    if (!force) {
      return absl::FailedPreconditionError(absl::StrCat(
          "reproduce: the result was made by engine version '", p.engine_version(), "' and this build runs '",
          kEngineVersion, "'; stage outputs may differ. Pass force to reproduce it anyway"));
    }
    plan.forced.push_back(absl::StrCat("engine_version: ", p.engine_version(), " -> ", kEngineVersion));
  }
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(p.resolved_spec_json());
  if (!spec.ok()) return spec.status();
  absl::StatusOr<ResolvedJob> job = ResolveJobSpec(*spec, allow_model_paths, models);
  if (!job.ok()) return job.status();
  const std::string now = ModelContentSha256(job->source_model);
  if (now != p.model().sha256()) {
    if (!force) {
      return absl::FailedPreconditionError(absl::StrCat(
          "reproduce: model '", spec->model(), "' has changed: the result was made from content with SHA-256 ",
          p.model().sha256(), ", and it now resolves to SHA-256 ", now, ". Pass force to reproduce it anyway"));
    }
    plan.forced.push_back(absl::StrCat("model.sha256: ", p.model().sha256(), " -> ", now));
  }
  plan.spec = *std::move(spec);
  plan.job = *std::move(job);
  return plan;
}

const std::vector<std::string>& RunVaryingFieldPaths() {
  static const std::vector<std::string> paths = {
      "explore.seconds", "explore.threads", "organize.seconds", "gait.find_path_seconds", "gait.animate_seconds",
      "gait.optimum_seconds", "quad.fore_gait.optimum_seconds",
      "stages[].seconds", "stages[].cached", "quad.fore_explore.seconds", "quad.fore_explore.threads",
      "quad.fore_organize.seconds", "quad.fore_gait.find_path_seconds", "quad.fore_gait.animate_seconds",
      "quad.trunk.seconds", "quad.memoised_lists", "quad.reused_lists", "refine.seconds", "refine.steps[].seconds",
      "study.rows[].child_ids", "provenance (its differences: provenance_differences)"};
  return paths;
}

void ClearRunVaryingFields(v1::JobResult* r) {
  ClearSystem(r->mutable_explore(), r->mutable_organize(), r->mutable_gait());
  for (v1::StageTiming& s : *r->mutable_stages()) {
    s.clear_seconds();
    s.clear_cached();
  }
  if (r->has_quad()) {
    v1::QuadResult* q = r->mutable_quad();
    ClearSystem(q->mutable_fore_explore(), q->mutable_fore_organize(), q->mutable_fore_gait());
    q->mutable_trunk()->clear_seconds();
    q->clear_memoised_lists();
    q->clear_reused_lists();
  }
  if (r->has_refine()) {
    r->mutable_refine()->clear_seconds();
    for (v1::RefineStep& s : *r->mutable_refine()->mutable_steps()) s.clear_seconds();
  }
  if (r->has_study()) {
    for (v1::StudyRow& row : *r->mutable_study()->mutable_rows()) row.clear_child_ids();
  }
  r->clear_provenance();
}

v1::Reproduction CompareReproduction(const v1::JobResult& original, const v1::JobResult& reproduced) {
  v1::Reproduction out;
  for (const std::string& p : RunVaryingFieldPaths()) out.add_cleared(p);
  for (std::string& d : ProvenanceDifferences(original.provenance(), reproduced.provenance())) {
    out.add_provenance_differences(std::move(d));
  }
  v1::JobResult a = original, b = reproduced;
  ClearRunVaryingFields(&a);
  ClearRunVaryingFields(&b);
  FirstDifference first;
  MessageDifferencer differencer;
  differencer.ReportDifferencesTo(&first);
  const bool same_fields = differencer.Compare(a, b);
  if (!same_fields && first.found) {
    out.set_first_difference(first.path);
    out.set_original_value(first.original);
    out.set_new_value(first.reproduced);
  } else if (DeterministicBytes(a) != DeterministicBytes(b)) {
    // Equal as values but not as bits: a -0 against a +0, or a NaN payload.
    out.set_first_difference("(a double equal in value but not in bits: -0 against +0, or NaN)");
  } else {
    out.set_identical(true);
  }
  return out;
}

std::string ReproductionText(const v1::Reproduction& r) {
  const std::string of = r.original_job_id().empty() ? "the original" : absl::StrCat("job ", r.original_job_id());
  std::string s;
  if (!r.error().empty()) {
    s = absl::StrCat("reproduction: not compared: ", r.error(), "\n");
  } else if (r.identical()) {
    s = absl::StrCat("reproduction: bit-identical to ", of, " (", r.cleared_size(), " run-varying fields cleared)\n");
  } else {
    s = absl::StrCat("reproduction: differs from ", of, " first at ", r.first_difference(), ": ", r.original_value(),
                     " -> ", r.new_value(), "\n");
  }
  for (const std::string& d : r.provenance_differences()) absl::StrAppend(&s, "  made differently: ", d, "\n");
  return s;
}

}  // namespace gaga
