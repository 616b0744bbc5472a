#include "core/exact_quad.h"

#include <algorithm>
#include <chrono>
#include <string>
#include <numeric>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "core/exact.h"

namespace gaga {

namespace {

// The bounds (BipedProblem sums) against the fitness's ErrorTerms totals.
constexpr double kBoundScale = 1 - 1e-5;

// The hind pairs of a bipedal problem in ascending PairError, best first:
// a min-heap holds, per RD not yet entered, body(RD) + the smallest body
// error of its slice; per entered RD, body(RD) + body(its next RLU in
// ascending body error); and the pairs whose error is computed. Popping an
// error means no pair left can have a smaller one (every key is a lower
// bound on the errors behind it). Slices are sorted when first entered.
class HindStream {
 public:
  struct Item {
    BipedProblem::Pair pair;
    size_t rd_index = 0;  // the candidate's RD index and RLU index (BipedProblem::Encode)
    uint32_t k = 0;
    double error = 0;     // PairError
  };

  explicit HindStream(const BipedProblem& p) : p_(p) {
    absl::flat_hash_map<uint64_t, int32_t> ids;
    const std::vector<uint32_t>& items = p.rlu_items();
    slice_of_.assign(p.rd_count(), -1);
    for (size_t i = 0; i < p.rd_count(); ++i) {
      const BipedProblem::RdEntry e = p.Rd(i);
      if (!e.count) continue;
      pairs_ += e.count;
      const uint64_t id = (static_cast<uint64_t>(e.start) << 32) | e.count;
      auto [it, fresh] = ids.try_emplace(id, static_cast<int32_t>(slices_.size()));
      if (fresh) {
        Slice s{e.start, e.count, std::numeric_limits<float>::infinity(), {}};
        for (uint32_t j = 0; j < e.count; ++j) s.min_body = std::min(s.min_body, p.Record(items[e.start + j])[0]);
        slices_.push_back(std::move(s));
      }
      slice_of_[i] = it->second;
      heap_.push_back({static_cast<double>(p.Record(e.rd)[0]) + slices_[it->second].min_body,
                       static_cast<uint32_t>(i), 0, kEnter});
    }
    std::make_heap(heap_.begin(), heap_.end(), Later);
  }

  int64_t pairs() const { return pairs_; }
  // A lower bound on the error of every pair not yet returned (inf: none left).
  double Floor() const { return heap_.empty() ? std::numeric_limits<double>::infinity() : heap_.front().key; }

  // The next pair in ascending error; false when none is left.
  bool Next(Item* out) {
    const std::vector<uint32_t>& items = p_.rlu_items();
    while (!heap_.empty()) {
      std::pop_heap(heap_.begin(), heap_.end(), Later);
      const Entry en = heap_.back();
      heap_.pop_back();
      Slice& sl = slices_[slice_of_[en.rd]];
      const uint32_t rd = p_.Rd(en.rd).rd;
      if (en.kind == kPair) {
        const uint32_t k = sl.order[en.j];
        *out = {{rd, items[sl.start + k]}, en.rd, k, en.key};
        return true;
      }
      if (en.kind == kEnter) {
        if (sl.order.empty()) Sort(&sl);
        Push({static_cast<double>(p_.Record(rd)[0]) + p_.Record(items[sl.start + sl.order[0]])[0], en.rd, 0, kNext});
        continue;
      }
      // kNext: the pair's error, and the RD's following RLU.
      const float* a = p_.Record(rd);
      Push({p_.PairError(a, p_.Record(items[sl.start + sl.order[en.j]])), en.rd, en.j, kPair});
      if (en.j + 1 < sl.count) {
        Push({static_cast<double>(a[0]) + p_.Record(items[sl.start + sl.order[en.j + 1]])[0], en.rd, en.j + 1, kNext});
      }
    }
    return false;
  }

 private:
  enum Kind : uint32_t { kPair = 0, kNext = 1, kEnter = 2 };
  struct Entry {
    double key;
    uint32_t rd;  // RD index
    uint32_t j;   // position in the slice's order
    uint32_t kind;
  };
  struct Slice {
    uint32_t start, count;
    float min_body;
    std::vector<uint32_t> order;  // RLU indices in ascending body error (ties: index), once entered
  };
  static bool Later(const Entry& a, const Entry& b) {
    if (a.key != b.key) return a.key > b.key;
    if (a.kind != b.kind) return a.kind > b.kind;
    if (a.rd != b.rd) return a.rd > b.rd;
    return a.j > b.j;
  }
  void Push(const Entry& e) {
    heap_.push_back(e);
    std::push_heap(heap_.begin(), heap_.end(), Later);
  }
  void Sort(Slice* sl) const {
    const std::vector<uint32_t>& items = p_.rlu_items();
    sl->order.resize(sl->count);
    std::iota(sl->order.begin(), sl->order.end(), 0u);
    std::sort(sl->order.begin(), sl->order.end(), [&](uint32_t a, uint32_t b) {
      const float ea = p_.Record(items[sl->start + a])[0], eb = p_.Record(items[sl->start + b])[0];
      return ea < eb || (ea == eb && a < b);
    });
  }

  const BipedProblem& p_;
  int64_t pairs_ = 0;
  std::vector<int32_t> slice_of_;  // (rd_count) each RD's slice, -1 when empty
  std::vector<Slice> slices_;
  std::vector<Entry> heap_;
};

// The best candidate so far.
struct Best {
  double fitness = 0;  // 0: none
  double error = std::numeric_limits<double>::infinity();  // hind + fore totals
  double hind = 0, fore = 0;
  uint64_t candidate = 0;
  QuadProblem::Candidate pairs;
};

// The search's state over one problem.
class QuadSearch {
 public:
  QuadSearch(const QuadProblem& q, const BipedProblem& hind, const BipedProblem& fore, const LimbSpace& fore_space,
             const ConstrainedSpace& fore_cs, double fore_floor)
      : q_(q), hind_(hind), fore_(fore), fore_space_(fore_space), fore_cs_(fore_cs), floor_(fore_floor),
        bh_(hind.bits()), bf_(q.bits_fore_index()) {
    // Each fore slice's smallest body error: with body(fore RD), a bound on
    // every fore pair through that slice's RLU list (a subset of the slice).
    const size_t nz = fore_cs.slice_start.empty() ? 0 : fore_cs.slice_start.size() - 1;
    slice_min_body_.assign(nz, std::numeric_limits<float>::infinity());
    for (size_t z = 0; z < nz; ++z) {
      for (uint32_t k = fore_cs.slice_start[z]; k < fore_cs.slice_start[z + 1]; ++k) {
        slice_min_body_[z] = std::min(slice_min_body_[z], fore.SampleError(fore_cs.slice_items[k]));
      }
    }
  }

  const Best& best() const { return best_; }
  int64_t fore_scored() const { return fore_scored_; }
  // The lower bound of every candidate with a hind pair of PairError e.
  double Bound(double e) const { return (e + floor_) * kBoundScale; }
  // True when a hind pair of PairError e may still tie or beat the best.
  bool MayImprove(double e) const { return !(Bound(e) > best_.error); }

  // Computes the fore lists of a batch of hind pairs together (Prepare).
  void PrepareLists(const std::vector<HindStream::Item>& batch) {
    pop_.clear();
    for (const HindStream::Item& it : batch) pop_.push_back(hind_.Encode(it.rd_index, it.k));
    q_.Prepare(pop_);  // the RD lists (and the RLU lists of each first fore RD)
    pop_.clear();
    for (const HindStream::Item& it : batch) {
      if (!MayImprove(it.error)) break;  // nor the later ones (ascending)
      const uint64_t c = hind_.Encode(it.rd_index, it.k);
      const double h = q_.HindTerms(it.pair).Total();
      const std::vector<uint32_t> rd = q_.ForeRdList(it.pair);
      seen_.clear();
      for (size_t i = 0; i < rd.size(); ++i) {
        const int slice = ForeRluSlice(rd[i]);
        if (!SliceMayImprove(h, rd[i], slice)) continue;  // Visit skips it too
        if (std::find(seen_.begin(), seen_.end(), slice) != seen_.end()) continue;
        seen_.push_back(slice);
        pop_.push_back(c | (static_cast<uint64_t>(i) << bh_));
      }
    }
    q_.Prepare(pop_);  // the RLU lists of every fore slice they reach
  }

  // The best fore pair of one hind pair, offered to the best so far.
  void Visit(const HindStream::Item& it) {
    const double h = q_.HindTerms(it.pair).Total();
    const std::vector<uint32_t> rd = q_.ForeRdList(it.pair);
    lists_.clear();
    for (size_t i = 0; i < rd.size(); ++i) {
      const float body_rd = fore_.SampleError(rd[i]);
      const int slice = ForeRluSlice(rd[i]);
      if (!SliceMayImprove(h, rd[i], slice)) continue;
      const std::vector<uint32_t>& rlu = RluList(it.pair, slice);
      for (size_t j = 0; j < rlu.size(); ++j) {
        if (h + (static_cast<double>(body_rd) + fore_.SampleError(rlu[j])) * kBoundScale > best_.error) continue;
        const BipedProblem::Pair f{rd[i], rlu[j]};
        const double e = q_.ForeTerms(f).Total();
        ++fore_scored_;
        const double fitness = 1.0 / (1.0 + h + e);  // as QuadProblem::Fitness
        if (fitness > best_.fitness) {
          best_ = {fitness, h + e, h, e,
                   hind_.Encode(it.rd_index, it.k) | (static_cast<uint64_t>(i) << bh_) |
                       (static_cast<uint64_t>(j) << (bh_ + bf_)),
                   {it.pair, f}};
        }
      }
    }
  }

 private:
  // False when no fore pair of this fore RD and RLU slice can tie or beat
  // the best with a hind pair of total h (or the slice is outside the space).
  bool SliceMayImprove(double h, uint32_t fore_rd, int slice) const {
    if (slice < 0 || static_cast<size_t>(slice) >= slice_min_body_.size()) return false;
    const double body = static_cast<double>(fore_.SampleError(fore_rd)) + slice_min_body_[slice];
    return !(h + body * kBoundScale > best_.error);
  }
  int ForeRluSlice(uint32_t fore_rd) const {
    return fore_cs_.SliceOf(fore_space_, fore_cs_.samples[fore_rd]) + fore_cs_.dual_support_slices;
  }
  // The RLU list of a hind pair and fore slice, fetched once per hind pair.
  const std::vector<uint32_t>& RluList(BipedProblem::Pair hind, int slice) {
    for (const auto& [s, list] : lists_) {
      if (s == slice) return list;
    }
    lists_.emplace_back(slice, q_.ForeRluList(hind, slice));
    return lists_.back().second;
  }

  const QuadProblem& q_;
  const BipedProblem& hind_;
  const BipedProblem& fore_;
  const LimbSpace& fore_space_;
  const ConstrainedSpace& fore_cs_;
  const double floor_;
  const int bh_, bf_;
  Best best_;
  int64_t fore_scored_ = 0;
  std::vector<uint64_t> pop_;
  std::vector<int> seen_;
  std::vector<std::pair<int, std::vector<uint32_t>>> lists_;
  std::vector<float> slice_min_body_;  // (fore slices)
};

}  // namespace

absl::StatusOr<QuadOptimum> SolveQuadExact(const QuadProblem& problem, const LimbSpace& hind_space,
                                           const ConstrainedSpace& hind_cs, const LimbSpace& fore_space,
                                           const ConstrainedSpace& fore_cs, const QuadProblemParams& params,
                                           const QuadExactParams& exact, const StageControl& control) {
  if (exact.batch < 1) return absl::InvalidArgumentError("exact quad: batch must be >= 1");
  absl::StatusOr<BipedProblem> hind = BipedProblem::Build(hind_space, hind_cs, params.weights,
                                                          params.hind_target_height_cm);
  if (!hind.ok()) return hind.status();
  absl::StatusOr<BipedProblem> fore = BipedProblem::Build(fore_space, fore_cs, params.weights,
                                                          params.fore_target_height_cm);
  if (!fore.ok()) return fore.status();
  if (hind->bits() + 2 * problem.bits_fore_index() != problem.bits()) {
    return absl::InvalidArgumentError(absl::StrCat("exact quad: the problem's ", problem.bits(),
                                                   "-bit candidates do not match the hind space's ", hind->bits(),
                                                   " bits and two fore indices of ", problem.bits_fore_index()));
  }
  QuadOptimum out;
  absl::StatusOr<BipedOptimum> fore_opt = SolveBipedExact(*fore, control);
  if (!fore_opt.ok()) return fore_opt.status();
  HindStream stream(*hind);
  out.hind_pairs = stream.pairs();
  if (!fore_opt->found || stream.pairs() == 0) {  // no fore or hind pair: no candidate scores above 0
    out.complete = true;
    return out;
  }
  out.fore_floor = fore_opt->error;
  QuadSearch search(problem, *hind, *fore, fore_space, fore_cs, out.fore_floor);
  std::vector<HindStream::Item> batch;
  double next_bound = 0;  // the hind PairError of the first pair not visited (inf: none left)
  bool limited = false;
  // Batches grow from 16 hind pairs: the answer is often among the first few.
  int batch_size = std::min(16, exact.batch);
  while (true) {
    if (control.IsCancelled()) return absl::CancelledError("find quad path: cancelled");
    batch.clear();
    HindStream::Item it;
    while (static_cast<int>(batch.size()) < batch_size && search.MayImprove(stream.Floor()) && stream.Next(&it)) {
      batch.push_back(it);
    }
    if (batch.empty()) {
      next_bound = stream.Floor();
      break;
    }
    search.PrepareLists(batch);
    batch_size = std::min(exact.batch, 2 * batch_size);
    if (control.IsCancelled()) return absl::CancelledError("find quad path: cancelled");
    size_t done = 0;
    for (; done < batch.size(); ++done) {
      if (!search.MayImprove(batch[done].error)) break;  // nor can the later ones (ascending)
      if (exact.max_hind_pairs > 0 && out.hind_pairs_visited >= exact.max_hind_pairs) {
        limited = true;
        break;
      }
      search.Visit(batch[done]);
      ++out.hind_pairs_visited;
    }
    if (limited || done < batch.size()) {
      next_bound = done < batch.size() ? batch[done].error : stream.Floor();
      break;
    }
  }
  const Best& best = search.best();
  out.fore_pairs_scored = search.fore_scored();
  out.lists = problem.MemoisedLists();
  out.complete = !limited || !search.MayImprove(next_bound);
  if (best.fitness > 0) {
    out.found = true;
    out.candidate = best.candidate;
    out.best = best.pairs;
    out.fitness = best.fitness;
    out.hind_error = best.hind;
    out.fore_error = best.fore;
    if (problem.Fitness(best.candidate) != best.fitness) {
      return absl::InternalError("exact quad: the best candidate's fitness differs from the problem's");
    }
  }
  out.bound_fitness = out.fitness;
  if (!out.complete) out.bound_fitness = std::max(out.fitness, 1.0 / (1.0 + search.Bound(next_bound)));
  return out;
}

QuadProblemParams QuadProblemParamsFor(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                       const ConstrainedSpace& fore_cs, const QuadSpec& spec, int threads,
                                       const StageControl& control) {
  QuadProblemParams p;
  p.weights = spec.find_path.weights;
  p.hind_target_height_cm = spec.find_path.target_height_cm.value_or(hind.hip_height_cm);
  p.fore_target_height_cm = spec.fore_target_height_cm.value_or(fore.hip_height_cm);
  p.ipsilateral_phase = spec.ipsilateral_phase;
  p.pose_grid = spec.pose_grid;
  p.match = ResolveTrunkMatch(spec, hind_cs, fore_cs);
  p.threads = threads;
  p.cancelled = control.cancelled;
  return p;
}

namespace {

// SolveQuadExact on a fresh problem of the spec, starting from (and storing
// back) the cached lists; the problem's list counts for the result.
struct SpecSolve {
  QuadOptimum opt;
  int bits = 0;
  size_t memoised_lists = 0, reused_lists = 0;
  double seconds = 0;
  ErrorTerms hind_terms, fore_terms;  // of the best candidate (when found)
};
absl::StatusOr<SpecSolve> SolveForSpec(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                       const ConstrainedSpace& fore_cs, const TrunkSpace& trunk, const QuadSpec& spec,
                                       int threads, const StageControl& control, QuadListCache* list_cache,
                                       const std::string& list_key, int64_t max_hind_pairs) {
  const auto t0 = std::chrono::steady_clock::now();
  const QuadProblemParams p = QuadProblemParamsFor(hind, hind_cs, fore, fore_cs, spec, threads, control);
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(hind, hind_cs, fore, fore_cs, trunk, p);
  if (!problem.ok()) return problem.status();
  if (list_cache) {
    // A snapshot of another shape (a key collision) is simply not used.
    if (auto lists = list_cache->Get(list_key)) (void)problem->ImportLists(*lists);
  }
  QuadExactParams ep;
  ep.max_hind_pairs = max_hind_pairs;
  absl::StatusOr<QuadOptimum> opt = SolveQuadExact(*problem, hind, hind_cs, fore, fore_cs, p, ep, control);
  if (!opt.ok()) return opt.status();
  SpecSolve out;
  out.opt = *std::move(opt);
  out.bits = problem->bits();
  if (out.opt.found) {
    out.hind_terms = problem->HindTerms(out.opt.best.hind);
    out.fore_terms = problem->ForeTerms(out.opt.best.fore);
  }
  out.reused_lists = problem->ImportedLists();
  out.memoised_lists = problem->MemoisedLists() - out.reused_lists;
  if (list_cache && out.memoised_lists > 0) list_cache->Put(list_key, problem->ExportLists());
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

OptimumReport ReportOf(const SpecSolve& s) {
  OptimumReport r;
  r.computed = s.opt.bound_fitness > 0;
  r.bound = !s.opt.complete;
  r.fitness = s.opt.bound_fitness;
  r.seconds = s.seconds;
  r.pairs = s.opt.hind_pairs;
  r.pairs_scored = s.opt.hind_pairs_visited;
  return r;
}

}  // namespace

absl::StatusOr<OptimumReport> QuadOptimumReport(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                                const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                                const TrunkSpace& trunk, const QuadSpec& spec, int threads,
                                                const StageControl& control, QuadListCache* list_cache,
                                                const std::string& list_key, int64_t max_hind_pairs) {
  absl::StatusOr<SpecSolve> s =
      SolveForSpec(hind, hind_cs, fore, fore_cs, trunk, spec, threads, control, list_cache, list_key, max_hind_pairs);
  if (!s.ok()) return s.status();
  return ReportOf(*s);
}

absl::StatusOr<QuadPathResult> RunExactQuadPathStage(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                                     const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                                     const TrunkSpace& trunk, const QuadSpec& spec, int threads,
                                                     const StageControl& control, QuadListCache* list_cache,
                                                     const std::string& list_key, OptimumReport* optimum) {
  absl::StatusOr<SpecSolve> s =
      SolveForSpec(hind, hind_cs, fore, fore_cs, trunk, spec, threads, control, list_cache, list_key, 0);
  if (!s.ok()) return s.status();
  if (!s->opt.found) {
    return absl::FailedPreconditionError(
        "find quad path: no candidate satisfies the trunk constraint at the ipsilateral phase; raise "
        "quad.trunk_tolerance_deg or change quad.ipsilateral_phase");
  }
  QuadPathResult out;
  out.ga.best = s->opt.candidate;
  out.ga.best_fitness = s->opt.fitness;
  out.ga.evaluations = out.ga.fitness_computed = s->opt.fore_pairs_scored;
  out.ga.stop = SearchStop::kExact;
  out.best = s->opt.best;
  out.bits = s->bits;
  out.memoised_lists = s->memoised_lists;
  out.reused_lists = s->reused_lists;
  out.hind_terms = s->hind_terms;
  out.fore_terms = s->fore_terms;
  if (optimum) *optimum = ReportOf(*s);
  return out;
}

}  // namespace gaga
