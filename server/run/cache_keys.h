// Every stage cache key, derived in one place: a key is the SHA-256 (hex) of
// the stage's canonical inputs (core/stage_keys.h). The job runner keys its
// stages with these functions, the spool places and expects blobs under
// them (StageKeysForJob), and provenance reports them, so the three agree by
// construction. Pure functions; thread-safe.
#ifndef GAGA_SERVER_RUN_CACHE_KEYS_H_
#define GAGA_SERVER_RUN_CACHE_KEYS_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "core/stage_keys.h"
#include "server/spec/job_spec.h"

namespace gaga {

// Explore Space of `limb` with `sampling`.
std::string ExploreKey(const Limb& limb, const SamplingParams& sampling);
// Organize Space with the resolved `params`, of the space keyed `explore_key`.
std::string OrganizeKey(const OrganizeParams& params, const std::string& explore_key);
// Explore Trunk Space joining the hind and fore neutral root heights (cm).
std::string TrunkKey(const Trunk& trunk, double hind_height_cm, double fore_height_cm,
                     const TrunkSamplingParams& sampling);
// The trunk constraint of the organized pair and trunk space so keyed.
std::string TrunkConstraintKey(const TrunkMatch& match, const std::string& hind_organize_key,
                               const std::string& fore_organize_key, const std::string& trunk_key);
// Find Quad Path's fore lists (QuadListCache, core/quad.h).
std::string QuadListKey(const std::string& trunk_constraint_key, const QuadSpec& spec, double hind_target_height_cm,
                        double fore_target_height_cm);
// The quadrupedal optimum a GA run reports (QuadOptimumReport): it depends on
// the same inputs as the fore lists and on the hind-pair limit, never on the
// GA's parameters or seed, so a study's repeats and GA sweeps share one.
std::string QuadOptimumKey(const std::string& quad_list_key, int64_t max_hind_pairs);

// The keys a job looks up first, known before it runs: Explore Space and
// Organize Space of its (hind) limb (organize empty for explore_only jobs),
// as RunJob derives them (a quadruped's are the hind pair's:
// JobResult.explore and .organize). Errors: the limb's or the organize
// parameters' resolution.
struct JobStageKeys {
  std::string explore;
  std::string organize;
};
absl::StatusOr<JobStageKeys> StageKeysForJob(const ResolvedJob& job);

}  // namespace gaga

#endif  // GAGA_SERVER_RUN_CACHE_KEYS_H_
