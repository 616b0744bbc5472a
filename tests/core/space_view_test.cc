// MakeSpaceView against a synthetic space organized by the real OrganizeSpace:
// the budget split, the kept flags, the per-box counts and minima recomputed
// by brute force, determinism, and the limit's range.
#include "core/space_view.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <tuple>

#include <gtest/gtest.h>

#include "core/math.h"
#include "tests/core/synthetic_space.h"

namespace gaga {
namespace {

ConstrainedSpace Organized(const LimbSpace& space, double width_cm) {
  OrganizeParams p = SyntheticOrganizeParams();
  p.step_width_cm = width_cm;
  ConstrainedSpace cs;
  const absl::Status st = OrganizeSpace(space, p, &cs);
  EXPECT_TRUE(st.ok()) << st;
  return cs;
}

class SpaceViewTest : public ::testing::Test {
 protected:
  void SetUp() override {
    space_ = SyntheticSpace({});  // 12000 samples
    cs_ = Organized(space_, 9);   // shifts every sample by +1.5 cm laterally
    // Both kept and pruned samples in numbers, so that the budget split is exercised.
    ASSERT_GT(cs_.ConstrainedCount(), 1000);
    ASSERT_LT(cs_.ConstrainedCount(), 11000);
  }
  LimbSpace space_;
  ConstrainedSpace cs_;
};

TEST_F(SpaceViewTest, SmallSpaceIsReturnedWhole) {
  absl::StatusOr<SpaceView> v = MakeSpaceView(space_, &cs_, kMaxSpaceViewLimit);
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_EQ(v->samples.size(), 12000u);
  EXPECT_EQ(v->explored_count, 12000);
  EXPECT_EQ(v->constrained_count, cs_.ConstrainedCount());
  EXPECT_EQ(v->kept_shown, cs_.ConstrainedCount());
  EXPECT_EQ(v->pruned_shown, 12000 - cs_.ConstrainedCount());
  const std::set<uint32_t> kept(cs_.samples.begin(), cs_.samples.end());
  for (size_t i = 0; i < v->samples.size(); ++i) {
    ASSERT_EQ(v->samples[i], i);
    EXPECT_EQ(v->kept[i] == 1, kept.count(v->samples[i]) == 1) << i;
  }
}

TEST_F(SpaceViewTest, DownsamplesWithAtLeastHalfTheBudgetForKeptSamples) {
  const int64_t m = cs_.ConstrainedCount(), pruned = 12000 - m;
  const int64_t limit = std::min(m, pruned);  // both exceed half of it: an even split
  absl::StatusOr<SpaceView> v = MakeSpaceView(space_, &cs_, limit);
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_EQ(static_cast<int64_t>(v->samples.size()), limit);
  EXPECT_EQ(v->kept_shown, limit / 2);
  EXPECT_EQ(v->pruned_shown, limit - limit / 2);
  EXPECT_EQ(std::count(v->kept.begin(), v->kept.end(), 1), limit / 2);
  EXPECT_TRUE(std::is_sorted(v->samples.begin(), v->samples.end()));
  EXPECT_EQ(std::adjacent_find(v->samples.begin(), v->samples.end()), v->samples.end());  // no duplicates

  // A budget larger than the pruned count gives the kept samples the rest.
  absl::StatusOr<SpaceView> w = MakeSpaceView(space_, &cs_, 11000);
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(w->kept_shown + w->pruned_shown, 11000);
  EXPECT_EQ(w->kept_shown, std::min(m, std::max<int64_t>(5500, 11000 - pruned)));

  // The picks spread over the index range (no aliasing with FDOF 0, 80 values).
  std::set<int> digits;
  for (uint32_t s : v->samples) digits.insert(static_cast<int>(s % 80));
  EXPECT_GT(digits.size(), 60u);
}

TEST_F(SpaceViewTest, PositionsAnglesAndBoxesMatchBruteForce) {
  absl::StatusOr<SpaceView> v = MakeSpaceView(space_, &cs_, 3000);
  ASSERT_TRUE(v.ok());
  const BoxGrid& g = cs_.grid;
  ASSERT_EQ(v->grid.nx, g.nx);
  EXPECT_DOUBLE_EQ(v->grid.shift_x_cm, 1.5);
  // Brute force: every explored sample's box, counts, minimum RMS (deg).
  std::map<std::tuple<int, int, int>, std::tuple<int64_t, int64_t, double, double>> ref;
  const std::set<uint32_t> kept(cs_.samples.begin(), cs_.samples.end());
  auto box_of = [&](int64_t s) {
    int c[3];
    for (int a = 0; a < 3; ++a) {
      const double x = space_.positions_cm[3 * s + a] + (a == 0 ? 1.5 : 0.0);
      const int count = a == 0 ? g.nx : a == 1 ? g.ny : g.nz;
      c[a] = std::clamp(static_cast<int>(std::floor((x - g.min_cm[a]) / g.box_cm)), 0, count - 1);
    }
    return std::make_tuple(c[0], c[1], c[2]);
  };
  for (int64_t s = 0; s < space_.size(); ++s) {
    const float* a = &space_.angles_rad[3 * s];
    const double rms = std::sqrt((double{a[0]} * a[0] + double{a[1]} * a[1] + double{a[2]} * a[2]) / 3) * kRadToDeg;
    auto [it, fresh] = ref.try_emplace(box_of(s), 0, 0, 1e9, 1e9);
    auto& [ne, nk, mn, kmn] = it->second;
    ++ne;
    mn = std::min(mn, rms);
    if (kept.count(static_cast<uint32_t>(s))) ++nk, kmn = std::min(kmn, rms);
  }
  ASSERT_EQ(v->boxes.size(), ref.size());
  for (const SpaceViewBox& b : v->boxes) {
    const auto& [ne, nk, mn, kmn] = ref.at({b.ix, b.iy, b.iz});
    EXPECT_EQ(b.explored_count, ne);
    EXPECT_EQ(b.kept_count, nk);
    EXPECT_NEAR(b.min_rms_deg, mn, 1e-4);
    EXPECT_NEAR(b.kept_min_rms_deg, nk ? kmn : 0.0, 1e-4);
  }
  for (size_t i = 0; i < v->samples.size(); ++i) {
    const uint32_t s = v->samples[i];
    EXPECT_FLOAT_EQ(v->positions_cm[3 * i], space_.positions_cm[3 * s] + 1.5f);
    EXPECT_FLOAT_EQ(v->positions_cm[3 * i + 2], space_.positions_cm[3 * s + 2]);
    EXPECT_NEAR(v->angles_deg[3 * i + 1], space_.angles_rad[3 * s + 1] * kRadToDeg, 1e-4);
    ASSERT_GE(v->box[i], 0);
    const SpaceViewBox& b = v->boxes[v->box[i]];
    EXPECT_EQ(std::make_tuple(b.ix, b.iy, b.iz), box_of(s));
  }
}

TEST_F(SpaceViewTest, DeterministicAndExploredOnlyWorks) {
  absl::StatusOr<SpaceView> a = MakeSpaceView(space_, &cs_, 777), b = MakeSpaceView(space_, &cs_, 777);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->samples, b->samples);
  absl::StatusOr<SpaceView> e = MakeSpaceView(space_, nullptr, 500);
  ASSERT_TRUE(e.ok());
  EXPECT_FALSE(e->has_constrained);
  EXPECT_EQ(e->samples.size(), 500u);
  EXPECT_TRUE(e->boxes.empty());
  EXPECT_EQ(std::count(e->kept.begin(), e->kept.end(), 1), 0);
  EXPECT_EQ(std::count(e->box.begin(), e->box.end(), -1), 500);
}

TEST_F(SpaceViewTest, RejectsABadLimitAndAForeignConstrainedSpace) {
  EXPECT_EQ(MakeSpaceView(space_, &cs_, 0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeSpaceView(space_, &cs_, kMaxSpaceViewLimit + 1).status().code(), absl::StatusCode::kInvalidArgument);
  const LimbSpace other = SyntheticSpace({.counts = {10, 10}, .seed = 3});
  EXPECT_EQ(MakeSpaceView(other, &cs_, 100).status().code(), absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace gaga
