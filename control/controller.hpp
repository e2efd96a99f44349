#pragma once
// The controller facade: one control cycle runs
//   state estimator → layer 3 footstep MPC → layer 2 gait generator → layer 1 whole-body QP
// (the MPC runs inside the gait generator, which owns the phase it needs), from the robot's
// sensor readings and a velocity command to joint torques. update() is real-time safe: no
// allocation, no locks, no logging, no exceptions; it returns a status and the supervisor decides.

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/contact_estimator.hpp"
#include "control/contact_response.hpp"
#include "control/estimator.hpp"
#include "control/gain_scaling.hpp"
#include "control/gait_generator.hpp"
#include "control/robot_description.hpp"
#include "control/wbc.hpp"

namespace comand::control {

// The estimator settings the controller runs with by default: the raw-sensor defaults of
// EstimatorParams plus the complementary filters on the IMU orientation (0.1 s) and the joint
// positions (20 ms), which keep the closed loop stable under the paper's sensor noise (IMU 3°,
// encoders 1°) at no lag for consistent data.
[[nodiscard]] inline EstimatorParams default_controller_estimator_params() noexcept {
  EstimatorParams p;
  p.orientation_time_constant_s = 0.1;
  p.joint_position_time_constant_s = 0.02;
  return p;
}

struct ControllerConfig {
  double period_s = 0.001;
  // Use the CoM height of the nominal standing posture (robot.yaml) as the LIPM height z0,
  // instead of gait.mpc.com_height_m.
  bool com_height_from_model = true;
  // Added to the model's CoM height when com_height_from_model (negative: walk and stand with
  // more bent knees than the nominal posture, which leaves the legs reach for longer steps), m.
  double com_height_offset_m = -0.065;
  // Derive the footstep geometry from the robot (Controller::step_geometry, docs/new-robot.md)
  // instead of the gait.mpc values: half step width, minimum step width, step reach.
  bool step_geometry_from_model = true;
  // Scale the gait and QP gains to the robot's size and mass (control/gain_scaling.hpp,
  // docs/new-robot.md): the parameters are then the reference robot's (the project COMAN's).
  bool gains_from_model = true;
  // Known delay of the loop (sensor age + actuation), s: the controller predicts the whole state
  // (q, v) over it from the joint accelerations it commanded since (a Smith predictor on the
  // model), and gives the estimator the contact schedule and the observer the torques of that long
  // ago. 0: no prediction. Measured on the robot or in HIL.
  double delay_compensation_s = 0.0;
  // Leg odometry anchored at each stance foot's estimated centre of pressure (from the contact
  // estimator) instead of the sole origin.
  bool contact_point_odometry = true;
  // Leg odometry from the feet that carry load: a scheduled stance foot counts from the cycle its
  // estimated normal force (contact estimator) rises above the lift-off level, a foot the
  // schedule has lifted while it still carries that load stays a contact, and the velocities of
  // the contact feet are weighted by their normal forces. false: the gait's contact schedule
  // and support weights as they are. Off by default: it halves the estimator error on rough
  // ground but walked fewer terrain seeds (docs/walking.md).
  bool load_weighted_odometry = false;
  // Largest walking command the daemon accepts (|vx|, |vy|, |wz|); a `walk` beyond is refused.
  struct WalkLimits {
    double max_vx_m_s = 0.6;
    double max_vy_m_s = 0.3;
    double max_wz_rad_s = 1.0;
  } walk{};
  EstimatorParams estimator = default_controller_estimator_params();
  ContactEstimatorParams contact{};
  GaitParams gait{};
  WbcParams wbc{};
};

inline constexpr int kMaxDelayCycles = 64;  // delay_compensation_s / period_s at most

// What the robot's sensors give, joints in model order.
struct ControllerInput {
  std::span<const double> joint_position_rad;
  std::span<const double> joint_velocity_rad_s;
  Eigen::Quaterniond imu_orientation = Eigen::Quaterniond::Identity();   // IMU frame in world
  Eigen::Vector3d imu_angular_velocity_rad_s = Eigen::Vector3d::Zero();  // IMU frame
  Eigen::Vector3d imu_linear_acceleration_m_s2 =
      Eigen::Vector3d::Zero();  // specific force, IMU frame
  // Per IMU axis: the accelerometer sample was clipped at the sensor's range (HAL).
  std::array<bool, 3> imu_acceleration_saturated{false, false, false};
  // Optional: the joint torques that acted since the previous sample (e.g. as written to the
  // drives, after any scaling). Empty: the controller's own command of the previous cycle.
  std::span<const double> applied_torque_nm;
  // Optional, with applied_torque_nm: per joint, 0 when the torque computed in this cycle does not
  // reach the drive in this cycle (a joint commanded at a divided rate, between its slots: its drive
  // keeps acting with applied_torque_nm[j]), else 1. The delay compensation then replays the
  // accelerations of the torques that really act. Empty: every joint is commanded every cycle.
  std::span<const std::uint8_t> torque_commanded;
};

enum class ControllerStatus : std::uint8_t {
  kOk,
  kNotReset,         // update() before reset()
  kEstimatorFailed,  // see estimator_status()
  kWbcFailed,        // see wbc_status() / the QP status
};

[[nodiscard]] const char* to_string(ControllerStatus status) noexcept;

// Compute time of the last cycle, microseconds.
struct ControllerTimings {
  double estimator_us = 0.0;
  double mpc_us = 0.0;   // inside the gait generator
  double gait_us = 0.0;  // layer 2 including the MPC
  double wbc_us = 0.0;   // model update + QP build + solve
  double cycle_us = 0.0;
};

// Footstep geometry derived from the robot (used when controller.step_geometry_from_model):
//  - half step width: half the lateral distance of the sole-rectangle centres at the nominal
//    posture (feet under the hips), at least the wider sole's half width + kSoleGap_m / 2;
//  - minimum step width (crossing constraint): the mean sole width + kCrossingClearance_m;
//  - reach box: step length kStepLengthPerLeg × leg length, outward width 2 × half step width +
//    kStepOutwardPerLeg × leg length (leg length: height of the first leg joint above the sole,
//    legs straight).
// For the project COMAN these give the former built-in 0.08 / 0.11 m and a reach of 0.222 / 0.269 m
// (built-in 0.22 / 0.27 m).
struct StepGeometry {
  static constexpr double kSoleGap_m = 0.06;
  static constexpr double kCrossingClearance_m = 0.01;
  static constexpr double kStepLengthPerLeg = 0.43;
  static constexpr double kStepOutwardPerLeg = 0.21;
  double half_step_width_m = 0.0;
  double min_step_width_m = 0.0;
  double max_step_length_m = 0.0;
  double max_step_width_m = 0.0;
  double leg_length_m = 0.0;
};
[[nodiscard]] StepGeometry step_geometry(const Robot& robot);

// Whether the legs can turn the soles about the vertical relative to the base, which turning on
// the feet needs (a stance sole turns the pelvis above it): per leg, the largest yaw rate of the
// sole (world vertical) per unit joint rate over its joints at the nominal posture (1 for a hip
// yaw about the vertical, about 0 for legs of pitch and roll joints only). A robot whose weaker
// leg stays below kMinTurnAuthority cannot turn: the controller holds the heading (a yaw-rate
// command is taken as 0) and the daemon refuses a walk command with a yaw rate, with `reason`.
struct TurnAuthority {
  static constexpr double kMinTurnAuthority = 0.2;
  std::array<double, 2> per_leg{0.0, 0.0};  // left, right
  bool can_turn = false;
  std::string reason;  // why not (names the robot and the legs' joints); empty when it can turn
};
[[nodiscard]] TurnAuthority turn_authority(const Robot& robot);

// Per foot: the horizontal axis (sole frame, unit, its world x ≥ 0 at the nominal posture) about
// which the leg cannot rotate its sole without moving it — the rotational part of the left null
// space of the leg's Jacobian (a mimic joint's column folded onto its leader's), the first one
// more than 20° from the vertical; zero for a leg of 6 independent joints (WbcStructure::free_roll_axis,
// coman-model check).
[[nodiscard]] std::array<Eigen::Vector3d, 2> free_roll_axes(const Robot& robot);

// The whole-body controller's view of the robot (leg and upper-body joints, soles) from robot.yaml.
[[nodiscard]] WbcStructure wbc_structure(const Robot& robot);

class Controller {
 public:
  // Builds every layer from the robot (model + indices + description); throws
  // std::invalid_argument on invalid configuration, naming the parameter. Keeps a reference to
  // robot, which must outlive the controller.
  Controller(const Robot& robot, const ControllerConfig& config);

  // Starts standing from the measured joints, both feet in contact. Real-time safe.
  [[nodiscard]] ControllerStatus reset(const ControllerInput& input) noexcept;
  // One cycle. On kOk, torque_nm (num_joints, model order) holds the command. Real-time safe.
  [[nodiscard]] ControllerStatus update(const ControllerInput& input,
                                        const VelocityCommand& command, bool walk,
                                        std::span<double> torque_nm) noexcept;

  [[nodiscard]] const EstimatorOutput& estimate() const noexcept { return estimate_; }
  [[nodiscard]] const GaitOutput& gait() const noexcept { return gait_out_; }
  // What the gait generator was given this cycle (estimate, predicted over the known delay).
  [[nodiscard]] const GaitInput& gait_input() const noexcept { return gait_in_; }
  // The state the whole-body QP and the gait generator acted on this cycle: the estimate,
  // predicted over delay_compensation_s (equal to estimate() when that is 0).
  [[nodiscard]] const Eigen::VectorXd& predicted_q() const noexcept { return q_pred_; }
  [[nodiscard]] const Eigen::VectorXd& predicted_v() const noexcept { return v_pred_; }
  // The gait generator with its parameters as used (z0 from the model when configured so).
  [[nodiscard]] const GaitGenerator& gait_generator() const noexcept { return gait_; }
  [[nodiscard]] const WholeBodyController& wbc() const noexcept { return wbc_; }
  [[nodiscard]] const ContactEstimator& contact_estimator() const noexcept { return contact_est_; }
  [[nodiscard]] const StateEstimator& state_estimator() const noexcept { return estimator_; }
  [[nodiscard]] EstimatorStatus estimator_status() const noexcept { return estimate_.status; }
  [[nodiscard]] WbcStatus wbc_status() const noexcept { return wbc_status_; }
  [[nodiscard]] const ControllerTimings& timings() const noexcept { return timings_; }
  [[nodiscard]] const Robot& robot() const noexcept { return robot_; }
  [[nodiscard]] const ControllerConfig& config() const noexcept { return config_; }
  // Whether the robot can turn on its feet (turn_authority); when not, update() takes every
  // yaw-rate command as 0.
  [[nodiscard]] const TurnAuthority& turn() const noexcept { return turn_; }
  // The robot's gain-scaling ratios (control/gain_scaling.hpp; used when gains_from_model).
  [[nodiscard]] const GainScaling& gain_scaling() const noexcept { return scale_; }

  // New parameters (period_s must not change). set_params() is configuration-time code (the
  // footstep MPC is re-factored; throws std::invalid_argument and keeps the old parameters).
  // set_live_params() is real-time safe for parameters validated beforehand (control/params.hpp)
  // whose footstep MPC part (gait.mpc.*, com_height_from_model) equals the current one; otherwise
  // it changes nothing and returns false.
  void set_params(const ControllerConfig& config);
  [[nodiscard]] bool set_live_params(const ControllerConfig& config) noexcept;
  // True when `to` differs from `from` only in live parameters (not in the footstep MPC's).
  [[nodiscard]] static bool is_live_change(const ControllerConfig& from,
                                           const ControllerConfig& to) noexcept;

 private:
  [[nodiscard]] EstimatorStatus estimate(const ControllerInput& input) noexcept;
  [[nodiscard]] static GaitParams gait_params(const Robot& robot, const ControllerConfig& config,
                                              const GainScaling& scale);
  // config's wbc / contact parameters, scaled to the robot when gains_from_model. Real-time safe.
  [[nodiscard]] WbcParams wbc_params(const ControllerConfig& config) const noexcept;
  [[nodiscard]] ContactEstimatorParams contact_params(const ControllerConfig& config) const noexcept;
  static void validate_delay(const ControllerConfig& config);
  void gait_input(const VelocityCommand& command, bool walk) noexcept;

  const Robot& robot_;
  WbcStructure wbc_structure_;
  ControllerConfig config_;
  TurnAuthority turn_;
  GainScaling scale_;  // the robot's ratios to the reference (applied when gains_from_model)
  StateEstimator estimator_;
  GaitGenerator gait_;
  WholeBodyController wbc_;
  EstimatorOutput estimate_;
  GaitInput gait_in_{};
  GaitOutput gait_out_{};
  WbcTask task_{};
  ContactEstimator contact_est_;
  // Delay compensation: the last kMaxDelayCycles cycles' contact schedule and torques.
  struct DelayedCycle {
    std::array<bool, 2> contact{true, true};
    std::array<double, 2> weight{0.5, 0.5};
    std::array<Eigen::Vector2d, 2> contact_point{Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  };
  std::array<DelayedCycle, kMaxDelayCycles> history_{};
  Eigen::MatrixXd torque_history_;  // num_joints x kMaxDelayCycles
  Eigen::MatrixXd qdd_history_;     // nv x kMaxDelayCycles: the commanded accelerations
  Eigen::VectorXd q_pred_;          // nq: the estimate predicted over the delay
  Eigen::VectorXd v_pred_;          // nv
  int history_head_ = 0;            // index of the newest entry
  Eigen::VectorXd applied_torque_;  // num_joints, scratch
  Eigen::VectorXd passive_scratch_;  // num_joints: the modelled joint damping/friction
  std::array<Eigen::Vector2d, 2> contact_point_{Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  [[nodiscard]] int delay_cycles() const noexcept;
  void predict_state() noexcept;
  ContactResponse held_response_;  // what a drive's held torque does to the commanded motion
  Eigen::VectorXd held_dtau_;      // num_joints: held minus computed torque
  Eigen::VectorXd held_force_;     // nv: S^T held_dtau_
  Eigen::VectorXd held_dqdd_;      // nv
  WbcStatus wbc_status_ = WbcStatus::kOk;
  std::vector<double> upper_posture_;
  std::array<bool, 2> contact_{true, true};
  std::array<bool, 2> odometry_contact_{true, true};  // contacts given to the estimator last cycle
  std::array<double, 2> contact_weight_{0.5, 0.5};
  ControllerTimings timings_{};
  bool reset_done_ = false;
};

}  // namespace comand::control
