// Animate Path: reconstruction of a bipedal walk cycle from the GA's RD-RLU
// pair (§10, Appendix F and H steps 8-11), gait observables, and the
// end-effector IK it needs.
#ifndef GAGA_CORE_ANIMATE_H_
#define GAGA_CORE_ANIMATE_H_

#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "core/explore.h"
#include "core/ga.h"
#include "core/kinematics.h"
#include "core/organize.h"

namespace gaga {

// Damped-least-squares IK over a limb's FDOF values (clamped to [-1, 1]) that
// moves the end effector frame X_WR * M(v) towards `target`. With
// orientation_weight_cm = 0 only the position is matched; otherwise the
// rotation error (rad) is weighted by that length (cm per rad). Writes the
// solution into `values` (the initial guess on entry) and returns the final
// weighted error norm (cm). Numeric Jacobian; at most `max_iterations`.
double SolveEndEffectorIk(const Limb& limb, const Transform& X_WR, const Transform& target,
                          double orientation_weight_cm, int max_iterations, std::span<double> values);

struct AnimateParams {
  int frames_per_cycle = 100;         // >= 8
  double step_height_cm = 0;          // mid-swing lift of the end effector; > 0
  StageControl control;               // polled every frame (a frame may run two IK solves)
};

// The eight events of one cycle (§6, §10) as times in [0, 1) of the stride.
struct GaitEvents {
  double rd = 0, rlu = 0, rld = 0.5, ru = 0, ld = 0.5, lu = 0, lrd = 0, lru = 0.5;
};

// The reconstructed cycle. Frame f is at stride time t = f / frames_per_cycle.
// Both limbs' joint positions are forward kinematics from the frame's root
// pose; a stance foot is held at its print (during dual support by IK on that
// limb's FDOFs).
struct GaitAnimation {
  GaitEvents events;
  GaitTiming timing;
  int frames = 0;
  int fdofs = 0;
  int joints = 0;                        // joints per limb
  // Key configurations (right limb) at RD, RLU, RLD, RU and mid-swing.
  std::vector<double> key_times;         // (5)
  std::vector<double> key_values;        // (5 x fdofs) normalised FDOF values
  uint32_t rd_sample = 0, rlu_sample = 0, rld_sample = 0, ru_sample = 0;  // explored sample indices

  std::vector<double> time;              // (frames) stride fraction
  std::vector<double> root_position_cm;  // (frames x 3) p_WB = p_WR, the root position
  std::vector<double> root_angles_rad;   // (frames x 3) pitch, yaw, roll relative to neutral
  std::vector<Transform> root_pose;      // (frames) X_WB: the body frame, world-aligned at neutral
  Mat3 R_B_right_root;                   // orientation of the right limb's root frame in B (= R_WR0)
  std::vector<double> right_values;      // (frames x fdofs)
  std::vector<double> left_values;       // (frames x fdofs)
  std::vector<double> right_joints_cm;   // (frames x joints x 3) joint world positions
  std::vector<double> left_joints_cm;    // (frames x joints x 3)
  std::vector<uint8_t> right_stance;     // (frames) 1 while the right foot is down
  std::vector<uint8_t> left_stance;      // (frames)
  // Foot prints (touchdown poses of the end effector), right then left, cm.
  Transform right_print, left_print;     // this cycle's right (at RD) and left (at LD) prints
  double max_dual_support_mismatch_cm = 0;  // distance between the two limbs' root estimates
  double max_stance_slip_cm = 0;            // largest stance end-effector drift after IK
  double mid_swing_ik_error_cm = 0;
};

// Gait observables over the cycle (§10): max - min of each quantity.
struct GaitObservables {
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;
  double lateral_cm = 0, vertical_cm = 0;
  std::vector<double> fdof_excursion;  // (fdofs) deg (cm for translation-only FDOFs)
};

// Reconstructs the cycle for the RD-RLU pair (positions into cs.samples).
// CANCELLED when params.control.cancelled is raised.
absl::StatusOr<GaitAnimation> AnimateBipedGait(const Limb& right, const LimbSpace& space, const ConstrainedSpace& cs,
                                               BipedProblem::Pair pair, const AnimateParams& params);

GaitObservables ComputeObservables(const Limb& right, const GaitAnimation& anim);

}  // namespace gaga

#endif  // GAGA_CORE_ANIMATE_H_
