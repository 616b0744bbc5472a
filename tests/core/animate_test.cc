#include "core/animate.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/core/dog_limb.h"
#include "tests/core/dog_walk.h"

#include "tests/core/reference_math.h"

#include "core/kinematics.h"
#include "core/pipeline.h"

namespace gaga {
namespace {

// Single support: the stance root is F * M(v)^-1 and the foot M(v) of it again,
// so the foot returns to its print up to double rounding over a ~1e2 cm chain.
constexpr double kSlipTolCm = 1e-6;
// Forward kinematics recomputed here with 4x4 matrices vs the library's
// transforms: double rounding only.
constexpr double kFkTolCm = 1e-8;
constexpr double kFkTolRot = 1e-9;
// Mirror symmetry of the two limbs: identical arithmetic up to the x sign, but
// dual-support frames go through an iterative IK whose accept/reject steps can
// amplify rounding; 1e-3 of a normalised FDOF value is far below the sampling
// resolution (5 deg over a ~30 deg range is 0.3).
constexpr double kMirrorValueTol = 1e-3;
// ... and the joint positions of that, over a < 1 m limb: a few mm at most.
constexpr double kMirrorPosTolCm = 0.3;
// IK on a reachable target.
constexpr double kIkTolCm = 1e-4;
// Observables are max - min of stored doubles: exact up to rounding.
constexpr double kObservableTol = 1e-9;

// ---- Independent reference: 4x4 homogeneous matrices and the natural spline.
using namespace refmath;  // tests/core/reference_math.h
Mat4 FromTransform(const Transform& X) {
  Mat4 m = Eye();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m[i][j] = X.R(i, j);
    m[i][3] = X.p[i];
  }
  return m;
}
// World poses of every joint frame from the root's world pose.
std::vector<Mat4> RefJointPoses(const Limb& limb, const Mat4& X_WR, const double* v) {
  std::vector<Mat4> out;
  Mat4 X = X_WR;
  for (const Joint& j : limb.joints) {
    X = Mul(X, RefJoint(j, v));
    v += j.fdofs.size();
    out.push_back(X);
  }
  return out;
}
// The §3 mirror, written here: t.x, r.y and r.z change sign.
Pose6 Mirror(Pose6 p) {
  p.t_cm[0] = -p.t_cm[0];
  p.r_deg[1] = -p.r_deg[1];
  p.r_deg[2] = -p.r_deg[2];
  return p;
}
Limb RefMirror(Limb limb) {
  for (Joint& j : limb.joints) {
    j.base = Mirror(j.base);
    for (Fdof& f : j.fdofs) {
      f.min = Mirror(f.min);
      f.neutral = Mirror(f.neutral);
      f.max = Mirror(f.max);
    }
  }
  return limb;
}
// S M S with S = diag(-1, 1, 1, 1): the world mirror across x = 0.
Mat4 MirrorX(Mat4 m) {
  for (int i = 0; i < 4; ++i) {
    m[0][i] = -m[0][i];
    m[i][0] = -m[i][0];
  }
  return m;
}

// ---- Fixture: the dog-like hindlimb (tests/core/dog_limb.h).
Limb WalkingHindlimb() { return DogLikeHindlimb(); }

const Walk& TheWalk() {
  static const Walk* w = WalkLimb(WalkingHindlimb(), AnimateSpec{}).release();  // 100 frames, step height 0.1 h
  return *w;
}

Vec3 JointAt(const std::vector<double>& joints_cm, int nj, int f, int j) {
  const size_t o = (static_cast<size_t>(f) * nj + j) * 3;
  return {joints_cm[o], joints_cm[o + 1], joints_cm[o + 2]};
}

// Stance phases of §6 computed here from the stride time: closed intervals
// (a foot is still down at its lift-off instant), right [0, beta], left
// [0.5, 1) and [0, beta - 0.5]. The slack makes "beta - 0.5" mean the decimal
// the user gave (0.6 - 0.5 rounds to 0.09999999999999998 < 10 / 100).
constexpr double kEventSlack = 1e-9;
bool RightStance(double t, double beta) { return t <= beta + kEventSlack; }
bool LeftStance(double t, double beta) { return t >= 0.5 - kEventSlack || t <= beta - 0.5 + kEventSlack; }

TEST(AnimateWalk, TheFixtureWalks) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  EXPECT_EQ(a.frames, 100);
  EXPECT_EQ(a.fdofs, 5);
  EXPECT_EQ(a.joints, 4);
  EXPECT_GT(w.path.ga.best_fitness, 0);
  // The key samples are the GA's pair and their siblings (§10).
  EXPECT_EQ(a.rd_sample, w.cs.samples[w.path.pair.rd]);
  EXPECT_EQ(a.rlu_sample, w.cs.samples[w.path.pair.rlu]);
  EXPECT_EQ(a.rld_sample, w.cs.siblings[w.path.pair.rd]);
  EXPECT_EQ(a.ru_sample, w.cs.siblings[w.path.pair.rlu]);
  // Key times: RD 0, RLU beta - 0.5, RLD 0.5, RU beta, mid-swing (1 + beta) / 2.
  const double beta = a.timing.duty_factor;
  ASSERT_EQ(a.key_times.size(), 5u);
  EXPECT_NEAR(a.key_times[0], 0.0, 1e-12);
  EXPECT_NEAR(a.key_times[1], beta - 0.5, 1e-12);
  EXPECT_NEAR(a.key_times[2], 0.5, 1e-12);
  EXPECT_NEAR(a.key_times[3], beta, 1e-12);
  EXPECT_NEAR(a.key_times[4], (1 + beta) / 2, 1e-12);
  // The first four keys are the grid values of the key samples.
  const uint32_t keys[4] = {a.rd_sample, a.rlu_sample, a.rld_sample, a.ru_sample};
  for (int k = 0; k < 4; ++k) {
    for (int f = 0; f < a.fdofs; ++f) {
      EXPECT_EQ(a.key_values[k * a.fdofs + f], w.space.grid.Value(f, keys[k])) << "key " << k << " fdof " << f;
    }
  }
}

// Regression (found by this suite, fixed): core/animate.cc, AnimateBipedGait: in_left_stance(t) tests
// `t <= beta - 0.5` with beta - 0.5 evaluated in floating point. For
// beta = 0.6 and 100 frames, frame 10 (t = 0.1, the left lift-off LU) gets
// 0.1 <= 0.09999999999999998 == false and is animated as left swing, while
// the mirrored right lift-off frame 60 (t = 0.6 <= 0.6) is right stance (dual
// support, foot held by IK). The two limbs then disagree at LU vs RU: the left
// foot leaves its print one frame early, and the left limb is not the mirrored
// right limb half a cycle later at that frame (see the test after (b) below).
// Any frames_per_cycle with F (beta - 0.5) integral and inexact beta - 0.5 hits it.
TEST(AnimateWalk, StanceFlagsFollowTheEventsOfSection6) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  const double beta = a.timing.duty_factor;
  int single = 0, dual = 0;
  for (int f = 0; f < a.frames; ++f) {
    const double t = static_cast<double>(f) / a.frames;
    EXPECT_DOUBLE_EQ(a.time[f], t);
    EXPECT_EQ(a.right_stance[f] != 0, RightStance(t, beta)) << f;
    EXPECT_EQ(a.left_stance[f] != 0, LeftStance(t, beta)) << f;
    EXPECT_TRUE(RightStance(t, beta) || LeftStance(t, beta)) << "a walk always has a foot down, frame " << f;
    (RightStance(t, beta) && LeftStance(t, beta) ? dual : single)++;
  }
  // Dual support is the closed intervals [0, beta - 0.5] and [0.5, beta].
  const int per_phase = static_cast<int>(std::floor((beta - 0.5) * a.frames + kEventSlack)) + 1;
  EXPECT_EQ(dual, 2 * per_phase);
  EXPECT_GT(single, 0);
}

TEST(AnimateWalk, JointPositionsAreForwardKinematicsFromTheRootPose) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  const Limb left = RefMirror(w.limb);
  const Mat4 R_BR = Rot(w.limb.world_from_root_r_deg);
  const Mat4 R_BL = MirrorX(R_BR);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(a.R_B_right_root(i, j), R_BR[i][j], kFkTolRot);
  double worst = 0;
  for (int f = 0; f < a.frames; ++f) {
    const Mat4 body = FromTransform(a.root_pose[f]);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(a.root_position_cm[3 * f + k], a.root_pose[f].p[k]);
    const auto jr = RefJointPoses(w.limb, Mul(body, R_BR), &a.right_values[static_cast<size_t>(f) * a.fdofs]);
    const auto jl = RefJointPoses(left, Mul(body, R_BL), &a.left_values[static_cast<size_t>(f) * a.fdofs]);
    for (int j = 0; j < a.joints; ++j) {
      const Vec3 pr = JointAt(a.right_joints_cm, a.joints, f, j), pl = JointAt(a.left_joints_cm, a.joints, f, j);
      for (int k = 0; k < 3; ++k) {
        worst = std::max({worst, std::fabs(jr[j][k][3] - pr[k]), std::fabs(jl[j][k][3] - pl[k])});
      }
    }
    for (int k = 0; k < a.fdofs; ++k) {
      EXPECT_GE(a.right_values[static_cast<size_t>(f) * a.fdofs + k], -1.0);
      EXPECT_LE(a.right_values[static_cast<size_t>(f) * a.fdofs + k], 1.0);
    }
  }
  EXPECT_LT(worst, kFkTolCm);
}

// (a) Appendix F: during single support the stance foot stays on its print
// exactly (the root pose is derived from it). During dual support both feet
// cannot in general be held exactly: the two limbs' key configurations come
// from samples that share a box, not a position, so the body is blended
// between the two limbs' estimates and each stance foot is pulled back to its
// print by IK on that limb's FDOFs. The method resolves the constraint only to
// the box, so the tolerance there is the box diagonal sqrt(3) * box_cm.
TEST(AnimateWalk, TheStanceFootStaysOnItsPrint) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  const double beta = a.timing.duty_factor, S = a.timing.stride_cm;
  const double kDualTolCm = std::sqrt(3.0) * w.cs.grid.box_cm;
  const Mat4 R_BR = Rot(w.limb.world_from_root_r_deg);
  const Mat4 R_BL = MirrorX(R_BR);
  const Limb left = RefMirror(w.limb);
  // The prints: the right one is the neutral foot pose shifted for the step
  // width, on the ground; the left one its mirror half a stride ahead.
  const absl::StatusOr<NeutralPlacement> neutral = ComputeNeutralPlacement(w.limb);
  ASSERT_TRUE(neutral.ok());
  EXPECT_NEAR(a.right_print.p.x, neutral->X_WE0.p.x + w.cs.grid.shift_x_cm, kFkTolCm);
  EXPECT_NEAR(a.right_print.p.y, 0.0, kFkTolCm);
  EXPECT_NEAR(a.right_print.p.z, neutral->X_WE0.p.z, kFkTolCm);
  EXPECT_NEAR(a.left_print.p.x, -a.right_print.p.x, kFkTolCm);
  EXPECT_NEAR(a.left_print.p.y, 0.0, kFkTolCm);
  EXPECT_NEAR(a.left_print.p.z, a.right_print.p.z + S / 2, kFkTolCm);
  int single_r = 0, single_l = 0;
  double flagged_worst = 0;  // over the frames the library animates as stance
  for (int f = 0; f < a.frames; ++f) {
    const double t = static_cast<double>(f) / a.frames;
    const bool rs = RightStance(t, beta), ls = LeftStance(t, beta);
    const Vec3 fr = JointAt(a.right_joints_cm, a.joints, f, a.joints - 1);
    const Vec3 fl = JointAt(a.left_joints_cm, a.joints, f, a.joints - 1);
    // Before LD the left foot stands on the previous cycle's left print.
    const Vec3 print_l = a.left_print.p - Vec3{0, 0, t >= 0.5 ? 0.0 : S};
    const double er = Norm(fr - a.right_print.p), el = Norm(fl - print_l);
    if (a.right_stance[f]) flagged_worst = std::max(flagged_worst, er);
    if (a.left_stance[f]) flagged_worst = std::max(flagged_worst, el);
    if (rs && ls) {
      EXPECT_LT(er, kDualTolCm) << "frame " << f;
      EXPECT_LT(el, kDualTolCm) << "frame " << f;
    } else if (a.body_off_key[f]) {
      // The body moved off the key curve to spread a dual-support shift:
      // the stance foot is held on its print by IK.
      ++(rs ? single_r : single_l);
      EXPECT_LE(rs ? er : el, kStanceSlipBoundCm) << "frame " << f;
    } else if (rs) {
      ++single_r;
      EXPECT_LT(er, kSlipTolCm) << "frame " << f;
      // The whole foot pose is held, not only its origin.
      const Mat4 body = FromTransform(a.root_pose[f]);
      const Mat4 foot = RefJointPoses(w.limb, Mul(body, R_BR), &a.right_values[static_cast<size_t>(f) * a.fdofs]).back();
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) EXPECT_NEAR(foot[i][j], a.right_print.R(i, j), kFkTolRot);
    } else {
      ASSERT_TRUE(ls);
      ++single_l;
      EXPECT_LT(el, kSlipTolCm) << "frame " << f;
      const Mat4 body = FromTransform(a.root_pose[f]);
      const Mat4 foot = RefJointPoses(left, Mul(body, R_BL), &a.left_values[static_cast<size_t>(f) * a.fdofs]).back();
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) EXPECT_NEAR(foot[i][j], a.left_print.R(i, j), kFkTolRot);
    }
  }
  EXPECT_GT(single_r, 10);
  EXPECT_GT(single_l, 10);
  EXPECT_LE(a.max_stance_slip_cm, kDualTolCm);
  EXPECT_NEAR(a.max_stance_slip_cm, flagged_worst, 1e-9);  // the reported slip is the stance drift
}

// (b) The root advances one stride per cycle.
TEST(AnimateWalk, TheRootAdvancesOneStridePerCycle) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  const int F = a.frames;
  const double S = a.timing.stride_cm;
  const double advance = a.root_position_cm[3 * (F - 1) + 2] - a.root_position_cm[2];
  // Within a box (the sibling match), plus the body's dual-support shift at
  // the touchdown frame, which the reconstruction reports.
  EXPECT_NEAR(advance, S * (F - 1) / F, w.cs.grid.box_cm + a.max_dual_support_body_shift_cm);
  // Forward travel is monotonic (a walk never steps back) on average over
  // each tenth of the cycle.
  for (int f = F / 10; f < F; f += F / 10) {
    EXPECT_GT(a.root_position_cm[3 * f + 2], a.root_position_cm[3 * (f - F / 10) + 2]) << f;
  }
}

// (c) The left limb is the mirrored right limb half a cycle later: left
// values at frame f are the right values at f - F/2, and left joint positions
// the x-mirrored right ones of f - F/2, half a stride forward.
void ExpectMirroredHalfCycle(const GaitAnimation& a) {
  const int F = a.frames, nf = a.fdofs, nj = a.joints;
  ASSERT_EQ(F % 2, 0);
  const double S = a.timing.stride_cm;
  double worst_v = 0, worst_p = 0, worst_root = 0;
  std::vector<int> bad_frames;
  for (int f = 0; f < F; ++f) {
    const int g = (f + F / 2) % F;  // frame f - F/2, wrapped into this cycle
    // Right frame g of this cycle vs of the cycle before: one stride apart.
    const double dz = f >= F / 2 ? S / 2 : -S / 2;
    double dv = 0, dp = 0;
    for (int k = 0; k < nf; ++k) {
      dv = std::max(dv, std::fabs(a.left_values[static_cast<size_t>(f) * nf + k] -
                                  a.right_values[static_cast<size_t>(g) * nf + k]));
    }
    for (int j = 0; j < nj; ++j) {
      const Vec3 l = JointAt(a.left_joints_cm, nj, f, j), r = JointAt(a.right_joints_cm, nj, g, j);
      dp = std::max(dp, Norm(l - Vec3{-r.x, r.y, r.z + dz}));
    }
    const Vec3 rf{a.root_position_cm[3 * f], a.root_position_cm[3 * f + 1], a.root_position_cm[3 * f + 2]};
    const Vec3 rg{a.root_position_cm[3 * g], a.root_position_cm[3 * g + 1], a.root_position_cm[3 * g + 2]};
    worst_root = std::max(worst_root, Norm(rf - Vec3{-rg.x, rg.y, rg.z + dz}));
    if (dv >= kMirrorValueTol || dp >= kMirrorPosTolCm) bad_frames.push_back(f);
    worst_v = std::max(worst_v, dv);
    worst_p = std::max(worst_p, dp);
  }
  std::string bad;
  for (int f : bad_frames) {
    bad += ' ';
    bad += std::to_string(f);
  }
  EXPECT_TRUE(bad_frames.empty()) << "asymmetric frames:" << bad << " of " << F
                                  << " (t = beta - 0.5 is frame " << (a.timing.duty_factor - 0.5) * F << ")";
  EXPECT_LT(worst_v, kMirrorValueTol);
  EXPECT_LT(worst_p, kMirrorPosTolCm);
  EXPECT_LT(worst_root, kMirrorPosTolCm);
}

// Regression (found by this suite, fixed): fails at the LU frame only (t = beta - 0.5), for the reason given
// above StanceFlagsFollowTheEventsOfSection6.
TEST(AnimateWalk, TheLeftLimbIsTheMirroredHalfCycleShiftedRightLimb) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  ExpectMirroredHalfCycle(w.anim.animation);
}

// The same gait at 98 frames per cycle: (beta - 0.5) * F = 9.8, so no frame
// falls on a lift-off instant, and the symmetry holds on every frame.
TEST(AnimateWalk, TheLeftLimbIsMirroredWhenNoFrameFallsOnALiftOff) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  AnimateParams p;
  p.frames_per_cycle = 98;
  p.step_height_cm = 0.1 * w.space.hip_height_cm;
  absl::StatusOr<GaitAnimation> a = AnimateBipedGait(w.limb, w.space, w.cs, w.path.pair, p);
  ASSERT_TRUE(a.ok()) << a.status();
  ExpectMirroredHalfCycle(*a);
}

// (d) The end-effector IK on a two-joint planar limb (hip and knee about x,
// a fixed foot segment as the end effector).
Limb PlanarLimb() {
  Limb limb;
  limb.root = "root";
  Joint hip{"hip", {{0, 0, 0}, {0, 0, 0}}, {}};
  hip.fdofs.push_back({"hip_flex", {{-50, 0, 0}, {}}, {}, {{70, 0, 0}, {}}});  // non-linear spline
  Joint knee{"knee", {{0, 0, 0}, {0, 0, 30}}, {}};
  knee.fdofs.push_back({"knee_flex", {{-80, 0, 0}, {}}, {{5, 0, 0}, {}}, {{40, 0, 0}, {}}});
  Joint foot{"foot", {{0, 0, 0}, {0, 0, 25}}, {}};  // no FDOF: the end site
  limb.joints = {hip, knee, foot};
  return limb;
}

TEST(SolveEndEffectorIk, ReachesAReachableTargetPositionOnlyAndFullPose) {
  const Limb limb = PlanarLimb();
  // An arbitrary root pose in the world.
  const Transform X_WR{RotationFromEuler({0.3, -0.2, 0.9}), {4, 60, -7}};
  const Mat4 W = FromTransform(X_WR);
  struct Case {
    std::array<double, 2> solution, guess;
  };
  // Each guess bends the knee to the same side as the solution: a local
  // (damped least squares) method cannot be expected to cross the straight-knee
  // singularity, and the mirror-image solution lies outside the knee's ROM.
  for (const Case& c : {Case{{0.4, -0.7}, {0, -0.3}}, Case{{-0.8, 0.6}, {0.1, 0.1}}, Case{{0.9, 0.95}, {-0.2, 0.3}}}) {
    const Mat4 T = RefJointPoses(limb, W, c.solution.data()).back();
    Transform target;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) target.R(i, j) = T[i][j];
      target.p[i] = T[i][3];
    }
    for (double weight : {0.0, 10.0}) {
      std::vector<double> v(c.guess.begin(), c.guess.end());
      const double err = SolveEndEffectorIk(limb, X_WR, target, weight, 200, v);
      const Mat4 E = RefJointPoses(limb, W, v.data()).back();
      const double dp = std::hypot(E[0][3] - T[0][3], E[1][3] - T[1][3], E[2][3] - T[2][3]);
      EXPECT_LT(dp, kIkTolCm) << "weight " << weight << " solution " << c.solution[0] << "," << c.solution[1];
      EXPECT_LT(err, kIkTolCm);
      for (double x : v) {
        EXPECT_GE(x, -1.0);
        EXPECT_LE(x, 1.0);
      }
      if (weight > 0) {
        // With the orientation matched the planar solution is unique.
        EXPECT_NEAR(v[0], c.solution[0], 1e-4);
        EXPECT_NEAR(v[1], c.solution[1], 1e-4);
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) EXPECT_NEAR(E[i][j], T[i][j], 1e-5);
      }
    }
  }
}

TEST(SolveEndEffectorIk, AnUnreachableTargetStaysInRangeAndReportsTheError) {
  const Limb limb = PlanarLimb();
  const Transform X_WR = Transform::Identity();
  Transform target;
  target.p = {0, 0, 200};  // the limb is 55 cm long
  std::vector<double> v{0.2, 0.2};
  const double err = SolveEndEffectorIk(limb, X_WR, target, 0.0, 100, v);
  const Mat4 E = RefJointPoses(limb, FromTransform(X_WR), v.data()).back();
  const double dp = std::hypot(E[0][3], E[1][3], E[2][3] - 200);
  EXPECT_NEAR(err, dp, 1e-9);
  EXPECT_GE(err, 200 - 55 - 1e-9);
  for (double x : v) {
    EXPECT_GE(x, -1.0);
    EXPECT_LE(x, 1.0);
  }
}

// (e) The observables are max - min over the frames.
TEST(AnimateWalk, ObservablesAreRangesOverTheCycle) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  const GaitObservables o = ComputeObservables(w.limb, a);
  auto range = [&](const std::vector<double>& v, int k) {
    double lo = 1e300, hi = -1e300;
    for (int f = 0; f < a.frames; ++f) {
      lo = std::min(lo, v[3 * f + k]);
      hi = std::max(hi, v[3 * f + k]);
    }
    return hi - lo;
  };
  const double kDeg = 180 / std::numbers::pi;
  EXPECT_NEAR(o.pitch_deg, range(a.root_angles_rad, 0) * kDeg, kObservableTol);
  EXPECT_NEAR(o.yaw_deg, range(a.root_angles_rad, 1) * kDeg, kObservableTol);
  EXPECT_NEAR(o.roll_deg, range(a.root_angles_rad, 2) * kDeg, kObservableTol);
  EXPECT_NEAR(o.lateral_cm, range(a.root_position_cm, 0), kObservableTol);
  EXPECT_NEAR(o.vertical_cm, range(a.root_position_cm, 1), kObservableTol);
  EXPECT_GT(o.pitch_deg + o.vertical_cm, 0);  // a real walk moves the body
  // The root angles are the body frame's Rz Ry Rx decomposition.
  for (int f = 0; f < a.frames; ++f) {
    const Mat3& R = a.root_pose[f].R;
    const double p = a.root_angles_rad[3 * f], y = a.root_angles_rad[3 * f + 1], r = a.root_angles_rad[3 * f + 2];
    const Mat4 E = Rot({p * kDeg, y * kDeg, r * kDeg});
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) EXPECT_NEAR(E[i][j], R(i, j), kFkTolRot) << f;
  }
  // FDOF excursion: for the single-axis FDOFs with a monotonic spline (every
  // one but the hip abduction, whose x component is V-shaped), the excursion
  // is the range of that axis' angle over the frames.
  ASSERT_EQ(o.fdof_excursion.size(), static_cast<size_t>(a.fdofs));
  int f_index = 0;
  for (const Joint& j : w.limb.joints) {
    for (const Fdof& d : j.fdofs) {
      if (d.name != "hip_abd") {
        double lo = 1e300, hi = -1e300;
        for (int f = 0; f < a.frames; ++f) {
          const double v = a.right_values[static_cast<size_t>(f) * a.fdofs + f_index];
          const double ang = Spline({-1, 0, 1}, {d.min.r_deg[0], d.neutral.r_deg[0], d.max.r_deg[0]}, v);
          lo = std::min(lo, ang);
          hi = std::max(hi, ang);
        }
        EXPECT_NEAR(o.fdof_excursion[f_index], hi - lo, 1e-9) << d.name;
      }
      ++f_index;
    }
  }
  // The pipeline reports the same observables.
  EXPECT_EQ(w.anim.observables.pitch_deg, o.pitch_deg);
  EXPECT_EQ(w.anim.observables.vertical_cm, o.vertical_cm);
  EXPECT_EQ(w.anim.observables.fdof_excursion, o.fdof_excursion);
}

TEST(AnimateBipedGait, InvalidParametersAreRejected) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  AnimateParams p;
  p.frames_per_cycle = 4;
  p.step_height_cm = 5;
  EXPECT_EQ(AnimateBipedGait(w.limb, w.space, w.cs, w.path.pair, p).status().code(),
            absl::StatusCode::kInvalidArgument);
  p.frames_per_cycle = 50;
  p.step_height_cm = 0;
  EXPECT_EQ(AnimateBipedGait(w.limb, w.space, w.cs, w.path.pair, p).status().code(),
            absl::StatusCode::kInvalidArgument);
  p.step_height_cm = 5;
  BipedProblem::Pair no_rlu = w.path.pair;
  no_rlu.rlu = kNoSample;
  EXPECT_EQ(AnimateBipedGait(w.limb, w.space, w.cs, no_rlu, p).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace gaga
