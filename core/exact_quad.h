// The exact optimum of Find Quad Path (§11, docs/method.md "The exact
// optimum"), by branch and bound over the hind pairs.
//
// A quadrupedal candidate's error is that of its hind pair plus that of its
// fore pair; its fore pair is a bipedal candidate of the fore problem (the
// fore lists only select among them), so its fore error is at least the
// bipedal fore optimum's, the fore floor (core/exact.h). A hind pair's error
// plus the fore floor therefore bounds every candidate with that hind pair
// from below, and the candidates can be searched exactly:
//   - the hind pairs are visited in ascending hind error (a best-first
//     stream over the hind problem: RDs in order of body(RD) + the smallest
//     body error of their slice, each slice's RLUs in ascending body error,
//     each pair's error computed once it may be next);
//   - for each, its fore lists are fetched (QuadProblem::ForeRdList and
//     ForeRluList, memoised by the problem) and its best fore pair found; a
//     fore RD whose body error plus the smallest body error of its RLU slice
//     cannot beat the best so far is skipped before its RLU list is computed,
//     and so is a fore pair whose two body errors cannot;
//   - the search stops at the first hind pair whose error plus the fore floor
//     cannot beat the best so far: every later one cannot either.
// The lists of a batch of hind pairs (16 at first, doubling) are computed
// together through QuadProblem::Prepare, on the problem's threads (the result does not depend
// on them). A candidate's fitness is computed as QuadProblem::Fitness does
// (the hind and fore ErrorTerms totals), so `fitness` is the largest Fitness
// over every candidate, bit for bit; the bounds (the BipedProblem sums) are
// lowered by a relative 1e-5 to cover the float rounding between the two sums
// (each within about 1e-6). Ties go to the first candidate found.
//
// The cost is the hind pairs visited (their lists and fore pairs): it grows
// with the gap between the quadrupedal optimum and the two bipedal optima.
// A limit on the hind pairs stops the search early; the result is then not
// the optimum but still a proven upper bound (`bound_fitness`: the best found
// or the lowest bound of the hind pairs not visited, whichever is higher),
// never above QuadFitnessBound's (core/pipeline.h).
//
// Thread safety: the search mutates the problem's list memo (as Fitness
// does): call it from one thread, with no other use of the problem meanwhile.
#ifndef GAGA_CORE_EXACT_QUAD_H_
#define GAGA_CORE_EXACT_QUAD_H_

#include <cstdint>
#include <limits>

#include "absl/status/statusor.h"
#include "core/explore.h"
#include "core/organize.h"
#include "core/pipeline.h"
#include "core/quad.h"

namespace gaga {

struct QuadExactParams {
  // Stop after this many hind pairs (0: no limit, the search is exact).
  int64_t max_hind_pairs = 0;
  // The most hind pairs whose fore lists are computed together (Prepare), at
  // least 1; batches start at 16 (or this) and double up to it.
  int batch = 512;
};

struct QuadOptimum {
  bool found = false;     // some candidate has a non-zero fitness
  bool complete = false;  // the search ran to its stop: `fitness` is the optimum
  uint64_t candidate = 0;  // the best candidate found (problem.Fitness(candidate) == fitness)
  QuadProblem::Candidate best;
  double fitness = 0;      // the largest Fitness found (the optimum when complete)
  double hind_error = std::numeric_limits<double>::infinity();  // its hind and fore §8 errors
  double fore_error = std::numeric_limits<double>::infinity();
  // A proven upper bound on every candidate's fitness: `fitness` when
  // complete, else the larger of it and the bound of the hind pairs not
  // visited (1 when nothing was visited, 0 when there is no candidate).
  double bound_fitness = 0;
  double fore_floor = std::numeric_limits<double>::infinity();  // the bipedal fore optimum's error
  int64_t hind_pairs = 0;          // hind pairs in the space
  int64_t hind_pairs_visited = 0;  // of which the search fetched the fore lists
  int64_t fore_pairs_scored = 0;   // fore pairs whose error it computed
  size_t lists = 0;                // distinct fore lists memoised by the problem at the end
};

// Branch and bound (above) over the candidates of `problem`, which must have
// been built by QuadProblem::Build from hind, hind_cs, fore, fore_cs and
// params (only params.weights and the target heights are read here; the
// spaces must outlive the call). INVALID_ARGUMENT when the problem's
// candidate layout does not match these spaces; CANCELLED when
// control.cancelled is raised (polled per batch).
absl::StatusOr<QuadOptimum> SolveQuadExact(const QuadProblem& problem, const LimbSpace& hind,
                                           const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                           const ConstrainedSpace& fore_cs, const QuadProblemParams& params,
                                           const QuadExactParams& exact = {}, const StageControl& control = {});

// ---- As pipeline stages (core/pipeline.h), on a spec's trunk-constrained
// spaces. With `list_cache`, the search starts from the fore lists stored under
// `list_key` (RunFindQuadPathStage's key: a GA run of the same job stores its
// lists there) and stores its own back; the result is the same without it.

// The hind pairs a GA run's reported optimum may visit (a few seconds of
// fore lists at most) before it reports the proven bound reached instead.
inline constexpr int64_t kQuadOptimumMaxHindPairs = 20000;

// Find Quad Path's problem parameters for a spec, as RunFindQuadPathStage
// sets them.
QuadProblemParams QuadProblemParamsFor(const LimbSpace& hind, const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                       const ConstrainedSpace& fore_cs, const QuadSpec& spec, int threads,
                                       const StageControl& control);

// The optimum a quadrupedal GA run is measured against: SolveQuadExact with
// at most max_hind_pairs (0: no limit); `fitness` is the exact optimum
// (bound false) when the search completes, else the proven upper bound it
// reached (bound true, at most QuadFitnessBound's). computed is false only
// when no candidate has a fitness above 0. pairs: hind pairs in the space;
// pairs_scored: hind pairs visited.
absl::StatusOr<OptimumReport> QuadOptimumReport(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                                const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                                const TrunkSpace& trunk, const QuadSpec& spec, int threads,
                                                const StageControl& control, QuadListCache* list_cache = nullptr,
                                                const std::string& list_key = "",
                                                int64_t max_hind_pairs = kQuadOptimumMaxHindPairs);

// Find Quad Path with the exact optimizer (ga.optimizer "exact"; no limit):
// ga holds the optimum (best, best_fitness; stop = kExact, evaluations = the
// fore pairs scored, no iterations or trace) and `optimum` (when not null)
// its report (the same fitness, bound false). FAILED_PRECONDITION, as
// FindQuadPath, when no candidate satisfies the trunk constraint.
absl::StatusOr<QuadPathResult> RunExactQuadPathStage(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                                     const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                                     const TrunkSpace& trunk, const QuadSpec& spec, int threads,
                                                     const StageControl& control, QuadListCache* list_cache = nullptr,
                                                     const std::string& list_key = "",
                                                     OptimumReport* optimum = nullptr);

}  // namespace gaga

#endif  // GAGA_CORE_EXACT_QUAD_H_
