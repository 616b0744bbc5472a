// Test fixture: a synthetic explored space written directly (no kinematics),
// and Organize parameters that suit its default size. Positions uniform in a
// box, angles uniform in [-A, A]. The grid is a two-FDOF mixed-radix grid whose
// product is the sample count, so the space satisfies LimbSpace's invariants
// without ever running ExploreLimb. Lengths in cm, angles in rad unless named
// _deg. Header-only; each call builds a fresh space from its seed.
#ifndef GAGA_TESTS_CORE_SYNTHETIC_SPACE_H_
#define GAGA_TESTS_CORE_SYNTHETIC_SPACE_H_

#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "core/organize.h"

namespace gaga {

struct SyntheticSpec {
  int counts[2] = {80, 150};  // FDOF sample counts: 12000 samples
  double x_lo = -23, x_hi = 19;   // cm (deliberately not symmetric about x = 0)
  double y_lo = 41, y_hi = 63;    // cm
  double z_lo = -37, z_hi = 71;   // cm
  double max_angle_rad = 0.12;    // |pitch|, |yaw|, |roll| <= this
  double neutral_foot_x_cm = -6;
  uint64_t seed = 20240611;
};

inline LimbSpace SyntheticSpace(const SyntheticSpec& spec) {
  std::vector<std::vector<double>> values(2);
  for (int f = 0; f < 2; ++f) {
    for (int k = 0; k < spec.counts[f]; ++k) values[f].push_back(-1.0 + 2.0 * k / (spec.counts[f] - 1));
  }
  absl::StatusOr<FdofGrid> grid = MakeFdofGrid(std::move(values), "test");
  EXPECT_TRUE(grid.ok()) << grid.status();
  LimbSpace space;
  space.grid = *std::move(grid);
  const int64_t n = space.grid.total;
  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> ux(spec.x_lo, spec.x_hi), uy(spec.y_lo, spec.y_hi), uz(spec.z_lo, spec.z_hi);
  std::uniform_real_distribution<double> ua(-spec.max_angle_rad, spec.max_angle_rad);
  space.positions_cm.resize(3 * n);
  space.angles_rad.resize(3 * n);
  for (int64_t s = 0; s < n; ++s) {
    space.positions_cm[3 * s + 0] = static_cast<float>(ux(rng));
    space.positions_cm[3 * s + 1] = static_cast<float>(uy(rng));
    space.positions_cm[3 * s + 2] = static_cast<float>(uz(rng));
    for (int k = 0; k < 3; ++k) space.angles_rad[3 * s + k] = static_cast<float>(ua(rng));
  }
  space.hip_height_cm = 0.5 * (spec.y_lo + spec.y_hi);
  space.neutral_foot_x_cm = spec.neutral_foot_x_cm;
  return space;
}

// Organize parameters for the default SyntheticSpec: duty factor 0.65,
// tolerance 1.6 deg, 12 boxes, 2 threads.
inline OrganizeParams SyntheticOrganizeParams() {
  OrganizeParams p;
  p.duty_factor = 0.65;
  p.tolerance_deg = 1.6;
  p.step_length_cm = 30;  // S = 46.2, D = 6.9, swing 23.1 cm over a 108 cm space
  p.box_count = 12;       // box 9 cm: nx = 5, ny = 3
  p.threads = 2;
  return p;
}

}  // namespace gaga

#endif  // GAGA_TESTS_CORE_SYNTHETIC_SPACE_H_
