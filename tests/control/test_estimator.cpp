// State estimator (control/estimator.*) on the project's COMAN model, with synthetic sensor data
// computed from known base states through the model (no simulator).
#include "control/estimator.hpp"

#include "control/robot_description.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace comand::control {
namespace {

const Robot& robot() {
  static const Robot r = load_robot(test::source_dir() / "config/robots/coman/robot.yaml");
  return r;
}

// What the robot's sensors would read at (q, v) with the IMU origin accelerating at a_imu_world.
struct Sensors {
  std::vector<double> qj;
  std::vector<double> qdj;
  Eigen::Quaterniond imu_q = Eigen::Quaterniond::Identity();
  Vector3 gyro = Vector3::Zero();
  Vector3 accel = Vector3::Zero();

  EstimatorInput input(double dt, std::array<bool, 2> contact, std::array<double, 2> weight = {0.5, 0.5}) const {
    EstimatorInput in;
    in.dt_s = dt;
    in.joint_position_rad = qj;
    in.joint_velocity_rad_s = qdj;
    in.imu_orientation = imu_q;
    in.imu_angular_velocity_rad_s = gyro;
    in.imu_linear_acceleration_m_s2 = accel;
    in.contact = contact;
    in.contact_weight = weight;
    return in;
  }
};

Sensors sense(const Eigen::VectorXd& q, const Eigen::VectorXd& v, const Vector3& a_imu_world) {
  const Robot& rb = robot();
  Data data(rb.model);
  EXPECT_EQ(forward_kinematics(rb.model, data, q, v), DynamicsStatus::ok);
  const int imu = rb.indices.imu_frame;
  Vector6 vel;
  EXPECT_EQ(frame_velocity(rb.model, data, imu, ReferenceFrame::local, vel), DynamicsStatus::ok);
  Sensors s;
  const int n = rb.model.num_joints();
  s.qj.assign(q.data() + 7, q.data() + 7 + n);
  s.qdj.assign(v.data() + 6, v.data() + 6 + n);
  const Matrix3 R = data.frame_placement(imu).rotation;
  s.imu_q = Eigen::Quaterniond(R);
  s.gyro = vel.tail<3>();
  s.accel = R.transpose() * (a_imu_world - rb.model.gravity());
  return s;
}

Vector3 frame_position(const Eigen::VectorXd& q, int frame) {
  Data data(robot().model);
  EXPECT_EQ(forward_kinematics(robot().model, data, q), DynamicsStatus::ok);
  return data.frame_placement(frame).translation;
}

struct ComState {
  Vector3 p;
  Vector3 v;
};
ComState true_com(const Eigen::VectorXd& q, const Eigen::VectorXd& v) {
  Data data(robot().model);
  EXPECT_EQ(forward_kinematics(robot().model, data, q, v), DynamicsStatus::ok);
  EXPECT_EQ(center_of_mass(robot().model, data), DynamicsStatus::ok);
  return {data.com(), data.com_velocity()};
}

// Angle between two base orientations given as q vectors (sign-insensitive), rad.
double orientation_error(const Eigen::VectorXd& qa, const Eigen::VectorXd& qb) {
  const Eigen::Quaterniond a(qa(6), qa(3), qa(4), qa(5));
  const Eigen::Quaterniond b(qb(6), qb(3), qb(4), qb(5));
  return a.normalized().angularDistance(b.normalized());
}

// Base translation that puts `frame` at `target` for the orientation and joints of q.
Eigen::VectorXd place_frame(Eigen::VectorXd q, int frame, const Vector3& target) {
  q.head<3>().setZero();
  q.head<3>() = target - frame_position(q, frame);
  return q;
}

// Random configuration near the nominal posture, uniformly random base orientation.
Eigen::VectorXd random_q(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::VectorXd q = robot().indices.nominal_q;
  const Eigen::Vector4d c(g(rng), g(rng), g(rng), g(rng));  // uniform on the unit sphere S3
  q.segment<4>(3) = c.normalized();
  for (int j = 0; j < robot().model.num_joints(); ++j) q(7 + j) += 0.4 * u(rng);
  return q;
}

// Base linear velocity (base frame) that keeps `frame` still for the rest of v.
void pin_frame(const Eigen::VectorXd& q, Eigen::VectorXd& v, int frame) {
  Data data(robot().model);
  EXPECT_EQ(forward_kinematics(robot().model, data, q), DynamicsStatus::ok);
  Matrix6X J(6, robot().model.nv());
  EXPECT_EQ(frame_jacobian(robot().model, data, frame, ReferenceFrame::local_world_aligned, J), DynamicsStatus::ok);
  const Eigen::MatrixXd A = J.topLeftCorner(3, 3);
  const Eigen::VectorXd rhs = -J.topRightCorner(3, J.cols() - 3) * v.tail(v.size() - 3);
  v.head<3>() = A.fullPivLu().solve(rhs);
}

// ---------------------------------------------------------------------------------------------
// (1) Exact sensor data at random states: the estimator recovers q, v and the CoM.

TEST(Estimator, RecoversKnownStateSingleSupport) {
  const Robot& rb = robot();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int right = rb.indices.sole_frames[kRight];
  double worst_p = 0.0, worst_rot = 0.0, worst_v = 0.0, worst_com = 0.0;
  for (int trial = 0; trial < 20; ++trial) {
    const Vector3 anchor(u(rng), u(rng), 0.1 * u(rng));
    // Guess: nominal pose with the right sole on the anchor. Truth: random orientation and joints
    // with the right sole on the same anchor.
    const Eigen::VectorXd q_guess = place_frame(rb.indices.nominal_q, right, anchor);
    const Eigen::VectorXd q = place_frame(random_q(rng), right, anchor);
    Eigen::VectorXd v(rb.model.nv());
    for (int i = 0; i < v.size(); ++i) v(i) = u(rng);
    pin_frame(q, v, right);

    StateEstimator est(rb.model, rb.indices, EstimatorParams{.use_kalman = false});
    ASSERT_EQ(est.reset(q_guess, {false, true}), EstimatorStatus::ok);
    const Sensors s = sense(q, v, Vector3::Zero());
    EstimatorOutput out(rb.model);
    ASSERT_EQ(est.update(s.input(0.001, {false, true}), out), EstimatorStatus::ok);
    EXPECT_TRUE(out.healthy);

    worst_p = std::max(worst_p, (out.q.head<3>() - q.head<3>()).norm());
    worst_rot = std::max(worst_rot, orientation_error(out.q, q));
    EXPECT_EQ(out.q.tail(rb.model.num_joints()), q.tail(rb.model.num_joints()));
    worst_v = std::max(worst_v, (out.v - v).cwiseAbs().maxCoeff());
    const ComState com = true_com(q, v);
    worst_com = std::max({worst_com, (out.com - com.p).norm(), (out.com_velocity - com.v).norm()});
    // Sole poses in the world equal FK at the true state.
    Data data(rb.model);
    ASSERT_EQ(forward_kinematics(rb.model, data, q), DynamicsStatus::ok);
    for (int f = 0; f < 2; ++f) {
      const Se3& truth = data.frame_placement(rb.indices.sole_frames[static_cast<std::size_t>(f)]);
      EXPECT_LT((out.sole[static_cast<std::size_t>(f)].translation - truth.translation).norm(), 1e-9);
      EXPECT_LT((out.sole[static_cast<std::size_t>(f)].rotation - truth.rotation).norm(), 1e-9);
    }
    EXPECT_LT((out.sole_anchor[kRight] - anchor).norm(), 1e-12);
  }
  std::printf("exact single support: position %.2e m, orientation %.2e rad, v %.2e, CoM %.2e\n", worst_p,
              worst_rot, worst_v, worst_com);
  EXPECT_LT(worst_p, 1e-9);
  EXPECT_LT(worst_rot, 1e-9);
  EXPECT_LT(worst_v, 1e-9);
  EXPECT_LT(worst_com, 1e-9);
}

// An IMU on the torso (strider: the IMU on the chest behind the waist yaw joint, mounted turned):
// the base orientation and rate come from the IMU through the measured joint angles and rates.
TEST(Estimator, RecoversBaseStateFromATorsoImu) {
  static const Robot rb = load_robot(test::source_dir() / "tests/data/robots/strider/robot.yaml");
  const int imu = rb.indices.imu_frame;
  ASSERT_NE(rb.model.frame(imu).body, 0) << "the strider's IMU is expected on the torso";
  const int right = rb.indices.sole_frames[kRight];
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double worst_rot = 0.0, worst_w = 0.0, worst_v = 0.0, worst_p = 0.0;
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::VectorXd q = rb.indices.nominal_q;
    q.segment<4>(3) = Eigen::Vector4d(u(rng), u(rng), u(rng), u(rng) + 2.0).normalized();
    for (int j = 0; j < rb.model.num_joints(); ++j) q(7 + j) += 0.3 * u(rng);
    Data data(rb.model);
    ASSERT_EQ(forward_kinematics(rb.model, data, q), DynamicsStatus::ok);
    q.head<3>() -= data.frame_placement(right).translation;  // right sole at the origin
    Eigen::VectorXd v(rb.model.nv());
    for (int i = 0; i < v.size(); ++i) v(i) = u(rng);
    // Base linear velocity that keeps the right sole still.
    ASSERT_EQ(forward_kinematics(rb.model, data, q), DynamicsStatus::ok);
    Matrix6X J(6, rb.model.nv());
    ASSERT_EQ(frame_jacobian(rb.model, data, right, ReferenceFrame::local_world_aligned, J), DynamicsStatus::ok);
    v.head<3>() = J.topLeftCorner(3, 3).fullPivLu().solve(-J.topRightCorner(3, J.cols() - 3) * v.tail(v.size() - 3));
    // What the torso IMU reads.
    ASSERT_EQ(forward_kinematics(rb.model, data, q, v), DynamicsStatus::ok);
    Vector6 vel;
    ASSERT_EQ(frame_velocity(rb.model, data, imu, ReferenceFrame::local, vel), DynamicsStatus::ok);
    const int n = rb.model.num_joints();
    const std::vector<double> qj(q.data() + 7, q.data() + 7 + n), qdj(v.data() + 6, v.data() + 6 + n);
    EstimatorInput in;
    in.joint_position_rad = qj;
    in.joint_velocity_rad_s = qdj;
    in.imu_orientation = Eigen::Quaterniond(data.frame_placement(imu).rotation);
    in.imu_angular_velocity_rad_s = vel.tail<3>();
    in.imu_linear_acceleration_m_s2 = data.frame_placement(imu).rotation.transpose() * -rb.model.gravity();
    in.contact = {false, true};

    StateEstimator est(rb.model, rb.indices, EstimatorParams{.use_kalman = false});
    ASSERT_EQ(est.reset(q, {false, true}), EstimatorStatus::ok);
    EstimatorOutput out(rb.model);
    ASSERT_EQ(est.update(in, out), EstimatorStatus::ok);
    const Eigen::Quaterniond a(out.q(6), out.q(3), out.q(4), out.q(5)), b(q(6), q(3), q(4), q(5));
    worst_rot = std::max(worst_rot, a.angularDistance(b));
    worst_w = std::max(worst_w, (out.v.segment<3>(3) - v.segment<3>(3)).norm());
    worst_v = std::max(worst_v, (out.v.head<3>() - v.head<3>()).norm());
    worst_p = std::max(worst_p, (out.q.head<3>() - q.head<3>()).norm());
  }
  std::printf("torso IMU: orientation %.2e rad, angular velocity %.2e rad/s, velocity %.2e m/s, position %.2e m\n",
              worst_rot, worst_w, worst_v, worst_p);
  EXPECT_LT(worst_rot, 1e-9);
  EXPECT_LT(worst_w, 1e-9);
  EXPECT_LT(worst_v, 1e-9);
  EXPECT_LT(worst_p, 1e-9);
  // An IMU on a leg is refused, naming the leg joint.
  RobotIndices on_leg = rb.indices;
  on_leg.imu_frame = rb.indices.foot_frames[kLeft];
  try {
    StateEstimator est(rb.model, on_leg, EstimatorParams{});
    ADD_FAILURE() << "IMU on the foot accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("leg joint"), std::string::npos) << e.what();
  }
}

TEST(Estimator, RecoversKnownStateDoubleSupportWeighted) {
  const Robot& rb = robot();
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int left = rb.indices.sole_frames[kLeft];
  const int right = rb.indices.sole_frames[kRight];
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd q = place_frame(random_q(rng), left, Vector3(u(rng), u(rng), 0.0));
    // Velocity with both soles still: base linear from the left sole, right-leg rates from the right.
    Eigen::VectorXd v(rb.model.nv());
    for (int i = 0; i < v.size(); ++i) v(i) = u(rng);
    pin_frame(q, v, left);
    Data data(rb.model);
    ASSERT_EQ(forward_kinematics(rb.model, data, q), DynamicsStatus::ok);
    Matrix6X J(6, rb.model.nv());
    ASSERT_EQ(frame_jacobian(rb.model, data, right, ReferenceFrame::local_world_aligned, J), DynamicsStatus::ok);
    const int kLegJoints = static_cast<int>(rb.indices.leg_joints[kRight].size());
    Eigen::MatrixXd Jr(3, kLegJoints);
    for (int k = 0; k < kLegJoints; ++k) {
      const int col = 6 + rb.indices.leg_joints[kRight][static_cast<std::size_t>(k)];
      Jr.col(k) = J.block(0, col, 3, 1);
      v(col) = 0.0;
    }
    const Eigen::VectorXd rest = J.topRows<3>() * v;
    const Eigen::VectorXd qd_r = Jr.completeOrthogonalDecomposition().solve(-rest);
    for (int k = 0; k < kLegJoints; ++k) v(6 + rb.indices.leg_joints[kRight][static_cast<std::size_t>(k)]) = qd_r(k);
    Vector6 vl, vr;
    ASSERT_EQ(forward_kinematics(rb.model, data, q, v), DynamicsStatus::ok);
    ASSERT_EQ(frame_velocity(rb.model, data, left, ReferenceFrame::local_world_aligned, vl), DynamicsStatus::ok);
    ASSERT_EQ(frame_velocity(rb.model, data, right, ReferenceFrame::local_world_aligned, vr), DynamicsStatus::ok);
    ASSERT_LT(vl.head<3>().norm() + vr.head<3>().norm(), 1e-10);  // the test state is right

    StateEstimator est(rb.model, rb.indices, EstimatorParams{.use_kalman = false});
    ASSERT_EQ(est.reset(q, {true, true}), EstimatorStatus::ok);
    const Sensors s = sense(q, v, Vector3::Zero());
    EstimatorOutput out(rb.model);
    ASSERT_EQ(est.update(s.input(0.001, {true, true}, {0.3, 0.7}), out), EstimatorStatus::ok);
    EXPECT_LT((out.q.head<3>() - q.head<3>()).norm(), 1e-9);
    EXPECT_LT(orientation_error(out.q, q), 1e-9);
    EXPECT_LT((out.v - v).cwiseAbs().maxCoeff(), 1e-9);
  }
}

// ---------------------------------------------------------------------------------------------
// Synthetic walking-like trajectory. Joints and base orientation are smooth functions of a clock;
// the base position keeps the pivot sole at its anchor. Segments: right-foot stance (clock = t),
// a still double support (everything frozen at the end of the first stance), left-foot stance
// (clock resumes). Velocities and accelerations by central differences of the exact poses.

struct Trajectory {
  double t_right_end = 1.2;  // s
  double t_double_end = 1.4;
  Vector3 right_anchor{0.05, -0.08, 0.0};
  Vector3 left_anchor = Vector3::Zero();

  Trajectory() { left_anchor = frame_position(q_clock(t_right_end, kRight, right_anchor), sole(kLeft)); }

  static int sole(int foot) { return robot().indices.sole_frames[static_cast<std::size_t>(foot)]; }

  static Eigen::VectorXd q_clock(double s, int pivot, const Vector3& anchor) {
    const Robot& rb = robot();
    Eigen::VectorXd q = rb.indices.nominal_q;
    const Vector3 theta(0.05 * std::sin(1.3 * s), 0.04 * std::sin(1.7 * s + 0.3), 0.3 + 0.2 * std::sin(0.9 * s));
    const Eigen::Quaterniond rot(Eigen::AngleAxisd(theta.norm(), theta.normalized()));
    q.segment<4>(3) = rot.coeffs();
    for (int j = 0; j < rb.model.num_joints(); ++j) {
      q(7 + j) += 0.15 * std::sin((1.0 + 0.37 * j) * s + 0.5 * j);
    }
    return place_frame(q, sole(pivot), anchor);
  }

  [[nodiscard]] int segment(double t) const { return t < t_right_end ? 0 : (t < t_double_end ? 1 : 2); }
  [[nodiscard]] std::array<bool, 2> contact(double t) const {
    const int seg = segment(t);
    return {seg >= 1, seg <= 1};
  }
  // Pose at time t evaluated with the formula of segment seg (so differences stay inside it).
  [[nodiscard]] Eigen::VectorXd q_at(double t, int seg) const {
    if (seg == 0) return q_clock(t, kRight, right_anchor);
    if (seg == 1) return q_clock(t_right_end, kRight, right_anchor);
    return q_clock(t - (t_double_end - t_right_end), kLeft, left_anchor);
  }
  [[nodiscard]] Eigen::VectorXd v_at(double t, int seg) const {
    const double h = 1e-5;
    const Eigen::VectorXd q0 = q_at(t, seg);
    Eigen::VectorXd dp(robot().model.nv()), dm(robot().model.nv());
    EXPECT_EQ(difference(robot().model, q0, q_at(t + h, seg), dp), DynamicsStatus::ok);
    EXPECT_EQ(difference(robot().model, q0, q_at(t - h, seg), dm), DynamicsStatus::ok);
    return (dp - dm) / (2.0 * h);
  }
  [[nodiscard]] Vector3 imu_accel_at(double t, int seg) const {
    const double h = 1e-3;
    const int imu = robot().indices.imu_frame;
    return (frame_position(q_at(t + h, seg), imu) - 2.0 * frame_position(q_at(t, seg), imu) +
            frame_position(q_at(t - h, seg), imu)) /
           (h * h);
  }
};

struct Sample {
  Eigen::VectorXd q, v;
  Sensors sensors;
  std::array<bool, 2> contact;
};

std::vector<Sample> sample_trajectory(const Trajectory& traj, double duration_s, double dt) {
  std::vector<Sample> out;
  for (int k = 0; k * dt < duration_s; ++k) {
    const double t = k * dt;
    const int seg = traj.segment(t);
    Sample s;
    s.q = traj.q_at(t, seg);
    s.v = traj.v_at(t, seg);
    s.sensors = sense(s.q, s.v, traj.imu_accel_at(t, seg));
    s.contact = traj.contact(t);
    out.push_back(std::move(s));
  }
  return out;
}

const std::vector<Sample>& trajectory_samples() {
  static const std::vector<Sample> samples = sample_trajectory(Trajectory(), 2.6, 0.001);
  return samples;
}

// (2) + (4): exact data along the trajectory, through a right stance → double support → left
// stance: the estimate tracks the base and does not jump at the switches.
TEST(Estimator, TracksTrajectoryThroughContactSwitches) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  // The generator is right: the pivot sole is still (velocity by FK at the sampled v).
  for (std::size_t k = 0; k < samples.size(); k += 97) {
    Data data(rb.model);
    ASSERT_EQ(forward_kinematics(rb.model, data, samples[k].q, samples[k].v), DynamicsStatus::ok);
    for (int f = 0; f < 2; ++f) {
      if (!samples[k].contact[static_cast<std::size_t>(f)]) continue;
      Vector6 vel;
      ASSERT_EQ(frame_velocity(rb.model, data, Trajectory::sole(f), ReferenceFrame::local_world_aligned, vel),
                DynamicsStatus::ok);
      ASSERT_LT(vel.head<3>().norm(), 1e-8) << "sample " << k << " foot " << f;
    }
  }
  for (const bool kalman : {false, true}) {
    StateEstimator est(rb.model, rb.indices, EstimatorParams{.use_kalman = kalman});
    // Start from a wrong posture guess with the right sole at the right place.
    ASSERT_EQ(est.reset(place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor), {false, true}),
              EstimatorStatus::ok);
    EstimatorOutput out(rb.model);
    double worst_p = 0.0, worst_v = 0.0, worst_com = 0.0, worst_jump = 0.0, worst_v_late = 0.0;
    Vector3 previous = Vector3::Zero();
    for (std::size_t k = 0; k < samples.size(); ++k) {
      const Sample& s = samples[k];
      ASSERT_EQ(est.update(s.sensors.input(0.001, s.contact, {0.5, 0.5}), out), EstimatorStatus::ok);
      const Vector3 v_world = Eigen::Quaterniond(s.q(6), s.q(3), s.q(4), s.q(5)) * Vector3(s.v.head<3>());
      worst_p = std::max(worst_p, (out.q.head<3>() - s.q.head<3>()).norm());
      const double ev = (out.base_velocity_world - v_world).norm();
      worst_v = std::max(worst_v, ev);
      const double t = 0.001 * static_cast<double>(k);
      const bool settled = t > 0.3 && std::abs(t - traj.t_right_end) > 0.2 && t - traj.t_double_end > 0.2;
      if (settled || (t > 0.3 && t < traj.t_right_end)) worst_v_late = std::max(worst_v_late, ev);
      const ComState com = true_com(s.q, s.v);
      worst_com = std::max(worst_com, (out.com - com.p).norm());
      if (k > 0) {
        // Truth moves at most |v| dt per sample: the estimate must not move more than that.
        const double truth_step = (s.q.head<3>() - samples[k - 1].q.head<3>()).norm();
        worst_jump = std::max(worst_jump, (out.q.head<3>() - previous).norm() - truth_step);
      }
      previous = out.q.head<3>();
      EXPECT_LT(orientation_error(out.q, s.q), 1e-9);
    }
    std::printf("trajectory (%s): position %.2e m, velocity %.2e m/s (late %.2e), CoM %.2e m, excess step %.2e m\n",
                kalman ? "kalman" : "odometry", worst_p, worst_v, worst_v_late, worst_com, worst_jump);
    if (!kalman) {
      EXPECT_LT(worst_p, 1e-8);
      EXPECT_LT(worst_v, 1e-7);  // central differences of the truth, h = 1e-5
      EXPECT_LT(worst_com, 1e-8);
    } else {
      // The accelerometer is consistent but the velocity starts at zero and jumps at touchdown.
      EXPECT_LT(worst_p, 2e-3);
      EXPECT_LT(worst_v_late, 2e-2);
    }
    EXPECT_LT(worst_jump, 1e-4);
    // The left anchor was latched at the right place (exact data: the true sole position).
    EXPECT_LT((out.sole_anchor[kLeft] - traj.left_anchor).norm(), kalman ? 2e-3 : 1e-8);
  }
}

// The complementary orientation filter integrates a consistent gyro without drift or lag.
TEST(Estimator, OrientationFilterFollowsConsistentGyro) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  StateEstimator est(rb.model, rb.indices, EstimatorParams{.use_kalman = false, .orientation_time_constant_s = 0.5});
  ASSERT_EQ(est.reset(place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor), {false, true}),
            EstimatorStatus::ok);
  EstimatorOutput out(rb.model);
  // Over the smooth first stance only: at the synthetic freeze the gyro steps from ω to 0 between
  // two samples, which no sampled integration rule follows exactly (error ω dt / 2, then decays).
  double worst_rot = 0.0, worst_p = 0.0;
  for (std::size_t k = 0; 0.001 * static_cast<double>(k) < traj.t_right_end; ++k) {
    const Sample& s = samples[k];
    ASSERT_EQ(est.update(s.sensors.input(0.001, s.contact), out), EstimatorStatus::ok);
    worst_rot = std::max(worst_rot, orientation_error(out.q, s.q));
    worst_p = std::max(worst_p, (out.q.head<3>() - s.q.head<3>()).norm());
  }
  std::printf("orientation filter, exact data: orientation %.2e rad, position %.2e m\n", worst_rot, worst_p);
  EXPECT_LT(worst_rot, 1e-6);
  EXPECT_LT(worst_p, 1e-6);
}

// (4) Contact switches with anchors that disagree (the reset guess has the wrong posture, so the
// two latched soles imply different base positions): in double support the estimate is their
// mean; when a foot lifts the estimate continues from that mean instead of jumping to the
// remaining foot's own estimate, and a touchdown does not move it either.
TEST(Estimator, ContactSwitchDoesNotJumpWithInconsistentAnchors) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  const std::size_t first = 1250;  // in the still double support
  ASSERT_EQ(traj.segment(0.001 * first), 1);
  for (const bool kalman : {false, true}) {
    StateEstimator est(rb.model, rb.indices, EstimatorParams{.use_kalman = kalman});
    // Guess: nominal posture with the left sole on its anchor; the right anchor is then wrong.
    const Eigen::VectorXd guess = place_frame(rb.indices.nominal_q, Trajectory::sole(kLeft), traj.left_anchor);
    ASSERT_EQ(est.reset(guess, {true, true}), EstimatorStatus::ok);
    const double disagreement = (frame_position(guess, Trajectory::sole(kRight)) - traj.right_anchor).norm();
    ASSERT_GT(disagreement, 0.01);
    EstimatorOutput out(rb.model);
    Vector3 previous = Vector3::Zero();
    double worst_excess = 0.0, lift_step = 0.0;
    std::size_t k = first;
    // Double support, the right foot lifts at the segment end (k = 1400), and lands again at
    // k = 1550 (checked at the touchdown sample only: in the synthetic truth it keeps moving).
    for (; k <= first + 300; ++k) {
      const Sample& s = samples[k];
      std::array<bool, 2> contact = s.contact;
      if (k == first + 300) contact = {true, true};
      ASSERT_EQ(est.update(s.sensors.input(0.001, contact), out), EstimatorStatus::ok);
      if (k > first) {
        const double truth_step = (s.q.head<3>() - samples[k - 1].q.head<3>()).norm();
        const double excess = (out.q.head<3>() - previous).norm() - truth_step;
        worst_excess = std::max(worst_excess, excess);
        if (contact[kRight] != samples[k - 1].contact[kRight] || k == first + 300) {
          lift_step = std::max(lift_step, (out.q.head<3>() - previous).norm());
        }
      }
      previous = out.q.head<3>();
    }
    std::printf("inconsistent anchors (%s): disagreement %.3f m, step at switches %.2e m, worst excess step %.2e m\n",
                kalman ? "kalman" : "odometry", disagreement, lift_step, worst_excess);
    EXPECT_LT(worst_excess, kalman ? 1e-4 : 1e-9);
    EXPECT_LT(lift_step, 1e-3);  // the base moves < 1 mm per sample here; half the disagreement is > 5 mm
  }
}

// ---------------------------------------------------------------------------------------------
// (3) The paper's noise (Fig. 5C, config/scenarios/sensor_noise.yaml): IMU orientation 3° std per
// axis (small rotation in the IMU frame, as sim/world.cpp applies it), joint encoders 1° std, plus
// gyro 0.01 rad/s, accelerometer 0.05 m/s², joint velocity 0.05 rad/s. Seeded. RMS errors over
// the trajectory (first 0.3 s excluded) for several configurations fed the same noisy samples.

struct Rms {
  double sum_p = 0.0, sum_v = 0.0, sum_com = 0.0, sum_comv = 0.0, sum_rot = 0.0;
  int n = 0;
  void add(const EstimatorOutput& out, const Sample& s) {
    const Vector3 v_world = Eigen::Quaterniond(s.q(6), s.q(3), s.q(4), s.q(5)) * Vector3(s.v.head<3>());
    const ComState com = true_com(s.q, s.v);
    sum_p += (out.q.head<3>() - s.q.head<3>()).squaredNorm();
    sum_v += (out.base_velocity_world - v_world).squaredNorm();
    sum_com += (out.com - com.p).squaredNorm();
    sum_comv += (out.com_velocity - com.v).squaredNorm();
    const double e = orientation_error(out.q, s.q);
    sum_rot += e * e;
    ++n;
  }
  [[nodiscard]] double p() const { return std::sqrt(sum_p / n); }
  [[nodiscard]] double v() const { return std::sqrt(sum_v / n); }
  [[nodiscard]] double com() const { return std::sqrt(sum_com / n); }
  [[nodiscard]] double comv() const { return std::sqrt(sum_comv / n); }
  [[nodiscard]] double rot_deg() const { return std::sqrt(sum_rot / n) * 180.0 / 3.14159265358979; }
};

TEST(Estimator, PaperNoiseKalmanReducesVelocityError) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  struct Config {
    const char* name;
    EstimatorParams params;
  };
  const std::vector<Config> configs = {
      {"odometry only", EstimatorParams{.use_kalman = false}},
      {"odometry + joint-velocity low-pass 30 Hz",
       EstimatorParams{.use_kalman = false, .joint_velocity_cutoff_hz = 30.0}},
      {"kalman (defaults)", EstimatorParams{.use_kalman = true}},
      {"kalman + orientation filter 0.1 s",
       EstimatorParams{.use_kalman = true, .orientation_time_constant_s = 0.1}},
  };
  std::vector<StateEstimator> est;
  std::vector<EstimatorOutput> out;
  std::vector<Rms> rms(configs.size());
  for (const Config& c : configs) {
    est.emplace_back(rb.model, rb.indices, c.params);
    out.emplace_back(rb.model);
    ASSERT_EQ(est.back().reset(place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor),
                               {false, true}),
              EstimatorStatus::ok);
  }
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  const double deg = 3.14159265358979 / 180.0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    Sensors s = samples[k].sensors;
    const Vector3 d(3.0 * deg * g(rng), 3.0 * deg * g(rng), 3.0 * deg * g(rng));
    s.imu_q = (s.imu_q * Eigen::Quaterniond(Eigen::AngleAxisd(d.norm(), d.normalized()))).normalized();
    for (int i = 0; i < 3; ++i) s.gyro(i) += 0.01 * g(rng);
    for (int i = 0; i < 3; ++i) s.accel(i) += 0.05 * g(rng);
    for (double& x : s.qj) x += 1.0 * deg * g(rng);
    for (double& x : s.qdj) x += 0.05 * g(rng);
    for (std::size_t c = 0; c < configs.size(); ++c) {
      ASSERT_EQ(est[c].update(s.input(0.001, samples[k].contact), out[c]), EstimatorStatus::ok);
      if (k >= 300) rms[c].add(out[c], samples[k]);
    }
  }
  std::printf("paper noise, %d samples (RMS): base position m | base velocity m/s | CoM m | CoM velocity m/s | "
              "orientation deg\n",
              rms[0].n);
  for (std::size_t c = 0; c < configs.size(); ++c) {
    std::printf("  %-42s %.4f | %.4f | %.4f | %.4f | %.2f\n", configs[c].name, rms[c].p(), rms[c].v(), rms[c].com(),
                rms[c].comv(), rms[c].rot_deg());
  }
  // The filter cuts the velocity noise of the odometry substantially, and does not lose position.
  EXPECT_LT(rms[2].v(), 0.5 * rms[0].v());
  EXPECT_LT(rms[2].comv(), 0.5 * rms[0].comv());
  EXPECT_LT(rms[2].p(), rms[0].p());
  // The orientation filter lowers the orientation error below the raw 3° x sqrt(3) noise.
  EXPECT_LT(rms[3].rot_deg(), 0.5 * rms[2].rot_deg());
  EXPECT_LT(rms[3].v(), rms[2].v());
  // Raw IMU: the orientation error is the injected noise (5.2° RMS angle for 3° per axis).
  EXPECT_NEAR(rms[0].rot_deg(), 3.0 * std::sqrt(3.0), 0.3);
}

// The innovation gate: a stance foot that moves for a few ms (landed late, slipping) makes the
// odometry report a base velocity far from the accelerometer's prediction; the gated update
// keeps most of that out of the estimate, leaves consistent data alone, and still converges
// after the prediction itself went wrong (a Huber weight, not a hard rejection).
TEST(Estimator, InnovationGateKeepsAMovingStanceFootOutOfTheVelocity) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  const std::vector<int>& leg = rb.indices.leg_joints[kRight];  // the stance leg of segment 0
  ASSERT_GE(leg.size(), 4U);
  const int knee = leg[3];
  auto run = [&](double gate, bool faults, bool accel_bias, double* worst_fault, double* worst_clean,
                 double* late_after_bias, std::uint64_t* gated) {
    StateEstimator est(rb.model, rb.indices, EstimatorParams{.use_kalman = true, .kf_innovation_gate = gate});
    EXPECT_EQ(est.reset(place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor), {false, true}),
              EstimatorStatus::ok);
    EstimatorOutput out(rb.model);
    *worst_fault = *worst_clean = *late_after_bias = 0.0;
    for (std::size_t k = 0; k < samples.size(); ++k) {
      const double t = 0.001 * static_cast<double>(k);
      Sensors s = samples[k].sensors;
      // 15 ms of a knee rate 3 rad/s off (the foot seen moving at ~0.6 m/s), three times in the
      // right stance.
      const bool fault = faults && (std::fmod(t, 0.3) < 0.015) && t > 0.35 && t < 1.1;
      if (fault) s.qdj[static_cast<std::size_t>(knee)] += 3.0;
      // A wrong accelerometer (1.5 m/s² forward) for 0.2 s in the left stance.
      if (accel_bias && t > 1.7 && t < 1.9) s.accel += samples[k].sensors.imu_q.inverse() * Vector3(1.5, 0.0, 0.0);
      EXPECT_EQ(est.update(s.input(0.001, samples[k].contact), out), EstimatorStatus::ok);
      const Sample& x = samples[k];
      const Vector3 v_world = Eigen::Quaterniond(x.q(6), x.q(3), x.q(4), x.q(5)) * Vector3(x.v.head<3>());
      const double e = (out.base_velocity_world - v_world).norm();
      if (t > 0.35 && t < 1.15) *worst_fault = std::max(*worst_fault, e);
      if (t > 0.3 && std::abs(t - traj.t_right_end) > 0.2 && t - traj.t_double_end > 0.2 && (t < 1.7 || t > 2.2)) {
        *worst_clean = std::max(*worst_clean, (t > 0.35 && t < 1.15) ? 0.0 : e);
      }
      if (t > 2.2) *late_after_bias = std::max(*late_after_bias, e);
    }
    *gated = est.gated_samples();
  };
  double fault_plain = 0, clean_plain = 0, late_plain = 0, fault_gate = 0, clean_gate = 0, late_gate = 0;
  std::uint64_t gated_plain = 0, gated_gate = 0, gated_clean = 0;
  run(0.0, true, true, &fault_plain, &clean_plain, &late_plain, &gated_plain);
  run(3.0, true, true, &fault_gate, &clean_gate, &late_gate, &gated_gate);
  double fault_c = 0, clean_c = 0, late_c = 0;
  run(3.0, false, false, &fault_c, &clean_c, &late_c, &gated_clean);
  std::printf("moving stance foot: worst velocity error %.3f m/s plain, %.3f gated (%llu gated samples); "
              "clean data %.2e / %.2e; 0.3 s after a wrong accelerometer %.2e / %.2e\n",
              fault_plain, fault_gate, static_cast<unsigned long long>(gated_gate), clean_plain, clean_gate,
              late_plain, late_gate);
  EXPECT_EQ(gated_plain, 0U);
  EXPECT_GT(gated_gate, 0U);
  EXPECT_LT(fault_gate, 0.5 * fault_plain);  // the faults are mostly kept out
  EXPECT_LT(clean_gate, 2e-2);                // consistent data: as good as the plain filter's bound
  EXPECT_LT(late_gate, 2e-2);                 // and it re-converges after the accelerometer was wrong
  EXPECT_LT(clean_c, 2e-2);
}

// A hard foot impact exceeds the accelerometer's range (COMAN's IMU PDO: ±65.5 m/s²) and the
// clipped sample misses part of the acceleration. The HAL flags the clipped axis; the filter
// can leave the velocity along it to the leg odometry instead of integrating the clipped value
// (estimator.kf_saturation_noise_m_s2; off by default, see docs/estimator.md).
TEST(Estimator, AClippedAccelerometerAxisLeavesTheVelocityToTheOdometry) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  auto run = [&](bool flag, double* worst_after, std::uint64_t* saturated) {
    EstimatorParams params{.use_kalman = true};
    params.kf_saturation_noise_m_s2 = 30.0;  // off by default (docs/estimator.md)
    StateEstimator est(rb.model, rb.indices, params);
    EXPECT_EQ(est.reset(place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor), {false, true}),
              EstimatorStatus::ok);
    EstimatorOutput out(rb.model);
    *worst_after = 0.0;
    for (std::size_t k = 0; k < samples.size(); ++k) {
      const double t = 0.001 * static_cast<double>(k);
      Sensors s = samples[k].sensors;
      // 6 ms of an impact the IMU clips: 20 m/s² along its x axis and 15 along z are missing.
      const bool clipped = t >= 0.6 && t < 0.606;
      EstimatorInput in = s.input(0.001, samples[k].contact);
      Vector3 a = in.imu_linear_acceleration_m_s2;
      if (clipped) {
        a.x() -= 20.0;
        a.z() -= 15.0;
        if (flag) in.imu_acceleration_saturated = {true, false, true};
      }
      in.imu_linear_acceleration_m_s2 = a;
      EXPECT_EQ(est.update(in, out), EstimatorStatus::ok);
      const Sample& x = samples[k];
      const Vector3 v_world = Eigen::Quaterniond(x.q(6), x.q(3), x.q(4), x.q(5)) * Vector3(x.v.head<3>());
      if (t >= 0.606 && t < 0.7) *worst_after = std::max(*worst_after, (out.base_velocity_world - v_world).norm());
    }
    *saturated = est.saturated_samples();
  };
  double plain = 0.0, flagged = 0.0;
  std::uint64_t sat_plain = 0, sat_flagged = 0;
  run(false, &plain, &sat_plain);
  run(true, &flagged, &sat_flagged);
  std::printf("clipped accelerometer: worst velocity error in the 94 ms after %.3f m/s unflagged, %.3f flagged\n",
              plain, flagged);
  EXPECT_EQ(sat_plain, 0U);
  EXPECT_EQ(sat_flagged, 6U);
  EXPECT_GT(plain, 0.1);             // 6 ms × 25 m/s² of missing acceleration, integrated
  EXPECT_LT(flagged, 0.5 * plain);   // the odometry takes over along the clipped axes
}

// The base turns ever faster in the air (no contact: the velocity is the IMU prediction alone)
// while its origin stays still. The IMU sits off the base origin (COMAN: 8.6 cm on the pelvis;
// strider: on the torso, whose waist joints also accelerate), so it reads the tangential
// acceleration ω̇ × r of the lever arm. The prediction must remove it: the integrated base velocity
// stays zero (before, only ω × (ω × r) was removed and the base velocity drifted by Δω × r — about
// 0.17 m/s here, the error a hard landing left in the estimate on rough ground).
TEST(Estimator, ImuPredictionRemovesTheLeverArmOfAnAcceleratingBase) {
  for (const char* yaml : {"config/robots/coman/robot.yaml", "tests/data/robots/strider/robot.yaml"}) {
    SCOPED_TRACE(yaml);
    const Robot rb = load_robot(test::source_dir() / yaml);
    const Model& m = rb.model;
    const int imu = rb.indices.imu_frame;
    const int n = m.num_joints();
    const double dt = 0.001;
    const Vector3 axis = Vector3(0.3, -0.5, 1.0).normalized();
    const double alpha = 20.0;  // rad/s², base angular acceleration (base frame)
    Eigen::VectorXd q = rb.indices.nominal_q;
    Eigen::VectorXd qdd_joints = Eigen::VectorXd::Zero(n);
    if (m.frame(imu).body != 0) {
      for (int j = 0; j < n; ++j) qdd_joints(j) = 5.0;  // the IMU body moves relative to the base too
    }
    auto v_at = [&](double t) {
      Eigen::VectorXd v = Eigen::VectorXd::Zero(m.nv());
      v.segment<3>(3) = alpha * t * axis;
      v.tail(n) = qdd_joints * t;
      return v;
    };
    auto imu_point_velocity = [&](const Eigen::VectorXd& qq, const Eigen::VectorXd& vv) {
      Data data(m);
      EXPECT_EQ(forward_kinematics(m, data, qq, vv), DynamicsStatus::ok);
      Vector6 vel;
      EXPECT_EQ(frame_velocity(m, data, imu, ReferenceFrame::local_world_aligned, vel), DynamicsStatus::ok);
      return Vector3(vel.head<3>());
    };
    StateEstimator est(m, rb.indices, EstimatorParams{.use_kalman = true});
    ASSERT_EQ(est.reset(q, {false, false}), EstimatorStatus::ok);
    EstimatorOutput out(m);
    Vector3 v_imu_prev = imu_point_velocity(q, v_at(0.0));
    double worst = 0.0;
    for (int k = 0; k <= 100; ++k) {
      const double t = k * dt;
      const Eigen::VectorXd v = v_at(t);
      const Vector3 v_imu = imu_point_velocity(q, v);
      // The accelerometer reads the mean acceleration of its point over the sample.
      const Vector3 a_imu = k == 0 ? Vector3::Zero() : Vector3((v_imu - v_imu_prev) / dt);
      v_imu_prev = v_imu;
      Sensors si;
      {
        Data data(m);
        ASSERT_EQ(forward_kinematics(m, data, q, v), DynamicsStatus::ok);
        Vector6 vel;
        ASSERT_EQ(frame_velocity(m, data, imu, ReferenceFrame::local, vel), DynamicsStatus::ok);
        const Matrix3 R = data.frame_placement(imu).rotation;
        si.qj.assign(q.data() + 7, q.data() + 7 + n);
        si.qdj.assign(v.data() + 6, v.data() + 6 + n);
        si.imu_q = Eigen::Quaterniond(R);
        si.gyro = vel.tail<3>();
        si.accel = R.transpose() * (a_imu - m.gravity());
      }
      EXPECT_EQ(est.update(si.input(dt, {false, false}), out), EstimatorStatus::no_contact);
      const Vector3 v_true = Eigen::Quaterniond(q(6), q(3), q(4), q(5)) * Vector3(v.head<3>());
      worst = std::max(worst, (out.base_velocity_world - v_true).norm());
      // Next state: the base turns (and the joints move) with the velocity of the mid-sample.
      Eigen::VectorXd next(m.nq());
      ASSERT_EQ(integrate(m, q, v_at(t + 0.5 * dt), dt, next), DynamicsStatus::ok);
      q = next;
    }
    std::printf("%s: base velocity error after 0.1 s of 20 rad/s² in the air: %.2e m/s\n", yaml, worst);
    EXPECT_LT(worst, 1e-6);
  }
}

// ---------------------------------------------------------------------------------------------
// (5) update() is allocation-free in every configuration, through contact switches.

TEST(Estimator, UpdateDoesNotAllocate) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  for (const EstimatorParams& p :
       {EstimatorParams{.use_kalman = false}, EstimatorParams{.use_kalman = true, .orientation_time_constant_s = 0.1,
                                                              .joint_velocity_cutoff_hz = 20.0}}) {
    StateEstimator est(rb.model, rb.indices, p);
    EstimatorOutput out(rb.model);
    const Eigen::VectorXd q0 = place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor);
    std::vector<EstimatorInput> inputs;
    for (std::size_t k = 0; k < samples.size(); k += 5) inputs.push_back(samples[k].sensors.input(0.005, samples[k].contact));
    inputs.push_back(samples[0].sensors.input(0.001, {false, false}));  // no contact path
    inputs.push_back(samples[0].sensors.input(-1.0, {true, true}));     // rejected path
    test::AllocationCounter counter;
    EXPECT_EQ(est.reset(q0, {false, true}), EstimatorStatus::ok);
    int ok = 0;
    for (const EstimatorInput& in : inputs) ok += est.update(in, out) == EstimatorStatus::ok ? 1 : 0;
    EXPECT_EQ(counter.count(), 0U);
    EXPECT_EQ(ok, static_cast<int>(inputs.size()) - 2);
  }
}

// ---------------------------------------------------------------------------------------------
// (6) Invalid parameters throw naming the parameter; invalid input gives a status and changes
// nothing.

TEST(Estimator, InvalidParametersThrowWithName) {
  const Robot& rb = robot();
  EXPECT_NO_THROW(validate(EstimatorParams{}));
  for (const EstimatorParamInfo& info : kEstimatorParamInfo) {
    for (const double bad : {std::nan(""), info.min - 1.0, info.max * 2.0 + 1.0}) {
      EstimatorParams p;
      p.*(info.field) = bad;
      try {
        StateEstimator est(rb.model, rb.indices, p);
        ADD_FAILURE() << info.name << " = " << bad << " accepted";
      } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(info.name), std::string::npos) << e.what();
      }
    }
  }
  RobotIndices bad_imu = rb.indices;
  bad_imu.imu_frame = rb.indices.sole_frames[kLeft];  // not on the base body
  try {
    StateEstimator est(rb.model, bad_imu, EstimatorParams{});
    ADD_FAILURE() << "IMU on the foot accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("l_sole"), std::string::npos) << e.what();
  }
  bad_imu.imu_frame = rb.model.num_frames();
  EXPECT_THROW(StateEstimator(rb.model, bad_imu, EstimatorParams{}), std::invalid_argument);
  StateEstimator est(rb.model, rb.indices, EstimatorParams{});
  EstimatorParams p;
  p.kf_position_noise_m = -1.0;
  EXPECT_THROW(est.set_params(p), std::invalid_argument);
  EXPECT_EQ(est.params().kf_position_noise_m, EstimatorParams{}.kf_position_noise_m);
}

TEST(Estimator, InvalidInputIsRefusedWithoutSideEffects) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  const Eigen::VectorXd q0 = place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor);
  StateEstimator est(rb.model, rb.indices, EstimatorParams{});
  StateEstimator reference(rb.model, rb.indices, EstimatorParams{});
  EstimatorOutput out(rb.model), ref_out(rb.model);
  const EstimatorInput good = samples[0].sensors.input(0.001, {false, true});
  EXPECT_EQ(est.update(good, out), EstimatorStatus::not_reset);
  EXPECT_FALSE(out.healthy);
  Eigen::VectorXd q_bad = q0;
  q_bad.segment<4>(3).setZero();
  EXPECT_EQ(est.reset(q_bad, {false, true}), EstimatorStatus::invalid_input);
  EXPECT_EQ(est.reset(q0.head(10), {false, true}), EstimatorStatus::wrong_input_size);
  ASSERT_EQ(est.reset(q0, {false, true}), EstimatorStatus::ok);
  ASSERT_EQ(reference.reset(q0, {false, true}), EstimatorStatus::ok);
  ASSERT_EQ(est.update(good, out), EstimatorStatus::ok);
  ASSERT_EQ(reference.update(good, ref_out), EstimatorStatus::ok);
  const EstimatorOutput before = out;

  std::vector<double> short_q(samples[1].sensors.qj.begin(), samples[1].sensors.qj.end() - 1);
  std::vector<double> nan_q = samples[1].sensors.qj;
  nan_q[3] = std::nan("");
  struct Case {
    const char* name;
    EstimatorInput in;
    EstimatorStatus expected;
  };
  std::vector<Case> cases;
  const EstimatorInput next = samples[1].sensors.input(0.001, {false, true});
  auto add = [&](const char* name, EstimatorStatus s, auto change) {
    EstimatorInput in = next;
    change(in);
    cases.push_back({name, in, s});
  };
  add("short joints", EstimatorStatus::wrong_input_size, [&](EstimatorInput& in) { in.joint_position_rad = short_q; });
  add("nan joint", EstimatorStatus::invalid_input, [&](EstimatorInput& in) { in.joint_position_rad = nan_q; });
  add("zero dt", EstimatorStatus::invalid_input, [](EstimatorInput& in) { in.dt_s = 0.0; });
  add("nan dt", EstimatorStatus::invalid_input, [](EstimatorInput& in) { in.dt_s = std::nan(""); });
  add("zero quaternion", EstimatorStatus::invalid_input,
      [](EstimatorInput& in) { in.imu_orientation.coeffs().setZero(); });
  add("long quaternion", EstimatorStatus::invalid_input,
      [](EstimatorInput& in) { in.imu_orientation.coeffs() *= 1.5; });
  add("nan gyro", EstimatorStatus::invalid_input,
      [](EstimatorInput& in) { in.imu_angular_velocity_rad_s.x() = std::nan(""); });
  add("inf accel", EstimatorStatus::invalid_input,
      [](EstimatorInput& in) { in.imu_linear_acceleration_m_s2.z() = INFINITY; });
  add("negative weight", EstimatorStatus::invalid_input, [](EstimatorInput& in) { in.contact_weight[0] = -0.1; });
  for (const Case& c : cases) {
    EXPECT_EQ(est.update(c.in, out), c.expected) << c.name;
    EXPECT_EQ(out.q, before.q) << c.name;  // output untouched
  }
  EstimatorOutput wrong(rb.model);
  wrong.q.resize(5);
  EXPECT_EQ(est.update(next, wrong), EstimatorStatus::wrong_output_size);
  EXPECT_EQ(est.rejected_samples(), cases.size() + 2);  // + not_reset + wrong output
  // The state is as if the bad samples never came.
  ASSERT_EQ(est.update(next, out), EstimatorStatus::ok);
  ASSERT_EQ(reference.update(next, ref_out), EstimatorStatus::ok);
  EXPECT_EQ(out.q, ref_out.q);
  EXPECT_EQ(out.v, ref_out.v);
  // No contact: still an output (dead-reckoned), flagged unhealthy.
  EXPECT_EQ(est.update(samples[2].sensors.input(0.001, {false, false}), out), EstimatorStatus::no_contact);
  EXPECT_FALSE(out.healthy);
  EXPECT_EQ(est.no_contact_samples(), 1U);
  EXPECT_STREQ(to_string(EstimatorStatus::invalid_input), "invalid_input");
}

}  // namespace
}  // namespace comand::control

namespace comand::control {
namespace {

// Joint-position complementary filter: lag-free on consistent encoder/rate data (the smooth first
// stance of the trajectory), and it cuts white encoder noise.
TEST(Estimator, JointPositionFilterIsExactOnConsistentDataAndCutsEncoderNoise) {
  const Robot& rb = robot();
  const std::vector<Sample>& samples = trajectory_samples();
  const Trajectory traj;
  const int n = rb.model.num_joints();
  EstimatorParams p{.use_kalman = false};
  p.joint_position_time_constant_s = 0.02;
  const Eigen::VectorXd guess = place_frame(rb.indices.nominal_q, Trajectory::sole(kRight), traj.right_anchor);
  {
    StateEstimator est(rb.model, rb.indices, p);
    ASSERT_EQ(est.reset(guess, {false, true}), EstimatorStatus::ok);
    EstimatorOutput out(rb.model);
    double worst = 0.0;
    for (std::size_t k = 0; 0.001 * static_cast<double>(k) < traj.t_right_end; ++k) {
      const Sample& s = samples[k];
      ASSERT_EQ(est.update(s.sensors.input(0.001, s.contact), out), EstimatorStatus::ok);
      worst = std::max(worst, (out.q.tail(n) - s.q.tail(n)).cwiseAbs().maxCoeff());
    }
    std::printf("joint position filter, exact data: worst joint error %.2e rad\n", worst);
    EXPECT_LT(worst, 1e-6);  // trapezoidal integration of smooth rates: O(dt²) per step, pulled back
  }
  // 1° white encoder noise: the filtered joints are several times closer to the truth.
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 0.01745);
  double raw_sq = 0.0, filtered_sq = 0.0;
  int count = 0;
  StateEstimator est(rb.model, rb.indices, p);
  ASSERT_EQ(est.reset(guess, {false, true}), EstimatorStatus::ok);
  EstimatorOutput out(rb.model);
  for (std::size_t k = 0; 0.001 * static_cast<double>(k) < traj.t_right_end; ++k) {
    const Sample& s = samples[k];
    Sensors noisy = s.sensors;
    for (double& q : noisy.qj) q += noise(rng);
    ASSERT_EQ(est.update(noisy.input(0.001, s.contact), out), EstimatorStatus::ok);
    if (k < 200) continue;  // let the filter settle
    for (int j = 0; j < n; ++j) {
      raw_sq += std::pow(noisy.qj[static_cast<std::size_t>(j)] - s.q(7 + j), 2);
      filtered_sq += std::pow(out.q(7 + j) - s.q(7 + j), 2);
      ++count;
    }
  }
  const double raw = std::sqrt(raw_sq / count), filtered = std::sqrt(filtered_sq / count);
  std::printf("joint position filter, 1 deg noise: RMS %.4f rad raw, %.4f rad filtered\n", raw, filtered);
  EXPECT_NEAR(raw, 0.01745, 0.001);
  EXPECT_LT(filtered, raw / 4.0);  // white noise through a first-order filter: sqrt(α / (2 − α)) ≈ 0.16
}

}  // namespace
}  // namespace comand::control

namespace comand::control {
namespace {

// Issue 12: a stance foot that rocks on its toe edge. The whole robot turns rigidly about the toe
// edge of the left sole (joints fixed): with the contact point at the toe the odometry is exact;
// with the sole origin (the former assumption) it is off by ω × (origin − toe).
TEST(Estimator, OdometryAnchoredAtTheContactPointFollowsAFootRockingOnItsEdge) {
  const Robot& rb = robot();
  const int sole = rb.indices.sole_frames[0];
  const double x_toe = rb.description.sole.x_max_m;
  const Eigen::VectorXd q0 = rb.indices.nominal_q;
  Data data(rb.model);
  ASSERT_EQ(forward_kinematics(rb.model, data, q0), DynamicsStatus::ok);
  const Se3 sole0 = data.frame_placement(sole);
  const Vector3 toe = sole0.translation + sole0.rotation * Vector3(x_toe, 0.0, 0.0);
  const Vector3 axis = sole0.rotation * Vector3::UnitY();  // the toe edge
  const double rate = 1.0;                                 // rad/s, toe-down roll
  const double dt = 0.001;
  const auto state = [&](double t, Eigen::VectorXd& q, Eigen::VectorXd& v) {
    const Eigen::AngleAxisd turn(rate * t, axis);
    const Eigen::Quaterniond base0(q0(6), q0(3), q0(4), q0(5));
    const Eigen::Quaterniond base = Eigen::Quaterniond(turn) * base0;
    q = q0;
    q.head<3>() = toe + turn * (Vector3(q0.head<3>()) - toe);
    q.segment<4>(3) << base.x(), base.y(), base.z(), base.w();
    v = Eigen::VectorXd::Zero(rb.model.nv());
    const Vector3 w = rate * axis;
    const Matrix3 R = base.toRotationMatrix();
    v.head<3>() = R.transpose() * w.cross(Vector3(q.head<3>()) - toe);
    v.segment<3>(3) = R.transpose() * w;
  };
  for (const bool at_toe : {true, false}) {
    EstimatorParams p;
    p.use_kalman = false;
    StateEstimator est(rb.model, rb.indices, p);
    EstimatorOutput out(rb.model);
    Eigen::VectorXd q, v;
    state(0.0, q, v);
    ASSERT_EQ(est.reset(q, {true, false}), EstimatorStatus::ok);
    double max_velocity_error = 0.0;
    double position_error = 0.0;
    for (int k = 0; k <= 200; ++k) {
      state(k * dt, q, v);
      const Sensors s = sense(q, v, Vector3::Zero());
      EstimatorInput in = s.input(dt, {true, false}, {1.0, 0.0});
      if (at_toe) in.contact_point[0] = Eigen::Vector2d(x_toe, 0.0);
      ASSERT_EQ(est.update(in, out), EstimatorStatus::ok);
      const Eigen::Quaterniond base(q(6), q(3), q(4), q(5));
      const Vector3 v_true = base.toRotationMatrix() * Vector3(v.head<3>());
      if (k > 0) max_velocity_error = std::max(max_velocity_error, (out.base_velocity_world - v_true).norm());
      position_error = (out.q.head<3>() - q.head<3>()).norm();
    }
    const double lever = rate * std::abs(x_toe);  // |ω × (origin − toe)|
    if (at_toe) {
      EXPECT_LT(max_velocity_error, 1e-6);
      EXPECT_LT(position_error, 1e-6);
    } else {
      EXPECT_GT(max_velocity_error, 0.5 * lever);
      EXPECT_GT(position_error, 0.5 * lever * 0.2);
    }
  }
}

}  // namespace
}  // namespace comand::control
