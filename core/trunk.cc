#include "core/trunk.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "core/parallel.h"

namespace gaga {

using internal::ParallelFor;

namespace {

constexpr double kCellRadii = 1.0;

// Sizes a dense 5-D grid over [lo, hi] (x, y, forward x, forward y, up x) with
// cells kCellRadii radii wide (r along x and y, a along the axis components),
// coarsened by 1.25 while it has more than max_cells cells. An empty set
// (empty) gets one cell. Writes min, cell and n; returns the cell count.
int64_t SizeGrid(const double lo[5], const double hi[5], bool empty, double r, double a, int64_t max_cells,
                 double min[5], double cell[5], int64_t n[5], double cell_radii = kCellRadii) {
  for (int k = 0; k < 5; ++k) cell[k] = std::max(cell_radii * (k < 2 ? r : a), 1e-9);
  for (int round = 0;; ++round) {
    int64_t cells = 1;
    for (int k = 0; k < 5; ++k) {
      min[k] = empty ? 0 : lo[k];
      n[k] = empty ? 1 : static_cast<int64_t>(std::floor((hi[k] - lo[k]) / cell[k])) + 1;
      cells *= n[k];
    }
    if (cells <= max_cells || round > 40) return cells;
    for (int k = 0; k < 5; ++k) cell[k] *= 1.25;
  }
}

}  // namespace

namespace {

// Evenly spaced normalised values in [-1, 1]; {0} for a count of 1.
std::vector<double> NormalisedGrid(int n) {
  std::vector<double> v(n, 0.0);
  for (int i = 0; i < n && n > 1; ++i) v[i] = -1.0 + 2.0 * i / (n - 1);
  return v;
}

}  // namespace

Transform TrunkTransform(const Trunk& trunk, const Vec3& p_HF0, double u, double w) {
  const int n = trunk.vertebra_count;
  const double L = trunk.length_cm;
  // The column's incline: a turn about x that takes e_z to p_HF0 / L.
  const double incline = -std::asin(std::clamp(p_HF0.y / L, -1.0, 1.0));
  const Transform R_inc = Transform::Rotation(RotationFromEuler({incline, 0, 0}));
  // One vertebral joint: bend (mediolateral about y, dorsoventral about x),
  // then one segment along the column.
  const Transform joint = Transform::Rotation(RotationFromEuler(
                              {w * trunk.dorsoventral_deg * kDegToRad, u * trunk.mediolateral_deg * kDegToRad, 0})) *
                          Transform::Translation({0, 0, L / n});
  Transform X = R_inc;
  for (int i = 0; i < n; ++i) X = X * joint;
  return X * R_inc.Inverse();
}

absl::Status ExploreTrunk(const Trunk& trunk, double hind_height_cm, double fore_height_cm,
                          const TrunkSamplingParams& params, TrunkSpace* out, const StageControl& control) {
  if (params.mediolateral_samples < 1 || params.mediolateral_samples > 201) {
    return absl::InvalidArgumentError("quad.trunk_samples.mediolateral: must be in [1, 201]");
  }
  if (params.dorsoventral_samples < 1 || params.dorsoventral_samples > 201) {
    return absl::InvalidArgumentError("quad.trunk_samples.dorsoventral: must be in [1, 201]");
  }
  if (trunk.vertebra_count < 1 || trunk.vertebra_count > kMaxVertebrae) {
    return absl::InvalidArgumentError(absl::StrCat("trunk.vertebra_count: must be in [1, ", kMaxVertebrae, "]"));
  }
  const double dh = fore_height_cm - hind_height_cm;
  if (!(trunk.length_cm > std::fabs(dh))) {
    return absl::InvalidArgumentError(absl::StrCat("trunk.length_cm: ", trunk.length_cm,
                                                   " cm is not longer than the height difference of the roots (",
                                                   std::fabs(dh), " cm)"));
  }
  TrunkSpace t;
  t.ml_samples = params.mediolateral_samples;
  t.dv_samples = params.dorsoventral_samples;
  t.vertebra_count = trunk.vertebra_count;
  t.length_cm = trunk.length_cm;
  t.p_HF0_cm = {0, dh, std::sqrt(trunk.length_cm * trunk.length_cm - dh * dh)};
  t.ml_value = NormalisedGrid(t.ml_samples);
  t.dv_value = NormalisedGrid(t.dv_samples);
  t.X_HF.reserve(t.size());
  for (size_t i = 0; i < t.ml_value.size(); ++i) {
    for (double w : t.dv_value) {
      if (control.IsCancelled()) return absl::CancelledError("explore trunk: cancelled");
      t.X_HF.push_back(TrunkTransform(trunk, t.p_HF0_cm, t.ml_value[i], w));
      t.max_reach_cm = std::max(t.max_reach_cm, Norm(t.X_HF.back().p));
    }
    if (control.on_progress) control.on_progress(static_cast<double>(i + 1) / static_cast<double>(t.ml_value.size()));
  }
  *out = std::move(t);
  return absl::OkStatus();
}

Transform SamplePose(const LimbSpace& space, uint32_t sample) {
  const float* p = &space.positions_cm[3 * static_cast<size_t>(sample)];
  const float* a = &space.angles_rad[3 * static_cast<size_t>(sample)];
  return {RotationFromEuler({a[0], a[1], a[2]}), {p[0], p[1], p[2]}};
}

Transform BodyPose(const LimbSpace& space, const ConstrainedSpace& cs, uint32_t sample) {
  Transform X = SamplePose(space, sample);
  X.p.x += cs.grid.shift_x_cm;
  return X;
}

bool TrunkPosesMatch(const Transform& a, const Transform& b, const TrunkMatch& match) {
  return TrunkPosesMatch(a, b, match.box_cm, match.MinTrace());
}

void PoseIndex::Build(const LimbSpace& space, const ConstrainedSpace& cs, const std::vector<uint32_t>& items,
                      double position_radius_cm, double tolerance_rad, const std::vector<float>* rank) {
  std::vector<Transform> poses;
  poses.reserve(items.size());
  for (uint32_t item : items) poses.push_back(BodyPose(space, cs, cs.samples[item]));
  BuildFromPoses(poses, items, position_radius_cm, tolerance_rad, rank);
}

void PoseIndex::BuildFromPoses(const std::vector<Transform>& poses, const std::vector<uint32_t>& items,
                               double position_radius_cm, double tolerance_rad, const std::vector<float>* rank) {
  // Slack as in ForEachMatch, so widened queries still meet at most 2 cells per axis.
  const double r = position_radius_cm + 2e-3, a = tolerance_rad + 2e-5;
  std::vector<Entry> raw;
  raw.reserve(items.size());
  double lo[5], hi[5];
  for (int k = 0; k < 5; ++k) lo[k] = 1e300, hi[k] = -1e300;
  for (size_t n = 0; n < items.size(); ++n) {
    const Transform& X = poses[n];
    const uint32_t item = items[n];
    double q[5], Rq[9];
    QueryVector(X, q, Rq);
    Entry e;
    for (int k = 0; k < 5; ++k) {
      e.v[k] = static_cast<float>(q[k]);
      lo[k] = std::min(lo[k], q[k]);
      hi[k] = std::max(hi[k], q[k]);
    }
    for (int m = 0; m < 9; ++m) e.R[m] = static_cast<float>(Rq[m]);
    e.item = item;
    e.rank = rank ? (*rank)[item] : 0.0f;
    raw.push_back(e);
  }
  // Cells kCellRadii radii wide, coarsened while the grid is too large.
  const int64_t cells = SizeGrid(lo, hi, raw.empty(), r, a, int64_t{1} << 22, min_, cell_, n_);
  auto cell_of = [&](const Entry& e) {
    int64_t c = 0;
    for (int k = 0; k < 5; ++k) {
      const int64_t i = std::clamp<int64_t>(static_cast<int64_t>(std::floor((e.v[k] - min_[k]) / cell_[k])), 0, n_[k] - 1);
      c = c * n_[k] + i;
    }
    return c;
  };
  // Counting sort by cell (stable: items keep their order within a cell).
  cell_start_.assign(cells + 1, 0);
  std::vector<int64_t> cell_of_entry(raw.size());
  for (size_t i = 0; i < raw.size(); ++i) {
    cell_of_entry[i] = cell_of(raw[i]);
    ++cell_start_[cell_of_entry[i] + 1];
  }
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  entries_.resize(raw.size());
  std::vector<uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (size_t i = 0; i < raw.size(); ++i) entries_[fill[cell_of_entry[i]]++] = raw[i];
  // Order within each cell by (rank, item); the counting sort already left
  // each cell in input order.
  for (int64_t c = 0; c < cells && rank; ++c) {
    auto first = entries_.begin() + cell_start_[c], last = entries_.begin() + cell_start_[c + 1];
    if (last - first < 2) continue;
    std::sort(first, last, [](const Entry& x, const Entry& y) {
      return x.rank < y.rank || (x.rank == y.rank && x.item < y.item);
    });
  }
}

namespace {

// A prediction X_h[k] * X_HF(s) of the fore phase: kept hind sample k (into
// the kept list), trunk sample s.
struct Prediction {
  uint32_t k, s;
};

// PoseIndex::QueryVector of a * b without the rest of the product: the same
// double operations as Transform's operator* for these five components.
inline void ProductKey(const Transform& a, const Transform& b, double q[5]) {
  const Mat3& A = a.R;
  const Mat3& B = b.R;
  q[0] = A(0, 0) * b.p.x + A(0, 1) * b.p.y + A(0, 2) * b.p.z + a.p.x;
  q[1] = A(1, 0) * b.p.x + A(1, 1) * b.p.y + A(1, 2) * b.p.z + a.p.y;
  q[2] = A(0, 0) * B(0, 2) + A(0, 1) * B(1, 2) + A(0, 2) * B(2, 2);
  q[3] = A(1, 0) * B(0, 2) + A(1, 1) * B(1, 2) + A(1, 2) * B(2, 2);
  q[4] = A(0, 0) * B(0, 1) + A(0, 1) * B(1, 1) + A(0, 2) * B(2, 1);
}

// A dense 5-D bitmap over the query vectors (PoseIndex::QueryVector) of the
// box [lo - rad, hi + rad]: after Mark and Dilate, Near(q) holds whenever some
// marked point p has |p_k - q_k| <= rad_k on every axis, and fails for every q
// farther than rad_k + one cell on some axis. With rad the (widened) box and
// tolerance of the trunk rule it is a necessary condition of a match (each
// axis component of a rotation within angle a moves by at most a), two
// lookups cheaper than a grid query. Cells are rad / kNearSplit wide, coarser
// while that makes more than kMaxNearCells cells. Near is thread-safe; the
// rest is not.
class NearMap {
 public:
  static constexpr int kNearSplit = 2;
  static constexpr int64_t kMaxNearCells = int64_t{1} << 21;

  // An empty box (empty) marks nothing: Near is always false.
  void Init(const double lo[5], const double hi[5], const double rad[5], bool empty) {
    bits_.clear();
    if (empty) return;
    double w[5];
    for (int k = 0; k < 5; ++k) w[k] = std::max(rad[k] / kNearSplit, 1e-9);
    int64_t cells = 0;
    for (int round = 0;; ++round) {
      cells = 1;
      for (int k = 0; k < 5; ++k) {
        // One spare cell beyond lo - rad and hi + rad on each side.
        o_[k] = lo[k] - rad[k] - w[k];
        inv_w_[k] = 1 / w[k];
        n_[k] = static_cast<int64_t>(std::floor((hi[k] + rad[k] + w[k] - o_[k]) * inv_w_[k])) + 1;
        // rad exceeds the rule's radius by far more than 1e-6 cells (its
        // slack), so this keeps d >= ceil(radius / w) while rad / w just above
        // an integer by round-off does not add a cell.
        d_[k] = static_cast<int64_t>(std::ceil(rad[k] * inv_w_[k] - 1e-6));
        cells *= n_[k];
      }
      if (cells <= kMaxNearCells || round > 60) break;
      for (int k = 0; k < 5; ++k) w[k] *= 1.25;
    }
    for (int k = 0; k < 5; ++k) nd_[k] = static_cast<double>(n_[k]);
    stride_[4] = 1;
    for (int k = 3; k >= 0; --k) stride_[k] = stride_[k + 1] * n_[k + 1];
    bits_.assign(cells, 0);
  }
  void Clear() { std::fill(bits_.begin(), bits_.end(), uint8_t{0}); }
  // q within [lo - rad, hi + rad] of Init (others are ignored).
  void Mark(const double q[5]) {
    int64_t c;
    if (CellOf(q, &c)) bits_[c] = 1;
  }
  // Marks every cell within d_k cells of a marked one along every axis (a
  // separable max filter): a cell index differs by at most ceil(rad / w) from
  // that of a point within rad.
  void Dilate() {
    if (bits_.empty()) return;
    tmp_.resize(bits_.size());
    for (int k = 0; k < 5; ++k) {
      const int64_t n = n_[k], st = stride_[k], d = d_[k], outer = static_cast<int64_t>(bits_.size()) / (n * st);
      for (int64_t o = 0; o < outer; ++o) {
        for (int64_t in = 0; in < st; ++in) {
          const int64_t base = o * n * st + in;
          int64_t last = std::numeric_limits<int64_t>::min() / 2;
          for (int64_t i = 0; i < n; ++i) {
            if (bits_[base + i * st]) last = i;
            tmp_[base + i * st] = i - last <= d;
          }
          last = std::numeric_limits<int64_t>::max() / 2;
          for (int64_t i = n - 1; i >= 0; --i) {
            if (bits_[base + i * st]) last = i;
            if (last - i <= d) tmp_[base + i * st] = 1;
          }
        }
      }
      bits_.swap(tmp_);
    }
  }
  int64_t cells() const { return static_cast<int64_t>(bits_.size()); }
  // Near(q) for q = ProductKey(a, b), computing the components (the same
  // expressions) one at a time and stopping at the first outside the map.
  bool NearProduct(const Transform& a, const Transform& b) const {
    if (bits_.empty()) return false;
    const Mat3& A = a.R;
    const Mat3& B = b.R;
    int64_t cell = 0;
    auto axis = [&](int k, double q) {
      const double t = (q - o_[k]) * inv_w_[k];
      if (!(t >= 0 && t < nd_[k])) return false;
      cell += static_cast<int64_t>(t) * stride_[k];
      return true;
    };
    return axis(2, A(0, 0) * B(0, 2) + A(0, 1) * B(1, 2) + A(0, 2) * B(2, 2)) &&
           axis(0, A(0, 0) * b.p.x + A(0, 1) * b.p.y + A(0, 2) * b.p.z + a.p.x) &&
           axis(3, A(1, 0) * B(0, 2) + A(1, 1) * B(1, 2) + A(1, 2) * B(2, 2)) &&
           axis(1, A(1, 0) * b.p.x + A(1, 1) * b.p.y + A(1, 2) * b.p.z + a.p.y) &&
           axis(4, A(0, 0) * B(0, 1) + A(0, 1) * B(1, 1) + A(0, 2) * B(2, 1)) && bits_[cell];
  }
  bool Near(const double q[5]) const {
    int64_t c;
    return CellOf(q, &c) && bits_[c];
  }

 private:
  bool CellOf(const double q[5], int64_t* c) const {
    if (bits_.empty()) return false;
    int64_t cell = 0;
    for (int k = 0; k < 5; ++k) {
      const double t = (q[k] - o_[k]) * inv_w_[k];
      if (!(t >= 0 && t < nd_[k])) return false;
      cell += static_cast<int64_t>(t) * stride_[k];  // t >= 0: truncation is floor
    }
    *c = cell;
    return true;
  }
  double o_[5] = {}, inv_w_[5] = {}, nd_[5] = {};
  int64_t n_[5] = {}, d_[5] = {}, stride_[5] = {};
  std::vector<uint8_t> bits_, tmp_;
};

// The trunk samples in blocks of up to kBlockSide x kBlockSide neighbours of
// the (mediolateral, dorsoventral) grid, blocks ordered by their centre's
// bend (least bent first) and members within a block likewise. For any hind
// pose X_h and member s of block b, the query vector of X_h * X_HF(s) is
// within reach_cm (x, y) and reach_axis (the axis components) of that of
// X_h * X_HF(center[b]): R_h is a rotation, so it moves x and y by at most
// |p_s - p_c| and each axis component by at most |R_s e - R_c e|.
struct TrunkBlocks {
  static constexpr int kBlockSide = 3;
  std::vector<uint32_t> center;       // (blocks) trunk sample
  std::vector<uint32_t> start;        // (blocks + 1) CSR offsets into members
  std::vector<uint32_t> members;      // trunk samples
  double reach_cm = 0, reach_axis = 0;

  explicit TrunkBlocks(const TrunkSpace& trunk) {
    auto bend = [&](uint32_t s) {
      return std::fabs(trunk.ml_value[s / trunk.dv_samples]) + std::fabs(trunk.dv_value[s % trunk.dv_samples]);
    };
    auto by_bend = [&](uint32_t a, uint32_t b) { return bend(a) < bend(b) || (bend(a) == bend(b) && a < b); };
    const int nb_ml = (trunk.ml_samples + kBlockSide - 1) / kBlockSide;
    const int nb_dv = (trunk.dv_samples + kBlockSide - 1) / kBlockSide;
    std::vector<std::vector<uint32_t>> blocks;
    for (int bi = 0; bi < nb_ml; ++bi) {
      for (int bj = 0; bj < nb_dv; ++bj) {
        std::vector<uint32_t> m;
        for (int i = bi * kBlockSide; i < std::min(trunk.ml_samples, (bi + 1) * kBlockSide); ++i)
          for (int j = bj * kBlockSide; j < std::min(trunk.dv_samples, (bj + 1) * kBlockSide); ++j)
            m.push_back(static_cast<uint32_t>(i * trunk.dv_samples + j));
        std::sort(m.begin(), m.end(), by_bend);
        const int ci = std::min(trunk.ml_samples - 1, bi * kBlockSide + kBlockSide / 2);
        const int cj = std::min(trunk.dv_samples - 1, bj * kBlockSide + kBlockSide / 2);
        const uint32_t c = static_cast<uint32_t>(ci * trunk.dv_samples + cj);
        const Transform& C = trunk.X_HF[c];
        for (uint32_t s : m) {
          const Transform& S = trunk.X_HF[s];
          reach_cm = std::max(reach_cm, Norm(S.p - C.p));
          const Vec3 dz{S.R(0, 2) - C.R(0, 2), S.R(1, 2) - C.R(1, 2), S.R(2, 2) - C.R(2, 2)};
          const Vec3 dy{S.R(0, 1) - C.R(0, 1), S.R(1, 1) - C.R(1, 1), S.R(2, 1) - C.R(2, 1)};
          reach_axis = std::max({reach_axis, Norm(dz), Norm(dy)});
        }
        blocks.push_back(std::move(m));
        center.push_back(c);
      }
    }
    // Round-off of the bounds and of R_h's orthonormality.
    reach_cm = reach_cm * (1 + 1e-9) + 1e-9;
    reach_axis = reach_axis * (1 + 1e-9) + 1e-9;
    std::vector<uint32_t> block_order(blocks.size());
    std::iota(block_order.begin(), block_order.end(), 0u);
    std::stable_sort(block_order.begin(), block_order.end(),
                     [&](uint32_t a, uint32_t b) { return by_bend(center[a], center[b]); });
    std::vector<uint32_t> sorted_center;
    start.push_back(0);
    for (uint32_t b : block_order) {
      sorted_center.push_back(center[b]);
      members.insert(members.end(), blocks[b].begin(), blocks[b].end());
      start.push_back(static_cast<uint32_t>(members.size()));
    }
    center.swap(sorted_center);
  }
  size_t size() const { return center.size(); }
};

// Poses indexed as PoseIndex indexes samples (a dense 5-D grid over x, y,
// forward x, forward y and up x, cells the match radii wide), in 24-byte
// entries: either given poses or the predictions X_h[k] * X_HF(s) of a list
// of (k, s), which the exact rule recomputes (the same double operations as
// the caller's). AnyMatch is thread-safe after Build.
class PredictionGrid {
 public:
  // Indexes the predictions (not copied: the vectors must outlive the grid).
  void Build(const std::vector<Transform>& X_h, const TrunkSpace& trunk, const std::vector<Prediction>& predictions,
             double box_cm, double tol_rad, int threads);
  // Indexes the given poses instead (not copied: they must outlive the grid),
  // with cells cell_radii radii wide.
  void BuildFromPoses(const std::vector<Transform>& poses, double box_cm, double tol_rad, int threads,
                      double cell_radii);
  // Whether some indexed pose matches X under the exact rule.
  bool AnyMatch(const Transform& X, double box_cm, double tol_rad, double min_trace) const;

 private:
  struct Entry {
    float v[5];     // x, y (cm), forward x, forward y, up x
    uint32_t item;  // the position into predictions or poses
  };
  Transform Pose(uint32_t item) const {
    if (poses_) return (*poses_)[item];
    const Prediction& p = (*predictions_)[item];
    return (*X_h_)[p.k] * trunk_->X_HF[p.s];
  }
  void Index(int64_t n, double box_cm, double tol_rad, int threads, double cell_radii);
  const std::vector<Transform>* poses_ = nullptr;
  const std::vector<Transform>* X_h_ = nullptr;
  const TrunkSpace* trunk_ = nullptr;
  const std::vector<Prediction>* predictions_ = nullptr;
  double min_[5] = {}, cell_[5] = {1, 1, 1, 1, 1};
  int64_t n_[5] = {1, 1, 1, 1, 1};
  std::vector<Entry> raw_, entries_;  // raw_: scratch of Index, kept for the next batch
  std::vector<uint32_t> cell_of_;     // scratch of Index
  std::vector<uint32_t> cell_start_;  // (cells + 1) CSR offsets into entries_
};

void PredictionGrid::Build(const std::vector<Transform>& X_h, const TrunkSpace& trunk,
                           const std::vector<Prediction>& predictions, double box_cm, double tol_rad, int threads) {
  poses_ = nullptr;
  X_h_ = &X_h;
  trunk_ = &trunk;
  predictions_ = &predictions;
  Index(static_cast<int64_t>(predictions.size()), box_cm, tol_rad, threads, kCellRadii);
}

void PredictionGrid::BuildFromPoses(const std::vector<Transform>& poses, double box_cm, double tol_rad, int threads,
                                    double cell_radii) {
  poses_ = &poses;
  Index(static_cast<int64_t>(poses.size()), box_cm, tol_rad, threads, cell_radii);
}

void PredictionGrid::Index(int64_t n, double box_cm, double tol_rad, int threads, double cell_radii) {
  raw_.resize(n);
  const StageControl none;
  std::atomic<bool> stop{false};
  double lo[5], hi[5];
  for (int k = 0; k < 5; ++k) lo[k] = 1e300, hi[k] = -1e300;
  std::mutex mu;
  ParallelFor(threads, n, 1 << 16, none, &stop, [&](int64_t begin, int64_t end) {
    float l[5], h[5];
    for (int k = 0; k < 5; ++k) l[k] = std::numeric_limits<float>::max(), h[k] = -std::numeric_limits<float>::max();
    for (int64_t u = begin; u < end; ++u) {
      const Transform X = Pose(static_cast<uint32_t>(u));
      double q[5], Rq[9];
      PoseIndex::QueryVector(X, q, Rq);
      for (int k = 0; k < 5; ++k) {
        const float v = static_cast<float>(q[k]);
        raw_[u].v[k] = v;
        l[k] = std::min(l[k], v);
        h[k] = std::max(h[k], v);
      }
      raw_[u].item = static_cast<uint32_t>(u);
    }
    std::lock_guard lock(mu);
    for (int k = 0; k < 5; ++k) {
      lo[k] = std::min<double>(lo[k], l[k]);
      hi[k] = std::max<double>(hi[k], h[k]);
    }
  });
  // Cells as PoseIndex's (with the slack of AnyMatch), coarsened while the
  // grid has more cells than 2^20 (its offsets then stay in cache while the
  // entries are sorted into it; a query tests more entries instead).
  const double r = box_cm + 2e-3, a = tol_rad + 2e-5;
  const int64_t cells = SizeGrid(lo, hi, raw_.empty(), r, a, int64_t{1} << 20, min_, cell_, n_, cell_radii);
  cell_of_.resize(n);
  ParallelFor(threads, n, 4096, none, &stop, [&](int64_t begin, int64_t end) {
    for (int64_t u = begin; u < end; ++u) {
      int64_t c = 0;
      for (int k = 0; k < 5; ++k) {
        const int64_t i =
            std::clamp<int64_t>(static_cast<int64_t>(std::floor((raw_[u].v[k] - min_[k]) / cell_[k])), 0, n_[k] - 1);
        c = c * n_[k] + i;
      }
      cell_of_[u] = static_cast<uint32_t>(c);
    }
  });
  cell_start_.assign(cells + 1, 0);
  for (int64_t u = 0; u < n; ++u) ++cell_start_[cell_of_[u] + 1];
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  entries_.resize(n);
  std::vector<uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (int64_t u = 0; u < n; ++u) entries_[fill[cell_of_[u]]++] = raw_[u];
}

bool PredictionGrid::AnyMatch(const Transform& X, double box_cm, double tol_rad, double min_trace) const {
  if (entries_.empty()) return false;
  // Float entries: radii widened as in PoseIndex::ForEachMatch; the exact rule decides.
  const double r = box_cm + 1e-3, a = tol_rad + 1e-5;
  double q[5], Rq[9];
  PoseIndex::QueryVector(X, q, Rq);
  const double rad[5] = {r, r, a, a, a};
  float qlo[5], qhi[5];
  int64_t lo[5], hi[5];
  for (int k = 0; k < 5; ++k) {
    qlo[k] = static_cast<float>(q[k] - rad[k]);
    qhi[k] = static_cast<float>(q[k] + rad[k]);
    lo[k] = std::max<int64_t>(0, static_cast<int64_t>(std::floor((q[k] - rad[k] - min_[k]) / cell_[k])));
    hi[k] = std::min<int64_t>(n_[k] - 1, static_cast<int64_t>(std::floor((q[k] + rad[k] - min_[k]) / cell_[k])));
    if (lo[k] > hi[k]) return false;
  }
  // qlo/qhi are rounded outwards enough: the float error of a component is far below the slack.
  auto scan = [&](uint32_t begin, uint32_t end) {
    for (uint32_t j = begin; j < end; ++j) {
      const Entry& e = entries_[j];
      bool in = true;
      for (int k = 0; k < 5; ++k) in &= (e.v[k] >= qlo[k]) & (e.v[k] <= qhi[k]);
      if (in && TrunkPosesMatch(Pose(e.item), X, box_cm, min_trace)) return true;
    }
    return false;
  };
  // The query's own cell first (in dense data a match is most likely
  // there), then the others.
  int64_t own[5];
  for (int k = 0; k < 5; ++k) {
    own[k] = std::clamp<int64_t>(static_cast<int64_t>(std::floor((q[k] - min_[k]) / cell_[k])), lo[k], hi[k]);
  }
  const int64_t own_cell = (((own[0] * n_[1] + own[1]) * n_[2] + own[2]) * n_[3] + own[3]) * n_[4] + own[4];
  if (scan(cell_start_[own_cell], cell_start_[own_cell + 1])) return true;
  for (int64_t c0 = lo[0]; c0 <= hi[0]; ++c0)
    for (int64_t c1 = lo[1]; c1 <= hi[1]; ++c1)
      for (int64_t c2 = lo[2]; c2 <= hi[2]; ++c2)
        for (int64_t c3 = lo[3]; c3 <= hi[3]; ++c3) {
          const int64_t base = (((c0 * n_[1] + c1) * n_[2] + c2) * n_[3] + c3) * n_[4];
          if (base + own[4] == own_cell) {
            if (scan(cell_start_[base + lo[4]], cell_start_[own_cell]) ||
                scan(cell_start_[own_cell + 1], cell_start_[base + hi[4] + 1]))
              return true;
          } else if (scan(cell_start_[base + lo[4]], cell_start_[base + hi[4] + 1])) {
            return true;
          }
        }
  return false;
}

}  // namespace

absl::Status PruneConstrainedSpace(const LimbSpace& space, const ConstrainedSpace& in, const std::vector<uint8_t>& keep,
                                   const char* what, ConstrainedSpace* out) {
  ConstrainedSpace cs;
  cs.grid = in.grid;
  cs.timing = in.timing;
  cs.tolerance_rad = in.tolerance_rad;
  cs.swing_boxes = in.swing_boxes;
  cs.dual_support_slices = in.dual_support_slices;
  cs.explored_count = in.explored_count;
  cs.box_min_rms_rad = in.box_min_rms_rad;
  constexpr uint32_t kGone = ~uint32_t{0};
  std::vector<uint32_t> remap(in.samples.size(), kGone);
  for (size_t i = 0; i < in.samples.size(); ++i) {
    if (!keep[i]) continue;
    remap[i] = static_cast<uint32_t>(cs.samples.size());
    cs.samples.push_back(in.samples[i]);
    cs.siblings.push_back(in.siblings[i]);
    cs.sibling_rms_rad.push_back(in.sibling_rms_rad[i]);
  }
  if (cs.samples.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        what, ": the trunk constraint removed every constrained sample; raise quad.trunk_tolerance_deg"));
  }
  for (uint32_t b : in.back)
    if (remap[b] != kGone) cs.back.push_back(remap[b]);
  if (cs.back.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        what, ": the trunk constraint removed every RD candidate (back data); raise quad.trunk_tolerance_deg"));
  }
  // Slices keep their grouping and order.
  const int nz = static_cast<int>(in.slice_start.size()) - 1;
  cs.slice_start.assign(nz + 1, 0);
  for (int z = 0; z < nz; ++z) {
    for (uint32_t k = in.slice_start[z]; k < in.slice_start[z + 1]; ++k)
      if (remap[in.slice_items[k]] != kGone) cs.slice_items.push_back(remap[in.slice_items[k]]);
    cs.slice_start[z + 1] = static_cast<uint32_t>(cs.slice_items.size());
  }
  bool any_pair = false;
  for (uint32_t b : cs.back) {
    const int z = cs.SliceOf(space, cs.samples[b]) + cs.dual_support_slices;
    if (z < nz && cs.slice_start[z + 1] > cs.slice_start[z]) {
      any_pair = true;
      break;
    }
  }
  if (!any_pair) {
    return absl::FailedPreconditionError(absl::StrCat(
        what, ": after the trunk constraint no RD sample has an RLU sample a dual-support length ahead; raise "
              "quad.trunk_tolerance_deg"));
  }
  *out = std::move(cs);
  return absl::OkStatus();
}

absl::Status ApplyTrunkConstraint(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                  const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, const TrunkMatch& match,
                                  int threads, const StageControl& control, ConstrainedSpace* hind_out,
                                  ConstrainedSpace* fore_out, TrunkConstraintStats* stats) {
  return ApplyTrunkConstraint(hind, hind_cs, fore, fore_cs, trunk, match, threads, control, hind_out, fore_out, stats,
                              kTrunkPredictionBatch);
}

namespace {

// What both phases of the trunk constraint test against: the fore samples'
// poses and their index, the NearMaps of where a prediction can match at all
// (per trunk sample, and per block of trunk samples), and the blocks.
struct ForeSide {
  ForeSide(const LimbSpace& fore, const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, double box, double tol,
           int threads);
  std::vector<Transform> X_f;  // (fore constrained samples) body poses, trackway frame
  PredictionGrid index;
  double lo[5], hi[5];         // the fore samples' key ranges
  double near_rad[5];          // the index's radii, widened for float entries
  NearMap near_fore, near_predicted, near_block;
  TrunkBlocks blocks;
};

ForeSide::ForeSide(const LimbSpace& fore, const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, double box,
                   double tol, int threads)
    : blocks(trunk) {
  const int64_t nf = fore_cs.ConstrainedCount();
  X_f.resize(nf);
  for (int64_t i = 0; i < nf; ++i) X_f[i] = BodyPose(fore, fore_cs, fore_cs.samples[i]);
  // Half-radius cells: queries meet 3 or 4 cells per axis but test several
  // times fewer entries of this dense set (measured faster; the batches of
  // predictions below keep whole-radius cells).
  index.BuildFromPoses(X_f, box, tol, threads, 0.5);
  // Which predictions can match at all: a NearMap over the fore samples with
  // the radii of the index (widened for the float entries), and a second one
  // over the same box for the predictions of each fore batch.
  for (int k = 0; k < 5; ++k) lo[k] = 1e300, hi[k] = -1e300;
  for (const Transform& X : X_f) {
    double q[5], Rq[9];
    PoseIndex::QueryVector(X, q, Rq);
    for (int k = 0; k < 5; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
  }
  const double r[5] = {box + 2e-3, box + 2e-3, tol + 2e-5, tol + 2e-5, tol + 2e-5};
  std::copy(r, r + 5, near_rad);
  near_fore.Init(lo, hi, near_rad, nf == 0);
  near_predicted.Init(lo, hi, near_rad, nf == 0);
  // The same for whole blocks of trunk samples: radii widened by the blocks'
  // reach, queried with the block centre's prediction.
  const double block_rad[5] = {near_rad[0] + blocks.reach_cm, near_rad[1] + blocks.reach_cm,
                               near_rad[2] + blocks.reach_axis, near_rad[3] + blocks.reach_axis,
                               near_rad[4] + blocks.reach_axis};
  near_block.Init(lo, hi, block_rad, nf == 0);
  for (const Transform& X : X_f) {
    double q[5], Rq[9];
    PoseIndex::QueryVector(X, q, Rq);
    near_fore.Mark(q);
    near_block.Mark(q);
  }
  near_fore.Dilate();
  near_block.Dilate();
}

// Progress over both phases (hind samples decided, then fore samples).
struct TrunkProgress {
  const StageControl& control;
  double total_work;
  std::atomic<int64_t> done{0};
  void Add(int64_t n) {
    const int64_t d = done.fetch_add(n) + n;
    if (control.on_progress) control.on_progress(std::min(1.0, static_cast<double>(d) / total_work));
  }
};

// The hind phase: keep_h[i] = 1 when hind sample i matches a fore sample
// through some trunk sample.
void KeepHindSamples(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const TrunkSpace& trunk,
                     const ForeSide& f, double box, double tol, double min_trace, int threads,
                     const StageControl& control, std::atomic<bool>* cancelled_flag, TrunkProgress* tp,
                     std::vector<uint8_t>* keep_out) {
  const int64_t nh = hind_cs.ConstrainedCount();
  std::atomic<bool>& cancelled = *cancelled_flag;
  auto progress = [tp](int64_t n) { tp->Add(n); };
  const NearMap& near_fore = f.near_fore;
  const NearMap& near_block = f.near_block;
  const PredictionGrid& fore_index = f.index;
  const TrunkBlocks& blocks = f.blocks;
  std::vector<uint8_t>& keep_h = *keep_out;
  keep_h.assign(nh, 0);
  // Per hind sample up to trunk.size() (40,401) queries: the flag is polled
  // per sample, not only per chunk.
  ParallelFor(threads, nh, 64, control, &cancelled, [&](int64_t begin, int64_t end) {
    constexpr uint32_t kNone = ~uint32_t{0};
    uint32_t last = kNone;
    for (int64_t i = begin; i < end; ++i) {
      if (control.IsCancelled()) {
        cancelled = true;
        return;
      }
      const Transform X_h = BodyPose(hind, hind_cs, hind_cs.samples[i]);
      auto matches = [&](uint32_t s) {
        return near_fore.NearProduct(X_h, trunk.X_HF[s]) &&
               fore_index.AnyMatch(X_h * trunk.X_HF[s], box, tol, min_trace);
      };
      // Neighbouring samples tend to match through the same trunk sample:
      // the last one that kept a sample of this chunk goes first.
      if (last != kNone && matches(last)) {
        keep_h[i] = 1;
        continue;
      }
      for (size_t b = 0; b < blocks.size() && !keep_h[i]; ++b) {
        if (!near_block.NearProduct(X_h, trunk.X_HF[blocks.center[b]])) continue;
        for (uint32_t m = blocks.start[b]; m < blocks.start[b + 1]; ++m) {
          const uint32_t s = blocks.members[m];
          if (s != last && matches(s)) {
            keep_h[i] = 1;
            last = s;
            break;
          }
        }
      }
    }
    progress(end - begin);
  });
}

// The fore phase: keep_f[j] = 1 when some kept hind sample's prediction
// matches fore sample j. Returns the fore samples no prediction reached
// (for the progress).
int64_t ReachForeSamples(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const TrunkSpace& trunk,
                         const std::vector<uint8_t>& keep_h, ForeSide& f, double box, double tol, double min_trace,
                         int threads, int64_t max_batch_predictions, const StageControl& control,
                         std::atomic<bool>* cancelled_flag, TrunkProgress* tp, std::vector<uint8_t>* keep_out) {
  const int64_t nh = hind_cs.ConstrainedCount();
  const int64_t nf = static_cast<int64_t>(f.X_f.size());
  const int64_t nt = trunk.size();
  std::atomic<bool>& cancelled = *cancelled_flag;
  auto progress = [tp](int64_t n) { tp->Add(n); };
  const std::vector<Transform>& X_f = f.X_f;
  const NearMap& near_fore = f.near_fore;
  NearMap& near_predicted = f.near_predicted;
  const NearMap& near_block = f.near_block;
  const TrunkBlocks& blocks = f.blocks;
  std::vector<uint32_t> kept_h;
  for (int64_t i = 0; i < nh; ++i)
    if (keep_h[i]) kept_h.push_back(static_cast<uint32_t>(i));
  std::vector<Transform> X_h(kept_h.size());
  for (size_t k = 0; k < kept_h.size(); ++k) X_h[k] = BodyPose(hind, hind_cs, hind_cs.samples[kept_h[k]]);
  std::vector<uint8_t>& keep_f = *keep_out;
  keep_f.assign(nf, 0);
  std::vector<uint32_t> open(nf), still;
  std::iota(open.begin(), open.end(), 0u);
  std::vector<uint8_t> hit;
  const int64_t nk = static_cast<int64_t>(kept_h.size());
  // Entries are addressed by uint32.
  const int64_t limit = std::min<int64_t>(max_batch_predictions, int64_t{1} << 31);
  const int64_t block = std::clamp<int64_t>(limit / std::max<int64_t>(1, nt), 1, std::max<int64_t>(1, nk));
  constexpr int64_t kChunk = 64;  // kept hind samples per task
  std::vector<std::vector<Prediction>> part((block + kChunk - 1) / kChunk);
  std::vector<Prediction> batch;
  PredictionGrid grid;
  auto flush = [&] {
    if (batch.empty() || open.empty()) return;
    grid.Build(X_h, trunk, batch, box, tol, threads);
    // The map costs a pass over its cells: worth it only for large batches.
    const bool filter = static_cast<int64_t>(batch.size()) * 8 >= near_predicted.cells();
    if (filter) {
      near_predicted.Clear();
      for (const Prediction& p : batch) {
        double q[5];
        ProductKey(X_h[p.k], trunk.X_HF[p.s], q);
        near_predicted.Mark(q);
      }
      near_predicted.Dilate();
    }
    hit.assign(open.size(), 0);
    ParallelFor(threads, static_cast<int64_t>(open.size()), 256, control, &cancelled, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        double q[5], Rq[9];
        PoseIndex::QueryVector(X_f[open[i]], q, Rq);
        hit[i] = (!filter || near_predicted.Near(q)) && grid.AnyMatch(X_f[open[i]], box, tol, min_trace);
      }
    });
    still.clear();
    for (size_t i = 0; i < open.size(); ++i) {
      if (hit[i]) {
        keep_f[open[i]] = 1;
      } else {
        still.push_back(open[i]);
      }
    }
    progress(static_cast<int64_t>(open.size() - still.size()));
    open.swap(still);
    batch.clear();
  };
  for (int64_t k0 = 0; k0 < nk && !open.empty() && !cancelled; k0 += block) {
    const int64_t k1 = std::min(nk, k0 + block);
    ParallelFor(threads, k1 - k0, kChunk, control, &cancelled, [&](int64_t begin, int64_t end) {
      std::vector<Prediction>& out = part[begin / kChunk];
      out.clear();
      for (int64_t k = k0 + begin; k < k0 + end; ++k) {
        for (size_t b = 0; b < blocks.size(); ++b) {
          if (!near_block.NearProduct(X_h[k], trunk.X_HF[blocks.center[b]])) continue;
          for (uint32_t m = blocks.start[b]; m < blocks.start[b + 1]; ++m) {
            const uint32_t s = blocks.members[m];
            if (near_fore.NearProduct(X_h[k], trunk.X_HF[s]))
              out.push_back({static_cast<uint32_t>(k), s});
          }
        }
      }
    });
    if (cancelled) break;
    const int64_t chunks = (k1 - k0 + kChunk - 1) / kChunk;
    size_t m = 0;
    for (int64_t c = 0; c < chunks; ++c) m += part[c].size();
    if (!batch.empty() && static_cast<int64_t>(batch.size() + m) > limit) flush();
    for (int64_t c = 0; c < chunks; ++c) batch.insert(batch.end(), part[c].begin(), part[c].end());
  }
  if (!cancelled) flush();
  return static_cast<int64_t>(open.size());
}

}  // namespace

absl::Status ApplyTrunkConstraint(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                  const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, const TrunkMatch& match,
                                  int threads, const StageControl& control, ConstrainedSpace* hind_out,
                                  ConstrainedSpace* fore_out, TrunkConstraintStats* stats,
                                  int64_t max_batch_predictions) {
  if (max_batch_predictions < 1) return absl::InvalidArgumentError("max_batch_predictions: must be >= 1");
  const auto t_start = std::chrono::steady_clock::now();
  auto seconds_since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  };
  if (!(match.tolerance_rad > 0 && match.tolerance_rad <= 45 * kDegToRad)) {
    return absl::InvalidArgumentError("quad.trunk_tolerance_deg: must be in (0, 45]");
  }
  if (!(match.box_cm > 0)) return absl::InvalidArgumentError("quad.trunk_box_cm: must be > 0");
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const double tol = match.tolerance_rad, box = match.box_cm, min_trace = match.MinTrace();
  const int64_t nh = hind_cs.ConstrainedCount(), nf = fore_cs.ConstrainedCount();
  ForeSide f(fore, fore_cs, trunk, box, tol, threads);
  std::atomic<bool> cancelled{false};
  TrunkProgress tp{control, static_cast<double>(nh + nf)};
  // Hind: the first trunk sample (blocks least bent first) whose prediction
  // matches a fore sample keeps the hind sample; blocks and predictions not
  // near any fore sample skip the index.
  std::vector<uint8_t> keep_h;
  KeepHindSamples(hind, hind_cs, trunk, f, box, tol, min_trace, threads, control, &cancelled, &tp, &keep_h);
  if (cancelled || control.IsCancelled()) return absl::CancelledError("trunk constraint cancelled");
  // Fore: a fore sample is kept when some kept hind sample's prediction
  // matches it (the rule is a symmetric distance). Only the predictions near
  // some fore sample are indexed, in batches of whole kept hind samples; every
  // fore sample not yet reached and near some prediction of the batch looks
  // itself up there, stopping at its first match, so later batches see only
  // the samples earlier ones missed.
  const double hind_seconds = seconds_since(t_start);
  const auto t_fore = std::chrono::steady_clock::now();
  std::vector<uint8_t> keep_f;
  const int64_t unreached = ReachForeSamples(hind, hind_cs, trunk, keep_h, f, box, tol, min_trace, threads,
                                             max_batch_predictions, control, &cancelled, &tp, &keep_f);
  if (!cancelled) tp.Add(unreached);  // the fore samples no prediction reaches
  if (cancelled || control.IsCancelled()) return absl::CancelledError("trunk constraint cancelled");
  TrunkConstraintStats st;
  st.hind_before = nh;
  st.fore_before = nf;
  st.hind_after = std::count(keep_h.begin(), keep_h.end(), 1);
  st.fore_after = std::count(keep_f.begin(), keep_f.end(), 1);
  st.hind_seconds = hind_seconds;
  st.fore_seconds = seconds_since(t_fore);
  if (stats) *stats = st;
  if (absl::Status s = PruneConstrainedSpace(hind, hind_cs, keep_h, "trunk constraint (hind)", hind_out); !s.ok())
    return s;
  return PruneConstrainedSpace(fore, fore_cs, keep_f, "trunk constraint (fore)", fore_out);
}

}  // namespace gaga
