#include "core/kinematics.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/core/dog_limb.h"

namespace gaga {
namespace {

constexpr double kTol = 1e-9;       // exact double arithmetic paths
constexpr double kFdTol = 1e-5;     // finite-difference derivative checks

Pose6 Rot(double rx, double ry, double rz) { return {{rx, ry, rz}, {0, 0, 0}}; }
Pose6 Tr(double x, double y, double z) { return {{0, 0, 0}, {x, y, z}}; }

Fdof HingeX(const char* name, double lo, double hi) { return {name, Rot(lo, 0, 0), Rot(0, 0, 0), Rot(hi, 0, 0)}; }

// The one-joint planar limb: end effector at distance L from the root along
// root z, hinge about x at the foot. Standing with world_from_root = Rx(90).
Limb OneJointLimb(double L) {
  Limb limb;
  limb.root = "root";
  limb.joints.push_back({"foot", Tr(0, 0, L), {HingeX("foot_flexion", -30, 30)}});
  limb.world_from_root_r_deg = {90, 0, 0};
  limb.default_step_length_hip_heights = 0.5;
  return limb;
}

TEST(NaturalSpline3, InterpolatesKnotsWithZeroEndCurvatureAndC1C2AtMiddle) {
  const double a = -25, b = -12, c = 20;
  EXPECT_NEAR(NaturalSpline3(a, b, c, -1), a, kTol);
  EXPECT_NEAR(NaturalSpline3(a, b, c, 0), b, kTol);
  EXPECT_NEAR(NaturalSpline3(a, b, c, 1), c, kTol);
  auto S = [&](double v) { return NaturalSpline3(a, b, c, v); };
  const double h = 1e-4;
  auto d2 = [&](double v) { return (S(v + h) - 2 * S(v) + S(v - h)) / (h * h); };
  EXPECT_NEAR(d2(-1 + h), 0.0, 1e-2);  // natural ends
  EXPECT_NEAR(d2(1 - h), 0.0, 1e-2);
  // Continuous first derivative at the middle knot.
  const double left = (S(0) - S(-h)) / h, right = (S(h) - S(0)) / h;
  EXPECT_NEAR(left, right, 1e-2);
  // Closed form for knots (-1,0,1) -> (0,0,1): M1 = 1.5, S(0.5) = 0.5 + (0.125-0.5)*1.5/6.
  EXPECT_NEAR(NaturalSpline3(0, 0, 1, 0.5), 0.5 + (0.125 - 0.5) * 1.5 / 6.0, kTol);
  // A linear keyframe set stays linear.
  EXPECT_NEAR(NaturalSpline3(-10, 0, 10, 0.37), 3.7, kTol);
  (void)kFdTol;
}

TEST(RomConfiguration, SumsFdofOffsetsAroundTheSharedNeutral) {
  Joint j{"hip", Tr(0, 0, 0), {}};
  j.fdofs.push_back({"flex", Rot(-25, 0, 0), Rot(-12, 0, 0), Rot(20, 0, 0)});
  j.fdofs.push_back({"abd", Rot(-12, -8, 0), Rot(-12, 0, 0), Rot(-12, 8, 0)});
  const std::vector<double> v{1.0, -1.0};
  const Pose6 c = RomConfiguration(j, v);
  EXPECT_NEAR(c.r_deg[0], 20, kTol);
  EXPECT_NEAR(c.r_deg[1], -8, kTol);
  const std::vector<double> zero{0.0, 0.0};
  EXPECT_NEAR(RomConfiguration(j, zero).r_deg[0], -12, kTol);
}

TEST(Kinematics, OneJointPlanarLimbMatchesClosedForm) {
  const double L = 50;
  const Limb limb = OneJointLimb(L);
  auto neutral = ComputeNeutralPlacement(limb);
  ASSERT_TRUE(neutral.ok()) << neutral.status();
  EXPECT_NEAR(neutral->hip_height_cm, L, kTol);
  EXPECT_NEAR(neutral->X_WE0.p.y, 0.0, kTol);
  for (double v : {-1.0, -0.5, 0.0, 0.25, 1.0}) {
    const double theta = 30.0 * v * kDegToRad;  // linear keyframes: spline is linear
    const std::vector<double> vals{v};
    const Transform X = RootPoseWithFixedEndEffector(limb, *neutral, vals);
    // Inverted pendulum about the fixed foot: y = L cos(theta), z = -L sin(theta), pitch = -theta.
    EXPECT_NEAR(X.p.x, 0.0, kTol);
    EXPECT_NEAR(X.p.y, L * std::cos(theta), kTol);
    EXPECT_NEAR(X.p.z, -L * std::sin(theta), kTol);
    const Vec3 a = BodyAngles(X.R, neutral->X_WR0.R);
    EXPECT_NEAR(a.x, -theta, kTol);
    EXPECT_NEAR(a.y, 0.0, kTol);
    EXPECT_NEAR(a.z, 0.0, kTol);
  }
}

TEST(Kinematics, TwoJointPlanarLimbMatchesClosedForm) {
  const double L1 = 40, L2 = 30;
  Limb limb;
  limb.root = "root";
  limb.joints.push_back({"hip", Tr(0, 0, 0), {HingeX("hip_flex", -40, 40)}});
  limb.joints.push_back({"knee", Tr(0, 0, L1), {HingeX("knee_flex", -60, 60)}});
  limb.joints.push_back({"foot", Tr(0, 0, L2), {}});
  limb.world_from_root_r_deg = {90, 0, 0};
  auto neutral = ComputeNeutralPlacement(limb);
  ASSERT_TRUE(neutral.ok());
  EXPECT_NEAR(neutral->hip_height_cm, L1 + L2, kTol);
  for (double v1 : {-1.0, 0.3, 1.0}) {
    for (double v2 : {-1.0, -0.2, 0.0, 0.8}) {
      const double t1 = 40 * v1 * kDegToRad, t2 = 60 * v2 * kDegToRad;
      const std::vector<double> vals{v1, v2};
      const Transform X = RootPoseWithFixedEndEffector(limb, *neutral, vals);
      // Foot fixed: root = foot + Rx(90)[(0,0,-L2) + Rx(-t2)(0,0,-L1)].
      EXPECT_NEAR(X.p.y, L2 + L1 * std::cos(t2), kTol);
      EXPECT_NEAR(X.p.z, -L1 * std::sin(t2), kTol);
      EXPECT_NEAR(BodyAngles(X.R, neutral->X_WR0.R).x, -(t1 + t2), kTol);
      // Forward kinematics from that root puts the foot back at F.
      const auto poses = JointWorldPoses(limb, vals, X);
      EXPECT_NEAR(Norm(poses.back().p - neutral->X_WE0.p), 0.0, kTol);
    }
  }
}

TEST(Kinematics, NeutralPlacementRejectsAnUpsideDownRoot) {
  Limb limb = OneJointLimb(50);
  limb.world_from_root_r_deg = {-90, 0, 0};
  auto neutral = ComputeNeutralPlacement(limb);
  EXPECT_EQ(neutral.status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(Kinematics, SolveStandingOrientationPutsTheFootBelowTheRoot) {
  Limb limb;
  limb.root = "root";
  limb.joints.push_back({"hip", {{-12, 0, 0}, {-8, -9, -8}}, {HingeX("hip_flex", -20, 20)}});
  limb.joints.push_back({"knee", Tr(0, 0, 41), {HingeX("knee_flex", -20, 20)}});
  for (Vec3 right : {Vec3{-1, 0, 0}, Vec3{1, 0, 0}, Vec3{0, 0, -1}}) {
    auto r = SolveStandingOrientation(limb, right);
    ASSERT_TRUE(r.ok());
    limb.world_from_root_r_deg = *r;
    auto neutral = ComputeNeutralPlacement(limb);
    ASSERT_TRUE(neutral.ok());
    EXPECT_NEAR(neutral->X_WE0.p.z, 0.0, 1e-9);
    EXPECT_GT(neutral->hip_height_cm, 0.0);
    // The rightward root axis now points along world -x.
    const Vec3 w = neutral->X_WR0.R * right;
    EXPECT_NEAR(w.x, -1.0, 1e-9);
  }
}

TEST(Mirror, LeftLimbIsTheReflectionOfTheRightAcrossTheSagittalPlane) {
  Limb right;
  right.root = "root";
  right.joints.push_back({"hip", {{3, 5, -7}, {-8, -9, -8}}, {{"hip_a", Rot(-20, 4, 9), Rot(0, 0, 0), Rot(25, -3, -5)}}});
  right.joints.push_back({"knee", {{1, 2, 3}, {4, 5, 41}}, {{"knee_a", Rot(-10, 2, 0), Rot(0, 0, 0), Rot(30, 1, 2)}}});
  right.world_from_root_r_deg = {95, 4, -3};
  const Limb left = MirrorLimb(right);
  const Mat3 S{{-1, 0, 0, 0, 1, 0, 0, 0, 1}};
  auto nr = ComputeNeutralPlacement(right);
  auto nl = ComputeNeutralPlacement(left);
  ASSERT_TRUE(nr.ok() && nl.ok());
  const std::vector<double> v{0.4, -0.7};
  const auto pr = JointWorldPoses(right, v, nr->X_WR0);
  const auto pl = JointWorldPoses(left, v, nl->X_WR0);
  for (size_t i = 0; i < pr.size(); ++i) {
    const Vec3 mirrored = S * pr[i].p;
    EXPECT_NEAR(Norm(mirrored - pl[i].p), 0.0, kTol);
    const Mat3 Rm = S * pr[i].R * S;
    for (int k = 0; k < 9; ++k) EXPECT_NEAR(Rm.m[k], pl[i].R.m[k], kTol);
  }
  EXPECT_NEAR(nr->hip_height_cm, nl->hip_height_cm, kTol);
}

}  // namespace
// LimbChain gives ChainTransform's value bit for bit: at the values, and with
// each FDOF moved by the IK's step or across its whole range, on a limb with
// a two-FDOF joint, a translating FDOF and a joint without FDOFs, and leaves
// the scratch as it found it.
TEST(LimbChain, EqualsChainTransformBitForBitForEveryFdofMoved) {
  const Limb limb = DogLikeHindlimb([](Limb& l) {
    l.joints[1].fdofs.push_back({"knee_slide", {{}, {0, 0, -2}}, {}, {{}, {0, 1, 3}}});
    l.joints.insert(l.joints.begin() + 2, Joint{"fixed", {{3, -4, 5}, {0, 1, 2}}, {}});
  });
  const LimbChain chain(limb);
  ASSERT_EQ(chain.fdofs(), limb.FdofCount());
  auto same = [](const Transform& a, const Transform& b) {
    return a.R.m == b.R.m && a.p.x == b.p.x && a.p.y == b.p.y && a.p.z == b.p.z;
  };
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ChainScratch scratch;
  int checked = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<double> v(limb.FdofCount());
    for (double& x : v) x = u(rng);
    ASSERT_TRUE(same(chain.Evaluate(v, &scratch), ChainTransform(limb, v))) << trial;
    ASSERT_TRUE(same(chain.Evaluate(v), ChainTransform(limb, v))) << trial;
    for (int k = 0; k < chain.fdofs(); ++k) {
      for (double moved : {v[k] + 1e-5, u(rng)}) {
        std::vector<double> w = v;
        w[k] = moved;
        ASSERT_TRUE(same(chain.EvaluateWith(&scratch, k, moved), ChainTransform(limb, w))) << trial << " fdof " << k;
        ++checked;
      }
      ASSERT_EQ(scratch.values, v);
    }
  }
  EXPECT_EQ(checked, 200 * 2 * limb.FdofCount());
  // A different chain: the moved joint's transform differs from the kept one.
  std::vector<double> v(limb.FdofCount(), 0.25);
  chain.Evaluate(v, &scratch);
  EXPECT_FALSE(same(chain.EvaluateWith(&scratch, 0, -0.75), ChainTransform(limb, v)));
}

}  // namespace gaga
