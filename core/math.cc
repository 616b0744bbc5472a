#include "core/math.h"

namespace gaga {

Mat3 RotX(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return {{1, 0, 0, 0, c, -s, 0, s, c}};
}
Mat3 RotY(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return {{c, 0, s, 0, 1, 0, -s, 0, c}};
}
Mat3 RotZ(double a) {
  const double c = std::cos(a), s = std::sin(a);
  return {{c, -s, 0, s, c, 0, 0, 0, 1}};
}

Mat3 RotationFromEuler(Vec3 r_rad) { return RotZ(r_rad.z) * RotY(r_rad.y) * RotX(r_rad.x); }

// For R = Rz(c) Ry(b) Rx(a): R20 = -sin b, R21 = cos b sin a, R22 = cos b cos a,
// R10 = sin c cos b, R00 = cos c cos b.
Vec3 EulerFromRotation(const Mat3& R) {
  const double cy = std::sqrt(R(0, 0) * R(0, 0) + R(1, 0) * R(1, 0));
  return {std::atan2(R(2, 1), R(2, 2)), std::atan2(-R(2, 0), cy), std::atan2(R(1, 0), R(0, 0))};
}

}  // namespace gaga
