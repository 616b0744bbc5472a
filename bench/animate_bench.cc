// Animate Path benchmark: for each built-in model and limb, the exact
// optimum's walk (explored and organized at the defaults) reconstructed
// `--repeats` times on 1 thread: cycles per second and a digest of the cycle
// (every per-frame array and bound figure, FNV-1a over their bits), so a
// faster reconstruction can be checked to give the same cycle. In the same
// run, the IK's inner loop: one numeric Jacobian (the chain at the values and
// once per FDOF moved) through LimbChain against ChainTransform from scratch,
// whose results must be equal bit for bit.
//
//   animate_bench                      # every model, hind and fore
//   animate_bench --repeats 5 dog      # only these models
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "core/exact.h"
#include "core/pipeline.h"

namespace {

using namespace gaga;

uint64_t CycleDigest(const GaitAnimation& a) {
  bench::Fnv h;
  for (const std::vector<double>* v : {&a.root_position_cm, &a.root_angles_rad, &a.right_values, &a.left_values,
                                       &a.right_joints_cm, &a.left_joints_cm}) {
    h.Add(static_cast<uint64_t>(v->size()));
    for (double x : *v) h.Add(x);
  }
  for (const std::vector<uint8_t>* v : {&a.right_stance, &a.left_stance, &a.body_off_key}) {
    for (uint8_t x : *v) h.Add(static_cast<uint64_t>(x));
  }
  for (double x : {a.max_dual_support_mismatch_cm, a.max_stance_slip_cm, a.mid_swing_ik_error_cm,
                   a.min_foot_height_cm, a.max_frame_step_ratio, a.max_swing_tracking_error_cm,
                   a.max_dual_support_body_shift_cm}) {
    h.Add(x);
  }
  return h.h;
}

bool Same(const Transform& a, const Transform& b) {
  return a.R.m == b.R.m && a.p.x == b.p.x && a.p.y == b.p.y && a.p.z == b.p.z;
}

// Jacobians per second through LimbChain and through ChainTransform at the
// cycle's frames' right-limb values; false if any transform differs.
bool JacobianRates(const Limb& limb, const GaitAnimation& a, double* chain_rate, double* plain_rate) {
  const LimbChain chain(limb);
  const int nf = a.fdofs;
  constexpr double kStep = 1e-5;
  ChainScratch scratch;
  std::vector<double> v(nf);
  bool same = true;
  double sink = 0;
  const int rounds = 20;
  const double t0 = bench::Now();
  for (int r = 0; r < rounds; ++r) {
    for (int f = 0; f < a.frames; ++f) {
      std::copy_n(a.right_values.begin() + static_cast<size_t>(f) * nf, nf, v.begin());
      sink += chain.Evaluate(v, &scratch).p.x;
      for (int k = 0; k < nf; ++k) sink += chain.EvaluateWith(&scratch, k, v[k] + kStep).p.x;
    }
  }
  const double t1 = bench::Now();
  for (int r = 0; r < rounds; ++r) {
    for (int f = 0; f < a.frames; ++f) {
      std::copy_n(a.right_values.begin() + static_cast<size_t>(f) * nf, nf, v.begin());
      sink -= ChainTransform(limb, v).p.x;
      for (int k = 0; k < nf; ++k) {
        const double kept = v[k];
        v[k] += kStep;
        sink -= ChainTransform(limb, v).p.x;
        v[k] = kept;
      }
    }
  }
  const double t2 = bench::Now();
  for (int f = 0; f < a.frames && same; ++f) {  // the check, untimed: every column, every component
    std::copy_n(a.right_values.begin() + static_cast<size_t>(f) * nf, nf, v.begin());
    same = Same(chain.Evaluate(v, &scratch), ChainTransform(limb, v));
    for (int k = 0; k < nf && same; ++k) {
      std::vector<double> w = v;
      w[k] += kStep;
      same = Same(chain.EvaluateWith(&scratch, k, v[k] + kStep), ChainTransform(limb, w));
    }
  }
  const double n = static_cast<double>(rounds) * a.frames;
  *chain_rate = n / (t1 - t0);
  *plain_rate = n / (t2 - t1);
  return same && sink == sink;
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 3;
  std::vector<std::string> models;
  for (int k = 1; k < argc; ++k) {
    const std::string arg = argv[k];
    if (arg == "--repeats" && k + 1 < argc) {
      repeats = std::max(1, std::atoi(argv[++k]));
    } else {
      models.push_back(arg);
    }
  }
  if (models.empty()) models = {"dog", "reptile", "apatosaurus", "triceratops", "tyrannosaurus"};
  std::printf("Animate Path on the exact optimum's pair, defaults (5 deg, 50 boxes, 100 frames; the reptile at 0.3 hip heights), 1 thread, best of %d\n",
              repeats);
  std::printf("  %-22s %9s %10s %18s %16s %10s\n", "model, limb", "cycles/s", "s/cycle", "digest",
              "Jacobians/s", "vs plain");
  for (const std::string& name : models) {
    const absl::StatusOr<Model> model = LoadModel(name);
    bench::CheckOrExit(model.status());
    for (LimbKind kind : {LimbKind::kHind, LimbKind::kFore}) {
      const absl::StatusOr<const Limb*> limb = model->GetLimb(kind);
      if (!limb.ok()) continue;
      LimbSpace space;
      ConstrainedSpace cs;
      bench::CheckOrExit(RunExploreStage(**limb, {}, 2, {}, &space));
      OrganizeSpec organize;
      organize.step_length_hip_heights = bench::StudyStepHipHeights(name);
      bench::CheckOrExit(RunOrganizeStage(**limb, space, organize, 2, {}, &cs));
      const absl::StatusOr<BipedProblem> problem = BipedProblem::Build(space, cs, {}, space.hip_height_cm);
      bench::CheckOrExit(problem.status());
      const absl::StatusOr<BipedOptimum> best = SolveBipedExact(*problem);
      bench::CheckOrExit(best.status());
      PathResult path;
      path.pair = best->pair;
      double fastest = 1e300;
      uint64_t digest = 0;
      GaitAnimation kept;
      for (int r = 0; r < repeats; ++r) {
        const double t0 = bench::Now();
        absl::StatusOr<AnimationResult> anim = RunAnimateStage(**limb, space, cs, path, {});
        const double s = bench::Now() - t0;
        bench::CheckOrExit(anim.status());
        const uint64_t d = CycleDigest(anim->animation);
        if (r > 0 && d != digest) {
          std::fprintf(stderr, "%s: the cycle differs between repeats\n", name.c_str());
          return 1;
        }
        digest = d;
        fastest = std::min(fastest, s);
        kept = std::move(anim->animation);
      }
      double chain_rate = 0, plain_rate = 0;
      if (!JacobianRates(**limb, kept, &chain_rate, &plain_rate)) {
        std::fprintf(stderr, "%s: LimbChain differs from ChainTransform\n", name.c_str());
        return 1;
      }
      const std::string label = name + ", " + std::string(LimbKindName(kind));
      std::printf("  %-22s %9.1f %10.4f  %016llx %16.0f %9.2fx\n", label.c_str(), 1 / fastest, fastest,
                  static_cast<unsigned long long>(digest), chain_rate, chain_rate / plain_rate);
    }
  }
  return 0;
}
