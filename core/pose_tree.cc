#include "core/pose_tree.h"

#include <algorithm>
#include <cmath>
#include <limits>

#if defined(__SSE2__)
#include <xmmintrin.h>
#endif

namespace gaga {

void RankedPoseTree::Build(const std::vector<Transform>& pose, const std::vector<uint32_t>& items,
                           double position_radius_cm, double tolerance_rad, const std::vector<float>& rank) {
  for (int k = 0; k < 5; ++k) scale_[k] = 1.0 / std::max(k < 2 ? position_radius_cm : tolerance_rad, 1e-9);
  entries_.clear();
  entries_.reserve(items.size());
  for (size_t n = 0; n < items.size(); ++n) {
    double q[5], Rq[9];
    PoseIndex::QueryVector(pose[items[n]], q, Rq);
    Entry e{};
    for (int k = 0; k < 5; ++k) e.v[k] = static_cast<float>(q[k]);
    e.item = items[n];
    e.rank = rank[items[n]];
    entries_.push_back(e);
  }
  nodes_.clear();
  nodes_.reserve(2 * (entries_.size() / kLeaf + 1));
  if (!entries_.empty()) BuildNode(0, static_cast<uint32_t>(entries_.size()));
  // The poses in tree order, so a leaf's are together.
  pose_.resize(entries_.size());
  for (size_t k = 0; k < entries_.size(); ++k) pose_[k] = pose[entries_[k].item];
}

uint32_t RankedPoseTree::BuildNode(uint32_t begin, uint32_t end) {
  const uint32_t id = static_cast<uint32_t>(nodes_.size());
  nodes_.emplace_back();
  Node node{};
  for (int k = 0; k < 5; ++k) {
    node.lo[k] = std::numeric_limits<float>::infinity();
    node.hi[k] = -std::numeric_limits<float>::infinity();
  }
  node.min_rank = std::numeric_limits<float>::infinity();
  node.min_item = kNoSample;
  for (uint32_t i = begin; i < end; ++i) {
    const Entry& e = entries_[i];
    for (int k = 0; k < 5; ++k) {
      node.lo[k] = std::min(node.lo[k], e.v[k]);
      node.hi[k] = std::max(node.hi[k], e.v[k]);
    }
    if (e.rank < node.min_rank || (e.rank == node.min_rank && e.item < node.min_item)) {
      node.min_rank = e.rank;
      node.min_item = e.item;
    }
  }
  node.begin = begin;
  node.end = end;
  node.right = 0;
  if (end - begin <= static_cast<uint32_t>(kLeaf)) {
    // A leaf: its entries by (rank, item), so a scan stops at the first match.
    std::sort(entries_.begin() + begin, entries_.begin() + end, [](const Entry& a, const Entry& b) {
      return a.rank < b.rank || (a.rank == b.rank && a.item < b.item);
    });
  } else {
    // Split at the median of the component widest in units of the match radii.
    int axis = 0;
    double widest = -1;
    for (int k = 0; k < 5; ++k) {
      const double w = (static_cast<double>(node.hi[k]) - node.lo[k]) * scale_[k];
      if (w > widest) {
        widest = w;
        axis = k;
      }
    }
    const uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(entries_.begin() + begin, entries_.begin() + mid, entries_.begin() + end,
                     [axis](const Entry& a, const Entry& b) {
                       return a.v[axis] < b.v[axis] || (a.v[axis] == b.v[axis] && a.item < b.item);
                     });
    BuildNode(begin, mid);
    node.right = BuildNode(mid, end);
  }
  nodes_[id] = node;
  return id;
}

RankedPoseTree::Rule::Rule(const TrunkMatch& match) {
  box_cm = match.box_cm;
  min_trace = match.MinTrace();
  // A rotation within angle a of another moves each axis component by at
  // most a, so the rule bounds every component; the float test's radii are
  // wider by far more than float round-off, so it only drops entries the
  // exact rule would drop.
  for (int k = 0; k < 5; ++k) rad_f[k] = k < 2 ? match.box_cm + 2e-3 : match.tolerance_rad + 1.1e-4;
}

RankedPoseTree::Query::Query(const Transform& X_in, const Rule& r) : X(X_in), rule(&r) {
  double q[5], Rq[9];
  PoseIndex::QueryVector(X, q, Rq);
  for (int k = 0; k < 5; ++k) {
    qf_lo[k] = static_cast<float>(q[k] - r.rad_f[k]);
    qf_hi[k] = static_cast<float>(q[k] + r.rad_f[k]);
  }
}

namespace {

// A query's float box, loaded once for many box tests: whether it meets a
// box [lo, hi] of five components (a point when lo == hi). With SSE,
// components 0-3 take one compare each way.
class QueryBox {
 public:
  QueryBox(const float* lo, const float* hi) : lo4_(lo[4]), hi4_(hi[4]) {
#if defined(__SSE2__)
    lo_ = _mm_loadu_ps(lo);
    hi_ = _mm_loadu_ps(hi);
#else
    std::copy(lo, lo + 4, lo_);
    std::copy(hi, hi + 4, hi_);
#endif
  }
  bool Meets(const float* lo, const float* hi) const {
#if defined(__SSE2__)
    const __m128 in = _mm_and_ps(_mm_cmple_ps(_mm_loadu_ps(lo), hi_), _mm_cmpge_ps(_mm_loadu_ps(hi), lo_));
    return (_mm_movemask_ps(in) == 0xF) & (lo[4] <= hi4_) & (hi[4] >= lo4_);
#else
    bool in = (lo[4] <= hi4_) & (hi[4] >= lo4_);
    for (int k = 0; k < 4; ++k) in &= (lo[k] <= hi_[k]) & (hi[k] >= lo_[k]);
    return in;
#endif
  }

 private:
#if defined(__SSE2__)
  __m128 lo_, hi_;
#else
  float lo_[4], hi_[4];
#endif
  float lo4_, hi4_;
};

}  // namespace

void RankedPoseTree::Best(const Query& w, uint32_t* best_out, float* best_rank_out) const {
  if (nodes_.empty()) return;
  uint32_t best = *best_out;
  float best_rank = *best_rank_out;
  auto improves = [&](float rank, uint32_t item) { return rank < best_rank || (rank == best_rank && item < best); };
  const QueryBox box(w.qf_lo, w.qf_hi);
  uint32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[stack[--top]];
    if (!improves(n.min_rank, n.min_item) || !box.Meets(n.lo, n.hi)) continue;
    if (n.right == 0) {
      for (uint32_t k = n.begin; k < n.end; ++k) {
        const Entry& en = entries_[k];
        if (!improves(en.rank, en.item)) break;  // the rest ranks lower still
        if (!box.Meets(en.v, en.v) || !TrunkPosesMatch(w.X, pose_[k], w.rule->box_cm, w.rule->min_trace)) continue;
        best = en.item;
        best_rank = en.rank;
        break;
      }
      continue;
    }
    // The child with the better smallest rank goes on top (is visited first).
    const uint32_t left = static_cast<uint32_t>(&n - nodes_.data()) + 1, right = n.right;
    const Node& l = nodes_[left];
    const Node& r = nodes_[right];
    const bool left_first = l.min_rank < r.min_rank || (l.min_rank == r.min_rank && l.min_item < r.min_item);
    stack[top++] = left_first ? right : left;
    stack[top++] = left_first ? left : right;
  }
  *best_out = best;
  *best_rank_out = best_rank;
}

}  // namespace gaga
