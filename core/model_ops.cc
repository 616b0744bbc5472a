#include "core/model_ops.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/kinematics.h"

namespace gaga {
namespace {

Mat3 WorldFromRoot(const Limb& limb) {
  const auto& w = limb.world_from_root_r_deg;
  return RotationFromEuler({w[0] * kDegToRad, w[1] * kDegToRad, w[2] * kDegToRad});
}

int FindJoint(const Limb& limb, const std::string& name) {
  for (size_t i = 0; i < limb.joints.size(); ++i)
    if (limb.joints[i].name == name) return static_cast<int>(i);
  return -1;
}

Limb* LimbOf(Model* m, LimbKind kind) {
  if (kind == LimbKind::kHind) return &m->hind;
  return m->fore ? &*m->fore : nullptr;
}

std::string LimbList(const Model& m) { return m.IsQuadruped() ? "hind or fore" : "hind"; }

}  // namespace

void ScaleJoint(Joint* joint, const std::array<double, 3>& factors) {
  for (int a = 0; a < 3; ++a) joint->base.t_cm[a] *= factors[a];
  for (Fdof& f : joint->fdofs) {
    for (Pose6* p : {&f.min, &f.neutral, &f.max})
      for (int a = 0; a < 3; ++a) p->t_cm[a] *= factors[a];
  }
}

void HoldFdofAtNeutral(Fdof* fdof) {
  fdof->min = fdof->neutral;
  fdof->max = fdof->neutral;
}

double NeutralRootHeightCm(const Limb& limb) {
  const std::vector<double> zeros(limb.FdofCount(), 0.0);
  return -(WorldFromRoot(limb) * ChainTransform(limb, zeros).p).y;
}

double NeutralJointHeightCm(const Limb& limb, int index) {
  const std::vector<double> zeros(limb.FdofCount(), 0.0);
  const Transform X_WR0{WorldFromRoot(limb), {0.0, NeutralRootHeightCm(limb), 0.0}};
  return JointWorldPoses(limb, zeros, X_WR0)[index].p.y;
}

absl::StatusOr<AnkleHeightReport> ApplyAnkleHeight(Limb* limb, const std::string& joint, double factor,
                                                   double tolerance_cm) {
  const int ankle = FindJoint(*limb, joint);
  if (ankle < 0) {
    return absl::InvalidArgumentError(absl::StrCat("ankle_height.joint: the limb has no joint '", joint, "'"));
  }
  if (ankle + 1 >= static_cast<int>(limb->joints.size())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ankle_height.joint: '", joint,
        "' is the limb's end effector: the model has no element distal to it to scale (its foot is not modelled)"));
  }
  if (!(factor > 0) || !std::isfinite(factor)) {
    return absl::InvalidArgumentError(absl::StrCat("ankle_height.factor: must be > 0, got ", factor));
  }
  AnkleHeightReport r;
  r.hip_height_before_cm = NeutralRootHeightCm(*limb);
  r.ankle_height_before_cm = NeutralJointHeightCm(*limb, ankle);
  for (size_t j = ankle + 1; j < limb->joints.size(); ++j) ScaleJoint(&limb->joints[j], {factor, factor, factor});
  // With the distal elements fixed, the root height is affine in the crus
  // factor c (the ankle's base and FDOF translations enter linearly), so two
  // evaluations give the exact c; one Newton step then absorbs rounding.
  auto height_with = [&](double c) {
    Limb trial = *limb;
    ScaleJoint(&trial.joints[ankle], {c, c, c});
    return NeutralRootHeightCm(trial);
  };
  const double h0 = height_with(0.0), h1 = height_with(1.0);
  const double slope = h1 - h0;
  if (!(std::abs(slope) > 1e-9)) {
    return absl::FailedPreconditionError(
        "ankle_height.factor: the crus does not change the hip height (it is horizontal at neutral), so it cannot "
        "compensate the ankle height");
  }
  double c = (r.hip_height_before_cm - h0) / slope;
  if (std::isfinite(c) && c > 0) c += (r.hip_height_before_cm - height_with(c)) / slope;
  if (!(c > 0) || !std::isfinite(c)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "ankle_height.factor: ", factor, " makes the elements distal to '", joint,
        "' so long that the crus would need the non-positive factor ", c, " to keep the hip height; use a smaller factor"));
  }
  ScaleJoint(&limb->joints[ankle], {c, c, c});
  r.crus_factor = c;
  r.hip_height_after_cm = NeutralRootHeightCm(*limb);
  r.ankle_height_after_cm = NeutralJointHeightCm(*limb, ankle);
  if (!(std::abs(r.hip_height_after_cm - r.hip_height_before_cm) <= tolerance_cm)) {
    return absl::FailedPreconditionError(absl::StrCat("ankle_height.tolerance_cm: the hip height changed by ",
                                                      r.hip_height_after_cm - r.hip_height_before_cm,
                                                      " cm, more than ", tolerance_cm, " cm"));
  }
  return r;
}

absl::StatusOr<Model> ApplyModelOptions(const Model& model, const ModelOptions& options,
                                        std::vector<ModelIssue>* issues, AnkleHeightReport* ankle) {
  Model out = model;
  std::vector<ModelIssue> found;
  for (size_t i = 0; i < options.scale.size(); ++i) {
    const ScaleOp& op = options.scale[i];
    const std::string field = absl::StrCat("scale[", i, "]");
    bool bad_factor = false;
    for (double f : op.factors) bad_factor |= !(f > 0) || !std::isfinite(f);
    if (bad_factor) {
      found.push_back({absl::StrCat(field, ".factors"), "every factor must be finite and > 0"});
      continue;
    }
    std::vector<Limb*> limbs;
    if (op.limb) {
      Limb* l = LimbOf(&out, *op.limb);
      if (!l) {
        found.push_back({absl::StrCat(field, ".limb"), absl::StrCat("model '", model.name, "' has no fore limb")});
        continue;
      }
      limbs.push_back(l);
    } else {
      limbs.push_back(&out.hind);
      if (out.fore) limbs.push_back(&*out.fore);
    }
    Joint* target = nullptr;
    for (Limb* l : limbs) {
      const int j = FindJoint(*l, op.joint);
      if (j >= 0) {
        target = &l->joints[j];
        break;
      }
    }
    if (!target) {
      found.push_back({absl::StrCat(field, ".joint"),
                       absl::StrCat("no joint '", op.joint, "' in the ",
                                    op.limb ? std::string(LimbKindName(*op.limb)) : LimbList(model), " limb of '",
                                    model.name, "'")});
      continue;
    }
    ScaleJoint(target, op.factors);
  }
  if (options.ankle_height) {
    const AnkleHeightOp& op = *options.ankle_height;
    Limb* l = LimbOf(&out, op.limb);
    if (!l) {
      found.push_back({"ankle_height.limb", absl::StrCat("model '", model.name, "' has no fore limb")});
    } else {
      const std::string joint = !op.joint.empty() ? op.joint : op.limb == LimbKind::kHind ? "ankle" : "wrist";
      absl::StatusOr<AnkleHeightReport> r = ApplyAnkleHeight(l, joint, op.factor, op.tolerance_cm);
      if (!r.ok()) {
        const std::string msg(r.status().message());
        const size_t colon = msg.find(": ");
        found.push_back({msg.substr(0, colon), msg.substr(colon + 2)});
      } else if (ankle) {
        *ankle = *r;
      }
    }
  }
  for (size_t i = 0; i < options.remove_fdofs.size(); ++i) {
    const std::string& ref = options.remove_fdofs[i].name;
    const std::string field = absl::StrCat("remove_fdofs[", i, "]");
    std::string name = ref;
    std::vector<Limb*> limbs;
    const size_t dot = ref.find('.');
    if (dot != std::string::npos) {
      const std::string limb = ref.substr(0, dot);
      name = ref.substr(dot + 1);
      Limb* l = limb == "hind" ? &out.hind : limb == "fore" && out.fore ? &*out.fore : nullptr;
      if (!l) {
        found.push_back({field, absl::StrCat("'", limb, "' is not a limb of '", model.name, "' (", LimbList(model), ")")});
        continue;
      }
      limbs.push_back(l);
    } else {
      limbs.push_back(&out.hind);
      if (out.fore) limbs.push_back(&*out.fore);
    }
    Fdof* target = nullptr;
    for (Limb* l : limbs)
      for (Joint& j : l->joints)
        for (Fdof& f : j.fdofs)
          if (f.name == name && !target) target = &f;
    if (!target) {
      found.push_back({field, absl::StrCat("no FDOF '", ref, "' in model '", model.name, "'")});
      continue;
    }
    HoldFdofAtNeutral(target);
  }
  if (issues) *issues = found;
  if (!found.empty()) {
    std::vector<std::string> parts;
    for (const ModelIssue& m : found) parts.push_back(absl::StrCat(m.field, ": ", m.reason));
    return absl::InvalidArgumentError(absl::StrJoin(parts, "; "));
  }
  return out;
}

}  // namespace gaga
