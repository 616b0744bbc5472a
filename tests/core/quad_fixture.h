// A small synthetic quadruped for the trunk and quadrupedal tests: the
// dog-like hindlimb of tests/core/dog_limb.h and a forelimb written out inline
// (bones along local z, standing from SolveStandingOrientation, small base
// rotations so that the joints turn about several axes) and a short trunk,
// explored and organized at a coarse resolution by the real pipeline stages.
#ifndef GAGA_TESTS_CORE_QUAD_FIXTURE_H_
#define GAGA_TESTS_CORE_QUAD_FIXTURE_H_

#include <gtest/gtest.h>

#include "core/kinematics.h"
#include "core/pipeline.h"
#include "tests/core/dog_limb.h"

namespace gaga::testing_quad {

// The dog-like hindlimb of tests/core/dog_limb.h with base rotations at the
// knee, ankle and pes.
inline Limb SyntheticHindlimb() {
  return DogLikeHindlimb([](Limb& limb) {
    limb.joints[1].base.r_deg = {0, 4, 3};
    limb.joints[2].base.r_deg = {0, -4, 0};
    limb.joints[3].base.r_deg = {2, 0, -5};
  });
}

inline Limb SyntheticForelimb() {
  Limb limb;
  limb.root = "withers";
  Joint shoulder{"shoulder", {{0, 0, 0}, {-9, 2, -5}}, {}};
  shoulder.fdofs.push_back({"shoulder_flex", {{-26, 0, 0}, {}}, {}, {{20, 0, 0}, {}}});
  shoulder.fdofs.push_back({"shoulder_abd", {{0, -8, 0}, {}}, {}, {{0, 8, 0}, {}}});
  Joint elbow{"elbow", {{0, 3, -3}, {0, 0, 45}}, {}};
  elbow.fdofs.push_back({"elbow_flex", {{-30, 0, 0}, {}}, {}, {{20, 0, 0}, {}}});
  Joint wrist{"wrist", {{0, -3, 2}, {0, 0, 39}}, {}};
  wrist.fdofs.push_back({"wrist_flex", {{-25, 0, 0}, {}}, {}, {{25, 0, 0}, {}}});
  Joint manus{"manus", {{0, 0, 4}, {0, 0, 15}}, {}};
  manus.fdofs.push_back({"manus_flex", {{-20, 0, 0}, {}}, {}, {{20, 0, 0}, {}}});
  limb.joints = {shoulder, elbow, wrist, manus};
  limb.default_step_length_hip_heights = 0.48;
  limb.world_from_root_r_deg = *SolveStandingOrientation(limb, {-1, 0, 0});
  return limb;
}

inline Trunk SyntheticTrunk() {
  Trunk t;
  t.vertebra_count = 4;
  t.length_cm = 70;
  t.mediolateral_deg = 3;
  t.dorsoventral_deg = 4;
  t.basis = "test fixture";
  return t;
}

inline Model SyntheticQuadruped() {
  Model m;
  m.name = "synthetic_quadruped";
  m.display_name = "Synthetic quadruped";
  m.hind = SyntheticHindlimb();
  m.fore = SyntheticForelimb();
  m.trunk = SyntheticTrunk();
  return m;
}

// Both pairs explored and organized as a quadrupedal job does it: the fore
// step length from ResolveForeOrganizeSpec (the same stride as the hind pair).
struct OrganizedQuadruped {
  Model model;
  QuadSpec spec;
  LimbSpace hind, fore;
  ConstrainedSpace hind_cs, fore_cs;
  bool ok = false;
};

inline OrganizedQuadruped Organize(double angular_resolution_deg) {
  OrganizedQuadruped q;
  q.model = SyntheticQuadruped();
  q.spec.sampling = {angular_resolution_deg, 5.0};
  absl::Status s = RunExploreStage(q.model.hind, q.spec.sampling, 0, {}, &q.hind);
  EXPECT_TRUE(s.ok()) << s;
  if (!s.ok()) return q;
  s = RunExploreStage(*q.model.fore, q.spec.sampling, 0, {}, &q.fore);
  EXPECT_TRUE(s.ok()) << s;
  if (!s.ok()) return q;
  s = RunOrganizeStage(q.model.hind, q.hind, q.spec.hind_organize, 0, {}, &q.hind_cs);
  EXPECT_TRUE(s.ok()) << s;
  if (!s.ok()) return q;
  absl::StatusOr<OrganizeParams> hp = ResolveOrganizeParams(q.model.hind, q.spec.sampling, q.spec.hind_organize);
  EXPECT_TRUE(hp.ok()) << hp.status();
  if (!hp.ok()) return q;
  s = RunOrganizeStage(*q.model.fore, q.fore, ResolveForeOrganizeSpec(q.spec, *hp), 0, {}, &q.fore_cs);
  EXPECT_TRUE(s.ok()) << s;
  q.ok = s.ok();
  return q;
}

}  // namespace gaga::testing_quad

#endif  // GAGA_TESTS_CORE_QUAD_FIXTURE_H_
