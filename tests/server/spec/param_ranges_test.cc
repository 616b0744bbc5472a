// Each GA and quad parameter's range is stated once in core (core/ga_ranges.h,
// core/quad_ranges.h): core's own validation and the job spec's validation
// agree at every boundary. A value just inside passes both; just outside, both
// refuse it naming the spec field ("ga.population", "quad.pose_grid", ...).
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/ga.h"
#include "core/ga_ranges.h"
#include "core/quad.h"
#include "core/quad_ranges.h"
#include "server/spec/job_spec.h"
#include "tests/core/quad_fixture.h"

namespace gaga {
namespace {

// A value at a boundary of `r`, and whether it lies inside.
struct Probe {
  double value;
  bool inside;
};

// Just inside and just outside the low or the high end (an integer range
// steps by 1).
std::vector<Probe> Probes(const ParamRange& r, bool high) {
  const bool low = !high;
  auto step = [&](double at) { return r.integer ? 1.0 : std::max(std::abs(at), 1.0) * 1e-9; };
  std::vector<Probe> out;
  if (low) {
    out.push_back({r.lo_closed ? r.lo : r.lo + step(r.lo), true});
    out.push_back({r.lo_closed ? r.lo - step(r.lo) : r.lo, false});
  }
  if (high) {
    out.push_back({r.hi_closed ? r.hi : r.hi - step(r.hi), true});
    out.push_back({r.hi_closed ? r.hi + step(r.hi) : r.hi, false});
  }
  return out;
}

bool Names(const std::vector<v1::FieldViolation>& violations, const std::string& field) {
  for (const v1::FieldViolation& v : violations)
    if (v.field() == field) return true;
  return false;
}

// The job spec's verdict on `value` for one field: true when no violation names it.
bool ServerAccepts(const std::function<bool(v1::JobSpec*, double)>& set, bool quad, double value,
                   const std::string& field, bool* representable) {
  v1::JobSpec spec;
  spec.set_model("dog");
  if (quad) spec.mutable_quad();
  spec.mutable_explore()->set_angular_resolution_deg(20);
  *representable = set(&spec, value);
  // No memory limit in the way: only the ranges speak.
  absl::StatusOr<ResolvedJob> job = ResolveJobSpec(spec, false, nullptr, {~uint64_t{0}});
  return job.ok() || !Names(ViolationsFromStatus(job.status()), field);
}

// Core's verdict: true unless its error names the field.
bool CoreAccepts(const absl::Status& s, const std::string& field) {
  return s.ok() || std::string(s.message()).rfind(field + ":", 0) != 0;
}

struct Case {
  const ParamRange* range;
  const char* prefix;
  std::function<bool(v1::JobSpec*, double)> set_spec;  // false: the spec's type cannot hold the value
  std::function<absl::Status(double)> core;            // core's own check of the parameter
  bool core_checks_high = true;
};

// The quadruped core validates against: organized once for the suite.
const testing_quad::OrganizedQuadruped& Quad() {
  static const testing_quad::OrganizedQuadruped* q = new testing_quad::OrganizedQuadruped(testing_quad::Organize(15));
  return *q;
}
const TrunkSpace& QuadTrunk() {
  static const TrunkSpace* t = [] {
    auto* out = new TrunkSpace;
    const auto& q = Quad();
    EXPECT_TRUE(RunExploreTrunkStage(q.model, q.hind, q.fore, q.spec.trunk_sampling, out).ok());
    return out;
  }();
  return *t;
}

absl::Status BuildQuad(const std::function<void(QuadProblemParams*)>& set) {
  const auto& q = Quad();
  if (!q.ok) return absl::InternalError("fixture: the quadruped did not organize");
  QuadProblemParams p;
  p.match = ResolveTrunkMatch(q.spec, q.hind_cs, q.fore_cs);
  set(&p);
  return QuadProblem::Build(q.hind, q.hind_cs, q.fore, q.fore_cs, QuadTrunk(), p).status();
}

absl::Status Ga(const std::function<void(GaParams*)>& set) {
  GaParams p;
  set(&p);
  return ValidateGaParams(p, 10);
}

std::vector<Case> Cases() {
  auto ga = [](v1::JobSpec* s) { return s->mutable_ga(); };
  auto quad = [](v1::JobSpec* s) { return s->mutable_quad(); };
  return {
      {&kGaPopulation, kGaPrefix,
       [=](v1::JobSpec* s, double v) {
         ga(s)->set_population(static_cast<int32_t>(v));
         return true;
       },
       [](double v) { return Ga([v](GaParams* p) { p->population = static_cast<int>(v); }); }},
      {&kGaIterations, kGaPrefix,
       [=](v1::JobSpec* s, double v) {
         ga(s)->set_iterations(static_cast<int32_t>(v));
         return true;
       },
       [](double v) { return Ga([v](GaParams* p) { p->iterations = static_cast<int>(v); }); }},
      {&kGaCrossover, kGaPrefix, [=](v1::JobSpec* s, double v) { ga(s)->set_crossover(v); return true; },
       [](double v) { return Ga([v](GaParams* p) { p->crossover = v; }); }},
      {&kGaMutation, kGaPrefix, [=](v1::JobSpec* s, double v) { ga(s)->set_mutation(v); return true; },
       [](double v) { return Ga([v](GaParams* p) { p->mutation = v; }); }},
      {&kGaTournamentProbability, kGaPrefix,
       [=](v1::JobSpec* s, double v) { ga(s)->set_tournament_probability(v); return true; },
       [](double v) { return Ga([v](GaParams* p) { p->tournament = v; }); }},
      {&kGaStopAfterStaleIterations, kGaPrefix,
       [=](v1::JobSpec* s, double v) {
         if (v < 0) return false;  // uint32 in the spec
         ga(s)->set_stop_after_stale_iterations(static_cast<uint32_t>(v));
         return true;
       },
       [](double v) { return Ga([v](GaParams* p) { p->stop_after_stale_iterations = static_cast<int>(v); }); }},
      {&kQuadIpsilateralPhase, kQuadPrefix,
       [=](v1::JobSpec* s, double v) { quad(s)->set_ipsilateral_phase(v); return true; },
       [](double v) { return BuildQuad([v](QuadProblemParams* p) { p->ipsilateral_phase = v; }); }},
      // Core sees the resolved tolerance (the default may exceed the spec's
      // upper end, core/quad_ranges.h): its lower end only.
      {&kQuadTrunkToleranceDeg, kQuadPrefix,
       [=](v1::JobSpec* s, double v) { quad(s)->set_trunk_tolerance_deg(v); return true; },
       [](double v) { return BuildQuad([v](QuadProblemParams* p) { p->match.tolerance_rad = v * kDegToRad; }); },
       false},
      {&kQuadPoseGrid, kQuadPrefix, [=](v1::JobSpec* s, double v) { quad(s)->set_pose_grid(v); return true; },
       [](double v) { return BuildQuad([v](QuadProblemParams* p) { p->pose_grid = v; }); }},
  };
}

TEST(ParamRanges, CoreAndTheJobSpecAgreeAtEveryBoundary) {
  for (const Case& c : Cases()) {
    const std::string field = std::string(c.prefix) + c.range->name;
    const bool quad = std::string(c.prefix) == kQuadPrefix;
    for (bool high : {false, true}) {
      for (const Probe& probe : Probes(*c.range, high)) {
        SCOPED_TRACE(::testing::Message() << field << " = " << probe.value
                                          << (probe.inside ? " (inside)" : " (outside)"));
        bool representable = true;
        const bool server = ServerAccepts(c.set_spec, quad, probe.value, field, &representable);
        if (representable) EXPECT_EQ(server, probe.inside);
        if (!high || c.core_checks_high) {
          EXPECT_EQ(CoreAccepts(c.core(probe.value), field), probe.inside) << c.core(probe.value);
        }
      }
    }
  }
}

// The job spec checks the spec-only ranges (no core check) against core's statement too.
TEST(ParamRanges, SpecOnlyRangesComeFromCore) {
  struct SpecOnly {
    const ParamRange* range;
    std::function<void(v1::JobSpec*, double)> set;
  };
  const std::vector<SpecOnly> cases = {
      {&kGaTargetHeightCm, [](v1::JobSpec* s, double v) { s->mutable_ga()->set_target_height_cm(v); }},
      {&kQuadTrunkBoxCm, [](v1::JobSpec* s, double v) { s->mutable_quad()->set_trunk_box_cm(v); }},
      {&kQuadTrunkMediolateralSamples,
       [](v1::JobSpec* s, double v) { s->mutable_quad()->set_trunk_mediolateral_samples(static_cast<int32_t>(v)); }},
      {&kQuadTrunkDorsoventralSamples,
       [](v1::JobSpec* s, double v) { s->mutable_quad()->set_trunk_dorsoventral_samples(static_cast<int32_t>(v)); }},
      {&kQuadForeTargetHeightCm, [](v1::JobSpec* s, double v) { s->mutable_quad()->set_fore_target_height_cm(v); }},
  };
  for (const SpecOnly& c : cases) {
    const bool quad = c.range != &kGaTargetHeightCm;
    const std::string field = std::string(quad ? kQuadPrefix : kGaPrefix) + c.range->name;
    for (bool high : {false, true}) {
      for (const Probe& probe : Probes(*c.range, high)) {
        SCOPED_TRACE(::testing::Message() << field << " = " << probe.value);
        bool representable = true;
        EXPECT_EQ(ServerAccepts([=](v1::JobSpec* s, double v) { c.set(s, v); return true; }, quad, probe.value,
                                field, &representable),
                  probe.inside);
      }
    }
  }
}

// Both homes print the interval the same way: integers as integers.
TEST(ParamRanges, MessagesStateTheInterval) {
  EXPECT_EQ(Ga([](GaParams* p) { p->population = 1; }).message(), "ga.population: must be in [2, 1000000]");
  v1::JobSpec spec;
  spec.set_model("dog");
  spec.mutable_ga()->set_iterations(0);
  absl::StatusOr<ResolvedJob> job = ResolveJobSpec(spec, false);
  ASSERT_FALSE(job.ok());
  bool found = false;
  for (const v1::FieldViolation& v : ViolationsFromStatus(job.status())) {
    if (v.field() != "ga.iterations") continue;
    found = true;
    EXPECT_EQ(v.description(), "must be in [1, 10000000], got 0");
  }
  EXPECT_TRUE(found) << job.status();
}

}  // namespace
}  // namespace gaga
