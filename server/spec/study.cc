#include "server/spec/study.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "common/violation.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "common/proto_json.h"
#include "core/explore.h"
#include "core/rom_perturb.h"
#include "core/study_stats.h"
#include "google/protobuf/util/json_util.h"
#include "server/spec/job_options.h"
#include "server/spec/job_spec.h"

namespace gaga {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Struct;
using google::protobuf::Value;

constexpr const char* kStudyFields[] = {"base", "sweep", "repeats", "models", "best_fitness_at", "rom_uncertainty"};

bool IsStudyField(const std::string& name) {
  return std::find(std::begin(kStudyFields), std::end(kStudyFields), name) != std::end(kStudyFields);
}

std::string ToJson(const google::protobuf::Message& m) { return ProtoToJsonOrEmpty(m); }

// Empty when `path` names a JobSpec field, else why not.
std::string CheckFieldPath(const std::string& path) {
  if (path.empty()) return "required: a dotted path of job spec fields, e.g. \"ga.tournament_probability\"";
  const std::vector<std::string> segs = absl::StrSplit(path, '.');
  const Descriptor* d = v1::JobSpec::descriptor();
  std::string prefix = "the job spec";
  for (size_t i = 0; i < segs.size(); ++i) {
    const FieldDescriptor* f = d->FindFieldByName(segs[i]);
    if (!f) {
      std::vector<std::string> names;
      for (int k = 0; k < d->field_count(); ++k)
        if (i > 0 || !IsStudyField(d->field(k)->name())) names.push_back(d->field(k)->name());
      return absl::StrCat("unknown field '", segs[i], "' in ", prefix, " (fields: ", absl::StrJoin(names, ", "), ")");
    }
    if (i == 0 && IsStudyField(segs[i])) return absl::StrCat("'", segs[i], "' is a study field; it cannot be swept");
    if (i + 1 < segs.size()) {
      if (f->type() != FieldDescriptor::TYPE_MESSAGE || f->is_repeated()) {
        return absl::StrCat("'", absl::StrJoin(segs.begin(), segs.begin() + i + 1, "."),
                            "' is not a message; nothing is inside it");
      }
      d = f->message_type();
      prefix = absl::StrCat("'", absl::StrJoin(segs.begin(), segs.begin() + i + 1, "."), "'");
    }
  }
  return "";
}

void SetPath(Struct* s, const std::string& path, const Value& v) {
  const std::vector<std::string> segs = absl::StrSplit(path, '.');
  for (size_t i = 0; i + 1 < segs.size(); ++i) {
    Value& f = (*s->mutable_fields())[segs[i]];
    if (!f.has_struct_value()) f.mutable_struct_value();
    s = f.mutable_struct_value();
  }
  (*s->mutable_fields())[segs.back()] = v;
}

std::string ValueText(const Value& v) {
  switch (v.kind_case()) {
    case Value::kNumberValue: return absl::StrFormat("%.10g", v.number_value());
    case Value::kStringValue: return v.string_value();
    case Value::kBoolValue: return v.bool_value() ? "true" : "false";
    case Value::kNullValue: return "null";
    default: return ToJson(v);
  }
}

// Whether any top-level JobSpec field other than the study fields is set.
std::vector<std::string> JobFieldsSet(const v1::JobSpec& spec) {
  std::vector<const FieldDescriptor*> set;
  spec.GetReflection()->ListFields(spec, &set);
  std::vector<std::string> out;
  for (const FieldDescriptor* f : set)
    if (!IsStudyField(f->name())) out.push_back(f->name());
  return out;
}

// rom_uncertainty's own fields, and what may not sit next to it.
void CheckRomUncertainty(const v1::JobSpec& spec, std::vector<v1::FieldViolation>* v) {
  const v1::RomUncertainty& u = spec.rom_uncertainty();
  if (!u.has_fraction()) {
    v->push_back(Violation("rom_uncertainty.fraction",
                           "required: the largest endpoint move as a fraction of the FDOF's range width, in [0, 0.5]"));
  } else if (!std::isfinite(u.fraction()) || u.fraction() < 0 || u.fraction() > kMaxRomFraction) {
    v->push_back(Violation("rom_uncertainty.fraction",
                           absl::StrCat("must be in [0, ", kMaxRomFraction, "], got ", u.fraction())));
  }
  if (!u.has_members()) {
    v->push_back(Violation("rom_uncertainty.members", absl::StrCat("required: the Monte Carlo members per sweep point, "
                                                                   "in [1, ", kMaxRomMembers, "]")));
  } else if (u.members() < 1 || u.members() > kMaxRomMembers) {
    v->push_back(Violation("rom_uncertainty.members",
                           absl::StrCat("must be in [1, ", kMaxRomMembers, "], got ", u.members())));
  }
  if (spec.has_repeats()) {
    v->push_back(Violation("repeats", "a ROM-uncertainty study runs one GA per member: give rom_uncertainty.members, "
                                      "not repeats"));
  }
  if (spec.base().has_rom_perturbation()) {
    v->push_back(Violation("base.rom_perturbation", "set for each member by rom_uncertainty; remove it from the base"));
  }
  for (int i = 0; i < spec.sweep_size(); ++i) {
    const std::string& f = spec.sweep(i).field();
    if (f == "rom_perturbation" || absl::StartsWith(f, "rom_perturbation.")) {
      v->push_back(Violation(absl::StrCat("sweep[", i, "].field"),
                             "rom_perturbation is set for each member by rom_uncertainty; it cannot be swept"));
    }
  }
}

std::string UnitForFdof(const Fdof& f) { return ComputeExcursion(f).translational ? "cm" : "deg"; }

}  // namespace

std::string StudyChildId(const std::string& study_id, int index) { return absl::StrFormat("%s-%05d", study_id, index); }

namespace {

// The study-level fields next to the sweep: job fields misplaced beside
// "base", a nested study, the repeats or ROM members, best_fitness_at.
void PlanStudyFields(const v1::JobSpec& spec, StudyPlan* plan, std::vector<v1::FieldViolation>* v) {
  for (const std::string& f : JobFieldsSet(spec)) {
    v->push_back(Violation(f, "a study spec takes its job spec under \"base\"; only base, sweep, repeats, models, "
                             "best_fitness_at and rom_uncertainty may be set next to it"));
  }
  if (spec.base().has_base() || spec.base().sweep_size() > 0 || spec.base().has_repeats() ||
      spec.base().models_size() > 0 || spec.base().best_fitness_at_size() > 0 || spec.base().has_rom_uncertainty()) {
    v->push_back(Violation("base", "a study's base must be a job spec, not a study"));
  }
  if (spec.has_rom_uncertainty()) {
    CheckRomUncertainty(spec, v);
    plan->rom_uncertainty = spec.rom_uncertainty();
    if (!plan->rom_uncertainty->has_seed()) plan->rom_uncertainty->set_seed(1);
    const int members = spec.rom_uncertainty().members();
    plan->repeats = members >= 1 && members <= kMaxRomMembers ? members : 1;
  } else if (spec.has_repeats()) {
    if (spec.repeats() < 1 || spec.repeats() > kMaxStudyRepeats) {
      v->push_back(Violation("repeats", absl::StrCat("must be in [1, ", kMaxStudyRepeats, "], got ", spec.repeats())));
    }
    plan->repeats = spec.repeats();
  }
  for (int i = 0; i < spec.best_fitness_at_size(); ++i) {
    if (spec.best_fitness_at(i) < 1 || spec.best_fitness_at(i) > 10000000) {
      v->push_back(Violation(absl::StrCat("best_fitness_at[", i, "]"), "must be an iteration in [1, 10000000]"));
    }
    plan->best_fitness_at.push_back(spec.best_fitness_at(i));
  }
}

// The sweep axes (and "models" as one more axis); the study's child count is
// bounded by kMaxStudyChildren.
void PlanStudyAxes(const v1::JobSpec& spec, StudyPlan* plan, std::vector<v1::FieldViolation>* v) {
  std::set<std::string> seen_fields;
  int64_t combos = 1;
  for (int i = 0; i < spec.sweep_size(); ++i) {
    const v1::SweepAxis& a = spec.sweep(i);
    const std::string f = absl::StrCat("sweep[", i, "]");
    if (const std::string why = CheckFieldPath(a.field()); !why.empty()) v->push_back(Violation(f + ".field", why));
    if (!seen_fields.insert(a.field()).second) v->push_back(Violation(f + ".field", absl::StrCat("'", a.field(), "' is swept twice")));
    if (a.field() == "model" && spec.models_size() > 0) {
      v->push_back(Violation(f + ".field", "sweep \"model\" or give \"models\", not both"));
    }
    if (a.values_size() == 0) v->push_back(Violation(f + ".values", "must list at least one value"));
    if (a.labels_size() > 0 && a.labels_size() != a.values_size()) {
      v->push_back(Violation(f + ".labels", absl::StrCat("must have one label per value (", a.values_size(), "), got ",
                                                        a.labels_size())));
    }
    plan->axes.push_back(a);
    combos *= std::max(1, a.values_size());
    if (combos > kMaxStudyChildren) combos = kMaxStudyChildren + 1;
  }
  if (spec.models_size() > 0) {
    v1::SweepAxis m;
    m.set_field("model");
    for (int k = 0; k < spec.models_size(); ++k) {
      if (spec.models(k).empty()) v->push_back(Violation(absl::StrCat("models[", k, "]"), "must name a model"));
      m.add_values()->set_string_value(spec.models(k));
    }
    plan->axes.push_back(m);
    combos *= spec.models_size();
  } else if (spec.base().model().empty()) {
    v->push_back(Violation("base.model", "required: a built-in or uploaded model name (or give \"models\")"));
  }
  if (combos * plan->repeats > kMaxStudyChildren) {
    v->push_back(Violation(plan->rom_uncertainty ? "rom_uncertainty.members" : "repeats",
                          absl::StrCat("the study would have more than ", kMaxStudyChildren,
                                       plan->rom_uncertainty ? " child jobs (sweep points x models x members)"
                                                            : " child jobs (sweep points x models x repeats)")));
  }
}

// The built-in or uploaded models' FDOF units (deg or cm), for the table.
void PlanFdofUnits(const ModelRegistry* models, StudyPlan* plan) {
  for (const std::string& name : plan->models) {
    absl::StatusOr<Model> m = (models ? *models : ModelRegistry::BuiltinOnly()).Resolve(name);
    if (!m.ok()) continue;
    for (const Limb* l : {&m->hind, m->fore ? &*m->fore : nullptr}) {
      if (!l) continue;
      for (const Joint& j : l->joints)
        for (const Fdof& f : j.fdofs) plan->fdof_units.emplace(f.name, UnitForFdof(f));
    }
  }
}

}  // namespace

absl::StatusOr<StudyPlan> PlanStudy(const v1::JobSpec& spec, const ModelRegistry* models, bool validate_children,
                                    const JobLimits& limits) {
  std::vector<v1::FieldViolation> v;
  StudyPlan plan;
  PlanStudyFields(spec, &plan, &v);
  PlanStudyAxes(spec, &plan, &v);
  if (!v.empty()) return InvalidArgumentWithViolations(v);

  // The points: every combination of the axes' values, the first axis slowest.
  std::vector<int> counts;
  for (const v1::SweepAxis& a : plan.axes) counts.push_back(a.values_size());
  std::vector<int> digit(counts.size(), 0);
  Struct base;
  if (!google::protobuf::util::JsonStringToMessage(ToJson(spec.base()), &base).ok()) {
    return absl::InternalError("study: the base spec does not round-trip through JSON");
  }
  std::set<std::pair<std::string, std::string>> reported;
  auto report = [&](std::string field, std::string description) {
    if (reported.insert({field, description}).second) v.push_back(Violation(std::move(field), std::move(description)));
  };
  std::set<std::string> model_names;
  while (true) {
    StudyPoint p;
    Struct s = base;
    for (size_t a = 0; a < plan.axes.size(); ++a) {
      const Value& val = plan.axes[a].values(digit[a]);
      p.values.push_back(val);
      p.labels.push_back(plan.axes[a].labels_size() ? plan.axes[a].labels(digit[a]) : ValueText(val));
      SetPath(&s, plan.axes[a].field(), val);
    }
    // Where a child's violation on `field` came from.
    auto study_field = [&](const std::string& field) {
      for (size_t a = 0; a < plan.axes.size(); ++a) {
        const std::string& af = plan.axes[a].field();
        if (field == af || absl::StartsWith(field, af + ".") || absl::StartsWith(field, af + "[")) {
          if (af == "model" && spec.models_size() > 0) return absl::StrCat("models[", digit[a], "]");
          return absl::StrCat("sweep[", a, "].values[", digit[a], "]");
        }
      }
      return absl::StrCat("base.", field);
    };
    absl::StatusOr<v1::JobSpec> child = ParseJobSpecJson(ToJson(s));
    if (!child.ok()) {
      for (const v1::FieldViolation& cv : ViolationsFromStatus(child.status())) {
        report(study_field(cv.field()), absl::StrCat(cv.field(), ": ", cv.description()));
      }
    } else {
      model_names.insert(child->model());
      if (plan.rom_uncertainty) {  // validated as member 0; each child gets its own member below
        child->mutable_rom_perturbation()->set_fraction(plan.rom_uncertainty->fraction());
        child->mutable_rom_perturbation()->set_seed(plan.rom_uncertainty->seed());
      }
      if (validate_children) {
        absl::StatusOr<ResolvedJob> r = ResolveJobSpec(*child, /*allow_model_paths=*/false, models, limits);
        if (!r.ok()) {
          std::vector<v1::FieldViolation> cvs = ViolationsFromStatus(r.status());
          if (cvs.empty()) cvs.push_back(Violation("model", std::string(r.status().message())));
          for (const v1::FieldViolation& cv : cvs) {
            report(study_field(cv.field()), absl::StrCat(cv.field(), ": ", cv.description()));
          }
        }
      }
      const uint64_t seed = child->ga().has_seed() ? child->ga().seed() : 1;
      for (int r = 0; r < plan.repeats; ++r) {
        StudyChild c;
        c.point = static_cast<int>(plan.points.size());
        c.repeat = r;
        c.spec = *child;
        c.spec.mutable_ga()->set_seed(seed + static_cast<uint64_t>(r));
        if (plan.rom_uncertainty) {
          v1::RomPerturbation* rp = c.spec.mutable_rom_perturbation();
          rp->set_fraction(plan.rom_uncertainty->fraction());
          rp->set_seed(plan.rom_uncertainty->seed());
          rp->set_member(static_cast<uint32_t>(r));
        }
        plan.children.push_back(std::move(c));
      }
    }
    plan.points.push_back(std::move(p));
    int a = static_cast<int>(digit.size()) - 1;
    while (a >= 0 && ++digit[a] == counts[a]) digit[a--] = 0;
    if (a < 0) break;
  }
  if (!v.empty()) return InvalidArgumentWithViolations(v);
  plan.models.assign(model_names.begin(), model_names.end());
  PlanFdofUnits(models, &plan);
  return plan;
}

std::string StudyMetricUnit(const std::string& metric) {
  if (absl::EndsWith(metric, "_deg")) return "deg";
  if (absl::EndsWith(metric, "_cm")) return "cm";
  return "";
}

namespace {

using Metrics = std::vector<std::pair<std::string, double>>;

void GaitMetrics(const v1::GaitResult& g, const std::string& prefix, const std::map<std::string, std::string>& units,
                 Metrics* out) {
  const v1::ErrorTerms& e = g.error_terms();
  const std::pair<const char*, double> terms[] = {{"pitch", e.pitch()},       {"yaw", e.yaw()},         {"roll", e.roll()},
                                                  {"vertical", e.vertical()}, {"lateral", e.lateral()}, {"fdof", e.fdof()},
                                                  {"total", e.total()}};
  for (const auto& [name, value] : terms) out->push_back({absl::StrCat(prefix, "error_terms.", name), value});
  const v1::Observables& o = g.observables();
  out->push_back({prefix + "observables.pitch_deg", o.pitch_deg()});
  out->push_back({prefix + "observables.yaw_deg", o.yaw_deg()});
  out->push_back({prefix + "observables.roll_deg", o.roll_deg()});
  out->push_back({prefix + "observables.lateral_cm", o.lateral_cm()});
  out->push_back({prefix + "observables.vertical_cm", o.vertical_cm()});
  for (const v1::FdofExcursion& x : o.fdof_excursions()) {
    auto it = units.find(x.fdof());
    const std::string unit = it != units.end() ? it->second : x.unit().empty() ? "deg" : x.unit();
    out->push_back({absl::StrCat(prefix, "excursion.", x.fdof(), "_", unit), x.excursion()});
  }
}

// Best-so-far fitness at iteration n from a GA's trace (see StudyMetrics).
std::optional<double> BestAt(const v1::GaitResult& g, uint32_t n) {
  const v1::Convergence& c = g.convergence();
  if (c.iteration_size() == 0 || n > c.iteration(c.iteration_size() - 1)) return std::nullopt;
  if (g.best_iteration() > 0 && n >= g.best_iteration()) return g.fitness();
  std::optional<double> best;
  for (int i = 0; i < c.iteration_size() && c.iteration(i) <= n; ++i) best = c.best_fitness(i);
  return best;
}

}  // namespace

std::vector<std::pair<std::string, double>> StudyMetrics(const v1::JobResult& r,
                                                         const std::vector<uint32_t>& best_fitness_at,
                                                         const std::map<std::string, std::string>& fdof_units) {
  Metrics out;
  if (!r.has_gait()) return out;
  out.push_back({"fitness", r.gait().fitness()});
  for (uint32_t n : best_fitness_at) {
    if (std::optional<double> b = BestAt(r.gait(), n)) out.push_back({absl::StrCat("best_at.", n), *b});
  }
  if (r.has_refine()) {
    out.push_back({"refine.fitness_before", r.refine().fitness_before()});
    out.push_back({"refine.fitness_after", r.refine().fitness_after()});
    int accepted = 0;
    for (const v1::RefineStep& s : r.refine().steps()) accepted += s.accepted();
    out.push_back({"refine.accepted_steps", accepted});
  }
  const bool quad = r.kind() == "quad" || r.has_quad();
  GaitMetrics(r.gait(), quad ? "hind." : "", fdof_units, &out);
  if (quad) {
    const v1::QuadResult& q = r.quad();
    if (q.has_fore_gait()) GaitMetrics(q.fore_gait(), "fore.", fdof_units, &out);
    const v1::TrunkObservables& t = q.trunk_observables();
    out.push_back({"trunk.dorsoventral_deg", t.dorsoventral_deg()});
    out.push_back({"trunk.mediolateral_deg", t.mediolateral_deg()});
    out.push_back({"trunk.roll_deg", t.roll_deg()});
    out.push_back({"trunk.length_change_cm", t.length_change_cm()});
    out.push_back({"trunk.join_fore_rd", q.join_fore_rd().normalised()});
    out.push_back({"trunk.join_fore_rlu", q.join_fore_rlu().normalised()});
    out.push_back({"quad.ipsilateral_phase", q.ipsilateral_phase()});
  }
  // The optimum Find Path is measured against (a proven bound for a
  // quadruped: gait.optimum_is_bound), last so the other columns keep their order.
  if (r.gait().optimum_fitness() > 0) {
    out.push_back({"optimum_fitness", r.gait().optimum_fitness()});
    out.push_back({"optimality_gap", r.gait().optimality_gap()});
    out.push_back({"optimality_gap_relative", r.gait().optimality_gap_relative()});
  }
  return out;
}

StudyOutput BuildStudyOutput(const StudyPlan& plan, const std::vector<StudyChildOutcome>& outcomes,
                             const std::string& title) {
  StudyOutput out;
  v1::JobResult& r = out.result;
  r.set_kind("study");
  v1::StudyResult* st = r.mutable_study();
  for (const v1::SweepAxis& a : plan.axes) *st->add_sweep() = a;
  st->set_repeats(static_cast<uint32_t>(plan.repeats));
  const bool spread = plan.rom_uncertainty.has_value();
  st->set_seed_scheme(spread ? kRomStudySeedScheme : kStudySeedScheme);
  if (spread) *st->mutable_rom_uncertainty() = *plan.rom_uncertainty;
  st->set_children(static_cast<uint32_t>(plan.children.size()));

  std::vector<std::vector<std::map<std::string, double>>> per_point(plan.points.size());
  std::vector<std::string> order;  // metric names, first-seen order over the children
  std::vector<int> failed(plan.points.size(), 0);
  std::vector<std::vector<std::string>> ids(plan.points.size());
  std::vector<std::string> errors(plan.points.size());
  int succeeded = 0;
  for (size_t i = 0; i < plan.children.size() && i < outcomes.size(); ++i) {
    const int p = plan.children[i].point;
    ids[p].push_back(outcomes[i].id);
    if (outcomes[i].succeeded) {
      std::map<std::string, double>& m = per_point[p].emplace_back();
      for (auto& [name, value] : StudyMetrics(outcomes[i].result, plan.best_fitness_at, plan.fdof_units)) {
        if (m.emplace(name, value).second && std::find(order.begin(), order.end(), name) == order.end()) {
          order.push_back(name);
        }
      }
      ++succeeded;
    } else {
      ++failed[p];
      if (errors[p].empty()) errors[p] = outcomes[i].error;
    }
  }
  st->set_succeeded(static_cast<uint32_t>(succeeded));
  st->set_failed(static_cast<uint32_t>(plan.children.size() - succeeded));

  std::vector<std::string> axis_names;
  for (const v1::SweepAxis& a : plan.axes) axis_names.push_back(a.field());
  std::vector<StudyPointSamples> samples;
  for (size_t p = 0; p < plan.points.size(); ++p) {
    StudyPointSamples s;
    s.labels = plan.points[p].labels;
    for (size_t a = 0; a < plan.axes.size(); ++a) {
      const Value& v = plan.points[p].values[a];
      s.x.push_back(plan.axes[a].labels_size() == 0 && v.kind_case() == Value::kNumberValue
                        ? std::optional<double>(v.number_value())
                        : std::nullopt);
    }
    s.repeats = per_point[p];
    s.failed = failed[p];
    samples.push_back(std::move(s));
  }
  if (spread && axis_names.empty()) {  // no sweep: the fraction is the table's one axis (the plot needs one)
    axis_names.push_back("rom_uncertainty.fraction");
    for (StudyPointSamples& s : samples) {
      s.labels = {absl::StrFormat("%.10g", plan.rom_uncertainty->fraction())};
      s.x = {plan.rom_uncertainty->fraction()};
    }
  }
  std::map<std::string, std::string> units;
  for (const std::string& m : order) units[m] = StudyMetricUnit(m);
  StudyTable table = BuildStudyTable(title, axis_names, samples, order, units, spread);

  for (size_t m = 0; m < table.metrics.size(); ++m) {
    st->add_metrics(table.metrics[m]);
    (*st->mutable_units())[table.metrics[m]] = table.units[m];
  }
  for (size_t p = 0; p < table.rows.size(); ++p) {
    const StudyTable::Row& row = table.rows[p];
    v1::StudyRow* sr = st->add_rows();
    for (size_t a = 0; a < plan.axes.size(); ++a) {
      Value v;
      if (plan.axes[a].labels_size() > 0) {
        v.set_string_value(row.labels[a]);
      } else {
        v = plan.points[p].values[a];
      }
      (*sr->mutable_point())[plan.axes[a].field()] = v;
    }
    sr->set_n(static_cast<uint32_t>(row.n));
    sr->set_failed(static_cast<uint32_t>(row.failed));
    for (const std::string& id : ids[p]) sr->add_child_ids(id);
    sr->set_error(errors[p]);
    if (spread && row.n + row.failed > 0) {
      sr->set_gait_found_fraction(static_cast<double>(row.n) / static_cast<double>(row.n + row.failed));
    }
    for (size_t m = 0; m < table.metrics.size(); ++m) {
      const MeanSd& s = row.stats[m];
      if (s.n == 0) continue;
      v1::MetricStats& ms = (*sr->mutable_metrics())[table.metrics[m]];
      ms.set_mean(s.mean);
      ms.set_sd(s.sd);
      ms.set_n(static_cast<uint32_t>(s.n));
      ms.set_min(s.min);
      ms.set_max(s.max);
      if (spread) {
        ms.set_p05(s.p05);
        ms.set_p95(s.p95);
      }
    }
  }
  out.exports = {{"study.csv", StudyCsv(table)}, {"study.svg", StudySvg(table)}};
  for (const auto& [name, text] : out.exports) r.add_exports(name);
  return out;
}

}  // namespace gaga
