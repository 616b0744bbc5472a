#include "core/exact_quad.h"

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "core/exact.h"
#include "core/pipeline.h"
#include "core/quad.h"
#include "core/trunk.h"
#include "tests/core/quad_fixture.h"

namespace gaga {
namespace {

using testing_quad::Organize;
using testing_quad::OrganizedQuadruped;

uint64_t Mask(int bits) { return bits >= 64 ? ~uint64_t{0} : (uint64_t{1} << bits) - 1; }

// The synthetic quadruped, organized and trunk-constrained (a small space):
// at the angular resolution, with the trunk rule's tolerance and its box
// scaled (a tighter rule keeps the fore lists apart from the bipedal optima,
// so the search must visit more hind pairs).
struct Fixture {
  OrganizedQuadruped q;
  TrunkSpace trunk;
  TrunkMatch match;
  ConstrainedSpace hind_cs, fore_cs;  // trunk-constrained
};
const Fixture& FixtureAt(double resolution_deg, double trunk_tolerance_deg = 4, double box_scale = 1) {
  static std::map<std::tuple<double, double, double>, std::unique_ptr<Fixture>> memo;  // owned, freed at exit
  std::unique_ptr<Fixture>& f = memo[{resolution_deg, trunk_tolerance_deg, box_scale}];
  if (f) return *f;
  f = std::make_unique<Fixture>();
  f->q = Organize(resolution_deg);
  EXPECT_TRUE(f->q.ok);
  f->q.spec.trunk_tolerance_deg = trunk_tolerance_deg;
  EXPECT_TRUE(RunExploreTrunkStage(f->q.model, f->q.hind, f->q.fore, f->q.spec.trunk_sampling, &f->trunk).ok());
  f->match = ResolveTrunkMatch(f->q.spec, f->q.hind_cs, f->q.fore_cs);
  f->match.box_cm *= box_scale;
  f->q.spec.trunk_box_cm = f->match.box_cm;
  EXPECT_TRUE(ApplyTrunkConstraint(f->q.hind, f->q.hind_cs, f->q.fore, f->q.fore_cs, f->trunk, f->match, 2, {},
                                   &f->hind_cs, &f->fore_cs, nullptr)
                  .ok());
  return *f;
}

QuadProblemParams ParamsFor(const Fixture& f, double phase, double pose_grid, int threads,
                            const FitnessWeights& weights = {}) {
  QuadProblemParams p;
  p.weights = weights;
  p.hind_target_height_cm = f.q.hind.hip_height_cm;
  p.fore_target_height_cm = f.q.fore.hip_height_cm;
  p.ipsilateral_phase = phase;
  p.pose_grid = pose_grid;
  p.match = f.match;
  p.threads = threads;
  return p;
}

// The largest Fitness over every distinct candidate, through the problem's
// public API only: every hind candidate (every bit string of the hind bits),
// every index into its fore RD list and every index into the RLU list that
// RD selects (larger indices wrap onto these). Independent of core/exact*.
struct Brute {
  double fitness = 0;
  int64_t candidates = 0;
};
Brute BruteForce(const QuadProblem& p, int hind_bits, const LimbSpace& fore, const ConstrainedSpace& fore_cs) {
  Brute b;
  const int bf = p.bits_fore_index();
  for (uint64_t h = 0; h <= Mask(hind_bits); ++h) {
    const QuadProblem::Candidate c = p.Decode(h);
    if (c.hind.rlu == kNoSample) continue;
    const std::vector<uint32_t> rd = p.ForeRdList(c.hind);
    for (uint64_t i = 0; i < rd.size(); ++i) {
      const int slice = fore_cs.SliceOf(fore, fore_cs.samples[rd[i]]) + fore_cs.dual_support_slices;
      const size_t n_rlu = p.ForeRluList(c.hind, slice).size();
      for (uint64_t j = 0; j < n_rlu; ++j) {
        const uint64_t cand = h | (i << hind_bits) | (j << (hind_bits + bf));
        b.fitness = std::max(b.fitness, p.Fitness(cand));
        ++b.candidates;
      }
    }
  }
  return b;
}

int HindBits(const Fixture& f, const QuadProblemParams& pp) {
  absl::StatusOr<BipedProblem> h = BipedProblem::Build(f.q.hind, f.hind_cs, pp.weights, pp.hind_target_height_cm);
  EXPECT_TRUE(h.ok());
  return h.ok() ? h->bits() : 0;
}

TEST(SolveQuadExact, EqualsTheBruteForceOverEveryCandidate) {
  struct Case {
    double tolerance_deg, box_scale, phase, grid;
    FitnessWeights weights;
  };
  // At p 0.5 the fore lists depend on one hind key pose each; at 0.2 and 0.85
  // on both (the pose grid then shares them between hind pairs). The weights:
  // the defaults, the FDOF term only (the body bounds are all 0) and
  // FDOF-dominated.
  const FitnessWeights fdof_only{0, 0, 0, 0, 0, 1}, fdof_heavy{1, 1, 1, 0.1, 0.1, 20};
  const Case cases[] = {{4, 1, 0.5, 0, {}},           {1, 0.3, 0.5, 0, {}},          {1, 0.3, 0.2, 0, {}},
                        {1, 0.3, 0.2, 0.5, fdof_only}, {1, 0.3, 0.85, 1, fdof_heavy}, {2, 1, 0.3, 0, fdof_only}};
  int solved = 0, searched = 0;
  for (const Case& k : cases) {
    SCOPED_TRACE(::testing::Message() << "trunk tolerance " << k.tolerance_deg << " deg, box x" << k.box_scale
                                      << ", phase " << k.phase << ", pose grid " << k.grid << ", fdof weight "
                                      << k.weights.fdof);
    const Fixture& f = FixtureAt(10, k.tolerance_deg, k.box_scale);
    const QuadProblemParams pp = ParamsFor(f, k.phase, k.grid, 1, k.weights);
    absl::StatusOr<QuadProblem> problem = QuadProblem::Build(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, pp);
    ASSERT_TRUE(problem.ok()) << problem.status();
    const int bh = HindBits(f, pp);
    ASSERT_GT(bh, 0);
    const Brute brute = BruteForce(*problem, bh, f.q.fore, f.fore_cs);
    ASSERT_GT(brute.fitness, 0.0);
    absl::StatusOr<QuadProblem> fresh = QuadProblem::Build(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, pp);
    ASSERT_TRUE(fresh.ok());
    QuadExactParams ep;
    ep.batch = 7;  // several batches
    absl::StatusOr<QuadOptimum> opt = SolveQuadExact(*fresh, f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, pp, ep);
    ASSERT_TRUE(opt.ok()) << opt.status();
    ++solved;
    searched += opt->hind_pairs_visited > 5;  // the answer was not among the first hind pairs
    EXPECT_TRUE(opt->found);
    EXPECT_TRUE(opt->complete);
    EXPECT_EQ(opt->fitness, brute.fitness);  // bit for bit
    EXPECT_EQ(opt->bound_fitness, opt->fitness);
    EXPECT_EQ(problem->Fitness(opt->candidate), opt->fitness);
    const QuadProblem::Candidate c = problem->Decode(opt->candidate);
    EXPECT_EQ(c.hind.rd, opt->best.hind.rd);
    EXPECT_EQ(c.hind.rlu, opt->best.hind.rlu);
    EXPECT_EQ(c.fore.rd, opt->best.fore.rd);
    EXPECT_EQ(c.fore.rlu, opt->best.fore.rlu);
    EXPECT_EQ(opt->hind_error, problem->HindTerms(c.hind).Total());
    EXPECT_EQ(opt->fore_error, problem->ForeTerms(c.fore).Total());
    EXPECT_GE(opt->fore_error, opt->fore_floor * (1 - 1e-5));
    EXPECT_GT(opt->hind_pairs_visited, 0);
    EXPECT_LT(opt->hind_pairs_visited, opt->hind_pairs);
    // Never above the bound of the two bipedal optima.
    QuadSpec spec = f.q.spec;
    spec.find_path.weights = k.weights;
    absl::StatusOr<OptimumReport> bound = QuadFitnessBound(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, spec);
    ASSERT_TRUE(bound.ok());
    EXPECT_LE(opt->fitness, bound->fitness);
  }
  EXPECT_EQ(solved, 6);
  EXPECT_GE(searched, 3);
}

TEST(SolveQuadExact, StopsBeforeVisitingEveryHindPair) {
  // The hind error plus the fore floor must spare most hind pairs (else it is
  // a brute force in disguise).
  const Fixture& f = FixtureAt(8);
  const QuadProblemParams pp = ParamsFor(f, 0.5, 0.5, 2);
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, pp);
  ASSERT_TRUE(problem.ok());
  absl::StatusOr<QuadOptimum> opt = SolveQuadExact(*problem, f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, pp);
  ASSERT_TRUE(opt.ok()) << opt.status();
  EXPECT_TRUE(opt->complete);
  EXPECT_GT(opt->hind_pairs, 1000);
  EXPECT_LT(opt->hind_pairs_visited * 4, opt->hind_pairs) << opt->hind_pairs_visited << " of " << opt->hind_pairs;
}

TEST(SolveQuadExact, DoesNotDependOnThreadsOrBatchAndTheGaNeverBeatsIt) {
  const Fixture& f = FixtureAt(10, 1, 0.3);
  std::vector<QuadOptimum> runs;
  for (const auto& [threads, batch] : {std::pair{1, 1}, std::pair{2, 512}, std::pair{2, 3}}) {
    const QuadProblemParams pp = ParamsFor(f, 0.3, 0.5, threads, {1, 1, 1, 0.1, 0.1, 20});
    absl::StatusOr<QuadProblem> problem = QuadProblem::Build(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, pp);
    ASSERT_TRUE(problem.ok());
    QuadExactParams ep;
    ep.batch = batch;
    absl::StatusOr<QuadOptimum> opt = SolveQuadExact(*problem, f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, pp, ep);
    ASSERT_TRUE(opt.ok()) << opt.status();
    runs.push_back(*opt);
    for (uint64_t seed : {1, 2}) {
      GaParams g;
      g.population = 200;
      g.iterations = 60;
      g.seed = seed;
      absl::StatusOr<QuadPathResult> r = FindQuadPath(*problem, g, {});
      ASSERT_TRUE(r.ok());
      EXPECT_LE(r->ga.best_fitness, opt->fitness);
    }
  }
  EXPECT_GT(runs[0].hind_pairs_visited, 5);
  for (const QuadOptimum& r : runs) {
    EXPECT_EQ(r.fitness, runs[0].fitness);
    EXPECT_EQ(r.candidate, runs[0].candidate);
    EXPECT_EQ(r.hind_pairs_visited, runs[0].hind_pairs_visited);
  }
}

TEST(SolveQuadExact, AHindPairLimitGivesAProvenBound) {
  const Fixture& f = FixtureAt(10, 1, 1);
  const QuadProblemParams pp = ParamsFor(f, 0.3, 0.0, 1, {0, 0, 0, 0, 0, 1});
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, pp);
  ASSERT_TRUE(problem.ok());
  absl::StatusOr<QuadOptimum> full = SolveQuadExact(*problem, f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, pp);
  ASSERT_TRUE(full.ok());
  ASSERT_GT(full->hind_pairs_visited, 10);
  QuadSpec spec = f.q.spec;
  spec.find_path.weights = pp.weights;
  absl::StatusOr<OptimumReport> bipedal = QuadFitnessBound(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, spec);
  ASSERT_TRUE(bipedal.ok());
  for (int64_t limit : {int64_t{1}, full->hind_pairs_visited / 2, full->hind_pairs_visited - 1}) {
    SCOPED_TRACE(::testing::Message() << "limit " << limit);
    QuadExactParams ep;
    ep.max_hind_pairs = limit;
    ep.batch = 5;
    absl::StatusOr<QuadOptimum> cut = SolveQuadExact(*problem, f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, pp, ep);
    ASSERT_TRUE(cut.ok());
    EXPECT_FALSE(cut->complete);
    EXPECT_EQ(cut->hind_pairs_visited, limit);
    EXPECT_LE(cut->fitness, full->fitness);         // the best found so far
    EXPECT_GE(cut->bound_fitness, full->fitness);   // a true upper bound
    EXPECT_LE(cut->bound_fitness, bipedal->fitness);  // and no worse than the bipedal one
  }
}

TEST(SolveQuadExact, RefusesAProblemOfOtherSpacesAndHonoursCancel) {
  const Fixture& f = FixtureAt(10);
  const QuadProblemParams pp = ParamsFor(f, 0.5, 0.0, 1);
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, pp);
  ASSERT_TRUE(problem.ok());
  // Spaces the problem was not built from, with another hind candidate size:
  // the fore pair's as the hind one, or the spaces before the trunk constraint.
  const struct {
    const LimbSpace* space;
    const ConstrainedSpace* cs;
  } others[] = {{&f.q.fore, &f.fore_cs}, {&f.q.hind, &f.q.hind_cs}};
  int refused = 0;
  for (const auto& o : others) {
    absl::StatusOr<BipedProblem> h = BipedProblem::Build(*o.space, *o.cs, pp.weights, pp.hind_target_height_cm);
    ASSERT_TRUE(h.ok());
    if (h->bits() == HindBits(f, pp)) continue;
    absl::StatusOr<QuadOptimum> other = SolveQuadExact(*problem, *o.space, *o.cs, f.q.fore, f.fore_cs, pp);
    ASSERT_FALSE(other.ok());
    EXPECT_EQ(other.status().code(), absl::StatusCode::kInvalidArgument);
    ++refused;
  }
  EXPECT_GE(refused, 1);
  QuadExactParams bad;
  bad.batch = 0;
  EXPECT_EQ(SolveQuadExact(*problem, f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, pp, bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::atomic<bool> cancelled{true};
  StageControl control;
  control.cancelled = &cancelled;
  absl::StatusOr<QuadOptimum> r = SolveQuadExact(*problem, f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, pp, {}, control);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled);
}

// ---- As stages: ga.optimizer "exact" and the optimum a GA run reports

TEST(RunExactQuadPathStage, IsTheOptimumAndTheGaReportsItsGapToIt) {
  const Fixture& f = FixtureAt(10, 1, 0.3);
  QuadSpec spec = f.q.spec;
  spec.ipsilateral_phase = 0.3;
  spec.pose_grid = 0;
  spec.find_path.weights = {1, 1, 1, 0.1, 0.1, 20};
  const QuadProblemParams pp = QuadProblemParamsFor(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, spec, 1, {});
  EXPECT_EQ(pp.match.box_cm, f.match.box_cm);
  EXPECT_EQ(pp.match.tolerance_rad, f.match.tolerance_rad);
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, pp);
  ASSERT_TRUE(problem.ok());
  const Brute brute = BruteForce(*problem, HindBits(f, pp), f.q.fore, f.fore_cs);

  QuadListCache lists;
  OptimumReport report;
  absl::StatusOr<QuadPathResult> exact = RunExactQuadPathStage(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, spec,
                                                               2, {}, &lists, "key", &report);
  ASSERT_TRUE(exact.ok()) << exact.status();
  EXPECT_EQ(exact->ga.best_fitness, brute.fitness);
  EXPECT_EQ(exact->ga.stop, SearchStop::kExact);
  EXPECT_EQ(problem->Fitness(exact->ga.best), brute.fitness);
  EXPECT_EQ(exact->bits, problem->bits());
  EXPECT_GT(exact->memoised_lists, 0u);
  EXPECT_NEAR(1.0 / (1.0 + exact->hind_terms.Total() + exact->fore_terms.Total()), brute.fitness, 0.0);
  EXPECT_TRUE(report.computed);
  EXPECT_FALSE(report.bound);
  EXPECT_EQ(report.fitness, brute.fitness);
  EXPECT_GT(report.seconds, 0.0);

  // A GA run's report: the exact optimum, from the cached lists (the same
  // fitness), or at a hind-pair limit of 1 a proven bound above it.
  absl::StatusOr<OptimumReport> again =
      QuadOptimumReport(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, spec, 1, {}, &lists, "key");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_FALSE(again->bound);
  EXPECT_EQ(again->fitness, brute.fitness);
  EXPECT_GT(again->pairs_scored, 1);
  absl::StatusOr<OptimumReport> limited =
      QuadOptimumReport(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, f.trunk, spec, 1, {}, nullptr, "", 1);
  ASSERT_TRUE(limited.ok());
  EXPECT_TRUE(limited->computed);
  EXPECT_TRUE(limited->bound);
  EXPECT_GT(limited->fitness, brute.fitness);
  EXPECT_EQ(limited->pairs_scored, 1);
  absl::StatusOr<OptimumReport> bipedal = QuadFitnessBound(f.q.hind, f.hind_cs, f.q.fore, f.fore_cs, spec);
  ASSERT_TRUE(bipedal.ok());
  EXPECT_LE(limited->fitness, bipedal->fitness);
}

}  // namespace
}  // namespace gaga
