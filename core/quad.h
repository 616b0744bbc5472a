// Quadrupedal gaits (§11): the fore candidate lists, the Find Quad Path
// problem, and the four-limb reconstruction with the trunk.
//
// The hind and fore pairs each form a bipedal system with its own trunk-pruned
// constrained space. The hind right touchdown (RD) is at stride time 0 and the
// fore RD at the ipsilateral phase p. A candidate is the hind RD and RLU bits
// of the bipedal encoding, then one index into the fore RD list and one into
// the fore RLU list of that hind pair.
#ifndef GAGA_CORE_QUAD_H_
#define GAGA_CORE_QUAD_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "core/animate.h"
#include "core/export.h"
#include "core/ga.h"
#include "core/parallel.h"
#include "core/pose_tree.h"
#include "core/trunk.h"

namespace gaga {

struct QuadProblemParams {
  FitnessWeights weights;
  double hind_target_height_cm = 0;  // H of §8 for the hind system
  double fore_target_height_cm = 0;  // and for the fore system
  double ipsilateral_phase = 0.5;    // p in [0, 1)
  TrunkMatch match;                  // the trunk rule of the candidate lists
  int threads = 1;                   // for Prepare's list computations (results do not depend on it)
  // Optional cancel flag (not owned; must outlive the problem), polled per
  // list while Prepare computes lists (a list takes 0.1-1 ms, a first
  // population's lists can take seconds). Once it is raised, Prepare stops,
  // memoises nothing more and EvaluatePopulation scores every candidate 0:
  // the GA then returns CANCELLED at its next iteration, and the problem's
  // results are not to be used.
  const std::atomic<bool>* cancelled = nullptr;
  // The pose grid of the lists between key events. When the hind body pose
  // a list is for lies strictly between two key poses (it depends on both the
  // RD and the RLU), it is rounded to the nearest node of a grid whose cells
  // are pose_grid * match.box_cm wide in x and y and pose_grid *
  // match.tolerance_rad in pitch, yaw and roll; the list is computed at that
  // node and shared by every hind pair rounding to it. That moves the pose by
  // at most half a cell per component. 0: one list per hind pair (exact; the
  // lists then cost O(pairs visited)). Range [0, 1].
  double pose_grid = 0;
};

// The hind body pose at stride time t (cm, rad), from the key poses of a hind
// RD-RLU pair: RD at 0, RLU at beta - 0.5, and (approached from below) RLD,
// the RD's sibling, at 0.5; linear in x, y and the three body angles in
// between. For t in [0.5, 1) it is the mirror image of the pose at t - 0.5
// (the left limb's half-cycle), so at exactly 0.5 the mirrored RD, which the
// sibling constraint keeps within the organize tolerance and box of RLD. z is
// the RD's (§11: the forward position at p is replaced by RD's).
Transform HindBodyPoseAt(const LimbSpace& hind, const ConstrainedSpace& hind_cs, BipedProblem::Pair pair, double t);

// Find Quad Path's problem. Fitness is the §8 error of the hind pair plus that
// of the fore pair, as 1 / (1 + e_hind + e_fore); 0 when the hind RLU slice,
// a fore list, or the fore RLU group is empty.
//
// Fore lists, per hind pair (memoised on the key poses they depend on):
//   RD list:  for every trunk sample s, among the fore back-data samples
//             that match HindBodyPoseAt(p) * X_HF(s) under the trunk rule, the
//             one with the smallest own §8 body error (the per-sample part of
//             the fitness; ties to the lower position); distinct, ascending;
//   RLU list: for the slice k + d (k the slice of the candidate's fore RD, d
//             the fore dual-support slices, as in the bipedal rule), the same
//             choice among the samples of that slice matching
//             HindBodyPoseAt(p + beta_f - 0.5) * X_HF(s), for every trunk
//             sample s; distinct, ascending.
// With params.pose_grid > 0, a list whose pose depends on both hind key poses
// is computed at the grid node nearest to that pose instead, and memoised by
// the node (so hind pairs sharing a node share the list).
// Each list is computed once (RankedPoseTree queries, O(trunk samples) each), so
// the hind pairs the GA visits cost O(n * m) overall and evaluation is O(1)
// after the first visit. RunGa evaluates each population with
// EvaluatePopulation, which first computes the lists it lacks and then the
// fitness values, both on params.threads threads. Fitness alone computes a
// missing list itself. Fitness, Prepare and EvaluatePopulation mutate the
// memo: call them from one thread at a time.
class QuadProblem {
 public:
  static absl::StatusOr<QuadProblem> Build(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                           const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                           const TrunkSpace& trunk, const QuadProblemParams& params);
  QuadProblem(QuadProblem&&) = default;
  QuadProblem& operator=(QuadProblem&&) = default;

  int bits() const { return hind_.bits() + bits_fore_rd_ + bits_fore_rlu_; }
  int bits_fore_index() const { return bits_fore_rd_; }
  double Fitness(uint64_t candidate) const;
  // Memoises every fore list the candidates of `pop` need (RD lists first,
  // then the RLU lists their fore RDs select), computing the missing ones in
  // parallel. The first call also computes every RD list when they depend
  // on one hind key pose and number at most three populations (the GA would
  // visit most of them anyway). A list is a function of its key alone, so the
  // fitness values, and the GA's result, do not depend on threads or on
  // calling this.
  void Prepare(const std::vector<uint64_t>& pop) const;
  // Prepare, then fit[i] = Fitness(pop[i]) on params.threads threads (the
  // memo is only read then). `fit` is resized to pop.size().
  void EvaluatePopulation(const std::vector<uint64_t>& pop, std::vector<double>* fit) const;

  struct Candidate {
    BipedProblem::Pair hind;
    BipedProblem::Pair fore;  // kNoSample members when a list or group is empty
  };
  Candidate Decode(uint64_t candidate) const;
  ErrorTerms HindTerms(BipedProblem::Pair p) const { return hind_.Terms(p); }
  ErrorTerms ForeTerms(BipedProblem::Pair p) const { return fore_.Terms(p); }

  // The lists of a hind pair (positions into fore_cs.samples), for tests.
  std::vector<uint32_t> ForeRdList(BipedProblem::Pair hind) const;
  std::vector<uint32_t> ForeRluList(BipedProblem::Pair hind, int fore_slice) const;
  // Distinct memoised lists so far (RD and RLU).
  size_t MemoisedLists() const { return rd_memo_.size() + rlu_memo_.size(); }

  // A list: a range of the RD or RLU items.
  struct List {
    uint32_t begin = 0, count = 0;  // into rd_items or rlu_items
  };
  // List key -> list: a dense array when the key space is small (a lookup
  // is one load), else a hash map.
  class Memo {
   public:
    void Init(uint64_t key_space);
    const List* Find(uint64_t key) const;
    void Insert(uint64_t key, List list);
    size_t size() const { return size_; }
    bool SameShape(const Memo& o) const { return dense_ == o.dense_ && table_.size() == o.table_.size(); }

   private:
    static constexpr uint32_t kAbsent = ~uint32_t{0};  // List::begin of an empty dense slot
    bool dense_ = true;
    std::vector<List> table_;
    absl::flat_hash_map<uint64_t, List> map_;
    size_t size_ = 0;
  };
  // Every list memoised so far, detached from the problem (a copy). A later
  // problem built from the same inputs (spaces, trunk space, phase, trunk
  // rule, weights and target heights: the caller keys them, see
  // QuadListCache) starts from them instead of computing them again.
  struct Lists {
    Memo rd_memo, rlu_memo;
    std::vector<uint32_t> rd_items, rlu_items;  // positions into fore_cs.samples
    size_t size() const { return rd_memo.size() + rlu_memo.size(); }
  };
  std::shared_ptr<const Lists> ExportLists() const;
  // Replaces the memo with `lists`. INVALID_ARGUMENT (and no change) when
  // they cannot come from a problem of this shape (memo key spaces, item
  // positions). Fitness values do not change: a list is a function of its key.
  absl::Status ImportLists(const Lists& lists);
  // Lists taken over by ImportLists.
  size_t ImportedLists() const { return imported_; }

 private:
  QuadProblem() = default;
  // The memo keys: the hind key poses a list depends on (and the fore slice).
  uint64_t RdKey(BipedProblem::Pair pair) const;
  uint64_t RluKey(BipedProblem::Pair pair, int fore_slice) const;
  // The grid node nearest to the hind body pose at time t: per component,
  // round(value / cell width).
  std::array<int64_t, 5> NodeOf(BipedProblem::Pair pair, double t) const;
  // That node packed for the memo keys (10 bits per component).
  uint64_t NodeKey(BipedProblem::Pair pair, double t) const;
  // The hind body pose a list at time t is computed for: HindBodyPoseAt, or
  // its grid node when `on_grid`.
  Transform ListPose(BipedProblem::Pair pair, double t, bool on_grid) const;
  List RdFor(BipedProblem::Pair pair) const;
  List RluFor(BipedProblem::Pair pair, int fore_slice) const;
  BipedProblem::Pair ForePair(BipedProblem::Pair hind, uint64_t rd_index, uint64_t rlu_index) const;
  // A candidate as Prepare decoded it: its hind pair, its fore RD (kNoSample
  // when the hind pair or its RD list is empty) and its RLU list's key.
  struct Step {
    BipedProblem::Pair hind;
    uint32_t fore_rd = kNoSample;
    uint64_t rlu_key = 0;
  };
  // Fitness of a candidate from Prepare's decoding, its lists memoised
  // (read-only: safe on many threads); equal to Fitness(candidate).
  double PreparedFitness(uint64_t candidate, const Step& step) const;
  // One list: the best matches in `index` for every trunk sample at body pose H.
  void ComputeList(const RankedPoseTree& index, const Transform& H, std::vector<uint32_t>* out) const;

  BipedProblem hind_, fore_;
  const LimbSpace* hind_space_ = nullptr;
  const LimbSpace* fore_space_ = nullptr;
  const ConstrainedSpace* hind_cs_ = nullptr;
  const ConstrainedSpace* fore_cs_ = nullptr;
  const TrunkSpace* trunk_ = nullptr;
  QuadProblemParams params_;
  double t_fore_rd_ = 0, t_fore_rlu_ = 0;
  bool rd_dep_rd_ = true, rd_dep_rlu_ = true, rlu_dep_rd_ = true, rlu_dep_rlu_ = true;
  bool rd_on_grid_ = false, rlu_on_grid_ = false;  // the lists memoised by grid node
  double grid_[5] = {0, 0, 0, 0, 0};               // cell widths: x, y (cm), pitch, yaw, roll (rad)
  int bits_fore_rd_ = 0, bits_fore_rlu_ = 0;
  std::vector<int32_t> fore_slice_;  // (fore m) slice of each fore constrained sample
  std::vector<Transform> fore_pose_;  // (fore m) BodyPose of each fore constrained sample
  std::vector<float> fore_rank_;      // (fore m) the sample's own §8 body error
  RankedPoseTree fore_back_index_;                // the fore back data (RD candidates)
  std::vector<RankedPoseTree> fore_slice_index_;  // (nz) the fore samples of each slice
  // Memo (grows during the GA; never shrinks).
  mutable Memo rd_memo_, rlu_memo_;
  size_t imported_ = 0;
  mutable std::vector<uint32_t> rd_items_, rlu_items_;
  // Prepare's scratch: the missing lists of one phase and their items.
  struct Pending {
    uint64_t key;
    int32_t slice;  // RLU lists: the fore slice; RD lists: -1
    BipedProblem::Pair hind;
    Transform H;    // the hind body pose the list is for (set by the phase's compute)
  };
  mutable std::vector<Pending> pending_;
  mutable std::vector<Step> prepared_;  // (the last Prepare's pop) each candidate's decoding
  mutable std::vector<std::vector<uint32_t>> pending_items_;
  mutable bool rd_all_tried_ = false;  // Prepare's first call considered computing every RD list
  mutable bool interrupted_ = false;  // params_.cancelled was raised while Prepare computed lists (caller's thread)
  bool CancelRaised() const { return params_.cancelled && params_.cancelled->load(std::memory_order_relaxed); }
  mutable std::unique_ptr<internal::WorkerPool> pool_;  // made by the first Prepare with threads > 1
};

// Fore lists kept between jobs in one process, by a key the caller makes of
// every input the lists depend on (see QuadProblem::Lists): the repeats of a
// study data point, or a rerun with another GA setting, compute them once.
// Keeps the `capacity` most recently used keys (a snapshot is a few MB).
// Thread-safe.
class QuadListCache {
 public:
  explicit QuadListCache(size_t capacity = 8) : capacity_(capacity) {}
  std::shared_ptr<const QuadProblem::Lists> Get(const std::string& key);
  // Keeps `lists` under key unless a snapshot with at least as many lists is there.
  void Put(const std::string& key, std::shared_ptr<const QuadProblem::Lists> lists);

 private:
  std::mutex mu_;
  size_t capacity_;
  uint64_t clock_ = 0;
  struct Slot {
    std::shared_ptr<const QuadProblem::Lists> lists;
    uint64_t used = 0;
  };
  std::map<std::string, Slot> slots_;
};

// Find Quad Path result.
struct QuadPathResult {
  GaResult ga;
  QuadProblem::Candidate best;
  ErrorTerms hind_terms, fore_terms;
  int bits = 0;
  size_t memoised_lists = 0;  // lists this run computed
  size_t reused_lists = 0;    // lists taken from a QuadListCache
};
absl::StatusOr<QuadPathResult> FindQuadPath(const QuadProblem& problem, const GaParams& ga, const StageControl& control);

// The four-limb cycle: the hind and fore bipedal animations (the fore one
// shifted by p in time, so it loops at p, and moved along z so that its root
// stays on average the neutral trunk's forward extent, p_HF0.z, ahead of the
// hind root), and the
// trunk as a curve between the two roots.
struct QuadAnimation {
  GaitAnimation hind, fore;
  double ipsilateral_phase = 0;  // as realised on the frame grid: round(p * F) / F
  int phase_frames = 0;          // round(p * F)
  double fore_offset_z_cm = 0;   // added to the fore system's z (plus -stride before p)
  SkeletonTrack track;           // hind_right, hind_left, fore_right, fore_left, trunk
  std::vector<int> fore_frame;   // (frames) the fore animation's frame shown at world frame w
  std::vector<Transform> X_WF;   // (frames) the fore body frame in the world
  QuadAnimationFrames Frames() const { return {&hind, &fore, fore_frame, X_WF}; }
  // Trunk bending per frame: the fore body frame relative to the hind one.
  std::vector<double> trunk_angles_rad;  // (frames x 3) pitch (dorsoventral), yaw (mediolateral), roll
  std::vector<double> trunk_length_cm;   // (frames) root-to-root distance
};
struct TrunkObservables {
  double dorsoventral_deg = 0, mediolateral_deg = 0, roll_deg = 0;  // max - min of the relative angles
  double length_change_cm = 0;                                       // max - min root-to-root distance
};
absl::StatusOr<QuadAnimation> AnimateQuadGait(const Limb& hind_right, const LimbSpace& hind,
                                              const ConstrainedSpace& hind_cs, const Limb& fore_right,
                                              const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                              const Trunk& trunk, const TrunkSpace& trunk_space,
                                              const QuadProblem::Candidate& best, double ipsilateral_phase,
                                              const AnimateParams& hind_params, const AnimateParams& fore_params);
TrunkObservables ComputeTrunkObservables(const QuadAnimation& anim);

// How well the trunk joins a candidate's hind and fore systems at the two fore
// key events, measured on the exact hind body pose (HindBodyPoseAt, never the
// pose grid's node): at the fore RD (stride time p) and the fore RLU
// (p + beta_f - 0.5), over every trunk sample s, the smallest normalised
// mismatch between HindBodyPoseAt(t) * X_HF(s) and the chosen fore sample's
// body pose: max(angle / match.tolerance_rad, |dx| / match.box_cm,
// |dy| / match.box_cm), angle the geodesic one. At most 1 means the trunk rule
// holds; with QuadProblemParams::pose_grid 0 it always does for a candidate
// with both fore samples. Requires c.fore.rd and c.fore.rlu set (not kNoSample).
struct TrunkJoin {
  double normalised = 0;
  double angle_deg = 0, lateral_cm = 0, vertical_cm = 0;  // at that trunk sample
};
struct TrunkJoins {
  TrunkJoin rd, rlu;
};
TrunkJoins MeasureTrunkJoins(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                             const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, const TrunkMatch& match,
                             const QuadProblem::Candidate& c, double ipsilateral_phase);

}  // namespace gaga

#endif  // GAGA_CORE_QUAD_H_
