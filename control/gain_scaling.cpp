#include "control/gain_scaling.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "control/controller.hpp"

namespace comand::control {
namespace {

// x in whole units of 1/per (e.g. per = 1000: mm from m).
double whole_units(double x, double per) noexcept { return std::round(x * per); }

}  // namespace

GainScaling gain_scaling(const Robot& robot) {
  GainScaling s;
  const double leg_mm = whole_units(step_geometry(robot).leg_length_m, 1e3);
  const double mass_hg = whole_units(robot.model.total_mass(), 10.0);
  double sole = 0.0;
  for (const SoleRectangle& r : robot.description.soles) sole += 0.5 * (r.x_max_m - r.x_min_m);
  const double sole_mm = whole_units(sole, 1e3);
  if (!(leg_mm > 0.0 && mass_hg > 0.0 && sole_mm > 0.0)) {
    throw std::invalid_argument("controller: gain scaling needs a positive leg length, mass and sole length (robot '" +
                                robot.description.name + "': " + std::to_string(leg_mm) + " mm, " +
                                std::to_string(0.1 * mass_hg) + " kg, " + std::to_string(sole_mm) + " mm)");
  }
  s.leg_length_m = leg_mm / 1e3;
  s.mass_kg = mass_hg / 10.0;
  s.sole_length_m = sole_mm / 1e3;
  s.length = leg_mm / GainScaling::kReferenceLegLength_mm;
  s.mass = mass_hg / GainScaling::kReferenceMass_hg;
  s.sole = sole_mm / GainScaling::kReferenceSoleLength_mm;
  return s;
}

void scale_gains(const GainScaling& s, GaitParams& p) noexcept {
  const double stiffness = 1.0 / s.length;
  const double damping = 1.0 / std::sqrt(s.length);
  const double time = std::sqrt(s.length);
  p.com_kp *= stiffness;
  p.base_kp *= stiffness;
  p.swing_kp *= stiffness;
  p.swing_rot_kp *= stiffness;
  p.com_kd *= damping;
  p.base_kd *= damping;
  p.swing_kd *= damping;
  p.swing_rot_kd *= damping;
  p.mpc.step_duration_s *= time;
  p.start_shift_s *= time;
  p.stop_shift_s *= time;
  p.swing_freeze_s *= time;
  p.step_timing_resolution_s *= time;
  p.swing_clearance_m *= s.length;
  p.mpc.weight_com_velocity *= s.length;
}

void scale_gains(const GainScaling& s, WbcParams& p) noexcept {
  const double force = s.mass;
  const double torque = s.mass * s.length;
  p.upper_acc_kp /= s.length;
  p.upper_acc_kd /= std::sqrt(s.length);
  p.stance_damping /= std::sqrt(s.length);
  p.min_normal_force_n *= force;
  p.w_force /= force * force;
  p.w_sigma /= force * force;
  p.w_torque /= torque * torque;
  p.w_moment /= torque * torque;
  p.yaw_friction_mu *= s.sole;
  p.cop_margin_m *= s.sole;
}

void scale_gains(const GainScaling& s, ContactEstimatorParams& p) noexcept { p.touchdown_force_n *= s.mass; }

}  // namespace comand::control
