#pragma once
// State estimator (DESIGN.md section 3): the floating-base state q, v in model conventions
// (docs/model.md) from what the robot's sensors give — joint encoders and velocities, and the
// pelvis IMU (orientation of the IMU frame in the world, gyro and specific force in the IMU frame).
// It never reads simulator ground truth.
//
//  - Base orientation: IMU orientation through the IMU-to-base rotation (the model's placement of
//    the IMU frame; an IMU on the upper body, behind waist joints, is placed by FK of the measured
//    joints each sample); optionally a complementary filter that integrates the gyro and pulls
//    slowly towards the IMU orientation (orientation_time_constant_s).
//  - Base angular velocity: the gyro rotated into the base frame, minus the IMU body's rate
//    relative to the base from the measured joint rates (zero for an IMU on the base).
//  - Leg odometry: the contact point of a foot in contact (EstimatorInput::contact_point, e.g. its
//    centre of pressure; default the sole origin) is assumed fixed in the world: a foot that rocks
//    turns about it, and its latched sole-origin position rolls with the foot's rotation. Base position
//    p = P_foot − R r_foot (r_foot: sole position relative to the base from FK of the measured
//    joints, P_foot: the sole's world position latched when it touched down, from the estimate at
//    that instant, so a contact switch does not make the estimate jump). Base velocity from the
//    no-slip constraint of each contact sole, ṗ = −R (ω × r_foot + ṙ_foot); double support is the
//    weighted mean of both feet.
//  - Optional Kalman filter (use_kalman): state [base position; base velocity] (world, 6),
//    predicted with the accelerometer (rotated to world, gravity added back, IMU lever arm
//    removed), corrected with the leg-odometry position and velocity.
//  - CoM position and velocity (world) from the model at the estimated (q, v).
// Configuration (constructor, set_params) may throw; reset() and update() are noexcept and
// allocation-free (real-time safe). Documentation and measured errors: docs/estimator.md.

#include "control/dynamics.hpp"
#include "control/model.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <span>

namespace comand::control {

// control/robot_description.hpp (not included here: it and control/gait_generator.hpp both define
// kLeft/kRight, and the controller includes this header next to the gait generator).
struct RobotIndices;

struct EstimatorParams {
  bool use_kalman = true;                  // fuse accelerometer and leg odometry (false: odometry only)
  double orientation_time_constant_s = 0.0;  // complementary filter gyro ↔ IMU orientation; 0: IMU as is
  double joint_velocity_cutoff_hz = 0.0;     // first-order low-pass on joint velocities; 0: off
  double kf_accel_noise_m_s2 = 1.0;          // process noise: std of the world acceleration error
  double kf_position_noise_m = 0.03;         // measurement noise: std of the odometry base position
  double kf_velocity_noise_m_s = 0.05;       // measurement noise: std of the odometry base velocity
  double kf_initial_position_std_m = 0.01;   // covariance at reset
  double kf_initial_velocity_std_m_s = 0.1;  // covariance at reset (velocity starts at zero)
  double max_imu_quaternion_norm_error = 0.1;  // | |q_imu| − 1 | above this: invalid input
  // Complementary filter on joint positions: integrate the measured joint rates, pull towards
  // the encoders with this time constant (lag-free for consistent data); 0: encoders as is.
  double joint_position_time_constant_s = 0.0;
  // Robust odometry update: a velocity innovation whose Mahalanobis distance d exceeds this gate
  // (in standard deviations of its predicted spread) has its measurement noise scaled by d / gate
  // (a Huber weight: the correction stays bounded, so the filter still converges after a real
  // jump). It is what keeps a foot that is not yet on the ground, slips or rocks from dragging the
  // estimate. 0: off (plain Kalman update).
  double kf_innovation_gate = 0.0;
  // A clipped accelerometer axis (the IMU's range exceeded, e.g. a hard foot impact) hides an
  // unknown part of the acceleration: for that sample the axis gets this process noise std
  // instead of kf_accel_noise_m_s2, so the odometry update, not the clipped value, sets the
  // velocity along it. 0 (the default) or anything below kf_accel_noise_m_s2: the clipped value
  // is used as is. Off by default: the clip happens at a landing impact, when the landing foot's
  // odometry is no better (rough ±5 cm: 15 of 20 terrain seeds walk with 30 m/s², 18 of 20 off;
  // docs/estimator.md).
  double kf_saturation_noise_m_s2 = 0.0;
};

// Registration of the tunable double parameters: name, unit, bounds (inclusive) and doc.
// use_kalman (bool) is the only other field.
struct EstimatorParamInfo {
  const char* name;
  const char* unit;
  double min;
  double max;
  const char* doc;
  double EstimatorParams::* field;
};

inline constexpr std::array<EstimatorParamInfo, 11> kEstimatorParamInfo{{
    {"orientation_time_constant_s", "s", 0.0, 10.0,
     "complementary filter time constant (gyro integration pulled towards the IMU orientation); 0 = IMU as is",
     &EstimatorParams::orientation_time_constant_s},
    {"joint_velocity_cutoff_hz", "Hz", 0.0, 1000.0, "first-order low-pass cutoff on joint velocities; 0 = off",
     &EstimatorParams::joint_velocity_cutoff_hz},
    {"kf_accel_noise_m_s2", "m/s^2", 1e-6, 100.0, "Kalman process noise: std of the predicted acceleration",
     &EstimatorParams::kf_accel_noise_m_s2},
    {"kf_position_noise_m", "m", 1e-6, 10.0, "Kalman measurement noise: std of the odometry base position",
     &EstimatorParams::kf_position_noise_m},
    {"kf_velocity_noise_m_s", "m/s", 1e-6, 10.0, "Kalman measurement noise: std of the odometry base velocity",
     &EstimatorParams::kf_velocity_noise_m_s},
    {"kf_initial_position_std_m", "m", 1e-9, 10.0, "Kalman initial position std at reset",
     &EstimatorParams::kf_initial_position_std_m},
    {"kf_initial_velocity_std_m_s", "m/s", 1e-9, 10.0, "Kalman initial velocity std at reset",
     &EstimatorParams::kf_initial_velocity_std_m_s},
    {"max_imu_quaternion_norm_error", "-", 0.0, 0.9, "IMU quaternions whose norm is further than this from 1 are refused",
     &EstimatorParams::max_imu_quaternion_norm_error},
    {"joint_position_time_constant_s", "s", 0.0, 1.0,
     "complementary filter on joint positions (joint rates integrated, pulled towards the encoders); 0 = encoders as is",
     &EstimatorParams::joint_position_time_constant_s},
    {"kf_innovation_gate", "-", 0.0, 100.0,
     "Kalman odometry gate in standard deviations: a larger velocity innovation has its noise scaled by distance / gate; 0 = off",
     &EstimatorParams::kf_innovation_gate},
    {"kf_saturation_noise_m_s2", "m/s^2", 0.0, 1000.0,
     "Kalman process noise std of an accelerometer axis whose sample was clipped at the IMU's range (the part the clip hides); 0 = off, the clipped value as is",
     &EstimatorParams::kf_saturation_noise_m_s2},
}};

// Throws std::invalid_argument naming the parameter, its value and the bounds (non-finite included).
void validate(const EstimatorParams& params);

enum class EstimatorStatus : std::uint8_t {
  ok,                 // estimate from contact(s) (and IMU)
  no_contact,         // no foot in contact: position/velocity dead-reckoned (or Kalman-predicted)
  not_reset,          // update() before reset()
  wrong_input_size,   // joint spans do not have num_joints entries
  wrong_output_size,  // EstimatorOutput not sized for this model
  invalid_input,      // dt ≤ 0 or non-finite, non-finite sample, bad IMU quaternion, bad weight
  kinematics_failed,  // the model refused the measured configuration
};

[[nodiscard]] const char* to_string(EstimatorStatus status) noexcept;

// One sample of the robot's sensors. Joint arrays in MODEL joint order (docs/model.md).
struct EstimatorInput {
  double dt_s = 0.001;                          // time since the previous sample
  std::span<const double> joint_position_rad;   // num_joints
  std::span<const double> joint_velocity_rad_s; // num_joints
  Eigen::Quaterniond imu_orientation = Eigen::Quaterniond::Identity();  // IMU frame in world
  Vector3 imu_angular_velocity_rad_s = Vector3::Zero();                 // IMU frame
  Vector3 imu_linear_acceleration_m_s2 = Vector3::Zero();               // specific force a − g, IMU frame
  // Per IMU axis: the accelerometer sample is at the end of its range (clipped; the HAL tells).
  std::array<bool, 3> imu_acceleration_saturated{false, false, false};
  std::array<bool, 2> contact{true, true};        // [left, right], from the gait phase
  std::array<double, 2> contact_weight{0.5, 0.5}; // double-support weight per foot (≥ 0; normalised)
  // Contact point of each foot in its sole frame (x, y on the sole plane): the point that does not
  // move while the foot is in contact (e.g. the centre of pressure). A foot that rocks or rolls on
  // an edge turns about this point, not about the sole origin. Zero: the sole origin.
  std::array<Eigen::Vector2d, 2> contact_point{Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
};

// Sized by the constructor for a model; update() writes every field.
struct EstimatorOutput {
  explicit EstimatorOutput(const Model& model);

  Eigen::VectorXd q;                      // nq, model conventions
  Eigen::VectorXd v;                      // nv, base twist in the base frame
  Vector3 com = Vector3::Zero();          // world, m
  Vector3 com_velocity = Vector3::Zero(); // world, m/s
  Vector3 base_velocity_world = Vector3::Zero();  // ṗ of the base origin, world, m/s
  std::array<Se3, 2> sole{};              // sole frame poses in the world [left, right]
  std::array<Vector3, 2> sole_anchor{};   // latched world position of each contact sole
  std::array<bool, 2> contact{false, false};
  EstimatorStatus status = EstimatorStatus::not_reset;
  bool healthy = false;                   // status == ok
};

class StateEstimator {
 public:
  // Throws std::invalid_argument for invalid parameters, frames not in the model, or an IMU frame
  // moved by a leg joint. Keeps a reference to the model (must outlive this).
  StateEstimator(const Model& model, const RobotIndices& indices, const EstimatorParams& params);

  // Starts from a configuration guess (nq; e.g. the nominal standing pose) with the given feet in
  // contact: their world positions are latched from FK at q_guess, velocity starts at zero.
  // Returns wrong_input_size / invalid_input / kinematics_failed, else ok. Real-time safe.
  [[nodiscard]] EstimatorStatus reset(const Eigen::Ref<const Eigen::VectorXd>& q_guess,
                                      std::array<bool, 2> contact) noexcept;

  // One sample. On a status other than ok / no_contact the output and the state are left unchanged.
  [[nodiscard]] EstimatorStatus update(const EstimatorInput& input, EstimatorOutput& output) noexcept;

  [[nodiscard]] const EstimatorParams& params() const noexcept { return params_; }
  // Validates (throws like the constructor); filter state is kept. Call between cycles.
  void set_params(const EstimatorParams& params);

  // Counters since construction.
  [[nodiscard]] std::uint64_t rejected_samples() const noexcept { return rejected_; }
  [[nodiscard]] std::uint64_t no_contact_samples() const noexcept { return no_contact_; }
  // Odometry samples whose noise the innovation gate inflated.
  [[nodiscard]] std::uint64_t gated_samples() const noexcept { return gated_; }
  // Samples with at least one clipped accelerometer axis (kf_saturation_noise_m_s2 applied).
  [[nodiscard]] std::uint64_t saturated_samples() const noexcept { return saturated_; }

 private:
  using Vector6d = Eigen::Matrix<double, 6, 1>;
  using Matrix6d = Eigen::Matrix<double, 6, 6>;

  [[nodiscard]] bool input_valid(const EstimatorInput& in) const noexcept;

  const Model& model_;
  EstimatorParams params_;
  std::array<int, 2> sole_frame_{};
  int imu_frame_ = -1;
  bool imu_on_base_ = true;                   // false: IMU on the upper body (pose from the joints)
  Matrix3 base_R_imu_ = Matrix3::Identity();  // IMU axes in the base frame (last sample)
  Vector3 base_p_imu_ = Vector3::Zero();      // IMU origin in the base frame (last sample)

  Data data_;               // FK of the measured joints with the base at the origin
  Eigen::VectorXd q_rel_;   // nq: base at identity, measured joints
  Eigen::VectorXd v_rel_;   // nv: zero base twist, (filtered) joint rates
  Eigen::VectorXd qd_filtered_;
  Eigen::VectorXd q_filtered_;  // joint positions as used (filtered), last accepted sample

  bool reset_done_ = false;
  bool first_sample_ = true;
  Eigen::Quaterniond base_orientation_ = Eigen::Quaterniond::Identity();
  Vector3 omega_prev_ = Vector3::Zero();  // gyro of the last sample, base frame
  Vector3 imu_lever_velocity_prev_ = Vector3::Zero();  // IMU point velocity relative to the base origin, world
  Vector3 position_ = Vector3::Zero();   // base origin, world
  Vector3 velocity_ = Vector3::Zero();   // base origin, world
  std::array<Vector3, 2> anchor_{};      // latched sole world positions
  std::array<Vector3, 2> foot_estimate_{};  // base position implied by each anchor, last sample
  std::array<Matrix3, 2> foot_rotation_prev_{Matrix3::Identity(), Matrix3::Identity()};  // world
  std::array<bool, 2> contact_prev_{false, false};
  Vector6d kf_x_ = Vector6d::Zero();     // [p; ṗ] world
  Matrix6d kf_p_ = Matrix6d::Identity();

  std::uint64_t rejected_ = 0;
  std::uint64_t no_contact_ = 0;
  std::uint64_t gated_ = 0;
  std::uint64_t saturated_ = 0;
};

}  // namespace comand::control
