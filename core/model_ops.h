// Model operations of §12, applied to a Model before the pipeline runs:
// scaling elements (isotropic or per axis), the ankle-height helper and
// holding FDOFs at neutral ("removing" them). Because the transformed limb is
// what Explore Space hashes (core/stage_keys.h), every operation that changes
// the limb changes the cache keys, and one that does not (a factor of 1)
// leaves them alone.
//
// An element is named by its distal joint: the element is that joint's base
// translation (the femur is the knee's, the crus the ankle's, the metatarsus
// the pes'). Scaling multiplies the joint's base translation and the
// translations of its FDOF keyframes; rotations are unchanged.
//
// Pure functions on values; thread-safe. Units: factors are dimensionless,
// heights and tolerances in cm.
#ifndef GAGA_CORE_MODEL_OPS_H_
#define GAGA_CORE_MODEL_OPS_H_

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/model.h"

namespace gaga {

// The hip-height tolerance of the ankle-height helper when none is given: the
// neutral root height after the helper differs from the one before by at most
// this much (cm). The helper solves for the crus factor exactly (the height is
// affine in it), so it meets this up to rounding.
inline constexpr double kAnkleHipHeightToleranceCm = 0.01;

struct ScaleOp {
  std::optional<LimbKind> limb;  // unset: the limb holding `joint`
  std::string joint;
  std::array<double, 3> factors{1, 1, 1};  // x, y, z; each > 0
};

struct AnkleHeightOp {
  LimbKind limb = LimbKind::kHind;
  std::string joint;  // empty: "ankle" (hind) or "wrist" (fore)
  double factor = 1;  // k > 0
  double tolerance_cm = kAnkleHipHeightToleranceCm;
};

// An FDOF named "name" (searched in both limbs; FDOF names are unique within a
// model) or "hind.name" / "fore.name".
struct FdofRef {
  std::string name;
};

struct ModelOptions {
  std::vector<ScaleOp> scale;                 // applied first, in order
  std::optional<AnkleHeightOp> ankle_height;  // then this
  std::vector<FdofRef> remove_fdofs;          // then these are held at neutral

  bool empty() const { return scale.empty() && !ankle_height && remove_fdofs.empty(); }
};

// What the ankle-height helper did.
struct AnkleHeightReport {
  double crus_factor = 1;           // the factor the ankle's own element got
  double hip_height_before_cm = 0;  // neutral root height before the helper
  double hip_height_after_cm = 0;
  double ankle_height_before_cm = 0;  // neutral height of the ankle joint above the ground
  double ankle_height_after_cm = 0;   // = factor x before (distal translations scale exactly)
};

// Applies the options to a copy of `model`. Every problem is reported as a
// ModelIssue naming the option field ("scale[0].joint", "ankle_height.factor",
// "remove_fdofs[1]", ...) in *issues (when given) and as INVALID_ARGUMENT whose
// message lists them. Empty options return the model unchanged (bit for bit).
// The result is not re-validated with ValidateModel: a held FDOF has
// min == neutral == max by design. `ankle` (optional) receives the helper's report.
absl::StatusOr<Model> ApplyModelOptions(const Model& model, const ModelOptions& options,
                                        std::vector<ModelIssue>* issues = nullptr,
                                        AnkleHeightReport* ankle = nullptr);

// The building blocks.

// Multiplies joint.base.t_cm and every FDOF keyframe's t_cm componentwise by
// `factors`. Multiplication by 1 is exact, so factors (1, 1, 1) change nothing.
void ScaleJoint(Joint* joint, const std::array<double, 3>& factors);

// Holds an FDOF at its neutral: min and max become the neutral keyframe, so the
// §4 rule (either one) samples it once and IK cannot move the limb through it.
void HoldFdofAtNeutral(Fdof* fdof);

// Neutral root height of a limb above its end effector (cm) with the limb's
// world_from_root orientation; may be <= 0 for a limb that does not stand.
double NeutralRootHeightCm(const Limb& limb);

// Height of joint `index`'s frame origin above the end effector at neutral (cm).
double NeutralJointHeightCm(const Limb& limb, int index);

// The ankle-height helper on one limb (see AnkleHeightOp). Fails with
// INVALID_ARGUMENT (field "ankle_height.joint") when the joint is missing or
// is the end effector (no element distal to it), and with FAILED_PRECONDITION
// (field "ankle_height.factor") when no positive crus factor keeps the hip
// height within the tolerance.
absl::StatusOr<AnkleHeightReport> ApplyAnkleHeight(Limb* limb, const std::string& joint, double factor,
                                                   double tolerance_cm);

}  // namespace gaga

#endif  // GAGA_CORE_MODEL_OPS_H_
