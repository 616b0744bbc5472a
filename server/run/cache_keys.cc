#include "server/run/cache_keys.h"

#include "absl/strings/str_cat.h"
#include "core/pipeline.h"
#include "storage/stage_cache.h"

namespace gaga {

std::string ExploreKey(const Limb& limb, const SamplingParams& sampling) {
  return Sha256Hex(CanonicalExploreInputs(limb, sampling));
}

std::string OrganizeKey(const OrganizeParams& params, const std::string& explore_key) {
  return Sha256Hex(CanonicalOrganizeInputs(params, explore_key));
}

std::string TrunkKey(const Trunk& trunk, double hind_height_cm, double fore_height_cm,
                     const TrunkSamplingParams& sampling) {
  return Sha256Hex(CanonicalTrunkInputs(trunk, hind_height_cm, fore_height_cm, sampling));
}

std::string TrunkConstraintKey(const TrunkMatch& match, const std::string& hind_organize_key,
                               const std::string& fore_organize_key, const std::string& trunk_key) {
  return Sha256Hex(CanonicalTrunkConstraintInputs(match, hind_organize_key, fore_organize_key, trunk_key));
}

std::string QuadListKey(const std::string& trunk_constraint_key, const QuadSpec& spec, double hind_target_height_cm,
                        double fore_target_height_cm) {
  return Sha256Hex(CanonicalQuadListInputs(trunk_constraint_key, spec, hind_target_height_cm, fore_target_height_cm));
}

std::string QuadOptimumKey(const std::string& quad_list_key, int64_t max_hind_pairs) {
  return Sha256Hex(absl::StrCat("quad_optimum/1|", quad_list_key, "|", max_hind_pairs));
}

absl::StatusOr<JobStageKeys> StageKeysForJob(const ResolvedJob& job) {
  const Limb* limb = &job.model.hind;
  if (!job.is_quad) {
    absl::StatusOr<const Limb*> l = job.model.GetLimb(job.limb);
    if (!l.ok()) return l.status();
    limb = *l;
  }
  const SamplingParams& sampling = job.is_quad ? job.quad.sampling : job.sampling;
  JobStageKeys keys;
  keys.explore = ExploreKey(*limb, sampling);
  if (job.explore_only) return keys;
  absl::StatusOr<OrganizeParams> organize =
      ResolveOrganizeParams(*limb, sampling, job.is_quad ? job.quad.hind_organize : job.biped.organize);
  if (!organize.ok()) return organize.status();
  keys.organize = OrganizeKey(*organize, keys.explore);
  return keys;
}

}  // namespace gaga
