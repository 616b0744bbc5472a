// Plain skeletal-model structs: the core's view of a model file.
//
// These mirror proto/gaga/v1/model.proto field for field, but core never includes
// protobuf: server/ translates files into these structs. Units are in the field
// names (deg, cm). A Model is immutable once built and is shared read-only
// between threads ("model is const, data is scratch").
#ifndef GAGA_CORE_MODEL_H_
#define GAGA_CORE_MODEL_H_

#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace gaga {

// A 6-DOF configuration (§2): rotation R(r) = Rz(r[2]) Ry(r[1]) Rx(r[0]) in
// degrees, and a translation in centimetres.
struct Pose6 {
  std::array<double, 3> r_deg{0, 0, 0};
  std::array<double, 3> t_cm{0, 0, 0};

  friend bool operator==(const Pose6&, const Pose6&) = default;
};

// One Functional Degree of Freedom: keyframes at v = -1, 0, +1.
struct Fdof {
  std::string name;
  Pose6 min, neutral, max;
};

// Transform relative to the parent: Tr(base.t) R(base.r) Tr(rom.t) R(rom.r).
struct Joint {
  std::string name;
  Pose6 base;
  std::vector<Fdof> fdofs;
};

enum class LimbKind { kHind, kFore };
std::string_view LimbKindName(LimbKind kind);  // "hind" or "fore"

// A right-side limb chain root -> joints[0] -> ... -> joints.back() (end effector).
struct Limb {
  std::string root;
  std::vector<Joint> joints;
  // World orientation of the root at the neutral pose (deg, R() convention).
  std::array<double, 3> world_from_root_r_deg{0, 0, 0};
  // Default step length as a multiple of hip height (§6).
  double default_step_length_hip_heights = 0;

  // Number of FDOFs over all joints.
  int FdofCount() const;
};

// The trunk joining the hind root to the fore root of a quadruped (§11).
struct Trunk {
  int vertebra_count = 0;
  double length_cm = 0;
  double mediolateral_deg = 0;  // per vertebra, +/-
  double dorsoventral_deg = 0;  // per vertebra, +/-
  std::string basis;
};

struct Model {
  std::string name;
  std::string display_name;
  std::string source;
  Limb hind;
  std::optional<Limb> fore;    // present for quadrupeds
  std::optional<Trunk> trunk;  // present exactly when fore is

  bool IsQuadruped() const { return fore.has_value(); }
  // The requested limb, or NOT_FOUND naming the field when the model lacks it.
  absl::StatusOr<const Limb*> GetLimb(LimbKind kind) const;
};

// The bounds of every model value, stated once: ValidateModel enforces them
// and the stages rely on them (the explorer's odometer holds kMaxLimbJoints
// joints). Lengths in cm, angles in degrees.
inline constexpr int kMaxLimbJoints = 32;            // joints per limb
inline constexpr int kMaxJointFdofs = 16;            // FDOFs per joint
inline constexpr int kMaxLimbFdofs = 64;             // FDOFs per limb (a GA candidate has 64 bits)
inline constexpr int kMaxVertebrae = 1000;           // trunk.vertebra_count
inline constexpr size_t kMaxModelNameLength = 128;   // model, joint and FDOF names
inline constexpr double kMaxAngleDeg = 180;          // |r_deg|, |world_from_root_r_deg|
inline constexpr double kMaxLengthCm = 1e5;          // |t_cm| and trunk.length_cm (1 km)
inline constexpr double kMaxTrunkBendDeg = 90;       // trunk.mediolateral_deg, .dorsoventral_deg
inline constexpr double kMaxStepLengthHipHeights = 10;  // default_step_length_hip_heights

// One semantic problem in a model. `field` is a path into the model message
// ("hind.joints[2].fdofs[0].max.r_deg[1]"); the server maps it to a file line.
struct ModelIssue {
  std::string field;
  std::string reason;
};

// Checks the semantic rules of §2-§3 that a well-formed file can still break,
// and the bounds above:
//   - a limb with no joints, or with no FDOF at all; more than kMaxLimbJoints
//     joints, kMaxJointFdofs FDOFs in a joint or kMaxLimbFdofs in a limb;
//   - duplicate joint names, duplicate FDOF names, names not [a-z0-9_]+ or
//     longer than kMaxModelNameLength;
//   - NaN/inf values, angles outside [-kMaxAngleDeg, kMaxAngleDeg],
//     translations outside [-kMaxLengthCm, kMaxLengthCm];
//   - an FDOF whose min equals its max on every component;
//   - FDOF neutrals that differ within a joint;
//   - a default step length outside (0, kMaxStepLengthHipHeights];
//   - fore without trunk (or the reverse), or a trunk with a vertebra count
//     outside [1, kMaxVertebrae], a length outside (0, kMaxLengthCm] or a
//     bend outside [0, kMaxTrunkBendDeg].
// Each issue names the field path and the reason, with the bound.
// Returns every issue found (empty when the model is valid). Pure function.
std::vector<ModelIssue> ValidateModel(const Model& model);

// The §3 mirror across the sagittal plane: every Pose6 (bases, keyframes and the
// root's world orientation) maps t.x -> -t.x, r.y -> -r.y, r.z -> -r.z. Applied
// to a right limb it yields the left limb.
Pose6 MirrorPose(const Pose6& pose);
Limb MirrorLimb(const Limb& limb);

}  // namespace gaga

#endif  // GAGA_CORE_MODEL_H_
