#include "core/math.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace gaga {
namespace {

constexpr double kAtanTol = 1e-8;     // rad, FastAtan2 vs std::atan2
constexpr double kRoundTripTol = 1e-9;

TEST(FastAtan2, MatchesStdAtan2EverywhereIncludingAxesAndQuadrants) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  double worst = 0;
  for (int i = 0; i < 200000; ++i) {
    const double y = u(rng), x = u(rng);
    worst = std::max(worst, std::fabs(FastAtan2(y, x) - std::atan2(y, x)));
  }
  EXPECT_LT(worst, kAtanTol);
  for (double y : {-1.0, 0.0, 1.0}) {
    for (double x : {-1.0, 0.0, 1.0}) {
      if (x == 0 && y == 0) continue;
      EXPECT_NEAR(FastAtan2(y, x), std::atan2(y, x), kAtanTol) << y << "," << x;
    }
  }
  EXPECT_EQ(FastAtan2(0.0, 0.0), 0.0);
  // Near the range-reduction boundary tan(15 deg).
  EXPECT_NEAR(FastAtan2(0.2679491924, 1.0), std::atan2(0.2679491924, 1.0), kAtanTol);
}

TEST(Euler, RoundTripAndComposeOrderIsZYX) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.4, 1.4);
  for (int i = 0; i < 1000; ++i) {
    const Vec3 r{u(rng) * 2, u(rng), u(rng) * 2};
    const Mat3 R = RotationFromEuler(r);
    const Vec3 back = EulerFromRotation(R);
    EXPECT_NEAR(back.x, r.x, kRoundTripTol);
    EXPECT_NEAR(back.y, r.y, kRoundTripTol);
    EXPECT_NEAR(back.z, r.z, kRoundTripTol);
    const Vec3 fast = FastEulerFromRotation(R);
    EXPECT_NEAR(fast.x, r.x, kAtanTol);
    EXPECT_NEAR(fast.y, r.y, kAtanTol);
    EXPECT_NEAR(fast.z, r.z, kAtanTol);
  }
  // x applied first: Rz(90) Rx(90) takes the y axis to z (Rx) and keeps it (Rz).
  const Mat3 R = RotationFromEuler({std::numbers::pi / 2, 0, std::numbers::pi / 2});
  const Vec3 y = R * Vec3{0, 1, 0};
  EXPECT_NEAR(y.z, 1.0, 1e-12);
}

TEST(Transform, InverseComposesToIdentity) {
  const Transform X{RotationFromEuler({0.3, -0.2, 1.1}), {1, 2, 3}};
  const Transform I = X * X.Inverse();
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(I.R.m[i], Mat3::Identity().m[i], 1e-12);
  EXPECT_NEAR(Norm(I.p), 0.0, 1e-12);
}

}  // namespace
}  // namespace gaga
