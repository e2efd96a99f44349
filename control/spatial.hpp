#pragma once
// Spatial algebra (Featherstone) with fixed-size Eigen types. Conventions (docs/model.md):
//   motion vector  [linear; angular]   (velocity of the frame origin, angular velocity)
//   force vector   [force; torque]     (torque about the frame origin)
//   Se3 aMb maps coordinates in frame b to frame a: p_a = R p_b + t.
// Everything here is header-only, noexcept and allocation-free.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>

namespace comand::control {

using Vector3 = Eigen::Vector3d;
using Matrix3 = Eigen::Matrix3d;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Matrix6X = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using Matrix3X = Eigen::Matrix<double, 3, Eigen::Dynamic>;

// Rigid transform aMb (rotation and translation of frame b expressed in frame a).
struct Se3 {
  Matrix3 rotation = Matrix3::Identity();
  Vector3 translation = Vector3::Zero();

  [[nodiscard]] static Se3 identity() noexcept { return {}; }
  [[nodiscard]] Se3 operator*(const Se3& other) const noexcept {
    return {rotation * other.rotation, rotation * other.translation + translation};
  }
  [[nodiscard]] Se3 inverse() const noexcept {
    const Matrix3 rt = rotation.transpose();
    return {rt, -(rt * translation)};
  }
  // Point given in b, returned in a.
  [[nodiscard]] Vector3 act(const Vector3& p) const noexcept { return rotation * p + translation; }
};

[[nodiscard]] inline Matrix3 skew(const Vector3& w) noexcept {
  Matrix3 s;
  s << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return s;
}

// Rotation by angle_rad about a unit axis (Rodrigues).
[[nodiscard]] inline Matrix3 axis_rotation(const Vector3& unit_axis, double angle_rad) noexcept {
  // R = c I + s [a]x + (1 - c) a aᵀ (equal to I + s K + (1 - c) K² for a unit axis, no 3x3 product).
  const double s = std::sin(angle_rad);
  const double c = std::cos(angle_rad);
  const Vector3 a = unit_axis;
  const Vector3 sa = s * a;
  const Vector3 ta = (1.0 - c) * a;
  Matrix3 r;
  r(0, 0) = c + ta.x() * a.x();
  r(1, 1) = c + ta.y() * a.y();
  r(2, 2) = c + ta.z() * a.z();
  const double xy = ta.x() * a.y();
  const double xz = ta.x() * a.z();
  const double yz = ta.y() * a.z();
  r(0, 1) = xy - sa.z();
  r(1, 0) = xy + sa.z();
  r(0, 2) = xz + sa.y();
  r(2, 0) = xz - sa.y();
  r(1, 2) = yz - sa.x();
  r(2, 1) = yz + sa.x();
  return r;
}

// Motion vector given in frame b, returned in frame a (m = aMb).
[[nodiscard]] inline Vector6 motion_act(const Se3& m, const Vector6& v) noexcept {
  Vector6 out;
  out.tail<3>() = m.rotation * v.tail<3>();
  out.head<3>() = m.rotation * v.head<3>() + m.translation.cross(out.tail<3>());
  return out;
}
// Motion vector given in frame a, returned in frame b (m = aMb).
[[nodiscard]] inline Vector6 motion_act_inv(const Se3& m, const Vector6& v) noexcept {
  Vector6 out;
  out.tail<3>() = m.rotation.transpose() * v.tail<3>();
  out.head<3>() = m.rotation.transpose() * (v.head<3>() - m.translation.cross(v.tail<3>()));
  return out;
}
// Force vector given in frame b, returned in frame a (m = aMb).
[[nodiscard]] inline Vector6 force_act(const Se3& m, const Vector6& f) noexcept {
  Vector6 out;
  out.head<3>() = m.rotation * f.head<3>();
  out.tail<3>() = m.rotation * f.tail<3>() + m.translation.cross(out.head<3>());
  return out;
}
// Force vector given in frame a, returned in frame b (m = aMb).
[[nodiscard]] inline Vector6 force_act_inv(const Se3& m, const Vector6& f) noexcept {
  Vector6 out;
  out.head<3>() = m.rotation.transpose() * f.head<3>();
  out.tail<3>() = m.rotation.transpose() * (f.tail<3>() - m.translation.cross(f.head<3>()));
  return out;
}

// Spatial cross product of motions v x m.
[[nodiscard]] inline Vector6 motion_cross(const Vector6& v, const Vector6& m) noexcept {
  Vector6 out;
  out.head<3>() = v.tail<3>().cross(m.head<3>()) + v.head<3>().cross(m.tail<3>());
  out.tail<3>() = v.tail<3>().cross(m.tail<3>());
  return out;
}
// Spatial cross product of a motion with a force v x* f.
[[nodiscard]] inline Vector6 force_cross(const Vector6& v, const Vector6& f) noexcept {
  Vector6 out;
  out.head<3>() = v.tail<3>().cross(f.head<3>());
  out.tail<3>() = v.tail<3>().cross(f.tail<3>()) + v.head<3>().cross(f.head<3>());
  return out;
}

// 6x6 matrix of motion_act_inv(m, .) (maps motion from frame a to frame b).
[[nodiscard]] inline Matrix6 motion_act_inv_matrix(const Se3& m) noexcept {
  const Matrix3 rt = m.rotation.transpose();
  Matrix6 x;
  x.topLeftCorner<3, 3>() = rt;
  x.topRightCorner<3, 3>() = -rt * skew(m.translation);
  x.bottomLeftCorner<3, 3>().setZero();
  x.bottomRightCorner<3, 3>() = rt;
  return x;
}

// Spatial inertia about the body origin, body axes, from mass (kg), centre of mass (m, body frame)
// and rotational inertia about the centre of mass (kg m^2, body axes).
[[nodiscard]] inline Matrix6 spatial_inertia(double mass_kg, const Vector3& com,
                                             const Matrix3& inertia_com) noexcept {
  const Matrix3 c = skew(com);
  Matrix6 y;
  y.topLeftCorner<3, 3>() = mass_kg * Matrix3::Identity();
  y.topRightCorner<3, 3>() = -mass_kg * c;
  y.bottomLeftCorner<3, 3>() = mass_kg * c;
  y.bottomRightCorner<3, 3>() = inertia_com - mass_kg * c * c;
  return y;
}

// Spatial inertia given in frame b, returned in frame a (m = aMb): X^T Y X with X = bXa.
[[nodiscard]] inline Matrix6 inertia_act(const Se3& m, const Matrix6& y) noexcept {
  const Matrix6 x = motion_act_inv_matrix(m);
  return x.transpose() * y * x;
}

// Spatial inertia in compact form about a frame origin: mass, first moment h = m c and rotational
// inertia about the origin. Cheaper to transform than the 6x6 matrix (composite inertias in CRBA).
struct RigidInertia {
  double mass = 0.0;
  Vector3 first_moment = Vector3::Zero();
  Matrix3 rotational = Matrix3::Zero();  // about the origin, frame axes

  [[nodiscard]] static RigidInertia from_matrix(const Matrix6& y) noexcept {
    const Matrix3 hx = y.bottomLeftCorner<3, 3>();
    return {y(0, 0), Vector3(hx(2, 1), hx(0, 2), hx(1, 0)), y.bottomRightCorner<3, 3>()};
  }
  [[nodiscard]] Matrix6 matrix() const noexcept {
    const Matrix3 hx = skew(first_moment);
    Matrix6 y;
    y.topLeftCorner<3, 3>() = mass * Matrix3::Identity();
    y.topRightCorner<3, 3>() = -hx;
    y.bottomLeftCorner<3, 3>() = hx;
    y.bottomRightCorner<3, 3>() = rotational;
    return y;
  }
  // Force (momentum) of a motion: Y [v; w] = [m v - h x w; I w + h x v].
  [[nodiscard]] Vector6 operator*(const Vector6& m) const noexcept {
    Vector6 f;
    f.head<3>() = mass * m.head<3>() - first_moment.cross(m.tail<3>());
    f.tail<3>() = rotational * m.tail<3>() + first_moment.cross(m.head<3>());
    return f;
  }
  // This inertia (given in frame b) expressed in frame a, m = aMb. With h = R h_b and t the
  // translation: I_a = R I_b Rᵀ + (2 tᵀh + m tᵀt) 1 − (h tᵀ + t hᵀ) − m t tᵀ; only the upper
  // triangle is computed and mirrored, so the result is exactly symmetric.
  [[nodiscard]] RigidInertia act(const Se3& m) const noexcept {
    const Matrix3& r = m.rotation;
    const Vector3& t = m.translation;
    const Vector3 h = r * first_moment;
    const Matrix3 ri = r * rotational;
    const Vector3 mt = mass * t;
    const Vector3 k = 2.0 * h + mt;  // (h tᵀ + t hᵀ + m t tᵀ)_rc = h_r t_c + t_r (h_c + m t_c)
    const double diag = t.dot(k);
    RigidInertia out;
    out.mass = mass;
    out.first_moment = h + mt;
    for (int c = 0; c < 3; ++c) {
      for (int row = 0; row <= c; ++row) {
        double v = ri.row(row).dot(r.row(c)) - h(row) * t(c) - t(row) * (h(c) + mt(c));
        if (row == c) v += diag;
        out.rotational(row, c) = v;
        out.rotational(c, row) = v;
      }
    }
    return out;
  }
  RigidInertia& operator+=(const RigidInertia& o) noexcept {
    mass += o.mass;
    first_moment += o.first_moment;
    rotational += o.rotational;
    return *this;
  }
};

// SO(3) exponential of a rotation vector (rad).
[[nodiscard]] inline Matrix3 exp3(const Vector3& w) noexcept {
  const double theta = w.norm();
  if (theta < 1e-12) return Matrix3::Identity() + skew(w);
  return axis_rotation(w / theta, theta);
}

// SO(3) logarithm: rotation vector (rad) of R, angle in [0, pi].
[[nodiscard]] inline Vector3 log3(const Matrix3& r) noexcept {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

// SE(3) exponential of a twist [v; w] (Pinocchio's exp6): the pose reached after unit time at
// constant body twist.
[[nodiscard]] inline Se3 exp6(const Vector6& twist) noexcept {
  const Vector3 v = twist.head<3>();
  const Vector3 w = twist.tail<3>();
  const double theta = w.norm();
  const Matrix3 k = skew(w);
  Matrix3 left;
  if (theta < 1e-6) {
    left = Matrix3::Identity() + 0.5 * k + (1.0 / 6.0) * (k * k);
  } else {
    const double t2 = theta * theta;
    left = Matrix3::Identity() + ((1.0 - std::cos(theta)) / t2) * k +
           ((theta - std::sin(theta)) / (t2 * theta)) * (k * k);
  }
  return {exp3(w), left * v};
}

// SE(3) logarithm: the twist [v; w] with exp6(twist) = m.
[[nodiscard]] inline Vector6 log6(const Se3& m) noexcept {
  const Vector3 w = log3(m.rotation);
  const double theta = w.norm();
  const Matrix3 k = skew(w);
  Matrix3 left_inv;
  if (theta < 1e-6) {
    left_inv = Matrix3::Identity() - 0.5 * k + (1.0 / 12.0) * (k * k);
  } else {
    const double half = 0.5 * theta;
    const double coef = (1.0 - half * std::cos(half) / std::sin(half)) / (theta * theta);
    left_inv = Matrix3::Identity() - 0.5 * k + coef * (k * k);
  }
  Vector6 out;
  out.head<3>() = left_inv * m.translation;
  out.tail<3>() = w;
  return out;
}

}  // namespace comand::control
