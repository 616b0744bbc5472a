// Small fixed-size linear algebra for rigid-body kinematics.
//
// Conventions (docs/method.md §1-§2):
//   - Rotations are proper 3x3 matrices stored row-major.
//   - Euler angles (rx, ry, rz) compose as R = Rz(rz) * Ry(ry) * Rx(rx): rotations
//     about fixed axes, x applied first. Body angles pitch/yaw/roll are the same
//     decomposition taken about the world's lateral (x), vertical (y) and
//     forward (z) axes.
//   - X_AB is the pose of frame B in frame A; p_AB is a position in frame A.
//
// Everything here is a value type, allocation-free and thread-compatible.
#ifndef GAGA_CORE_MATH_H_
#define GAGA_CORE_MATH_H_

#include <array>
#include <cmath>
#include <numbers>

namespace gaga {

inline constexpr double kDegToRad = std::numbers::pi / 180.0;
inline constexpr double kRadToDeg = 180.0 / std::numbers::pi;

struct Vec3 {
  double x = 0, y = 0, z = 0;

  constexpr double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  friend constexpr Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
  friend constexpr Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
  friend constexpr Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
  friend constexpr Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
};

constexpr double Dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3 Cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double Norm(Vec3 a) { return std::sqrt(Dot(a, a)); }

// Row-major 3x3 matrix.
struct Mat3 {
  std::array<double, 9> m{1, 0, 0, 0, 1, 0, 0, 0, 1};

  constexpr double operator()(int r, int c) const { return m[3 * r + c]; }
  constexpr double& operator()(int r, int c) { return m[3 * r + c]; }

  static constexpr Mat3 Identity() { return {}; }
  friend constexpr Mat3 operator*(const Mat3& a, const Mat3& b) {
    Mat3 out;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        out(r, c) = a(r, 0) * b(0, c) + a(r, 1) * b(1, c) + a(r, 2) * b(2, c);
    return out;
  }
  friend constexpr Vec3 operator*(const Mat3& a, Vec3 v) {
    return {a(0, 0) * v.x + a(0, 1) * v.y + a(0, 2) * v.z,
            a(1, 0) * v.x + a(1, 1) * v.y + a(1, 2) * v.z,
            a(2, 0) * v.x + a(2, 1) * v.y + a(2, 2) * v.z};
  }
  constexpr Mat3 Transposed() const {
    Mat3 t;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) t(r, c) = (*this)(c, r);
    return t;
  }
};

// Elementary rotations about x, y, z (angle in radians).
Mat3 RotX(double a);
Mat3 RotY(double a);
Mat3 RotZ(double a);
// R(rx, ry, rz) = Rz(rz) * Ry(ry) * Rx(rx), angles in radians.
Mat3 RotationFromEuler(Vec3 r_rad);
// Inverse of RotationFromEuler: returns (rx, ry, rz) in radians with ry in
// [-pi/2, pi/2] and rx, rz in (-pi, pi]. Uses std::atan2.
Vec3 EulerFromRotation(const Mat3& R);

// A rigid transform X = (R, p): maps a point q in the child frame to R*q + p.
struct Transform {
  Mat3 R;
  Vec3 p;

  static constexpr Transform Identity() { return {}; }
  static Transform Translation(Vec3 t) { return {Mat3::Identity(), t}; }
  static Transform Rotation(const Mat3& R) { return {R, {}}; }
  friend Transform operator*(const Transform& a, const Transform& b) {
    return {a.R * b.R, a.R * b.p + a.p};
  }
  Vec3 Apply(Vec3 q) const { return R * q + p; }
  Transform Inverse() const {
    const Mat3 Rt = R.Transposed();
    return {Rt, -(Rt * p)};
  }
};

// atan2 without libm calls: range reduction to |t| <= tan(pi/12), then the
// Taylor series of atan through t^11 (truncation error < 2e-9 rad). Matches
// std::atan2 to about 1e-8 rad for all finite inputs; returns 0 for (0, 0).
inline double FastAtan2(double y, double x) {
  constexpr double kTan15 = 0.26794919243112270;  // tan(pi/12)
  constexpr double kInvSqrt3 = 0.57735026918962576;
  const double ay = std::fabs(y), ax = std::fabs(x);
  const bool swap = ay > ax;
  const double hi = swap ? ay : ax;
  if (hi == 0.0) return 0.0;
  double t = (swap ? ax : ay) / hi;  // t in [0, 1]
  double offset = 0.0;
  if (t > kTan15) {  // atan(t) = pi/6 + atan((t - 1/sqrt3) / (1 + t/sqrt3))
    t = (t - kInvSqrt3) / (1.0 + t * kInvSqrt3);
    offset = std::numbers::pi / 6.0;
  }
  // atan(t) = t - t^3/3 + t^5/5 - ... for |t| <= tan(pi/12).
  const double t2 = t * t;
  double a = t * (1.0 + t2 * (-1.0 / 3 + t2 * (1.0 / 5 + t2 * (-1.0 / 7 + t2 * (1.0 / 9 + t2 * (-1.0 / 11 + t2 / 13))))));
  a += offset;
  if (swap) a = std::numbers::pi / 2.0 - a;
  if (x < 0) a = std::numbers::pi - a;
  return y < 0 ? -a : a;
}

// pitch, yaw, roll (radians) of a rotation, the same decomposition as
// EulerFromRotation but computed with FastAtan2 (for the exploration loop).
inline Vec3 FastEulerFromRotation(const Mat3& R) {
  const double cy = std::sqrt(R(0, 0) * R(0, 0) + R(1, 0) * R(1, 0));
  return {FastAtan2(R(2, 1), R(2, 2)), FastAtan2(-R(2, 0), cy), FastAtan2(R(1, 0), R(0, 0))};
}

}  // namespace gaga

#endif  // GAGA_CORE_MATH_H_
