// Animate Path: reconstruction of a bipedal walk cycle from the GA's RD-RLU
// pair (§10, Appendix F and H steps 8-11), gait observables, and the
// end-effector IK it needs.
#ifndef GAGA_CORE_ANIMATE_H_
#define GAGA_CORE_ANIMATE_H_

#include <span>
#include <string>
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

// The reconstruction's bounds (§10), checked on every cycle it makes:
// a stance end effector stays within kStanceSlipBoundCm of its print, no end
// effector goes below the ground (y = 0), and no end effector moves more in
// one frame than kFrameStepBoundRatio times its mean displacement per frame
// over its swing. The stance flags use the same distance: a frame is stance
// only while the foot is within kStanceSlipBoundCm of its print.
inline constexpr double kStanceSlipBoundCm = 1.0;
inline constexpr double kFrameStepBoundRatio = 2.0;
// Below the ground means lower than this (cm): the IK's convergence slack.
inline constexpr double kGroundToleranceCm = 0.01;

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
// The body follows the stance limb's key curve from its print (single
// support) or blends between the two limbs' estimates (dual support). Both
// limbs' joint positions are forward kinematics from the frame's root pose:
//   stance: in single support the key curve itself (the foot is on its print
//           by construction); in dual support IK on that limb's FDOFs holds
//           the foot on its print (full pose, then position first when the
//           pose is out of reach, then position with the FDOFs released from
//           the bounds the search stalled at); where a foot still misses its
//           print, the body is shifted (translation) until both reach, as far
//           as the ranges allow; that shift is then spread linearly over the
//           single support between (body_off_key) and both limbs are solved
//           again, and that cycle is kept unless it misses more bounds;
//   swing:  position IK follows a path from the lift-off print to the next
//           print one stride ahead: forward and lateral eased by
//           (1 - cos(pi s)) / 2, lifted by step_height * sin(pi s) above the
//           prints' height (s the swing fraction), seeded by the key curve
//           plus the previous frame's correction, so the FDOFs stay near the
//           keys and change continuously.
// The stats below are measured on the joint positions (MeasureFootTracks);
// reconstruction_limit names the bound a cycle misses and the constraint
// that would allow it.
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
  // (frames) 1 where single support had its body moved off the stance limb's
  // key curve, to spread a dual-support body shift over the phase (so a
  // swing foot lands from the body it lands on): there the stance foot is
  // held on its print by IK (position within kStanceSlipBoundCm; its
  // orientation as far as the ranges allow), elsewhere in single support by
  // construction.
  std::vector<uint8_t> body_off_key;
  // Foot prints (touchdown poses of the end effector), right then left, cm.
  Transform right_print, left_print;     // this cycle's right (at RD) and left (at LD) prints
  double max_dual_support_mismatch_cm = 0;  // distance between the two limbs' root estimates
  double max_stance_slip_cm = 0;            // largest stance end-effector drift after IK
  double mid_swing_ik_error_cm = 0;
  double min_foot_height_cm = 0;            // lowest end-effector height over the cycle (ground y = 0)
  double max_frame_step_ratio = 0;          // largest per-frame foot displacement / mean swing displacement per frame
  double max_swing_tracking_error_cm = 0;   // largest distance of a swing foot from its path (IK residual)
  // Largest shift of the body from its dual-support blend, made where a foot
  // could not reach its print from the blend (cm; 0: none needed).
  double max_dual_support_body_shift_cm = 0;
  // Empty when the cycle keeps every bound above; else, per missed bound,
  // the measured value and the spec field whose change would allow it.
  std::string reconstruction_limit;
};

// One limb's foot track measured from the joint positions of a cycle (the
// end effector, the last joint), against the §6 phases (right stance
// [0, beta], left [0.5, 1) and [0, beta - 0.5]) and the prints (the
// touchdown print and its copies one stride apart along z). The cycle
// repeats one stride ahead, so frame F-1 is followed by frame 0 moved by the
// stride along z.
struct FootTrackStats {
  double max_stance_slip_cm = 0;    // largest distance from the print over stance frames
  double min_height_cm = 0;         // lowest y over all frames
  double min_swing_height_cm = 0;   // lowest y over swing frames
  double max_frame_step_cm = 0;     // largest displacement between consecutive frames
  double mean_swing_step_cm = 0;    // mean displacement over the intervals touching a swing frame
  double max_frame_step_ratio = 0;  // max_frame_step_cm / mean_swing_step_cm
};
// side 0: right limb, 1: left limb.
FootTrackStats MeasureFootTrack(const GaitAnimation& a, int side);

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
