#include "server/spec/job_spec.h"

#include <algorithm>
#include <cmath>
#include <regex>

#include <unistd.h>

#include "common/violation.h"
#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "google/protobuf/util/json_util.h"
#include "core/ga_ranges.h"
#include "core/quad_ranges.h"
#include "core/rom_perturb.h"
#include "server/spec/job_options.h"
#include "server/spec/json_strict.h"
#include "server/spec/model_io.h"
#include "server/spec/model_registry.h"

namespace gaga {

absl::Status InvalidArgumentWithViolations(const std::vector<v1::FieldViolation>& violations) {
  std::vector<std::string> parts;
  v1::BadRequest details;
  for (const v1::FieldViolation& v : violations) {
    parts.push_back(absl::StrCat(v.field(), ": ", v.description()));
    *details.add_field_violations() = v;
  }
  absl::Status status = absl::InvalidArgumentError(absl::StrJoin(parts, "; "));
  status.SetPayload(kFieldViolationsUrl, absl::Cord(details.SerializeAsString()));
  return status;
}

std::vector<v1::FieldViolation> ViolationsFromStatus(const absl::Status& status) {
  std::vector<v1::FieldViolation> out;
  const auto payload = status.GetPayload(kFieldViolationsUrl);
  v1::BadRequest details;
  if (payload && details.ParseFromString(std::string(*payload))) {
    out.assign(details.field_violations().begin(), details.field_violations().end());
  }
  return out;
}

namespace {

void CheckRange(bool has, double value, double lo_exclusive, double hi_inclusive, const std::string& field,
                std::vector<v1::FieldViolation>* out) {
  if (!has) return;
  if (!std::isfinite(value) || !(value > lo_exclusive) || value > hi_inclusive) {
    out->push_back(Violation(field, absl::StrCat("must be in (", lo_exclusive, ", ", hi_inclusive, "], got ", value)));
  }
}

// Range check with both ends inclusive ([lo, hi]) or exclusive ((lo, hi)).
void CheckClosed(bool has, double value, double lo, double hi, bool open, const std::string& field,
                 std::vector<v1::FieldViolation>* out) {
  if (!has) return;
  const bool ok = std::isfinite(value) && (open ? (value > lo && value < hi) : (value >= lo && value <= hi));
  if (!ok) {
    out->push_back(Violation(field, absl::StrCat("must be in ", open ? "(" : "[", lo, ", ", hi, open ? ")" : "]",
                                                 ", got ", value)));
  }
}

// A parameter against its range as core states it (core/param_range.h:
// organize.h, ga_ranges.h, quad_ranges.h), under the spec field `prefix` +
// the parameter's name.
void CheckParam(bool has, double value, const ParamRange& range, const std::string& prefix,
                std::vector<v1::FieldViolation>* out) {
  if (!has || (std::isfinite(value) && range.Contains(value))) return;
  out->push_back(Violation(prefix + range.name, absl::StrCat("must be in ", range.Interval(), ", got ", value)));
}

template <typename T>
void Set(bool has, T value, T* out) {
  if (has) *out = value;
}

// Checks and applies one OrganizeParams message; `prefix` names it in the
// violations ("organize", "quad.hind", "quad.fore").
void ResolveOrganize(const v1::OrganizeParams& o, const std::string& prefix, OrganizeSpec* out,
                     std::vector<v1::FieldViolation>* v) {
  OrganizeSpec& os = *out;
  const std::string p = prefix + ".";
  CheckParam(o.has_duty_factor(), o.duty_factor(), kOrganizeDutyFactor, p, v);
  CheckParam(o.has_tolerance_deg(), o.tolerance_deg(), kOrganizeToleranceDeg, p, v);
  CheckRange(o.has_step_length_hip_heights(), o.step_length_hip_heights(), 0, 10, p + "step_length_hip_heights", v);
  CheckRange(o.has_step_length_cm(), o.step_length_cm(), 0, 10000, p + "step_length_cm", v);
  CheckClosed(o.has_step_width_cm(), o.step_width_cm(), 0, 10000, false, p + "step_width_cm", v);
  CheckParam(o.has_box_count(), o.box_count(), kOrganizeBoxCount, p, v);
  Set(o.has_duty_factor(), o.duty_factor(), &os.duty_factor);
  if (o.has_tolerance_deg()) os.tolerance_deg = o.tolerance_deg();
  if (o.has_step_length_hip_heights()) os.step_length_hip_heights = o.step_length_hip_heights();
  if (o.has_step_length_cm()) os.step_length_cm = o.step_length_cm();
  if (o.has_step_width_cm()) os.step_width_cm = o.step_width_cm();
  Set(o.has_box_count(), static_cast<int>(o.box_count()), &os.box_count);
}

void ResolveBiped(const v1::JobSpec& spec, ResolvedJob* job, std::vector<v1::FieldViolation>* v) {
  ResolveOrganize(spec.organize(), "organize", &job->biped.organize, v);

  const v1::GaParams& g = spec.ga();
  GaParams& gp = job->biped.find_path.ga;
  CheckParam(g.has_population(), g.population(), kGaPopulation, kGaPrefix, v);
  CheckParam(g.has_iterations(), g.iterations(), kGaIterations, kGaPrefix, v);
  CheckParam(g.has_crossover(), g.crossover(), kGaCrossover, kGaPrefix, v);
  CheckParam(g.has_mutation(), g.mutation(), kGaMutation, kGaPrefix, v);
  CheckParam(g.has_tournament_probability(), g.tournament_probability(), kGaTournamentProbability, kGaPrefix, v);
  CheckParam(g.has_target_height_cm(), g.target_height_cm(), kGaTargetHeightCm, kGaPrefix, v);
  Set(g.has_population(), static_cast<int>(g.population()), &gp.population);
  Set(g.has_iterations(), static_cast<int>(g.iterations()), &gp.iterations);
  Set(g.has_crossover(), g.crossover(), &gp.crossover);
  Set(g.has_mutation(), g.mutation(), &gp.mutation);
  Set(g.has_tournament_probability(), g.tournament_probability(), &gp.tournament);
  Set(g.has_best_selection(), g.best_selection(), &gp.best_selection);
  Set(g.has_seed(), static_cast<uint64_t>(g.seed()), &gp.seed);
  if (g.has_target_height_cm()) job->biped.find_path.target_height_cm = g.target_height_cm();
  if (g.has_optimizer()) {
    if (g.optimizer() == "exact") {
      job->biped.find_path.optimizer = Optimizer::kExact;
    } else if (g.optimizer() != "ga") {
      v->push_back(Violation("ga.optimizer", absl::StrCat("must be \"ga\" or \"exact\", got \"", g.optimizer(), "\"")));
    }
  }
  CheckParam(g.has_stop_after_stale_iterations(), g.stop_after_stale_iterations(), kGaStopAfterStaleIterations,
             kGaPrefix, v);
  Set(g.has_stop_after_stale_iterations(),
      static_cast<int>(std::min<uint32_t>(g.stop_after_stale_iterations(),
                                          static_cast<uint32_t>(kGaStopAfterStaleIterations.hi))),
      &gp.stop_after_stale_iterations);
  Set(g.has_report_optimum(), g.report_optimum(), &job->biped.find_path.report_optimum);
  const v1::FitnessWeights& w = g.weights();
  FitnessWeights& fw = job->biped.find_path.weights;
  const std::tuple<bool, double, double*, const char*> weights[] = {
      {w.has_pitch(), w.pitch(), &fw.pitch, "ga.weights.pitch"},
      {w.has_yaw(), w.yaw(), &fw.yaw, "ga.weights.yaw"},
      {w.has_roll(), w.roll(), &fw.roll, "ga.weights.roll"},
      {w.has_vertical(), w.vertical(), &fw.vertical, "ga.weights.vertical"},
      {w.has_lateral(), w.lateral(), &fw.lateral, "ga.weights.lateral"},
      {w.has_fdof(), w.fdof(), &fw.fdof, "ga.weights.fdof"}};
  for (const auto& [has, value, dst, field] : weights) {
    CheckClosed(has, value, 0, 1000, false, field, v);
    Set(has, value, dst);
  }

  const v1::AnimateParams& a = spec.animate();
  CheckClosed(a.has_frames_per_cycle(), a.frames_per_cycle(), 8, 100000, false, "animate.frames_per_cycle", v);
  CheckRange(a.has_step_height_hip_heights(), a.step_height_hip_heights(), 0, 1, "animate.step_height_hip_heights", v);
  CheckRange(a.has_cycle_seconds(), a.cycle_seconds(), 0, 1000, "animate.cycle_seconds", v);
  Set(a.has_frames_per_cycle(), static_cast<int>(a.frames_per_cycle()), &job->biped.animate.frames_per_cycle);
  Set(a.has_step_height_hip_heights(), a.step_height_hip_heights(), &job->biped.animate.step_height_hip_heights);
  Set(a.has_cycle_seconds(), a.cycle_seconds(), &job->cycle_seconds);
  job->explore_only = spec.explore_only();
}

// ROM uncertainty, one member (core/rom_perturb.h): checks rom_perturbation
// and perturbs the loaded model's FDOF ranges, after the §12 operations.
void ApplyRomPerturbation(const v1::JobSpec& spec, ResolvedJob* job, std::vector<v1::FieldViolation>* v) {
  if (spec.has_rom_uncertainty()) {
    v->push_back(Violation("rom_uncertainty", "a study field: put the job spec under \"base\" to run a "
                                              "ROM-uncertainty study, or set rom_perturbation for one member"));
  }
  if (!spec.has_rom_perturbation()) return;
  const v1::RomPerturbation& r = spec.rom_perturbation();
  if (!r.has_fraction()) {
    v->push_back(Violation("rom_perturbation.fraction",
                           "required: the largest endpoint move as a fraction of the range width, in [0, 0.5]"));
  }
  CheckClosed(r.has_fraction(), r.fraction(), 0, kMaxRomFraction, false, "rom_perturbation.fraction", v);
  if (r.member() > kMaxRomMember) {
    v->push_back(Violation("rom_perturbation.member", absl::StrCat("must be in [0, ", kMaxRomMember, "], got ", r.member())));
  }
  if (!v->empty() || job->model.name.empty()) return;  // perturb only a valid job's model
  job->model = PerturbModelRoms(job->model, {r.fraction(), r.has_seed() ? r.seed() : 1, r.member()});
}

}  // namespace

absl::StatusOr<v1::JobSpec> ParseJobSpecJson(std::string_view json) {
  // Strict JSON first: protobuf's parser accepts trailing commas, single
  // quotes and duplicate keys, and is quadratic in the nesting depth.
  if (absl::Status strict = CheckStrictJsonBody(json, "job spec"); !strict.ok()) return strict;
  v1::JobSpec spec;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(std::string(json), &spec, options);
  if (status.ok()) return spec;
  const std::string msg(status.message());
  std::string field = "(body)";
  // protobuf 3.21 reports "(parent.path) name: Cannot find field." for unknown
  // fields and "(path): invalid value ..." for wrong types.
  static const std::regex kUnknown("^(?:\\(([A-Za-z_0-9.]+)\\) )?([A-Za-z_0-9]+): Cannot find field");
  static const std::regex kPath("^\\(([A-Za-z_0-9.]+)\\): (.*)");
  std::smatch m;
  std::string description = absl::StrCat("invalid job spec JSON: ", msg);
  if (std::regex_search(msg, m, kUnknown)) {
    field = m[1].matched ? absl::StrCat(std::string(m[1]), ".", std::string(m[2])) : std::string(m[2]);
    description = "unknown field";
  } else if (std::regex_search(msg, m, kPath)) {
    field = m[1];
    description = m[2];
  }
  return InvalidArgumentWithViolations({Violation(field, description)});
}

// The quadrupedal spec: the top-level explore, organize (hind default), ga
// and animate, with quad.* on top.
void ResolveQuad(const v1::JobSpec& spec, ResolvedJob* job, std::vector<v1::FieldViolation>* v) {
  const v1::QuadParams& q = spec.quad();
  QuadSpec& qs = job->quad;
  job->is_quad = true;
  if (!spec.limb().empty()) v->push_back(Violation("limb", "must be empty for a quadrupedal job (quad is set)"));
  if (spec.explore_only()) v->push_back(Violation("explore_only", "not available for a quadrupedal job"));
  qs.sampling = job->sampling;
  qs.hind_organize = job->biped.organize;
  ResolveOrganize(q.hind(), "quad.hind", &qs.hind_organize, v);
  ResolveOrganize(q.fore(), "quad.fore", &qs.fore_organize, v);
  qs.find_path = job->biped.find_path;
  qs.animate = job->biped.animate;
  CheckParam(q.has_ipsilateral_phase(), q.ipsilateral_phase(), kQuadIpsilateralPhase, kQuadPrefix, v);
  if (q.has_ipsilateral_phase()) qs.ipsilateral_phase = q.ipsilateral_phase();
  CheckParam(q.has_trunk_tolerance_deg(), q.trunk_tolerance_deg(), kQuadTrunkToleranceDeg, kQuadPrefix, v);
  if (q.has_trunk_tolerance_deg()) qs.trunk_tolerance_deg = q.trunk_tolerance_deg();
  CheckParam(q.has_trunk_box_cm(), q.trunk_box_cm(), kQuadTrunkBoxCm, kQuadPrefix, v);
  if (q.has_trunk_box_cm()) qs.trunk_box_cm = q.trunk_box_cm();
  CheckParam(q.has_trunk_mediolateral_samples(), q.trunk_mediolateral_samples(), kQuadTrunkMediolateralSamples,
             kQuadPrefix, v);
  CheckParam(q.has_trunk_dorsoventral_samples(), q.trunk_dorsoventral_samples(), kQuadTrunkDorsoventralSamples,
             kQuadPrefix, v);
  Set(q.has_trunk_mediolateral_samples(), static_cast<int>(q.trunk_mediolateral_samples()),
      &qs.trunk_sampling.mediolateral_samples);
  Set(q.has_trunk_dorsoventral_samples(), static_cast<int>(q.trunk_dorsoventral_samples()),
      &qs.trunk_sampling.dorsoventral_samples);
  CheckParam(q.has_fore_target_height_cm(), q.fore_target_height_cm(), kQuadForeTargetHeightCm, kQuadPrefix, v);
  if (q.has_fore_target_height_cm()) qs.fore_target_height_cm = q.fore_target_height_cm();
  CheckParam(q.has_pose_grid(), q.pose_grid(), kQuadPoseGrid, kQuadPrefix, v);
  if (q.has_pose_grid()) qs.pose_grid = q.pose_grid();
}

absl::StatusOr<ResolvedJob> ResolveJobSpec(const v1::JobSpec& spec, bool allow_model_paths,
                                           const ModelRegistry* models, const JobLimits& limits) {
  std::vector<v1::FieldViolation> violations;
  ResolvedJob job;
  if (spec.limb().empty() || spec.limb() == "hind") {
    job.limb = LimbKind::kHind;
  } else if (spec.limb() == "fore") {
    job.limb = LimbKind::kFore;
  } else {
    violations.push_back(Violation("limb", absl::StrCat("must be \"hind\" or \"fore\", got \"", spec.limb(), "\"")));
  }
  const v1::ExploreParams& e = spec.explore();
  CheckRange(e.has_angular_resolution_deg(), e.angular_resolution_deg(), 0, 90, "explore.angular_resolution_deg",
             &violations);
  CheckRange(e.has_translational_resolution_cm(), e.translational_resolution_cm(), 0, 1000,
             "explore.translational_resolution_cm", &violations);
  if (e.has_angular_resolution_deg()) job.sampling.angular_resolution_deg = e.angular_resolution_deg();
  if (e.has_translational_resolution_cm()) job.sampling.translational_resolution_cm = e.translational_resolution_cm();
  if (e.has_sampling_rule()) {
    if (e.sampling_rule() == "spec") {
      job.sampling.rule = SamplingRule::kSpec;
    } else if (e.sampling_rule() == "dissertation") {
      job.sampling.rule = SamplingRule::kDissertation;
    } else {
      violations.push_back(Violation("explore.sampling_rule",
                                     absl::StrCat("must be \"spec\" or \"dissertation\", got \"", e.sampling_rule(), "\"")));
    }
  }

  ResolveBiped(spec, &job, &violations);
  job.biped.sampling = job.sampling;
  if (spec.has_quad()) ResolveQuad(spec, &job, &violations);

  if (spec.model().empty()) {
    violations.push_back(Violation("model", "required: a built-in or uploaded model name (or sha256)"));
  } else {
    const bool looks_like_path = spec.model().find('/') != std::string::npos ||
                                 spec.model().find('.') != std::string::npos;
    if (looks_like_path && !allow_model_paths) {
      violations.push_back(Violation("model", "model file paths are not accepted here; upload the model instead"));
    } else {
      absl::StatusOr<Model> model = looks_like_path ? LoadModel(spec.model())
                                                    : (models ? *models : ModelRegistry::BuiltinOnly()).Resolve(spec.model());
      if (!model.ok()) {
        if (model.status().code() == absl::StatusCode::kNotFound && violations.empty()) return model.status();
        violations.push_back(Violation("model", std::string(model.status().message())));
      } else {
        job.model = *std::move(model);
        if (job.is_quad && !job.model.IsQuadruped()) {
          violations.push_back(Violation("quad", absl::StrCat("model '", job.model.name,
                                                              "' is a biped: a quadrupedal job needs fore limbs and a trunk")));
        }
        if (job.limb == LimbKind::kFore && !job.model.IsQuadruped()) {
          violations.push_back(Violation("limb", absl::StrCat("model '", job.model.name, "' is a biped: it has no fore limb")));
        }
      }
    }
  }
  job.source_spec = spec;
  job.source_model = job.model;
  // The §12 model operations and refinement, on the loaded model (every path
  // resolves through here: run, the job manager, studies and Slurm tasks).
  ApplyJobOptions(spec, &job, &violations);
  ApplyRomPerturbation(spec, &job, &violations);
  if (!violations.empty()) return InvalidArgumentWithViolations(violations);
  job.limits = limits;
  if (absl::Status s = CheckJobLimits(job, limits); !s.ok()) return s;
  return job;
}

uint64_t DefaultMaxJobMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page <= 0) return uint64_t{4} << 30;
  return static_cast<uint64_t>(pages) * static_cast<uint64_t>(page) / 2;
}

uint64_t JobLimits::MaxJobMemoryBytes() const {
  return max_job_memory_bytes > 0 ? max_job_memory_bytes : DefaultMaxJobMemoryBytes();
}

JobEstimate EstimateResolvedJob(const ResolvedJob& job, const ConstrainedCounts* organized) {
  if (job.is_quad) return EstimateQuadJob(job.model, job.quad, organized);
  absl::StatusOr<const Limb*> limb = job.model.GetLimb(job.limb);
  if (!limb.ok()) return {};
  return EstimateBipedJob(**limb, job.biped, job.explore_only, job.refine ? &*job.refine : nullptr, organized);
}

namespace {

// "about 4.1e+09", or "over 4.6e+18" for a saturated count.
std::string FormatCount(double count) {
  if (count >= static_cast<double>(kSampleCountCap)) return absl::StrFormat("over %.2g", count);
  return count < 1e6 ? absl::StrFormat("about %.0f", count) : absl::StrFormat("about %.2g", count);
}

std::string FormatBytes(double bytes) {
  if (bytes >= double(1 << 30)) return absl::StrFormat("%.1f GiB", bytes / double(1 << 30));
  return absl::StrFormat("%.0f MiB", std::ceil(bytes / double(1 << 20)));
}

absl::Status LimitError(const std::string& field, const std::string& description) {
  absl::Status s = InvalidArgumentWithViolations({Violation(field, description)});
  absl::Status out = absl::ResourceExhaustedError(s.message());
  if (auto payload = s.GetPayload(kFieldViolationsUrl)) out.SetPayload(kFieldViolationsUrl, *payload);
  return out;
}

absl::Status CheckEstimate(const JobEstimate& estimate, const JobLimits& limits) {
  for (const StageEstimate& st : estimate.stages) {
    if (st.count_what == "samples" && st.count > static_cast<double>(kMaxLimbSamples)) {
      return LimitError(st.field, absl::StrCat(FormatCount(st.count), " samples at stage ", st.stage,
                                               ", more than the ", kMaxLimbSamples,
                                               " one exploration may have; use a coarser resolution"));
    }
  }
  const StageEstimate* peak = estimate.Peak();
  const uint64_t limit = limits.MaxJobMemoryBytes();
  if (!peak || !(peak->bytes > static_cast<double>(limit))) return absl::OkStatus();
  return LimitError(peak->field,
                    absl::StrCat(FormatCount(peak->count), " ", peak->count_what, " need ",
                                 FormatBytes(peak->bytes), " at stage ", peak->stage, "; the limit is ",
                                 FormatBytes(static_cast<double>(limit)), " (--max-job-memory-mb ", limit >> 20,
                                 ")"));
}

}  // namespace

absl::Status CheckJobLimits(const ResolvedJob& job, const JobLimits& limits) {
  return CheckEstimate(EstimateResolvedJob(job), limits);
}

absl::Status CheckOrganizedJobLimits(const ResolvedJob& job, const ConstrainedCounts& organized) {
  return CheckEstimate(EstimateResolvedJob(job, &organized), job.limits);
}

}  // namespace gaga
