// Explore Trunk Space, the PoseIndex and the trunk constraint (§11), each
// against an independent computation: the analytic arc of a uniformly bent
// column, a brute-force scan over every indexed pose, and a brute-force
// pairing over every (hind sample, trunk sample, fore sample) of a small
// synthetic quadruped.
#include "core/pose_tree.h"
#include "core/trunk.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <numeric>
#include <random>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "core/pipeline.h"
#include "tests/core/quad_fixture.h"
#include "tests/core/reference_math.h"

namespace gaga {
namespace {

using testing_quad::Organize;
using testing_quad::OrganizedQuadruped;

// A few dozen double products: round-off stays far below this.
constexpr double kExactTol = 1e-9;
// ApplyTrunkConstraint's fore phase indexes every prediction at once while
// kept hind samples x trunk samples <= this (core/trunk.h); above it, it
// indexes them in batches of trunk samples. The tests below exercise both
// sides, and small batch bounds.
constexpr int64_t kFewPredictions = kTrunkPredictionBatch;

// ---- Independent rotations, written out entry by entry.
struct R3 {
  double m[3][3];
};
R3 Rx(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return {{{1, 0, 0}, {0, c, -s}, {0, s, c}}};
}
R3 Ry(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return {{{c, 0, s}, {0, 1, 0}, {-s, 0, c}}};
}
R3 Mul3(const R3& a, const R3& b) {
  R3 c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) c.m[i][j] += a.m[i][k] * b.m[k][j];
  return c;
}
R3 Tr(const R3& a) {
  R3 t{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) t.m[i][j] = a.m[j][i];
  return t;
}
std::array<double, 3> Apply(const R3& a, const std::array<double, 3>& v) {
  std::array<double, 3> out{};
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) out[i] += a.m[i][k] * v[k];
  return out;
}

void ExpectRotationNear(const Mat3& got, const R3& want, double tol, const std::string& what) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(got(i, j), want.m[i][j], tol) << what << " R(" << i << "," << j << ")";
}
void ExpectVecNear(const Vec3& got, const std::array<double, 3>& want, double tol, const std::string& what) {
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(got[k], want[k], tol) << what << " component " << k;
}

Trunk MakeTrunk(int n, double length, double ml, double dv) {
  Trunk t;
  t.vertebra_count = n;
  t.length_cm = length;
  t.mediolateral_deg = ml;
  t.dorsoventral_deg = dv;
  return t;
}

// ---- Explore Trunk Space

TEST(ExploreTrunk, TheNeutralSampleJoinsTheTwoNeutralRoots) {
  const Trunk trunk = MakeTrunk(4, 70, 3, 4);
  // Fore root higher, equal, lower than the hind root.
  for (const auto& [hind_h, fore_h] : std::vector<std::pair<double, double>>{{50, 58}, {60, 60}, {90, 72.5}}) {
    SCOPED_TRACE(::testing::Message() << "hind " << hind_h << " fore " << fore_h);
    TrunkSpace t;
    ASSERT_TRUE(ExploreTrunk(trunk, hind_h, fore_h, {5, 5}, &t).ok());
    EXPECT_NEAR(Norm(t.p_HF0_cm), trunk.length_cm, kExactTol);
    EXPECT_NEAR(t.p_HF0_cm.y, fore_h - hind_h, kExactTol);
    EXPECT_EQ(t.p_HF0_cm.x, 0.0);
    EXPECT_GT(t.p_HF0_cm.z, 0.0);  // the fore root is ahead
    // The middle sample of an odd grid is the unbent trunk.
    ASSERT_EQ(t.ml_value[2], 0.0);
    ASSERT_EQ(t.dv_value[2], 0.0);
    const Transform& X = t.X_HF[2 * 5 + 2];
    ExpectRotationNear(X.R, Rx(0), kExactTol, "neutral");
    ExpectVecNear(X.p, {t.p_HF0_cm.x, t.p_HF0_cm.y, t.p_HF0_cm.z}, kExactTol, "neutral");
    // A hind body frame standing at the neutral root height predicts the fore
    // body frame at the fore neutral root height, unrotated.
    const Transform H{Mat3::Identity(), {0, hind_h, -12}};
    const Transform F = H * X;
    ExpectVecNear(F.p, {0, fore_h, -12 + t.p_HF0_cm.z}, kExactTol, "fore root");
  }
}

// The neutral samples of the explored synthetic limbs: the hind one moved by
// the neutral trunk lands on the fore one (x, y and orientation; z is free).
TEST(ExploreTrunk, TheNeutralTrunkConnectsTheExploredNeutralPoses) {
  const OrganizedQuadruped q = Organize(10);
  ASSERT_TRUE(q.ok);
  TrunkSpace t;
  ASSERT_TRUE(RunExploreTrunkStage(q.model, q.hind, q.fore, {3, 3}, &t).ok());
  auto neutral_sample = [](const LimbSpace& s) {
    int64_t index = 0;
    for (int i = 0; i < s.grid.FdofCount(); ++i) {
      const auto& v = s.grid.values[i];
      const auto it = std::find(v.begin(), v.end(), 0.0);
      EXPECT_NE(it, v.end()) << "FDOF " << i << " has no neutral sample";
      index += (it - v.begin()) * s.grid.strides[i];
    }
    return static_cast<uint32_t>(index);
  };
  const Transform H = SamplePose(q.hind, neutral_sample(q.hind));
  const Transform F = SamplePose(q.fore, neutral_sample(q.fore));
  EXPECT_NEAR(H.p.y, q.hind.hip_height_cm, 1e-3);
  EXPECT_NEAR(F.p.y, q.fore.hip_height_cm, 1e-3);
  const Transform P = H * t.X_HF[1 * 3 + 1];
  EXPECT_NEAR(P.p.x, F.p.x, 1e-3);
  EXPECT_NEAR(P.p.y, F.p.y, 1e-3);
  EXPECT_TRUE(TrunkPosesMatch(P, F, {1e-3, 1e-3}));
  // A bent trunk does not (the pose rule is not vacuous at this tolerance).
  EXPECT_FALSE(TrunkPosesMatch(H * t.X_HF[0], F, {1e-3, 1e-3}));
}

// Sign convention, derived from TrunkTransform: a vertebral joint turns by
// RotationFromEuler(w * dv, u * ml, 0) = Ry(u ml) Rx(w dv) and then steps
// L/n along its local z. With equal root heights and a pure dorsoventral bend
// theta, joint i's segment points along Rx(i theta) e_z = (0, -sin, cos)(i
// theta): a positive w bends the column downwards, the end position is
// (L/n) sum_{i=1..n} (0, -sin(i theta), cos(i theta)) and the end frame is
// Rx(n theta). With unequal heights the column starts inclined by
// alpha = -asin(dh / L) about x, so every angle is shifted by alpha and the
// end frame (Rx(alpha) Rx(n theta) Rx(-alpha)) is still Rx(n theta).
TEST(TrunkTransform, DorsoventralBendFollowsTheAnalyticArc) {
  for (int n : {1, 4, 7}) {
    for (double dh : {0.0, 9.0, -14.0}) {
      for (double w : {0.7, -1.0, 0.25}) {
        SCOPED_TRACE(::testing::Message() << "n " << n << " dh " << dh << " w " << w);
        const Trunk trunk = MakeTrunk(n, 60, 3, 5);
        TrunkSpace t;
        ASSERT_TRUE(ExploreTrunk(trunk, 40, 40 + dh, {1, 1}, &t).ok());
        const double theta = w * trunk.dorsoventral_deg * std::numbers::pi / 180;
        const double alpha = -std::asin(dh / trunk.length_cm);
        std::array<double, 3> p{0, 0, 0};
        for (int i = 1; i <= n; ++i) {
          p[1] += trunk.length_cm / n * -std::sin(i * theta + alpha);
          p[2] += trunk.length_cm / n * std::cos(i * theta + alpha);
        }
        const Transform X = TrunkTransform(trunk, t.p_HF0_cm, 0.0, w);
        ExpectVecNear(X.p, p, kExactTol, "end position");
        ExpectRotationNear(X.R, Rx(n * theta), kExactTol, "end frame");
        // Downwards for a positive bend (relative to the straight column).
        if (w > 0) {
          EXPECT_LT(X.p.y, t.p_HF0_cm.y);
        }
      }
    }
  }
}

// Mediolateral: each joint turns by Ry(phi), so with equal heights the
// segments point along (sin, 0, cos)(i phi): the end is at
// (L/n) sum (sin(i phi), 0, cos(i phi)) with frame Ry(n phi); an inclined
// column bends about its own vertical axis: Rx(alpha) (.) Rx(alpha)^T.
TEST(TrunkTransform, MediolateralBendFollowsTheAnalyticArc) {
  for (int n : {1, 4, 7}) {
    for (double dh : {0.0, 9.0, -14.0}) {
      for (double u : {0.6, -1.0}) {
        SCOPED_TRACE(::testing::Message() << "n " << n << " dh " << dh << " u " << u);
        const Trunk trunk = MakeTrunk(n, 60, 3, 5);
        TrunkSpace t;
        ASSERT_TRUE(ExploreTrunk(trunk, 40, 40 + dh, {1, 1}, &t).ok());
        const double phi = u * trunk.mediolateral_deg * std::numbers::pi / 180;
        const double alpha = -std::asin(dh / trunk.length_cm);
        std::array<double, 3> p{0, 0, 0};
        for (int i = 1; i <= n; ++i) {
          p[0] += trunk.length_cm / n * std::sin(i * phi);
          p[2] += trunk.length_cm / n * std::cos(i * phi);
        }
        const R3 inc = Rx(alpha);
        const Transform X = TrunkTransform(trunk, t.p_HF0_cm, u, 0.0);
        ExpectVecNear(X.p, Apply(inc, p), kExactTol, "end position");
        ExpectRotationNear(X.R, Mul3(inc, Mul3(Ry(n * phi), Tr(inc))), kExactTol, "end frame");
        EXPECT_NEAR(X.p.y, t.p_HF0_cm.y * (p[2] / trunk.length_cm), kExactTol);
      }
    }
  }
}

// Both bends at once, against the chain composed with the independent 4x4
// matrices of reference_math.h (Rz Ry Rx, then the segment).
TEST(TrunkTransform, CombinedBendMatchesTheComposedChain) {
  const Trunk trunk = MakeTrunk(5, 80, 3, 4);
  TrunkSpace t;
  ASSERT_TRUE(ExploreTrunk(trunk, 50, 57, {1, 1}, &t).ok());
  const double alpha_deg = -std::asin(7.0 / 80.0) * 180 / std::numbers::pi;
  for (const auto& [u, w] : std::vector<std::pair<double, double>>{{0.5, -0.8}, {-1, 1}, {0.3, 0.2}}) {
    namespace rm = refmath;
    rm::Mat4 X = rm::Rot({alpha_deg, 0, 0});
    const rm::Mat4 joint = rm::Mul(rm::Rot({w * trunk.dorsoventral_deg, u * trunk.mediolateral_deg, 0}),
                                   rm::Trans({0, 0, trunk.length_cm / trunk.vertebra_count}));
    for (int i = 0; i < trunk.vertebra_count; ++i) X = rm::Mul(X, joint);
    X = rm::Mul(X, rm::Rot({-alpha_deg, 0, 0}));
    const Transform got = TrunkTransform(trunk, t.p_HF0_cm, u, w);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(got.p[i], X[i][3], kExactTol) << "u " << u << " w " << w;
      for (int j = 0; j < 3; ++j) EXPECT_NEAR(got.R(i, j), X[i][j], kExactTol) << "u " << u << " w " << w;
    }
  }
}

TEST(ExploreTrunk, SamplesTheEvenGridMediolateralMajor) {
  const Trunk trunk = MakeTrunk(4, 70, 3, 4);
  TrunkSpace t;
  ASSERT_TRUE(ExploreTrunk(trunk, 50, 55, {7, 5}, &t).ok());
  ASSERT_EQ(t.size(), 35);
  ASSERT_EQ(t.X_HF.size(), 35u);
  EXPECT_EQ(t.vertebra_count, 4);
  EXPECT_EQ(t.length_cm, 70);
  double reach = 0;
  for (int i = 0; i < 7; ++i) {
    EXPECT_NEAR(t.ml_value[i], -1.0 + i / 3.0, 1e-15);
    for (int j = 0; j < 5; ++j) {
      EXPECT_NEAR(t.dv_value[j], -1.0 + j / 2.0, 1e-15);
      const Transform want = TrunkTransform(trunk, t.p_HF0_cm, -1.0 + i / 3.0, -1.0 + j / 2.0);
      const Transform& got = t.at({static_cast<uint32_t>(i * 5 + j)});
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(got.p[k], want.p[k], 1e-12);
      for (int m = 0; m < 9; ++m) EXPECT_NEAR(got.R.m[m], want.R.m[m], 1e-12);
      reach = std::max(reach, Norm(want.p));
    }
  }
  EXPECT_NEAR(t.max_reach_cm, reach, 1e-12);
  // Bending shortens the chord: the straight column reaches farthest.
  EXPECT_NEAR(t.max_reach_cm, 70, 1e-9);
  // A count of 1 samples only the unbent value.
  TrunkSpace one;
  ASSERT_TRUE(ExploreTrunk(trunk, 50, 55, {1, 3}, &one).ok());
  EXPECT_EQ(one.ml_value, std::vector<double>{0.0});
  EXPECT_EQ(one.dv_value, (std::vector<double>{-1.0, 0.0, 1.0}));
}

TEST(ExploreTrunk, BadInputNamesTheField) {
  const Trunk trunk = MakeTrunk(4, 70, 3, 4);
  TrunkSpace t;
  auto expect = [&](const absl::Status& s, const std::string& field) {
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_NE(s.message().find(field), std::string::npos) << s;
  };
  expect(ExploreTrunk(trunk, 50, 55, {0, 5}, &t), "quad.trunk_samples.mediolateral");
  expect(ExploreTrunk(trunk, 50, 55, {202, 5}, &t), "quad.trunk_samples.mediolateral");
  expect(ExploreTrunk(trunk, 50, 55, {5, 0}, &t), "quad.trunk_samples.dorsoventral");
  expect(ExploreTrunk(trunk, 50, 55, {5, 202}, &t), "quad.trunk_samples.dorsoventral");
  expect(ExploreTrunk(MakeTrunk(0, 70, 3, 4), 50, 55, {5, 5}, &t), "trunk.vertebra_count");
  // Shorter than the height difference of the roots.
  expect(ExploreTrunk(MakeTrunk(4, 10, 3, 4), 50, 65, {5, 5}, &t), "trunk.length_cm");
  expect(ExploreTrunk(MakeTrunk(4, 10, 3, 4), 65, 50, {5, 5}, &t), "trunk.length_cm");
  EXPECT_TRUE(ExploreTrunk(trunk, 50, 55, {201, 1}, &t).ok());
  Model biped = testing_quad::SyntheticQuadruped();
  biped.fore.reset();
  biped.trunk.reset();
  const absl::Status s = RunExploreTrunkStage(biped, LimbSpace{}, LimbSpace{}, {5, 5}, &t);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(s.message().find("model"), std::string::npos) << s;
}

// ---- PoseIndex

// Geodesic angle between two rotations, computed from the relative rotation's
// trace (independent of the index's float pre-test).
double AngleBetween(const Mat3& a, const Mat3& b) {
  const Mat3 rel = a.Transposed() * b;
  const double c = std::clamp((rel(0, 0) + rel(1, 1) + rel(2, 2) - 1) / 2, -1.0, 1.0);
  return std::acos(c);
}

struct RandomPoses {
  std::vector<Transform> items;
  std::vector<Transform> queries;
};

// Clusters of nearby poses (so queries have several matches) plus scattered
// ones. Queries: near an item (a small offset, or the item's exact pose), near
// a cluster centre, or anywhere.
RandomPoses MakeRandomPoses(uint64_t seed, int clusters, int per_cluster, int queries) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> pos(-12, 12), fwd(-80, 80), ang(-0.35, 0.35), jitter(-1, 1);
  auto pose = [&](double px, double py, double pz, double a, double b, double c) {
    return Transform{RotationFromEuler({a, b, c}), {px, py, pz}};
  };
  RandomPoses out;
  std::vector<std::array<double, 6>> centres, item_params;
  for (int c = 0; c < clusters; ++c) centres.push_back({pos(rng), pos(rng), fwd(rng), ang(rng), ang(rng), ang(rng)});
  for (int c = 0; c < clusters; ++c) {
    for (int k = 0; k < per_cluster; ++k) {
      const auto& z = centres[c];
      item_params.push_back({z[0] + 1.5 * jitter(rng), z[1] + 1.5 * jitter(rng), fwd(rng), z[3] + 0.05 * jitter(rng),
                             z[4] + 0.05 * jitter(rng), z[5] + 0.05 * jitter(rng)});
    }
  }
  for (int k = 0; k < clusters * per_cluster / 4; ++k)
    item_params.push_back({pos(rng), pos(rng), fwd(rng), ang(rng), ang(rng), ang(rng)});
  for (const auto& z : item_params) out.items.push_back(pose(z[0], z[1], z[2], z[3], z[4], z[5]));
  for (int k = 0; k < queries; ++k) {
    const auto& z = k % 4 < 2 ? item_params[rng() % item_params.size()] : centres[rng() % centres.size()];
    switch (k % 8) {
      case 0:  // exactly an item's pose (z differs: it is free)
        out.queries.push_back(pose(z[0], z[1], fwd(rng), z[3], z[4], z[5]));
        break;
      case 1:
      case 4:  // close to an item
        out.queries.push_back(pose(z[0] + 0.2 * jitter(rng), z[1] + 0.2 * jitter(rng), fwd(rng),
                                   z[3] + 0.004 * jitter(rng), z[4] + 0.004 * jitter(rng), z[5] + 0.004 * jitter(rng)));
        break;
      case 2:
      case 3:
      case 5:  // near a cluster centre
        out.queries.push_back(pose(z[0] + jitter(rng), z[1] + jitter(rng), fwd(rng), z[3] + 0.03 * jitter(rng),
                                   z[4] + 0.03 * jitter(rng), z[5] + 0.03 * jitter(rng)));
        break;
      default:  // anywhere
        out.queries.push_back(pose(pos(rng), pos(rng), fwd(rng), ang(rng), ang(rng), ang(rng)));
    }
  }
  return out;
}

TEST(PoseIndex, ForEachMatchFindsExactlyTheBruteForceMatches) {
  const RandomPoses rp = MakeRandomPoses(20261214, 120, 20, 600);
  std::vector<uint32_t> items(rp.items.size());
  // Item ids distinct from positions, to catch a mix-up of the two.
  for (size_t k = 0; k < items.size(); ++k) items[k] = static_cast<uint32_t>(3 * k + 7);
  const double build_r = 1.0, build_tol = 0.03;
  PoseIndex index;
  index.BuildFromPoses(rp.items, items, build_r, build_tol);
  ASSERT_EQ(index.size(), rp.items.size());
  // Query radii below, at and above the build radii (up to ten times), and
  // tolerances down to a fraction of a degree.
  const std::vector<std::pair<double, double>> radii = {{build_r, build_tol}, {0.4, 0.01}, {2.5, 0.08}, {10.0, 0.3},
                                                        {0.3, 0.2},           {4.0, 0.02}, {0.5, 2e-3}, {0.5, 2e-4}};
  int64_t all_with = 0, all_without = 0;
  for (const auto& radius_tolerance : radii) {
    const double r = radius_tolerance.first, tol = radius_tolerance.second;  // clang 14: a lambda cannot capture bindings
    SCOPED_TRACE(::testing::Message() << "radius " << r << " cm, tolerance " << tol << " rad");
    const TrunkMatch m{tol, r};
    int64_t with_match = 0, without = 0, total = 0;
    for (size_t q = 0; q < rp.queries.size(); ++q) {
      const Transform& X = rp.queries[q];
      std::set<uint32_t> brute;
      for (size_t k = 0; k < rp.items.size(); ++k)
        if (TrunkPosesMatch(X, rp.items[k], m)) brute.insert(items[k]);
      std::set<uint32_t> visited, confirmed;
      const bool finished = index.ForEachMatch(X, r, tol, [&](const PoseIndex::Entry& e) {
        EXPECT_TRUE(visited.insert(e.item).second) << "entry visited twice: " << e.item;
        const size_t k = (e.item - 7) / 3;
        // A visited entry passes the pre-test with only a small slack.
        EXPECT_LE(std::fabs(rp.items[k].p.x - X.p.x), r + 1e-2);
        EXPECT_LE(std::fabs(rp.items[k].p.y - X.p.y), r + 1e-2);
        EXPECT_LE(AngleBetween(rp.items[k].R, X.R), tol + 1e-3);
        if (TrunkPosesMatch(X, rp.items[k], m)) confirmed.insert(e.item);
        return true;
      });
      EXPECT_TRUE(finished);
      EXPECT_EQ(confirmed, brute) << "query " << q;
      (brute.empty() ? without : with_match) += 1;
      total += static_cast<int64_t>(brute.size());
    }
    EXPECT_GT(with_match, 20);
    all_with += with_match;
    all_without += without;
    if (r >= build_r) {
      EXPECT_GT(total, with_match);
    }  // some queries match several items
  }
  // Both outcomes occur, so the comparison is not vacuous.
  EXPECT_GT(all_with, 500);
  EXPECT_GT(all_without, 500);
}

// The tree's best match is the brute-force minimum (rank, item) over the
// exact matches, from an empty start and from a seed (a matching item, which
// Best may only lower), with many equal ranks so the item tie-break counts.
TEST(RankedPoseTree, BestIsTheBruteForceMinimumRankMatch) {
  const RandomPoses rp = MakeRandomPoses(20261216, 150, 20, 800);
  std::vector<uint32_t> items(rp.items.size());
  for (size_t k = 0; k < items.size(); ++k) items[k] = static_cast<uint32_t>(3 * k + 7);  // ids != positions
  std::vector<float> rank(3 * rp.items.size() + 7, -1.0f);
  std::mt19937_64 rng(5);
  for (uint32_t item : items) rank[item] = static_cast<float>(rng() % 40);  // about 90 items per rank
  std::vector<Transform> by_item(rank.size());
  for (size_t k = 0; k < items.size(); ++k) by_item[items[k]] = rp.items[k];
  RankedPoseTree tree;
  tree.Build(by_item, items, 1.0, 0.03, rank);
  ASSERT_EQ(tree.size(), rp.items.size());
  int64_t found = 0, empty = 0, seeded = 0;
  for (const TrunkMatch& m : {TrunkMatch{0.03, 1.0}, TrunkMatch{0.08, 2.5}, TrunkMatch{0.01, 0.4}, TrunkMatch{0.3, 10.0}}) {
    SCOPED_TRACE(::testing::Message() << "tolerance " << m.tolerance_rad << " rad, box " << m.box_cm << " cm");
    for (size_t q = 0; q < rp.queries.size(); ++q) {
      const Transform& X = rp.queries[q];
      uint32_t want = kNoSample, any = kNoSample;
      for (size_t k = 0; k < items.size(); ++k) {
        if (!TrunkPosesMatch(X, rp.items[k], m)) continue;
        const uint32_t it = items[k];
        if (want == kNoSample || rank[it] < rank[want] || (rank[it] == rank[want] && it < want)) want = it;
        any = it;  // some matching item: the last one
      }
      const RankedPoseTree::Rule rule(m);
      const RankedPoseTree::Query query(X, rule);
      uint32_t best = kNoSample;
      float best_rank = std::numeric_limits<float>::infinity();
      tree.Best(query, &best, &best_rank);
      EXPECT_EQ(best, want) << "query " << q;
      if (want == kNoSample) {
        EXPECT_EQ(best_rank, std::numeric_limits<float>::infinity());
        ++empty;
        continue;
      }
      ++found;
      EXPECT_EQ(best_rank, rank[want]);
      // Seeded with a matching item: the same answer.
      uint32_t from_seed = any;
      float seed_rank = rank[any];
      tree.Best(query, &from_seed, &seed_rank);
      EXPECT_EQ(from_seed, want) << "query " << q << " seeded with " << any;
      seeded += any != want;
    }
  }
  EXPECT_GT(found, 800);
  EXPECT_GT(empty, 400);
  EXPECT_GT(seeded, 200);  // seeds that were not already the answer
}

TEST(PoseIndex, TheMatchRuleIsTheGeodesicAngleAndTheXyBox) {
  const Transform a{RotationFromEuler({0.1, -0.2, 0.05}), {1, 2, 3}};
  const Mat3 turn = RotationFromEuler({0.0, 0.0, 0.02});  // 0.02 rad about z
  Transform b{a.R * turn, {1.9, 1.2, -400}};              // z far away: ignored
  EXPECT_NEAR(AngleBetween(a.R, b.R), 0.02, 1e-12);
  EXPECT_TRUE(TrunkPosesMatch(a, b, {0.021, 1.0}));
  EXPECT_TRUE(TrunkPosesMatch(b, a, {0.021, 1.0}));
  EXPECT_FALSE(TrunkPosesMatch(a, b, {0.019, 1.0}));
  EXPECT_FALSE(TrunkPosesMatch(a, b, {0.021, 0.85}));  // |dx| = 0.9
  b.p.x = 1;
  EXPECT_TRUE(TrunkPosesMatch(a, b, {0.021, 0.85}));  // |dy| = 0.8
  EXPECT_FALSE(TrunkPosesMatch(a, b, {0.021, 0.75}));
}

TEST(PoseIndex, VisitStopsWhenTheCallbackReturnsFalse) {
  const RandomPoses rp = MakeRandomPoses(7, 10, 30, 1);
  std::vector<uint32_t> items(rp.items.size());
  std::iota(items.begin(), items.end(), 0u);
  PoseIndex index;
  index.BuildFromPoses(rp.items, items, 2.0, 0.1);
  // A query on an item with wide radii meets many entries; stop at the third.
  int visits = 0;
  const bool finished =
      index.ForEachMatch(rp.items[0], 20.0, 1.0, [&](const PoseIndex::Entry&) { return ++visits < 3; });
  EXPECT_FALSE(finished);
  EXPECT_EQ(visits, 3);
  int all = 0;
  EXPECT_TRUE(index.ForEachMatch(rp.items[0], 20.0, 1.0, [&](const PoseIndex::Entry&) { return ++all > 0; }));
  EXPECT_GT(all, 3);
  PoseIndex empty;
  empty.BuildFromPoses({}, {}, 1.0, 0.1);
  EXPECT_EQ(empty.size(), 0u);
  EXPECT_TRUE(empty.ForEachMatch(rp.items[0], 1.0, 0.1, [](const PoseIndex::Entry&) { return false; }));
}

TEST(PoseIndex, CellsHoldEveryEntryOnceOrderedByRankThenItem) {
  const RandomPoses rp = MakeRandomPoses(99, 40, 25, 1);
  const size_t n = rp.items.size();
  std::vector<uint32_t> items(n);
  std::iota(items.begin(), items.end(), 0u);
  // Few distinct ranks, so ties (broken by item) occur within cells.
  std::vector<float> rank(n);
  std::mt19937 rng(5);
  for (float& r : rank) r = static_cast<float>(rng() % 4);
  const std::vector<const std::vector<float>*> ranks = {nullptr, &rank};
  for (const std::vector<float>* rk : ranks) {
    PoseIndex index;
    index.BuildFromPoses(rp.items, items, 1.0, 0.03, rk);
    std::vector<int> seen(n, 0);
    int64_t cells = 0, covered = 0, tied_pairs = 0;
    uint32_t last_end = 0;
    index.ForAllCells([&](int64_t cell, uint32_t begin, uint32_t end) {
      EXPECT_LT(cell, index.cell_count());
      EXPECT_EQ(begin, last_end);  // cells are contiguous and in order
      last_end = end;
      ++cells;
      for (uint32_t k = begin; k < end; ++k) {
        const PoseIndex::Entry& e = index.entries()[k];
        ++seen[e.item];
        ++covered;
        if (k + 1 < end) {
          const PoseIndex::Entry& f = index.entries()[k + 1];
          if (rk) {
            EXPECT_TRUE(rank[e.item] < rank[f.item] || (rank[e.item] == rank[f.item] && e.item < f.item));
            tied_pairs += rank[e.item] == rank[f.item];
          } else {
            EXPECT_LT(e.item, f.item);
          }
        }
      }
    });
    EXPECT_EQ(covered, static_cast<int64_t>(n));
    EXPECT_EQ(last_end, n);
    EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), static_cast<int64_t>(n));
    EXPECT_GT(cells, 10);
    if (rk) {
      EXPECT_GT(tied_pairs, 0);
    }
  }
}

// Build() indexes the samples' BodyPoses: the lateral shift included.
TEST(PoseIndex, BuildIndexesTheBodyPosesOfTheGivenItems) {
  OrganizedQuadruped q = Organize(10);
  ASSERT_TRUE(q.ok);
  ConstrainedSpace cs = q.hind_cs;
  cs.grid.shift_x_cm = 3.5;  // as a step width would
  std::vector<uint32_t> items;
  for (uint32_t i = 0; i < cs.samples.size(); i += 3) items.push_back(i);
  PoseIndex index;
  index.Build(q.hind, cs, items, cs.grid.box_cm, 2 * kDegToRad);
  ASSERT_EQ(index.size(), items.size());
  for (const PoseIndex::Entry& e : index.entries()) {
    ASSERT_EQ(e.item % 3, 0u);
    const Transform X = BodyPose(q.hind, cs, cs.samples[e.item]);
    const Transform S = SamplePose(q.hind, cs.samples[e.item]);
    EXPECT_DOUBLE_EQ(X.p.x, S.p.x + 3.5);
    EXPECT_NEAR(e.v[0], X.p.x, 1e-4);
    EXPECT_NEAR(e.v[1], X.p.y, 1e-4);
    EXPECT_NEAR(e.v[2], X.R(0, 2), 1e-6);  // forward axis x
    EXPECT_NEAR(e.v[3], X.R(1, 2), 1e-6);  // forward axis y
    EXPECT_NEAR(e.v[4], X.R(0, 1), 1e-6);  // up axis x
    for (int m = 0; m < 9; ++m) EXPECT_NEAR(e.R[m], X.R.m[m], 1e-6);
    // And each one is found by a query on its own pose.
    bool found = false;
    index.ForEachMatch(X, 1e-3, 1e-4, [&](const PoseIndex::Entry& f) { return !(found = f.item == e.item); });
    EXPECT_TRUE(found) << e.item;
  }
}

// ---- The trunk constraint against a brute-force pairing.

struct Pairing {
  std::vector<uint8_t> hind, fore;  // indexed by position into samples
};

// Every (h, s, f): h is kept iff some s and f match, f iff some h and s do.
// Fore poses are sorted by x so each prediction tests only the fore samples
// within the box along x (a necessary condition of the rule).
Pairing BruteForcePairing(const LimbSpace& hind, const ConstrainedSpace& hcs, const LimbSpace& fore,
                          const ConstrainedSpace& fcs, const TrunkSpace& trunk, const TrunkMatch& m) {
  const size_t nh = hcs.samples.size(), nf = fcs.samples.size();
  std::vector<std::pair<double, uint32_t>> by_x(nf);
  std::vector<Transform> F(nf);
  for (size_t f = 0; f < nf; ++f) {
    F[f] = BodyPose(fore, fcs, fcs.samples[f]);
    by_x[f] = {F[f].p.x, static_cast<uint32_t>(f)};
  }
  std::sort(by_x.begin(), by_x.end());
  Pairing out{std::vector<uint8_t>(nh, 0), std::vector<uint8_t>(nf, 0)};
  for (size_t h = 0; h < nh; ++h) {
    const Transform H = BodyPose(hind, hcs, hcs.samples[h]);
    for (const Transform& X_HF : trunk.X_HF) {
      const Transform X = H * X_HF;
      auto it = std::lower_bound(by_x.begin(), by_x.end(), std::make_pair(X.p.x - m.box_cm - 1e-9, uint32_t{0}));
      for (; it != by_x.end() && it->first <= X.p.x + m.box_cm + 1e-9; ++it) {
        const uint32_t f = it->second;
        if (out.hind[h] && out.fore[f]) continue;  // nothing new to learn
        if (TrunkPosesMatch(X, F[f], m)) out.hind[h] = out.fore[f] = 1;
      }
    }
  }
  return out;
}

std::vector<uint32_t> Kept(const std::vector<uint32_t>& v, const std::vector<uint8_t>& keep) {
  std::vector<uint32_t> out;
  for (size_t i = 0; i < v.size(); ++i)
    if (keep[i]) out.push_back(v[i]);
  return out;
}

void ExpectSameSpace(const ConstrainedSpace& a, const ConstrainedSpace& b) {
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_EQ(a.siblings, b.siblings);
  EXPECT_EQ(a.sibling_rms_rad, b.sibling_rms_rad);
  EXPECT_EQ(a.back, b.back);
  EXPECT_EQ(a.slice_start, b.slice_start);
  EXPECT_EQ(a.slice_items, b.slice_items);
}

class TrunkConstraintTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { q_ = new OrganizedQuadruped(Organize(10)); }
  static void TearDownTestSuite() {
    delete q_;
    q_ = nullptr;
  }
  static OrganizedQuadruped* q_;

  // Runs the constraint and checks it against the brute force; returns the
  // number of kept hind samples.
  int64_t CheckAgainstBruteForce(const ConstrainedSpace& hcs, const ConstrainedSpace& fcs, const TrunkSpace& trunk,
                                 const TrunkMatch& m, int64_t batch = kTrunkPredictionBatch) {
    const Pairing want = BruteForcePairing(q_->hind, hcs, q_->fore, fcs, trunk, m);
    const int64_t want_h = std::count(want.hind.begin(), want.hind.end(), 1);
    const int64_t want_f = std::count(want.fore.begin(), want.fore.end(), 1);
    // Some samples pruned and some kept, on both sides.
    EXPECT_GT(want_h, 0);
    EXPECT_LT(want_h, static_cast<int64_t>(hcs.samples.size()));
    EXPECT_GT(want_f, 0);
    EXPECT_LT(want_f, static_cast<int64_t>(fcs.samples.size()));
    ConstrainedSpace h1, f1, h2, f2;
    TrunkConstraintStats st1, st2;
    absl::Status s = ApplyTrunkConstraint(q_->hind, hcs, q_->fore, fcs, trunk, m, 1, {}, &h1, &f1, &st1, batch);
    EXPECT_TRUE(s.ok()) << s;
    if (!s.ok()) return want_h;
    EXPECT_EQ(h1.samples, Kept(hcs.samples, want.hind));
    EXPECT_EQ(h1.siblings, Kept(hcs.siblings, want.hind));
    EXPECT_EQ(f1.samples, Kept(fcs.samples, want.fore));
    EXPECT_EQ(f1.siblings, Kept(fcs.siblings, want.fore));
    EXPECT_EQ(st1.hind_before, static_cast<int64_t>(hcs.samples.size()));
    EXPECT_EQ(st1.fore_before, static_cast<int64_t>(fcs.samples.size()));
    EXPECT_EQ(st1.hind_after, want_h);
    EXPECT_EQ(st1.fore_after, want_f);
    // Grid and timing are kept.
    EXPECT_EQ(h1.grid.box_cm, hcs.grid.box_cm);
    EXPECT_EQ(f1.timing.stride_cm, fcs.timing.stride_cm);
    EXPECT_EQ(h1.explored_count, hcs.explored_count);
    // Same result on two and three threads.
    for (int threads : {2, 3}) {
      SCOPED_TRACE(::testing::Message() << threads << " threads");
      s = ApplyTrunkConstraint(q_->hind, hcs, q_->fore, fcs, trunk, m, threads, {}, &h2, &f2, &st2, batch);
      EXPECT_TRUE(s.ok()) << s;
      ExpectSameSpace(h1, h2);
      ExpectSameSpace(f1, f2);
      EXPECT_EQ(st2.hind_after, st1.hind_after);
      EXPECT_EQ(st2.fore_after, st1.fore_after);
    }
    return want_h;
  }
};
OrganizedQuadruped* TrunkConstraintTest::q_ = nullptr;

// A small trunk: few predictions, indexed at once.
TEST_F(TrunkConstraintTest, SmallTrunkMatchesTheBruteForcePairing) {
  ASSERT_TRUE(q_->ok);
  TrunkSpace trunk;
  ASSERT_TRUE(RunExploreTrunkStage(q_->model, q_->hind, q_->fore, {5, 5}, &trunk).ok());
  for (const TrunkMatch& m :
       {TrunkMatch{2 * kDegToRad, 2.0}, TrunkMatch{4 * kDegToRad, 0.5}, TrunkMatch{1 * kDegToRad, 4.0}}) {
    SCOPED_TRACE(::testing::Message() << "tolerance " << m.tolerance_rad << " rad, box " << m.box_cm << " cm");
    const int64_t kept = CheckAgainstBruteForce(q_->hind_cs, q_->fore_cs, trunk, m);
    EXPECT_LE(kept * trunk.size(), kFewPredictions);
  }
}

// A large trunk grid (201 x 201): more predictions than one batch takes, so
// the fore phase indexes them in several batches.
TEST_F(TrunkConstraintTest, LargeTrunkMatchesTheBruteForcePairing) {
  ASSERT_TRUE(q_->ok);
  TrunkSpace trunk;
  ASSERT_TRUE(RunExploreTrunkStage(q_->model, q_->hind, q_->fore, {201, 201}, &trunk).ok());
  const TrunkMatch m{1 * kDegToRad, 1.0};
  const int64_t kept = CheckAgainstBruteForce(q_->hind_cs, q_->fore_cs, trunk, m);
  EXPECT_GT(kept * trunk.size(), kFewPredictions);
}

// The fore phase's batches, from one trunk sample each to all at once: the
// same kept samples as the brute force every time.
TEST_F(TrunkConstraintTest, AnyPredictionBatchMatchesTheBruteForcePairing) {
  ASSERT_TRUE(q_->ok);
  TrunkSpace trunk;
  ASSERT_TRUE(RunExploreTrunkStage(q_->model, q_->hind, q_->fore, {9, 7}, &trunk).ok());
  const TrunkMatch m{2 * kDegToRad, 1.5};
  const int64_t nh = static_cast<int64_t>(q_->hind_cs.samples.size());
  for (int64_t batch : {int64_t{1}, int64_t{97}, 5 * nh + 3, 40 * nh, kTrunkPredictionBatch}) {
    SCOPED_TRACE(::testing::Message() << "batch bound " << batch);
    CheckAgainstBruteForce(q_->hind_cs, q_->fore_cs, trunk, m, batch);
  }
  ConstrainedSpace h, f;
  EXPECT_EQ(ApplyTrunkConstraint(q_->hind, q_->hind_cs, q_->fore, q_->fore_cs, trunk, m, 1, {}, &h, &f, nullptr, 0)
                .code(),
            absl::StatusCode::kInvalidArgument);
}

// Trunk grids whose sides are not multiples of the constraint's 3 x 3 blocks
// of trunk samples (partial blocks at the edges, a single row or column), with
// batches from one kept hind sample's predictions to all at once.
TEST_F(TrunkConstraintTest, UnevenTrunkGridsMatchTheBruteForcePairing) {
  ASSERT_TRUE(q_->ok);
  const TrunkMatch m{2 * kDegToRad, 1.5};
  const int64_t nh = static_cast<int64_t>(q_->hind_cs.samples.size());
  for (const TrunkSamplingParams& p : {TrunkSamplingParams{1, 11}, TrunkSamplingParams{11, 1},
                                       TrunkSamplingParams{4, 8}, TrunkSamplingParams{13, 5}}) {
    TrunkSpace trunk;
    ASSERT_TRUE(RunExploreTrunkStage(q_->model, q_->hind, q_->fore, p, &trunk).ok());
    for (int64_t batch : {int64_t{1}, 3 * nh, kTrunkPredictionBatch}) {
      SCOPED_TRACE(::testing::Message() << "trunk " << p.mediolateral_samples << " x " << p.dorsoventral_samples
                                        << ", batch bound " << batch);
      CheckAgainstBruteForce(q_->hind_cs, q_->fore_cs, trunk, m, batch);
    }
  }
}

TEST_F(TrunkConstraintTest, CancellationReturnsCancelled) {
  ASSERT_TRUE(q_->ok);
  TrunkSpace trunk;
  ASSERT_TRUE(RunExploreTrunkStage(q_->model, q_->hind, q_->fore, {21, 21}, &trunk).ok());
  const TrunkMatch m{2 * kDegToRad, 2.0};
  ConstrainedSpace h, f;
  // Raised before the call.
  std::atomic<bool> cancel{true};
  StageControl control;
  control.cancelled = &cancel;
  absl::Status s =
      ApplyTrunkConstraint(q_->hind, q_->hind_cs, q_->fore, q_->fore_cs, trunk, m, 2, control, &h, &f, nullptr);
  EXPECT_EQ(s.code(), absl::StatusCode::kCancelled) << s;
  // Raised from the first progress report, on one and two threads.
  for (int threads : {1, 2}) {
    std::atomic<bool> later{false};
    std::atomic<int> reports{0};
    StageControl c;
    c.cancelled = &later;
    c.on_progress = [&](double fraction) {
      EXPECT_GE(fraction, 0.0);
      EXPECT_LE(fraction, 1.0);
      ++reports;
      later = true;
    };
    s = ApplyTrunkConstraint(q_->hind, q_->hind_cs, q_->fore, q_->fore_cs, trunk, m, threads, c, &h, &f, nullptr);
    EXPECT_EQ(s.code(), absl::StatusCode::kCancelled) << s;
    EXPECT_GE(reports.load(), 1);
  }
  // Without cancellation the same call succeeds and reports reach 1.
  double last = 0;
  StageControl c;
  c.on_progress = [&](double fraction) { last = std::max(last, fraction); };
  s = ApplyTrunkConstraint(q_->hind, q_->hind_cs, q_->fore, q_->fore_cs, trunk, m, 1, c, &h, &f, nullptr);
  EXPECT_TRUE(s.ok()) << s;
  EXPECT_DOUBLE_EQ(last, 1.0);
}

TEST_F(TrunkConstraintTest, BadRuleAndUnconnectableSpacesNameTheParameter) {
  ASSERT_TRUE(q_->ok);
  TrunkSpace trunk;
  ASSERT_TRUE(RunExploreTrunkStage(q_->model, q_->hind, q_->fore, {5, 5}, &trunk).ok());
  ConstrainedSpace h, f;
  auto run = [&](const TrunkSpace& t, const TrunkMatch& m) {
    return ApplyTrunkConstraint(q_->hind, q_->hind_cs, q_->fore, q_->fore_cs, t, m, 1, {}, &h, &f, nullptr);
  };
  for (double tol_deg : {0.0, -1.0, 46.0}) {
    const absl::Status s = run(trunk, {tol_deg * kDegToRad, 2.0});
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_NE(s.message().find("quad.trunk_tolerance_deg"), std::string::npos) << s;
  }
  const absl::Status box = run(trunk, {2 * kDegToRad, 0.0});
  EXPECT_EQ(box.code(), absl::StatusCode::kInvalidArgument) << box;
  EXPECT_NE(box.message().find("quad.trunk_box_cm"), std::string::npos) << box;
  // A trunk explored for roots 30 cm higher than they are cannot reach any
  // fore sample (the bends move the end by far less).
  TrunkSpace high;
  ASSERT_TRUE(ExploreTrunk(*q_->model.trunk, q_->hind.hip_height_cm, q_->fore.hip_height_cm + 30, {5, 5}, &high).ok());
  const absl::Status none = run(high, {2 * kDegToRad, 2.0});
  EXPECT_EQ(none.code(), absl::StatusCode::kFailedPrecondition) << none;
  EXPECT_NE(none.message().find("quad.trunk_tolerance_deg"), std::string::npos) << none;
}

// PruneConstrainedSpace keeps the flagged samples and rebuilds the back and
// slice data over them, in their original order.
TEST_F(TrunkConstraintTest, PruneKeepsTheFlaggedSamplesAndRebuildsBackAndSlices) {
  ASSERT_TRUE(q_->ok);
  const ConstrainedSpace& in = q_->hind_cs;
  const size_t n = in.samples.size();
  std::vector<uint8_t> keep(n);
  std::mt19937 rng(11);
  for (auto& k : keep) k = rng() % 3 != 0;
  ConstrainedSpace out;
  ASSERT_TRUE(PruneConstrainedSpace(q_->hind, in, keep, "test", &out).ok());
  EXPECT_EQ(out.samples, Kept(in.samples, keep));
  EXPECT_EQ(out.siblings, Kept(in.siblings, keep));
  EXPECT_EQ(out.sibling_rms_rad.size(), out.samples.size());
  // Back: the kept back samples, as explored sample indices, in order.
  std::vector<uint32_t> want_back, got_back;
  for (uint32_t b : in.back)
    if (keep[b]) want_back.push_back(in.samples[b]);
  for (uint32_t b : out.back) got_back.push_back(out.samples[b]);
  EXPECT_EQ(got_back, want_back);
  ASSERT_EQ(out.slice_start.size(), in.slice_start.size());
  for (size_t z = 0; z + 1 < in.slice_start.size(); ++z) {
    std::vector<uint32_t> want, got;
    for (uint32_t k = in.slice_start[z]; k < in.slice_start[z + 1]; ++k)
      if (keep[in.slice_items[k]]) want.push_back(in.samples[in.slice_items[k]]);
    for (uint32_t k = out.slice_start[z]; k < out.slice_start[z + 1]; ++k) {
      got.push_back(out.samples[out.slice_items[k]]);
      EXPECT_EQ(out.SliceOf(q_->hind, out.samples[out.slice_items[k]]), static_cast<int>(z));
    }
    EXPECT_EQ(got, want) << "slice " << z;
  }
  EXPECT_EQ(out.grid.box_cm, in.grid.box_cm);
  EXPECT_EQ(out.dual_support_slices, in.dual_support_slices);
  // Keeping nothing fails, naming the caller's prefix and the parameter.
  const absl::Status s =
      PruneConstrainedSpace(q_->hind, in, std::vector<uint8_t>(n, 0), "trunk constraint (hind)", &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(s.message().find("trunk constraint (hind)"), std::string::npos) << s;
  EXPECT_NE(s.message().find("quad.trunk_tolerance_deg"), std::string::npos) << s;
}

}  // namespace
}  // namespace gaga
