// RankedPoseTree: the best-ranked stored pose that matches a predicted body
// pose under the trunk rule (§11), the query behind the quadrupeds' fore
// candidate lists.
#ifndef GAGA_CORE_POSE_TREE_H_
#define GAGA_CORE_POSE_TREE_H_

#include <cstdint>
#include <vector>

#include "core/math.h"
#include "core/trunk.h"

namespace gaga {

// The best-ranked match of a pose among some samples of a constrained space:
// the query of the fore candidate lists (§11). A k-d tree over the same five
// components as PoseIndex (x, y, forward x, forward y, up x), split on the
// component widest in units of the match radii, with at most kLeaf entries a
// leaf; each node keeps its entries' bounding box and their smallest
// (rank, item). A query visits only nodes whose box meets the query's box and
// that could improve on the best match so far, children with the better
// smallest rank first, so it finds the best match early and then prunes on
// rank, and an empty neighbourhood costs a few box tests. Immutable after
// Build; queries are thread-safe.
class RankedPoseTree {
 public:
  static constexpr int kLeaf = 32;
  // Indexes the distinct `items` with their poses pose[item] and ranks
  // rank[item] (both indexed by item, for example by position into
  // cs.samples with poses from BodyPose); a leaf's entries are ordered by
  // (rank, item). The radii are the rule's: they only shape the splits (any
  // query radii work).
  void Build(const std::vector<Transform>& pose, const std::vector<uint32_t>& items, double position_radius_cm,
             double tolerance_rad, const std::vector<float>& rank);
  // The trunk rule's constants for queries (computed once for many).
  struct Rule {
    explicit Rule(const TrunkMatch& match);
    double box_cm, min_trace;  // the exact rule (TrunkPosesMatch)
    double rad_f[5];           // the float pre-test's radii per component, wider than the rule's
  };
  // A query: the predicted pose X under `rule` (not owned; must outlive the query).
  struct Query {
    Query(const Transform& X, const Rule& rule);
    Transform X;
    const Rule* rule;
    float qf_lo[5], qf_hi[5];  // X's components (PoseIndex::QueryVector) -/+ rule.rad_f
  };
  // Lowers (*best_rank, *best) to the smallest (rank, item) of an entry whose
  // pose matches query.X under the trunk rule (TrunkPosesMatch with the pose
  // given to Build), if one is smaller; *best == kNoSample with
  // *best_rank == +inf means none yet.
  void Best(const Query& query, uint32_t* best, float* best_rank) const;
  size_t size() const { return entries_.size(); }

 private:
  struct Node {
    float lo[5], hi[5];   // bounding box of the node's entries' components
    float min_rank;       // smallest (rank, item) of its entries
    uint32_t min_item;
    uint32_t begin, end;  // entries_[begin, end)
    uint32_t right;       // right child (the left one follows the node); 0 for a leaf
    uint32_t pad;
  };
  static_assert(sizeof(Node) == 64, "one cache line per node");
  // An entry: what a leaf scan tests first (half a cache line); the pose for
  // the exact rule lies apart, in pose_.
  struct Entry {
    float v[5];     // x, y (cm), forward x, forward y, up x
    float rank;     // rank[item]
    uint32_t item;  // position into cs.samples
    uint32_t pad;
  };
  static_assert(sizeof(Entry) == 32, "two entries per cache line");
  uint32_t BuildNode(uint32_t begin, uint32_t end);
  std::vector<Entry> entries_;             // in tree order
  std::vector<Transform> pose_;            // (entries) the indexed poses, in tree order
  std::vector<Node> nodes_;                // preorder; nodes_[0] is the root
  double scale_[5] = {1, 1, 1, 1, 1};      // per component: 1 / match radius, for choosing splits
};

}  // namespace gaga

#endif  // GAGA_CORE_POSE_TREE_H_
