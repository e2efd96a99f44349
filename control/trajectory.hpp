#pragma once
// Layer 2 building blocks (paper section III): swing-height arc (Eq. 8), a swing reference that
// stays smooth while its target moves every cycle, smooth timing laws, quaternion slerp with
// angular rates, and PD tracking that turns references into task accelerations for layer 1.
// Everything here is real-time safe (no allocation, noexcept).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace comand::control {

// Position, velocity and acceleration of a scalar reference.
struct Sample1 {
  double p = 0.0;
  double v = 0.0;
  double a = 0.0;
};

// Position, velocity and acceleration of a 3D point reference.
struct Sample3 {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  Eigen::Vector3d a = Eigen::Vector3d::Zero();
};

// Eq. 8 normalised so the apex equals the clearance: as printed the apex is 2 z_cl.
// With ω = π/Δt, (3 sin ωt − sin 3ωt)/4 = sin³ωt, so z(t) = z_cl sin³(ωt): zero position,
// velocity and acceleration at t = 0 and t = Δt, apex z_cl at Δt/2. t is clamped to [0, Δt].
[[nodiscard]] Sample1 swing_height(double t_s, double duration_s, double clearance_m) noexcept;

// Minimum-jerk timing law s(t) = 10u³ − 15u⁴ + 6u⁵, u = t/T clamped to [0, 1]: s goes 0 → 1 with
// zero rate and acceleration at both ends. Returns s, ds/dt, d²s/dt².
[[nodiscard]] Sample1 min_jerk(double t_s, double duration_s) noexcept;

// A swing-foot reference whose end target may change every cycle. Each cycle it re-plans a
// quintic from its own current (p, v, a) to the target with zero end velocity and acceleration
// over the remaining time and advances along it, so the reference is C2 in time whatever the
// target does. Inside the last `freeze_s` of the motion the target is frozen (the latest
// one before the freeze is kept) so a late target jump cannot demand huge accelerations.
class SwingReference {
 public:
  // Starts a motion at p0 (at rest) that must reach its target after duration_s.
  void start(const Eigen::Vector3d& p0, double duration_s, double freeze_s) noexcept;
  // Advances by dt towards `target` (ignored while frozen). Returns the new sample.
  const Sample3& advance(const Eigen::Vector3d& target, double dt_s) noexcept;
  // Changes the time left to reach the target (step timing adaptation); ignored once frozen.
  void retime(double remaining_s) noexcept;

  [[nodiscard]] const Sample3& sample() const noexcept { return sample_; }
  [[nodiscard]] double remaining_s() const noexcept { return remaining_s_; }
  [[nodiscard]] bool frozen() const noexcept { return remaining_s_ <= freeze_s_; }
  [[nodiscard]] const Eigen::Vector3d& target() const noexcept { return target_; }

 private:
  Sample3 sample_{};
  Eigen::Vector3d target_ = Eigen::Vector3d::Zero();
  double remaining_s_ = 0.0;
  double freeze_s_ = 0.0;
};

// Quintic from (p0, v0, a0) at t = 0 to (p1, 0, 0) at t = T, evaluated at t ∈ [0, T].
[[nodiscard]] Sample1 quintic_to_rest(double p0, double v0, double a0, double p1, double duration_s,
                                      double t_s) noexcept;

// Orientation reference: rotation, angular velocity and acceleration (world frame).
struct OrientationSample {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  Eigen::Vector3d dw = Eigen::Vector3d::Zero();
};

// Slerp from q0 to q1 with a timing law s(t) (Sample1 with s, ṡ, s̈): q(s) = q0 exp(s log(q0⁻¹q1)),
// the shortest way round. ω = ṡ θ n and ω̇ = s̈ θ n, with θ n the world-frame rotation vector.
[[nodiscard]] OrientationSample slerp(const Eigen::Quaterniond& q0, const Eigen::Quaterniond& q1,
                                      const Sample1& s) noexcept;

// Rotation about world z by yaw, as a quaternion.
[[nodiscard]] Eigen::Quaterniond yaw_rotation(double yaw_rad) noexcept;
// Heading (yaw of the x axis projected on the ground plane) of a rotation.
[[nodiscard]] double yaw_of(const Eigen::Quaterniond& q) noexcept;

// PD tracking (paper section III: "tracked by PD controllers"): a = a_ref + kd (v_ref − v) + kp
// (p_ref − p).
[[nodiscard]] inline Eigen::Vector3d pd_acceleration(const Sample3& ref, const Eigen::Vector3d& p,
                                                     const Eigen::Vector3d& v,
                                                     const Eigen::Vector3d& kp,
                                                     const Eigen::Vector3d& kd) noexcept {
  return ref.a + kd.cwiseProduct(ref.v - v) + kp.cwiseProduct(ref.p - p);
}

// Orientation PD with the rotation error log(q_ref q⁻¹) in world axes:
// ω̇ = ω̇_ref + kd (ω_ref − ω) + kp log(q_ref q⁻¹).
[[nodiscard]] Eigen::Vector3d pd_angular_acceleration(const OrientationSample& ref,
                                                      const Eigen::Quaterniond& q,
                                                      const Eigen::Vector3d& w,
                                                      const Eigen::Vector3d& kp,
                                                      const Eigen::Vector3d& kd) noexcept;

// Rotation vector (axis · angle, angle in [0, π]) of a unit quaternion.
[[nodiscard]] Eigen::Vector3d rotation_vector(const Eigen::Quaterniond& q) noexcept;

}  // namespace comand::control
