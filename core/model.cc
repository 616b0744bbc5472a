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
  if (s.empty()) return false;
  for (char c : s) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_')) return false;
  }
  return true;
}

void CheckPose(const Pose6& pose, const std::string& path, std::vector<ModelIssue>* out) {
  for (int k = 0; k < 3; ++k) {
    const double r = pose.r_deg[k];
    const std::string rp = absl::StrCat(path, ".r_deg[", k, "]");
    if (!std::isfinite(r)) {
      out->push_back({rp, "angle is not a finite number"});
    } else if (r < -180.0 || r > 180.0) {
      out->push_back({rp, absl::StrCat("angle ", r, " deg is outside [-180, 180]")});
    }
    if (!std::isfinite(pose.t_cm[k])) {
      out->push_back({absl::StrCat(path, ".t_cm[", k, "]"), "translation is not a finite number"});
    }
  }
}

void CheckLimb(const Limb& limb, const std::string& lp, std::set<std::string>* joint_names,
               std::set<std::string>* fdof_names, std::vector<ModelIssue>* out) {
  if (limb.joints.empty()) {
    out->push_back({absl::StrCat(lp, ".joints"), "limb has no joints"});
    return;
  }
  if (limb.FdofCount() == 0) {
    out->push_back({absl::StrCat(lp, ".joints"), "limb has no FDOF: its range of motion is a single pose"});
  }
  if (!(limb.default_step_length_hip_heights > 0)) {
    out->push_back({absl::StrCat(lp, ".default_step_length_hip_heights"),
                    "must be > 0 (a multiple of hip height)"});
  }
  for (int k = 0; k < 3; ++k) {
    const double r = limb.world_from_root_r_deg[k];
    if (!std::isfinite(r) || r < -180.0 || r > 180.0) {
      out->push_back({absl::StrCat(lp, ".world_from_root_r_deg[", k, "]"),
                      "angle must be finite and within [-180, 180]"});
    }
  }
  for (size_t i = 0; i < limb.joints.size(); ++i) {
    const Joint& joint = limb.joints[i];
    const std::string jp = absl::StrCat(lp, ".joints[", i, "]");
    if (!ValidName(joint.name)) {
      out->push_back({absl::StrCat(jp, ".name"), "must be non-empty [a-z0-9_]+"});
    } else if (!joint_names->insert(joint.name).second) {
      out->push_back({absl::StrCat(jp, ".name"), absl::StrCat("duplicate joint name '", joint.name, "'")});
    }
    CheckPose(joint.base, absl::StrCat(jp, ".base"), out);
    for (size_t f = 0; f < joint.fdofs.size(); ++f) {
      const Fdof& fdof = joint.fdofs[f];
      const std::string fp = absl::StrCat(jp, ".fdofs[", f, "]");
      if (!ValidName(fdof.name)) {
        out->push_back({absl::StrCat(fp, ".name"), "must be non-empty [a-z0-9_]+"});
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

}  // namespace

std::vector<ModelIssue> ValidateModel(const Model& model) {
  std::vector<ModelIssue> out;
  if (!ValidName(model.name)) out.push_back({"name", "must be non-empty [a-z0-9_]+"});
  std::set<std::string> joint_names, fdof_names;
  CheckLimb(model.hind, "hind", &joint_names, &fdof_names, &out);
  if (model.fore) CheckLimb(*model.fore, "fore", &joint_names, &fdof_names, &out);
  if (model.fore.has_value() != model.trunk.has_value()) {
    out.push_back({model.fore ? "trunk" : "fore",
                   "a quadruped needs both fore and trunk; a biped has neither"});
  }
  if (model.trunk) {
    const Trunk& t = *model.trunk;
    if (t.vertebra_count < 1) out.push_back({"trunk.vertebra_count", "must be >= 1"});
    if (!(t.length_cm > 0) || !std::isfinite(t.length_cm)) out.push_back({"trunk.length_cm", "must be > 0"});
    if (!(t.mediolateral_deg >= 0 && t.mediolateral_deg <= 90))
      out.push_back({"trunk.mediolateral_deg", "must be within [0, 90]"});
    if (!(t.dorsoventral_deg >= 0 && t.dorsoventral_deg <= 90))
      out.push_back({"trunk.dorsoventral_deg", "must be within [0, 90]"});
  }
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
