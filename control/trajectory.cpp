#include "control/trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace comand::control {

Sample1 swing_height(double t_s, double duration_s, double clearance_m) noexcept {
  if (duration_s <= 0.0) return {};
  const double t = std::clamp(t_s, 0.0, duration_s);
  const double w = std::numbers::pi / duration_s;
  const double s = std::sin(w * t);
  const double c = std::cos(w * t);
  // z = h s³, ż = 3 h ω s² c, z̈ = 3 h ω² (2 s c² − s³).
  return {clearance_m * s * s * s, 3.0 * clearance_m * w * s * s * c,
          3.0 * clearance_m * w * w * (2.0 * s * c * c - s * s * s)};
}

Sample1 min_jerk(double t_s, double duration_s) noexcept {
  if (duration_s <= 0.0) return {1.0, 0.0, 0.0};
  const double u = std::clamp(t_s / duration_s, 0.0, 1.0);
  const double u2 = u * u;
  const double u3 = u2 * u;
  const double t1 = 1.0 / duration_s;
  return {u3 * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - 2.0 * u + u2) * t1,
          60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) * t1 * t1};
}

Sample1 quintic_to_rest(double p0, double v0, double a0, double p1, double duration_s,
                        double t_s) noexcept {
  const double big_t = duration_s;
  if (big_t <= 0.0) return {p1, 0.0, 0.0};
  const double t = std::clamp(t_s, 0.0, big_t);
  // p(t) = c0 + c1 t + c2 t² + c3 t³ + c4 t⁴ + c5 t⁵ with p(T) = p1, ṗ(T) = p̈(T) = 0.
  const double c0 = p0, c1 = v0, c2 = 0.5 * a0;
  const double t2 = big_t * big_t, t3 = t2 * big_t, t4 = t3 * big_t, t5 = t4 * big_t;
  const double h = p1 - p0;
  const double c3 = (20.0 * h - 12.0 * v0 * big_t - 3.0 * a0 * t2) / (2.0 * t3);
  const double c4 = (-30.0 * h + 16.0 * v0 * big_t + 3.0 * a0 * t2) / (2.0 * t4);
  const double c5 = (12.0 * h - 6.0 * v0 * big_t - a0 * t2) / (2.0 * t5);
  const double tt = t * t, ttt = tt * t;
  return {c0 + c1 * t + c2 * tt + c3 * ttt + c4 * tt * tt + c5 * tt * ttt,
          c1 + 2 * c2 * t + 3 * c3 * tt + 4 * c4 * ttt + 5 * c5 * tt * tt,
          2 * c2 + 6 * c3 * t + 12 * c4 * tt + 20 * c5 * ttt};
}

void SwingReference::start(const Eigen::Vector3d& p0, double duration_s, double freeze_s) noexcept {
  sample_ = Sample3{};
  sample_.p = p0;
  target_ = p0;
  remaining_s_ = std::max(duration_s, 0.0);
  freeze_s_ = std::clamp(freeze_s, 0.0, remaining_s_);
}

void SwingReference::retime(double remaining_s) noexcept {
  if (frozen() || !std::isfinite(remaining_s)) return;
  remaining_s_ = std::max(remaining_s, freeze_s_);
}

const Sample3& SwingReference::advance(const Eigen::Vector3d& target, double dt_s) noexcept {
  if (!frozen() && target.allFinite()) target_ = target;
  if (remaining_s_ <= dt_s) {
    sample_.p = target_;
    sample_.v.setZero();
    sample_.a.setZero();
    remaining_s_ = 0.0;
    return sample_;
  }
  for (int k = 0; k < 3; ++k) {
    const Sample1 s =
        quintic_to_rest(sample_.p(k), sample_.v(k), sample_.a(k), target_(k), remaining_s_, dt_s);
    sample_.p(k) = s.p;
    sample_.v(k) = s.v;
    sample_.a(k) = s.a;
  }
  remaining_s_ -= dt_s;
  return sample_;
}

Eigen::Vector3d rotation_vector(const Eigen::Quaterniond& q_in) noexcept {
  Eigen::Quaterniond q = q_in;
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // shortest rotation
  const double sin_half = q.vec().norm();
  if (sin_half < 1e-12) return 2.0 * q.vec();  // small-angle limit
  const double angle = 2.0 * std::atan2(sin_half, q.w());
  return q.vec() * (angle / sin_half);
}

OrientationSample slerp(const Eigen::Quaterniond& q0, const Eigen::Quaterniond& q1,
                        const Sample1& s) noexcept {
  // Relative rotation in world axes: q1 = exp(φ) q0 with φ the world-frame rotation vector.
  const Eigen::Vector3d phi = rotation_vector(q1 * q0.conjugate());
  const double angle = phi.norm();
  OrientationSample out;
  const Eigen::Quaterniond step =
      angle < 1e-15 ? Eigen::Quaterniond::Identity()
                    : Eigen::Quaterniond(Eigen::AngleAxisd(s.p * angle, phi / angle));
  out.q = (step * q0).normalized();
  out.w = s.v * phi;
  out.dw = s.a * phi;
  return out;
}

Eigen::Quaterniond yaw_rotation(double yaw_rad) noexcept {
  return Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()));
}

double yaw_of(const Eigen::Quaterniond& q) noexcept {
  const Eigen::Vector3d x = q * Eigen::Vector3d::UnitX();
  return std::atan2(x.y(), x.x());
}

Eigen::Vector3d pd_angular_acceleration(const OrientationSample& ref, const Eigen::Quaterniond& q,
                                        const Eigen::Vector3d& w, const Eigen::Vector3d& kp,
                                        const Eigen::Vector3d& kd) noexcept {
  const Eigen::Vector3d error = rotation_vector(ref.q * q.conjugate());
  return ref.dw + kd.cwiseProduct(ref.w - w) + kp.cwiseProduct(error);
}

}  // namespace comand::control
