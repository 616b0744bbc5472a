// An independent reference for kinematics tests: 4x4 homogeneous matrices and
// the natural cubic spline solved as a tridiagonal system. Deliberately shares
// no code with core/ so that tests compare two implementations.
#ifndef GAGA_TESTS_CORE_REFERENCE_MATH_H_
#define GAGA_TESTS_CORE_REFERENCE_MATH_H_

#include <array>
#include <cmath>
#include <numbers>
#include <utility>
#include <vector>

#include "core/model.h"  // the plain model structs only

namespace gaga::refmath {

using Mat4 = std::array<std::array<double, 4>, 4>;

inline Mat4 Mul(const Mat4& a, const Mat4& b) {
  Mat4 c{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) c[i][j] += a[i][k] * b[k][j];
  return c;
}
inline Mat4 Eye() {
  Mat4 m{};
  for (int i = 0; i < 4; ++i) m[i][i] = 1;
  return m;
}
inline Mat4 Trans(const std::array<double, 3>& t) {
  Mat4 m = Eye();
  for (int i = 0; i < 3; ++i) m[i][3] = t[i];
  return m;
}
// Rotation by `deg` degrees about axis 0 (x), 1 (y) or 2 (z).
inline Mat4 RotAxis(int axis, double deg) {
  const double a = deg * std::numbers::pi / 180, c = std::cos(a), s = std::sin(a);
  Mat4 m = Eye();
  const int i = (axis + 1) % 3, j = (axis + 2) % 3;
  m[i][i] = c;
  m[i][j] = -s;
  m[j][i] = s;
  m[j][j] = c;
  return m;
}
// Rz * Ry * Rx, degrees.
inline Mat4 Rot(const std::array<double, 3>& r) { return Mul(RotAxis(2, r[2]), Mul(RotAxis(1, r[1]), RotAxis(0, r[0]))); }

// Gauss-Jordan inverse with partial pivoting.
inline Mat4 Inverse(Mat4 a) {
  Mat4 inv = Eye();
  for (int c = 0; c < 4; ++c) {
    int p = c;
    for (int r = c + 1; r < 4; ++r)
      if (std::fabs(a[r][c]) > std::fabs(a[p][c])) p = r;
    std::swap(a[c], a[p]);
    std::swap(inv[c], inv[p]);
    const double d = a[c][c];
    for (int k = 0; k < 4; ++k) {
      a[c][k] /= d;
      inv[c][k] /= d;
    }
    for (int r = 0; r < 4; ++r) {
      if (r == c) continue;
      const double f = a[r][c];
      for (int k = 0; k < 4; ++k) {
        a[r][k] -= f * a[c][k];
        inv[r][k] -= f * inv[c][k];
      }
    }
  }
  return inv;
}

// Natural cubic spline through the knots (x, y) evaluated at v, by solving the
// tridiagonal system for the second derivatives.
inline double Spline(const std::vector<double>& x, const std::vector<double>& y, double v) {
  const int n = static_cast<int>(x.size());
  std::vector<double> M(n, 0.0), cp(n, 0.0), dp(n, 0.0);
  for (int i = 1; i < n - 1; ++i) {
    const double h0 = x[i] - x[i - 1], h1 = x[i + 1] - x[i];
    const double a = h0, b = 2 * (h0 + h1), c = h1;
    const double d = 6 * ((y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0);
    const double den = b - a * cp[i - 1];
    cp[i] = c / den;
    dp[i] = (d - a * dp[i - 1]) / den;
  }
  for (int i = n - 2; i >= 1; --i) M[i] = dp[i] - cp[i] * M[i + 1];
  int k = 0;
  while (k < n - 2 && v > x[k + 1]) ++k;
  const double h = x[k + 1] - x[k], A = (x[k + 1] - v) / h, B = (v - x[k]) / h;
  return A * y[k] + B * y[k + 1] + ((A * A * A - A) * M[k] + (B * B * B - B) * M[k + 1]) * h * h / 6;
}

// A joint's transform at FDOF values v (one per FDOF), composed as §2 says:
// Tr(base.t) R(base.r) Tr(rom.t) R(rom.r) with rom = N + sum_i (S_i(v_i) - N_i).
inline Mat4 RefJoint(const Joint& j, const double* v) {
  std::array<double, 3> r{}, t{};
  if (!j.fdofs.empty()) {
    r = j.fdofs[0].neutral.r_deg;
    t = j.fdofs[0].neutral.t_cm;
  }
  for (size_t f = 0; f < j.fdofs.size(); ++f) {
    const Fdof& d = j.fdofs[f];
    for (int k = 0; k < 3; ++k) {
      r[k] += Spline({-1, 0, 1}, {d.min.r_deg[k], d.neutral.r_deg[k], d.max.r_deg[k]}, v[f]) - d.neutral.r_deg[k];
      t[k] += Spline({-1, 0, 1}, {d.min.t_cm[k], d.neutral.t_cm[k], d.max.t_cm[k]}, v[f]) - d.neutral.t_cm[k];
    }
  }
  return Mul(Mul(Trans(j.base.t_cm), Rot(j.base.r_deg)), Mul(Trans(t), Rot(r)));
}

}  // namespace gaga::refmath

#endif  // GAGA_TESTS_CORE_REFERENCE_MATH_H_
