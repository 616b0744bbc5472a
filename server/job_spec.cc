#include "server/job_spec.h"

#include <cmath>
#include <regex>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/protobuf/util/json_util.h"
#include "server/model_io.h"

namespace gaga {

absl::Status InvalidArgumentWithViolations(const std::vector<v1::FieldViolation>& violations) {
  std::vector<std::string> parts;
  v1::BadRequest details;
  for (const v1::FieldViolation& v : violations) {
    parts.push_back(absl::StrCat(v.field(), ": ", v.description()));
    *details.add_field_violations() = v;
  }
  absl::Status status = absl::InvalidArgumentError(absl::StrJoin(parts, "; "));
  status.SetPayload(kFieldViolationsUrl, absl::Cord(details.SerializeAsString()));
  return status;
}

std::vector<v1::FieldViolation> ViolationsFromStatus(const absl::Status& status) {
  std::vector<v1::FieldViolation> out;
  const auto payload = status.GetPayload(kFieldViolationsUrl);
  v1::BadRequest details;
  if (payload && details.ParseFromString(std::string(*payload))) {
    out.assign(details.field_violations().begin(), details.field_violations().end());
  }
  return out;
}

namespace {

v1::FieldViolation Violation(std::string field, std::string description) {
  v1::FieldViolation v;
  v.set_field(std::move(field));
  v.set_description(std::move(description));
  return v;
}

void CheckRange(bool has, double value, double lo_exclusive, double hi_inclusive, const char* field,
                std::vector<v1::FieldViolation>* out) {
  if (!has) return;
  if (!std::isfinite(value) || !(value > lo_exclusive) || value > hi_inclusive) {
    out->push_back(Violation(field, absl::StrCat("must be in (", lo_exclusive, ", ", hi_inclusive, "], got ", value)));
  }
}

}  // namespace

absl::StatusOr<v1::JobSpec> ParseJobSpecJson(std::string_view json) {
  v1::JobSpec spec;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(std::string(json), &spec, options);
  if (status.ok()) return spec;
  const std::string msg(status.message());
  std::string field = "(body)";
  // protobuf 3.21 reports "(parent.path) name: Cannot find field." for unknown
  // fields and "(path): invalid value ..." for wrong types.
  static const std::regex kUnknown("^(?:\\(([A-Za-z_0-9.]+)\\) )?([A-Za-z_0-9]+): Cannot find field");
  static const std::regex kPath("^\\(([A-Za-z_0-9.]+)\\): (.*)");
  std::smatch m;
  std::string description = absl::StrCat("invalid job spec JSON: ", msg);
  if (std::regex_search(msg, m, kUnknown)) {
    field = m[1].matched ? absl::StrCat(std::string(m[1]), ".", std::string(m[2])) : std::string(m[2]);
    description = "unknown field";
  } else if (std::regex_search(msg, m, kPath)) {
    field = m[1];
    description = m[2];
  }
  return InvalidArgumentWithViolations({Violation(field, description)});
}

absl::StatusOr<ResolvedJob> ResolveJobSpec(const v1::JobSpec& spec, bool allow_model_paths) {
  std::vector<v1::FieldViolation> violations;
  ResolvedJob job;
  if (spec.limb().empty() || spec.limb() == "hind") {
    job.limb = LimbKind::kHind;
  } else if (spec.limb() == "fore") {
    job.limb = LimbKind::kFore;
  } else {
    violations.push_back(Violation("limb", absl::StrCat("must be \"hind\" or \"fore\", got \"", spec.limb(), "\"")));
  }
  const v1::ExploreParams& e = spec.explore();
  CheckRange(e.has_angular_resolution_deg(), e.angular_resolution_deg(), 0, 90, "explore.angular_resolution_deg",
             &violations);
  CheckRange(e.has_translational_resolution_cm(), e.translational_resolution_cm(), 0, 1000,
             "explore.translational_resolution_cm", &violations);
  if (e.has_angular_resolution_deg()) job.sampling.angular_resolution_deg = e.angular_resolution_deg();
  if (e.has_translational_resolution_cm()) job.sampling.translational_resolution_cm = e.translational_resolution_cm();
  if (e.has_sampling_rule()) {
    if (e.sampling_rule() == "spec") {
      job.sampling.rule = SamplingRule::kSpec;
    } else if (e.sampling_rule() == "dissertation") {
      job.sampling.rule = SamplingRule::kDissertation;
    } else {
      violations.push_back(Violation("explore.sampling_rule",
                                     absl::StrCat("must be \"spec\" or \"dissertation\", got \"", e.sampling_rule(), "\"")));
    }
  }

  if (spec.model().empty()) {
    violations.push_back(Violation("model", "required: a built-in model name"));
  } else {
    const bool looks_like_path = spec.model().find('/') != std::string::npos ||
                                 spec.model().find('.') != std::string::npos;
    if (looks_like_path && !allow_model_paths) {
      violations.push_back(Violation("model", "model file paths are not accepted here; upload the model instead"));
    } else {
      absl::StatusOr<Model> model = LoadModel(spec.model());
      if (!model.ok()) {
        if (model.status().code() == absl::StatusCode::kNotFound && violations.empty()) return model.status();
        violations.push_back(Violation("model", std::string(model.status().message())));
      } else {
        job.model = *std::move(model);
        if (job.limb == LimbKind::kFore && !job.model.IsQuadruped()) {
          violations.push_back(Violation("limb", absl::StrCat("model '", job.model.name, "' is a biped: it has no fore limb")));
        }
      }
    }
  }
  if (!violations.empty()) return InvalidArgumentWithViolations(violations);
  return job;
}

}  // namespace gaga
