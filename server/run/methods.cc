#include "server/run/methods.h"

#include <algorithm>
#include <cstdint>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/spec/job_spec.h"
#include "server/run/provenance.h"

namespace gaga {
namespace {

std::string N(double v) { return ShortestNumber(v); }

std::string Short(const std::string& hex) { return hex.substr(0, 12); }

std::string Software(const v1::Provenance& p) {
  const v1::BuildInfo& b = p.build();
  std::string s = absl::StrCat("Gaits were generated with GAGA (Genetic Algorithm Gait Analysis) version ",
                               b.project_version(), " (engine ", p.engine_version());
  if (!b.git_commit().empty()) absl::StrAppend(&s, ", git commit ", Short(b.git_commit()), b.git_dirty() ? " with local changes" : "");
  absl::StrAppend(&s, "; built with ", b.compiler(), b.fp_flags().empty() ? "" : " ", b.fp_flags(),
                  ") [gaga_software], an implementation of the method of Wills (2008) [wills2008gait].");
  return s;
}

std::string ModelSentence(const v1::Provenance& p, const v1::JobSpec& spec) {
  const v1::ModelProvenance& m = p.model();
  std::string s = absl::StrCat(" The ", m.display_name().empty() ? m.name() : m.display_name(), " model (", m.name(),
                               ", ", m.source(), ", content SHA-256 ", Short(m.sha256()), "...");
  if (!m.citation().empty()) absl::StrAppend(&s, "; joint data: ", m.citation());
  absl::StrAppend(&s, ")");
  if (m.operations_size() > 0) {
    absl::StrAppend(&s, ", modified before sampling (", absl::StrJoin(m.operations(), "; "), "),");
  }
  absl::StrAppend(&s, spec.has_quad() ? " walked as a quadruped on all four limbs."
                                      : absl::StrCat(" walked as a biped on its ", spec.limb(), " limbs."));
  return s;
}

std::string Sampling(const v1::JobSpec& spec) {
  const v1::ExploreParams& e = spec.explore();
  const bool dissertation = e.sampling_rule() == "dissertation";
  return absl::StrCat(
      " Each limb's range of motion was sampled exhaustively with the foot fixed on the ground, at an angular "
      "resolution of ",
      N(e.angular_resolution_deg()), " degrees (", N(e.translational_resolution_cm()),
      " cm for translation-only functional degrees of freedom, FDOFs), by the ",
      dissertation ? "dissertation's sampling rule (the full range over the resolution, evenly spaced)"
                   : "sampling rule that takes whole resolution steps on either side of the neutral value",
      ".");
}

std::string StepLength(const v1::OrganizeParams& o) {
  if (o.has_step_length_cm()) return absl::StrCat("step length ", N(o.step_length_cm()), " cm");
  if (o.has_step_length_hip_heights()) return absl::StrCat("step length ", N(o.step_length_hip_heights()), " hip heights");
  return "step length the hind stride times the fore duty factor";
}

std::string Organize(const v1::OrganizeParams& o) {
  std::string s = absl::StrCat(N(o.box_count()), " boxes along the direction of travel, the dual-support constraint "
                               "(duty factor ", N(o.duty_factor()), ", ", StepLength(o));
  if (o.has_step_width_cm()) absl::StrAppend(&s, ", step width ", N(o.step_width_cm()), " cm");
  absl::StrAppend(&s, ") and the bilateral-symmetry constraint (sibling tolerance ", N(o.tolerance_deg()), " degrees)");
  return s;
}

std::string Constraints(const v1::JobSpec& spec) {
  if (!spec.has_quad()) {
    return absl::StrCat(" The sample cloud was binned into ", Organize(spec.organize()),
                        spec.explore_only() ? "; the job stopped after exploring the space." : ".");
  }
  const v1::QuadParams& q = spec.quad();
  std::string s = absl::StrCat(" Each pair's sample cloud was binned and pruned: the hind pair with ",
                               Organize(q.hind()), "; the fore pair with ", Organize(q.fore()),
                               ". The trunk constraint joined the two pairs (tolerance ", N(q.trunk_tolerance_deg()),
                               " degrees, ");
  absl::StrAppend(&s, q.has_trunk_box_cm() ? absl::StrCat("match box ", N(q.trunk_box_cm()), " cm")
                                           : "match box the larger organize box",
                  ", ", N(q.trunk_mediolateral_samples()), " mediolateral by ", N(q.trunk_dorsoventral_samples()),
                  " dorsoventral trunk samples) at an ipsilateral phase of ", N(q.ipsilateral_phase()),
                  ", with fore candidate lists on a pose grid of ", N(q.pose_grid()), ".");
  return s;
}

std::string Ga(const v1::JobSpec& spec, const std::string& seeds) {
  const v1::GaParams& g = spec.ga();
  const v1::FitnessWeights& w = g.weights();
  std::string s = absl::StrCat(
      " A bit-string genetic algorithm (population ", N(g.population()), ", ", N(g.iterations()),
      " iterations, crossover probability ", N(g.crossover()), ", relative mutation ", N(g.mutation()),
      ", tournament probability ", N(g.tournament_probability()), g.best_selection() ? ", best selection" : "",
      ") chose the key poses RD and RLU, minimising the weighted error terms (weights: pitch ", N(w.pitch()), ", yaw ",
      N(w.yaw()), ", roll ", N(w.roll()), ", vertical ", N(w.vertical()), ", lateral ", N(w.lateral()), ", FDOF ",
      N(w.fdof()), ")");
  if (g.has_target_height_cm()) absl::StrAppend(&s, " with a target root height of ", N(g.target_height_cm()), " cm");
  absl::StrAppend(&s, "; ", seeds, ".");
  if (g.optimizer() == "exact") {
    absl::StrAppend(&s, spec.has_quad()
                            ? " Instead of running the genetic algorithm, the key poses were the exact optimum over "
                              "every candidate (hind pairs in ascending error, bounded below by the fore pair's "
                              "bipedal optimum; branch and bound)."
                            : " Instead of running the genetic algorithm, the key poses were the exact optimum over "
                              "every candidate pair, found by branch and bound.");
    return s;
  }
  if (g.stop_after_stale_iterations() > 0) {
    absl::StrAppend(&s, " The genetic algorithm stopped early once its best fitness had not improved for ",
                    N(g.stop_after_stale_iterations()), " iterations.");
  }
  if (!g.has_report_optimum() || g.report_optimum()) {
    absl::StrAppend(&s, spec.has_quad()
                            ? " The gait's fitness was compared with the exact optimum over every candidate (by "
                              "branch and bound over the hind pairs; where that search reached its limit of hind "
                              "pairs, with the proven upper bound it had reached), reported as the optimality gap."
                            : " The gait's fitness was compared with the exact optimum over every candidate pair "
                              "(by branch and bound), reported as the optimality gap.");
  }
  return s;
}

std::string Animate(const v1::JobSpec& spec) {
  const v1::AnimateParams& a = spec.animate();
  std::string s = absl::StrCat(" The walk cycle was reconstructed at ", N(a.frames_per_cycle()),
                               " frames per cycle with a mid-swing lift of ", N(a.step_height_hip_heights()),
                               " hip heights.");
  if (spec.has_refine()) {
    const v1::RefineParams& r = spec.refine();
    absl::StrAppend(&s, " The gait was refined FDOF by FDOF (",
                    r.fdofs_size() ? absl::StrJoin(r.fdofs(), ", ") : "every FDOF of the limb",
                    ") at ", N(r.resolution_deg()), " degrees (", N(r.translational_resolution_cm()),
                    " cm), keeping a step only if it did not lower the fitness.");
  }
  return s;
}

std::string Bibtex(const v1::Provenance& p) {
  const v1::BuildInfo& b = p.build();
  const std::string year = p.started_at().substr(0, 4);
  // The dissertation that defines the method (docs/method.md).
  return absl::StrCat(
      "@phdthesis{wills2008gait,\n"
      "  title  = {Gait Animation and Analysis for Biomechanically Articulated Skeletons},\n"
      "  author = {Wills, Eric David},\n"
      "  school = {University of Oregon, Department of Computer and Information Science},\n"
      "  year   = {2008},\n"
      "  month  = mar,\n"
      "  note   = {Genetic Algorithm Gait Analysis (GAGA): the method this software implements}\n"
      "}\n"
      "@software{gaga_software,\n"
      "  title   = {{GAGA}: Genetic Algorithm Gait Analysis},\n"
      "  version = {",
      b.project_version(), "},\n", year.empty() ? "" : absl::StrCat("  year    = {", year, "},\n"),
      "  note    = {engine ", p.engine_version(), b.git_commit().empty() ? "" : absl::StrCat(", git commit ", b.git_commit()),
      "}\n}\n");
}

absl::StatusOr<v1::JobSpec> SpecOf(const v1::Provenance& p) {
  if (p.resolved_spec_json().empty()) {
    return absl::FailedPreconditionError("methods: the result has no provenance (made by a version without it)");
  }
  return ParseJobSpecJson(p.resolved_spec_json());
}

std::string ValueText(const google::protobuf::Value& v) {
  switch (v.kind_case()) {
    case google::protobuf::Value::kNumberValue: return N(v.number_value());
    case google::protobuf::Value::kStringValue: return v.string_value();
    case google::protobuf::Value::kBoolValue: return v.bool_value() ? "true" : "false";
    default: return CanonicalJson(v);
  }
}

std::string Design(const v1::StudyResult& st, uint64_t first_seed, uint64_t last_seed) {
  std::vector<std::string> axes;
  for (const v1::SweepAxis& a : st.sweep()) {
    std::vector<std::string> values;
    for (int i = 0; i < a.values_size(); ++i) {
      values.push_back(i < a.labels_size() ? absl::StrCat(a.labels(i), " (", ValueText(a.values(i)), ")")
                                           : ValueText(a.values(i)));
    }
    axes.push_back(absl::StrCat(a.field(), " over {", absl::StrJoin(values, ", "), "}"));
  }
  std::string s = " The study ";
  absl::StrAppend(&s, axes.empty() ? "repeated the base settings" : absl::StrCat("varied ", absl::StrJoin(axes, " and ")),
                  " (", N(st.rows_size()), " sweep points, every combination), with ", N(st.repeats()),
                  " repeats of the genetic algorithm per point (", N(st.children()), " child jobs, ", N(st.succeeded()),
                  " succeeded); repeat r of every point ran with the seed of its point plus r (GA seeds ",
                  N(static_cast<double>(first_seed)), " to ", N(static_cast<double>(last_seed)),
                  "), and each point reports the mean and sample standard deviation over its repeats.");
  if (st.has_rom_uncertainty()) {  // the ROM-uncertainty members (core/rom_perturb.h)
    const double f = st.rom_uncertainty().fraction();
    absl::StrAppend(&s, " Each repeat was a Monte Carlo member of the ranges of motion: member m moved each FDOF's two "
                        "range endpoints independently along their chord from the neutral by d times the FDOF's range "
                        "width, d uniform in (-", N(f), ", ", N(f), "), drawn from ROM seed ",
                    N(static_cast<double>(st.rom_uncertainty().seed())), " and m; each point also reports the 5th and "
                    "95th percentiles over the members that found a gait and the fraction of members that found one.");
  }
  return s;
}

}  // namespace

absl::StatusOr<MethodsText> JobMethodsText(const v1::JobResult& result) {
  const v1::Provenance& p = result.provenance();
  absl::StatusOr<v1::JobSpec> spec = SpecOf(p);
  if (!spec.ok()) return spec.status();
  const std::string seeds = absl::StrCat("one run with random seed ", absl::StrJoin(p.seeds(), ", "));
  MethodsText out;
  out.paragraph = absl::StrCat(Software(p), ModelSentence(p, *spec), Sampling(*spec), Constraints(*spec),
                               spec->explore_only() ? "" : Ga(*spec, seeds), spec->explore_only() ? "" : Animate(*spec));
  out.bibtex = Bibtex(p);
  return out;
}

absl::StatusOr<MethodsText> StudyMethodsText(const v1::JobResult& study, const std::vector<v1::Provenance>& children) {
  if (study.kind() != "study") return absl::InvalidArgumentError("methods: not a study result");
  if (children.empty()) return absl::FailedPreconditionError("methods: the study has no child result with provenance");
  const v1::Provenance& p = children.front();
  absl::StatusOr<v1::JobSpec> spec = SpecOf(p);
  if (!spec.ok()) return spec.status();
  uint64_t lo = UINT64_MAX, hi = 0;
  for (const v1::Provenance& c : children) {
    for (const uint64_t s : c.seeds()) lo = std::min(lo, s), hi = std::max(hi, s);
  }
  MethodsText out;
  out.paragraph = absl::StrCat(Software(p), Design(study.study(), lo, hi),
                               " Every point used the following settings, stated for the first point (where each swept field"
                               " takes its first value).", ModelSentence(p, *spec),
                               Sampling(*spec), Constraints(*spec),
                               Ga(*spec, absl::StrCat("seeds as above")), Animate(*spec));
  out.bibtex = Bibtex(p);
  return out;
}

}  // namespace gaga
