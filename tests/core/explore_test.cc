#include "core/explore.h"

#include <array>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/core/reference_math.h"

namespace gaga {
namespace {

constexpr double kPosTolCm = 2e-3;   // float32 storage of positions ~1e2 cm
constexpr double kAngTolRad = 2e-6;  // float32 storage plus FastAtan2

// ---- Independent reference (tests/core/reference_math.h).
using namespace refmath;

Mat4 RefChain(const Limb& limb, const std::vector<double>& v) {
  Mat4 M = Eye();
  size_t off = 0;
  for (const Joint& j : limb.joints) {
    M = Mul(M, RefJoint(j, v.data() + off));
    off += j.fdofs.size();
  }
  return M;
}

// ---- A small 3-joint limb with coupled multi-axis FDOFs and a translation FDOF.
Limb SmallLimb() {
  Limb limb;
  limb.root = "root";
  Joint hip{"hip", {{-5, 0, 0}, {-8, -9, -8}}, {}};
  hip.fdofs.push_back({"hip_flex", {{-25, 0, 1}, {0, 0, 0}}, {{-12, 0, 0}, {0, 0, 0}}, {{20, 0, -1}, {0, 0, 0}}});
  hip.fdofs.push_back({"hip_abd", {{-12, -8, 0}, {0, 0, 0}}, {{-12, 0, 0}, {0, 0, 0}}, {{-12, 9, 2}, {0, 0, 0}}});
  hip.fdofs.push_back({"hip_slide", {{-12, 0, 0}, {0, 3, 0}}, {{-12, 0, 0}, {0, 0, 0}}, {{-12, 0, 0}, {0, -5, 0}}});
  Joint knee{"knee", {{3, 6, -4}, {1, 2, 41}}, {}};
  knee.fdofs.push_back({"knee_flex", {{-33, -15, 2}, {1, 2, 0}}, {{0, 0, 0}, {0, 0, 0}}, {{25, 2, 4}, {0, 0, 0}}});
  Joint ankle{"ankle", {{0, 0, 0}, {0, 0, 47}}, {}};
  ankle.fdofs.push_back({"ankle_flex", {{-20, 0, 0}, {0, 0, 0}}, {{0, 0, 0}, {0, 0, 0}}, {{15, 0, 0}, {0, 0, 0}}});
  limb.joints = {hip, knee, ankle};
  limb.default_step_length_hip_heights = 0.5;
  auto w = SolveStandingOrientation(limb, {-1, 0, 0});
  limb.world_from_root_r_deg = *w;
  return limb;
}

TEST(SampleFdof, FollowsTheCeilRuleAndAlwaysIncludesExtremesAndNeutral) {
  const Fdof f{"f", {{-25, 0, 0}, {}}, {{-12, 0, 0}, {}}, {{20, 0, 0}, {}}};
  const std::vector<double> v = SampleFdof(f, {5.0, 5.0});
  // a = 13 -> ceil(2.6) = 3 values in [-1, 0); b = 32 -> ceil(6.4) = 7 in (0, 1].
  ASSERT_EQ(v.size(), 3u + 1u + 7u);
  EXPECT_DOUBLE_EQ(v.front(), -1.0);
  EXPECT_DOUBLE_EQ(v[3], 0.0);
  EXPECT_DOUBLE_EQ(v.back(), 1.0);
  for (size_t i = 1; i < v.size(); ++i) EXPECT_LT(v[i - 1], v[i]);
  // Exact multiples do not get an extra sample: 20 / 5 = 4.
  const Fdof g{"g", {{-20, 0, 0}, {}}, {}, {{20, 0, 0}, {}}};
  EXPECT_EQ(SampleFdof(g, {5.0, 5.0}).size(), 9u);
  // min == neutral: no values below neutral.
  const Fdof h{"h", {{8, 0, 0}, {}}, {{8, 0, 0}, {}}, {{36, 0, 0}, {}}};
  const auto hv = SampleFdof(h, {5.0, 5.0});
  EXPECT_EQ(hv.size(), 1u + 6u);
  EXPECT_DOUBLE_EQ(hv.front(), 0.0);
  // Translation-only FDOF uses the translational resolution and the cm norm.
  const Fdof t{"t", {{}, {0, 15, 0}}, {}, {{}, {0, -10, 0}}};
  EXPECT_TRUE(ComputeExcursion(t).translational);
  EXPECT_EQ(SampleFdof(t, {4.0, 5.0}).size(), 3u + 1u + 2u);
}

TEST(Explore, SampleCountIsTheProductOfPerFdofCounts) {
  const Limb limb = SmallLimb();
  const SamplingParams p{7.0, 2.0};
  auto grid = BuildFdofGrid(limb, p);
  ASSERT_TRUE(grid.ok());
  int64_t expect = 1;
  for (const Joint& j : limb.joints) {
    for (const Fdof& f : j.fdofs) {
      const FdofExcursion e = ComputeExcursion(f);
      const double r = e.translational ? p.translational_resolution_cm : p.angular_resolution_deg;
      expect *= static_cast<int64_t>(std::ceil(e.below / r - 1e-9) + 1 + std::ceil(e.above / r - 1e-9));
    }
  }
  EXPECT_EQ(grid->total, expect);
  auto neutral = ComputeNeutralPlacement(limb);
  LimbSpace space;
  ASSERT_TRUE(ExploreLimb(limb, *neutral, *grid, {}, &space).ok());
  EXPECT_EQ(space.size(), expect);
}

TEST(Explore, FastEnumerationMatchesBruteForce4x4OnEverySample) {
  const Limb limb = SmallLimb();
  auto grid = BuildFdofGrid(limb, {6.0, 2.0});
  ASSERT_TRUE(grid.ok());
  auto neutral = ComputeNeutralPlacement(limb);
  ASSERT_TRUE(neutral.ok());
  LimbSpace space;
  ASSERT_TRUE(ExploreLimb(limb, *neutral, *grid, {.threads = 2}, &space).ok());
  ASSERT_GT(space.size(), 1000);

  // Reference: F = W0 * M(0) with W0 = Tr(0,h,0) R(world_from_root); root = F * M(v)^-1.
  const std::vector<double> zeros(limb.FdofCount(), 0.0);
  Mat4 W0 = Mul(Trans({0, 0, 0}), Rot(limb.world_from_root_r_deg));
  const Mat4 M0 = RefChain(limb, zeros);
  const double h = -Mul(W0, M0)[1][3];
  W0[1][3] = h;
  EXPECT_NEAR(h, space.hip_height_cm, 1e-9);
  const Mat4 F = Mul(W0, M0);
  std::vector<double> v(limb.FdofCount());
  double worst_p = 0, worst_a = 0;
  for (int64_t s = 0; s < space.size(); ++s) {
    space.grid.Decode(s, v);
    const Mat4 X = Mul(F, Inverse(RefChain(limb, v)));
    // Relative rotation R_rel = R_WR * R_WR0^T, decomposed as Rz Ry Rx.
    Mat4 W0t = Eye();
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) W0t[i][j] = W0[j][i];
    const Mat4 Rr = Mul(X, W0t);
    const double pitch = std::atan2(Rr[2][1], Rr[2][2]);
    const double yaw = std::asin(-Rr[2][0]);
    const double roll = std::atan2(Rr[1][0], Rr[0][0]);
    for (int a = 0; a < 3; ++a) worst_p = std::max(worst_p, std::fabs(X[a][3] - space.positions_cm[3 * s + a]));
    worst_a = std::max({worst_a, std::fabs(pitch - space.angles_rad[3 * s]),
                        std::fabs(yaw - space.angles_rad[3 * s + 1]), std::fabs(roll - space.angles_rad[3 * s + 2])});
  }
  EXPECT_LT(worst_p, kPosTolCm);
  EXPECT_LT(worst_a, kAngTolRad);
}

TEST(Explore, OutputIsBitIdenticalForAnyThreadCount) {
  const Limb limb = SmallLimb();
  auto grid = BuildFdofGrid(limb, {3.0, 1.0});
  auto neutral = ComputeNeutralPlacement(limb);
  LimbSpace one, three;
  ASSERT_TRUE(ExploreLimb(limb, *neutral, *grid, {.threads = 1}, &one).ok());
  ASSERT_TRUE(ExploreLimb(limb, *neutral, *grid, {.threads = 3}, &three).ok());
  EXPECT_EQ(one.positions_cm, three.positions_cm);
  EXPECT_EQ(one.angles_rad, three.angles_rad);
}

TEST(Explore, TheMirroredLeftLimbExploresTheMirrorImageCloud) {
  const Limb right = SmallLimb();
  const Limb left = MirrorLimb(right);
  auto nr = ComputeNeutralPlacement(right);
  auto nl = ComputeNeutralPlacement(left);
  ASSERT_TRUE(nr.ok() && nl.ok());
  LimbSpace sr, sl;
  ASSERT_TRUE(ExploreLimb(right, *nr, *BuildFdofGrid(right, {6, 2}), {}, &sr).ok());
  ASSERT_TRUE(ExploreLimb(left, *nl, *BuildFdofGrid(left, {6, 2}), {}, &sl).ok());
  ASSERT_EQ(sr.size(), sl.size());
  for (int64_t s = 0; s < sr.size(); ++s) {
    ASSERT_NEAR(sl.positions_cm[3 * s], -sr.positions_cm[3 * s], kPosTolCm);
    ASSERT_NEAR(sl.positions_cm[3 * s + 1], sr.positions_cm[3 * s + 1], kPosTolCm);
    ASSERT_NEAR(sl.positions_cm[3 * s + 2], sr.positions_cm[3 * s + 2], kPosTolCm);
    ASSERT_NEAR(sl.angles_rad[3 * s], sr.angles_rad[3 * s], kAngTolRad);          // pitch kept
    ASSERT_NEAR(sl.angles_rad[3 * s + 1], -sr.angles_rad[3 * s + 1], kAngTolRad);  // yaw flipped
    ASSERT_NEAR(sl.angles_rad[3 * s + 2], -sr.angles_rad[3 * s + 2], kAngTolRad);  // roll flipped
  }
}

TEST(Explore, NeutralSampleSitsAtTheNeutralRootPose) {
  const Limb limb = SmallLimb();
  auto grid = BuildFdofGrid(limb, {5, 5});
  auto neutral = ComputeNeutralPlacement(limb);
  LimbSpace space;
  ASSERT_TRUE(ExploreLimb(limb, *neutral, *grid, {}, &space).ok());
  int64_t s0 = 0;  // index of the all-neutral combination
  for (int f = 0; f < grid->FdofCount(); ++f) {
    int d = 0;
    while (grid->values[f][d] != 0.0) ++d;
    s0 += d * grid->strides[f];
  }
  EXPECT_NEAR(space.positions_cm[3 * s0 + 1], neutral->hip_height_cm, kPosTolCm);
  EXPECT_NEAR(space.positions_cm[3 * s0 + 2], 0.0, kPosTolCm);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(space.angles_rad[3 * s0 + a], 0.0, kAngTolRad);
}

TEST(Explore, CancellationStopsTheStage) {
  const Limb limb = SmallLimb();
  auto grid = BuildFdofGrid(limb, {2.0, 0.5});
  ASSERT_TRUE(grid.ok());
  auto neutral = ComputeNeutralPlacement(limb);
  std::atomic<bool> cancel{true};
  LimbSpace space;
  ExploreOptions opts;
  opts.control.cancelled = &cancel;
  EXPECT_EQ(ExploreLimb(limb, *neutral, *grid, opts, &space).code(), absl::StatusCode::kCancelled);
}

TEST(Explore, ResolutionTooFineIsResourceExhaustedNamingTheField) {
  const Limb limb = SmallLimb();
  auto grid = BuildFdofGrid(limb, {0.01, 0.01});
  EXPECT_EQ(grid.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(grid.status().message().find("explore.angular_resolution_deg"), std::string::npos);
  EXPECT_EQ(BuildFdofGrid(limb, {0.0, 1.0}).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace gaga
