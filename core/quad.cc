#include "core/quad.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "core/ga_impl.h"
#include "core/parallel.h"
#include "core/quad_ranges.h"

namespace gaga {
namespace {

constexpr double kTimeTol = 1e-12;
// Pose-grid node keys: 10 bits per pose component, offset by 512.
constexpr int kNodeBits = 10;
constexpr int64_t kNodeBias = int64_t{1} << (kNodeBits - 1);

int BitsFor(uint64_t n) {
  int b = 1;
  while ((uint64_t{1} << b) < n) ++b;
  return b;
}

uint64_t Mask(int bits) { return bits >= 64 ? ~uint64_t{0} : (uint64_t{1} << bits) - 1; }

// x, y, pitch, yaw, roll of a stored sample.
struct Pose5 {
  double v[5];
};
Pose5 Pose5Of(const LimbSpace& s, uint32_t sample) {
  const float* p = &s.positions_cm[3 * static_cast<size_t>(sample)];
  const float* a = &s.angles_rad[3 * static_cast<size_t>(sample)];
  return {{p[0], p[1], a[0], a[1], a[2]}};
}

// Which key poses the hind body pose at time t depends on (§11 key poses).
struct KeyDeps {
  bool rd = false, rlu = false;
};
KeyDeps DepsAt(double beta, double t) {
  t -= std::floor(t);
  if (t >= 0.5) t -= 0.5;
  const double t1 = beta - 0.5;
  KeyDeps d;
  if (t <= t1) {
    const double w = t / t1;
    d.rd = w < 1 - kTimeTol;
    d.rlu = w > kTimeTol;
  } else {
    const double w = (t - t1) / (0.5 - t1);
    d.rlu = w < 1 - kTimeTol;
    d.rd = w > kTimeTol;
  }
  return d;
}

}  // namespace

namespace {

// x, y, pitch, yaw, roll of the hind body at stride time t (see HindBodyPoseAt).
Pose5 HindPose5At(const LimbSpace& hind, const ConstrainedSpace& cs, BipedProblem::Pair pair, double t) {
  t -= std::floor(t);
  const bool mirror = t >= 0.5;
  if (mirror) t -= 0.5;
  const double t1 = cs.timing.duty_factor - 0.5;
  const uint32_t rd = cs.samples[pair.rd], rlu = cs.samples[pair.rlu], rld = cs.siblings[pair.rd];
  const Pose5 a = Pose5Of(hind, t <= t1 ? rd : rlu);
  const Pose5 b = Pose5Of(hind, t <= t1 ? rlu : rld);
  const double w = t <= t1 ? t / t1 : (t - t1) / (0.5 - t1);
  // Linear between the two key poses of the segment.
  Pose5 out;
  for (int k = 0; k < 5; ++k) out.v[k] = (1 - w) * a.v[k] + w * b.v[k];
  out.v[0] += cs.grid.shift_x_cm;
  if (mirror) {
    out.v[0] = -out.v[0];
    out.v[3] = -out.v[3];
    out.v[4] = -out.v[4];
  }
  return out;
}

Transform TransformOf(const Pose5& p, double z_cm) {
  return {RotationFromEuler({p.v[2], p.v[3], p.v[4]}), {p.v[0], p.v[1], z_cm}};
}

}  // namespace

Transform HindBodyPoseAt(const LimbSpace& hind, const ConstrainedSpace& cs, BipedProblem::Pair pair, double t) {
  const double z = hind.positions_cm[3 * static_cast<size_t>(cs.samples[pair.rd]) + 2];
  return TransformOf(HindPose5At(hind, cs, pair, t), z);
}

absl::StatusOr<QuadProblem> QuadProblem::Build(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                               const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                               const TrunkSpace& trunk, const QuadProblemParams& params) {
  if (!kQuadIpsilateralPhase.Contains(params.ipsilateral_phase)) {
    return absl::InvalidArgumentError(kQuadIpsilateralPhase.OutOfRange(kQuadPrefix));
  }
  // The resolved rule: its lower ends only (core/quad_ranges.h).
  if (!kQuadTrunkToleranceDeg.AboveLow(params.match.tolerance_rad * kRadToDeg) ||
      !kQuadTrunkBoxCm.AboveLow(params.match.box_cm)) {
    return absl::InvalidArgumentError(
        absl::StrCat(kQuadPrefix, kQuadTrunkToleranceDeg.name, ": must be > ", kQuadTrunkToleranceDeg.lo));
  }
  if (trunk.size() < 1) return absl::InvalidArgumentError("quad.trunk_samples: the trunk space is empty");
  absl::StatusOr<BipedProblem> h = BipedProblem::Build(hind, hind_cs, params.weights, params.hind_target_height_cm);
  if (!h.ok()) return h.status();
  absl::StatusOr<BipedProblem> f = BipedProblem::Build(fore, fore_cs, params.weights, params.fore_target_height_cm);
  if (!f.ok()) return f.status();
  QuadProblem q;
  q.hind_ = *std::move(h);
  q.fore_ = *std::move(f);
  q.hind_space_ = &hind;
  q.fore_space_ = &fore;
  q.hind_cs_ = &hind_cs;
  q.fore_cs_ = &fore_cs;
  q.trunk_ = &trunk;
  q.params_ = params;
  q.t_fore_rd_ = params.ipsilateral_phase;
  q.t_fore_rlu_ = params.ipsilateral_phase + fore_cs.timing.duty_factor - 0.5;
  // Which hind key poses each list depends on (its memo key).
  const double beta = hind_cs.timing.duty_factor;
  const KeyDeps at_rd = DepsAt(beta, q.t_fore_rd_), at_rlu = DepsAt(beta, q.t_fore_rlu_);
  q.rd_dep_rd_ = at_rd.rd;
  q.rd_dep_rlu_ = at_rd.rlu;
  q.rlu_dep_rd_ = at_rlu.rd;
  q.rlu_dep_rlu_ = at_rlu.rlu;
  if (!kQuadPoseGrid.Contains(params.pose_grid)) {
    return absl::InvalidArgumentError(kQuadPoseGrid.OutOfRange(kQuadPrefix));
  }
  q.rd_on_grid_ = params.pose_grid > 0 && q.rd_dep_rd_ && q.rd_dep_rlu_;
  q.rlu_on_grid_ = params.pose_grid > 0 && q.rlu_dep_rd_ && q.rlu_dep_rlu_;
  if (q.rd_on_grid_ || q.rlu_on_grid_) {
    for (int k = 0; k < 5; ++k) q.grid_[k] = params.pose_grid * (k < 2 ? params.match.box_cm : params.match.tolerance_rad);
    // A list pose is a mix of two key poses (constrained samples and their
    // siblings, or their mirror images), so no component exceeds their
    // largest magnitude.
    double extent[5] = {0, 0, 0, 0, 0};
    for (size_t i = 0; i < hind_cs.samples.size(); ++i) {
      for (uint32_t s : {hind_cs.samples[i], hind_cs.siblings[i]}) {
        Pose5 v = Pose5Of(hind, s);
        v.v[0] += hind_cs.grid.shift_x_cm;
        for (int k = 0; k < 5; ++k) extent[k] = std::max(extent[k], std::abs(v.v[k]));
      }
    }
    for (int k = 0; k < 5; ++k) {
      if (extent[k] / q.grid_[k] + 1 >= kNodeBias) {
        return absl::InvalidArgumentError(absl::StrCat("quad.pose_grid: too fine for this space (over ", kNodeBias,
                                                       " cells each side of 0 in a pose component)"));
      }
    }
  }
  q.bits_fore_rd_ = BitsFor(static_cast<uint64_t>(trunk.size()));
  q.bits_fore_rlu_ = q.bits_fore_rd_;
  if (q.bits() > 64) {
    return absl::FailedPreconditionError(absl::StrCat("find quad path: a candidate needs ", q.bits(),
                                                      " bits (more than 64); coarsen explore.angular_resolution_deg"));
  }
  // Per fore sample: body pose, slice and rank; then the trees (the back
  // data's and one per slice), on params.threads threads.
  const int64_t n_fore = static_cast<int64_t>(fore_cs.samples.size());
  q.fore_pose_.resize(n_fore);
  q.fore_slice_.resize(n_fore);
  q.fore_rank_.resize(n_fore);
  const StageControl no_control;
  std::atomic<bool> cancelled{false};
  internal::ParallelFor(params.threads, n_fore, 4096, no_control, &cancelled, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      q.fore_pose_[i] = BodyPose(fore, fore_cs, fore_cs.samples[i]);
      q.fore_slice_[i] = fore_cs.SliceOf(fore, fore_cs.samples[i]);
      q.fore_rank_[i] = q.fore_.SampleError(static_cast<uint32_t>(i));
    }
  });
  const int nz = static_cast<int>(fore_cs.slice_start.size()) - 1;
  const uint64_t m = hind_cs.samples.size();
  // Node keys (50 bits, times nz + 1 for the RLU lists) are sparse: hash maps.
  if (q.rlu_on_grid_ && static_cast<uint64_t>(nz) + 1 > (uint64_t{1} << 14)) {
    return absl::InvalidArgumentError("quad.pose_grid: too many fore slices for grid keys; use 0");
  }
  constexpr uint64_t kSparse = ~uint64_t{0};
  q.rd_memo_.Init(q.rd_on_grid_ ? kSparse : (q.rd_dep_rd_ ? m : 1) * (q.rd_dep_rlu_ ? m : 1));
  q.rlu_memo_.Init(q.rlu_on_grid_ ? kSparse
                                  : (q.rlu_dep_rd_ ? m : 1) * (q.rlu_dep_rlu_ ? m : 1) * (static_cast<uint64_t>(nz) + 1));
  q.fore_slice_index_.resize(nz);
  internal::ParallelFor(params.threads, nz + 1, 1, no_control, &cancelled, [&](int64_t begin, int64_t end) {
    for (int64_t t = begin; t < end; ++t) {
      if (t == 0) {  // the largest first
        q.fore_back_index_.Build(q.fore_pose_, fore_cs.back, params.match.box_cm, params.match.tolerance_rad,
                                 q.fore_rank_);
        continue;
      }
      const int64_t z = t - 1;
      const std::vector<uint32_t> items(fore_cs.slice_items.begin() + fore_cs.slice_start[z],
                                        fore_cs.slice_items.begin() + fore_cs.slice_start[z + 1]);
      q.fore_slice_index_[z].Build(q.fore_pose_, items, params.match.box_cm, params.match.tolerance_rad, q.fore_rank_);
    }
  });
  return q;
}

// Key spaces up to this many slots are dense arrays (8 bytes a slot).
constexpr uint64_t kDenseMemoSlots = uint64_t{1} << 22;

void QuadProblem::Memo::Init(uint64_t key_space) {
  dense_ = key_space <= kDenseMemoSlots;
  table_.assign(dense_ ? key_space : 0, List{kAbsent, 0});
  map_.clear();
  size_ = 0;
}

const QuadProblem::List* QuadProblem::Memo::Find(uint64_t key) const {
  if (dense_) return table_[key].begin == kAbsent ? nullptr : &table_[key];
  auto it = map_.find(key);
  return it == map_.end() ? nullptr : &it->second;
}

void QuadProblem::Memo::Insert(uint64_t key, List list) {
  if (dense_) {
    if (table_[key].begin == kAbsent) ++size_;
    table_[key] = list;
  } else if (map_.insert_or_assign(key, list).second) {
    ++size_;
  }
}

// Mixed radix over the positions the list depends on: hind RD, hind RLU (each
// of m values, or one when the list does not depend on it) and, for RLU
// lists, the fore slice (nz values, plus one slot for every slice outside the
// space, whose lists are all empty).
// On the pose grid, the key is the node instead (NodeKey).
uint64_t QuadProblem::RdKey(BipedProblem::Pair pair) const {
  if (rd_on_grid_) return NodeKey(pair, t_fore_rd_);
  const uint64_t m = hind_cs_->samples.size();
  return (rd_dep_rd_ ? pair.rd : 0) * (rd_dep_rlu_ ? m : 1) + (rd_dep_rlu_ ? pair.rlu : 0);
}

uint64_t QuadProblem::RluKey(BipedProblem::Pair pair, int fore_slice) const {
  const uint64_t m = hind_cs_->samples.size(), nz = fore_slice_index_.size();
  const uint64_t hind = rlu_on_grid_ ? NodeKey(pair, t_fore_rlu_)
                                     : (rlu_dep_rd_ ? pair.rd : 0) * (rlu_dep_rlu_ ? m : 1) + (rlu_dep_rlu_ ? pair.rlu : 0);
  const uint64_t slot = fore_slice >= 0 && static_cast<uint64_t>(fore_slice) < nz ? static_cast<uint64_t>(fore_slice) : nz;
  return hind * (nz + 1) + slot;
}

std::array<int64_t, 5> QuadProblem::NodeOf(BipedProblem::Pair pair, double t) const {
  const Pose5 v = HindPose5At(*hind_space_, *hind_cs_, pair, t);
  std::array<int64_t, 5> node;
  for (int k = 0; k < 5; ++k) node[k] = std::llround(v.v[k] / grid_[k]);
  return node;
}

// Node coordinates + kNodeBias, 10 bits each (Build checks the range), x first.
uint64_t QuadProblem::NodeKey(BipedProblem::Pair pair, double t) const {
  const std::array<int64_t, 5> node = NodeOf(pair, t);
  uint64_t key = 0;
  for (int k = 4; k >= 0; --k) key = (key << kNodeBits) | static_cast<uint64_t>(node[k] + kNodeBias);
  return key;
}

Transform QuadProblem::ListPose(BipedProblem::Pair pair, double t, bool on_grid) const {
  if (!on_grid) return HindBodyPoseAt(*hind_space_, *hind_cs_, pair, t);
  const std::array<int64_t, 5> node = NodeOf(pair, t);
  Pose5 v;
  for (int k = 0; k < 5; ++k) v.v[k] = static_cast<double>(node[k]) * grid_[k];
  // z does not enter a list (the trunk rule leaves the forward position free).
  return TransformOf(v, 0);
}

namespace {

// For every trunk sample s in [s_begin, s_end), the matching indexed sample
// with the smallest rank (its own §8 body error; ties to the lower position)
// for H * X_HF(s), appended to `out` (in s order; callers make the list
// distinct and ascending). A query starts from the choice of the previous
// trunk sample, or of the one a row before, when that matches it too
// (neighbouring samples mostly share their choice), so the tree prunes on
// rank from the start. `poses` and `rank` are indexed by item.
void BestMatches(const RankedPoseTree& tree, const std::vector<Transform>& poses, const std::vector<float>& rank,
                 const TrunkSpace& trunk, const Transform& H, const TrunkMatch& match, size_t s_begin,
                 size_t s_end, std::vector<uint32_t>* out) {
  // Trunk samples are mediolateral-major: s - dv_samples is the same
  // dorsoventral bend one mediolateral step back.
  const size_t ndv = static_cast<size_t>(trunk.dv_samples);
  std::array<uint32_t, 256> row;  // row[j]: the choice of the latest sample with dorsoventral index j
  row.fill(kNoSample);
  uint32_t previous = kNoSample;  // the previous sample's, within a row
  const RankedPoseTree::Rule rule(match);
  for (size_t s = s_begin; s < s_end; ++s) {
    const RankedPoseTree::Query w(H * trunk.X_HF[s], rule);
    uint32_t best = kNoSample;
    float best_rank = std::numeric_limits<float>::infinity();
    const uint32_t above = ndv <= row.size() ? row[s % ndv] : kNoSample;
    for (uint32_t seed : {previous, above}) {
      if (seed == kNoSample || seed == best) continue;
      if ((rank[seed] < best_rank || (rank[seed] == best_rank && seed < best)) &&
          TrunkPosesMatch(w.X, poses[seed], rule.box_cm, rule.min_trace)) {
        best = seed;
        best_rank = rank[seed];
      }
    }
    tree.Best(w, &best, &best_rank);
    if (best != kNoSample) out->push_back(best);
    previous = (s + 1) % ndv == 0 ? kNoSample : best;
    if (ndv <= row.size()) row[s % ndv] = best;
  }
}

// Sorts out[begin, end) and drops repeats there.
void MakeDistinct(size_t begin, std::vector<uint32_t>* out) {
  std::sort(out->begin() + begin, out->end());
  out->erase(std::unique(out->begin() + begin, out->end()), out->end());
}

}  // namespace

void QuadProblem::ComputeList(const RankedPoseTree& index, const Transform& H, std::vector<uint32_t>* out) const {
  const size_t begin = out->size();
  BestMatches(index, fore_pose_, fore_rank_, *trunk_, H, params_.match, 0, trunk_->X_HF.size(), out);
  MakeDistinct(begin, out);
}

QuadProblem::List QuadProblem::RdFor(BipedProblem::Pair pair) const {
  const uint64_t key = RdKey(pair);
  if (const List* l = rd_memo_.Find(key)) return *l;
  const uint32_t begin = static_cast<uint32_t>(rd_items_.size());
  ComputeList(fore_back_index_, ListPose(pair, t_fore_rd_, rd_on_grid_), &rd_items_);
  const List list{begin, static_cast<uint32_t>(rd_items_.size() - begin)};
  rd_memo_.Insert(key, list);
  return list;
}

QuadProblem::List QuadProblem::RluFor(BipedProblem::Pair pair, int fore_slice) const {
  const uint64_t key = RluKey(pair, fore_slice);
  if (const List* l = rlu_memo_.Find(key)) return *l;
  const uint32_t begin = static_cast<uint32_t>(rlu_items_.size());
  if (fore_slice >= 0 && fore_slice < static_cast<int>(fore_slice_index_.size())) {
    ComputeList(fore_slice_index_[fore_slice], ListPose(pair, t_fore_rlu_, rlu_on_grid_), &rlu_items_);
  }
  const List list{begin, static_cast<uint32_t>(rlu_items_.size() - begin)};
  rlu_memo_.Insert(key, list);
  return list;
}

// Parts a list is split into when a phase has fewer than four lists per thread.
constexpr int64_t kListParts = 8;

void QuadProblem::Prepare(const std::vector<uint64_t>& pop) const {
  if (params_.threads > 1 && !pool_) pool_ = std::make_unique<internal::WorkerPool>(params_.threads);
  const int bh = hind_.bits();
  const uint64_t hind_mask = Mask(bh), rd_mask = Mask(bits_fore_rd_);
  // Computes pending_ (sorted, distinct) on the worker threads, then appends
  // the lists to the memo in key order. With few lists each is split into
  // parts over the trunk samples, so the threads stay busy (a part's queries
  // are independent; the parts are joined and made distinct).
  auto compute = [&](bool rlu) {
    // By tree (RLU lists: the fore slice, every slice outside the space as
    // one), then key, so consecutive lists share a tree in cache.
    const int32_t nz = static_cast<int32_t>(fore_slice_index_.size());
    if (rlu) {
      for (Pending& w : pending_)
        if (w.slice < 0 || w.slice >= nz) w.slice = nz;
    }
    std::sort(pending_.begin(), pending_.end(), [](const Pending& a, const Pending& b) {
      return a.slice < b.slice || (a.slice == b.slice && a.key < b.key);
    });
    pending_.erase(std::unique(pending_.begin(), pending_.end(),
                               [](const Pending& a, const Pending& b) { return a.key == b.key; }),
                   pending_.end());
    const int64_t m = static_cast<int64_t>(pending_.size());
    if (m == 0) return;
    const int64_t threads = pool_ ? pool_->threads() : 1;
    const int64_t parts = m >= 4 * threads ? 1 : kListParts;
    const size_t n_trunk = trunk_->X_HF.size();
    if (pending_items_.size() < static_cast<size_t>(m * parts)) pending_items_.resize(m * parts);
    // Each list's hind body pose, once for all its parts.
    for (Pending& w : pending_) {
      w.H = rlu ? ListPose(w.hind, t_fore_rlu_, rlu_on_grid_) : ListPose(w.hind, t_fore_rd_, rd_on_grid_);
    }
    auto run = [&](int64_t u) {
      if (CancelRaised()) return;  // the flag never falls again: the check after the loop sees it
      const Pending& w = pending_[u / parts];
      const size_t part = static_cast<size_t>(u % parts);
      std::vector<uint32_t>& items = pending_items_[u];
      items.clear();
      const size_t s0 = n_trunk * part / parts, s1 = n_trunk * (part + 1) / parts;
      if (!rlu) {
        BestMatches(fore_back_index_, fore_pose_, fore_rank_, *trunk_, w.H, params_.match, s0, s1, &items);
      } else if (w.slice < nz) {
        BestMatches(fore_slice_index_[w.slice], fore_pose_, fore_rank_, *trunk_, w.H, params_.match, s0, s1, &items);
      }
    };
    // A list takes 0.1-1 ms: worth handing to the pool from one part on.
    if (pool_) {
      pool_->Run(m * parts, run);
    } else {
      for (int64_t u = 0; u < m * parts; ++u) run(u);
    }
    if (CancelRaised()) {  // some lists may be missing: memoise none of them
      interrupted_ = true;
      return;
    }
    std::vector<uint32_t>& all = rlu ? rlu_items_ : rd_items_;
    for (int64_t i = 0; i < m; ++i) {
      const size_t begin = all.size();
      for (int64_t part = 0; part < parts; ++part) {
        const std::vector<uint32_t>& items = pending_items_[i * parts + part];
        all.insert(all.end(), items.begin(), items.end());
      }
      MakeDistinct(begin, &all);
      const List list{static_cast<uint32_t>(begin), static_cast<uint32_t>(all.size() - begin)};
      (rlu ? rlu_memo_ : rd_memo_).Insert(pending_[i].key, list);
    }
  };
  // Phase 1: the RD lists of the hind pairs. When they depend on one hind key
  // pose only, and there are at most three populations' worth of them, the
  // GA would visit most anyway: the first call computes them all at once,
  // which keeps the threads busy.
  pending_.clear();
  if (!rd_all_tried_) {
    rd_all_tried_ = true;
    const std::vector<uint32_t>* keys = nullptr;
    std::vector<uint32_t> all;
    if (rd_dep_rd_ && !rd_dep_rlu_) {
      keys = &hind_cs_->back;
    } else if (rd_dep_rlu_ && !rd_dep_rd_) {
      all.resize(hind_cs_->samples.size());
      std::iota(all.begin(), all.end(), 0u);
      keys = &all;
    }
    if (keys && keys->size() <= 3 * pop.size()) {
      // The other member of the pair only has to be a valid position: it gets weight 0.
      for (uint32_t v : *keys) {
        if (!rd_memo_.Find(RdKey({v, v}))) pending_.push_back({RdKey({v, v}), -1, {v, v}});
      }
    }
  }
  // Each candidate's decoding so far goes to prepared_ (EvaluatePopulation
  // scores from it).
  prepared_.resize(pop.size());
  for (size_t i = 0; i < pop.size(); ++i) {
    Step& st = prepared_[i];
    st.hind = hind_.Decode(pop[i] & hind_mask);
    st.fore_rd = kNoSample;
    if (st.hind.rlu == kNoSample) continue;
    const uint64_t key = RdKey(st.hind);
    if (!rd_memo_.Find(key)) pending_.push_back({key, -1, st.hind});
  }
  compute(false);
  if (interrupted_) return;
  // Phase 2: the RLU lists their fore RDs select.
  pending_.clear();
  for (size_t i = 0; i < pop.size(); ++i) {
    Step& st = prepared_[i];
    if (st.hind.rlu == kNoSample) continue;
    const List rd = *rd_memo_.Find(RdKey(st.hind));
    if (rd.count == 0) continue;
    st.fore_rd = rd_items_[rd.begin + ((pop[i] >> bh) & rd_mask) % rd.count];
    const int32_t slice = fore_slice_[st.fore_rd] + fore_cs_->dual_support_slices;
    st.rlu_key = RluKey(st.hind, slice);
    if (!rlu_memo_.Find(st.rlu_key)) pending_.push_back({st.rlu_key, slice, st.hind});
  }
  compute(true);
}

BipedProblem::Pair QuadProblem::ForePair(BipedProblem::Pair hind, uint64_t rd_index, uint64_t rlu_index) const {
  const List rd = RdFor(hind);
  if (rd.count == 0) return {};
  BipedProblem::Pair f;
  f.rd = rd_items_[rd.begin + rd_index % rd.count];
  const List rlu = RluFor(hind, fore_slice_[f.rd] + fore_cs_->dual_support_slices);
  f.rlu = rlu.count == 0 ? kNoSample : rlu_items_[rlu.begin + rlu_index % rlu.count];
  return f;
}

QuadProblem::Candidate QuadProblem::Decode(uint64_t c) const {
  Candidate out;
  const int bh = hind_.bits();
  out.hind = hind_.Decode(c & Mask(bh));
  if (out.hind.rlu == kNoSample) return out;
  out.fore = ForePair(out.hind, (c >> bh) & Mask(bits_fore_rd_), (c >> (bh + bits_fore_rd_)) & Mask(bits_fore_rlu_));
  return out;
}

double QuadProblem::Fitness(uint64_t c) const {
  const Candidate k = Decode(c);
  if (k.hind.rlu == kNoSample || k.fore.rd == kNoSample || k.fore.rlu == kNoSample) return 0.0;
  return 1.0 / (1.0 + hind_.Terms(k.hind).Total() + fore_.Terms(k.fore).Total());
}

std::shared_ptr<const QuadProblem::Lists> QuadProblem::ExportLists() const {
  auto out = std::make_shared<Lists>();
  out->rd_memo = rd_memo_;
  out->rlu_memo = rlu_memo_;
  out->rd_items = rd_items_;
  out->rlu_items = rlu_items_;
  return out;
}

absl::Status QuadProblem::ImportLists(const Lists& lists) {
  if (!lists.rd_memo.SameShape(rd_memo_) || !lists.rlu_memo.SameShape(rlu_memo_)) {
    return absl::InvalidArgumentError("find quad path: the reused fore lists come from a problem of another shape");
  }
  const size_t m = fore_cs_->samples.size();
  for (const std::vector<uint32_t>* items : {&lists.rd_items, &lists.rlu_items}) {
    for (uint32_t f : *items) {
      if (f >= m) return absl::InvalidArgumentError("find quad path: a reused fore list names a sample out of range");
    }
  }
  rd_memo_ = lists.rd_memo;
  rlu_memo_ = lists.rlu_memo;
  rd_items_ = lists.rd_items;
  rlu_items_ = lists.rlu_items;
  imported_ = lists.size();
  rd_all_tried_ = false;
  return absl::OkStatus();
}

std::shared_ptr<const QuadProblem::Lists> QuadListCache::Get(const std::string& key) {
  std::lock_guard lock(mu_);
  auto it = slots_.find(key);
  if (it == slots_.end()) return nullptr;
  it->second.used = ++clock_;
  return it->second.lists;
}

void QuadListCache::Put(const std::string& key, std::shared_ptr<const QuadProblem::Lists> lists) {
  if (!lists || capacity_ == 0) return;
  std::lock_guard lock(mu_);
  Slot& slot = slots_[key];
  if (!slot.lists || slot.lists->size() < lists->size()) slot.lists = std::move(lists);
  slot.used = ++clock_;
  while (slots_.size() > capacity_) {
    auto oldest = slots_.begin();
    for (auto it = slots_.begin(); it != slots_.end(); ++it)
      if (it->second.used < oldest->second.used) oldest = it;
    slots_.erase(oldest);
  }
}

double QuadProblem::PreparedFitness(uint64_t c, const Step& st) const {
  if (st.hind.rlu == kNoSample || st.fore_rd == kNoSample) return 0.0;
  const List* rlu = rlu_memo_.Find(st.rlu_key);
  if (rlu->count == 0) return 0.0;
  const int bh = hind_.bits();
  const BipedProblem::Pair f{st.fore_rd,
                             rlu_items_[rlu->begin + ((c >> (bh + bits_fore_rd_)) & Mask(bits_fore_rlu_)) % rlu->count]};
  return 1.0 / (1.0 + hind_.Terms(st.hind).Total() + fore_.Terms(f).Total());
}

void QuadProblem::EvaluatePopulation(const std::vector<uint64_t>& pop, std::vector<double>* fit) const {
  Prepare(pop);
  fit->resize(pop.size());
  if (interrupted_) {  // cancelled: the lists are incomplete, and the result is discarded
    std::fill(fit->begin(), fit->end(), 0.0);
    return;
  }
  constexpr int64_t kChunk = 128;
  const int64_t n = static_cast<int64_t>(pop.size()), chunks = (n + kChunk - 1) / kChunk;
  auto run = [&](int64_t k) {
    for (int64_t i = k * kChunk; i < std::min(n, (k + 1) * kChunk); ++i) (*fit)[i] = PreparedFitness(pop[i], prepared_[i]);
  };
  if (pool_) {
    pool_->Run(chunks, run);
  } else {
    for (int64_t k = 0; k < chunks; ++k) run(k);
  }
}

std::vector<uint32_t> QuadProblem::ForeRdList(BipedProblem::Pair hind) const {
  const List rd = RdFor(hind);
  return {rd_items_.begin() + rd.begin, rd_items_.begin() + rd.begin + rd.count};
}

std::vector<uint32_t> QuadProblem::ForeRluList(BipedProblem::Pair hind, int fore_slice) const {
  const List rlu = RluFor(hind, fore_slice);
  return {rlu_items_.begin() + rlu.begin, rlu_items_.begin() + rlu.begin + rlu.count};
}

absl::StatusOr<QuadPathResult> FindQuadPath(const QuadProblem& problem, const GaParams& ga,
                                            const StageControl& control) {
  if (absl::Status s = ValidateGaParams(ga, problem.bits()); !s.ok()) return s;
  absl::StatusOr<GaResult> r = RunGa(problem, ga, control);
  if (!r.ok()) return r.status();
  QuadPathResult out;
  out.ga = *std::move(r);
  out.best = problem.Decode(out.ga.best);
  out.bits = problem.bits();
  out.memoised_lists = problem.MemoisedLists() - problem.ImportedLists();
  out.reused_lists = problem.ImportedLists();
  if (!(out.ga.best_fitness > 0) || out.best.fore.rlu == kNoSample) {
    return absl::FailedPreconditionError(
        "find quad path: no candidate satisfies the trunk constraint at the ipsilateral phase; raise "
        "quad.trunk_tolerance_deg, change quad.ipsilateral_phase, or raise ga.iterations");
  }
  out.hind_terms = problem.HindTerms(out.best.hind);
  out.fore_terms = problem.ForeTerms(out.best.fore);
  return out;
}

}  // namespace gaga

namespace gaga {
namespace {

// The point at s in [0, 1] of the cubic Hermite curve from p0 to p1 with end
// tangents t0 and t1.
Vec3 Hermite(const Vec3& p0, const Vec3& t0, const Vec3& p1, const Vec3& t1, double s) {
  const double s2 = s * s, s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * t0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * t1;
}

}  // namespace

absl::StatusOr<QuadAnimation> AnimateQuadGait(const Limb& hind_right, const LimbSpace& hind,
                                              const ConstrainedSpace& hind_cs, const Limb& fore_right,
                                              const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                              const Trunk& trunk, const TrunkSpace& trunk_space,
                                              const QuadProblem::Candidate& best, double p,
                                              const AnimateParams& hind_params, const AnimateParams& fore_params) {
  if (hind_params.frames_per_cycle != fore_params.frames_per_cycle) {
    return absl::InvalidArgumentError("animate.frames_per_cycle: the hind and fore systems need the same frame count");
  }
  if (!kQuadIpsilateralPhase.Contains(p)) {
    return absl::InvalidArgumentError(kQuadIpsilateralPhase.OutOfRange(kQuadPrefix));
  }
  absl::StatusOr<GaitAnimation> h = AnimateBipedGait(hind_right, hind, hind_cs, best.hind, hind_params);
  if (!h.ok()) return h.status();
  absl::StatusOr<GaitAnimation> f = AnimateBipedGait(fore_right, fore, fore_cs, best.fore, fore_params);
  if (!f.ok()) return f.status();
  QuadAnimation q;
  q.hind = *std::move(h);
  q.fore = *std::move(f);
  const int F = q.hind.frames;
  q.phase_frames = static_cast<int>(std::lround(p * F)) % F;
  q.ipsilateral_phase = static_cast<double>(q.phase_frames) / F;
  const int P = q.phase_frames;
  const double S_f = q.fore.timing.stride_cm;
  // World frame w shows fore frame (w - P) mod F; frames before P belong to
  // the fore's previous loop, one fore stride back.
  auto fore_frame = [&](int w) { return (w - P + F) % F; };
  auto fore_shift = [&](int w) { return w < P ? -S_f : 0.0; };
  // Place the fore system so its root is on average the neutral trunk's
  // forward extent ahead of the hind root.
  double mean_h = 0, mean_f = 0;
  for (int w = 0; w < F; ++w) {
    mean_h += q.hind.root_position_cm[3 * w + 2];
    mean_f += q.fore.root_position_cm[3 * fore_frame(w) + 2] + fore_shift(w);
  }
  q.fore_offset_z_cm = (mean_h - mean_f) / F + trunk_space.p_HF0_cm.z;

  SkeletonTrack hind_track = BipedSkeletonTrack(hind_right, q.hind, "hind");
  const SkeletonTrack fore_local = BipedSkeletonTrack(fore_right, q.fore, "fore");
  SkeletonTrack& t = q.track;
  t.frames = F;
  t.time = hind_track.time;
  t.chains = std::move(hind_track.chains);
  t.events = std::move(hind_track.events);
  t.prints = std::move(hind_track.prints);
  for (const ChainTrack& local : fore_local.chains) {
    ChainTrack c = local;
    const size_t per_frame = local.point_names.size() * 3;
    for (int w = 0; w < F; ++w) {
      const int g = fore_frame(w);
      const double dz = q.fore_offset_z_cm + fore_shift(w);
      for (size_t k = 0; k < per_frame; ++k) {
        c.positions_cm[w * per_frame + k] = local.positions_cm[g * per_frame + k] + (k % 3 == 2 ? dz : 0.0);
      }
      c.stance[w] = local.stance[g];
    }
    t.chains.push_back(std::move(c));
  }
  for (const TrackEvent& e : fore_local.events) {
    double time = e.time + q.ipsilateral_phase;
    t.events.push_back({e.name, e.chain, time - std::floor(time)});
  }
  for (const TrackPrint& pr : fore_local.prints) {
    const int w = (static_cast<int>(std::lround(pr.time * F)) + P) % F;
    const double time = static_cast<double>(w) / F;
    t.prints.push_back({pr.chain, pr.position_cm + Vec3{0, 0, q.fore_offset_z_cm + fore_shift(w)}, time});
  }
  // The trunk: a Hermite curve between the roots, leaving each along its body
  // frame's forward axis; and the fore body frame relative to the hind one.
  ChainTrack trunk_chain;
  trunk_chain.name = "trunk";
  trunk_chain.kind = "trunk";
  const int points = std::clamp(trunk.vertebra_count, 1, 20) + 1;
  for (int k = 0; k < points; ++k)
    trunk_chain.point_names.push_back(k == 0 ? "hind_root" : k == points - 1 ? "fore_root" : absl::StrCat("t", k));
  trunk_chain.positions_cm.reserve(static_cast<size_t>(F) * points * 3);
  q.trunk_angles_rad.resize(3 * static_cast<size_t>(F));
  q.trunk_length_cm.resize(F);
  q.fore_frame.resize(F);
  q.X_WF.resize(F);
  for (int w = 0; w < F; ++w) {
    const Transform& X_WH = q.hind.root_pose[w];
    Transform X_WF = q.fore.root_pose[fore_frame(w)];
    X_WF.p.z += q.fore_offset_z_cm + fore_shift(w);
    q.fore_frame[w] = fore_frame(w);
    q.X_WF[w] = X_WF;
    const double len = Norm(X_WF.p - X_WH.p);
    const Vec3 t0 = len * (X_WH.R * Vec3{0, 0, 1}), t1 = len * (X_WF.R * Vec3{0, 0, 1});
    for (int k = 0; k < points; ++k) {
      const Vec3 pt = Hermite(X_WH.p, t0, X_WF.p, t1, static_cast<double>(k) / (points - 1));
      trunk_chain.positions_cm.insert(trunk_chain.positions_cm.end(), {pt.x, pt.y, pt.z});
    }
    const Vec3 rel = EulerFromRotation(X_WH.R.Transposed() * X_WF.R);
    for (int k = 0; k < 3; ++k) q.trunk_angles_rad[3 * w + k] = rel[k];
    q.trunk_length_cm[w] = len;
  }
  t.chains.push_back(std::move(trunk_chain));
  return q;
}

TrunkObservables ComputeTrunkObservables(const QuadAnimation& a) {
  TrunkObservables o;
  const size_t F = a.trunk_length_cm.size();
  if (F == 0) return o;
  double lo[4], hi[4];
  for (int k = 0; k < 4; ++k) lo[k] = 1e300, hi[k] = -1e300;
  for (size_t w = 0; w < F; ++w) {
    for (int k = 0; k < 4; ++k) {
      const double v = k < 3 ? a.trunk_angles_rad[3 * w + k] * kRadToDeg : a.trunk_length_cm[w];
      lo[k] = std::min(lo[k], v);
      hi[k] = std::max(hi[k], v);
    }
  }
  o.dorsoventral_deg = hi[0] - lo[0];
  o.mediolateral_deg = hi[1] - lo[1];
  o.roll_deg = hi[2] - lo[2];
  o.length_change_cm = hi[3] - lo[3];
  return o;
}

TrunkJoins MeasureTrunkJoins(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                             const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, const TrunkMatch& match,
                             const QuadProblem::Candidate& c, double p) {
  auto measure = [&](double t, uint32_t fore_pos) {
    const Transform H = HindBodyPoseAt(hind, hind_cs, c.hind, t);
    const Transform F = BodyPose(fore, fore_cs, fore_cs.samples[fore_pos]);
    TrunkJoin best;
    best.normalised = std::numeric_limits<double>::infinity();
    for (const Transform& X_HF : trunk.X_HF) {
      const Transform X = H * X_HF;
      // Geodesic angle from trace(R_X^T R_F) = 1 + 2 cos(angle).
      double trace = 0;
      for (int i = 0; i < 9; ++i) trace += X.R.m[i] * F.R.m[i];
      const double angle = std::acos(std::clamp((trace - 1) / 2, -1.0, 1.0));
      const double dx = std::abs(X.p.x - F.p.x), dy = std::abs(X.p.y - F.p.y);
      const double e = std::max({angle / match.tolerance_rad, dx / match.box_cm, dy / match.box_cm});
      if (e < best.normalised) best = {e, angle * kRadToDeg, dx, dy};
    }
    return best;
  };
  return {measure(p, c.fore.rd), measure(p + fore_cs.timing.duty_factor - 0.5, c.fore.rlu)};
}

}  // namespace gaga
