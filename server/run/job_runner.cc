#include "server/run/job_runner.h"

#include <chrono>
#include <functional>
#include <memory>
#include <cstring>
#include <thread>

#include "absl/strings/str_cat.h"
#include "core/exact_quad.h"
#include "core/export.h"
#include "core/gltf.h"
#include "core/opensim.h"
#include "core/pipeline.h"
#include "core/quad_trackway.h"
#include "server/run/cache_keys.h"
#include "server/spec/job_options.h"
#include "server/run/provenance.h"
#include "server/run/single_flight.h"
#include "spdlog/spdlog.h"
#include "storage/space_codec.h"
#include "storage/stage_cache.h"

namespace gaga {
namespace {

// About the memory an explored space holds (its float arrays).
size_t LimbSpaceBytes(const LimbSpace& s) {
  return (s.positions_cm.size() + s.angles_rad.size()) * sizeof(float);
}

class Stopwatch {
 public:
  double Lap() {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    return s;
  }

 private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

void AddStage(v1::JobResult* r, const char* name, double seconds, bool cached) {
  v1::StageTiming* t = r->add_stages();
  t->set_stage(name);
  t->set_seconds(seconds);
  t->set_cached(cached);
}

void FillExplore(const Limb& limb, const LimbSpace& space, double seconds, int threads, v1::ExploreResult* e) {
  e->set_sample_count(static_cast<uint64_t>(space.size()));
  for (const Joint& j : limb.joints)
    for (const Fdof& f : j.fdofs) e->add_fdof_names(f.name);
  for (int i = 0; i < space.grid.FdofCount(); ++i) e->add_fdof_sample_counts(static_cast<uint32_t>(space.grid.Count(i)));
  e->set_hip_height_cm(space.hip_height_cm);
  const Aabb box = BoundingBox(space);
  for (int a = 0; a < 3; ++a) {
    e->mutable_bounding_box()->add_min_cm(box.min[a]);
    e->mutable_bounding_box()->add_max_cm(box.max[a]);
  }
  e->set_seconds(seconds);
  e->set_threads(static_cast<uint32_t>(threads));
  e->set_bytes(static_cast<uint64_t>(space.size()) * 24);
}

void FillOrganize(const LimbSpace& space, const ConstrainedSpace& cs, double seconds, v1::OrganizeResult* o) {
  o->set_constrained_count(static_cast<uint64_t>(cs.ConstrainedCount()));
  o->set_back_count(cs.back.size());
  o->set_max_slice_count(static_cast<uint64_t>(cs.MaxSliceCount()));
  o->set_box_cm(cs.grid.box_cm);
  o->add_box_counts(static_cast<uint32_t>(cs.grid.nx));
  o->add_box_counts(static_cast<uint32_t>(cs.grid.ny));
  o->add_box_counts(static_cast<uint32_t>(cs.grid.nz));
  o->set_step_length_cm(cs.timing.step_length_cm);
  o->set_stride_cm(cs.timing.stride_cm);
  o->set_dual_support_cm(cs.timing.dual_support_cm);
  o->set_step_width_cm(-2 * (space.neutral_foot_x_cm + cs.grid.shift_x_cm));
  o->set_seconds(seconds);
}

// The optimum a gait's fitness is measured against (left unset when not computed).
void FillOptimum(const OptimumReport& opt, v1::GaitResult* g) {
  if (!opt.computed) return;
  g->set_optimum_fitness(opt.fitness);
  g->set_optimality_gap(opt.Gap(g->fitness()));
  g->set_optimality_gap_relative(opt.RelativeGap(g->fitness()));
  g->set_optimum_is_bound(opt.bound);
  g->set_optimum_seconds(opt.seconds);
}

// One system's gait: the GA run (convergence, evaluations), its error terms
// and candidate size, its animation, observables and trackway.
void FillGait(const Limb& limb, const GaResult& ga, const ErrorTerms& terms, int bits, const GaitAnimation& a,
              const GaitObservables& ob, const Trackway& tw, v1::GaitResult* g) {
  g->set_fitness(ga.best_fitness);
  v1::ErrorTerms* e = g->mutable_error_terms();
  e->set_pitch(terms.pitch);
  e->set_yaw(terms.yaw);
  e->set_roll(terms.roll);
  e->set_vertical(terms.vertical);
  e->set_lateral(terms.lateral);
  e->set_fdof(terms.fdof);
  e->set_total(terms.Total());
  v1::Observables* o = g->mutable_observables();
  o->set_pitch_deg(ob.pitch_deg);
  o->set_yaw_deg(ob.yaw_deg);
  o->set_roll_deg(ob.roll_deg);
  o->set_lateral_cm(ob.lateral_cm);
  o->set_vertical_cm(ob.vertical_cm);
  int f = 0;
  for (const Joint& j : limb.joints) {
    for (const Fdof& fd : j.fdofs) {
      v1::FdofExcursion* x = o->add_fdof_excursions();
      x->set_fdof(fd.name);
      x->set_excursion(ob.fdof_excursion[f++]);
      x->set_unit(ComputeExcursion(fd).translational ? "cm" : "deg");
    }
  }
  const char* events[5] = {"RD", "RLU", "RLD", "RU", "MID_SWING"};
  const uint32_t samples[4] = {a.rd_sample, a.rlu_sample, a.rld_sample, a.ru_sample};
  for (int k = 0; k < 5; ++k) {
    v1::Keyframe* kf = g->add_keyframes();
    kf->set_event(events[k]);
    kf->set_time(a.key_times[k]);
    for (int i = 0; i < a.fdofs; ++i) kf->add_fdof_values(a.key_values[k * a.fdofs + i]);
    if (k < 4) kf->set_sample(samples[k]);
  }
  v1::Convergence* c = g->mutable_convergence();
  for (size_t i = 0; i < ga.trace.iteration.size(); ++i) {
    c->add_iteration(static_cast<uint32_t>(ga.trace.iteration[i]));
    c->add_best_fitness(ga.trace.best[i]);
    c->add_mean_fitness(ga.trace.mean[i]);
  }
  g->set_candidate_bits(static_cast<uint32_t>(bits));
  g->set_evaluations(static_cast<uint64_t>(ga.evaluations));
  g->set_best_iteration(static_cast<uint32_t>(ga.best_iteration));
  g->set_stop_reason(SearchStopName(ga.stop));
  g->set_iterations_run(static_cast<uint32_t>(ga.iterations_run));
  v1::TrackwayResult* t = g->mutable_trackway();
  for (const Vec3& p : tw.right_prints_cm) {
    v1::Vec3* q = t->add_right_prints_cm();
    q->set_x(p.x), q->set_y(p.y), q->set_z(p.z);
  }
  for (const Vec3& p : tw.left_prints_cm) {
    v1::Vec3* q = t->add_left_prints_cm();
    q->set_x(p.x), q->set_y(p.y), q->set_z(p.z);
  }
  t->set_stride_cm(tw.stride_cm);
  t->set_pace_cm(tw.pace_cm);
  t->set_gauge_cm(tw.gauge_cm);
  t->set_pace_angle_deg(tw.pace_angle_deg);
  g->set_frames(static_cast<uint32_t>(a.frames));
  g->set_max_stance_slip_cm(a.max_stance_slip_cm);
  g->set_max_dual_support_mismatch_cm(a.max_dual_support_mismatch_cm);
  g->set_mid_swing_ik_error_cm(a.mid_swing_ik_error_cm);
  g->set_min_foot_height_cm(a.min_foot_height_cm);
  g->set_max_frame_step_ratio(a.max_frame_step_ratio);
  g->set_max_swing_tracking_error_cm(a.max_swing_tracking_error_cm);
  g->set_reconstruction_limit(a.reconstruction_limit);
}

// The trunk constraint's rule and the pair counts before and after it.
void FillTrunkConstraint(const TrunkSpace& trunk, const TrunkMatch& match, const TrunkConstraintStats& stats,
                         double t, const std::string& tc_key, v1::TrunkResult* tr) {
  tr->set_samples(static_cast<uint32_t>(trunk.size()));
  tr->set_tolerance_deg(match.tolerance_rad * kRadToDeg);
  tr->set_box_cm(match.box_cm);
  tr->set_hind_before(static_cast<uint64_t>(stats.hind_before));
  tr->set_hind_after(static_cast<uint64_t>(stats.hind_after));
  tr->set_fore_before(static_cast<uint64_t>(stats.fore_before));
  tr->set_fore_after(static_cast<uint64_t>(stats.fore_after));
  tr->set_seconds(t);
  tr->set_cache_key(tc_key);
}

// The quadrupedal extras: trunk observables, phase, fore-list reuse, the
// trunk joins at the fore RD and RLU.
void FillQuad(const QuadSpec& spec, const QuadPathResult& path_result, const QuadAnimationResult& anim_result,
              v1::QuadResult* qr) {
  const QuadPathResult* path = &path_result;
  const QuadAnimationResult* anim = &anim_result;
  const QuadAnimation& qa = anim->animation;
  v1::TrunkObservables* to = qr->mutable_trunk_observables();
  to->set_dorsoventral_deg(anim->trunk_observables.dorsoventral_deg);
  to->set_mediolateral_deg(anim->trunk_observables.mediolateral_deg);
  to->set_roll_deg(anim->trunk_observables.roll_deg);
  to->set_length_change_cm(anim->trunk_observables.length_change_cm);
  qr->set_ipsilateral_phase(qa.ipsilateral_phase);
  qr->set_memoised_lists(path->memoised_lists);
  qr->set_reused_lists(path->reused_lists);
  qr->set_pose_grid(spec.pose_grid);
  for (auto [join, to_proto] : {std::pair{&anim->trunk_joins.rd, qr->mutable_join_fore_rd()},
                                std::pair{&anim->trunk_joins.rlu, qr->mutable_join_fore_rlu()}}) {
    to_proto->set_normalised(join->normalised);
    to_proto->set_angle_deg(join->angle_deg);
    to_proto->set_lateral_cm(join->lateral_cm);
    to_proto->set_vertical_cm(join->vertical_cm);
  }
}

// Holds `key` while this job computes and stores a stage output (a no-op
// lease without a cache or single-flight).
absl::StatusOr<SingleFlight::Lease> LeaseFor(const RunOptions& o, const char* stage, const std::string& key) {
  if (!o.cache || !o.single_flight) return SingleFlight::Lease();
  absl::StatusOr<SingleFlight::Lease> lease = o.single_flight->Acquire(
      key, o.holder, [&o] { return o.control.IsCancelled(); },
      [&o, stage, &key](const std::string& other) {
        spdlog::info("waiting for job {} to compute the same {} output ({})", other, stage, key.substr(0, 12));
        if (o.on_wait) o.on_wait(stage, other);
      });
  if (!lease.ok()) return absl::CancelledError(absl::StrCat(stage, ": ", std::string(lease.status().message())));
  if (lease->waited()) {
    spdlog::info("done waiting for the {} output (read from the cache, or computed if nothing was stored)", stage);
    if (o.on_wait) o.on_wait(stage, "");
  }
  return lease;
}

// Stores a computed stage output, best effort: the job has its result either
// way, so a blob the cache refuses (over its size limit, a parent that was
// not stored, a full disk) is logged and the job goes on uncached.
void StoreStage(StageStore* cache, const char* kind, const std::string& key, const std::string& parent,
                std::string_view blob) {
  if (absl::Status s = cache->Put(kind, key, parent, blob); !s.ok()) {
    spdlog::warn("cache: {} entry {} not stored ({}); the job goes on without it", kind, key.substr(0, 12),
                 std::string(s.message()));
  }
}

// How one stage's output is kept: its stage cache kind, its blob codec and
// about how many bytes it holds in memory.
template <typename T>
struct StageCodec {
  const char* kind;
  std::function<absl::Status(std::string_view, T*)> decode;
  std::function<std::string(const T&)> encode;
  std::function<size_t(const T&)> bytes;
};

// A stage's output (shared and immutable) and whether a cache served it.
template <typename T>
struct StageOutput {
  std::shared_ptr<const T> value;
  bool cached = false;
};

// One cached stage of any job kind. The server's memory (RunOptions::memory)
// is looked at first; then, under a single-flight lease on `key`, a stage
// cache hit is decoded (an undecodable entry is dropped, with a warning, and
// recomputed) and a miss runs `compute` and stores the encoded output under
// `key` with `parent` as the entry it derives from. Whatever is read or
// computed is then kept in memory for later jobs.
template <typename T>
absl::StatusOr<StageOutput<T>> CachedStage(const RunOptions& o, const StageCodec<T>& codec, const std::string& key,
                                           const std::string& parent,
                                           const std::function<absl::Status(T*)>& compute) {
  if (o.memory) {
    if (std::shared_ptr<const T> kept = o.memory->Get<T>(key)) return StageOutput<T>{std::move(kept), true};
  }
  absl::StatusOr<SingleFlight::Lease> lease = LeaseFor(o, codec.kind, key);
  if (!lease.ok()) return lease.status();
  // A job this one waited for keeps its output in memory before it lets go
  // of the key: take it from there rather than read and decode the blob.
  if (o.memory && lease->waited()) {
    if (std::shared_ptr<const T> kept = o.memory->Get<T>(key)) return StageOutput<T>{std::move(kept), true};
  }
  auto fresh = std::make_shared<T>();
  bool cached = false;
  if (o.cache) {
    absl::StatusOr<std::optional<std::string>> blob = o.cache->Get(codec.kind, key);
    if (!blob.ok()) return blob.status();
    if (*blob) {
      if (absl::Status s = codec.decode(**blob, fresh.get()); s.ok()) {
        cached = true;
      } else {
        spdlog::warn("cache: {} entry {} undecodable ({}); recomputing", codec.kind, key.substr(0, 12),
                     std::string(s.message()));
        (void)o.cache->Erase(key);
        *fresh = T{};
      }
    }
  }
  if (!cached) {
    if (absl::Status s = compute(fresh.get()); !s.ok()) return s;
    if (o.control.IsCancelled()) return absl::CancelledError(absl::StrCat(codec.kind, ": cancelled"));
    if (o.cache) StoreStage(o.cache, codec.kind, key, parent, codec.encode(*fresh));
    if (o.control.IsCancelled()) return absl::CancelledError(absl::StrCat(codec.kind, ": cancelled"));
  }
  if (o.memory) o.memory->Put<T>(key, fresh, codec.bytes(*fresh));
  lease->Release();
  return StageOutput<T>{std::move(fresh), cached};
}

// About the memory an organized space holds (its arrays).
size_t ConstrainedSpaceBytes(const ConstrainedSpace& cs) {
  return (cs.samples.size() + cs.siblings.size() + cs.back.size() + cs.slice_start.size() + cs.slice_items.size()) *
             sizeof(uint32_t) +
         (cs.sibling_rms_rad.size() + cs.box_min_rms_rad.size()) * sizeof(float);
}

// The trunk-constrained hind and fore spaces, one stage cache entry.
struct ConstrainedPair {
  ConstrainedSpace hind, fore;
};

const StageCodec<LimbSpace> kExploreCodec{"explore", DecodeLimbSpace, EncodeLimbSpace, LimbSpaceBytes};
const StageCodec<TrunkSpace> kTrunkCodec{
    "trunk", DecodeTrunkSpace, EncodeTrunkSpace,
    [](const TrunkSpace& t) { return t.X_HF.size() * sizeof(Transform) + (t.ml_value.size() + t.dv_value.size()) * 8; }};
const StageCodec<ConstrainedPair> kTrunkConstraintCodec{
    "trunk_constraint", [](std::string_view b, ConstrainedPair* p) { return DecodeConstrainedPair(b, &p->hind, &p->fore); },
    [](const ConstrainedPair& p) { return EncodeConstrainedPair(p.hind, p.fore); },
    [](const ConstrainedPair& p) { return ConstrainedSpaceBytes(p.hind) + ConstrainedSpaceBytes(p.fore); }};

// The quadrupedal optimum: its fields in a fixed little-endian layout.
const StageCodec<OptimumReport> kQuadOptimumCodec{
    "quad_optimum",
    [](std::string_view b, OptimumReport* r) {
      constexpr size_t kSize = 2 + 2 * sizeof(double) + 2 * sizeof(int64_t);
      if (b.size() != kSize) return absl::DataLossError("quad_optimum: wrong size");
      r->computed = b[0] != 0;
      r->bound = b[1] != 0;
      std::memcpy(&r->fitness, b.data() + 2, sizeof(double));
      std::memcpy(&r->seconds, b.data() + 2 + sizeof(double), sizeof(double));
      std::memcpy(&r->pairs, b.data() + 2 + 2 * sizeof(double), sizeof(int64_t));
      std::memcpy(&r->pairs_scored, b.data() + 2 + 2 * sizeof(double) + sizeof(int64_t), sizeof(int64_t));
      return absl::OkStatus();
    },
    [](const OptimumReport& r) {
      std::string b(2 + 2 * sizeof(double) + 2 * sizeof(int64_t), '\0');
      b[0] = r.computed ? 1 : 0;
      b[1] = r.bound ? 1 : 0;
      std::memcpy(b.data() + 2, &r.fitness, sizeof(double));
      std::memcpy(b.data() + 2 + sizeof(double), &r.seconds, sizeof(double));
      std::memcpy(b.data() + 2 + 2 * sizeof(double), &r.pairs, sizeof(int64_t));
      std::memcpy(b.data() + 2 + 2 * sizeof(double) + sizeof(int64_t), &r.pairs_scored, sizeof(int64_t));
      return b;
    },
    [](const OptimumReport&) { return sizeof(OptimumReport); }};

// Organize Space's codec: a cached entry must belong to `space`.
StageCodec<ConstrainedSpace> OrganizeCodec(const LimbSpace& space) {
  return {"organize",
          [&space](std::string_view b, ConstrainedSpace* cs) {
            absl::Status d = DecodeConstrainedSpace(b, cs);
            if (d.ok() && cs->explored_count != space.size()) return absl::DataLossError("size mismatch");
            return d;
          },
          EncodeConstrainedSpace, ConstrainedSpaceBytes};
}

// One job going through its stages: the options, the thread count, the
// clock between stages and the result the stages are recorded in.
struct StageRun {
  StageRun(const RunOptions& o, v1::JobResult* r)
      : options(o), threads(o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency())),
        result(r) {}

  // Tells on_stage that `stage` starts.
  void Begin(const char* stage) const {
    if (options.on_stage) options.on_stage(stage, 0.0);
  }
  // A copy of the control whose progress names `stage` (and tells its start).
  StageControl Control(const char* stage) const {
    StageControl c = options.control;
    if (options.on_stage) {
      options.on_stage(stage, 0.0);
      c.on_progress = [cb = options.on_stage, stage](double f) { cb(stage, f); };
    }
    return c;
  }
  // Records `stage` as taking the seconds since the last one ended; returns them.
  double End(const char* stage, bool cached) {
    const double t = clock.Lap();
    AddStage(result, stage, t, cached);
    return t;
  }

  const RunOptions& options;
  const int threads;
  v1::JobResult* result;
  Stopwatch clock;
};

// Explore Space for `limb`, through the caches, into `e`; `*key` is its key.
absl::StatusOr<std::shared_ptr<const LimbSpace>> ExploreLimb(StageRun& run, const Limb& limb,
                                                             const SamplingParams& sampling, const char* stage,
                                                             v1::ExploreResult* e, std::string* key) {
  *key = ExploreKey(limb, sampling);
  run.Begin(stage);
  absl::StatusOr<StageOutput<LimbSpace>> out =
      CachedStage<LimbSpace>(run.options, kExploreCodec, *key, "", [&](LimbSpace* space) {
        return RunExploreStage(limb, sampling, run.threads, run.Control(stage), space);
      });
  if (!out.ok()) return out.status();
  const double t = run.End(stage, out->cached);
  FillExplore(limb, *out->value, t, run.threads, e);
  e->set_cache_key(*key);
  return out->value;
}

// Organize Space of `space` with `params`, through the caches, into `o`;
// `*key` is its key. A fore pair's error names the fore parameters.
absl::StatusOr<std::shared_ptr<const ConstrainedSpace>> OrganizeLimb(StageRun& run, const LimbSpace& space,
                                                                     const OrganizeParams& params,
                                                                     const std::string& explore_key,
                                                                     const char* stage, bool fore,
                                                                     v1::OrganizeResult* o, std::string* key) {
  *key = OrganizeKey(params, explore_key);
  run.Begin(stage);
  absl::StatusOr<StageOutput<ConstrainedSpace>> out =
      CachedStage<ConstrainedSpace>(run.options, OrganizeCodec(space), *key, explore_key, [&](ConstrainedSpace* cs) {
        OrganizeParams p = params;
        p.threads = run.threads;
        p.control = run.Control(stage);
        absl::Status s = OrganizeSpace(space, p, cs);
        if (!s.ok() && fore) {
          return absl::Status(s.code(), absl::StrCat("fore pair: ", std::string(s.message()),
                                                     " (the fore parameters are quad.fore.*)"));
        }
        return s;
      });
  if (!out.ok()) return out.status();
  const double t = run.End(stage, out->cached);
  FillOrganize(space, *out->value, t, o);
  o->set_cache_key(*key);
  return out->value;
}

// A quadruped's spaces (§11): both pairs explored and organized, the trunk
// space and the trunk-constrained pair, with their keys.
struct QuadSpaces {
  std::shared_ptr<const LimbSpace> space[2];  // hind, fore
  std::shared_ptr<const ConstrainedSpace> organized[2];
  std::shared_ptr<const TrunkSpace> trunk;
  std::shared_ptr<const ConstrainedPair> pruned;
  std::string explore_key[2], organize_key[2], trunk_key, trunk_constraint_key;
};

// Explore and Organize for both pairs: both explored first, then both organized.
absl::Status ExploreAndOrganizePairs(StageRun& run, const ResolvedJob& job, QuadSpaces* q) {
  const Model& model = job.model;
  const QuadSpec& spec = job.quad;
  v1::JobResult& r = *run.result;
  v1::QuadResult* qr = r.mutable_quad();
  absl::StatusOr<OrganizeParams> hind_params = ResolveOrganizeParams(model.hind, spec.sampling, spec.hind_organize);
  if (!hind_params.ok()) return hind_params.status();
  const OrganizeSpec organize_spec[2] = {spec.hind_organize, ResolveForeOrganizeSpec(spec, *hind_params)};
  const Limb* limbs[2] = {&model.hind, &*model.fore};
  const char* explore_stage[2] = {"explore", "explore_fore"};
  const char* organize_stage[2] = {"organize", "organize_fore"};
  for (int k = 0; k < 2; ++k) {
    absl::StatusOr<std::shared_ptr<const LimbSpace>> space =
        ExploreLimb(run, *limbs[k], spec.sampling, explore_stage[k],
                    k == 0 ? r.mutable_explore() : qr->mutable_fore_explore(), &q->explore_key[k]);
    if (!space.ok()) return space.status();
    q->space[k] = *std::move(space);
  }
  for (int k = 0; k < 2; ++k) {
    absl::StatusOr<OrganizeParams> params = ResolveOrganizeParams(*limbs[k], spec.sampling, organize_spec[k]);
    if (!params.ok()) return params.status();
    absl::StatusOr<std::shared_ptr<const ConstrainedSpace>> cs =
        OrganizeLimb(run, *q->space[k], *params, q->explore_key[k], organize_stage[k], k == 1,
                     k == 0 ? r.mutable_organize() : qr->mutable_fore_organize(), &q->organize_key[k]);
    if (!cs.ok()) return cs.status();
    q->organized[k] = *std::move(cs);
  }
  return absl::OkStatus();
}

// Explore Trunk Space and the trunk constraint (both cached).
absl::Status TrunkStages(StageRun& run, const ResolvedJob& job, QuadSpaces* q) {
  const QuadSpec& spec = job.quad;
  q->trunk_key =
      TrunkKey(*job.model.trunk, q->space[0]->hip_height_cm, q->space[1]->hip_height_cm, spec.trunk_sampling);
  run.Begin("explore_trunk");
  absl::StatusOr<StageOutput<TrunkSpace>> trunk =
      CachedStage<TrunkSpace>(run.options, kTrunkCodec, q->trunk_key, "", [&](TrunkSpace* t) {
        return RunExploreTrunkStage(job.model, *q->space[0], *q->space[1], spec.trunk_sampling, t,
                                    run.Control("explore_trunk"));
      });
  if (!trunk.ok()) return trunk.status();
  q->trunk = trunk->value;
  run.End("explore_trunk", trunk->cached);

  const ConstrainedSpace& hind = *q->organized[0];
  const ConstrainedSpace& fore = *q->organized[1];
  const TrunkMatch match = ResolveTrunkMatch(spec, hind, fore);
  q->trunk_constraint_key =
      TrunkConstraintKey(match, q->organize_key[0], q->organize_key[1], q->trunk_key);
  TrunkConstraintStats stats;
  run.Begin("trunk_constraint");
  absl::StatusOr<StageOutput<ConstrainedPair>> pruned = CachedStage<ConstrainedPair>(
      run.options, kTrunkConstraintCodec, q->trunk_constraint_key, q->organize_key[0], [&](ConstrainedPair* p) {
        return ApplyTrunkConstraint(*q->space[0], hind, *q->space[1], fore, *q->trunk, match, run.threads,
                                    run.Control("trunk_constraint"), &p->hind, &p->fore, &stats);
      });
  if (!pruned.ok()) return pruned.status();
  q->pruned = pruned->value;
  if (pruned->cached) {
    stats.hind_before = hind.ConstrainedCount();
    stats.fore_before = fore.ConstrainedCount();
    stats.hind_after = q->pruned->hind.ConstrainedCount();
    stats.fore_after = q->pruned->fore.ConstrainedCount();
  }
  const double t = run.End("trunk_constraint", pruned->cached);
  FillTrunkConstraint(*q->trunk, match, stats, t, q->trunk_constraint_key, run.result->mutable_quad()->mutable_trunk());
  return absl::OkStatus();
}

// The quadrupedal job (§11): the spaces (QuadSpaces, all cached), Find Quad
// Path, Animate and the exports.
absl::StatusOr<JobOutput> RunQuadJob(const ResolvedJob& job, const RunOptions& options) {
  const Model& model = job.model;
  if (!model.fore || !model.trunk) return absl::FailedPreconditionError("quad: the model is not a quadruped");
  const QuadSpec& spec = job.quad;
  JobOutput out;
  v1::JobResult& r = out.result;
  r.set_model(model.name);
  r.set_kind("quad");
  v1::QuadResult* qr = r.mutable_quad();
  StageRun run(options, &r);
  QuadSpaces q;
  if (absl::Status s = ExploreAndOrganizePairs(run, job, &q); !s.ok()) return s;
  const ConstrainedCounts counts{static_cast<double>(q.organized[0]->ConstrainedCount()),
                                 static_cast<double>(q.organized[1]->ConstrainedCount())};
  if (absl::Status s = CheckOrganizedJobLimits(job, counts); !s.ok()) return s;
  if (absl::Status s = TrunkStages(run, job, &q); !s.ok()) return s;
  const LimbSpace& hind = *q.space[0];
  const LimbSpace& fore = *q.space[1];
  const ConstrainedPair& pruned = *q.pruned;
  // Find Quad Path, reusing the fore lists of an earlier job on the same
  // trunk-constrained spaces, phase, pose grid, weights and target heights.
  const std::string list_key =
      QuadListKey(q.trunk_constraint_key, spec, spec.find_path.target_height_cm.value_or(hind.hip_height_cm),
                  spec.fore_target_height_cm.value_or(fore.hip_height_cm));
  OptimumReport bound;
  const bool exact = spec.find_path.optimizer == Optimizer::kExact;
  absl::StatusOr<QuadPathResult> path =
      exact ? RunExactQuadPathStage(hind, pruned.hind, fore, pruned.fore, *q.trunk, spec, run.threads,
                                    run.Control("find_path"), options.quad_lists, list_key, &bound)
            : RunFindQuadPathStage(hind, pruned.hind, fore, pruned.fore, *q.trunk, spec, run.threads,
                                   run.Control("find_path"), options.quad_lists, list_key);
  if (!path.ok()) return path.status();
  if (!exact && spec.find_path.report_optimum) {
    // Once per spaces, phase, pose grid, weights and targets: a study's
    // repeats and GA sweeps share it (its seconds are the search's own).
    absl::StatusOr<StageOutput<OptimumReport>> b = CachedStage<OptimumReport>(
        run.options, kQuadOptimumCodec, QuadOptimumKey(list_key, kQuadOptimumMaxHindPairs), q.trunk_constraint_key,
        [&](OptimumReport* r) -> absl::Status {
          absl::StatusOr<OptimumReport> computed =
              QuadOptimumReport(hind, pruned.hind, fore, pruned.fore, *q.trunk, spec, run.threads,
                                run.Control("find_path"), options.quad_lists, list_key);
          if (!computed.ok()) return computed.status();
          *r = *computed;
          return absl::OkStatus();
        });
    if (!b.ok()) return b.status();
    bound = *b->value;
  }
  const double t_path = run.End("find_path", false);
  // Animate.
  run.Begin("animate");
  if (options.control.IsCancelled()) return absl::CancelledError("animate: cancelled");
  absl::StatusOr<QuadAnimationResult> anim =
      RunAnimateQuadStage(model, hind, pruned.hind, fore, pruned.fore, *q.trunk, *path, spec, options.control);
  if (!anim.ok()) return anim.status();
  const QuadAnimation& qa = anim->animation;
  const Trackway pes = ComputeTrackway(qa.hind);
  const Trackway manus = ManusTrackway(qa);
  const double t_anim = run.End("animate", false);
  FillGait(model.hind, path->ga, path->hind_terms, path->bits, qa.hind, anim->hind_observables, pes, r.mutable_gait());
  r.mutable_gait()->set_find_path_seconds(t_path);
  r.mutable_gait()->set_animate_seconds(t_anim);
  FillGait(*model.fore, path->ga, path->fore_terms, path->bits, qa.fore, anim->fore_observables, manus,
           qr->mutable_fore_gait());
  FillOptimum(bound, r.mutable_gait());
  FillOptimum(bound, qr->mutable_fore_gait());
  FillQuad(spec, *path, *anim, qr);

  const std::string title = absl::StrCat(model.display_name.empty() ? model.name : model.display_name, ", quadrupedal walk");
  const PosedSkeleton skeleton = QuadPosedSkeleton(model.hind, *model.fore, qa.Frames(), qa.track);
  CsvExport csv = QuadAnimationCsv(model.hind, *model.fore, qa.Frames(), qa.track, job.cycle_seconds);
  const OpenSimGait osim = QuadOpenSimGait(model.name, model.hind, *model.fore, qa.Frames(), job.cycle_seconds);
  out.exports = {
      {"animation.json", AnimationJson(model.name, "quad", job.cycle_seconds, qa.track)},
      {"animation.csv", std::move(csv.data)},
      {"animation_columns.csv", std::move(csv.columns)},
      {"animation.bvh", SkeletonBvh(skeleton, job.cycle_seconds)},
      {"animation.glb", SkeletonGlb(skeleton, job.cycle_seconds, title)},
      {"animation.osim", OpenSimModelXml(osim)},
      {"animation.mot", OpenSimMotion(osim)},
      {"animation.trc", OpenSimMarkersTrc(osim)},
      {"key_poses.svg", SkeletonKeyPosesSvg(absl::StrCat(title, ": key poses"), qa.track)},
      {"trackway.svg", QuadTrackwaySvg(absl::StrCat(title, ": trackway"), pes, manus)},
      {"convergence.svg", ConvergenceSvg(absl::StrCat(title, ": GA convergence"), path->ga.trace)},
      {"space.svg", SpaceSvg(absl::StrCat(title, ": hind constrained LROM space"), hind, pruned.hind)},
      {"space_fore.svg", SpaceSvg(absl::StrCat(title, ": fore constrained LROM space"), fore, pruned.fore)},
  };
  for (const auto& [name, text] : out.exports) r.add_exports(name);
  run.End("export", false);
  return out;
}

// The bipedal job: Explore and Organize (cached), Find Path, the optional
// refinement, Animate and the exports.
absl::StatusOr<JobOutput> RunBipedJob(const ResolvedJob& job, const RunOptions& options) {
  absl::StatusOr<const Limb*> limb_or = job.model.GetLimb(job.limb);
  if (!limb_or.ok()) return limb_or.status();
  const Limb& limb = **limb_or;
  JobOutput out;
  v1::JobResult& r = out.result;
  r.set_model(job.model.name);
  r.set_limb(std::string(LimbKindName(job.limb)));
  r.set_kind("biped");
  StageRun run(options, &r);
  const int threads = run.threads;

  std::string explore_key, organize_key;
  absl::StatusOr<std::shared_ptr<const LimbSpace>> explored =
      ExploreLimb(run, limb, job.sampling, "explore", r.mutable_explore(), &explore_key);
  if (!explored.ok()) return explored.status();
  if (job.explore_only) return out;
  absl::StatusOr<OrganizeParams> organize = ResolveOrganizeParams(limb, job.sampling, job.biped.organize);
  if (!organize.ok()) return organize.status();
  absl::StatusOr<std::shared_ptr<const ConstrainedSpace>> organized =
      OrganizeLimb(run, **explored, *organize, explore_key, "organize", false, r.mutable_organize(), &organize_key);
  if (!organized.ok()) return organized.status();
  std::shared_ptr<const LimbSpace> space_ptr = *std::move(explored);
  std::shared_ptr<const ConstrainedSpace> cs_ptr = *std::move(organized);
  const ConstrainedCounts counts{static_cast<double>(cs_ptr->ConstrainedCount()), 0};
  if (absl::Status s = CheckOrganizedJobLimits(job, counts); !s.ok()) return s;

  absl::StatusOr<PathResult> path = RunFindPathStage(*space_ptr, *cs_ptr, job.biped.find_path, run.Control("find_path"));
  if (!path.ok()) return path.status();
  const double t_path = run.End("find_path", false);
  // Refinement (server/spec/job_options.h): a no-op unless the spec asks. It
  // replaces the spaces, so it works on copies of the shared ones.
  if (job.refine) {
    auto refined_space = std::make_shared<LimbSpace>(*space_ptr);
    auto refined_cs = std::make_shared<ConstrainedSpace>(*cs_ptr);
    if (absl::Status s = RunRefineStage(job, limb, *organize, threads, run.Control("refine"), refined_space.get(),
                                        refined_cs.get(), &*path, &r);
        !s.ok()) {
      return s;
    }
    space_ptr = std::move(refined_space);
    cs_ptr = std::move(refined_cs);
    run.clock.Lap();
  }
  const LimbSpace& space = *space_ptr;
  const ConstrainedSpace& cs = *cs_ptr;

  run.Begin("animate");
  if (options.control.IsCancelled()) return absl::CancelledError("animate: cancelled");
  absl::StatusOr<AnimationResult> anim = RunAnimateStage(limb, space, cs, *path, job.biped.animate, options.control);
  if (!anim.ok()) return anim.status();
  const Trackway tw = ComputeTrackway(anim->animation);
  const double t_anim = run.End("animate", false);
  FillGait(limb, path->ga, path->terms, path->bits_rd + path->bits_rlu, anim->animation, anim->observables, tw,
           r.mutable_gait());
  FillOptimum(path->optimum, r.mutable_gait());
  r.mutable_gait()->set_find_path_seconds(t_path);
  r.mutable_gait()->set_animate_seconds(t_anim);

  const std::string title = absl::StrCat(job.model.display_name.empty() ? job.model.name : job.model.display_name, ", ",
                                         std::string(LimbKindName(job.limb)), " limbs");
  const PosedSkeleton skeleton = BipedPosedSkeleton(limb, anim->animation);
  CsvExport csv = AnimationCsv(limb, anim->animation, job.cycle_seconds);
  const OpenSimGait osim = BipedOpenSimGait(job.model.name, limb, anim->animation, job.cycle_seconds);
  out.exports = {
      {"animation.csv", std::move(csv.data)},
      {"animation_columns.csv", std::move(csv.columns)},
      {"animation.json", AnimationJson(job.model.name, "biped", job.cycle_seconds,
                                       BipedSkeletonTrack(limb, anim->animation))},
      {"animation.bvh", SkeletonBvh(skeleton, job.cycle_seconds)},
      {"animation.glb", SkeletonGlb(skeleton, job.cycle_seconds, title)},
      {"animation.osim", OpenSimModelXml(osim)},
      {"animation.mot", OpenSimMotion(osim)},
      {"animation.trc", OpenSimMarkersTrc(osim)},
      {"key_poses.svg", KeyPosesSvg(absl::StrCat(title, ": key poses"), anim->animation)},
      {"trackway.svg", TrackwaySvg(absl::StrCat(title, ": trackway"), tw, job.limb == LimbKind::kFore)},
      {"convergence.svg", ConvergenceSvg(absl::StrCat(title, ": GA convergence"), path->ga.trace)},
      {"space.svg", SpaceSvg(absl::StrCat(title, ": constrained LROM space"), space, cs)},
  };
  for (const auto& [name, text] : out.exports) r.add_exports(name);
  run.End("export", false);
  return out;
}

absl::StatusOr<JobOutput> RunStages(const ResolvedJob& job, const RunOptions& options) {
  return job.is_quad ? RunQuadJob(job, options) : RunBipedJob(job, options);
}

}  // namespace

absl::StatusOr<JobOutput> RunJob(const ResolvedJob& job, const RunOptions& options) {
  const absl::Time started = absl::Now();
  absl::StatusOr<JobOutput> out = RunStages(job, options);
  const int threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
  if (out.ok()) AttachProvenance(job, {threads, options.executor, started, absl::Now()}, &*out);
  return out;
}

}  // namespace gaga
