#include "core/organize.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/core/synthetic_space.h"

namespace gaga {
namespace {

// GaitTiming is closed-form double arithmetic: a few ulps of 1e2 cm.
constexpr double kTimingTolCm = 1e-9;
// RMS offsets are stored as float32: relative 2^-24, absolute ~1e-8 rad here.
constexpr double kRmsTolRad = 1e-7;

// ---- Independent reference of §5-§7 by brute force.
struct Reference {
  double min[3], max[3], box, shift;
  int n[3];
  int swing_boxes, dual_slices;
  std::map<uint32_t, uint32_t> sibling;  // constrained sample -> sibling
  std::map<uint32_t, double> rms;        // constrained sample -> RMS offset (rad)
};

// Box coordinate of a position inside the grid (the AABB max belongs to the
// last box), or -1 when it lies outside the grid.
int BoxCoord(double v, double lo, double box, int n) {
  const double c = std::floor((v - lo) / box);
  if (c == n && v <= lo + n * box) return n - 1;
  if (c < 0 || c >= n) return -1;
  return static_cast<int>(c);
}

Reference BruteForce(const LimbSpace& space, double duty, double step_cm, double tol_deg, double width_cm, int boxes) {
  Reference r;
  const int64_t n = space.size();
  for (int a = 0; a < 3; ++a) {
    r.min[a] = std::numeric_limits<double>::infinity();
    r.max[a] = -std::numeric_limits<double>::infinity();
  }
  r.shift = width_cm >= 0 ? -width_cm / 2 - space.neutral_foot_x_cm : 0.0;
  std::vector<double> px(n), py(n), pz(n);
  for (int64_t s = 0; s < n; ++s) {
    px[s] = static_cast<double>(space.positions_cm[3 * s]) + r.shift;
    py[s] = space.positions_cm[3 * s + 1];
    pz[s] = space.positions_cm[3 * s + 2];
    const double p[3] = {px[s], py[s], pz[s]};
    for (int a = 0; a < 3; ++a) {
      r.min[a] = std::min(r.min[a], p[a]);
      r.max[a] = std::max(r.max[a], p[a]);
    }
  }
  r.box = (r.max[2] - r.min[2]) / boxes;
  r.n[2] = boxes;
  for (int a = 0; a < 2; ++a) r.n[a] = std::max(1, static_cast<int>(std::ceil((r.max[a] - r.min[a]) / r.box)));
  const double S = step_cm / duty, D = step_cm - S / 2;
  r.swing_boxes = static_cast<int>(std::lround((step_cm - D) / r.box));
  r.dual_slices = static_cast<int>(std::lround(D / r.box));
  const double eps = tol_deg * std::numbers::pi / 180;
  for (int64_t s = 0; s < n; ++s) {
    // Target box: the box of the mirrored position -x, same vertical box,
    // swing_boxes forward.
    const int tx = BoxCoord(-px[s], r.min[0], r.box, r.n[0]);
    const int ty = BoxCoord(py[s], r.min[1], r.box, r.n[1]);
    const int tz0 = BoxCoord(pz[s], r.min[2], r.box, r.n[2]);
    if (tx < 0 || ty < 0 || tz0 < 0) continue;
    const int tz = tz0 + r.swing_boxes;
    if (tz >= r.n[2]) continue;
    double best = std::numeric_limits<double>::infinity();
    int64_t best_t = -1;
    for (int64_t t = 0; t < n; ++t) {  // every sample; keep those in the target box
      if (BoxCoord(px[t], r.min[0], r.box, r.n[0]) != tx || BoxCoord(py[t], r.min[1], r.box, r.n[1]) != ty ||
          BoxCoord(pz[t], r.min[2], r.box, r.n[2]) != tz) {
        continue;
      }
      const float* a = &space.angles_rad[3 * s];
      const float* b = &space.angles_rad[3 * t];
      const double dp = static_cast<double>(a[0]) - b[0];
      const double dy = static_cast<double>(a[1]) + b[1];
      const double dr = static_cast<double>(a[2]) + b[2];
      const double d = std::sqrt((dp * dp + dy * dy + dr * dr) / 3);
      if (d < best) {
        best = d;
        best_t = t;
      }
    }
    if (best_t >= 0 && best < eps) {
      r.sibling[static_cast<uint32_t>(s)] = static_cast<uint32_t>(best_t);
      r.rms[static_cast<uint32_t>(s)] = best;
    }
  }
  return r;
}

// Compares OrganizeSpace against the brute force for one parameter set.
void ExpectMatchesBruteForce(const LimbSpace& space, const OrganizeParams& p) {
  ConstrainedSpace cs;
  const absl::Status st = OrganizeSpace(space, p, &cs);
  ASSERT_TRUE(st.ok()) << st;
  const Reference ref = BruteForce(space, p.duty_factor, p.step_length_cm, p.tolerance_deg, p.step_width_cm, p.box_count);

  // The box grid.
  EXPECT_DOUBLE_EQ(cs.grid.box_cm, ref.box);
  EXPECT_DOUBLE_EQ(cs.grid.shift_x_cm, ref.shift);
  EXPECT_EQ(cs.grid.nx, ref.n[0]);
  EXPECT_EQ(cs.grid.ny, ref.n[1]);
  EXPECT_EQ(cs.grid.nz, ref.n[2]);
  for (int a = 0; a < 3; ++a) {
    EXPECT_DOUBLE_EQ(cs.grid.min_cm[a], ref.min[a]) << a;
    EXPECT_DOUBLE_EQ(cs.grid.max_cm[a], ref.max[a]) << a;
  }
  EXPECT_EQ(cs.swing_boxes, ref.swing_boxes);
  EXPECT_EQ(cs.dual_support_slices, ref.dual_slices);
  EXPECT_EQ(cs.explored_count, space.size());

  // The fixture must be discriminating: a real fraction of samples pruned and
  // a real fraction kept.
  const double kept = static_cast<double>(ref.sibling.size()) / static_cast<double>(space.size());
  EXPECT_GT(kept, 0.15);
  EXPECT_LT(kept, 0.85);

  // Constrained samples and siblings: exactly the brute force's.
  ASSERT_EQ(cs.samples.size(), cs.siblings.size());
  ASSERT_EQ(cs.samples.size(), cs.sibling_rms_rad.size());
  EXPECT_TRUE(std::is_sorted(cs.samples.begin(), cs.samples.end()));
  EXPECT_EQ(cs.samples.size(), ref.sibling.size());
  int64_t wrong = 0;
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    auto it = ref.sibling.find(cs.samples[i]);
    if (it == ref.sibling.end()) {
      ADD_FAILURE() << "sample " << cs.samples[i] << " has no sibling in the brute force";
      if (++wrong > 5) return;
      continue;
    }
    if (it->second != cs.siblings[i]) {
      ADD_FAILURE() << "sample " << cs.samples[i] << ": sibling " << cs.siblings[i] << ", brute force " << it->second;
      if (++wrong > 5) return;
    }
    EXPECT_NEAR(cs.sibling_rms_rad[i], ref.rms.at(cs.samples[i]), kRmsTolRad);
  }

  // Back data (§7): positions into samples whose z <= max_z - L.
  std::vector<uint32_t> back;
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    if (space.positions_cm[3 * static_cast<size_t>(cs.samples[i]) + 2] <= ref.max[2] - p.step_length_cm) {
      back.push_back(static_cast<uint32_t>(i));
    }
  }
  std::vector<uint32_t> got_back = cs.back;
  std::sort(got_back.begin(), got_back.end());
  EXPECT_EQ(got_back, back);
  EXPECT_FALSE(back.empty());
  EXPECT_LT(back.size(), cs.samples.size());  // the front L of the space is excluded

  // Slice data: every constrained sample exactly once, grouped by forward box.
  ASSERT_EQ(cs.slice_start.size(), static_cast<size_t>(ref.n[2]) + 1);
  EXPECT_EQ(cs.slice_start.front(), 0u);
  EXPECT_EQ(cs.slice_start.back(), cs.samples.size());
  ASSERT_EQ(cs.slice_items.size(), cs.samples.size());
  std::vector<std::set<uint32_t>> want(ref.n[2]);
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    const int iz = BoxCoord(space.positions_cm[3 * static_cast<size_t>(cs.samples[i]) + 2], ref.min[2], ref.box, ref.n[2]);
    want[iz].insert(static_cast<uint32_t>(i));
  }
  int64_t max_slice = 0;
  for (int z = 0; z < ref.n[2]; ++z) {
    std::set<uint32_t> got(cs.slice_items.begin() + cs.slice_start[z], cs.slice_items.begin() + cs.slice_start[z + 1]);
    EXPECT_EQ(got.size(), cs.slice_start[z + 1] - cs.slice_start[z]) << "duplicate items in slice " << z;
    EXPECT_EQ(got, want[z]) << "slice " << z;
    max_slice = std::max<int64_t>(max_slice, static_cast<int64_t>(want[z].size()));
  }
  EXPECT_EQ(cs.MaxSliceCount(), max_slice);
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    EXPECT_EQ(cs.SliceOf(space, cs.samples[i]),
              BoxCoord(space.positions_cm[3 * static_cast<size_t>(cs.samples[i]) + 2], ref.min[2], ref.box, ref.n[2]));
  }

  // Visual summary (§5): per box, the smallest RMS orientation change among
  // all explored samples in it; NaN for an empty box.
  std::vector<double> box_min(static_cast<size_t>(ref.n[0]) * ref.n[1] * ref.n[2], std::numeric_limits<double>::infinity());
  for (int64_t s = 0; s < space.size(); ++s) {
    const int ix = BoxCoord(static_cast<double>(space.positions_cm[3 * s]) + ref.shift, ref.min[0], ref.box, ref.n[0]);
    const int iy = BoxCoord(space.positions_cm[3 * s + 1], ref.min[1], ref.box, ref.n[1]);
    const int iz = BoxCoord(space.positions_cm[3 * s + 2], ref.min[2], ref.box, ref.n[2]);
    const float* a = &space.angles_rad[3 * s];
    const double rms = std::sqrt((double{a[0]} * a[0] + double{a[1]} * a[1] + double{a[2]} * a[2]) / 3);
    double& m = box_min[(static_cast<size_t>(iz) * ref.n[1] + iy) * ref.n[0] + ix];
    m = std::min(m, rms);
  }
  ASSERT_EQ(cs.box_min_rms_rad.size(), box_min.size());
  for (size_t b = 0; b < box_min.size(); ++b) {
    if (std::isinf(box_min[b])) {
      EXPECT_TRUE(std::isnan(cs.box_min_rms_rad[b])) << b;
    } else {
      EXPECT_NEAR(cs.box_min_rms_rad[b], box_min[b], kRmsTolRad) << b;
    }
  }
}

TEST(GaitTiming, FollowsTheStrideAndDualSupportFormulas) {
  for (double beta : {0.55, 0.6, 0.75, 0.9}) {
    for (double L : {10.0, 33.3, 120.0}) {
      const GaitTiming t = GaitTiming::Make(beta, L);
      const double S = L / beta;
      EXPECT_EQ(t.duty_factor, beta);
      EXPECT_EQ(t.step_length_cm, L);
      EXPECT_NEAR(t.stride_cm, S, kTimingTolCm);
      EXPECT_NEAR(t.dual_support_cm, L - S / 2, kTimingTolCm);
      EXPECT_NEAR(t.swing_cm, S / 2, kTimingTolCm);  // RD -> RLD = L - D
      // Events (§6): RD -> RLU is D = (beta - 0.5) S of travel.
      EXPECT_NEAR(t.dual_support_cm, (beta - 0.5) * S, kTimingTolCm);
      EXPECT_GT(t.dual_support_cm, 0);
    }
  }
}

TEST(OrganizeSpace, SiblingsBackAndSlicesMatchBruteForce) {
  const LimbSpace space = SyntheticSpace({});
  ASSERT_EQ(space.size(), 12000);
  ExpectMatchesBruteForce(space, SyntheticOrganizeParams());
}

TEST(OrganizeSpace, MatchesBruteForceWithAStepWidthShift) {
  const LimbSpace space = SyntheticSpace({.counts = {60, 100}, .seed = 7});
  OrganizeParams p = SyntheticOrganizeParams();
  p.step_width_cm = 9;  // every sample shifts by -4.5 - (-6) = +1.5 cm
  p.duty_factor = 0.8;
  p.tolerance_deg = 2.2;
  p.box_count = 15;
  ExpectMatchesBruteForce(space, p);
}

TEST(OrganizeSpace, MatchesBruteForceWithOneThread) {
  const LimbSpace space = SyntheticSpace({.counts = {50, 80}, .max_angle_rad = 0.08, .seed = 99});
  OrganizeParams p = SyntheticOrganizeParams();
  p.threads = 1;
  p.tolerance_deg = 1.0;
  ExpectMatchesBruteForce(space, p);
}

TEST(OrganizeSpace, SiblingIsMirroredForwardAndWithinTolerance) {
  // Direct checks of §7 on the library's own output, pair by pair.
  const LimbSpace space = SyntheticSpace({});
  const OrganizeParams p = SyntheticOrganizeParams();
  ConstrainedSpace cs;
  ASSERT_TRUE(OrganizeSpace(space, p, &cs).ok());
  ASSERT_FALSE(cs.samples.empty());
  const BoxGrid& g = cs.grid;
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    const float* a = &space.positions_cm[3 * static_cast<size_t>(cs.samples[i])];
    const float* b = &space.positions_cm[3 * static_cast<size_t>(cs.siblings[i])];
    EXPECT_EQ(g.Coord(2, b[2]), g.Coord(2, a[2]) + cs.swing_boxes);
    EXPECT_EQ(g.Coord(1, b[1]), g.Coord(1, a[1]));
    EXPECT_EQ(g.Coord(0, b[0] + g.shift_x_cm), g.Coord(0, -(a[0] + g.shift_x_cm)));
    const double d = MirroredRmsOffset(&space.angles_rad[3 * static_cast<size_t>(cs.samples[i])],
                                       &space.angles_rad[3 * static_cast<size_t>(cs.siblings[i])]);
    EXPECT_LT(d, cs.tolerance_rad);
    EXPECT_NEAR(cs.sibling_rms_rad[i], d, kRmsTolRad);
  }
}

TEST(OrganizeSpace, MirroredRmsOffsetFlipsYawAndRoll) {
  const float a[3] = {0.1f, 0.2f, -0.3f};
  const float mirror[3] = {0.1f, -0.2f, 0.3f};
  EXPECT_NEAR(MirroredRmsOffset(a, mirror), 0.0, 1e-12);
  const float b[3] = {0.4f, 0.2f, -0.3f};  // dp = -0.3, dy = 0.4, dr = -0.6
  const double want = std::sqrt((0.3 * 0.3 + 0.4 * 0.4 + 0.6 * 0.6) / 3);
  EXPECT_NEAR(MirroredRmsOffset(a, b), want, 1e-7);
}

TEST(OrganizeSpace, OneAndTwoThreadsGiveIdenticalResults) {
  // Large enough that the sibling search splits into several work chunks.
  const LimbSpace space = SyntheticSpace({.counts = {256, 400}, .seed = 3});  // 102400 samples
  OrganizeParams p = SyntheticOrganizeParams();
  p.box_count = 40;
  p.tolerance_deg = 1.0;
  ConstrainedSpace one, two;
  p.threads = 1;
  ASSERT_TRUE(OrganizeSpace(space, p, &one).ok());
  p.threads = 2;
  ASSERT_TRUE(OrganizeSpace(space, p, &two).ok());
  EXPECT_GT(one.samples.size(), 1000u);
  EXPECT_EQ(one.samples, two.samples);
  EXPECT_EQ(one.siblings, two.siblings);
  EXPECT_EQ(one.sibling_rms_rad, two.sibling_rms_rad);
  EXPECT_EQ(one.back, two.back);
  EXPECT_EQ(one.slice_start, two.slice_start);
  EXPECT_EQ(one.slice_items, two.slice_items);
  ASSERT_EQ(one.box_min_rms_rad.size(), two.box_min_rms_rad.size());
  for (size_t b = 0; b < one.box_min_rms_rad.size(); ++b) {
    const float x = one.box_min_rms_rad[b], y = two.box_min_rms_rad[b];
    EXPECT_TRUE((std::isnan(x) && std::isnan(y)) || x == y) << b;
  }
}

TEST(OrganizeSpace, FarTooLongStepIsFailedPreconditionNamingTheStepLength) {
  const LimbSpace space = SyntheticSpace({});
  OrganizeParams p = SyntheticOrganizeParams();
  p.step_length_cm = 1000;  // swing 770 cm across a 108 cm space: no sibling anywhere
  ConstrainedSpace cs;
  const absl::Status st = OrganizeSpace(space, p, &cs);
  EXPECT_EQ(st.code(), absl::StatusCode::kFailedPrecondition) << st;
  EXPECT_NE(st.message().find("organize.step_length"), std::string::npos) << st;
}

TEST(OrganizeSpace, OutOfRangeParametersAreInvalidArgumentNamingTheField) {
  const LimbSpace space = SyntheticSpace({});
  ConstrainedSpace cs;
  struct Case {
    const char* field;
    OrganizeParams p;
  };
  std::vector<Case> cases;
  OrganizeParams p = SyntheticOrganizeParams();
  p.duty_factor = 0.4;  // a run, not a walk
  cases.push_back({"organize.duty_factor", p});
  p = SyntheticOrganizeParams();
  p.duty_factor = 1.0;
  cases.push_back({"organize.duty_factor", p});
  p = SyntheticOrganizeParams();
  p.tolerance_deg = 0;
  cases.push_back({"organize.tolerance_deg", p});
  p = SyntheticOrganizeParams();
  p.step_length_cm = -3;
  cases.push_back({"organize.step_length", p});
  p = SyntheticOrganizeParams();
  p.box_count = 1;
  cases.push_back({"organize.box_count", p});
  for (const Case& c : cases) {
    const absl::Status st = OrganizeSpace(space, c.p, &cs);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << c.field << ": " << st;
    EXPECT_NE(st.message().find(c.field), std::string::npos) << st;
  }
}

TEST(OrganizeSpace, CancellationStopsTheStage) {
  const LimbSpace space = SyntheticSpace({});
  OrganizeParams p = SyntheticOrganizeParams();
  std::atomic<bool> cancel{true};
  p.control.cancelled = &cancel;
  ConstrainedSpace cs;
  EXPECT_EQ(OrganizeSpace(space, p, &cs).code(), absl::StatusCode::kCancelled);
}

// ---- Paths of the indexed search that random data rarely reach.

// A space from explicit rows {x, y, z, pitch, yaw, roll} (one FDOF, so the
// grid's sample count is the row count).
LimbSpace ExplicitSpace(const std::vector<std::array<float, 6>>& rows) {
  std::vector<double> values;
  const double last = static_cast<double>(rows.size() - 1);
  for (size_t k = 0; k < rows.size(); ++k) values.push_back(-1.0 + 2.0 * static_cast<double>(k) / last);
  absl::StatusOr<FdofGrid> grid = MakeFdofGrid({values}, "test");
  EXPECT_TRUE(grid.ok()) << grid.status();
  LimbSpace space;
  space.grid = *std::move(grid);
  for (const auto& r : rows) {
    space.positions_cm.insert(space.positions_cm.end(), r.begin(), r.begin() + 3);
    space.angles_rad.insert(space.angles_rad.end(), r.begin() + 3, r.end());
  }
  space.hip_height_cm = 1;
  return space;
}

TEST(OrganizeSpace, HandBuiltTiesSlicesAndBackFlags) {
  // Grid: z in [-5, 5] in 26 boxes of 10/26 cm; x in [-1, 1] (6 boxes), one
  // vertical box. L = 1.8 cm at duty 0.75: swing 1.2 cm = 3 boxes, dual
  // support 0.6 cm = 2 slices, back data z <= 5 - 1.8 = 3.2.
  const float q = 1.0f / 256, u = 1.0f / (1 << 20);  // angle lattice steps (exact in float)
  const float P = 26 * q, Y = 5 * q, R = -3 * q;      // the queries' orientation
  const float far = 0.6f;                            // orientation of the grid markers: matches nothing
  std::vector<std::array<float, 6>> rows = {
      {-1, 0, -5, far, far, far},     // 0: grid marker
      {1, 0.3f, 5, -far, -far, -far}, // 1: grid marker
      // Candidates (mirrored x = +0.5). Into Q0's target box (z box 15):
      {0.5f, 0.1f, 0.95f, P - 2 * u, -Y + 13 * q, -R},  // 2: float sum of squares ties with 3, farther in double
      {0.5f, 0.1f, 0.95f, P - u, -Y + 13 * q, -R},      // 3: the nearest: Q0's sibling
      {0.5f, 0.1f, 0.95f, P - u, -Y + 13 * q, -R},      // 4: exact tie with 3, higher index
      // Into Q1's and Q2's target box (z box 24):
      {0.5f, 0.1f, 4.4f, P + 3 * q / 4, -Y, -R},  // 5: Q1's sibling: exact tie with 6, lower index
      {0.5f, 0.1f, 4.4f, P - 3 * q / 4, -Y, -R},  // 6: same offset, lower pitch (scanned first)
      // Into Q4's target box (z box 18):
      {0.5f, 0.1f, 2.1f, P + 40 * q, -Y + q, -R},  // 7: Q4's sibling (far from the other queries' orientation)
      // Queries (x = -0.5):
      {-0.5f, 0.1f, 0.0f, P, Y, R},  // 8: Q0; z = 0 is box 12 by (z - min) * (1 / box) but slice 13 by Coord's division
      {-0.5f, 0.1f, 3.1f, P, Y, R},  // 9: Q1, back data
      {-0.5f, 0.1f, 3.3f, P, Y, R},  // 10: Q2, same box as Q1 but in front of the back limit
      {-0.5f, 0.1f, 0.9f, P + 40 * q, Y, R},  // 11: Q4, slice 15 = Q0's slice + 2: an RLU for Q0
  };
  const LimbSpace space = ExplicitSpace(rows);
  // The fixture's premises.
  const double box = 10.0 / 26;
  ASSERT_EQ(static_cast<int>(std::floor((0.0 - -5.0) * (1.0 / box))), 12);
  ASSERT_EQ(static_cast<int>(std::floor((0.0 - -5.0) / box)), 13);
  auto rms = [&](int a, int b) { return MirroredRmsOffset(&space.angles_rad[3 * a], &space.angles_rad[3 * b]); };
  ASSERT_LT(rms(8, 3), rms(8, 2));
  ASSERT_EQ(rms(8, 3), rms(8, 4));
  {
    const float* a = &space.angles_rad[3 * 8];
    auto squares_f = [&](int b) {
      const float* c = &space.angles_rad[3 * b];
      const float dp = a[0] - c[0], dy = a[1] + c[1], dr = a[2] + c[2];
      return dp * dp + dy * dy + dr * dr;
    };
    ASSERT_EQ(squares_f(2), squares_f(3));  // only the double rule tells 2 and 3 apart
  }
  ASSERT_EQ(rms(9, 5), rms(9, 6));

  for (int threads : {1, 2}) {
    OrganizeParams p;
    p.duty_factor = 0.75;
    p.step_length_cm = 1.8;
    p.tolerance_deg = 2;
    p.box_count = 26;
    p.threads = threads;
    ConstrainedSpace cs;
    const absl::Status st = OrganizeSpace(space, p, &cs);
    ASSERT_TRUE(st.ok()) << st;
    ASSERT_EQ(cs.grid.nx, 6);
    ASSERT_EQ(cs.grid.ny, 1);
    ASSERT_EQ(cs.swing_boxes, 3);
    ASSERT_EQ(cs.dual_support_slices, 2);
    EXPECT_EQ(cs.samples, (std::vector<uint32_t>{8, 9, 10, 11}));
    EXPECT_EQ(cs.siblings, (std::vector<uint32_t>{3, 5, 5, 7}));  // Q2 has Q1's candidates and orientation
    ASSERT_EQ(cs.sibling_rms_rad.size(), 4u);
    EXPECT_NEAR(cs.sibling_rms_rad[0], rms(8, 3), kRmsTolRad);
    // Back data: Q0, Q1 and Q4 (positions 0, 1, 3), not Q2.
    EXPECT_EQ(cs.back, (std::vector<uint32_t>{0, 1, 3}));
    // Slices by Coord: Q0 in 13 (not its box's 12), Q1 and Q2 in 21, Q4 in 15.
    std::vector<int> slice_of(4, -1);
    for (int z = 0; z < cs.grid.nz; ++z) {
      for (uint32_t k = cs.slice_start[z]; k < cs.slice_start[z + 1]; ++k) slice_of[cs.slice_items[k]] = z;
    }
    EXPECT_EQ(slice_of, (std::vector<int>{13, 21, 21, 15}));
    for (size_t i = 0; i < cs.samples.size(); ++i) EXPECT_EQ(slice_of[i], cs.SliceOf(space, cs.samples[i])) << i;
  }
}

TEST(OrganizeSpace, MatchesBruteForceOnALatticeWithManyExactTies) {
  // Angles on a lattice of 1/128 rad: many candidates of a query share its
  // nearest RMS offset exactly, so the lower-index rule decides (and every
  // difference of two angles is exact in float and double alike).
  LimbSpace space = SyntheticSpace({.counts = {60, 100}, .max_angle_rad = 0.06, .seed = 41});
  for (float& a : space.angles_rad) a = std::round(a * 128) / 128;
  OrganizeParams p = SyntheticOrganizeParams();
  p.tolerance_deg = 1.6;
  ExpectMatchesBruteForce(space, p);
  // The fixture has ties: some query with two candidates at its smallest offset.
  ConstrainedSpace cs;
  ASSERT_TRUE(OrganizeSpace(space, p, &cs).ok());
  int64_t tied = 0;
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    const float* a = &space.angles_rad[3 * static_cast<size_t>(cs.samples[i])];
    const float* b = &space.angles_rad[3 * static_cast<size_t>(cs.siblings[i])];
    for (int64_t t = 0; t < space.size(); ++t) {
      if (t == cs.siblings[i]) continue;
      const float* c = &space.angles_rad[3 * t];
      if (MirroredRmsOffset(a, c) == MirroredRmsOffset(a, b) &&
          cs.grid.Coord(2, space.positions_cm[3 * t + 2]) ==
              cs.grid.Coord(2, space.positions_cm[3 * static_cast<size_t>(cs.siblings[i]) + 2]) &&
          cs.grid.Coord(0, space.positions_cm[3 * t]) ==
              cs.grid.Coord(0, space.positions_cm[3 * static_cast<size_t>(cs.siblings[i])]) &&
          cs.grid.Coord(1, space.positions_cm[3 * t + 1]) ==
              cs.grid.Coord(1, space.positions_cm[3 * static_cast<size_t>(cs.siblings[i]) + 1])) {
        ++tied;
        EXPECT_GT(t, cs.siblings[i]) << "a tie must go to the lower sample index";
      }
    }
  }
  EXPECT_GT(tied, 20);
}

TEST(OrganizeSpace, MatchesBruteForceWhenMostTargetBoxesAreEmpty) {
  // Few samples in many boxes: most queries' target boxes are empty or lie
  // outside the grid, and many boxes hold a single sample.
  const LimbSpace space = SyntheticSpace({.counts = {40, 50}, .max_angle_rad = 0.05, .seed = 5});
  OrganizeParams p = SyntheticOrganizeParams();
  p.box_count = 40;       // box 2.7 cm: about 1300 boxes for 2000 samples
  p.tolerance_deg = 2.5;  // wide enough to keep a fraction
  ExpectMatchesBruteForce(space, p);
}

}  // namespace
}  // namespace gaga
