#include "core/animate.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <numbers>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace gaga {
namespace {

// Rotation vector (axis * angle) of a rotation matrix: the log map.
Vec3 RotationVector(const Mat3& R) {
  const double c = std::clamp((R(0, 0) + R(1, 1) + R(2, 2) - 1.0) / 2.0, -1.0, 1.0);
  const double angle = std::acos(c);
  const Vec3 w{R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1)};
  const double s = std::sin(angle);
  if (s < 1e-7) return 0.5 * w;  // small angle (a half turn never occurs between nearby poses)
  return (angle / (2.0 * s)) * w;
}

// Solves the n x n system A x = b in place (n <= 6) by Gaussian elimination
// with partial pivoting; A is row-major.
void SolveDense(int n, double* A, double* b) {
  for (int c = 0; c < n; ++c) {
    int p = c;
    for (int r = c + 1; r < n; ++r)
      if (std::fabs(A[r * n + c]) > std::fabs(A[p * n + c])) p = r;
    if (p != c) {
      for (int k = 0; k < n; ++k) std::swap(A[c * n + k], A[p * n + k]);
      std::swap(b[c], b[p]);
    }
    const double d = A[c * n + c];
    if (std::fabs(d) < 1e-300) continue;
    for (int r = c + 1; r < n; ++r) {
      const double f = A[r * n + c] / d;
      for (int k = c; k < n; ++k) A[r * n + k] -= f * A[c * n + k];
      b[r] -= f * b[c];
    }
  }
  for (int r = n - 1; r >= 0; --r) {
    double s = b[r];
    for (int k = r + 1; k < n; ++k) s -= A[r * n + k] * b[k];
    const double d = A[r * n + r];
    b[r] = std::fabs(d) < 1e-300 ? 0.0 : s / d;
  }
}

struct Quat {
  double w, x, y, z;
};

Quat ToQuat(const Mat3& R) {
  Quat q;
  const double tr = R(0, 0) + R(1, 1) + R(2, 2);
  if (tr > 0) {
    const double s = std::sqrt(tr + 1.0) * 2;
    q = {0.25 * s, (R(2, 1) - R(1, 2)) / s, (R(0, 2) - R(2, 0)) / s, (R(1, 0) - R(0, 1)) / s};
  } else if (R(0, 0) > R(1, 1) && R(0, 0) > R(2, 2)) {
    const double s = std::sqrt(1.0 + R(0, 0) - R(1, 1) - R(2, 2)) * 2;
    q = {(R(2, 1) - R(1, 2)) / s, 0.25 * s, (R(0, 1) + R(1, 0)) / s, (R(0, 2) + R(2, 0)) / s};
  } else if (R(1, 1) > R(2, 2)) {
    const double s = std::sqrt(1.0 + R(1, 1) - R(0, 0) - R(2, 2)) * 2;
    q = {(R(0, 2) - R(2, 0)) / s, (R(0, 1) + R(1, 0)) / s, 0.25 * s, (R(1, 2) + R(2, 1)) / s};
  } else {
    const double s = std::sqrt(1.0 + R(2, 2) - R(0, 0) - R(1, 1)) * 2;
    q = {(R(1, 0) - R(0, 1)) / s, (R(0, 2) + R(2, 0)) / s, (R(1, 2) + R(2, 1)) / s, 0.25 * s};
  }
  return q;
}

Mat3 FromQuat(Quat q) {
  const double n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  q = {q.w / n, q.x / n, q.y / n, q.z / n};
  const double w = q.w, x = q.x, y = q.y, z = q.z;
  return {{1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),  //
           2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),  //
           2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)}};
}

// Blend of two nearby poses: lerp of positions, normalised lerp of rotations.
Transform Blend(const Transform& a, const Transform& b, double w_b) {
  Quat qa = ToQuat(a.R), qb = ToQuat(b.R);
  if (qa.w * qb.w + qa.x * qb.x + qa.y * qb.y + qa.z * qb.z < 0) qb = {-qb.w, -qb.x, -qb.y, -qb.z};
  const double wa = 1 - w_b;
  const Quat q{wa * qa.w + w_b * qb.w, wa * qa.x + w_b * qb.x, wa * qa.y + w_b * qb.y, wa * qa.z + w_b * qb.z};
  return {FromQuat(q), wa * a.p + w_b * b.p};
}

// The mirror across the sagittal plane x = 0 of a world pose.
Transform MirrorWorld(const Transform& X) {
  const Mat3 S{{-1, 0, 0, 0, 1, 0, 0, 0, 1}};
  return {S * X.R * S, S * X.p};
}

// Periodic Catmull-Rom curve through keys (times ascending in [0, 1)).
class CyclicCurves {
 public:
  CyclicCurves(std::vector<double> times, std::vector<double> values, int dims)
      : t_(std::move(times)), v_(std::move(values)), dims_(dims) {}

  void Evaluate(double t, std::span<double> out) const {
    const int k = static_cast<int>(t_.size());
    t -= std::floor(t);
    int i = k - 1;
    for (int j = 0; j < k - 1; ++j) {
      if (t >= t_[j] && t < t_[j + 1]) {
        i = j;
        break;
      }
    }
    if (t < t_[0]) i = k - 1;
    auto T = [&](int j) {  // key time, unwrapped around segment i
      const int m = ((j % k) + k) % k;
      return t_[m] + std::floor(static_cast<double>(j) / k);
    };
    const double t0 = T(i), t1 = T(i + 1);
    double tt = t;
    if (tt < t0) tt += 1.0;
    const double h = t1 - t0, s = (tt - t0) / h;
    const double h00 = 2 * s * s * s - 3 * s * s + 1, h10 = s * s * s - 2 * s * s + s;
    const double h01 = -2 * s * s * s + 3 * s * s, h11 = s * s * s - s * s;
    for (int d = 0; d < dims_; ++d) {
      auto V = [&](int j) { return v_[(((j % k) + k) % k) * dims_ + d]; };
      const double m0 = (V(i + 1) - V(i - 1)) / (T(i + 1) - T(i - 1));
      const double m1 = (V(i + 2) - V(i)) / (T(i + 2) - T(i));
      out[d] = std::clamp(h00 * V(i) + h10 * h * m0 + h01 * V(i + 1) + h11 * h * m1, -1.0, 1.0);
    }
  }

 private:
  std::vector<double> t_, v_;
  int dims_;
};

// Event times are compared with a tolerance: beta - 0.5 is not exact in
// binary, and a frame that falls on an event must be classified the same way
// for both limbs (the left replays the right half a cycle later).
constexpr double kEventTol = 1e-9;

// What every limb's reconstruction shares (see GaitAnimation).
struct CycleContext {
  const CyclicCurves* curves;            // the right limb's key curves
  const std::vector<Transform>* body;    // (frames) X_WB
  // (frames) 1 where the stance feet are held on their prints by IK: dual
  // support, and single-support frames whose body was moved off the stance
  // limb's key curve (SmoothBodyShift); 0 where the key curve itself holds it.
  const std::vector<uint8_t>* dual;
  const StageControl* control;
  int frames, fdofs, joints;
  double beta, stride_cm, step_height_cm;
  double orientation_weight_cm;          // of the stance IK's rotation error
};

// One limb: its root frame in the body frame, its touchdown time (0 right,
// 0.5 left: the left replays the right's curves half a stride later), its
// touchdown print this cycle, and where its frames go.
struct LimbCycle {
  const LimbChain* chain;
  Transform R_B_root;
  double touchdown;
  Transform print;
  std::vector<double>* values;     // (frames x fdofs)
  std::vector<double>* joints_cm;  // (frames x joints x 3)
  std::vector<uint8_t>* stance;    // (frames)
};

double SolveIk(const LimbChain& chain, const Transform& X_WR, const Transform& target, double orientation_weight_cm,
               int max_iterations, bool release_bounds, std::span<double> values);

// Stance IK: the full pose of the foot on its print, then the position
// alone when the full pose is out of reach, then (still off the print) the
// position with FDOFs released from the bounds they stalled at. Returns the
// position error (cm).
double HoldOnPrint(const LimbChain& chain, const Transform& root, const Transform& print, double orientation_weight_cm,
                   std::span<double> v) {
  SolveIk(chain, root, print, orientation_weight_cm, 50, false, v);
  double err = Norm((root * chain.Evaluate(v)).p - print.p);
  if (err > kGroundToleranceCm) err = SolveIk(chain, root, print, 0.0, 50, false, v);
  if (err > kGroundToleranceCm) {
    std::vector<double> w(v.begin(), v.end());
    const double released = SolveIk(chain, root, print, 0.0, 50, true, w);
    if (released < err) {
      std::copy(w.begin(), w.end(), v.begin());
      err = released;
    }
  }
  return err;
}

// The limb's FDOF values, joint positions and stance flags for every frame on
// the given bodies; returns the largest swing tracking residual (cm). Frames
// are solved in time order from the touchdown so that each seed continues the
// previous frame's solution.
absl::StatusOr<double> ReconstructLimb(const CycleContext& c, const LimbCycle& L) {
  const int F = c.frames, nf = c.fdofs, nj = c.joints;
  int f0 = 0;
  while (f0 < F && static_cast<double>(f0) / F < L.touchdown - kEventTol) ++f0;
  std::vector<double> v(nf), key(nf), delta(nf, 0.0);
  double max_tracking = 0;
  for (int k = 0; k < F; ++k) {
    if (c.control->IsCancelled()) return absl::CancelledError("animate: cancelled");
    const int f = (f0 + k) % F;
    const double t = static_cast<double>(f) / F;
    const double u = std::max(0.0, t - L.touchdown < -kEventTol ? t - L.touchdown + 1 : t - L.touchdown);
    const bool stance = u <= c.beta + kEventTol;
    c.curves->Evaluate(u, key);
    const Transform root = (*c.body)[f] * L.R_B_root;
    Transform print = L.print;  // the print the foot is on, or lifted from
    if (t < L.touchdown - kEventTol) print.p.z -= c.stride_cm;
    const bool single = stance && !(*c.dual)[f];
    if (single) {
      v = key;  // the body came from this foot on its print
    } else {
      for (int i = 0; i < nf; ++i) v[i] = std::clamp(key[i] + delta[i], -1.0, 1.0);
      if (stance) {
        HoldOnPrint(*L.chain, root, print, c.orientation_weight_cm, v);
      } else {
        const double s = (u - c.beta) / (1 - c.beta);
        Transform target = print;
        target.p.z += c.stride_cm * 0.5 * (1 - std::cos(std::numbers::pi * s));
        target.p.y += c.step_height_cm * std::sin(std::numbers::pi * s);
        double miss = SolveIk(*L.chain, root, target, 0.0, 50, false, v);
        // Out of reach below the ground: the nearest reachable point of the
        // path is under it, so aim higher (trading forward accuracy for
        // clearance) until the foot is above the ground, a few times at most.
        Transform aim = target;
        for (int retry = 0; retry < 6; ++retry) {
          const double y = (root * L.chain->Evaluate(v)).p.y;
          if (y >= print.p.y) break;
          aim.p.y += 2 * (print.p.y - y) + kGroundToleranceCm;
          SolveIk(*L.chain, root, aim, 0.0, 50, false, v);
          miss = Norm((root * L.chain->Evaluate(v)).p - target.p);
        }
        // Still under it: the clamp may have stalled the search at a bound.
        if (const double y = (root * L.chain->Evaluate(v)).p.y; y < print.p.y) {
          std::vector<double> w(v.begin(), v.end());
          SolveIk(*L.chain, root, aim, 0.0, 50, true, w);
          if ((root * L.chain->Evaluate(w)).p.y > y) {
            std::copy(w.begin(), w.end(), v.begin());
            miss = Norm((root * L.chain->Evaluate(v)).p - target.p);
          }
        }
        max_tracking = std::max(max_tracking, miss);
      }
    }
    for (int i = 0; i < nf; ++i) delta[i] = single ? 0.0 : v[i] - key[i];
    std::copy(v.begin(), v.end(), L.values->begin() + static_cast<size_t>(f) * nf);
    const std::vector<Transform> joints = JointWorldPoses(L.chain->limb(), v, root);
    for (int j = 0; j < nj; ++j) {
      for (int d = 0; d < 3; ++d) (*L.joints_cm)[(static_cast<size_t>(f) * nj + j) * 3 + d] = joints[j].p[d];
    }
    (*L.stance)[f] = stance && Norm(joints.back().p - print.p) <= kStanceSlipBoundCm;
  }
  return max_tracking;
}

// Dual support where a foot cannot reach its print from the blended body:
// moves the body (translation only) by damped Gauss-Newton on the two feet's
// position errors after HoldOnPrint, so that both reach their prints where
// the ranges allow. Updates body, vr and vl; returns the shift (cm).
double SettleDualSupport(const LimbChain& right, const LimbChain& left, const Transform& R_BR, const Transform& R_BL,
                         const Transform& print_r, const Transform& print_l, double orientation_weight_cm,
                         Transform* body, std::vector<double>* vr, std::vector<double>* vl) {
  const Vec3 start = body->p;
  auto residual = [&](const Vec3& p, std::vector<double>& wr, std::vector<double>& wl, std::array<double, 6>& e) {
    Transform b = *body;
    b.p = p;
    HoldOnPrint(right, b * R_BR, print_r, orientation_weight_cm, wr);
    HoldOnPrint(left, b * R_BL, print_l, orientation_weight_cm, wl);
    const Vec3 dr = print_r.p - (b * R_BR * right.Evaluate(wr)).p;
    const Vec3 dl = print_l.p - (b * R_BL * left.Evaluate(wl)).p;
    e = {dr.x, dr.y, dr.z, dl.x, dl.y, dl.z};
    double n = 0;
    for (double x : e) n += x * x;
    return std::sqrt(n);
  };
  std::array<double, 6> e{}, e2{};
  double err = residual(body->p, *vr, *vl, e);
  constexpr double kStepCm = 0.05;
  for (int it = 0; it < 8 && err > 0.1 * kGroundToleranceCm; ++it) {
    double J[6][3];
    // Central differences: the mirrored dual support then takes the mirrored
    // steps, so the left limb stays the right one's mirror image.
    for (int k = 0; k < 3; ++k) {
      Vec3 p = body->p, q = body->p;
      p[k] += kStepCm;
      q[k] -= kStepCm;
      std::vector<double> wr = *vr, wl = *vl, xr = *vr, xl = *vl;
      std::array<double, 6> e3{};
      residual(p, wr, wl, e2);
      residual(q, xr, xl, e3);
      for (int r = 0; r < 6; ++r) J[r][k] = (e2[r] - e3[r]) / (2 * kStepCm);
    }
    // dp = -(J^T J + mu I)^-1 J^T e
    double A[9], g[3];
    for (int i = 0; i < 3; ++i) {
      g[i] = 0;
      for (int r = 0; r < 6; ++r) g[i] -= J[r][i] * e[r];
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int r = 0; r < 6; ++r) s += J[r][i] * J[r][j];
        A[3 * i + j] = s + (i == j ? 1e-3 : 0.0);
      }
    }
    SolveDense(3, A, g);
    std::vector<double> wr = *vr, wl = *vl;
    const Vec3 p = body->p + Vec3{g[0], g[1], g[2]};
    const double err2 = residual(p, wr, wl, e2);
    if (!(err2 < err)) break;
    body->p = p;
    *vr = wr;
    *vl = wl;
    e = e2;
    err = err2;
  }
  return Norm(body->p - start);
}

// The bounds a cycle misses, each with the constraint that would allow it.
std::string DescribeLimits(const GaitAnimation& a) {
  std::vector<std::string> out;
  if (a.max_stance_slip_cm > kStanceSlipBoundCm) {
    out.push_back(absl::StrFormat(
        "stance slip %.2f cm > %g cm: in dual support the two limbs cannot both reach their prints from one body "
        "(their root estimates differ by up to %.2f cm, as far as the sibling match of one organize box and "
        "organize.tolerance_deg allows); a smaller box (raise organize.box_count) or a lower organize.tolerance_deg "
        "would allow it",
        a.max_stance_slip_cm, kStanceSlipBoundCm, a.max_dual_support_mismatch_cm));
  }
  if (a.min_foot_height_cm < -kGroundToleranceCm) {
    out.push_back(absl::StrFormat(
        "a foot goes %.2f cm below the ground: the swing limb cannot fold enough to clear the ground under the body "
        "its stance limb's key poses give (swing residual up to %.2f cm); a higher body (raise ga.target_height_cm) "
        "or a shorter organize.step_length would allow it",
        -a.min_foot_height_cm, a.max_swing_tracking_error_cm));
  }
  if (a.max_frame_step_ratio > kFrameStepBoundRatio) {
    out.push_back(absl::StrFormat(
        "a foot moves %.2f times its mean swing speed in one frame (swing residual up to %.2f cm); a lower "
        "animate.step_height_hip_heights, a shorter organize.step_length or a smaller organize box (raise "
        "organize.box_count) would allow it",
        a.max_frame_step_ratio, a.max_swing_tracking_error_cm));
  }
  return absl::StrJoin(out, "; ");
}

}  // namespace

namespace {

// SolveEndEffectorIk; with release_bounds, an FDOF at a bound of [-1, 1]
// whose step would push it further out is dropped from the Jacobian and the
// step solved again without it (an active set), so that the other FDOFs
// take up the motion instead of the clamp stalling the search.
double SolveIk(const LimbChain& chain, const Transform& X_WR, const Transform& target, double orientation_weight_cm,
               int max_iterations, bool release_bounds, std::span<double> values) {
  const int n = static_cast<int>(values.size());
  const int rows = orientation_weight_cm > 0 ? 6 : 3;
  std::vector<double> trial(values.begin(), values.end());
  // The chain at `values` is kept (at), so each Jacobian column recomputes
  // one joint; a trial is kept too (at_trial) and becomes it when accepted.
  ChainScratch at, at_trial;
  auto error = [&](const Transform& M, std::array<double, 6>& e) {
    const Transform X = X_WR * M;
    const Vec3 dp = target.p - X.p;
    e = {dp.x, dp.y, dp.z, 0, 0, 0};
    if (rows == 6) {
      const Vec3 r = orientation_weight_cm * RotationVector(target.R * X.R.Transposed());
      e[3] = r.x;
      e[4] = r.y;
      e[5] = r.z;
    }
    double s = 0;
    for (int i = 0; i < rows; ++i) s += e[i] * e[i];
    return std::sqrt(s);
  };
  std::array<double, 6> e{}, e2{};
  double err = error(chain.Evaluate(values, &at), e);
  double lambda = 1.0;  // cm
  std::vector<double> J(static_cast<size_t>(rows) * n);
  std::vector<uint8_t> held(n, 0);
  constexpr double kPushOut = 1e-9;
  constexpr double kStep = 1e-5;
  for (int it = 0; it < max_iterations && err > 1e-6; ++it) {
    // J = d(f)/dv = -d(e)/dv, by forward differences.
    for (int k = 0; k < n; ++k) {
      error(chain.EvaluateWith(&at, k, values[k] + kStep), e2);
      for (int r = 0; r < rows; ++r) J[r * n + k] = (e[r] - e2[r]) / kStep;
    }
    bool improved = false;
    for (int attempt = 0; attempt < 8 && !improved; ++attempt) {
      // dv = J^T (J J^T + lambda^2 I)^-1 e, over the FDOFs not held at a bound.
      std::fill(held.begin(), held.end(), 0);
      for (int pass = 0; pass <= (release_bounds ? n : 0); ++pass) {
        double A[36], b[6];
        for (int r = 0; r < rows; ++r) {
          b[r] = e[r];
          for (int c = 0; c < rows; ++c) {
            double s = 0;
            for (int k = 0; k < n; ++k)
              if (!held[k]) s += J[r * n + k] * J[c * n + k];
            A[r * rows + c] = s + (r == c ? lambda * lambda : 0.0);
          }
        }
        SolveDense(rows, A, b);
        bool newly_held = false;
        for (int k = 0; k < n; ++k) {
          double dv = 0;
          if (!held[k])
            for (int r = 0; r < rows; ++r) dv += J[r * n + k] * b[r];
          trial[k] = std::clamp(values[k] + dv, -1.0, 1.0);
          // (A push below kPushOut is rounding: held on one side only, it
          // would break the mirror symmetry of the two limbs' solves.)
          const bool out = (values[k] >= 1.0 && dv > kPushOut) || (values[k] <= -1.0 && dv < -kPushOut);
          if (release_bounds && !held[k] && out) {
            held[k] = 1;
            newly_held = true;
          }
        }
        if (!newly_held) break;
      }
      const double err2 = error(chain.Evaluate(trial, &at_trial), e2);
      if (err2 < err) {
        std::copy(trial.begin(), trial.end(), values.begin());
        std::swap(at, at_trial);
        e = e2;
        err = err2;
        lambda = std::max(1e-3, lambda * 0.5);
        improved = true;
      } else {
        lambda *= 4;
      }
    }
    if (!improved) break;
  }
  return err;
}

}  // namespace

double SolveEndEffectorIk(const Limb& limb, const Transform& X_WR, const Transform& target,
                          double orientation_weight_cm, int max_iterations, std::span<double> values) {
  return SolveIk(LimbChain(limb), X_WR, target, orientation_weight_cm, max_iterations, false, values);
}

namespace {

// The fixed parts of one reconstruction: the two limbs, their neutral
// placement, the prints and the limbs' root frames in the body frame.
struct AnimateSetup {
  const Limb& right;
  Limb left;
  NeutralPlacement neutral;
  LimbChain right_chain, left_chain;  // of right and left, for the IK
  int nf = 0, nj = 0;
  double beta = 0;
  // Prints (Appendix H step 11): the right foot at its neutral world pose,
  // shifted for the step width; the left print is its mirror half a stride
  // on (PL0), or half a stride back (PLm, the print the left foot stands on
  // before its touchdown at 0.5).
  Transform PR0, PL0, PLm;
  // The body frame B is world-aligned at neutral: X_WB = X_WR * R_WR0^T for
  // the right root frame and X_WR' * R_WL0^T for the left one
  // (R_WL0 = S R_WR0 S), so the two limbs' estimates of the body pose are
  // comparable and blendable.
  Transform R_BR, R_BL, R_RB, R_LB;

  bool InRightStance(double t) const { return t <= beta + kEventTol; }
  bool InLeftStance(double t) const { return t >= 0.5 - kEventTol || t <= beta - 0.5 + kEventTol; }
  const Transform& LeftPrintAt(double t) const { return t >= 0.5 - kEventTol ? PL0 : PLm; }
};

AnimateSetup MakeSetup(const Limb& right, const NeutralPlacement& neutral, const ConstrainedSpace& cs) {
  AnimateSetup s{right, MirrorLimb(right), neutral, LimbChain(right), LimbChain(MirrorLimb(right))};
  s.nf = right.FdofCount();
  s.nj = static_cast<int>(right.joints.size());
  s.beta = cs.timing.duty_factor;
  const Transform shift = Transform::Translation({cs.grid.shift_x_cm, 0, 0});
  s.PR0 = shift * neutral.X_WE0;
  s.PL0 = Transform::Translation({0, 0, cs.timing.stride_cm / 2}) * MirrorWorld(s.PR0);
  s.PLm = Transform::Translation({0, 0, -cs.timing.stride_cm / 2}) * MirrorWorld(s.PR0);
  s.R_BR = Transform::Rotation(neutral.X_WR0.R);
  s.R_BL = Transform::Rotation(MirrorWorld(neutral.X_WR0).R);
  s.R_RB = s.R_BR.Inverse();
  s.R_LB = s.R_BL.Inverse();
  return s;
}

// Events, key samples and the key configurations (§10): RD at 0, RLU, RLD,
// RU, and mid-swing at (1 + beta) / 2, that last one provisional (the mean
// of RD and RU) until SolveMidSwingKey. Sizes every per-frame array.
GaitAnimation StartAnimation(const AnimateSetup& s, const LimbSpace& space, const ConstrainedSpace& cs,
                             BipedProblem::Pair pair, int frames) {
  const int nf = s.nf, nj = s.nj, F = frames;
  const double beta = s.beta;
  GaitAnimation a;
  a.timing = cs.timing;
  a.fdofs = nf;
  a.joints = nj;
  a.frames = F;
  // Left events: LD at 0.5, LU at beta + 0.5 - 1 = beta - 0.5, LRD at RD (0), LRU at RU (beta).
  a.events = {0.0, beta - 0.5, 0.5, beta, 0.5, beta - 0.5, 0.0, beta};
  a.rd_sample = cs.samples[pair.rd];
  a.rlu_sample = cs.samples[pair.rlu];
  a.rld_sample = cs.siblings[pair.rd];
  a.ru_sample = cs.siblings[pair.rlu];
  a.key_times = {0.0, beta - 0.5, 0.5, beta, (1.0 + beta) / 2.0};
  a.key_values.assign(5 * nf, 0.0);
  const uint32_t key_samples[4] = {a.rd_sample, a.rlu_sample, a.rld_sample, a.ru_sample};
  for (int k = 0; k < 4; ++k) space.grid.Decode(key_samples[k], std::span<double>(&a.key_values[k * nf], nf));
  for (int f = 0; f < nf; ++f) a.key_values[4 * nf + f] = 0.5 * (a.key_values[0 * nf + f] + a.key_values[3 * nf + f]);
  a.right_print = s.PR0;
  a.R_B_right_root = s.neutral.X_WR0.R;
  a.left_print = s.PL0;
  a.time.resize(F);
  a.root_position_cm.resize(3 * F);
  a.root_angles_rad.resize(3 * F);
  a.root_pose.resize(F);
  a.right_values.resize(static_cast<size_t>(F) * nf);
  a.left_values.resize(static_cast<size_t>(F) * nf);
  a.right_joints_cm.resize(static_cast<size_t>(F) * nj * 3);
  a.left_joints_cm.resize(static_cast<size_t>(F) * nj * 3);
  a.right_stance.resize(F);
  a.left_stance.resize(F);
  a.body_off_key.assign(F, 0);
  return a;
}

// The mid-swing key: position IK of the right foot to step height, midway
// between its prints, from the root the left stance limb gives.
void SolveMidSwingKey(const AnimateSetup& s, double step_height_cm, GaitAnimation* a) {
  const int nf = s.nf;
  CyclicCurves provisional(a->key_times, a->key_values, nf);
  const double t_mid = a->key_times[4];
  std::vector<double> vl(nf);
  provisional.Evaluate(t_mid - 0.5, vl);
  const Transform root_mid_l = s.LeftPrintAt(t_mid) * s.left_chain.Evaluate(vl).Inverse();
  const Transform root_mid = root_mid_l * Transform::Rotation(MirrorWorld(s.neutral.X_WR0).R.Transposed()) *
                             Transform::Rotation(s.neutral.X_WR0.R);
  Transform target = s.PR0;
  target.p = {s.PR0.p.x, step_height_cm, s.PR0.p.z + a->timing.stride_cm / 2};
  std::span<double> vmid(&a->key_values[4 * nf], nf);
  a->mid_swing_ik_error_cm = SolveIk(s.right_chain, root_mid, target, 0.0, 100, false, vmid);
}

void StoreRootPose(const Transform& body, int f, GaitAnimation* a) {
  a->root_pose[f] = body;
  const Vec3 ang = EulerFromRotation(body.R);
  for (int k = 0; k < 3; ++k) {
    a->root_position_cm[3 * f + k] = body.p[k];
    a->root_angles_rad[3 * f + k] = ang[k];
  }
}

// The body of every frame: the stance limb's key curve from its print in
// single support; in dual support (§6) a blend from the trailing limb's pose
// at touchdown to the leading limb's pose at the trailing limb's lift-off, so
// it is continuous with both single-support phases. Fills a->time,
// a->root_*, a->max_dual_support_mismatch_cm and the dual-support flags.
absl::Status PlanBody(const AnimateSetup& s, const CyclicCurves& curves, const StageControl& control,
                      GaitAnimation* a, std::vector<uint8_t>* dual) {
  const int nf = s.nf, F = a->frames;
  // Body estimates from one limb's key curve and foot print at stride time t.
  auto body_from_right = [&](double t) {
    std::vector<double> v(nf);
    curves.Evaluate(t, v);
    return s.PR0 * s.right_chain.Evaluate(v).Inverse() * s.R_RB;
  };
  auto body_from_left = [&](double t) {
    std::vector<double> v(nf);
    curves.Evaluate(t - 0.5, v);
    return s.LeftPrintAt(t) * s.left_chain.Evaluate(v).Inverse() * s.R_LB;
  };
  const double ds = s.beta - 0.5;
  const Transform ds1_start = body_from_left(0.0), ds1_end = body_from_right(ds);
  const Transform ds2_start = body_from_right(0.5), ds2_end = body_from_left(s.beta);
  dual->assign(F, 0);
  for (int f = 0; f < F; ++f) {
    if (control.IsCancelled()) return absl::CancelledError("animate: cancelled");
    const double t = static_cast<double>(f) / F;
    a->time[f] = t;
    const bool rs = s.InRightStance(t), ls = s.InLeftStance(t);
    const Transform body_r = body_from_right(t), body_l = body_from_left(t);
    Transform body;
    if (rs && ls) {
      a->max_dual_support_mismatch_cm = std::max(a->max_dual_support_mismatch_cm, Norm(body_r.p - body_l.p));
      body = t <= ds + kEventTol ? Blend(ds1_start, ds1_end, std::min(1.0, t / ds))
                                 : Blend(ds2_start, ds2_end, std::clamp((t - 0.5) / ds, 0.0, 1.0));
    } else {
      body = rs ? body_r : body_l;
    }
    (*dual)[f] = rs && ls;
    StoreRootPose(body, f, a);
  }
  return absl::OkStatus();
}

// One limb's frame f from its FDOF values on the frame's body: the values,
// the joint positions and the stance flag (on its print).
void StoreLimbFrame(const Limb& limb, const Transform& R_B_root, const Transform& print, std::span<const double> v,
                    int f, const Transform& body, std::vector<double>* values, std::vector<double>* joints_cm,
                    std::vector<uint8_t>* stance) {
  const size_t nf = v.size(), nj = limb.joints.size();
  std::copy(v.begin(), v.end(), values->begin() + static_cast<size_t>(f) * nf);
  const std::vector<Transform> jw = JointWorldPoses(limb, v, body * R_B_root);
  for (size_t j = 0; j < nj; ++j)
    for (int d = 0; d < 3; ++d) (*joints_cm)[(static_cast<size_t>(f) * nj + j) * 3 + d] = jw[j].p[d];
  (*stance)[f] = Norm(jw.back().p - print.p) <= kStanceSlipBoundCm;
}

// Dual-support frames where a foot missed its print: move the body
// (SettleDualSupport) and store both limbs' frames again.
void SettleDualSupportFrames(const AnimateSetup& s, const std::vector<uint8_t>& dual, double orientation_weight_cm,
                             GaitAnimation* a) {
  const int nf = s.nf;
  for (int f = 0; f < a->frames; ++f) {
    if (!dual[f]) continue;
    const double t = a->time[f];
    std::vector<double> vr(a->right_values.begin() + static_cast<size_t>(f) * nf,
                           a->right_values.begin() + static_cast<size_t>(f + 1) * nf);
    std::vector<double> vl(a->left_values.begin() + static_cast<size_t>(f) * nf,
                           a->left_values.begin() + static_cast<size_t>(f + 1) * nf);
    Transform body = a->root_pose[f];
    const Transform& pl = s.LeftPrintAt(t);
    const double miss = std::max(Norm((body * s.R_BR * s.right_chain.Evaluate(vr)).p - s.PR0.p),
                                 Norm((body * s.R_BL * s.left_chain.Evaluate(vl)).p - pl.p));
    if (miss <= 0.1 * kGroundToleranceCm) continue;
    a->max_dual_support_body_shift_cm =
        std::max(a->max_dual_support_body_shift_cm, SettleDualSupport(s.right_chain, s.left_chain, s.R_BR, s.R_BL, s.PR0, pl,
                                                                      orientation_weight_cm, &body, &vr, &vl));
    a->root_pose[f] = body;
    for (int k = 0; k < 3; ++k) a->root_position_cm[3 * f + k] = body.p[k];
    StoreLimbFrame(s.right, s.R_BR, s.PR0, vr, f, body, &a->right_values, &a->right_joints_cm, &a->right_stance);
    StoreLimbFrame(s.left, s.R_BL, pl, vl, f, body, &a->left_values, &a->left_joints_cm, &a->left_stance);
  }
}

// How many of the three bounds (core/animate.h) a measured cycle misses.
int MissedBounds(const GaitAnimation& a) {
  return (a.max_stance_slip_cm > kStanceSlipBoundCm) + (a.min_foot_height_cm < -kGroundToleranceCm) +
         (a.max_frame_step_ratio > kFrameStepBoundRatio);
}

// The cycle's bound figures, measured on its joint positions.
void MeasureBounds(GaitAnimation* a) {
  const FootTrackStats r = MeasureFootTrack(*a, 0), l = MeasureFootTrack(*a, 1);
  a->max_stance_slip_cm = std::max(r.max_stance_slip_cm, l.max_stance_slip_cm);
  a->min_foot_height_cm = std::min(r.min_height_cm, l.min_height_cm);
  a->max_frame_step_ratio = std::max(r.max_frame_step_ratio, l.max_frame_step_ratio);
  a->reconstruction_limit = DescribeLimits(*a);
}

// Both limbs on the frames' bodies: stance feet on their prints, swing feet
// on their paths (ReconstructLimb); `held` as CycleContext::dual.
absl::Status ReconstructLimbs(const AnimateSetup& s, const CyclicCurves& curves, const std::vector<uint8_t>& held,
                              const AnimateParams& params, double orientation_weight_cm, GaitAnimation* a) {
  const CycleContext context{&curves, &a->root_pose, &held, &params.control, a->frames, s.nf, s.nj, s.beta,
                             a->timing.stride_cm, params.step_height_cm, orientation_weight_cm};
  a->max_swing_tracking_error_cm = 0;
  for (const LimbCycle& limb :
       {LimbCycle{&s.right_chain, s.R_BR, 0.0, s.PR0, &a->right_values, &a->right_joints_cm, &a->right_stance},
        LimbCycle{&s.left_chain, s.R_BL, 0.5, s.PL0, &a->left_values, &a->left_joints_cm, &a->left_stance}}) {
    absl::StatusOr<double> tracking = ReconstructLimb(context, limb);
    if (!tracking.ok()) return tracking.status();
    a->max_swing_tracking_error_cm = std::max(a->max_swing_tracking_error_cm, *tracking);
  }
  return absl::OkStatus();
}

// Spreads the dual-support body shifts (the settled body minus the planned
// one) over the single-support frames between them, linearly in time, so the
// body does not jump where a dual-support phase begins or ends: a swing foot
// then lands from the body it lands on. Marks the moved frames in `held` (a
// copy of `dual` on return plus those frames). Returns whether any moved.
bool SmoothBodyShift(const std::vector<Transform>& planned, const std::vector<uint8_t>& dual, GaitAnimation* a,
                     std::vector<uint8_t>* held) {
  const int F = a->frames;
  *held = dual;
  if (std::find(dual.begin(), dual.end(), 1) == dual.end()) return false;
  auto shift = [&](int f) { return a->root_pose[f].p - planned[f].p; };
  std::vector<Vec3> moved(F);
  bool any = false;
  for (int f = 0; f < F; ++f) {
    if (dual[f]) continue;
    int back = 1, ahead = 1;
    while (!dual[(f - back + F) % F]) ++back;
    while (!dual[(f + ahead) % F]) ++ahead;
    const double w = static_cast<double>(back) / (back + ahead);
    moved[f] = (1 - w) * shift((f - back + F) % F) + w * shift((f + ahead) % F);
    any = any || Norm(moved[f]) > 0;
  }
  if (!any) return false;
  for (int f = 0; f < F; ++f) {
    if (dual[f] || !(Norm(moved[f]) > 0)) continue;
    a->root_pose[f].p = a->root_pose[f].p + moved[f];
    for (int k = 0; k < 3; ++k) a->root_position_cm[3 * f + k] = a->root_pose[f].p[k];
    (*held)[f] = 1;
    a->body_off_key[f] = 1;
  }
  return true;
}

}  // namespace

absl::StatusOr<GaitAnimation> AnimateBipedGait(const Limb& right, const LimbSpace& space, const ConstrainedSpace& cs,
                                               BipedProblem::Pair pair, const AnimateParams& params) {
  if (params.frames_per_cycle < 8 || params.frames_per_cycle > 100000) {
    return absl::InvalidArgumentError("animate.frames_per_cycle: must be in [8, 100000]");
  }
  if (!(params.step_height_cm > 0)) return absl::InvalidArgumentError("animate.step_height: must be > 0");
  if (pair.rd == kNoSample || pair.rlu == kNoSample) {
    return absl::FailedPreconditionError("animate: the candidate has no RLU sample");
  }
  absl::StatusOr<NeutralPlacement> neutral = ComputeNeutralPlacement(right);
  if (!neutral.ok()) return neutral.status();
  const AnimateSetup s = MakeSetup(right, *neutral, cs);
  GaitAnimation a = StartAnimation(s, space, cs, pair, params.frames_per_cycle);
  SolveMidSwingKey(s, params.step_height_cm, &a);
  const CyclicCurves curves(a.key_times, a.key_values, s.nf);
  std::vector<uint8_t> dual;
  if (absl::Status planned = PlanBody(s, curves, params.control, &a, &dual); !planned.ok()) return planned;
  if (absl::Status done = ReconstructLimbs(s, curves, dual, params, space.hip_height_cm, &a); !done.ok()) return done;
  const std::vector<Transform> planned = a.root_pose;
  SettleDualSupportFrames(s, dual, space.hip_height_cm, &a);
  MeasureBounds(&a);
  // Where the settle moved the body, spread that shift over single support
  // and solve both limbs again on the smoothed bodies; that cycle is kept
  // unless it misses more bounds.
  std::vector<uint8_t> held;
  if (a.max_dual_support_body_shift_cm > 0) {
    GaitAnimation smoothed = a;
    if (SmoothBodyShift(planned, dual, &smoothed, &held)) {
      absl::Status done = ReconstructLimbs(s, curves, held, params, space.hip_height_cm, &smoothed);
      if (!done.ok()) return done;
      SettleDualSupportFrames(s, dual, space.hip_height_cm, &smoothed);
      MeasureBounds(&smoothed);
      if (MissedBounds(smoothed) <= MissedBounds(a)) a = std::move(smoothed);
    }
  }
  return a;
}

GaitObservables ComputeObservables(const Limb& right, const GaitAnimation& a) {
  GaitObservables o;
  auto range = [&](const std::vector<double>& v, int stride, int k) {
    double lo = v[k], hi = v[k];
    for (size_t i = k; i < v.size(); i += stride) {
      lo = std::min(lo, v[i]);
      hi = std::max(hi, v[i]);
    }
    return hi - lo;
  };
  o.pitch_deg = range(a.root_angles_rad, 3, 0) * kRadToDeg;
  o.yaw_deg = range(a.root_angles_rad, 3, 1) * kRadToDeg;
  o.roll_deg = range(a.root_angles_rad, 3, 2) * kRadToDeg;
  o.lateral_cm = range(a.root_position_cm, 3, 0);
  // Vertical displacement about the travel: the root height range.
  o.vertical_cm = range(a.root_position_cm, 3, 1);
  int f = 0;
  for (const Joint& j : right.joints) {
    for (const Fdof& fd : j.fdofs) {
      double lo = 1, hi = -1;
      for (int i = 0; i < a.frames; ++i) {
        lo = std::min(lo, a.right_values[static_cast<size_t>(i) * a.fdofs + f]);
        hi = std::max(hi, a.right_values[static_cast<size_t>(i) * a.fdofs + f]);
      }
      const Pose6 plo = EvaluateFdof(fd, lo), phi = EvaluateFdof(fd, hi);
      const FdofExcursion ex = ComputeExcursion(fd);
      const auto& A = ex.translational ? plo.t_cm : plo.r_deg;
      const auto& B = ex.translational ? phi.t_cm : phi.r_deg;
      o.fdof_excursion.push_back(std::sqrt((A[0] - B[0]) * (A[0] - B[0]) + (A[1] - B[1]) * (A[1] - B[1]) +
                                           (A[2] - B[2]) * (A[2] - B[2])));
      ++f;
    }
  }
  return o;
}

FootTrackStats MeasureFootTrack(const GaitAnimation& a, int side) {
  FootTrackStats st;
  const int F = a.frames, nj = a.joints;
  if (F == 0 || nj == 0) return st;
  const std::vector<double>& J = side == 0 ? a.right_joints_cm : a.left_joints_cm;
  const Vec3 print = side == 0 ? a.right_print.p : a.left_print.p;
  const double beta = a.timing.duty_factor, S = a.timing.stride_cm;
  auto foot = [&](int f) {
    const size_t o = (static_cast<size_t>(f % F) * nj + nj - 1) * 3;
    return Vec3{J[o], J[o + 1], J[o + 2] + (f >= F ? S : 0.0)};
  };
  auto stance = [&](int f) {
    const double t = static_cast<double>(f % F) / F;
    return side == 0 ? t <= beta + kEventTol : (t >= 0.5 - kEventTol || t <= beta - 0.5 + kEventTol);
  };
  st.min_height_cm = st.min_swing_height_cm = 1e300;
  double swing_sum = 0;
  int swing_steps = 0;
  for (int f = 0; f < F; ++f) {
    const Vec3 p = foot(f);
    st.min_height_cm = std::min(st.min_height_cm, p.y);
    if (stance(f)) {
      const double k = S > 0 ? std::round((p.z - print.z) / S) : 0.0;
      st.max_stance_slip_cm = std::max(st.max_stance_slip_cm, Norm(p - (print + Vec3{0, 0, k * S})));
    } else {
      st.min_swing_height_cm = std::min(st.min_swing_height_cm, p.y);
    }
    const double step = Norm(foot(f + 1) - p);
    st.max_frame_step_cm = std::max(st.max_frame_step_cm, step);
    if (!stance(f) || !stance(f + 1)) {
      swing_sum += step;
      ++swing_steps;
    }
  }
  if (st.min_swing_height_cm > 1e299) st.min_swing_height_cm = st.min_height_cm;
  st.mean_swing_step_cm = swing_steps > 0 ? swing_sum / swing_steps : 0.0;
  st.max_frame_step_ratio = st.mean_swing_step_cm > 0 ? st.max_frame_step_cm / st.mean_swing_step_cm : 0.0;
  return st;
}

}  // namespace gaga
