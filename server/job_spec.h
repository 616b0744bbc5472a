// Job specs: JSON parsing, field validation with violations, and resolution
// into core parameters. Shared by `gaga-server run`, gRPC and REST.
//
// Thread safety: pure functions.
#ifndef GAGA_SERVER_JOB_SPEC_H_
#define GAGA_SERVER_JOB_SPEC_H_

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/explore.h"
#include "core/model.h"
#include "core/pipeline.h"
#include "core/refine.h"
#include "gaga/v1/job.pb.h"

namespace gaga {

// An INVALID_ARGUMENT status whose message lists the violations and whose
// payload (kFieldViolationsUrl) holds them as a serialized gaga.v1.BadRequest.
inline constexpr char kFieldViolationsUrl[] = "type.googleapis.com/gaga.v1.BadRequest";
absl::Status InvalidArgumentWithViolations(const std::vector<v1::FieldViolation>& violations);
// The violations carried by a status (empty if none).
std::vector<v1::FieldViolation> ViolationsFromStatus(const absl::Status& status);

// Parses the JSON mapping of gaga.v1.JobSpec. Malformed JSON, unknown fields
// and wrong types are INVALID_ARGUMENT with a violation naming the field.
absl::StatusOr<v1::JobSpec> ParseJobSpecJson(std::string_view json);

// A spec with every default filled in and every range checked.
struct ResolvedJob {
  Model model;
  LimbKind limb = LimbKind::kHind;
  SamplingParams sampling;
  BipedSpec biped;             // organize, find path and animate (sampling duplicated above)
  bool explore_only = false;
  double cycle_seconds = 1.0;  // BVH playback
  // A quadrupedal job (spec.quad present): both pairs and the trunk; `biped`
  // then holds nothing the job uses, `quad` everything.
  bool is_quad = false;
  QuadSpec quad;
  // JobSpec.refine (server/job_options.h); the §12 model operations are
  // already applied to `model`.
  std::optional<RefineSpec> refine;
  // What it was resolved from, for its provenance (server/provenance.h): the
  // spec as given and the model as loaded, before the §12 operations.
  v1::JobSpec source_spec;
  Model source_model;
};

class ModelRegistry;

// Checks every field of `spec` and loads its model through
// `models->Resolve` (built-in name, then uploaded name or hash; the built-ins
// only when `models` is nullptr), or from a file path when allow_model_paths.
// Applies the §12 model operations (scale, ankle_height, remove_fdofs) to the
// loaded model and checks refine (server/job_options.h): this is the one
// function that turns a spec into a resolved job, for every execution path.
// Reports all violations at once; an unknown model alone is NOT_FOUND.
absl::StatusOr<ResolvedJob> ResolveJobSpec(const v1::JobSpec& spec, bool allow_model_paths,
                                           const ModelRegistry* models = nullptr);

}  // namespace gaga

#endif  // GAGA_SERVER_JOB_SPEC_H_
