// Test fixture: a limb walked through the four bipedal pipeline stages as a
// job runs them: Explore at 5 deg / 5 cm, Organize with the default spec
// (beta 0.6, tolerance = resolution, 0.48 h, 50 boxes), Find Path with a GA of
// 200 x 200 (seed 7), and Animate with the caller's spec. A failing stage is an
// EXPECT failure of the calling test and leaves `ok` false (and the later
// stages unrun). Header-only; not thread-safe (tests call it once, from a
// function-local static).
#ifndef GAGA_TESTS_CORE_DOG_WALK_H_
#define GAGA_TESTS_CORE_DOG_WALK_H_

#include <memory>
#include <utility>

#include <gtest/gtest.h>

#include "core/pipeline.h"

namespace gaga {

struct Walk {
  Limb limb;
  LimbSpace space;
  ConstrainedSpace cs;
  PathResult path;
  AnimationResult anim;
  bool ok = false;
};

// The walk of `limb`; the caller owns it (tests keep it for the whole run).
inline std::unique_ptr<Walk> WalkLimb(Limb limb, const AnimateSpec& animate) {
  auto out = std::make_unique<Walk>();
  out->limb = std::move(limb);
  absl::Status st = RunExploreStage(out->limb, SamplingParams{5.0, 5.0}, 0, {}, &out->space);
  EXPECT_TRUE(st.ok()) << st;
  st = RunOrganizeStage(out->limb, out->space, OrganizeSpec{}, 0, {}, &out->cs);
  EXPECT_TRUE(st.ok()) << st;
  if (!st.ok()) return out;
  FindPathSpec find;
  find.ga.population = 200;
  find.ga.iterations = 200;
  find.ga.seed = 7;
  absl::StatusOr<PathResult> path = RunFindPathStage(out->space, out->cs, find, {});
  EXPECT_TRUE(path.ok()) << path.status();
  if (!path.ok()) return out;
  out->path = *path;
  absl::StatusOr<AnimationResult> anim = RunAnimateStage(out->limb, out->space, out->cs, out->path, animate);
  EXPECT_TRUE(anim.ok()) << anim.status();
  if (!anim.ok()) return out;
  out->anim = *std::move(anim);
  out->ok = true;
  return out;
}

}  // namespace gaga

#endif  // GAGA_TESTS_CORE_DOG_WALK_H_
