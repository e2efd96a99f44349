// The simulated world: passive drop, standing contact forces, pushes, friction, torque limits,
// model errors, determinism and the allocation-free step.

#include <gtest/gtest.h>

#include <numbers>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

#include "sim/world.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace {

using namespace comand::sim;

std::filesystem::path robot_yaml() { return comand::test::source_dir() / "config/robots/coman/robot.yaml"; }

const RobotDescription& coman() {
  static const RobotDescription d = load_robot_description(robot_yaml());
  return d;
}

Scenario base_scenario() {
  Scenario s;
  s.robot_yaml = robot_yaml();
  return s;
}

// v rotated by the unit quaternion q (x y z w).
Vec3 rotate(const Quat& q, const Vec3& v) {
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  const Vec3 t{2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])};
  return {v[0] + w * t[0] + (y * t[2] - z * t[1]), v[1] + w * t[1] + (z * t[0] - x * t[2]),
          v[2] + w * t[2] + (x * t[1] - y * t[0])};
}

double norm(const Vec3& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

// Joint-space PD about the nominal posture from ground truth (a stand-in for a controller).
void pd_torques(const World& w, const GroundTruth& g, std::vector<double>& tau, double kp = 300.0, double kd = 5.0) {
  const auto& q0 = w.robot().nominal_posture_rad;
  for (std::size_t j = 0; j < tau.size(); ++j)
    tau[j] = kp * (q0[j] - g.joint_position_rad[j]) - kd * g.joint_velocity_rad_s[j];
}

TEST(World, JointOrderIsTheUrdfDocumentOrderWithNameLookup) {
  World w(base_scenario(), coman());
  ASSERT_EQ(w.joint_count(), 23U);
  EXPECT_EQ(w.joint_names(), urdf_movable_joint_order(coman().urdf_path));
  for (std::size_t j = 0; j < w.joint_count(); ++j) EXPECT_EQ(w.joint_index(w.joint_names()[j]), static_cast<int>(j));
  EXPECT_EQ(w.joint_index("NoSuchJoint"), -1);
  EXPECT_EQ(w.joint_names().front(), "WaistLat");
  EXPECT_EQ(w.joint_names().back(), "LAnkSag");
}

TEST(World, InitialPlacementPutsTheSolesOnTheGround) {
  World w(base_scenario(), coman());
  GroundTruth g;
  w.ground_truth(g);
  EXPECT_NEAR(g.left_sole.translation[2], 0.0, 1e-9);
  EXPECT_NEAR(g.right_sole.translation[2], 0.0, 1e-9);
  EXPECT_NEAR(g.mass_kg, coman().total_mass_kg(), 1e-9);
  for (std::size_t j = 0; j < w.joint_count(); ++j)
    EXPECT_NEAR(g.joint_position_rad[j], coman().nominal_posture_rad[j], 1e-12) << w.joint_names()[j];
}

TEST(World, PassiveDropComesToRestWithoutExplosionOrDeepPenetration) {
  Scenario s = base_scenario();
  s.initial.drop_height_m = 0.05;
  World w(s, coman());
  GroundTruth g;
  const std::vector<double> zero(w.joint_count(), 0.0);
  double max_pen = 0.0, max_speed = 0.0;
  const int steps = 4000;  // 4 s
  for (int k = 0; k < steps; ++k) {
    ASSERT_EQ(w.set_joint_torques(zero), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok) << "step " << k;
    w.ground_truth(g);
    max_pen = std::max(max_pen, g.max_penetration_m);
    max_speed = std::max(max_speed, norm(g.com_velocity_m_s));
  }
  RecordProperty("max_penetration_m", std::to_string(max_pen));
  RecordProperty("max_com_speed_m_s", std::to_string(max_speed));
  RecordProperty("rest_com_height_m", std::to_string(g.com_m[2]));
  // Bound stated in docs/simulator.md: penetration below 5 mm during a collapse from 5 cm.
  EXPECT_LT(max_pen, 0.005);
  // Free fall of the CoM from ~0.35 m gives ~2.6 m/s; anything far above is an explosion.
  EXPECT_LT(max_speed, 4.0);
  // At rest: lying on the ground, CoM above the ground, nothing moving.
  EXPECT_LT(norm(g.com_velocity_m_s), 0.01);
  EXPECT_LT(norm(g.base_angular_velocity_rad_s), 0.05);
  EXPECT_GT(g.com_m[2], 0.02);
  EXPECT_LT(g.com_m[2], 0.25);  // it collapsed (no hidden motors hold it up)
  for (std::size_t j = 0; j < w.joint_count(); ++j) EXPECT_LT(std::abs(g.joint_velocity_rad_s[j]), 0.05);
  EXPECT_GT(g.other_contact_points, 0U);  // non-foot links touch the ground
}

TEST(World, StandingContactForcesCarryTheWeightInsideTheSoles) {
  World w(base_scenario(), coman());
  GroundTruth g;
  std::vector<double> tau(w.joint_count(), 0.0);
  Vec3 f_sum{0, 0, 0};
  int n = 0;
  for (int k = 0; k < 4500; ++k) {
    w.ground_truth(g);
    pd_torques(w, g, tau);  // rocks gently on its compliant ankles (a slowly decaying ~1 Hz mode)
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    if (k >= 1500) {  // 3 s: several periods of the rocking mode
      w.ground_truth(g);
      for (int i = 0; i < 3; ++i) f_sum[static_cast<std::size_t>(i)] += g.left_foot.force_n[static_cast<std::size_t>(i)] + g.right_foot.force_n[static_cast<std::size_t>(i)];
      ++n;
      EXPECT_GE(g.left_foot.point_count, 3U);
      EXPECT_GE(g.right_foot.point_count, 3U);
      EXPECT_EQ(g.other_contact_points, 0U);
    }
  }
  const double weight = g.mass_kg * 9.81;
  RecordProperty("mean_vertical_force_n", std::to_string(f_sum[2] / n));
  RecordProperty("weight_n", std::to_string(weight));
  EXPECT_NEAR(f_sum[2] / n, weight, 0.005 * weight);
  EXPECT_NEAR(f_sum[0] / n, 0.0, 0.005 * weight);
  EXPECT_NEAR(f_sum[1] / n, 0.0, 0.005 * weight);
  EXPECT_LT(g.max_penetration_m, 0.001);
  // CoP of each foot inside its sole rectangle (sole frame).
  for (const auto* fc : {&g.left_foot, &g.right_foot}) {
    const Pose& sole = fc == &g.left_foot ? g.left_sole : g.right_sole;
    const double dx = fc->cop_m[0] - sole.translation[0];
    const double dy = fc->cop_m[1] - sole.translation[1];
    EXPECT_GE(dx, coman().soles[0].x_min_m - 1e-3);
    EXPECT_LE(dx, coman().soles[0].x_max_m + 1e-3);
    EXPECT_GE(dy, coman().soles[0].y_min_m - 1e-3);
    EXPECT_LE(dy, coman().soles[0].y_max_m + 1e-3);
  }
  // Standing (slow rocking only): the IMU reads about g of specific force, upwards in the world,
  // and its gyro is the pelvis angular velocity in IMU axes.
  SensorFrame f;
  w.read_sensors(f);
  w.ground_truth(g);
  EXPECT_NEAR(norm(f.imu_linear_acceleration_m_s2), 9.81, 0.05);
  const Vec3 up = rotate(f.imu_orientation, f.imu_linear_acceleration_m_s2);
  EXPECT_NEAR(up[2], 9.81, 0.05);
  const Quat& qi = f.imu_orientation;
  const Vec3 w_imu = rotate({-qi[0], -qi[1], -qi[2], qi[3]}, g.base_angular_velocity_rad_s);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(f.imu_angular_velocity_rad_s[i], w_imu[i], 1e-12);
}

// Momentum change after a push of F for T on a floating robot in zero gravity, minus F T.
Vec3 push_momentum_error(const char* link, int substeps, const Vec3& direction, double force_n, double duration_s) {
  Scenario s = base_scenario();
  s.physics.gravity_m_s2 = {0.0, 0.0, 0.0};
  s.physics.substeps = substeps;
  s.initial.drop_height_m = 1.0;  // far from the ground
  Push p;
  p.start_s = 0.1;
  p.duration_s = duration_s;
  p.link = link;
  p.force_n = force_n;
  p.direction = direction;
  p.offset_m = {0.05, 0.02, 0.1};  // off the CoM: the robot also spins and its joints swing
  s.pushes.push_back(p);
  World w(s, coman());
  GroundTruth g0, g1;
  w.ground_truth(g0);
  const std::vector<double> zero(w.joint_count(), 0.0);
  for (int k = 0; k < 600; ++k) {
    EXPECT_EQ(w.set_joint_torques(zero), SimStatus::ok);
    EXPECT_EQ(w.step(), SimStatus::ok);
  }
  w.ground_truth(g1);
  EXPECT_EQ(g1.other_contact_points + g1.left_foot.point_count + g1.right_foot.point_count, 0U);
  EXPECT_GT(norm(g1.base_angular_velocity_rad_s), 1e-3) << link;
  Vec3 e{};
  for (std::size_t i = 0; i < 3; ++i)
    e[i] = g1.linear_momentum_kg_m_s[i] - g0.linear_momentum_kg_m_s[i] - force_n * duration_s * direction[i];
  return e;
}

TEST(World, PushOnAFreeBodyInZeroGravityChangesMomentumByForceTimesDuration) {
  // Semi-implicit Euler in joint coordinates conserves momentum only to O(h) while the joints
  // move, so the check is: small at h = 1 ms, ten times smaller at h = 0.1 ms.
  const Vec3 dir{0.6, -0.8, 0.0};
  const double impulse = 10.0 * 0.3;  // 3 N s
  for (const char* link : {"DWYTorso", "Waist", "RLowLeg"}) {
    const double e1 = norm(push_momentum_error(link, 1, dir, 10.0, 0.3));
    const double e10 = norm(push_momentum_error(link, 10, dir, 10.0, 0.3));
    RecordProperty(std::string("rel_error_h1ms_") + link, std::to_string(e1 / impulse));
    RecordProperty(std::string("rel_error_h0.1ms_") + link, std::to_string(e10 / impulse));
    EXPECT_LT(e1, 0.01 * impulse) << link;
    EXPECT_LT(e10, 0.002 * impulse) << link;
    EXPECT_LT(e10, 0.2 * e1) << link;  // first-order convergence to F T
  }
}

TEST(World, FrictionCoefficientSetsTheSlidingDecelerationAndCanChange) {
  // The robot held rigid by PD slides on flat ground: deceleration = μ g while sliding.
  auto slide = [](double mu, std::vector<FrictionChange> changes, double t_measure_from, double t_measure_to) {
    Scenario s = base_scenario();
    s.terrain.friction = mu;
    s.friction_changes = std::move(changes);
    World w(s, coman());
    GroundTruth g;
    w.ground_truth(g);
    std::vector<double> q(g.joint_position_rad.begin(), g.joint_position_rad.begin() + 23);
    std::vector<double> qd(23, 0.0);
    w.set_state(g.base, q, qd, {0.6, 0.0, 0.0});
    std::vector<double> tau(w.joint_count(), 0.0);
    double v_from = 0.0, v_to = 0.0;
    for (int k = 0; k < static_cast<int>(t_measure_to * 1000.0); ++k) {
      w.ground_truth(g);
      if (k == static_cast<int>(t_measure_from * 1000.0)) v_from = g.com_velocity_m_s[0];
      pd_torques(w, g, tau, 600.0, 10.0);
      EXPECT_EQ(w.set_joint_torques(tau), SimStatus::ok);
      EXPECT_EQ(w.step(), SimStatus::ok);
    }
    w.ground_truth(g);
    v_to = g.com_velocity_m_s[0];
    return (v_from - v_to) / (t_measure_to - t_measure_from);
  };
  const double g = 9.81;
  const double decel_low = slide(0.1, {}, 0.05, 0.25);
  RecordProperty("deceleration_mu0.1_m_s2", std::to_string(decel_low));
  EXPECT_NEAR(decel_low, 0.1 * g, 0.1 * 0.1 * g);
  // (Later, with μ = 0.2, the rigid-PD robot pitches onto its toes; measure before that.)
  const double decel_changed = slide(0.1, {{0.05, 0.2}}, 0.06, 0.11);
  RecordProperty("deceleration_after_change_to_0.2_m_s2", std::to_string(decel_changed));
  EXPECT_NEAR(decel_changed, 0.2 * g, 0.1 * 0.2 * g);
}

TEST(World, TorquesAreClippedToTheUrdfLimitAndBadInputIsRejected) {
  Scenario s = base_scenario();
  s.physics.fixed_base = true;
  World w(s, coman());
  std::vector<double> tau(w.joint_count(), 0.0);
  const int knee = w.joint_index("LKneeSag");
  ASSERT_GE(knee, 0);
  tau[static_cast<std::size_t>(knee)] = 1000.0;
  ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
  GroundTruth g;
  w.ground_truth(g);
  const double limit = coman().links[static_cast<std::size_t>(coman().joint_link[static_cast<std::size_t>(knee)])].effort_nm;
  EXPECT_DOUBLE_EQ(g.joint_torque_nm[static_cast<std::size_t>(knee)], limit);
  EXPECT_EQ(g.torque_saturations, 1U);
  std::vector<double> short_tau(3, 0.0);
  EXPECT_EQ(w.set_joint_torques(short_tau), SimStatus::bad_input);
  tau[0] = std::nan("");
  EXPECT_EQ(w.set_joint_torques(tau), SimStatus::bad_input);
  w.ground_truth(g);
  EXPECT_DOUBLE_EQ(g.joint_torque_nm[static_cast<std::size_t>(knee)], limit);  // previous torques kept
}

TEST(World, TorqueDelayAppliesEachCommandWholePeriodsLater) {
  Scenario s = base_scenario();
  s.physics.fixed_base = true;
  s.physics.gravity_m_s2 = {0.0, 0.0, 0.0};
  s.actuators.torque_delay_periods = 5;
  World w(s, coman());
  const auto j = static_cast<std::size_t>(w.joint_index("LKneeSag"));
  std::vector<double> tau(w.joint_count(), 0.0);
  GroundTruth g;
  for (int k = 0; k < 30; ++k) {
    tau[j] = k >= 10 ? 2.0 + 0.1 * k : 0.0;  // a new command every period from period 10 on
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    w.ground_truth(g);
    const double expect = k >= 15 ? 2.0 + 0.1 * (k - 5) : 0.0;
    EXPECT_DOUBLE_EQ(g.joint_torque_nm[j], expect) << "period " << k;
    if (k < 15) {
      EXPECT_EQ(g.joint_velocity_rad_s[j], 0.0) << "period " << k;
    }
  }
  EXPECT_GT(g.joint_velocity_rad_s[j], 0.0);
}

TEST(World, JointLimitsStopAJointDrivenPastIt) {
  Scenario s = base_scenario();
  s.physics.fixed_base = true;
  s.physics.gravity_m_s2 = {0.0, 0.0, 0.0};
  World w(s, coman());
  const int knee = w.joint_index("RKneeSag");
  std::vector<double> tau(w.joint_count(), 0.0);
  tau[static_cast<std::size_t>(knee)] = 5.0;  // towards the upper limit (reaches ~5 rad/s)
  GroundTruth g;
  double q_max = -1e9, qd_max = 0.0;
  for (int k = 0; k < 1500; ++k) {
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    w.ground_truth(g);
    q_max = std::max(q_max, g.joint_position_rad[static_cast<std::size_t>(knee)]);
    qd_max = std::max(qd_max, std::abs(g.joint_velocity_rad_s[static_cast<std::size_t>(knee)]));
  }
  RecordProperty("knee_peak_speed_rad_s", std::to_string(qd_max));
  const double upper = coman().links[static_cast<std::size_t>(coman().joint_link[static_cast<std::size_t>(knee)])].upper_rad;
  RecordProperty("knee_overshoot_rad", std::to_string(q_max - upper));
  EXPECT_LT(q_max, upper + 0.01);
  EXPECT_NEAR(g.joint_position_rad[static_cast<std::size_t>(knee)], upper, 0.01);
  EXPECT_LT(std::abs(g.joint_velocity_rad_s[static_cast<std::size_t>(knee)]), 0.05);
}

TEST(World, EveryJointStopsAtBothLimits) {
  // Each joint in turn driven into each limit at 3 rad/s (half the URDF velocity limit) by a
  // velocity servo; links without collision geometry included (Bullet only solves a limit in its
  // link collider's island, so every body gets a collider). Bullet's limit is not fully
  // speculative: the overshoot grows with the impact speed (~0.4 v h; 24 mrad at ~50 rad/s).
  Scenario s = base_scenario();
  s.physics.fixed_base = true;
  s.physics.gravity_m_s2 = {0.0, 0.0, 0.0};
  double worst_all = 0.0;
  for (std::size_t j = 0; j < coman().joint_names.size(); ++j) {
    const auto& l = coman().links[static_cast<std::size_t>(coman().joint_link[j])];
    for (const double sign : {1.0, -1.0}) {
      World w(s, coman());
      std::vector<double> tau(w.joint_count(), 0.0);
      GroundTruth g;
      w.ground_truth(g);
      double worst = 0.0;
      for (int k = 0; k < 1500; ++k) {
        tau[j] = std::clamp(2.0 * (3.0 * sign - g.joint_velocity_rad_s[j]), -5.0, 5.0);
        ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
        ASSERT_EQ(w.step(), SimStatus::ok);
        w.ground_truth(g);
        worst = std::max({worst, g.joint_position_rad[j] - l.upper_rad, l.lower_rad - g.joint_position_rad[j]});
      }
      worst_all = std::max(worst_all, worst);
      EXPECT_LT(worst, 0.01) << w.joint_names()[j] << " passed its limit by " << worst << " rad";
      EXPECT_NEAR(g.joint_position_rad[j], sign > 0 ? l.upper_rad : l.lower_rad, 0.01) << w.joint_names()[j];
    }
  }
  RecordProperty("worst_limit_violation_rad", std::to_string(worst_all));
}

TEST(World, ExtraMassAddsMassAtTheGivenOffset) {
  Scenario s = base_scenario();
  s.physics.fixed_base = true;
  World plain(s, coman());
  s.extra_masses.push_back({"DWYTorso", 1.0, {-0.01, 0.0, 0.1}});
  World heavy(s, coman());
  GroundTruth a, b;
  plain.ground_truth(a);
  heavy.ground_truth(b);
  EXPECT_NEAR(b.mass_kg - a.mass_kg, 1.0, 1e-12);
  // The added point sits at DWYTorso's frame + offset; with the WaistLat/Sag/Yaw at their posture
  // that point is p = CoM shift * (m + 1) solved back: check it lies at the stated offset.
  Vec3 p{};
  for (std::size_t i = 0; i < 3; ++i) p[i] = (b.com_m[i] * b.mass_kg - a.com_m[i] * a.mass_kg) / 1.0;
  // Expected: DWYTorso origin in the world + offset (upper body joints are 0 in the nominal posture).
  const auto& L = coman().links;
  const int torso = coman().link_index("DWYTorso");
  Vec3 o = b.base.translation;  // base has identity orientation here (fixed base, yaw 0)
  for (int k = torso; k > 0; k = L[static_cast<std::size_t>(k)].parent)
    for (std::size_t i = 0; i < 3; ++i) o[i] += L[static_cast<std::size_t>(k)].joint_origin.translation[i];
  EXPECT_NEAR(p[0], o[0] - 0.01, 1e-9);
  EXPECT_NEAR(p[1], o[1], 1e-9);
  EXPECT_NEAR(p[2], o[2] + 0.1, 1e-9);
}

TEST(World, SelfCollisionOptionKeepsTheStandingRobotStable) {
  // The primitives do not overlap in the nominal posture: with self-collision on there is no
  // robot-robot contact while standing and the motion is the same up to solver ordering (robot
  // pairs enter the broadphase; measured difference 4e-7 m).
  Scenario s = base_scenario();
  s.physics.self_collision = true;
  World a(s, coman());
  s.physics.self_collision = false;
  World b(s, coman());
  GroundTruth ga, gb;
  std::vector<double> ta(a.joint_count(), 0.0), tb(b.joint_count(), 0.0);
  for (int k = 0; k < 500; ++k) {
    a.ground_truth(ga);
    b.ground_truth(gb);
    pd_torques(a, ga, ta);
    pd_torques(b, gb, tb);
    ASSERT_EQ(a.set_joint_torques(ta), SimStatus::ok);
    ASSERT_EQ(b.set_joint_torques(tb), SimStatus::ok);
    ASSERT_EQ(a.step(), SimStatus::ok);
    ASSERT_EQ(b.step(), SimStatus::ok);
    a.ground_truth(ga);
    ASSERT_EQ(ga.self_contact_points, 0U) << "step " << k;
  }
  a.ground_truth(ga);
  b.ground_truth(gb);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(ga.com_m[i], gb.com_m[i], 1e-5);
}

TEST(World, SelfCollisionStopsTheFeetPassingThroughEachOther) {
  auto run = [](bool self) {
    Scenario s = base_scenario();
    s.physics.fixed_base = true;
    s.physics.gravity_m_s2 = {0.0, 0.0, 0.0};
    s.physics.self_collision = self;
    World w(s, coman());
    std::vector<double> tau(w.joint_count(), 0.0);
    tau[static_cast<std::size_t>(w.joint_index("LHipLat"))] = -5.0;  // swing both legs inwards
    tau[static_cast<std::size_t>(w.joint_index("RHipLat"))] = 5.0;
    GroundTruth g;
    std::size_t self_points = 0;
    for (int k = 0; k < 1000; ++k) {
      EXPECT_EQ(w.set_joint_torques(tau), SimStatus::ok);
      EXPECT_EQ(w.step(), SimStatus::ok);
      w.ground_truth(g);
      self_points = std::max(self_points, g.self_contact_points);
    }
    return std::pair{g.left_sole.translation[1] - g.right_sole.translation[1], self_points};
  };
  const auto [gap_on, points_on] = run(true);
  const auto [gap_off, points_off] = run(false);
  EXPECT_GT(points_on, 0U);
  EXPECT_EQ(points_off, 0U);
  EXPECT_GT(gap_on, 0.09);   // soles 0.1 m wide: the feet touch side by side
  EXPECT_LT(gap_off, 0.0);   // without self-collision the legs cross
}

Scenario noisy_rough_scenario(std::uint64_t seed) {
  Scenario s = base_scenario();
  s.seed = seed;
  s.terrain.kind = TerrainSettings::Kind::rough;
  s.terrain.rough_amplitude_m = 0.01;
  s.terrain.rough_size_m = 3.0;
  s.terrain.rough_flat_radius_m = 0.3;
  s.sensors.encoder_noise_std_rad = 0.002;
  s.sensors.imu_orientation_noise_std_rad = 0.01;
  s.sensors.imu_gyro_noise_std_rad_s = 0.01;
  s.sensors.encoder_delay_periods = 2;
  Push p;
  p.start_s = 0.2;
  p.duration_s = 0.1;
  p.link = "DWYTorso";
  p.force_n = 30.0;
  p.direction = {1.0, 0.5, 0.0};
  s.pushes.push_back(p);
  return s;
}

std::vector<double> run_closed_loop(const Scenario& s, int steps) {
  World w(s, coman());
  SensorFrame f;
  std::vector<double> tau(w.joint_count(), 0.0);
  for (int k = 0; k < steps; ++k) {
    w.read_sensors(f);
    for (std::size_t j = 0; j < tau.size(); ++j)
      tau[j] = 300.0 * (w.robot().nominal_posture_rad[j] - f.joint_position_rad[j]) - 5.0 * f.joint_velocity_rad_s[j];
    EXPECT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    EXPECT_EQ(w.step(), SimStatus::ok);
  }
  return w.state_vector();
}

TEST(World, SameScenarioAndInputsGiveBitIdenticalStates) {
  const auto a = run_closed_loop(noisy_rough_scenario(7), 600);
  const auto b = run_closed_loop(noisy_rough_scenario(7), 600);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i], b[i]) << "element " << i;  // exact
  const auto c = run_closed_loop(noisy_rough_scenario(8), 600);
  EXPECT_NE(a, c);  // another seed: other noise and terrain
}

// Foot contacts on a heightfield carry the normal of the triangle under the contact (Terrain::
// surface_normal), not Bullet's sphere-triangle edge normals (up to 45 degrees off, which caught
// a lifting toe like a ramp and pushed standing feet sideways).
TEST(World, FootContactsOnAHeightfieldHaveTheTerrainNormal) {
  Scenario s = noisy_rough_scenario(7);
  s.terrain.rough_flat_radius_m = 0.0;  // bumps under the feet from the start
  World w(s, coman());
  GroundTruth g = w.make_ground_truth();
  SensorFrame f;
  std::vector<double> tau(w.joint_count(), 0.0);
  std::size_t checked = 0;
  double worst_deg = 0.0;
  for (int k = 0; k < 800; ++k) {
    w.read_sensors(f);
    for (std::size_t j = 0; j < tau.size(); ++j)
      tau[j] = 300.0 * (w.robot().nominal_posture_rad[j] - f.joint_position_rad[j]) - 5.0 * f.joint_velocity_rad_s[j];
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    w.ground_truth(g);
    for (const FootContact* fc : {&g.left_foot, &g.right_foot}) {
      for (std::size_t p = 0; p < fc->point_count; ++p) {
        const ContactPoint& cp = fc->points[p];
        const auto n = w.terrain().surface_normal(cp.position_m[0], cp.position_m[1]);
        const double dot = cp.normal[0] * n[0] + cp.normal[1] * n[1] + cp.normal[2] * n[2];
        worst_deg = std::max(worst_deg, std::acos(std::clamp(dot, -1.0, 1.0)) * 180.0 / std::numbers::pi);
        // The contact lies on the surface height_m() describes.
        EXPECT_NEAR(cp.position_m[2], w.terrain().height_m(cp.position_m[0], cp.position_m[1]), 1e-4);
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 1000U);
  EXPECT_LT(worst_deg, 3.0);  // the triangle under the sphere centre vs under the contact point
}

TEST(World, SteadyStepDoesNotAllocate) {
  World w(base_scenario(), coman());
  GroundTruth g = w.make_ground_truth();
  SensorFrame f = w.make_sensor_frame();
  std::vector<double> tau(w.joint_count(), 0.0);
  for (int k = 0; k < 300; ++k) {  // warm up: contacts established, solver arrays sized
    w.ground_truth(g);
    pd_torques(w, g, tau);
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
  }
  comand::test::AllocationCounter counter;
  for (int k = 0; k < 200; ++k) {
    w.ground_truth(g);
    pd_torques(w, g, tau);
    (void)w.set_joint_torques(tau);
    (void)w.step();
    w.read_sensors(f);
  }
  EXPECT_EQ(counter.count(), 0U);
}

}  // namespace
