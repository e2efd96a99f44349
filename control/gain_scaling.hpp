#pragma once
// Controller gains scaled to the robot (controller.gains_from_model, docs/new-robot.md "Derived
// defaults"). The built-in parameters (control/params.cpp) are the project COMAN's; a robot of
// another size gets them scaled by dynamic similarity (Froude scaling: the same motion for a robot
// that is λ times longer and μ times heavier, gravity unchanged), from three ratios to the
// reference robot:
//   λ = leg length / kReferenceLegLength_mm  (lengths; times scale with √λ, rates with 1/√λ,
//       so a PD stiffness in 1/s² scales with 1/λ = ω0²/ω0,ref², ω0 = √(g/L) the pendulum
//       frequency, a damping in 1/s with 1/√λ)
//   μ = total mass / kReferenceMass_hg        (forces scale with μ, torques and moments with μλ)
//   φ = mean sole length / kReferenceSoleLength_mm (lengths on the sole)
// Leg length as in StepGeometry (height of the first leg joint above the sole, legs straight).
// The three robot quantities are rounded (1 mm, 0.1 kg, 1 mm) before the ratios are taken, so the
// project COMAN (the reference) gets ratios of exactly 1 and the built-in values unchanged.
//
// What is scaled (GaitParams, WbcParams, ContactEstimatorParams):
//   × 1/λ   gait.com_kp, gait.base_kp, gait.swing_kp, gait.swing_rot_kp, wbc.upper_acc_kp (1/s²)
//   × 1/√λ  gait.com_kd, gait.base_kd, gait.swing_kd, gait.swing_rot_kd, wbc.upper_acc_kd,
//           wbc.stance_damping (1/s)
//   × √λ    gait.mpc.step_duration_s, gait.start_shift_s, gait.stop_shift_s, gait.swing_freeze_s,
//           gait.step_timing_resolution_s (s)
//   × λ     gait.swing_clearance_m (m); gait.mpc.weight_com_velocity (s²/m², its ratio to the
//           position weights is a time squared)
//   × μ     wbc.min_normal_force_n, contact.touchdown_force_n (N)
//   × 1/μ²  wbc.w_force, wbc.w_sigma (cost per N²)
//   × 1/(μλ)² wbc.w_torque, wbc.w_moment (cost per (N m)²)
//   × φ     wbc.yaw_friction_mu, wbc.cop_margin_m (m on the sole)
// Not scaled: dimensionless values (friction coefficients, fractions, counts, the speed-hold
// gain), the acceleration-cost weights (w_qdd, w_base_angular, w_swing, w_swing_rotation,
// w_stance_slack: the QP's unit cost), the joint-level upper-body PD (N m/rad, 0 by default), the
// command-tracking gains and limits (heading and speed hold, walk limits), the estimator's and
// the momentum observer's sensor filters, and what step_geometry / the CoM height already derive.

#include "control/contact_estimator.hpp"
#include "control/gait_generator.hpp"
#include "control/robot_description.hpp"
#include "control/wbc.hpp"

namespace comand::control {

struct GainScaling {
  // The reference robot: the project COMAN (config/robots/coman: legs 0.5168 m, 32.05 kg, soles
  // 0.20 m long), rounded as below; the ratios are taken in these integer units, so equal rounded
  // values give exactly 1.
  static constexpr double kReferenceLegLength_mm = 517.0;
  static constexpr double kReferenceMass_hg = 321.0;  // 0.1 kg
  static constexpr double kReferenceSoleLength_mm = 200.0;
  double leg_length_m = 0.0;    // the robot's, rounded to 1 mm
  double mass_kg = 0.0;         // rounded to 0.1 kg
  double sole_length_m = 0.0;   // mean of both soles' x extent, rounded to 1 mm
  double length = 1.0;          // λ
  double mass = 1.0;            // μ
  double sole = 1.0;            // φ
};

// The ratios of a robot (configuration-time: runs the kinematics; throws std::invalid_argument
// on an invalid nominal posture).
[[nodiscard]] GainScaling gain_scaling(const Robot& robot);

// Scales the parameters listed above in place. Real-time safe (no allocation).
void scale_gains(const GainScaling& s, GaitParams& gait) noexcept;
void scale_gains(const GainScaling& s, WbcParams& wbc) noexcept;
void scale_gains(const GainScaling& s, ContactEstimatorParams& contact) noexcept;

}  // namespace comand::control
