#include "core/estimate.h"

#include <algorithm>
#include <initializer_list>

#include "core/math.h"
#include "core/quad.h"

namespace gaga {
namespace {

// Bytes per element of the stages' containers (see the header).
constexpr double kTransformBytes = sizeof(Transform);
constexpr double kSampleBytes = 6 * sizeof(float);         // positions and angles
constexpr double kOrganizeScratchBytes = 32;               // entries and queries, per explored sample
constexpr double kOrganizeFoundBytes = 32;                 // radix-sort slots and outputs, per constrained sample
constexpr double kConstrainedBytes = 24;                   // samples, siblings, rms, slice items, back
constexpr double kBackEntryBytes = 32;                     // BipedProblem's per-RD entry
constexpr double kTrunkForeBytes = 374;                    // trunk constraint, per fore constrained sample
constexpr double kTrunkHindBytes = 125;                    // and per hind constrained sample
constexpr double kMaxIndexedPredictions = double(1 << 22);  // ApplyTrunkConstraint's all-predictions index
constexpr double kPredictionBytes = 232;                   // a prediction's pose and index entries
constexpr double kQuadForeBytes = 368;                     // fore poses, slices, ranks and ranked trees
constexpr double kMemoTableBytes = 2 * 8 * double(1 << 22);  // the two dense memo tables, at most
constexpr double kListItemsPerList = 64;                   // fore list items assumed per list
constexpr double kBipedGaBytes = 24;                       // pop, next, fit
constexpr double kQuadGaBytes = 52;                        // plus scored, next_fit, changed
constexpr double kExportBytesPerNumber = 48;               // three text exports of about 16 characters

// A term of a stage's bytes and the spec field that drives it.
struct Term {
  std::string field;
  double bytes;
  double count;
  const char* what;
};

StageEstimate MakeStage(const char* stage, std::initializer_list<Term> terms) {
  StageEstimate s;
  s.stage = stage;
  double largest = -1;
  for (const Term& t : terms) {
    s.bytes += t.bytes;
    if (t.bytes > largest) {
      largest = t.bytes;
      s.field = t.field;
      s.count = t.count;
      s.count_what = t.what;
    }
  }
  return s;
}

double Samples(const SpaceEstimate& s) { return static_cast<double>(s.samples); }

// Per-sample bytes of BipedProblem's records and back entries.
double ProblemBytesPerSample(const Limb& limb) { return kBackEntryBytes + 4.0 * (6 + limb.FdofCount()); }

// One limb system's animation and exports, per frame.
double AnimateBytesPerFrame(const Limb& limb) {
  const double nf = limb.FdofCount(), joints = static_cast<double>(limb.joints.size());
  return 154 + 16 * nf + 48 * joints + 48 * joints + kExportBytesPerNumber * (2 * nf + 6 * joints + 6);
}

// Refinement: the largest step's grid (its FDOF swept at the fine
// resolution plus its keyframe values, every other FDOF at its at most four
// keyframe values).
SpaceEstimate LargestRefineGrid(const Limb& limb, const SpaceEstimate& explored, const RefineSpec& refine) {
  SamplingParams fine;
  fine.angular_resolution_deg = refine.resolution_deg;
  fine.translational_resolution_cm = refine.translational_resolution_cm;
  std::vector<const Fdof*> fdofs;
  for (const Joint& j : limb.joints)
    for (const Fdof& f : j.fdofs) fdofs.push_back(&f);
  std::vector<int> order;
  for (int i = 0; i < static_cast<int>(fdofs.size()); ++i) {
    const bool named = std::find(refine.fdofs.begin(), refine.fdofs.end(), fdofs[i]->name) != refine.fdofs.end();
    if (refine.fdofs.empty() || named) order.push_back(i);
  }
  SpaceEstimate best;
  for (int f : order) {
    std::vector<int64_t> counts(fdofs.size());
    for (size_t g = 0; g < fdofs.size(); ++g) counts[g] = std::min<int64_t>(4, explored.fdof_counts[g]);
    counts[f] = std::min(kSampleCountCap, FdofSampleCount(*fdofs[f], fine) + counts[f]);
    SpaceEstimate s = EstimateGrid(limb, std::move(counts));
    if (s.samples > best.samples) best = std::move(s);
  }
  return best;
}

}  // namespace

const char* SpaceEstimate::Field() const {
  return translational_samples > rotational_samples ? "explore.translational_resolution_cm"
                                                    : "explore.angular_resolution_deg";
}

double LimbSpaceBytes(double samples, double fdof_values) { return kSampleBytes * samples + 8 * fdof_values; }

SpaceEstimate EstimateGrid(const Limb& limb, std::vector<int64_t> counts) {
  SpaceEstimate s;
  s.fdof_counts = std::move(counts);
  s.samples = SaturatingProduct(s.fdof_counts);
  std::vector<int64_t> rot, trans;
  double values = 0;
  size_t i = 0;
  for (const Joint& j : limb.joints) {
    std::vector<int64_t> joint_counts;
    for (const Fdof& f : j.fdofs) {
      const int64_t c = i < s.fdof_counts.size() ? s.fdof_counts[i] : 1;
      ++i;
      (ComputeExcursion(f).translational ? trans : rot).push_back(c);
      joint_counts.push_back(c);
      values += static_cast<double>(c);
    }
    s.table_bytes += kTransformBytes * static_cast<double>(SaturatingProduct(joint_counts));
  }
  s.rotational_samples = SaturatingProduct(rot);
  s.translational_samples = SaturatingProduct(trans);
  s.space_bytes = LimbSpaceBytes(Samples(s), values);
  return s;
}

SpaceEstimate EstimateLimbSpace(const Limb& limb, const SamplingParams& sampling) {
  std::vector<int64_t> counts;
  for (const Joint& j : limb.joints)
    for (const Fdof& f : j.fdofs) counts.push_back(FdofSampleCount(f, sampling));
  return EstimateGrid(limb, std::move(counts));
}

const StageEstimate* JobEstimate::Peak() const {
  const StageEstimate* best = nullptr;
  for (const StageEstimate& s : stages)
    if (!best || s.bytes > best->bytes) best = &s;
  return best;
}

JobEstimate EstimateBipedJob(const Limb& limb, const BipedSpec& spec, bool explore_only, const RefineSpec* refine,
                             const ConstrainedCounts* organized) {
  JobEstimate e;
  const SpaceEstimate s = EstimateLimbSpace(limb, spec.sampling);
  e.spaces.push_back(s);
  const double n = Samples(s), m = organized ? organized->hind : 0;
  const std::string ef = s.Field();
  // The output and its encoded copy while the stage cache stores it.
  e.stages.push_back(MakeStage("explore", {{ef, 2 * s.space_bytes + s.table_bytes, n, "samples"}}));
  if (explore_only) return e;
  e.stages.push_back(MakeStage(
      "organize", {{ef, s.space_bytes + (kOrganizeScratchBytes + kOrganizeFoundBytes) * n, n, "samples"}}));
  const double live = s.space_bytes + kConstrainedBytes * m;
  const double population = spec.find_path.ga.population;
  const Term ga{"ga.population", kBipedGaBytes * population, population, "candidates"};
  e.stages.push_back(MakeStage("find_path", {{ef, live + ProblemBytesPerSample(limb) * m, n, "samples"}, ga}));
  if (refine) {
    const SpaceEstimate r = LargestRefineGrid(limb, s, *refine);
    const double nr = Samples(r);
    const double step = r.space_bytes + std::max(r.table_bytes + (kOrganizeScratchBytes + kOrganizeFoundBytes) * nr,
                                                 (kConstrainedBytes + ProblemBytesPerSample(limb)) * nr);
    e.stages.push_back(MakeStage("refine", {{ef, live, n, "samples"}, {"refine.resolution_deg", step, nr, "samples"}, ga}));
  }
  const double frames = spec.animate.frames_per_cycle;
  e.stages.push_back(MakeStage(
      "animate", {{ef, live, n, "samples"}, {"animate.frames_per_cycle", AnimateBytesPerFrame(limb) * frames, frames, "frames"}}));
  return e;
}

JobEstimate EstimateQuadJob(const Model& model, const QuadSpec& spec, const ConstrainedCounts* organized) {
  JobEstimate e;
  const SpaceEstimate h = EstimateLimbSpace(model.hind, spec.sampling);
  const SpaceEstimate f = EstimateLimbSpace(*model.fore, spec.sampling);
  e.spaces = {h, f};
  const double nh = Samples(h), nf = Samples(f);
  const double mh = organized ? organized->hind : 0, mf = organized ? organized->fore : 0;
  const std::string hf = h.Field(), ff = f.Field();
  auto hind_live = [&](double extra) { return Term{hf, h.space_bytes + extra, nh, "samples"}; };
  auto fore_live = [&](double extra) { return Term{ff, f.space_bytes + extra, nf, "samples"}; };
  const double scratch = kOrganizeScratchBytes + kOrganizeFoundBytes;
  e.stages.push_back(MakeStage("explore", {hind_live(h.space_bytes + h.table_bytes)}));
  e.stages.push_back(MakeStage("explore_fore", {hind_live(0), fore_live(f.space_bytes + f.table_bytes)}));
  e.stages.push_back(MakeStage("organize", {hind_live(scratch * nh), fore_live(0)}));
  e.stages.push_back(MakeStage("organize_fore", {hind_live(kConstrainedBytes * mh), fore_live(scratch * nf)}));
  const double trunk = static_cast<double>(spec.trunk_sampling.mediolateral_samples) *
                       spec.trunk_sampling.dorsoventral_samples;
  const Term trunk_term{"quad.trunk_mediolateral_samples", kTransformBytes * trunk, trunk, "samples"};
  // Organized and (from the trunk constraint on) trunk-constrained spaces stay live.
  const double cs_h = kConstrainedBytes * mh, cs_f = kConstrainedBytes * mf;
  e.stages.push_back(MakeStage("explore_trunk", {hind_live(cs_h), fore_live(cs_f), trunk_term}));
  const double predictions = std::min(mh * trunk, kMaxIndexedPredictions) * kPredictionBytes;
  e.stages.push_back(MakeStage("trunk_constraint", {hind_live(cs_h + kTrunkHindBytes * mh + predictions),
                                                    fore_live(cs_f + kTrunkForeBytes * mf), trunk_term}));
  const double population = spec.find_path.ga.population;
  const double lists = 2 * population * std::min(trunk, kListItemsPerList) * 4 + kMemoTableBytes;
  e.stages.push_back(MakeStage(
      "find_path", {hind_live(2 * cs_h + ProblemBytesPerSample(model.hind) * mh),
                    fore_live(2 * cs_f + (ProblemBytesPerSample(*model.fore) + kQuadForeBytes) * mf), trunk_term,
                    {"ga.population", kQuadGaBytes * population + lists, population, "candidates"}}));
  const double frames = spec.animate.frames_per_cycle;
  const double per_frame = AnimateBytesPerFrame(model.hind) + AnimateBytesPerFrame(*model.fore) + 2 * kTransformBytes;
  e.stages.push_back(MakeStage("animate", {hind_live(2 * cs_h), fore_live(2 * cs_f), trunk_term,
                                           {"animate.frames_per_cycle", per_frame * frames, frames, "frames"}}));
  return e;
}

}  // namespace gaga
