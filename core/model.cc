#include "core/model.h"

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"

namespace gaga {

std::string_view LimbKindName(LimbKind kind) { return kind == LimbKind::kHind ? "hind" : "fore"; }

int Limb::FdofCount() const {
  int n = 0;
  for (const Joint& j : joints) n += static_cast<int>(j.fdofs.size());
  return n;
}

absl::StatusOr<const Limb*> Model::GetLimb(LimbKind kind) const {
  if (kind == LimbKind::kHind) return &hind;
  if (!fore) {
    return absl::NotFoundError(
        absl::StrCat("limb: model '", name, "' is a biped and has no fore limb"));
  }
  return &*fore;
}

namespace {

bool ValidName(const std::string& s) {
  if (s.empty() || s.size() > kMaxModelNameLength) return false;
  for (char c : s) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_')) return false;
  }
  return true;
}

std::string NameRule() { return absl::StrCat("must be non-empty [a-z0-9_]+, at most ", kMaxModelNameLength, " characters"); }

// An angle within [-kMaxAngleDeg, kMaxAngleDeg] (false for NaN and inf).
void CheckAngle(double r, const std::string& field, std::vector<ModelIssue>* out) {
  if (!std::isfinite(r)) {
    out->push_back({field, "angle is not a finite number"});
  } else if (r < -kMaxAngleDeg || r > kMaxAngleDeg) {
    out->push_back({field, absl::StrCat("angle ", r, " deg is outside [", -kMaxAngleDeg, ", ", kMaxAngleDeg, "]")});
  }
}

void CheckPose(const Pose6& pose, const std::string& path, std::vector<ModelIssue>* out) {
  for (int k = 0; k < 3; ++k) {
    CheckAngle(pose.r_deg[k], absl::StrCat(path, ".r_deg[", k, "]"), out);
    const double t = pose.t_cm[k];
    const std::string tp = absl::StrCat(path, ".t_cm[", k, "]");
    if (!std::isfinite(t)) {
      out->push_back({tp, "translation is not a finite number"});
    } else if (t < -kMaxLengthCm || t > kMaxLengthCm) {
      out->push_back({tp, absl::StrCat("translation ", t, " cm is outside [", -kMaxLengthCm, ", ", kMaxLengthCm, "]")});
    }
  }
}

void CheckLimb(const Limb& limb, const std::string& lp, std::set<std::string>* joint_names,
               std::set<std::string>* fdof_names, std::vector<ModelIssue>* out) {
  if (limb.joints.empty()) {
    out->push_back({absl::StrCat(lp, ".joints"), "limb has no joints"});
    return;
  }
  if (limb.joints.size() > static_cast<size_t>(kMaxLimbJoints)) {
    // The joints themselves are not checked: one issue, not thousands.
    out->push_back({absl::StrCat(lp, ".joints"),
                    absl::StrCat("limb has ", limb.joints.size(), " joints; at most ", kMaxLimbJoints, " are supported")});
    return;
  }
  if (limb.root.size() > kMaxModelNameLength) {
    out->push_back({absl::StrCat(lp, ".root"), absl::StrCat("at most ", kMaxModelNameLength, " characters")});
  }
  if (limb.FdofCount() == 0) {
    out->push_back({absl::StrCat(lp, ".joints"), "limb has no FDOF: its range of motion is a single pose"});
  } else if (limb.FdofCount() > kMaxLimbFdofs) {
    out->push_back({absl::StrCat(lp, ".joints"),
                    absl::StrCat("limb has ", limb.FdofCount(), " FDOFs; at most ", kMaxLimbFdofs, " are supported")});
  }
  const double step = limb.default_step_length_hip_heights;
  if (!(step > 0 && step <= kMaxStepLengthHipHeights)) {
    out->push_back({absl::StrCat(lp, ".default_step_length_hip_heights"),
                    absl::StrCat("must be in (0, ", kMaxStepLengthHipHeights, "] (a multiple of hip height), got ", step)});
  }
  for (int k = 0; k < 3; ++k) {
    CheckAngle(limb.world_from_root_r_deg[k], absl::StrCat(lp, ".world_from_root_r_deg[", k, "]"), out);
  }
  for (size_t i = 0; i < limb.joints.size(); ++i) {
    const Joint& joint = limb.joints[i];
    const std::string jp = absl::StrCat(lp, ".joints[", i, "]");
    if (!ValidName(joint.name)) {
      out->push_back({absl::StrCat(jp, ".name"), NameRule()});
    } else if (!joint_names->insert(joint.name).second) {
      out->push_back({absl::StrCat(jp, ".name"), absl::StrCat("duplicate joint name '", joint.name, "'")});
    }
    CheckPose(joint.base, absl::StrCat(jp, ".base"), out);
    if (joint.fdofs.size() > static_cast<size_t>(kMaxJointFdofs)) {
      out->push_back({absl::StrCat(jp, ".fdofs"), absl::StrCat("joint has ", joint.fdofs.size(), " FDOFs; at most ",
                                                               kMaxJointFdofs, " are supported")});
      continue;
    }
    for (size_t f = 0; f < joint.fdofs.size(); ++f) {
      const Fdof& fdof = joint.fdofs[f];
      const std::string fp = absl::StrCat(jp, ".fdofs[", f, "]");
      if (!ValidName(fdof.name)) {
        out->push_back({absl::StrCat(fp, ".name"), NameRule()});
      } else if (!fdof_names->insert(fdof.name).second) {
        out->push_back({absl::StrCat(fp, ".name"), absl::StrCat("duplicate FDOF name '", fdof.name, "'")});
      }
      CheckPose(fdof.min, absl::StrCat(fp, ".min"), out);
      CheckPose(fdof.neutral, absl::StrCat(fp, ".neutral"), out);
      CheckPose(fdof.max, absl::StrCat(fp, ".max"), out);
      if (fdof.min == fdof.max) {
        out->push_back({absl::StrCat(fp, ".max"),
                        "min equals max on every component: the FDOF does not move"});
      }
      if (f > 0 && !(fdof.neutral == joint.fdofs[0].neutral)) {
        out->push_back({absl::StrCat(fp, ".neutral"),
                        absl::StrCat("differs from the neutral of FDOF '", joint.fdofs[0].name,
                                     "': all FDOF neutrals of joint '", joint.name, "' must coincide (§2)")});
      }
    }
  }
}

void CheckTrunk(const Trunk& t, std::vector<ModelIssue>* out) {
  if (t.vertebra_count < 1 || t.vertebra_count > kMaxVertebrae) {
    out->push_back({"trunk.vertebra_count",
                    absl::StrCat("must be >= 1 and <= ", kMaxVertebrae, ", got ", t.vertebra_count)});
  }
  if (!(t.length_cm > 0 && t.length_cm <= kMaxLengthCm)) {
    out->push_back({"trunk.length_cm", absl::StrCat("must be in (0, ", kMaxLengthCm, "] cm, got ", t.length_cm)});
  }
  const std::pair<double, const char*> bends[] = {{t.mediolateral_deg, "trunk.mediolateral_deg"},
                                                  {t.dorsoventral_deg, "trunk.dorsoventral_deg"}};
  for (const auto& [deg, field] : bends) {
    if (!(deg >= 0 && deg <= kMaxTrunkBendDeg)) {
      out->push_back({field, absl::StrCat("must be within [0, ", kMaxTrunkBendDeg, "] deg, got ", deg)});
    }
  }
}

}  // namespace

std::vector<ModelIssue> ValidateModel(const Model& model) {
  std::vector<ModelIssue> out;
  if (!ValidName(model.name)) out.push_back({"name", NameRule()});
  std::set<std::string> joint_names, fdof_names;
  CheckLimb(model.hind, "hind", &joint_names, &fdof_names, &out);
  if (model.fore) CheckLimb(*model.fore, "fore", &joint_names, &fdof_names, &out);
  if (model.fore.has_value() != model.trunk.has_value()) {
    out.push_back({model.fore ? "trunk" : "fore",
                   "a quadruped needs both fore and trunk; a biped has neither"});
  }
  if (model.trunk) CheckTrunk(*model.trunk, &out);
  return out;
}

Pose6 MirrorPose(const Pose6& p) {
  return {{p.r_deg[0], -p.r_deg[1], -p.r_deg[2]}, {-p.t_cm[0], p.t_cm[1], p.t_cm[2]}};
}

Limb MirrorLimb(const Limb& limb) {
  Limb out = limb;
  for (Joint& j : out.joints) {
    j.base = MirrorPose(j.base);
    for (Fdof& f : j.fdofs) {
      f.min = MirrorPose(f.min);
      f.neutral = MirrorPose(f.neutral);
      f.max = MirrorPose(f.max);
    }
  }
  const auto& w = limb.world_from_root_r_deg;
  out.world_from_root_r_deg = {w[0], -w[1], -w[2]};
  return out;
}

}  // namespace gaga
