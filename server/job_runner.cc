#include "server/job_runner.h"

#include <chrono>
#include <thread>

#include "absl/strings/str_cat.h"
#include "core/export.h"
#include "core/pipeline.h"
#include "core/stage_keys.h"
#include "server/single_flight.h"
#include "spdlog/spdlog.h"
#include "storage/space_codec.h"
#include "storage/stage_cache.h"

namespace gaga {
namespace {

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

void FillGait(const Limb& limb, const PathResult& path, const AnimationResult& anim, const Trackway& tw,
              v1::GaitResult* g) {
  g->set_fitness(path.ga.best_fitness);
  v1::ErrorTerms* e = g->mutable_error_terms();
  e->set_pitch(path.terms.pitch);
  e->set_yaw(path.terms.yaw);
  e->set_roll(path.terms.roll);
  e->set_vertical(path.terms.vertical);
  e->set_lateral(path.terms.lateral);
  e->set_fdof(path.terms.fdof);
  e->set_total(path.terms.Total());
  const GaitObservables& ob = anim.observables;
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
  const GaitAnimation& a = anim.animation;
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
  for (size_t i = 0; i < path.ga.trace.iteration.size(); ++i) {
    c->add_iteration(static_cast<uint32_t>(path.ga.trace.iteration[i]));
    c->add_best_fitness(path.ga.trace.best[i]);
    c->add_mean_fitness(path.ga.trace.mean[i]);
  }
  g->set_candidate_bits(static_cast<uint32_t>(path.bits_rd + path.bits_rlu));
  g->set_evaluations(static_cast<uint64_t>(path.ga.evaluations));
  g->set_best_iteration(static_cast<uint32_t>(path.ga.best_iteration));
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

}  // namespace

absl::StatusOr<JobOutput> RunJob(const ResolvedJob& job, const RunOptions& options) {
  absl::StatusOr<const Limb*> limb_or = job.model.GetLimb(job.limb);
  if (!limb_or.ok()) return limb_or.status();
  const Limb& limb = **limb_or;
  const int threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
  JobOutput out;
  v1::JobResult& r = out.result;
  r.set_model(job.model.name);
  r.set_limb(std::string(LimbKindName(job.limb)));
  Stopwatch clock;
  // A copy of the control per stage whose progress names the stage.
  auto stage_control = [&](const char* stage) {
    StageControl c = options.control;
    if (options.on_stage) {
      options.on_stage(stage, 0.0);
      c.on_progress = [cb = options.on_stage, stage](double f) { cb(stage, f); };
    }
    return c;
  };

  // Explore Space, through the cache when there is one.
  LimbSpace space;
  const std::string explore_key = Sha256Hex(CanonicalExploreInputs(limb, job.sampling));
  bool explore_cached = false;
  if (options.on_stage) options.on_stage("explore", 0.0);
  absl::StatusOr<SingleFlight::Lease> explore_lease = LeaseFor(options, "explore", explore_key);
  if (!explore_lease.ok()) return explore_lease.status();
  if (options.cache) {
    absl::StatusOr<std::optional<std::string>> blob = options.cache->Get("explore", explore_key);
    if (!blob.ok()) return blob.status();
    if (*blob) {
      if (absl::Status s = DecodeLimbSpace(**blob, &space); s.ok()) {
        explore_cached = true;
      } else {
        spdlog::warn("cache: explore entry {} undecodable ({}); recomputing", explore_key.substr(0, 12), std::string(s.message()));
        (void)options.cache->Erase(explore_key);
      }
    }
  }
  if (!explore_cached) {
    if (absl::Status s = RunExploreStage(limb, job.sampling, threads, stage_control("explore"), &space); !s.ok()) {
      return s;
    }
    if (options.control.IsCancelled()) return absl::CancelledError("explore: cancelled");
    if (options.cache) {
      if (absl::Status s = options.cache->Put("explore", explore_key, "", EncodeLimbSpace(space)); !s.ok()) return s;
    }
    if (options.control.IsCancelled()) return absl::CancelledError("explore: cancelled");
  }
  explore_lease->Release();
  const double t_explore = clock.Lap();
  FillExplore(limb, space, t_explore, threads, r.mutable_explore());
  r.mutable_explore()->set_cache_key(explore_key);
  AddStage(&r, "explore", t_explore, explore_cached);
  if (job.explore_only) return out;

  // Organize Space, keyed by its resolved parameters and the explore key.
  ConstrainedSpace cs;
  absl::StatusOr<OrganizeParams> organize = ResolveOrganizeParams(limb, job.sampling, job.biped.organize);
  if (!organize.ok()) return organize.status();
  const std::string organize_key = Sha256Hex(CanonicalOrganizeInputs(*organize, explore_key));
  bool organize_cached = false;
  if (options.on_stage) options.on_stage("organize", 0.0);
  absl::StatusOr<SingleFlight::Lease> organize_lease = LeaseFor(options, "organize", organize_key);
  if (!organize_lease.ok()) return organize_lease.status();
  if (options.cache) {
    absl::StatusOr<std::optional<std::string>> blob = options.cache->Get("organize", organize_key);
    if (!blob.ok()) return blob.status();
    if (*blob) {
      if (absl::Status s = DecodeConstrainedSpace(**blob, &cs); s.ok() && cs.explored_count == space.size()) {
        organize_cached = true;
      } else {
        spdlog::warn("cache: organize entry {} undecodable; recomputing", organize_key.substr(0, 12));
        (void)options.cache->Erase(organize_key);
      }
    }
  }
  if (!organize_cached) {
    OrganizeParams p = *organize;
    p.threads = threads;
    p.control = stage_control("organize");
    if (absl::Status s = OrganizeSpace(space, p, &cs); !s.ok()) return s;
    if (options.cache) {
      if (absl::Status s = options.cache->Put("organize", organize_key, explore_key, EncodeConstrainedSpace(cs));
          !s.ok()) {
        return s;
      }
    }
  }
  organize_lease->Release();
  const double t_organize = clock.Lap();
  FillOrganize(space, cs, t_organize, r.mutable_organize());
  r.mutable_organize()->set_cache_key(organize_key);
  AddStage(&r, "organize", t_organize, organize_cached);

  absl::StatusOr<PathResult> path = RunFindPathStage(space, cs, job.biped.find_path, stage_control("find_path"));
  if (!path.ok()) return path.status();
  const double t_path = clock.Lap();
  AddStage(&r, "find_path", t_path, false);

  if (options.on_stage) options.on_stage("animate", 0.0);
  if (options.control.IsCancelled()) return absl::CancelledError("animate: cancelled");
  absl::StatusOr<AnimationResult> anim = RunAnimateStage(limb, space, cs, *path, job.biped.animate);
  if (!anim.ok()) return anim.status();
  const Trackway tw = ComputeTrackway(anim->animation);
  const double t_anim = clock.Lap();
  AddStage(&r, "animate", t_anim, false);
  FillGait(limb, *path, *anim, tw, r.mutable_gait());
  r.mutable_gait()->set_find_path_seconds(t_path);
  r.mutable_gait()->set_animate_seconds(t_anim);

  const std::string title = absl::StrCat(job.model.display_name.empty() ? job.model.name : job.model.display_name, ", ",
                                         std::string(LimbKindName(job.limb)), " limbs");
  out.exports = {
      {"animation.csv", AnimationCsv(limb, anim->animation)},
      {"animation.json", AnimationJson(job.model.name, "biped", job.cycle_seconds,
                                       BipedSkeletonTrack(limb, anim->animation))},
      {"animation.bvh", AnimationBvh(limb, anim->animation, job.cycle_seconds)},
      {"key_poses.svg", KeyPosesSvg(absl::StrCat(title, ": key poses"), anim->animation)},
      {"trackway.svg", TrackwaySvg(absl::StrCat(title, ": trackway"), tw, job.limb == LimbKind::kFore)},
      {"convergence.svg", ConvergenceSvg(absl::StrCat(title, ": GA convergence"), path->ga.trace)},
      {"space.svg", SpaceSvg(absl::StrCat(title, ": constrained LROM space"), space, cs)},
  };
  for (const auto& [name, text] : out.exports) r.add_exports(name);
  AddStage(&r, "export", clock.Lap(), false);
  return out;
}

}  // namespace gaga
