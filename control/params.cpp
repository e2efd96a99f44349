#include "control/params.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <type_traits>

namespace comand::control {

const char* to_string(ParamKind kind) noexcept {
  switch (kind) {
    case ParamKind::kReal:
      return "real";
    case ParamKind::kInteger:
      return "integer";
    case ParamKind::kBoolean:
      return "boolean";
  }
  return "?";
}

namespace {

using Cfg = ControllerConfig;

std::string number(double v) {
  std::array<char, 64> buf{};
  const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), v);
  return std::string(buf.data(), r.ptr);
}

template <class T, class Ref>
void add(std::vector<ParamSpec>& out, std::string name, std::string unit, double lo, double hi,
         std::string doc, Ref ref) {
  ParamSpec s;
  s.name = std::move(name);
  s.unit = std::move(unit);
  s.min = lo;
  s.max = hi;
  s.doc = std::move(doc);
  if constexpr (std::is_same_v<T, bool>) {
    s.kind = ParamKind::kBoolean;
  } else if constexpr (std::is_integral_v<T>) {
    s.kind = ParamKind::kInteger;
  } else {
    s.kind = ParamKind::kReal;
  }
  s.get = [ref](const Cfg& c) {
    // The accessor only reads here.
    return static_cast<double>(ref(const_cast<Cfg&>(c)));  // NOLINT(cppcoreguidelines-pro-type-const-cast)
  };
  s.set = [ref](Cfg& c, double v) {
    if constexpr (std::is_same_v<T, bool>) {
      ref(c) = v != 0.0;
    } else if constexpr (std::is_integral_v<T>) {
      ref(c) = static_cast<T>(std::llround(v));
    } else {
      ref(c) = v;
    }
  };
  out.push_back(std::move(s));
}

template <int N, class Ref>
void add_vec(std::vector<ParamSpec>& out, const std::string& name, const std::string& unit,
             double lo, double hi, const std::string& doc, Ref ref) {
  static constexpr std::array<const char*, 3> kAxis{"x", "y", "z"};
  for (int k = 0; k < N; ++k) {
    add<double>(out, name + "." + kAxis[static_cast<std::size_t>(k)], unit, lo, hi,
                doc + " (" + kAxis[static_cast<std::size_t>(k)] + ")",
                [ref, k](Cfg& c) -> double& { return ref(c)(k); });
  }
}

std::vector<ParamSpec> build_specs() {
  std::vector<ParamSpec> v;
  // Estimator.
  add<bool>(v, "estimator.use_kalman", "-", 0, 1,
            "fuse accelerometer and leg odometry in a Kalman filter (false: leg odometry only)",
            [](Cfg& c) -> bool& { return c.estimator.use_kalman; });
  for (const EstimatorParamInfo& info : kEstimatorParamInfo) {
    const auto field = info.field;
    add<double>(v, std::string("estimator.") + info.name, info.unit, info.min, info.max, info.doc,
                [field](Cfg& c) -> double& { return c.estimator.*field; });
  }
  // Gait generator (layer 2).
  add<double>(v, "gait.start_shift_s", "s", 0.05, 5.0,
              "duration of the initial double support that shifts the CoM before the first step",
              [](Cfg& c) -> double& { return c.gait.start_shift_s; });
  add<double>(v, "gait.stop_shift_s", "s", 0.05, 5.0,
              "duration of the final double support that brings the CoM between the feet",
              [](Cfg& c) -> double& { return c.gait.stop_shift_s; });
  add<int>(v, "gait.stop_phases", "-", 1, 10,
           "at least this many zero-command steps before stopping (then until the feet are side by side)",
           [](Cfg& c) -> int& { return c.gait.stop_phases; });
  add<double>(v, "gait.swing_clearance_m", "m", 0.0, 0.3, "apex height z_cl of the swing arc (Eq. 8)",
              [](Cfg& c) -> double& { return c.gait.swing_clearance_m; });
  add<double>(v, "gait.swing_freeze_s", "s", 0.0, 5.0,
              "the footstep target is frozen this long before touchdown (< step_duration_s)",
              [](Cfg& c) -> double& { return c.gait.swing_freeze_s; });
  add<double>(v, "gait.max_terrain_tilt_rad", "rad", 0.0, 0.8,
              "limit on the ground tilt guessed from the stance sole (the swing foot lands on that plane)",
              [](Cfg& c) -> double& { return c.gait.max_terrain_tilt_rad; });
  add<double>(v, "gait.heading_gain", "1/s", 0.0, 10.0,
              "heading hold: each step corrects the heading towards the integrated yaw-rate command",
              [](Cfg& c) -> double& { return c.gait.heading_gain; });
  add<double>(v, "gait.max_heading_correction_radps", "rad/s", 0.0, 2.0,
              "heading hold: largest yaw-rate correction",
              [](Cfg& c) -> double& { return c.gait.max_heading_correction_radps; });
  add<double>(v, "gait.speed_correction_gain", "-", 0.0, 1.0,
              "speed hold: fraction of the last stride's speed error added to the velocity asked of the MPC",
              [](Cfg& c) -> double& { return c.gait.speed_correction_gain; });
  add<double>(v, "gait.max_speed_error_mps", "m/s", 0.0, 1.0,
              "speed hold: a stride's speed error is clamped to this per axis",
              [](Cfg& c) -> double& { return c.gait.max_speed_error_mps; });
  add<double>(v, "gait.max_speed_correction_mps", "m/s", 0.0, 0.5,
              "speed hold: largest correction per axis",
              [](Cfg& c) -> double& { return c.gait.max_speed_correction_mps; });
  add<bool>(v, "gait.touchdown_detection", "-", 0, 1,
            "end a swing at the detected touchdown (early) or keep descending until it (late); false: fixed timing",
            [](Cfg& c) -> bool& { return c.gait.touchdown_detection; });
  add<double>(v, "gait.touchdown_min_progress", "-", 0.0, 1.0,
              "a touchdown ends the phase only after this fraction of it",
              [](Cfg& c) -> double& { return c.gait.touchdown_min_progress; });
  add<double>(v, "gait.late_touchdown_max_s", "s", 0.0, 1.0,
              "longest extension of a phase whose swing foot has not touched down",
              [](Cfg& c) -> double& { return c.gait.late_touchdown_max_s; });
  add<double>(v, "gait.touchdown_speed_mps", "m/s", 0.0, 2.0,
              "with touchdown detection: speed at which the swing foot meets the expected ground and keeps descending after a late phase end",
              [](Cfg& c) -> double& { return c.gait.touchdown_speed_mps; });
  add<bool>(v, "gait.step_timing_adaptation", "-", 0, 1,
            "choose the time left in each step by the footstep MPC's objective (false: fixed step duration)",
            [](Cfg& c) -> bool& { return c.gait.step_timing_adaptation; });
  add<double>(v, "gait.min_step_fraction", "-", 0.25, 1.0,
              "shortest step the timing adaptation may make, as a fraction of gait.mpc.step_duration_s",
              [](Cfg& c) -> double& { return c.gait.min_step_fraction; });
  add<double>(v, "gait.max_step_fraction", "-", 1.0, 2.0,
              "longest step the timing adaptation may make, as a fraction of gait.mpc.step_duration_s",
              [](Cfg& c) -> double& { return c.gait.max_step_fraction; });
  add<double>(v, "gait.step_timing_resolution_s", "s", 0.001, 0.2,
              "spacing of the candidate step times",
              [](Cfg& c) -> double& { return c.gait.step_timing_resolution_s; });
  add<int>(v, "gait.step_timing_candidates", "-", 0, 20,
           "candidate step times on each side of the current one, per control cycle",
           [](Cfg& c) -> int& { return c.gait.step_timing_candidates; });
  add<double>(v, "gait.step_timing_weight", "1/s^2", 0.0, 1e6,
              "penalty on changing the step time, in MPC objective units per s^2",
              [](Cfg& c) -> double& { return c.gait.step_timing_weight; });
  add_vec<3>(v, "gait.com_kp", "1/s^2", 0.0, 1e4, "CoM PD stiffness (x-y while standing/shifting only)",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.com_kp; });
  add_vec<3>(v, "gait.com_kd", "1/s", 0.0, 1e3, "CoM PD damping",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.com_kd; });
  add_vec<3>(v, "gait.base_kp", "1/s^2", 0.0, 1e4, "base orientation PD stiffness",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.base_kp; });
  add_vec<3>(v, "gait.base_kd", "1/s", 0.0, 1e3, "base orientation PD damping",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.base_kd; });
  add_vec<3>(v, "gait.swing_kp", "1/s^2", 0.0, 1e5, "swing foot position PD stiffness",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.swing_kp; });
  add_vec<3>(v, "gait.swing_kd", "1/s", 0.0, 1e3, "swing foot position PD damping",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.swing_kd; });
  add_vec<3>(v, "gait.swing_rot_kp", "1/s^2", 0.0, 1e5, "swing foot orientation PD stiffness",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.swing_rot_kp; });
  add_vec<3>(v, "gait.swing_rot_kd", "1/s", 0.0, 1e3, "swing foot orientation PD damping",
             [](Cfg& c) -> Eigen::Vector3d& { return c.gait.swing_rot_kd; });
  // Footstep MPC (layer 3).
  add<double>(v, "gait.mpc.com_height_m", "m", 0.1, 3.0,
              "LIPM height z0 (ignored when controller.com_height_from_model is true)",
              [](Cfg& c) -> double& { return c.gait.mpc.com_height_m; });
  add<double>(v, "gait.mpc.gravity_mps2", "m/s^2", 1.0, 30.0, "gravity of the LIPM",
              [](Cfg& c) -> double& { return c.gait.mpc.gravity_mps2; });
  add<double>(v, "gait.mpc.step_duration_s", "s", 0.1, 1.5,
              "duration of one single-support phase (Delta t)",
              [](Cfg& c) -> double& { return c.gait.mpc.step_duration_s; });
  add<double>(v, "gait.mpc.half_step_width_m", "m", 0.0, 0.5,
              "d: nominal lateral distance of a footstep from the walking line",
              [](Cfg& c) -> double& { return c.gait.mpc.half_step_width_m; });
  add<int>(v, "gait.mpc.horizon", "-", 1, kMaxFootstepHorizon, "number N of planned footsteps",
           [](Cfg& c) -> int& { return c.gait.mpc.horizon; });
  add_vec<2>(v, "gait.mpc.weight_com_midpoint", "1/m^2", 0.0, 1e6,
             "Q_q: CoM at mid-phase vs the reference midpoints (Eq. 16)",
             [](Cfg& c) -> Eigen::Vector2d& { return c.gait.mpc.weight_com_midpoint; });
  add_vec<2>(v, "gait.mpc.weight_com_velocity", "s^2/m^2", 0.0, 1e6,
             "Q_dq: CoM velocity at the phase ends vs the command (Eq. 16)",
             [](Cfg& c) -> Eigen::Vector2d& { return c.gait.mpc.weight_com_velocity; });
  add_vec<2>(v, "gait.mpc.weight_footstep", "1/m^2", 0.0, 1e6,
             "Q_p: footsteps vs the reference footsteps (Eq. 16)",
             [](Cfg& c) -> Eigen::Vector2d& { return c.gait.mpc.weight_footstep; });
  add_vec<2>(v, "gait.mpc.weight_footstep_delta", "1/m^2", 0.0, 1e6,
             "Q_dp: step-to-step change vs the reference (Eq. 16)",
             [](Cfg& c) -> Eigen::Vector2d& { return c.gait.mpc.weight_footstep_delta; });
  add<bool>(v, "gait.mpc.friction_constraint", "-", 0, 1,
            "constrain |p_com - p_base| <= mu z0 at the phase ends (inner octagon, QP)",
            [](Cfg& c) -> bool& { return c.gait.mpc.friction_constraint; });
  add<double>(v, "gait.mpc.friction_mu", "-", 0.01, 2.0,
              "mu of the footstep friction constraint (a design margin, not the ground's friction)",
              [](Cfg& c) -> double& { return c.gait.mpc.friction_mu; });
  add<bool>(v, "gait.mpc.friction_at_touchdown", "-", 0, 1,
            "friction constraint also at the start of each planned phase",
            [](Cfg& c) -> bool& { return c.gait.mpc.friction_at_touchdown; });
  add<bool>(v, "gait.mpc.crossing_constraint", "-", 0, 1,
            "keep consecutive footsteps at least min_step_width_m apart laterally (no leg crossing)",
            [](Cfg& c) -> bool& { return c.gait.mpc.crossing_constraint; });
  add<double>(v, "gait.mpc.min_step_width_m", "m", 0.0, 0.5,
              "smallest lateral distance between consecutive footsteps (crossing constraint)",
              [](Cfg& c) -> double& { return c.gait.mpc.min_step_width_m; });
  add<bool>(v, "gait.mpc.reach_constraint", "-", 0, 1, "keep every step inside the kinematic box below",
            [](Cfg& c) -> bool& { return c.gait.mpc.reach_constraint; });
  add<double>(v, "gait.mpc.max_step_length_m", "m", 0.01, 1.0,
              "largest forward/backward step in the heading frame (reach constraint)",
              [](Cfg& c) -> double& { return c.gait.mpc.max_step_length_m; });
  add<double>(v, "gait.mpc.max_step_width_m", "m", 0.01, 1.0,
              "largest outward lateral distance between consecutive footsteps (reach constraint)",
              [](Cfg& c) -> double& { return c.gait.mpc.max_step_width_m; });
  // Whole-body QP (layer 1).
  add<double>(v, "wbc.friction_mu", "-", 0.01, 2.0,
              "linearised friction pyramid coefficient (keep below the true ground friction)",
              [](Cfg& c) -> double& { return c.wbc.friction_mu; });
  add<double>(v, "wbc.yaw_friction_mu", "m", 0.0, 0.5, "mu_rot: |m_z| <= mu_rot f_z",
              [](Cfg& c) -> double& { return c.wbc.yaw_friction_mu; });
  add<double>(v, "wbc.min_normal_force_n", "N", 0.0, 200.0, "f_z lower bound on every contact foot",
              [](Cfg& c) -> double& { return c.wbc.min_normal_force_n; });
  add<double>(v, "wbc.cop_margin_m", "m", 0.0, 0.04, "CoP kept this far inside the sole rectangle",
              [](Cfg& c) -> double& { return c.wbc.cop_margin_m; });
  add<double>(v, "wbc.torque_limit_scale", "-", 0.05, 1.0, "fraction of the URDF effort limits used",
              [](Cfg& c) -> double& { return c.wbc.torque_limit_scale; });
  add<double>(v, "wbc.stance_damping", "1/s", 0.0, 1000.0,
              "k_d of the stance-foot no-slip acceleration constraint",
              [](Cfg& c) -> double& { return c.wbc.stance_damping; });
  add<double>(v, "wbc.w_qdd", "-", 1e-9, 1e3, "cost weight of joint and base-linear accelerations",
              [](Cfg& c) -> double& { return c.wbc.w_qdd; });
  add<double>(v, "wbc.w_base_angular", "-", 0.0, 1e4, "cost weight of base angular acceleration tracking",
              [](Cfg& c) -> double& { return c.wbc.w_base_angular; });
  add<double>(v, "wbc.w_torque", "-", 0.0, 1e2, "cost weight of leg torques",
              [](Cfg& c) -> double& { return c.wbc.w_torque; });
  add<double>(v, "wbc.w_force", "-", 1e-9, 1e2,
              "cost weight of contact forces (scaled per foot by its support weight)",
              [](Cfg& c) -> double& { return c.wbc.w_force; });
  add<double>(v, "wbc.w_moment", "-", 1e-9, 1e3, "cost weight of contact moments (weak ankles)",
              [](Cfg& c) -> double& { return c.wbc.w_moment; });
  add<double>(v, "wbc.w_sigma", "-", 1e-3, 1e8, "cost weight of the CoM dynamics slack sigma",
              [](Cfg& c) -> double& { return c.wbc.w_sigma; });
  add<int>(v, "wbc.qp_max_iterations", "-", 1, 100000,
           "cap on active-set changes per whole-body QP solve (a capped solve is a failed cycle)",
           [](Cfg& c) -> int& { return c.wbc.qp_max_iterations; });
  add<double>(v, "wbc.w_stance_slack", "-", 0.0, 1e8,
              "cost weight of the stance-foot no-slip slack that keeps the QP feasible (0: hard constraint)",
              [](Cfg& c) -> double& { return c.wbc.w_stance_slack; });
  add<double>(v, "wbc.w_swing", "-", 0.0, 1e6, "cost weight of swing-foot linear acceleration tracking",
              [](Cfg& c) -> double& { return c.wbc.w_swing; });
  add<double>(v, "wbc.w_swing_rotation", "-", 0.0, 1e6,
              "cost weight of swing-foot angular acceleration tracking",
              [](Cfg& c) -> double& { return c.wbc.w_swing_rotation; });
  add<double>(v, "wbc.upper_acc_kp", "1/s^2", 0.0, 1e4,
              "upper-body posture: acceleration PD stiffness, realised through the full model",
              [](Cfg& c) -> double& { return c.wbc.upper_acc_kp; });
  add<double>(v, "wbc.upper_acc_kd", "1/s", 0.0, 1e3, "upper-body posture: acceleration PD damping",
              [](Cfg& c) -> double& { return c.wbc.upper_acc_kd; });
  add<double>(v, "wbc.upper_kp", "N m/rad", 0.0, 5000.0,
              "optional joint-level upper-body PD stiffness on top (oscillates light arm joints under delay)",
              [](Cfg& c) -> double& { return c.wbc.upper_kp; });
  add<double>(v, "wbc.upper_kd", "N m s/rad", 0.0, 500.0, "optional joint-level upper-body PD damping",
              [](Cfg& c) -> double& { return c.wbc.upper_kd; });
  add<double>(v, "wbc.joint_damping_fraction", "-", 0.0, 1.5,
              "fraction of the URDF joint damping the torques compensate (0: none)",
              [](Cfg& c) -> double& { return c.wbc.joint_damping_fraction; });
  add<double>(v, "wbc.joint_friction_fraction", "-", 0.0, 1.5,
              "fraction of the URDF joint Coulomb friction the torques compensate (0: none)",
              [](Cfg& c) -> double& { return c.wbc.joint_friction_fraction; });
  add<double>(v, "wbc.friction_velocity_rad_s", "rad/s", 1e-4, 10.0,
              "joint speed of the smooth friction sign tanh(qd / this)",
              [](Cfg& c) -> double& { return c.wbc.friction_velocity_rad_s; });
  add<bool>(v, "wbc.fix_held_torques", "-", 0, 1,
            "fix the torque of an upper-body joint whose drive holds its last slot's torque this cycle (divided rate) in the QP",
            [](Cfg& c) -> bool& { return c.wbc.fix_held_torques; });
  // Facade.
  add<bool>(v, "controller.com_height_from_model", "-", 0, 1,
            "use the CoM height of the nominal posture (robot.yaml) as z0 instead of gait.mpc.com_height_m",
            [](Cfg& c) -> bool& { return c.com_height_from_model; });
  add<double>(v, "controller.com_height_offset_m", "m", -0.2, 0.05,
              "added to the model's CoM height (negative: more bent knees, longer reach)",
              [](Cfg& c) -> double& { return c.com_height_offset_m; });
  add<bool>(v, "controller.step_geometry_from_model", "-", 0, 1,
            "derive gait.mpc.half_step_width_m, gait.mpc.min_step_width_m, gait.mpc.max_step_length_m and gait.mpc.max_step_width_m from the robot",
            [](Cfg& c) -> bool& { return c.step_geometry_from_model; });
  add<bool>(v, "controller.gains_from_model", "-", 0, 1,
            "scale the gait and QP gains, timing and force thresholds from the reference robot (the project COMAN) to this robot's leg length, mass and sole length",
            [](Cfg& c) -> bool& { return c.gains_from_model; });
  add<double>(v, "controller.delay_compensation_s", "s", 0.0, 0.063,
              "known loop delay (sensor age + actuation): the state is predicted over it",
              [](Cfg& c) -> double& { return c.delay_compensation_s; });
  add<bool>(v, "controller.contact_point_odometry", "-", 0, 1,
            "leg odometry anchored at each stance foot's estimated centre of pressure (false: sole origin)",
            [](Cfg& c) -> bool& { return c.contact_point_odometry; });
  add<bool>(v, "controller.load_weighted_odometry", "-", 0, 1,
            "leg odometry from the loaded feet, weighted by their estimated normal forces (false: contact schedule)",
            [](Cfg& c) -> bool& { return c.load_weighted_odometry; });
  // Walk command limits (the daemon refuses a walk request beyond them).
  add<double>(v, "walk.max_vx_m_s", "m/s", 0.0, 5.0, "largest |forward velocity| a walk command may ask",
              [](Cfg& c) -> double& { return c.walk.max_vx_m_s; });
  add<double>(v, "walk.max_vy_m_s", "m/s", 0.0, 5.0, "largest |lateral velocity| a walk command may ask",
              [](Cfg& c) -> double& { return c.walk.max_vy_m_s; });
  add<double>(v, "walk.max_wz_rad_s", "rad/s", 0.0, 10.0, "largest |yaw rate| a walk command may ask",
              [](Cfg& c) -> double& { return c.walk.max_wz_rad_s; });
  // Contact estimator (momentum observer).
  add<double>(v, "contact.observer_gain", "1/s", 1e-3, 1000.0,
              "bandwidth of the momentum observer's external-force estimate",
              [](Cfg& c) -> double& { return c.contact.observer_gain; });
  add<double>(v, "contact.touchdown_force_n", "N", 1e-3, 1e4,
              "estimated normal force above which a foot is in contact",
              [](Cfg& c) -> double& { return c.contact.touchdown_force_n; });
  add<double>(v, "contact.liftoff_fraction", "-", 0.0, 1.0,
              "a foot is out of contact below this fraction of touchdown_force_n",
              [](Cfg& c) -> double& { return c.contact.liftoff_fraction; });
  add<int>(v, "contact.touchdown_cycles", "-", 1, 100,
           "consecutive cycles above touchdown_force_n for a touchdown",
           [](Cfg& c) -> int& { return c.contact.touchdown_cycles; });
  return v;
}

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t sub = prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, sub});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

std::string unknown_message(std::string_view name) {
  std::string msg = "unknown parameter '" + std::string(name) + "'";
  const std::string close = closest_controller_param(name);
  if (!close.empty()) msg += " (did you mean '" + close + "'?)";
  return msg;
}

std::string bounds_text(const ParamSpec& s) {
  if (s.kind == ParamKind::kBoolean) return "true or false";
  return std::string(s.kind == ParamKind::kInteger ? "an integer" : "a number") + " in [" +
         number(s.min) + ", " + number(s.max) + "]" + (s.unit == "-" ? "" : " " + s.unit);
}

}  // namespace

const std::vector<ParamSpec>& controller_param_specs() {
  static const std::vector<ParamSpec> specs = build_specs();
  return specs;
}

const ParamSpec* find_controller_param(std::string_view name) {
  for (const ParamSpec& s : controller_param_specs()) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

std::string closest_controller_param(std::string_view name) {
  std::string best;
  std::size_t best_d = std::string::npos;
  for (const ParamSpec& s : controller_param_specs()) {
    const std::size_t d = edit_distance(name, s.name);
    if (d < best_d) {
      best_d = d;
      best = s.name;
    }
  }
  // Suggest only plausible typos: at most a third of the name changed.
  return best_d <= std::max<std::size_t>(2, name.size() / 3) ? best : std::string();
}

double get_controller_param(const ControllerConfig& config, std::string_view name) {
  const ParamSpec* s = find_controller_param(name);
  if (s == nullptr) throw ParamError(unknown_message(name));
  return s->get(config);
}

void check_param_value(const ParamSpec& spec, double value) {
  const bool ok_kind = spec.kind == ParamKind::kReal ||
                       (spec.kind == ParamKind::kInteger && std::nearbyint(value) == value) ||
                       (spec.kind == ParamKind::kBoolean && (value == 0.0 || value == 1.0));
  if (!std::isfinite(value) || !ok_kind || value < spec.min || value > spec.max) {
    throw ParamError("parameter '" + spec.name + "' = " + number(value) + ": expected " +
                     bounds_text(spec));
  }
}

void validate(const ControllerConfig& config) {
  try {
    validate(config.estimator);
    validate(config.contact);
    validate(config.gait);
    validate(config.wbc);
  } catch (const std::invalid_argument& e) {
    throw ParamError(e.what());
  }
  for (const ParamSpec& s : controller_param_specs()) check_param_value(s, s.get(config));
}

ControllerConfig with_controller_params(const ControllerConfig& base,
                                        const std::vector<std::pair<std::string, double>>& values) {
  ControllerConfig out = base;
  for (const auto& [name, value] : values) {
    const ParamSpec* s = find_controller_param(name);
    if (s == nullptr) throw ParamError(unknown_message(name));
    check_param_value(*s, value);
    s->set(out, value);
  }
  validate(out);
  return out;
}

std::string format_param_value(const ParamSpec& spec, double value) {
  if (spec.kind == ParamKind::kBoolean) return value != 0.0 ? "true" : "false";
  if (spec.kind == ParamKind::kInteger) return std::to_string(std::llround(value));
  return number(value);
}

namespace {

[[noreturn]] void file_error(const std::string& origin, const std::string& key,
                             const std::string& what) {
  throw std::runtime_error(origin + ": key '" + key + "': " + what);
}

std::string shown(const YAML::Node& n) {
  if (n.IsScalar()) return "'" + n.Scalar() + "'";
  if (n.IsSequence()) return "a list";
  if (n.IsMap()) return "a map";
  return "null";
}

double scalar_value(const ParamSpec& spec, const YAML::Node& n, const std::string& origin,
                    const std::string& key) {
  if (!n.IsScalar()) file_error(origin, key, "expected " + bounds_text(spec) + ", got " + shown(n));
  const std::string& text = n.Scalar();
  if (spec.kind == ParamKind::kBoolean) {
    if (text == "true" || text == "True" || text == "yes" || text == "on") return 1.0;
    if (text == "false" || text == "False" || text == "no" || text == "off") return 0.0;
    file_error(origin, key, "expected true or false, got '" + text + "'");
  }
  double value = 0.0;
  const char* first = text.data();
  const char* last = first + text.size();
  if (!text.empty() && *first == '+') ++first;
  const auto r = std::from_chars(first, last, value);
  if (r.ec != std::errc() || r.ptr != last) {
    file_error(origin, key, "expected " + bounds_text(spec) + ", got '" + text + "'");
  }
  try {
    check_param_value(spec, value);
  } catch (const ParamError&) {
    file_error(origin, key, "value '" + text + "' out of range: expected " + bounds_text(spec));
  }
  return value;
}

void collect(const YAML::Node& node, const std::string& prefix, const std::string& origin,
             std::vector<std::pair<std::string, double>>& out) {
  std::vector<std::string> keys;  // of this map: a repeated map is not merged silently
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    const std::string name = prefix.empty() ? key : prefix + "." + key;
    if (std::find(keys.begin(), keys.end(), key) != keys.end()) file_error(origin, name, "given twice");
    keys.push_back(key);
    const YAML::Node& value = kv.second;
    if (value.IsMap()) {
      collect(value, name, origin, out);
      continue;
    }
    const ParamSpec* s = find_controller_param(name);
    if (s == nullptr) {
      // A map key that is a prefix of registered names but given a scalar is a type error.
      bool is_prefix = false;
      for (const ParamSpec& p : controller_param_specs()) {
        is_prefix = is_prefix || p.name.rfind(name + ".", 0) == 0;
      }
      if (is_prefix) file_error(origin, name, "expected a map of parameters, got " + shown(value));
      file_error(origin, name, unknown_message(name));
    }
    for (const auto& seen : out) {
      if (seen.first == name) file_error(origin, name, "given twice");
    }
    out.emplace_back(name, scalar_value(*s, value, origin, name));
  }
}

}  // namespace

ControllerConfig parse_controller_params(const std::string& yaml_text, const std::string& origin,
                                         const ControllerConfig& base) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(origin + ": not valid YAML: " + e.what());
  }
  if (root.IsNull()) return base;
  if (!root.IsMap()) {
    throw std::runtime_error(origin + ": expected a map of parameters at the top level, got " +
                             shown(root));
  }
  std::vector<std::pair<std::string, double>> values;
  collect(root, "", origin, values);
  try {
    return with_controller_params(base, values);
  } catch (const ParamError& e) {
    throw std::runtime_error(origin + ": " + e.what());
  }
}

ControllerConfig load_controller_params(const std::filesystem::path& file,
                                        const ControllerConfig& base) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("controller parameter file '" + file.string() + "' cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_controller_params(ss.str(), file.string(), base);
}

std::string controller_params_yaml(const ControllerConfig& config) {
  std::ostringstream os;
  os << "# comand controller parameters (docs/parameters.md). Every key is checked on load:\n"
        "# an unknown name, a wrong type or a value out of bounds is an error naming the key.\n";
  std::vector<std::string> open;  // currently open map path
  for (const ParamSpec& s : controller_param_specs()) {
    std::vector<std::string> parts;
    std::size_t start = 0;
    for (std::size_t dot = s.name.find('.'); dot != std::string::npos; dot = s.name.find('.', start)) {
      parts.push_back(s.name.substr(start, dot - start));
      start = dot + 1;
    }
    const std::string leaf = s.name.substr(start);
    std::size_t common = 0;
    while (common < open.size() && common < parts.size() && open[common] == parts[common]) ++common;
    open.resize(common);
    for (std::size_t i = common; i < parts.size(); ++i) {
      os << std::string(2 * i, ' ') << parts[i] << ":\n";
      open.push_back(parts[i]);
    }
    os << std::string(2 * parts.size(), ' ') << leaf << ": " << format_param_value(s, s.get(config))
       << "  # " << bounds_text(s) << "; " << s.doc << "\n";
  }
  return os.str();
}

}  // namespace comand::control
