// The quadrupedal trunk (§11): Explore Trunk Space, the orientation/position
// index of a constrained space, and the trunk constraint that prunes the hind
// and fore constrained spaces to the samples the trunk can connect.
//
// Frames. Each limb system has a body frame B at its root, world-aligned at
// the neutral pose (the LROM space stores its pose: p_WB = root position,
// R_WB = RotationFromEuler(pitch, yaw, roll)). The hind body frame is H and
// the fore body frame F. The trunk space holds X_HF for every trunk sample.
// Both systems' spaces share the world's x (lateral) and y (up) axes; their
// forward (z) origins differ, and the constraint ignores z (§11).
#ifndef GAGA_CORE_TRUNK_H_
#define GAGA_CORE_TRUNK_H_

#include <cmath>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "core/explore.h"
#include "core/math.h"
#include "core/model.h"
#include "core/organize.h"

namespace gaga {

struct TrunkSamplingParams {
  int mediolateral_samples = 21;  // >= 1 (1: no mediolateral bending); odd keeps neutral
  int dorsoventral_samples = 21;  // >= 1
};

// A typed index into TrunkSpace (mediolateral-major).
struct TrunkSampleIndex {
  uint32_t value = 0;
};

// The sampled trunk ROM. The neutral trunk is a straight column of length
// trunk.length_cm from the hind root to the fore root, rising by the
// difference of the two neutral root heights; its n vertebral joints split it
// into n equal segments. Trunk sample (i, j) bends every joint by
// u_i * mediolateral_deg about the segment's vertical axis and
// w_j * dorsoventral_deg about its lateral axis, u and w evenly spaced in
// [-1, 1] (0 when a count is 1).
struct TrunkSpace {
  int ml_samples = 0, dv_samples = 0;
  int vertebra_count = 0;
  double length_cm = 0;
  Vec3 p_HF0_cm;                      // fore root in H at neutral
  std::vector<double> ml_value;       // (ml_samples) normalised u
  std::vector<double> dv_value;       // (dv_samples) normalised w
  std::vector<Transform> X_HF;        // (ml_samples x dv_samples) fore body frame in H, cm
  double max_reach_cm = 0;            // max |p_HF| over the samples

  int size() const { return ml_samples * dv_samples; }
  const Transform& at(TrunkSampleIndex s) const { return X_HF[s.value]; }
};

// Samples the trunk ROM. hind/fore_height_cm are the two neutral root
// heights. Fails with INVALID_ARGUMENT naming quad.trunk_samples.* or the
// model's trunk field when the counts are < 1 or > 201, the trunk is shorter
// than the height difference of the roots, or has no vertebrae or more than
// kMaxVertebrae; CANCELLED when control.cancelled is raised (polled every
// trunk sample: vertebra_count transform products). Progress per ML row.
absl::Status ExploreTrunk(const Trunk& trunk, double hind_height_cm, double fore_height_cm,
                          const TrunkSamplingParams& params, TrunkSpace* out, const StageControl& control = {});

// X_HF of a trunk bent by normalised amounts (u, w) (see TrunkSpace).
Transform TrunkTransform(const Trunk& trunk, const Vec3& p_HF0_cm, double u, double w);

// The trunk matching rule (§11): a body pose X_a (predicted) matches a stored
// sample pose X_b when the rotation between them is at most `tolerance_rad`
// (geodesic angle, so the rule is the same from either side) and their x and
// y differ by at most `box_cm` each; z is free.
struct TrunkMatch {
  double tolerance_rad = 0;
  double box_cm = 0;
  // The rotation test as a bound on trace(Ra^T Rb): 1 + 2 cos(tolerance_rad).
  double MinTrace() const { return 1 + 2 * std::cos(tolerance_rad); }
};

// An index over some samples of a constrained space by root x and y, the x
// and y components of the body's forward axis (R_WB e_z) and the x component
// of its up axis (R_WB e_y): a dense 5-D grid whose cells are as wide as the
// radii given to Build (measured fastest: narrower cells cost more cell visits,
// wider ones more entry tests), so a query with those radii meets 2 or 3
// cells per axis; larger radii meet more. A rotation within angle a of another
// moves each of those unit-vector components by at most a, so the grid never
// misses a match. Immutable after Build; queries are thread-safe.
class PoseIndex {
 public:
  struct Entry {
    float v[5];       // x, y (cm), forward x, forward y, up x
    float R[9];       // R_WB, row-major
    uint32_t item;    // position into cs.samples
    float rank;       // rank[item] when Build got a rank, else 0 (kept here: no lookup while scanning)
  };
  static_assert(sizeof(Entry) == 64, "one cache line per entry");
  // Indexes cs.samples[items[k]] (poses by BodyPose) with cells
  // position_radius_cm (x, y) and tolerance_rad (axis components) wide.
  // Within a cell, entries are ordered by (rank[item], item) when `rank` is
  // given (indexed by item), else in the order of `items` (every caller
  // passes ascending items).
  void Build(const LimbSpace& space, const ConstrainedSpace& cs, const std::vector<uint32_t>& items,
             double position_radius_cm, double tolerance_rad, const std::vector<float>* rank = nullptr);
  // Indexes arbitrary poses; entry k gets item = items[k].
  void BuildFromPoses(const std::vector<Transform>& poses, const std::vector<uint32_t>& items,
                      double position_radius_cm, double tolerance_rad, const std::vector<float>* rank = nullptr);
  // Calls visit(cell, begin, end) for each grid cell the query ball meets
  // ([begin, end) into entries()), until visit returns false. Returns false
  // iff a visit returned false.
  template <typename Visit>
  bool ForEachCell(const Transform& X, double position_radius_cm, double tolerance_rad, Visit&& visit) const;
  // Calls visit(entry) for every entry with geodesic rotation angle to X.R at
  // most tolerance_rad and |x|, |y| offsets at most position_radius_cm (tested
  // in float with a small slack, so callers confirm a candidate with
  // TrunkPosesMatch in double), until visit returns false. Returns false iff a
  // visit returned false.
  template <typename Visit>
  bool ForEachMatch(const Transform& X, double position_radius_cm, double tolerance_rad, Visit&& visit) const;
  // The float pre-test of ForEachMatch for one entry (q from QueryVector).
  static bool PreMatch(const Entry& e, const double q[5], const double Rq[9], double r_cm, double min_trace);
  static void QueryVector(const Transform& X, double q[5], double Rq[9]);
  // Calls visit(cell, begin, end) for every non-empty cell.
  template <typename Visit>
  void ForAllCells(Visit&& visit) const {
    for (int64_t c = 0; c + 1 < static_cast<int64_t>(cell_start_.size()); ++c)
      if (cell_start_[c] != cell_start_[c + 1]) visit(c, cell_start_[c], cell_start_[c + 1]);
  }
  const std::vector<Entry>& entries() const { return entries_; }
  size_t size() const { return entries_.size(); }

  int64_t cell_count() const { return static_cast<int64_t>(cell_start_.size()) - 1; }

 private:
  double min_[5] = {}, cell_[5] = {1, 1, 1, 1, 1};
  int64_t n_[5] = {1, 1, 1, 1, 1};
  std::vector<Entry> entries_;        // grouped by cell
  std::vector<uint32_t> cell_start_;  // (cells + 1) CSR offsets into entries_
};

// Body pose of a stored sample: X_WB from its position and angles.
Transform SamplePose(const LimbSpace& space, uint32_t sample);

// The body pose of a constrained space's sample in the frame of its trackway:
// SamplePose moved by the space's lateral shift (organize.step_width_cm), so
// x = 0 is the trackway's midline for both the hind and the fore system.
Transform BodyPose(const LimbSpace& space, const ConstrainedSpace& cs, uint32_t sample);

// The exact rule of TrunkMatch between a predicted pose and a sample's pose.
bool TrunkPosesMatch(const Transform& predicted, const Transform& sample, const TrunkMatch& match);
// The same rule with match.MinTrace() computed once by the caller (hot loops).
inline bool TrunkPosesMatch(const Transform& a, const Transform& b, double box_cm, double min_trace) {
  if (std::fabs(a.p.x - b.p.x) > box_cm || std::fabs(a.p.y - b.p.y) > box_cm) return false;
  double trace = 0;
  for (int m = 0; m < 9; ++m) trace += a.R.m[m] * b.R.m[m];
  return trace >= min_trace;
}

struct TrunkConstraintStats {
  int64_t hind_before = 0, hind_after = 0;
  int64_t fore_before = 0, fore_after = 0;
  double hind_seconds = 0, fore_seconds = 0;  // wall-clock time of the two phases (for benchmarks)
};

// Predictions (kept hind sample, trunk sample) indexed at once by the fore
// phase of ApplyTrunkConstraint (only those near some fore sample count): a
// batch of 4 M takes about 200 MB while built.
inline constexpr int64_t kTrunkPredictionBatch = int64_t{1} << 22;

// Keeps the hind samples h for which some trunk sample s and fore sample f
// match (X_h * X_HF(s) matches X_f), and the fore samples reached that way.
// Writes the pruned constrained spaces (samples, back and slice data rebuilt;
// grid, timing and the box summary kept). Deterministic for any thread count.
// Fails with FAILED_PRECONDITION naming quad.trunk_tolerance_deg when either
// space, or its back data, becomes empty; CANCELLED on cancel.
//
// Both phases first test a prediction, and a whole 3 x 3 block of trunk
// samples, against dense bitmaps of the cells near the fore samples (exact
// necessary conditions, so nothing that matches is skipped) and only then
// query a grid of poses with the exact rule. The hind phase stops at a hind
// sample's first match. The fore phase indexes, of the kept hind samples'
// predictions, those near some fore sample, in batches of whole kept hind
// samples, at most kTrunkPredictionBatch predictions a batch (or one hind
// sample's when that is more), and looks each fore sample not yet reached up
// in every batch in turn; the result depends neither on the batch size nor on
// the thread count. Memory: about 150 bytes per fore sample (pose and
// index), 96 per kept hind sample, 60 per indexed prediction and three
// bitmaps of at most 2 MB each (twice that once dilated).
absl::Status ApplyTrunkConstraint(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                  const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, const TrunkMatch& match,
                                  int threads, const StageControl& control, ConstrainedSpace* hind_out,
                                  ConstrainedSpace* fore_out, TrunkConstraintStats* stats);
// The same with another batch bound (>= 1; INVALID_ARGUMENT otherwise), for
// tests (many batches on a small space) and benchmarks.
absl::Status ApplyTrunkConstraint(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                  const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, const TrunkMatch& match,
                                  int threads, const StageControl& control, ConstrainedSpace* hind_out,
                                  ConstrainedSpace* fore_out, TrunkConstraintStats* stats,
                                  int64_t max_batch_predictions);

// Rebuilds `in` keeping the samples with keep[i] != 0 (i into in.samples).
// Fails with FAILED_PRECONDITION (message prefixed by `what`) when nothing, or
// no back sample, is kept.
absl::Status PruneConstrainedSpace(const LimbSpace& space, const ConstrainedSpace& in, const std::vector<uint8_t>& keep,
                                   const char* what, ConstrainedSpace* out);

// ---- implementation of the template

// Slack of the float pre-test on the trace of Ra^T Rb: each float entry of R
// is off by at most 2^-24 relative, so the trace by at most 3 * 2^-24 (about
// 1.8e-7). Widening the angle by 1e-5 rad moves the threshold by only
// 2 sin(tol) * 1e-5, too little below about 1 degree (an exact match could be
// skipped at tol = 0.01 deg), hence this fixed margin.
inline constexpr double kPreMatchTraceSlack = 1e-6;

inline void PoseIndex::QueryVector(const Transform& X, double q[5], double Rq[9]) {
  q[0] = X.p.x;
  q[1] = X.p.y;
  q[2] = X.R(0, 2);
  q[3] = X.R(1, 2);
  q[4] = X.R(0, 1);
  for (int m = 0; m < 9; ++m) Rq[m] = X.R.m[m];
}

inline bool PoseIndex::PreMatch(const Entry& e, const double q[5], const double Rq[9], double r_cm, double min_trace) {
  if (std::fabs(e.v[0] - q[0]) > r_cm || std::fabs(e.v[1] - q[1]) > r_cm) return false;
  // Geodesic angle <= tol  <=>  trace(Ra^T Rb) >= 1 + 2 cos(tol).
  double tr = 0;
  for (int m = 0; m < 9; ++m) tr += Rq[m] * e.R[m];
  return tr >= min_trace;
}

template <typename Visit>
bool PoseIndex::ForEachCell(const Transform& X, double r_cm, double tol, Visit&& visit) const {
  if (entries_.empty()) return true;
  double q[5], Rq[9];
  QueryVector(X, q, Rq);
  const double rad[5] = {r_cm, r_cm, tol, tol, tol};
  // Per axis: the cells the ball [q - r, q + r] meets.
  int64_t lo[5], hi[5];
  for (int k = 0; k < 5; ++k) {
    lo[k] = std::max<int64_t>(0, static_cast<int64_t>(std::floor((q[k] - rad[k] - min_[k]) / cell_[k])));
    hi[k] = std::min<int64_t>(n_[k] - 1, static_cast<int64_t>(std::floor((q[k] + rad[k] - min_[k]) / cell_[k])));
    if (lo[k] > hi[k]) return true;
  }
  for (int64_t a = lo[0]; a <= hi[0]; ++a)
    for (int64_t b = lo[1]; b <= hi[1]; ++b)
      for (int64_t d = lo[2]; d <= hi[2]; ++d)
        for (int64_t e = lo[3]; e <= hi[3]; ++e) {
          const int64_t base = (((a * n_[1] + b) * n_[2] + d) * n_[3] + e) * n_[4];
          for (int64_t f = lo[4]; f <= hi[4]; ++f) {
            const uint32_t begin = cell_start_[base + f], end = cell_start_[base + f + 1];
            if (begin != end && !visit(base + f, begin, end)) return false;
          }
        }
  return true;
}
template <typename Visit>
bool PoseIndex::ForEachMatch(const Transform& X, double r_cm, double tol, Visit&& visit) const {
  // Float entries: widen the radii slightly; callers confirm exactly.
  r_cm += 1e-3;
  tol += 1e-5;
  double q[5], Rq[9];
  QueryVector(X, q, Rq);
  const double min_trace = 1 + 2 * std::cos(tol) - kPreMatchTraceSlack;
  return ForEachCell(X, r_cm, tol, [&](int64_t, uint32_t begin, uint32_t end) {
    for (uint32_t k = begin; k < end; ++k) {
      if (PreMatch(entries_[k], q, Rq, r_cm, min_trace) && !visit(entries_[k])) return false;
    }
    return true;
  });
}

}  // namespace gaga

#endif  // GAGA_CORE_TRUNK_H_
