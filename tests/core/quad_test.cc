// Quadrupedal gaits (§11) on the small synthetic quadruped of
// quad_fixture.h: the fore candidate lists against a brute-force scan that
// follows the contract of core/quad.h, the hind body pose between the key
// poses, the fitness of decoded candidates, Find Quad Path's reproducibility,
// the four-limb animation (touchdown phases, no stance slip, the composition
// of the fore system and the trunk) and the exports of a small run.
#include "core/quad.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/export.h"
#include "core/pipeline.h"
#include "tests/core/bvh_reader.h"
#include "tests/core/quad_fixture.h"
#include "tests/core/reference_math.h"

namespace gaga {
namespace {

using testing_quad::Organize;
using testing_quad::OrganizedQuadruped;

// Double arithmetic on the same float inputs.
constexpr double kExactTol = 1e-9;
// A stance foot may move between two consecutive frames by its own drift at
// each of them (each at most the system's max_stance_slip_cm) plus round-off.
constexpr double kStanceStepTolCm = 1e-6;
// Frames of the animated cycle.
constexpr int kFrames = 60;

uint64_t Mask(int bits) { return bits >= 64 ? ~uint64_t{0} : (uint64_t{1} << bits) - 1; }

// The fixture: explored, organized and trunk-constrained once for the suite.
struct Quad {
  OrganizedQuadruped q;
  TrunkSpace trunk;
  TrunkMatch match;
  ConstrainedSpace hind_cs, fore_cs;  // after the trunk constraint
  bool ok = false;
};

const Quad& TheQuad() {
  static const Quad* quad = [] {
    auto* out = new Quad;
    out->q = Organize(10);
    if (!out->q.ok) return out;
    out->q.spec.trunk_tolerance_deg = 4;
    out->q.spec.find_path.ga.population = 200;
    out->q.spec.find_path.ga.iterations = 200;
    out->q.spec.find_path.ga.seed = 3;
    out->q.spec.animate.frames_per_cycle = kFrames;
    absl::Status s =
        RunExploreTrunkStage(out->q.model, out->q.hind, out->q.fore, out->q.spec.trunk_sampling, &out->trunk);
    EXPECT_TRUE(s.ok()) << s;
    if (!s.ok()) return out;
    out->match = ResolveTrunkMatch(out->q.spec, out->q.hind_cs, out->q.fore_cs);
    s = ApplyTrunkConstraint(out->q.hind, out->q.hind_cs, out->q.fore, out->q.fore_cs, out->trunk, out->match, 2, {},
                             &out->hind_cs, &out->fore_cs, nullptr);
    EXPECT_TRUE(s.ok()) << s;
    out->ok = s.ok();
    return out;
  }();
  return *quad;
}

QuadProblemParams ParamsFor(const Quad& d, double p, double pose_grid = 0) {
  QuadProblemParams pp;
  pp.pose_grid = pose_grid;
  pp.weights = d.q.spec.find_path.weights;
  pp.hind_target_height_cm = d.q.hind.hip_height_cm;
  pp.fore_target_height_cm = d.q.fore.hip_height_cm;
  pp.ipsilateral_phase = p;
  pp.match = d.match;
  return pp;
}

// Independent bipedal problems of the two systems (decoding, §8 terms and the
// per-sample body error).
struct Systems {
  BipedProblem hind, fore;
};
Systems SystemsFor(const Quad& d) {
  const QuadProblemParams pp = ParamsFor(d, 0.5);
  return {*BipedProblem::Build(d.q.hind, d.hind_cs, pp.weights, pp.hind_target_height_cm),
          *BipedProblem::Build(d.q.fore, d.fore_cs, pp.weights, pp.fore_target_height_cm)};
}

// Distinct hind pairs with an RLU sample, from seeded random hind bits.
std::vector<BipedProblem::Pair> RandomHindPairs(const BipedProblem& hind, int count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<BipedProblem::Pair> out;
  std::set<std::pair<uint32_t, uint32_t>> seen;
  for (int tries = 0; tries < 100 * count && static_cast<int>(out.size()) < count; ++tries) {
    const BipedProblem::Pair pair = hind.Decode(rng() & Mask(hind.bits()));
    if (pair.rlu == kNoSample || !seen.insert({pair.rd, pair.rlu}).second) continue;
    out.push_back(pair);
  }
  return out;
}

// The contract of the fore lists, by brute force: for every trunk sample,
// among the candidate fore positions matching H * X_HF(s), the one with the
// smallest SampleError (ties to the lower position); distinct, ascending.
std::vector<uint32_t> BruteForceList(const Quad& d, const BipedProblem& fore, const Transform& H,
                                     const std::vector<uint32_t>& candidates) {
  std::set<uint32_t> out;
  for (const Transform& X_HF : d.trunk.X_HF) {
    const Transform X = H * X_HF;
    uint32_t best = kNoSample;
    for (uint32_t f : candidates) {
      if (!TrunkPosesMatch(X, BodyPose(d.q.fore, d.fore_cs, d.fore_cs.samples[f]), d.match)) continue;
      if (best == kNoSample || fore.SampleError(f) < fore.SampleError(best) ||
          (fore.SampleError(f) == fore.SampleError(best) && f < best)) {
        best = f;
      }
    }
    if (best != kNoSample) out.insert(best);
  }
  return {out.begin(), out.end()};
}

std::vector<uint32_t> SliceMembers(const ConstrainedSpace& cs, int z) {
  if (z < 0 || z + 1 >= static_cast<int>(cs.slice_start.size())) return {};
  return {cs.slice_items.begin() + cs.slice_start[z], cs.slice_items.begin() + cs.slice_start[z + 1]};
}

// ---- Fore candidate lists

TEST(QuadProblem, ForeListsMatchTheBruteForceContract) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const Systems sys = SystemsFor(d);
  const std::vector<BipedProblem::Pair> pairs = RandomHindPairs(sys.hind, 25, 17);
  ASSERT_GE(pairs.size(), 20u);
  const double beta_f = d.fore_cs.timing.duty_factor;
  const int nz = static_cast<int>(d.fore_cs.slice_start.size()) - 1;
  // p = 0.5: the fore RD list depends on the hind RD alone and the RLU list
  // on the hind RLU alone; p = 0.3 and 0.85 fall between key poses, so both
  // lists depend on both.
  for (double p : {0.5, 0.3, 0.85}) {
    SCOPED_TRACE(::testing::Message() << "p " << p);
    absl::StatusOr<QuadProblem> problem =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, p));
    ASSERT_TRUE(problem.ok()) << problem.status();
    int64_t rd_nonempty = 0, rd_multi = 0, rlu_checked = 0, rlu_nonempty = 0, rlu_empty = 0;
    for (const BipedProblem::Pair& pair : pairs) {
      const Transform H_rd = HindBodyPoseAt(d.q.hind, d.hind_cs, pair, p);
      const std::vector<uint32_t> rd_want = BruteForceList(d, sys.fore, H_rd, d.fore_cs.back);
      const std::vector<uint32_t> rd_got = problem->ForeRdList(pair);
      EXPECT_EQ(rd_got, rd_want) << "hind pair " << pair.rd << "/" << pair.rlu;
      EXPECT_LE(rd_got.size(), static_cast<size_t>(d.trunk.size()));
      rd_nonempty += !rd_got.empty();
      rd_multi += rd_got.size() > 1;
      // The RLU lists of the slices the RD candidates lead to, plus slices
      // outside the grid (empty).
      const Transform H_rlu = HindBodyPoseAt(d.q.hind, d.hind_cs, pair, p + beta_f - 0.5);
      std::set<int> slices = {-1, nz, nz + 3};
      for (uint32_t f : rd_got)
        slices.insert(d.fore_cs.SliceOf(d.q.fore, d.fore_cs.samples[f]) + d.fore_cs.dual_support_slices);
      for (int z : slices) {
        const std::vector<uint32_t> want = BruteForceList(d, sys.fore, H_rlu, SliceMembers(d.fore_cs, z));
        const std::vector<uint32_t> got = problem->ForeRluList(pair, z);
        EXPECT_EQ(got, want) << "hind pair " << pair.rd << "/" << pair.rlu << ", fore slice " << z;
        for (uint32_t f : got) EXPECT_EQ(d.fore_cs.SliceOf(d.q.fore, d.fore_cs.samples[f]), z);
        ++rlu_checked;
        (got.empty() ? rlu_empty : rlu_nonempty) += 1;
      }
    }
    // Not vacuous: lists with one and with several candidates, and empty ones.
    EXPECT_GT(rd_nonempty, 10);
    EXPECT_GT(rd_multi, 5);
    EXPECT_GT(rlu_nonempty, 10);
    EXPECT_GT(rlu_empty, 0);
    // Memoised: asking again changes nothing and adds no list.
    const size_t memo = problem->MemoisedLists();
    EXPECT_GT(memo, 0u);
    for (const BipedProblem::Pair& pair : pairs) {
      const std::vector<uint32_t> again = problem->ForeRdList(pair);
      EXPECT_EQ(again, BruteForceList(d, sys.fore, HindBodyPoseAt(d.q.hind, d.hind_cs, pair, p), d.fore_cs.back));
    }
    EXPECT_EQ(problem->MemoisedLists(), memo);
  }
}

// The pose grid's node of H, computed here from H's Euler angles: each of x,
// y (cell grid * box) and pitch, yaw, roll (cell grid * tolerance) rounded to
// the nearest multiple of its cell; z 0 (the trunk rule ignores it).
// `index` gets the node's integer coordinates.
Transform NearestNode(const Transform& H, const TrunkMatch& match, double grid,
                      std::array<int64_t, 5>* index = nullptr) {
  const Vec3 e = EulerFromRotation(H.R);
  const double v[5] = {H.p.x, H.p.y, e.x, e.y, e.z};
  double node[5];
  for (int k = 0; k < 5; ++k) {
    const double cell = grid * (k < 2 ? match.box_cm : match.tolerance_rad);
    const int64_t i = std::llround(v[k] / cell);
    if (index) (*index)[k] = i;
    node[k] = static_cast<double>(i) * cell;
  }
  return {RotationFromEuler({node[2], node[3], node[4]}), {node[0], node[1], 0}};
}

// On the pose grid, a list whose pose lies between key poses is the brute
// force list at the nearest node; pairs with one node share one list; lists
// at key poses stay exact.
TEST(QuadProblem, OnThePoseGridListsAreTheBruteForceListsAtTheNearestNode) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const Systems sys = SystemsFor(d);
  const std::vector<BipedProblem::Pair> pairs = RandomHindPairs(sys.hind, 200, 29);
  ASSERT_GE(pairs.size(), 150u);
  const double beta_f = d.fore_cs.timing.duty_factor;
  for (double grid : {0.5, 1.0}) {
    SCOPED_TRACE(::testing::Message() << "grid " << grid);
    // p = 0.3: both lists between key poses.
    constexpr double p = 0.3;
    absl::StatusOr<QuadProblem> problem =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, p, grid));
    ASSERT_TRUE(problem.ok()) << problem.status();
    std::set<std::array<int64_t, 5>> nodes;
    int64_t nonempty = 0, moved = 0;
    for (size_t i = 0; i < pairs.size(); ++i) {
      const BipedProblem::Pair pair = pairs[i];
      const Transform H = HindBodyPoseAt(d.q.hind, d.hind_cs, pair, p);
      std::array<int64_t, 5> index;
      const Transform node = NearestNode(H, d.match, grid, &index);
      nodes.insert(index);
      moved += std::abs(node.p.x - H.p.x) > 1e-9;
      const std::vector<uint32_t> got = problem->ForeRdList(pair);
      EXPECT_EQ(got, BruteForceList(d, sys.fore, node, d.fore_cs.back)) << "hind pair " << pair.rd << "/" << pair.rlu;
      nonempty += !got.empty();
      if (i % 20 != 0 || got.empty()) continue;
      // The RLU list of the first candidate's slice, at the node of its pose.
      const int z = d.fore_cs.SliceOf(d.q.fore, d.fore_cs.samples[got[0]]) + d.fore_cs.dual_support_slices;
      const Transform node_rlu = NearestNode(HindBodyPoseAt(d.q.hind, d.hind_cs, pair, p + beta_f - 0.5), d.match, grid);
      EXPECT_EQ(problem->ForeRluList(pair, z), BruteForceList(d, sys.fore, node_rlu, SliceMembers(d.fore_cs, z)))
          << "hind pair " << pair.rd << "/" << pair.rlu << ", fore slice " << z;
    }
    EXPECT_GT(nonempty, 10);
    EXPECT_GT(moved, 100);  // rounding moved the poses: the test can tell node from pose
    // One RD list per node (and the few RLU lists asked for).
    const size_t rlu_asked = (pairs.size() + 19) / 20;
    EXPECT_GE(problem->MemoisedLists(), nodes.size());
    EXPECT_LE(problem->MemoisedLists(), nodes.size() + rlu_asked);
    if (grid == 1.0) {
      EXPECT_LT(nodes.size(), pairs.size());  // pairs do share nodes
    }
    // p = 0.5: the RD list is at the mirrored hind RD, a key pose: exact.
    absl::StatusOr<QuadProblem> half =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, 0.5, grid));
    ASSERT_TRUE(half.ok()) << half.status();
    for (size_t i = 0; i < 20; ++i) {
      const Transform H = HindBodyPoseAt(d.q.hind, d.hind_cs, pairs[i], 0.5);
      EXPECT_EQ(half->ForeRdList(pairs[i]), BruteForceList(d, sys.fore, H, d.fore_cs.back));
    }
  }
}

// At p = 0.5 the fore RD list depends on the hind RD only (the hind pose at
// 0.5 is the mirrored RD), so pairs sharing their RD share the list.
TEST(QuadProblem, AtHalfPhaseTheRdListDependsOnTheHindRdOnly) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const Systems sys = SystemsFor(d);
  absl::StatusOr<QuadProblem> problem =
      QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, 0.5));
  ASSERT_TRUE(problem.ok());
  std::map<uint32_t, std::vector<uint32_t>> by_rd;
  int shared = 0;
  for (const BipedProblem::Pair& pair : RandomHindPairs(sys.hind, 400, 5)) {
    const std::vector<uint32_t> list = problem->ForeRdList(pair);
    auto [it, inserted] = by_rd.emplace(pair.rd, list);
    if (!inserted) {
      EXPECT_EQ(list, it->second) << "RD " << pair.rd;
      ++shared;
    }
  }
  EXPECT_GT(shared, 0);
}

// ---- The hind body pose at stride time t

Mat3 MirrorR(const Mat3& R) {
  Mat3 out = R;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = R(i, j) * ((i == 0) != (j == 0) ? -1 : 1);  // S R S, S = diag(-1, 1, 1)
  return out;
}

void ExpectPoseNear(const Transform& got, const Transform& want, double tol, const std::string& what) {
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(got.p[k], want.p[k], tol) << what << " p[" << k << "]";
  for (int m = 0; m < 9; ++m) EXPECT_NEAR(got.R.m[m], want.R.m[m], tol) << what << " R[" << m << "]";
}

TEST(HindBodyPoseAt, KeyPosesLinearBlendsAndTheMirroredHalfCycle) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  // A lateral shift, as a step width gives, must be carried along.
  ConstrainedSpace cs = d.hind_cs;
  cs.grid.shift_x_cm = 2.5;
  const Systems sys = SystemsFor(d);
  const double beta = cs.timing.duty_factor, t1 = beta - 0.5;
  int checked = 0;
  for (const BipedProblem::Pair& pair : RandomHindPairs(sys.hind, 15, 23)) {
    SCOPED_TRACE(::testing::Message() << "hind pair " << pair.rd << "/" << pair.rlu);
    const Transform rd = BodyPose(d.q.hind, cs, cs.samples[pair.rd]);
    const Transform rlu = BodyPose(d.q.hind, cs, cs.samples[pair.rlu]);
    const Transform rld = BodyPose(d.q.hind, cs, cs.siblings[pair.rd]);
    // t = 0: RD's pose.
    ExpectPoseNear(HindBodyPoseAt(d.q.hind, cs, pair, 0.0), rd, 1e-12, "t = 0");
    // t = beta - 0.5: RLU's pose, at RD's z (the forward position is RD's).
    Transform want = rlu;
    want.p.z = rd.p.z;
    ExpectPoseNear(HindBodyPoseAt(d.q.hind, cs, pair, t1), want, 1e-12, "t = beta - 0.5");
    // Just before 0.5: RLD's pose.
    want = rld;
    want.p.z = rd.p.z;
    ExpectPoseNear(HindBodyPoseAt(d.q.hind, cs, pair, 0.5 - 1e-10), want, 1e-6, "t -> 0.5");
    // Linear in x, y and the body angles between the key poses.
    const float* a_rd = &d.q.hind.angles_rad[3 * static_cast<size_t>(cs.samples[pair.rd])];
    const float* a_rlu = &d.q.hind.angles_rad[3 * static_cast<size_t>(cs.samples[pair.rlu])];
    const float* a_rld = &d.q.hind.angles_rad[3 * static_cast<size_t>(cs.siblings[pair.rd])];
    for (const auto& [t, w, a, b, pa, pb] : {std::tuple{0.25 * t1, 0.25, a_rd, a_rlu, rd.p, rlu.p},
                                             std::tuple{t1 + 0.75 * (0.5 - t1), 0.75, a_rlu, a_rld, rlu.p, rld.p}}) {
      const Transform X = HindBodyPoseAt(d.q.hind, cs, pair, t);
      EXPECT_NEAR(X.p.x, (1 - w) * pa.x + w * pb.x, kExactTol) << "t " << t;
      EXPECT_NEAR(X.p.y, (1 - w) * pa.y + w * pb.y, kExactTol) << "t " << t;
      EXPECT_NEAR(X.p.z, rd.p.z, kExactTol) << "t " << t;
      const Mat3 R =
          RotationFromEuler({(1 - w) * a[0] + w * b[0], (1 - w) * a[1] + w * b[1], (1 - w) * a[2] + w * b[2]});
      for (int m = 0; m < 9; ++m) EXPECT_NEAR(X.R.m[m], R.m[m], kExactTol) << "t " << t;
    }
    // The second half-cycle is the mirror image of the first; and the pose is
    // periodic.
    for (double t : {0.0, 0.03, t1, 0.2, 0.37, 0.49}) {
      const Transform X = HindBodyPoseAt(d.q.hind, cs, pair, t);
      const Transform M = HindBodyPoseAt(d.q.hind, cs, pair, t + 0.5);
      ExpectPoseNear(M, Transform{MirrorR(X.R), {-X.p.x, X.p.y, X.p.z}}, kExactTol, "mirror at t + 0.5");
      ExpectPoseNear(HindBodyPoseAt(d.q.hind, cs, pair, t + 1.0), X, kExactTol, "t + 1");
    }
    ++checked;
  }
  EXPECT_GE(checked, 10);
}

// ---- Fitness and decoding

TEST(QuadProblem, FitnessIsOneOverOnePlusBothSystemsTermsAndZeroWithoutAList) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const Systems sys = SystemsFor(d);
  int64_t ok = 0, no_hind_rlu = 0, no_fore_rd = 0, no_fore_rlu = 0;
  for (double p : {0.5, 0.3}) {
    SCOPED_TRACE(::testing::Message() << "p " << p);
    absl::StatusOr<QuadProblem> problem =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, p));
    ASSERT_TRUE(problem.ok());
    const int bh = sys.hind.bits(), bf = problem->bits_fore_index();
    EXPECT_EQ(problem->bits(), bh + 2 * bf);
    EXPECT_GE(uint64_t{1} << bf, static_cast<uint64_t>(d.trunk.size()));  // an index reaches every list entry
    std::mt19937_64 rng(41);
    for (int i = 0; i < 3000; ++i) {
      const uint64_t c = rng() & Mask(problem->bits());
      const QuadProblem::Candidate k = problem->Decode(c);
      // The hind part is the bipedal encoding of the low bits.
      const BipedProblem::Pair hp = sys.hind.Decode(c & Mask(bh));
      ASSERT_EQ(k.hind.rd, hp.rd);
      ASSERT_EQ(k.hind.rlu, hp.rlu);
      const double fit = problem->Fitness(c);
      if (k.hind.rlu == kNoSample) {
        EXPECT_EQ(fit, 0.0);
        ++no_hind_rlu;
        continue;
      }
      const std::vector<uint32_t> rd_list = problem->ForeRdList(k.hind);
      if (rd_list.empty()) {
        EXPECT_EQ(k.fore.rd, kNoSample);
        EXPECT_EQ(fit, 0.0);
        ++no_fore_rd;
        continue;
      }
      ASSERT_TRUE(std::binary_search(rd_list.begin(), rd_list.end(), k.fore.rd)) << "fore RD not from its list";
      const int z = d.fore_cs.SliceOf(d.q.fore, d.fore_cs.samples[k.fore.rd]) + d.fore_cs.dual_support_slices;
      const std::vector<uint32_t> rlu_list = problem->ForeRluList(k.hind, z);
      if (rlu_list.empty()) {
        EXPECT_EQ(k.fore.rlu, kNoSample);
        EXPECT_EQ(fit, 0.0);
        ++no_fore_rlu;
        continue;
      }
      ASSERT_TRUE(std::binary_search(rlu_list.begin(), rlu_list.end(), k.fore.rlu)) << "fore RLU not from its list";
      const double e_hind = sys.hind.Terms(k.hind).Total(), e_fore = sys.fore.Terms(k.fore).Total();
      EXPECT_DOUBLE_EQ(fit, 1.0 / (1.0 + e_hind + e_fore));
      EXPECT_DOUBLE_EQ(problem->HindTerms(k.hind).Total(), e_hind);
      EXPECT_DOUBLE_EQ(problem->ForeTerms(k.fore).Total(), e_fore);
      EXPECT_GT(fit, 0.0);
      ++ok;
    }
  }
  EXPECT_GT(ok, 100);
  EXPECT_GT(no_hind_rlu, 0);
  EXPECT_GT(no_fore_rd, 0);
  EXPECT_GT(no_fore_rlu, 0);
}

TEST(QuadProblem, BuildRejectsBadParametersNamingTheField) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  for (double p : {-0.1, 1.0, 1.5}) {
    absl::StatusOr<QuadProblem> problem =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, p));
    ASSERT_FALSE(problem.ok());
    EXPECT_EQ(problem.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(problem.status().message().find("quad.ipsilateral_phase"), std::string::npos) << problem.status();
  }
  QuadProblemParams pp = ParamsFor(d, 0.5);
  pp.match.tolerance_rad = 0;
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, pp);
  ASSERT_FALSE(problem.ok());
  EXPECT_NE(problem.status().message().find("quad.trunk_tolerance_deg"), std::string::npos) << problem.status();
  // The pose grid: out of range, or so fine its node keys would overflow.
  for (double grid : {-0.1, 1.5, 1e-6}) {
    absl::StatusOr<QuadProblem> q =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, 0.3, grid));
    ASSERT_FALSE(q.ok()) << grid;
    EXPECT_EQ(q.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(q.status().message().find("quad.pose_grid"), std::string::npos) << q.status();
  }
}

// ---- Find Quad Path

absl::StatusOr<QuadPathResult> FindPath(const Quad& d, double p, uint64_t seed, int threads = 2) {
  QuadSpec spec = d.q.spec;
  spec.ipsilateral_phase = p;
  spec.find_path.ga.seed = seed;
  return RunFindQuadPathStage(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, spec, threads, {});
}

TEST(QuadProblem, PrepareAndPopulationEvaluationMatchLazyFitness) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  for (auto [p, grid] : {std::pair{0.5, 0.0}, std::pair{0.3, 0.0}, std::pair{0.3, 0.5}}) {
    SCOPED_TRACE(::testing::Message() << "p " << p << ", pose grid " << grid);
    QuadProblemParams pp = ParamsFor(d, p, grid);
    pp.threads = 2;
    absl::StatusOr<QuadProblem> prepared = QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, pp);
    pp.threads = 1;
    absl::StatusOr<QuadProblem> lazy = QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, pp);
    ASSERT_TRUE(prepared.ok() && lazy.ok());
    Rng rng(23);
    std::vector<uint64_t> pop(300);
    for (uint64_t& c : pop) c = rng.Next() & Mask(prepared->bits());
    prepared->Prepare(pop);
    const size_t after_prepare = prepared->MemoisedLists();
    EXPECT_GT(after_prepare, 0u);
    int nonzero = 0;
    for (uint64_t c : pop) {
      const double f = lazy->Fitness(c);
      EXPECT_EQ(prepared->Fitness(c), f) << c;
      nonzero += f > 0;
    }
    EXPECT_GT(nonzero, 0);
    // Fitness found every list already there (Prepare may have computed
    // every RD list up front, so the lazy problem has at most as many).
    EXPECT_EQ(prepared->MemoisedLists(), after_prepare);
    EXPECT_LE(lazy->MemoisedLists(), after_prepare);
    // The parallel population evaluation agrees bit for bit, on a new population too.
    for (uint64_t& c : pop) c = rng.Next() & Mask(prepared->bits());
    std::vector<double> fit;
    prepared->EvaluatePopulation(pop, &fit);
    ASSERT_EQ(fit.size(), pop.size());
    for (size_t i = 0; i < pop.size(); ++i) EXPECT_EQ(fit[i], lazy->Fitness(pop[i])) << i;
    EXPECT_LE(lazy->MemoisedLists(), prepared->MemoisedLists());
  }
}

TEST(FindQuadPath, ReusedListsChangeNothingButWhatIsComputed) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  QuadSpec spec = d.q.spec;
  spec.find_path.ga.seed = 5;
  QuadListCache cache;
  auto run = [&](const std::string& key) {
    return RunFindQuadPathStage(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, spec, 2, {}, &cache, key);
  };
  absl::StatusOr<QuadPathResult> a = run("k"), b = run("k");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->reused_lists, 0u);
  EXPECT_GT(a->memoised_lists, 0u);
  EXPECT_EQ(b->reused_lists, a->memoised_lists);
  EXPECT_EQ(b->memoised_lists, 0u);  // same seed: every list it needs was there
  EXPECT_EQ(b->ga.best, a->ga.best);
  EXPECT_EQ(b->ga.best_fitness, a->ga.best_fitness);
  EXPECT_EQ(b->ga.trace.best, a->ga.trace.best);
  EXPECT_EQ(b->ga.trace.mean, a->ga.trace.mean);
  // Another seed on the same key computes only what it lacks; another key reuses nothing.
  spec.find_path.ga.seed = 6;
  absl::StatusOr<QuadPathResult> c = run("k"), fresh = run("other");
  ASSERT_TRUE(c.ok() && fresh.ok());
  EXPECT_EQ(c->reused_lists, a->memoised_lists);
  EXPECT_LT(c->memoised_lists, fresh->memoised_lists);
  EXPECT_EQ(fresh->reused_lists, 0u);
  EXPECT_EQ(c->ga.best, fresh->ga.best);
  EXPECT_EQ(c->ga.trace.mean, fresh->ga.trace.mean);
}

TEST(QuadProblem, ImportListsRejectsListsOfAnotherProblem) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  absl::StatusOr<QuadProblem> problem =
      QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, 0.5));
  ASSERT_TRUE(problem.ok());
  Rng rng(3);
  std::vector<uint64_t> pop(50);
  for (uint64_t& c : pop) c = rng.Next() & Mask(problem->bits());
  problem->Prepare(pop);
  QuadProblem::Lists bad = *problem->ExportLists();
  ASSERT_FALSE(bad.rd_items.empty());
  bad.rd_items[0] = static_cast<uint32_t>(d.fore_cs.samples.size());  // past the fore space
  const size_t before = problem->MemoisedLists();
  const absl::Status s = problem->ImportLists(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_EQ(problem->MemoisedLists(), before);
  EXPECT_EQ(problem->ImportedLists(), 0u);
  QuadProblem::Lists other;  // a default memo: another shape
  EXPECT_EQ(problem->ImportLists(other).code(), absl::StatusCode::kInvalidArgument);
}

// The join measure agrees with the trunk rule (some trunk sample matches
// exactly when it is at most 1), and an exact-list run's best candidate
// always satisfies the rule at both fore events.
TEST(MeasureTrunkJoins, AgreesWithTheTrunkRuleAndHoldsForExactLists) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const Systems sys = SystemsFor(d);
  const std::vector<BipedProblem::Pair> pairs = RandomHindPairs(sys.hind, 40, 31);
  std::mt19937_64 rng(37);
  int within = 0, outside = 0;
  constexpr double p = 0.3;
  const double t_rlu = p + d.fore_cs.timing.duty_factor - 0.5;
  for (const BipedProblem::Pair& pair : pairs) {
    // A random fore sample, and the first of the exact RD list when there is one.
    absl::StatusOr<QuadProblem> problem =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, p));
    ASSERT_TRUE(problem.ok());
    const std::vector<uint32_t> rd_list = problem->ForeRdList(pair);
    std::vector<uint32_t> fores = {static_cast<uint32_t>(rng() % d.fore_cs.samples.size())};
    if (!rd_list.empty()) fores.push_back(rd_list[0]);
    for (uint32_t f : fores) {
      QuadProblem::Candidate c{pair, {f, f}};
      const TrunkJoins j = MeasureTrunkJoins(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, d.match, c, p);
      for (auto [t, join] : {std::pair{p, j.rd}, std::pair{t_rlu, j.rlu}}) {
        const Transform H = HindBodyPoseAt(d.q.hind, d.hind_cs, pair, t);
        const Transform F = BodyPose(d.q.fore, d.fore_cs, d.fore_cs.samples[f]);
        bool match = false;
        for (const Transform& X_HF : d.trunk.X_HF) match = match || TrunkPosesMatch(H * X_HF, F, d.match);
        if (std::abs(join.normalised - 1) < 1e-9) continue;  // on the boundary: either answer
        EXPECT_EQ(match, join.normalised <= 1) << "pair " << pair.rd << "/" << pair.rlu << ", fore " << f;
        (match ? within : outside) += 1;
        EXPECT_GE(join.angle_deg, 0);
        EXPECT_LE(join.lateral_cm, join.normalised * d.match.box_cm + 1e-9);
        EXPECT_LE(join.vertical_cm, join.normalised * d.match.box_cm + 1e-9);
        EXPECT_LE(join.angle_deg, join.normalised * d.match.tolerance_rad * 180 / std::numbers::pi + 1e-9);
      }
    }
  }
  EXPECT_GT(within, 5);
  EXPECT_GT(outside, 5);
  // An exact-list run (pose grid 0) between key poses.
  QuadSpec spec = d.q.spec;
  spec.ipsilateral_phase = p;
  spec.pose_grid = 0;
  spec.find_path.ga.seed = 4;
  absl::StatusOr<QuadPathResult> r = RunFindQuadPathStage(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, spec, 2, {});
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_NE(r->best.fore.rlu, kNoSample);
  const TrunkJoins j = MeasureTrunkJoins(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, d.match, r->best, p);
  EXPECT_LE(j.rd.normalised, 1 + 1e-9);
  EXPECT_LE(j.rlu.normalised, 1 + 1e-9);
}

TEST(FindQuadPath, IsReproducibleForASeed) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  for (double p : {0.5, 0.3}) {
    SCOPED_TRACE(::testing::Message() << "p " << p);
    // Two runs on separately built problems (their memos start empty).
    // One thread against two: the lists Prepare computes in parallel change nothing.
    absl::StatusOr<QuadPathResult> a = FindPath(d, p, 11, 1), b = FindPath(d, p, 11, 2);
    ASSERT_TRUE(a.ok()) << a.status();
    ASSERT_TRUE(b.ok()) << b.status();
    EXPECT_EQ(a->ga.best, b->ga.best);
    EXPECT_EQ(a->ga.best_fitness, b->ga.best_fitness);
    EXPECT_EQ(a->ga.best_iteration, b->ga.best_iteration);
    EXPECT_EQ(a->ga.evaluations, b->ga.evaluations);
    EXPECT_EQ(a->ga.trace.best, b->ga.trace.best);
    EXPECT_EQ(a->ga.trace.mean, b->ga.trace.mean);
    EXPECT_EQ(a->best.hind.rd, b->best.hind.rd);
    EXPECT_EQ(a->best.fore.rlu, b->best.fore.rlu);
    EXPECT_EQ(a->memoised_lists, b->memoised_lists);
    // The reported best is consistent with the problem.
    absl::StatusOr<QuadProblem> problem =
        QuadProblem::Build(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, ParamsFor(d, p, d.q.spec.pose_grid));
    ASSERT_TRUE(problem.ok());
    EXPECT_EQ(a->bits, problem->bits());
    EXPECT_DOUBLE_EQ(problem->Fitness(a->ga.best), a->ga.best_fitness);
    EXPECT_GT(a->ga.best_fitness, 0.0);
    EXPECT_DOUBLE_EQ(a->ga.best_fitness, 1.0 / (1.0 + a->hind_terms.Total() + a->fore_terms.Total()));
    const QuadProblem::Candidate k = problem->Decode(a->ga.best);
    EXPECT_EQ(k.hind.rd, a->best.hind.rd);
    EXPECT_EQ(k.hind.rlu, a->best.hind.rlu);
    EXPECT_EQ(k.fore.rd, a->best.fore.rd);
    EXPECT_EQ(k.fore.rlu, a->best.fore.rlu);
    EXPECT_GT(a->memoised_lists, 0u);
  }
  QuadSpec bad = d.q.spec;
  bad.find_path.ga.population = 1;
  absl::StatusOr<QuadPathResult> r = RunFindQuadPathStage(d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, bad, 2, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("ga.population"), std::string::npos) << r.status();
}

// ---- The four-limb animation

struct QuadRun {
  QuadPathResult path;
  QuadAnimation anim;
};

QuadRun Animate(const Quad& d, double p) {
  QuadRun r;
  absl::StatusOr<QuadPathResult> path = FindPath(d, p, 3);
  EXPECT_TRUE(path.ok()) << path.status();
  if (!path.ok()) return r;
  r.path = *path;
  QuadSpec spec = d.q.spec;
  spec.ipsilateral_phase = p;
  absl::StatusOr<QuadAnimationResult> a =
      RunAnimateQuadStage(d.q.model, d.q.hind, d.hind_cs, d.q.fore, d.fore_cs, d.trunk, r.path, spec);
  EXPECT_TRUE(a.ok()) << a.status();
  if (a.ok()) r.anim = a->animation;
  return r;
}

const ChainTrack* Chain(const SkeletonTrack& t, const std::string& name) {
  for (const ChainTrack& c : t.chains)
    if (c.name == name) return &c;
  return nullptr;
}

// Frames where a chain's stance flag switches on (cyclically).
std::vector<int> Touchdowns(const ChainTrack& c) {
  std::vector<int> out;
  const int F = static_cast<int>(c.stance.size());
  for (int w = 0; w < F; ++w)
    if (c.stance[w] && !c.stance[(w + F - 1) % F]) out.push_back(w);
  return out;
}

int CyclicDistance(int a, int b, int F) {
  const int d = std::abs(a - b) % F;
  return std::min(d, F - d);
}

Vec3 Point(const ChainTrack& c, int frame, size_t point) {
  const double* p = &c.positions_cm[(static_cast<size_t>(frame) * c.point_names.size() + point) * 3];
  return {p[0], p[1], p[2]};
}

TEST(AnimateQuadGait, HalfPhasePutsTheRightHindAndLeftForeTouchdownsTogether) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const QuadRun r = Animate(d, 0.5);
  const SkeletonTrack& t = r.anim.track;
  ASSERT_EQ(t.frames, kFrames);
  std::vector<std::string> names;
  for (const ChainTrack& c : t.chains) names.push_back(c.name);
  ASSERT_EQ(names, (std::vector<std::string>{"hind_right", "hind_left", "fore_right", "fore_left", "trunk"}));
  const std::vector<int> hr = Touchdowns(*Chain(t, "hind_right")), fl = Touchdowns(*Chain(t, "fore_left"));
  const std::vector<int> hl = Touchdowns(*Chain(t, "hind_left")), fr = Touchdowns(*Chain(t, "fore_right"));
  ASSERT_EQ(hr.size(), 1u);
  ASSERT_EQ(fl.size(), 1u);
  ASSERT_EQ(hl.size(), 1u);
  ASSERT_EQ(fr.size(), 1u);
  EXPECT_LE(CyclicDistance(hr[0], fl[0], kFrames), 1) << "hind right " << hr[0] << ", fore left " << fl[0];
  // And the other diagonal pair: left hind with right fore, half a cycle on.
  EXPECT_LE(CyclicDistance(hl[0], fr[0], kFrames), 1) << "hind left " << hl[0] << ", fore right " << fr[0];
  EXPECT_LE(CyclicDistance(hr[0], hl[0], kFrames), kFrames / 2);
  EXPECT_EQ(hr[0], 0);
  EXPECT_EQ(r.anim.phase_frames, kFrames / 2);
  EXPECT_DOUBLE_EQ(r.anim.ipsilateral_phase, 0.5);
}

TEST(AnimateQuadGait, TheForeRightTouchdownLandsAtTheRoundedPhaseFrame) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  for (double p : {0.3, 0.33, 0.8}) {
    SCOPED_TRACE(::testing::Message() << "p " << p);
    const QuadRun r = Animate(d, p);
    const int P = static_cast<int>(std::lround(p * kFrames));
    EXPECT_EQ(r.anim.phase_frames, P);
    EXPECT_DOUBLE_EQ(r.anim.ipsilateral_phase, static_cast<double>(P) / kFrames);
    const std::vector<int> fr = Touchdowns(*Chain(r.anim.track, "fore_right"));
    ASSERT_EQ(fr.size(), 1u);
    EXPECT_EQ(fr[0], P);
    const std::vector<int> hr = Touchdowns(*Chain(r.anim.track, "hind_right"));
    ASSERT_EQ(hr.size(), 1u);
    EXPECT_EQ(hr[0], 0);
    // The fore animation is shown shifted by P frames.
    ASSERT_EQ(r.anim.fore_frame.size(), static_cast<size_t>(kFrames));
    for (int w = 0; w < kFrames; ++w) EXPECT_EQ(r.anim.fore_frame[w], (w - P + kFrames) % kFrames);
  }
}

// Between consecutive stance frames (cyclically; the wrap from the last frame
// to frame 0 is one stride of the chain's system forward) a stance end
// effector moves by at most twice its system's largest stance drift; this
// covers the fore system's loop between world frames P - 1 and P.
TEST(AnimateQuadGait, NoStanceFootSlipsInTheComposedTrack) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  for (double p : {0.5, 0.3, 0.8}) {
    SCOPED_TRACE(::testing::Message() << "p " << p);
    const QuadRun r = Animate(d, p);
    const QuadAnimation& a = r.anim;
    ASSERT_EQ(a.track.frames, kFrames);
    const int F = kFrames, P = a.phase_frames;
    int across_loop = 0, across_wrap = 0;
    for (const ChainTrack& c : a.track.chains) {
      if (c.kind != "limb") continue;
      const bool fore = c.name.rfind("fore_", 0) == 0;
      const GaitAnimation& sys = fore ? a.fore : a.hind;
      const double limit = 2 * sys.max_stance_slip_cm + kStanceStepTolCm;
      const size_t ee = c.point_names.size() - 1;
      int stance_steps = 0;
      for (int w = 0; w < F; ++w) {
        const int next = (w + 1) % F;
        if (!c.stance[w] || !c.stance[next]) continue;
        Vec3 b = Point(c, next, ee);
        if (next == 0) {
          b.z += sys.timing.stride_cm;
          ++across_wrap;
        }
        const double moved = Norm(b - Point(c, w, ee));
        EXPECT_LE(moved, limit) << c.name << " frames " << w << " -> " << next;
        ++stance_steps;
        if (fore && next == P) ++across_loop;
      }
      EXPECT_GT(stance_steps, F / 3) << c.name;
    }
    EXPECT_GE(across_loop, 1) << "no fore foot is down across the fore loop";
    EXPECT_GE(across_wrap, 1);
    // Slips are bounded and small against the stride (the check is not
    // vacuous because of a huge allowance).
    EXPECT_LT(a.hind.max_stance_slip_cm, 0.1 * a.hind.timing.stride_cm);
    EXPECT_LT(a.fore.max_stance_slip_cm, 0.1 * a.fore.timing.stride_cm);
  }
}

// The composition: the chains' roots are the two body frames, the trunk runs
// from the hind root to the fore root, and the fore system stays on average
// the neutral trunk's forward extent ahead.
TEST(AnimateQuadGait, ChainsTrunkAndForeBodyFrameAreConsistent) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const QuadRun r = Animate(d, 0.3);
  const QuadAnimation& a = r.anim;
  ASSERT_EQ(a.X_WF.size(), static_cast<size_t>(kFrames));
  const ChainTrack& trunk = *Chain(a.track, "trunk");
  EXPECT_EQ(trunk.kind, "trunk");
  EXPECT_TRUE(trunk.stance.empty());
  EXPECT_EQ(trunk.point_names.front(), "hind_root");
  EXPECT_EQ(trunk.point_names.back(), "fore_root");
  ASSERT_EQ(a.trunk_length_cm.size(), static_cast<size_t>(kFrames));
  double mean_dz = 0;
  for (int w = 0; w < kFrames; ++w) {
    const Transform& H = a.hind.root_pose[w];
    const Transform& F = a.X_WF[w];
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(Point(trunk, w, 0)[k], H.p[k], kExactTol);
      EXPECT_NEAR(Point(trunk, w, trunk.point_names.size() - 1)[k], F.p[k], kExactTol);
      EXPECT_NEAR(Point(*Chain(a.track, "hind_right"), w, 0)[k], H.p[k], kExactTol);
      EXPECT_NEAR(Point(*Chain(a.track, "fore_left"), w, 0)[k], F.p[k], kExactTol);
    }
    EXPECT_NEAR(a.trunk_length_cm[w], Norm(F.p - H.p), kExactTol);
    // The fore body frame is the fore animation's, moved along z only.
    const Transform& G = a.fore.root_pose[a.fore_frame[w]];
    for (int m = 0; m < 9; ++m) EXPECT_NEAR(F.R.m[m], G.R.m[m], kExactTol);
    EXPECT_NEAR(F.p.x, G.p.x, kExactTol);
    EXPECT_NEAR(F.p.y, G.p.y, kExactTol);
    // The relative angles are those of R_WH^T R_WF.
    const Vec3 rel = EulerFromRotation(H.R.Transposed() * F.R);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(a.trunk_angles_rad[3 * w + k], rel[k], kExactTol);
    mean_dz += (F.p.z - H.p.z) / kFrames;
  }
  EXPECT_NEAR(mean_dz, d.trunk.p_HF0_cm.z, 1e-6);
  const TrunkObservables o = ComputeTrunkObservables(a);
  const auto [lo, hi] = std::minmax_element(a.trunk_length_cm.begin(), a.trunk_length_cm.end());
  EXPECT_NEAR(o.length_change_cm, *hi - *lo, kExactTol);
  EXPECT_GT(o.length_change_cm, 0.0);
  double pitch_lo = 1e9, pitch_hi = -1e9;
  for (int w = 0; w < kFrames; ++w) {
    pitch_lo = std::min(pitch_lo, a.trunk_angles_rad[3 * w]);
    pitch_hi = std::max(pitch_hi, a.trunk_angles_rad[3 * w]);
  }
  EXPECT_NEAR(o.dorsoventral_deg, (pitch_hi - pitch_lo) * 180 / std::numbers::pi, 1e-9);
}

// ---- Exports of a small run

// Brackets balance outside strings, properly nested.
bool BalancedJson(const std::string& s, std::string* why) {
  std::vector<char> stack;
  bool in_string = false;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (in_string) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        in_string = false;
      continue;
    }
    if (c == '"')
      in_string = true;
    else if (c == '{' || c == '[')
      stack.push_back(c);
    else if (c == '}' || c == ']') {
      if (stack.empty() || stack.back() != (c == '}' ? '{' : '[')) {
        *why = "mismatched '" + std::string(1, c) + "' at " + std::to_string(i);
        return false;
      }
      stack.pop_back();
    }
  }
  if (in_string || !stack.empty()) *why = "unterminated";
  return !in_string && stack.empty();
}

int Count(const std::string& s, const std::string& what) {
  int n = 0;
  for (size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

std::vector<std::string> Lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

TEST(QuadExports, AnimationJsonCsvBvhAndSvgsOfASmallRun) {
  const Quad& d = TheQuad();
  ASSERT_TRUE(d.ok);
  const QuadRun r = Animate(d, 0.3);
  const QuadAnimation& a = r.anim;
  const int F = kFrames;

  // animation.json: five chains, in order, four limbs and the trunk.
  const std::string json = AnimationJson(d.q.model.name, "quad", 1.5, a.track);
  std::string why;
  EXPECT_TRUE(BalancedJson(json, &why)) << why;
  EXPECT_NE(json.find("\"kind\":\"quad\""), std::string::npos);
  EXPECT_NE(json.find("\"frames\":" + std::to_string(F)), std::string::npos);
  const size_t chains_begin = json.find("\"chains\":["), chains_end = json.find("],\"events\":[");
  ASSERT_NE(chains_begin, std::string::npos);
  ASSERT_NE(chains_end, std::string::npos);
  const std::string chains = json.substr(chains_begin, chains_end - chains_begin);
  EXPECT_TRUE(BalancedJson(chains.substr(9) + "]", &why)) << why;  // the chains array alone
  EXPECT_EQ(Count(chains, "{\"name\":\""), 5);
  EXPECT_EQ(Count(chains, "\"kind\":\"limb\""), 4);
  EXPECT_EQ(Count(chains, "\"kind\":\"trunk\""), 1);
  EXPECT_EQ(Count(chains, "\"positions_cm\":["), 5);
  size_t from = 0;
  for (const char* name : {"hind_right", "hind_left", "fore_right", "fore_left", "trunk"}) {
    const size_t next = chains.find(std::string("{\"name\":\"") + name + "\"", from);
    EXPECT_NE(next, std::string::npos) << name << " missing or out of order";
    if (next == std::string::npos) break;
    from = next;
  }

  // animation.bvh: re-parsed and posed as Blender and Assimp read it (the
  // independent reader of tests/core/bvh_reader.h): one connected body whose
  // joints sit on the track's points, the roots on the two body frames.
  const std::string bvh_text = QuadAnimationBvh(d.q.model.hind, *d.q.model.fore, a.Frames(), a.track, 1.5);
  EXPECT_EQ(bvh_text.rfind("HIERARCHY\nROOT hind_root", 0), 0u);
  bvh::Bvh bvh;
  std::string why_bvh;
  ASSERT_TRUE(bvh::BvhParser(bvh_text).Parse(&bvh, &why_bvh)) << why_bvh;
  std::vector<const bvh::BvhJoint*> bvh_joints;
  bvh::BvhJoints(*bvh.root, &bvh_joints);
  const ChainTrack& trunk = *Chain(a.track, "trunk");
  const size_t inner = trunk.point_names.size() - 2;
  const size_t hind_joints = d.q.model.hind.joints.size(), fore_joints = d.q.model.fore->joints.size();
  ASSERT_EQ(bvh_joints.size(), 1 + 2 * hind_joints + inner + 1 + 2 * fore_joints);
  // 6 channels on the root and the trunk joints (the trunk is not rigid), 3
  // rotation channels on every limb joint (the fixture's limbs do not translate).
  for (const bvh::BvhJoint* j : bvh_joints) {
    const bool trunk_joint = j == bvh_joints[0] || j->name == "fore_root" || j->name.rfind("trunk_", 0) == 0;
    EXPECT_EQ(j->channels.size(), trunk_joint ? 6u : 3u) << j->name;
  }
  EXPECT_EQ(bvh.frames, F);
  ASSERT_EQ(bvh.motion.size(), static_cast<size_t>(F));
  for (int w = 0; w < F; ++w) {
    std::map<std::string, refmath::Mat4> world;
    size_t col = 0;
    ASSERT_TRUE(bvh::PoseBvh(*bvh.root, refmath::Eye(), bvh.motion[w], &col, &world));
    ASSERT_EQ(col, bvh.motion[w].size());
    // The root is the hind body frame; fore_root the fore body frame.
    for (const auto& [name, X] : {std::pair{"hind_root", &a.hind.root_pose[w]}, std::pair{"fore_root", &a.X_WF[w]}}) {
      const refmath::Mat4& M = world.at(name);
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(M[i][3], X->p[i], 1e-4) << name << " frame " << w;
        for (int j = 0; j < 3; ++j) EXPECT_NEAR(M[i][j], X->R(i, j), 1e-6) << name << " frame " << w;
      }
    }
    // Every limb joint and trunk point where the track has it.
    for (const ChainTrack& c : a.track.chains) {
      for (size_t k = 0; k < c.point_names.size(); ++k) {
        if (c.kind == "limb" && k == 0) continue;  // the limb root: the body frame
        const std::string& p = c.point_names[k];
        const std::string name = c.kind == "trunk" ? (k == 0 ? "hind_root" : p == "fore_root" ? p : "trunk_" + p)
                                                   : c.name + "_" + p;
        const Vec3 want = Point(c, w, k);
        const refmath::Mat4& M = world.at(name);
        for (int i = 0; i < 3; ++i) EXPECT_NEAR(M[i][3], want[i], 1e-3) << name << " frame " << w;
      }
    }
  }

  // animation.csv: a header and one row per frame, all of the same width.
  const std::string csv = SkeletonTrackCsv(a.track);
  const std::vector<std::string> csv_lines = Lines(csv);
  ASSERT_EQ(csv_lines.size(), static_cast<size_t>(F + 1));
  size_t want_columns = 2;
  for (const ChainTrack& c : a.track.chains) want_columns += 3 * c.point_names.size() + (c.stance.empty() ? 0 : 1);
  for (size_t i = 0; i < csv_lines.size(); ++i)
    EXPECT_EQ(static_cast<size_t>(Count(csv_lines[i], ",")) + 1, want_columns) << "line " << i;
  EXPECT_EQ(csv_lines[0].rfind("frame,t,hind_right_", 0), 0u);
  EXPECT_NE(csv_lines[0].find("trunk_fore_root_z_cm"), std::string::npos);
  EXPECT_NE(csv_lines[0].find("fore_left_stance"), std::string::npos);
  EXPECT_EQ(csv_lines[1].rfind("0,0.000000,", 0), 0u);

  // The key-pose and trackway pictures: well-formed SVG with every chain and
  // both kinds of prints.
  const std::string keys = SkeletonKeyPosesSvg("synthetic: key poses", a.track);
  EXPECT_EQ(keys.rfind("<svg", 0), 0u);
  EXPECT_NE(keys.find("</svg>"), std::string::npos);
  EXPECT_EQ(Count(keys, "<polyline"), 4 * 2 * 5);  // 4 key events x 2 views x 5 chains
  Trackway pes = ComputeTrackway(a.hind), manus = ComputeTrackway(a.fore);
  const std::string track = QuadTrackwaySvg("synthetic: trackway", pes, manus);
  EXPECT_EQ(track.rfind("<svg", 0), 0u);
  EXPECT_NE(track.find("</svg>"), std::string::npos);
  EXPECT_EQ(Count(track, "<rect x="), static_cast<int>(pes.right_prints_cm.size() + pes.left_prints_cm.size()));
  EXPECT_EQ(Count(track, "<ellipse"), static_cast<int>(manus.right_prints_cm.size() + manus.left_prints_cm.size()));
  EXPECT_GT(Count(track, "<ellipse"), 0);
}

}  // namespace
}  // namespace gaga
