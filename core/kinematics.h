// FDOF kinematics (docs/method.md §2-§3).
//
//   spline     S_i(v): natural cubic spline through the keyframes at v = -1, 0, 1
//   ROM        c(v) = N + sum_i (S_i(v_i) - N_i)          (6-vector, deg and cm)
//   joint      X_PJ(v) = Tr(base.t) R(base.r) Tr(c.t) R(c.r)
//   chain      M(v) = X_RJ1(v) * X_J1J2(v) * ... = X_RE, root R to end effector E
//   neutral    X_WR0 = Tr(0, h, 0) R(world_from_root): end effector on y = 0
//   root pose  X_WR(v) = F * M(v)^-1 with F = X_WR0 * M(0) = X_WE (Appendix F)
//
// All functions are pure; FDOF values are normalised in [-1, 1].
#ifndef GAGA_CORE_KINEMATICS_H_
#define GAGA_CORE_KINEMATICS_H_

#include <array>
#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "core/math.h"
#include "core/model.h"

namespace gaga {

// The natural cubic spline through (-1, y_min), (0, y_neutral), (1, y_max).
// With unit knot spacing and zero end curvature, the middle second derivative is
// M1 = 1.5 * (y_min - 2 y_neutral + y_max).
double NaturalSpline3(double y_min, double y_neutral, double y_max, double v);

// One FDOF's spline evaluated on all six components at v (deg, cm).
Pose6 EvaluateFdof(const Fdof& fdof, double v);

// ROM composition N + sum_i (S_i(v_i) - N_i). `values` has one entry per FDOF
// of `joint`. A joint without FDOFs returns the zero configuration.
Pose6 RomConfiguration(const Joint& joint, std::span<const double> values);

// Transform of a Pose6 as Tr(t) * R(r).
Transform PoseTransform(const Pose6& pose);

// X_PJ for the joint at the given FDOF values (one per FDOF of the joint).
Transform JointTransform(const Joint& joint, std::span<const double> values);

// M(v) for the limb; `values` has limb.FdofCount() entries in joint order.
Transform ChainTransform(const Limb& limb, std::span<const double> values);

// What LimbChain keeps of one evaluation (the caller's scratch; any number
// per chain, one per thread).
struct ChainScratch {
  std::vector<double> values;     // (fdofs) the values evaluated
  std::vector<Transform> joint;   // (joints) X_PJ of each joint at them
  std::vector<Transform> before;  // (joints) the chain up to each joint: I * X_0 * ... * X_(j-1)
};

// M(v) of one limb for many nearby v (the IK's line searches and numeric
// Jacobians): each joint's base transform is computed once, and an
// evaluation kept in a ChainScratch lets one FDOF move recompute one joint
// and the products after it. Every method returns ChainTransform's value bit
// for bit (the same products in the same order). Holds a copy of the limb;
// immutable after construction, so one chain may serve many threads, each
// with its own scratch.
class LimbChain {
 public:
  explicit LimbChain(const Limb& limb);
  const Limb& limb() const { return limb_; }
  int fdofs() const { return static_cast<int>(joint_of_.size()); }
  // ChainTransform(limb, values); `values` has fdofs() entries.
  Transform Evaluate(std::span<const double> values) const;
  // The same, keeping the values, joints and partial products in *scratch.
  Transform Evaluate(std::span<const double> values, ChainScratch* scratch) const;
  // ChainTransform at scratch's values with FDOF k set to v, from the
  // evaluation kept in *scratch (which it leaves as it found it).
  Transform EvaluateWith(ChainScratch* scratch, int k, double v) const;

 private:
  Transform JointAt(int j, std::span<const double> values) const;  // X_PJ; `values` the limb's
  Limb limb_;
  std::vector<Transform> base_;  // (joints) PoseTransform(joint.base)
  std::vector<int> offset_;      // (joints + 1) each joint's first FDOF
  std::vector<int> joint_of_;    // (fdofs) each FDOF's joint
};

// World poses of every joint frame (index 0 = first joint) at FDOF values
// `values`, given the root's world pose X_WR.
std::vector<Transform> JointWorldPoses(const Limb& limb, std::span<const double> values,
                                       const Transform& X_WR);

// The limb's neutral placement in the world.
struct NeutralPlacement {
  Transform X_WR0;        // root at neutral: (0, h, 0), orientation world_from_root
  Transform X_WE0;        // end effector at neutral = F, on the ground (y = 0)
  double hip_height_cm;   // h: root height above the ground at neutral
};
// Fails with FAILED_PRECONDITION if the end effector is not below the root
// (h <= 0) with the stated world_from_root orientation.
absl::StatusOr<NeutralPlacement> ComputeNeutralPlacement(const Limb& limb);

// Root world pose for FDOF values v with the end effector held at F:
// X_WR = F * M(v)^-1.
Transform RootPoseWithFixedEndEffector(const Limb& limb, const NeutralPlacement& neutral,
                                       std::span<const double> values);

// Body angles of a root orientation relative to neutral, radians:
// R_rel = R_WR * R_WR0^T = Rz(roll) Ry(yaw) Rx(pitch); returns (pitch, yaw, roll).
Vec3 BodyAngles(const Mat3& R_WR, const Mat3& R_WR0);

// A world_from_root orientation (deg) that stands the limb: the root-frame
// direction `rightward_root` (unit, towards the animal's right) maps to world
// -x (right-handed world with y up and z forward puts the right side at -x),
// and then a turn about world x brings the neutral end effector directly below
// the root. Used to derive the models' world_from_root values; fails if the
// end effector lies on the lateral axis.
absl::StatusOr<std::array<double, 3>> SolveStandingOrientation(const Limb& limb, Vec3 rightward_root);

}  // namespace gaga

#endif  // GAGA_CORE_KINEMATICS_H_
