#include "core/kinematics.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace gaga {

// Natural cubic spline, knots at -1, 0, 1 (h = 1), M0 = M2 = 0:
// on [x_i, x_i+1] with u = v - x_i,
//   S = (1-u) y_i + u y_i+1 + ((1-u)^3 - (1-u)) M_i / 6 + (u^3 - u) M_i+1 / 6.
double NaturalSpline3(double y_min, double y_neutral, double y_max, double v) {
  const double m1 = 1.5 * (y_min - 2.0 * y_neutral + y_max);
  if (v <= 0.0) {
    const double u = v + 1.0;
    return (1.0 - u) * y_min + u * y_neutral + (u * u * u - u) * m1 / 6.0;
  }
  const double w = 1.0 - v;
  return w * y_neutral + v * y_max + (w * w * w - w) * m1 / 6.0;
}

Pose6 EvaluateFdof(const Fdof& f, double v) {
  Pose6 out;
  for (int k = 0; k < 3; ++k) {
    out.r_deg[k] = NaturalSpline3(f.min.r_deg[k], f.neutral.r_deg[k], f.max.r_deg[k], v);
    out.t_cm[k] = NaturalSpline3(f.min.t_cm[k], f.neutral.t_cm[k], f.max.t_cm[k], v);
  }
  return out;
}

Pose6 RomConfiguration(const Joint& joint, std::span<const double> values) {
  Pose6 c;
  if (joint.fdofs.empty()) return c;
  c = joint.fdofs[0].neutral;
  for (size_t i = 0; i < joint.fdofs.size(); ++i) {
    const Fdof& f = joint.fdofs[i];
    const Pose6 s = EvaluateFdof(f, values[i]);
    for (int k = 0; k < 3; ++k) {
      c.r_deg[k] += s.r_deg[k] - f.neutral.r_deg[k];
      c.t_cm[k] += s.t_cm[k] - f.neutral.t_cm[k];
    }
  }
  return c;
}

Transform PoseTransform(const Pose6& pose) {
  const Vec3 r{pose.r_deg[0] * kDegToRad, pose.r_deg[1] * kDegToRad, pose.r_deg[2] * kDegToRad};
  return {RotationFromEuler(r), {pose.t_cm[0], pose.t_cm[1], pose.t_cm[2]}};
}

Transform JointTransform(const Joint& joint, std::span<const double> values) {
  return PoseTransform(joint.base) * PoseTransform(RomConfiguration(joint, values));
}

Transform ChainTransform(const Limb& limb, std::span<const double> values) {
  Transform M = Transform::Identity();
  size_t offset = 0;
  for (const Joint& j : limb.joints) {
    M = M * JointTransform(j, values.subspan(offset, j.fdofs.size()));
    offset += j.fdofs.size();
  }
  return M;
}

LimbChain::LimbChain(const Limb& limb) : limb_(limb) {
  offset_.push_back(0);
  for (size_t j = 0; j < limb_.joints.size(); ++j) {
    base_.push_back(PoseTransform(limb_.joints[j].base));
    offset_.push_back(offset_.back() + static_cast<int>(limb_.joints[j].fdofs.size()));
    joint_of_.insert(joint_of_.end(), limb_.joints[j].fdofs.size(), static_cast<int>(j));
  }
}

Transform LimbChain::JointAt(int j, std::span<const double> values) const {
  const Joint& joint = limb_.joints[j];
  return base_[j] * PoseTransform(RomConfiguration(joint, values.subspan(offset_[j], joint.fdofs.size())));
}

Transform LimbChain::Evaluate(std::span<const double> values) const {
  Transform M = Transform::Identity();
  for (int j = 0; j < static_cast<int>(base_.size()); ++j) M = M * JointAt(j, values);
  return M;
}

Transform LimbChain::Evaluate(std::span<const double> values, ChainScratch* s) const {
  const int n = static_cast<int>(base_.size());
  s->values.assign(values.begin(), values.end());
  s->joint.resize(n);
  s->before.resize(n);
  Transform M = Transform::Identity();
  for (int j = 0; j < n; ++j) {
    s->before[j] = M;
    s->joint[j] = JointAt(j, values);
    M = M * s->joint[j];
  }
  return M;
}

Transform LimbChain::EvaluateWith(ChainScratch* s, int k, double v) const {
  const int j0 = joint_of_[k], n = static_cast<int>(base_.size());
  const double kept = s->values[k];
  s->values[k] = v;
  Transform M = s->before[j0] * JointAt(j0, s->values);
  s->values[k] = kept;
  for (int j = j0 + 1; j < n; ++j) M = M * s->joint[j];
  return M;
}

std::vector<Transform> JointWorldPoses(const Limb& limb, std::span<const double> values,
                                       const Transform& X_WR) {
  std::vector<Transform> out;
  out.reserve(limb.joints.size());
  Transform X = X_WR;
  size_t offset = 0;
  for (const Joint& j : limb.joints) {
    X = X * JointTransform(j, values.subspan(offset, j.fdofs.size()));
    offset += j.fdofs.size();
    out.push_back(X);
  }
  return out;
}

absl::StatusOr<NeutralPlacement> ComputeNeutralPlacement(const Limb& limb) {
  const std::vector<double> zeros(limb.FdofCount(), 0.0);
  const Transform M0 = ChainTransform(limb, zeros);
  const auto& w = limb.world_from_root_r_deg;
  const Mat3 R_WR0 = RotationFromEuler({w[0] * kDegToRad, w[1] * kDegToRad, w[2] * kDegToRad});
  // Root at (0, h, 0) with h chosen so that the end effector lands on y = 0.
  const Vec3 p_WE_rel = R_WR0 * M0.p;
  const double h = -p_WE_rel.y;
  if (!(h > 0.0)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "world_from_root_r_deg: with this root orientation the neutral end effector is ", -h,
        " cm above the root, not below it"));
  }
  NeutralPlacement out;
  out.X_WR0 = {R_WR0, {0.0, h, 0.0}};
  out.X_WE0 = out.X_WR0 * M0;
  out.hip_height_cm = h;
  return out;
}

Transform RootPoseWithFixedEndEffector(const Limb& limb, const NeutralPlacement& neutral,
                                       std::span<const double> values) {
  return neutral.X_WE0 * ChainTransform(limb, values).Inverse();
}

Vec3 BodyAngles(const Mat3& R_WR, const Mat3& R_WR0) {
  return EulerFromRotation(R_WR * R_WR0.Transposed());
}

absl::StatusOr<std::array<double, 3>> SolveStandingOrientation(const Limb& limb, Vec3 rightward_root) {
  const double n = Norm(rightward_root);
  if (!(n > 0)) return absl::InvalidArgumentError("rightward_root must be non-zero");
  const Vec3 a = (1.0 / n) * rightward_root;
  const Vec3 target{-1, 0, 0};
  // Minimal rotation taking a onto target (Rodrigues), or a half turn about y
  // when a is already opposite to it.
  Mat3 R_align;
  const Vec3 axis = Cross(a, target);
  const double s = Norm(axis), c = Dot(a, target);
  if (s < 1e-12) {
    R_align = c > 0 ? Mat3::Identity() : RotY(std::numbers::pi);
  } else {
    const Vec3 k = (1.0 / s) * axis;
    const Mat3 K{{0, -k.z, k.y, k.z, 0, -k.x, -k.y, k.x, 0}};
    const Mat3 K2 = K * K;
    for (int i = 0; i < 9; ++i) R_align.m[i] = (i % 4 == 0 ? 1.0 : 0.0) + s * K.m[i] + (1 - c) * K2.m[i];
  }
  const std::vector<double> zeros(limb.FdofCount(), 0.0);
  const Vec3 d = R_align * ChainTransform(limb, zeros).p;
  // Rx(theta) maps (y, z) to (y c - z s, y s + z c): pick theta with z' = 0, y' < 0.
  if (std::hypot(d.y, d.z) < 1e-9) {
    return absl::FailedPreconditionError("the neutral end effector lies on the lateral axis of the root");
  }
  const double theta = std::atan2(d.z, -d.y);  // rotates (d.y, d.z) onto (-|.|, 0)
  const Vec3 e = EulerFromRotation(RotX(theta) * R_align);
  return std::array<double, 3>{e.x * kRadToDeg, e.y * kRadToDeg, e.z * kRadToDeg};
}

}  // namespace gaga
