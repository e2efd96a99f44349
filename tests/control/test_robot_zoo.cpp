// The model and robot.yaml on robots unlike the project's COMAN (tests/data/robots/,
// docs/new-robot.md): 5-joint legs in another joint order, a backward pelvis frame on a base link
// fixed to the URDF root, sole frames as offsets from the feet, one rectangle per foot, zero
// inertias, URDF joint damping, mimic joints (strider's linkage elbows and mirrored gripper).

#include <gtest/gtest.h>

#include <algorithm>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <string>

#include "control/controller.hpp"
#include "control/dynamics.hpp"
#include "control/params.hpp"
#include "control/robot_description.hpp"
#include "control/wbc.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace {

using namespace comand::control;
namespace fs = std::filesystem;

fs::path robots() { return comand::test::source_dir() / "tests/data/robots"; }

// The whole text of a fixture file (a URDF or robot.yaml the test then edits).
std::string read_text(const fs::path& file) {
  std::ifstream in(file);
  EXPECT_TRUE(in.good()) << file;
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

const Robot& zoo() {
  static const Robot r = load_robot(robots() / "coman_zoo/robot.yaml");
  return r;
}
const Robot& coman() {
  static const Robot r = load_robot(comand::test::source_dir() / "config/robots/coman/robot.yaml");
  return r;
}
const Robot& strider() {
  static const Robot r = load_robot(robots() / "strider/robot.yaml");
  return r;
}

// CoM and sole placements at the nominal configuration.
struct Nominal {
  Vector3 com;
  Se3 sole[2];
  Se3 base;
};
Nominal nominal(const Robot& r) {
  Data d(r.model);
  EXPECT_EQ(forward_kinematics(r.model, d, r.indices.nominal_q), DynamicsStatus::ok);
  EXPECT_EQ(center_of_mass(r.model, d), DynamicsStatus::ok);
  return {d.com(), {d.frame_placement(r.indices.sole_frames[0]), d.frame_placement(r.indices.sole_frames[1])},
          d.body_placement(0)};
}

TEST(RobotZoo, FiveJointLegsAreIdentifiedByTheirChain) {
  const Robot& r = strider();
  for (int s = 0; s < 2; ++s) {
    ASSERT_EQ(r.indices.leg_joints[static_cast<std::size_t>(s)].size(), 5U);
    // chain order: each joint's parent body is the previous joint's body
    int parent = 0;
    for (int j : r.indices.leg_joints[static_cast<std::size_t>(s)]) {
      EXPECT_EQ(r.model.parent(j + 1), parent);
      parent = j + 1;
    }
  }
  EXPECT_EQ(r.model.joint(r.indices.leg_joints[kLeft][0]).name, "l_hip_roll");
  EXPECT_EQ(r.model.joint(r.indices.leg_joints[kRight][4]).name, "r_ankle_roll");
  EXPECT_NEAR(r.model.total_mass(), 33.1, 1e-9);  // with its 0.05 kg gripper fingers
}

TEST(RobotZoo, LegsOutOfChainOrderOrOfWrongLengthAreRefused) {
  const std::string text = read_text(robots() / "strider/robot.yaml");
  const fs::path yaml = robots() / "strider/robot.yaml";
  auto swapped = text;
  swapped.replace(swapped.find("l_hip_roll, l_hip_pitch"), 23, "l_hip_pitch, l_hip_roll");
  RobotDescription d = parse_robot_description(swapped, yaml);
  const Model m = Model::from_urdf_file(d.urdf, model_options(d));
  try {
    (void)resolve_robot(d, m);
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("legs.left[0]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("hang from the base link 'pelvis'"), std::string::npos) << msg;
    EXPECT_EQ(msg.find("sagittal"), std::string::npos) << msg;  // no fixed sag/lat/yaw naming
  }
  auto short_leg = text;
  short_leg.replace(short_leg.find("l_hip_roll, "), 12, "");
  try {
    (void)parse_robot_description(short_leg, yaml);
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("5 to 7 joints forming a chain"), std::string::npos) << e.what();
  }
}

TEST(RobotZoo, BackwardPelvisFrameIsTurnedOntoTheSoles) {
  const Robot& z = zoo();
  // Waist's own x axis points backward: the base frame is Waist turned by pi about z.
  const Eigen::AngleAxisd turn(z.indices.base_rotation);
  EXPECT_NEAR(turn.angle(), std::numbers::pi, 1e-6);
  EXPECT_NEAR(std::abs(turn.axis().z()), 1.0, 1e-6);
  EXPECT_EQ(z.model.body_link(0), "Waist");
  const Nominal n = nominal(z);
  for (int s = 0; s < 2; ++s) EXPECT_LT((n.sole[s].rotation - Matrix3::Identity()).norm(), 1e-6) << s;
  EXPECT_LT((n.base.rotation - Matrix3::Identity()).norm(), 1e-12);
  // The Waist frame itself (a named frame) points backward in the world.
  Data d(z.model);
  ASSERT_EQ(forward_kinematics(z.model, d, z.indices.nominal_q), DynamicsStatus::ok);
  EXPECT_NEAR(d.frame_placement(z.model.frame_id("Waist")).rotation(0, 0), -1.0, 1e-6);
  // Same robot as COMAN: CoM and soles agree in the base frame (the zoo's base link is massless).
  const Nominal c = nominal(coman());
  EXPECT_NEAR(z.model.total_mass(), coman().model.total_mass(), 1e-9);
  EXPECT_LT((n.com - c.com).norm(), 1e-6);
  for (int s = 0; s < 2; ++s) EXPECT_LT((n.sole[s].translation - c.sole[s].translation).norm(), 1e-6) << s;
  // The project COMAN needs no turn.
  EXPECT_TRUE(coman().indices.base_rotation.isIdentity(0.0));
}

TEST(RobotZoo, SoleFramesGivenAsOffsetsFromTheFeet) {
  const Robot& z = zoo();
  ASSERT_TRUE(z.description.feet[kLeft].sole_offset);
  const int zf = z.indices.sole_frames[kLeft];
  const int cf = coman().indices.sole_frames[kLeft];
  EXPECT_EQ(z.model.frame(zf).name, "l_sole");
  // Same placement relative to the foot link as COMAN's l_sole link.
  const Se3 zs = z.model.frame(z.indices.foot_frames[kLeft]).placement.inverse() * z.model.frame(zf).placement;
  const Se3 cs = coman().model.frame(coman().indices.foot_frames[kLeft]).placement.inverse() * coman().model.frame(cf).placement;
  EXPECT_LT((zs.translation - cs.translation).norm(), 1e-12);
  EXPECT_LT((zs.rotation - cs.rotation).norm(), 1e-12);
}

TEST(RobotZoo, OneRectanglePerFoot) {
  const std::string yaml = R"(name: x
urdf: ../../../../config/robots/coman/coman.urdf
base_link: Waist
imu: {frame: imu_link}
legs: {left: [LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag], right: [RHipSag, RHipLat, RHipYaw, RKneeSag, RAnkLat, RAnkSag]}
upper_body: [WaistLat, WaistSag, WaistYaw, LShSag, LShLat, LShYaw, LElbj, RShSag, RShLat, RShYaw, RElbj]
feet: {left: {link: LFoot, sole_frame: l_sole}, right: {link: RFoot, sole_frame: r_sole}}
sole:
  left: {x_min: -0.07, x_max: 0.13, y_min: -0.04, y_max: 0.06}
  right: {x_min: -0.06, x_max: 0.13, y_min: -0.06, y_max: 0.04}
nominal_posture: {}
)";
  const RobotDescription d = parse_robot_description(yaml, robots() / "x/robot.yaml");
  EXPECT_DOUBLE_EQ(d.soles[kLeft].y_max_m, 0.06);
  EXPECT_DOUBLE_EQ(d.soles[kRight].y_min_m, -0.06);
  // The controller's shared rectangle is their intersection.
  EXPECT_DOUBLE_EQ(d.sole.x_min_m, -0.06);
  EXPECT_DOUBLE_EQ(d.sole.y_min_m, -0.04);
  EXPECT_DOUBLE_EQ(d.sole.y_max_m, 0.04);
}

// Controller defaults from the robot: the footstep geometry (controller.step_geometry_from_model).
TEST(RobotZoo, StepGeometryIsDerivedFromTheRobot) {
  // The project COMAN: hips 0.0726 m off the centre, soles 0.10 m wide: the 6 cm gap between the
  // soles' inner edges decides, as the former built-in 0.08 m; crossing: sole width + 1 cm.
  const StepGeometry c = step_geometry(coman());
  EXPECT_NEAR(c.half_step_width_m, 0.08, 1e-12);
  EXPECT_NEAR(c.min_step_width_m, 0.11, 1e-12);
  EXPECT_NEAR(c.leg_length_m, 0.1024 + 0.1234 + 0.201 + 0.09, 1e-9);
  EXPECT_NEAR(c.max_step_length_m, 0.22, 0.005);
  EXPECT_NEAR(c.max_step_width_m, 0.27, 0.005);
  // strider: hips 0.085 m off the centre, legs 0.25 + 0.24 + 0.07 m.
  const StepGeometry s = step_geometry(strider());
  EXPECT_NEAR(s.half_step_width_m, 0.085, 1e-9);
  EXPECT_NEAR(s.min_step_width_m, 0.12, 1e-12);
  EXPECT_NEAR(s.leg_length_m, 0.56, 1e-9);
  // The controller uses them unless told not to.
  ControllerConfig cfg;
  EXPECT_NEAR(Controller(strider(), cfg).gait_generator().params().mpc.half_step_width_m, 0.085, 1e-9);
  cfg.step_geometry_from_model = false;
  EXPECT_NEAR(Controller(strider(), cfg).gait_generator().params().mpc.half_step_width_m, cfg.gait.mpc.half_step_width_m, 1e-12);
}

// strider's legs have no hip yaw: a stance sole cannot turn relative to the pelvis. Its own
// controller file (robot.yaml 'controller') sets the yaw-rate limit to 0 (the daemon refuses any
// turn) and nothing else: its gains are the derived ones.
TEST(RobotZoo, StriderWithoutHipYawIsNotAskedToTurn) {
  const Robot& r = strider();
  for (const auto& leg : r.indices.leg_joints) {
    for (int j : leg) {
      EXPECT_EQ(r.model.joint(j).name.find("yaw"), std::string::npos) << r.model.joint(j).name;
    }
  }
  ASSERT_EQ(r.description.controller_params.filename(), "strider_limits.yaml");
  const ControllerConfig builtin;
  const ControllerConfig own = load_controller_params(r.description.controller_params, builtin);
  EXPECT_EQ(own.walk.max_wz_rad_s, 0.0);
  for (const ParamSpec& p : controller_param_specs()) {
    if (p.name != "walk.max_wz_rad_s") {
      EXPECT_EQ(p.get(own), p.get(builtin)) << p.name;
    }
  }
}

TEST(RobotZoo, ZeroInertiasAreRaisedToTheFloorWithAWarning) {
  const Robot& z = zoo();
  const int body = z.model.joint_id("LHipSag") + 1;  // LHipMot: zero inertia in the URDF
  ASSERT_EQ(z.model.body_link(body), "LHipMot");
  const double m = z.model.body_mass(body);
  const Eigen::SelfAdjointEigenSolver<Matrix3> eig(z.model.rigid_inertia(body).rotational -
                                                   m * (z.model.body_com(body).squaredNorm() * Matrix3::Identity() -
                                                        z.model.body_com(body) * z.model.body_com(body).transpose()));
  const double floor = 0.4 * m * kMinInertiaRadius_m * kMinInertiaRadius_m;
  EXPECT_NEAR(eig.eigenvalues().minCoeff(), floor, 1e-12);
  EXPECT_NEAR(eig.eigenvalues().maxCoeff(), floor, 1e-12);
  bool warned = false;
  for (const std::string& w : z.model.warnings()) warned = warned || w.find("link 'LHipMot'") != std::string::npos;
  EXPECT_TRUE(warned);
  // The project COMAN has no body below the floor: its model is unchanged.
  for (const std::string& w : coman().model.warnings()) EXPECT_EQ(w.find("raised to"), std::string::npos) << w;
}

TEST(RobotZoo, JointDampingAndFrictionAreKnownToTheModel) {
  const Robot& z = zoo();
  const JointInfo& knee = z.model.joint(z.model.joint_id("LKneeSag"));
  EXPECT_DOUBLE_EQ(knee.damping, 1.0);
  EXPECT_DOUBLE_EQ(knee.friction, 0.05);
  const JointInfo& waist = coman().model.joint(coman().model.joint_id("WaistYaw"));
  EXPECT_DOUBLE_EQ(waist.damping, 0.1);
  EXPECT_DOUBLE_EQ(waist.friction, 0.05);
}

// Issue 14: the whole-body controller models the joint damping and friction the simulator (and a
// real joint) applies: τ = M q̈ + h + τ_p − Jᵀλ with τ_p = b_h q̇ + f tanh(q̇ / v_s) on every joint,
// b_h = b / (1 + h b / I) (I: the joint's own body about its axis, h: the control period).
TEST(RobotZoo, WholeBodyControllerCompensatesTheUrdfJointDampingAndFriction) {
  const Robot& r = zoo();  // leg damping 1.0 N m s/rad, friction 0.05 N m; upper body 0.1 / 0.05
  const Model& m = r.model;
  const WbcStructure st = wbc_structure(r);
  ASSERT_DOUBLE_EQ(st.period_s, 0.001);
  WbcParams p;
  EXPECT_EQ(p.joint_damping_fraction, 0.0);  // off by default (docs/new-robot.md)
  EXPECT_EQ(p.joint_friction_fraction, 0.0);
  p.joint_damping_fraction = 1.0;
  p.joint_friction_fraction = 1.0;
  WholeBodyController wbc(m, st, p);
  Eigen::VectorXd q = r.indices.nominal_q;
  Eigen::VectorXd v = Eigen::VectorXd::Zero(m.nv());
  for (int j = 0; j < m.num_joints(); ++j) v(6 + j) = 0.9 * std::sin(1.7 * j + 0.3);  // +-0.9 rad/s
  std::vector<double> posture;
  for (const int j : st.upper_joints) posture.push_back(r.indices.nominal_q(7 + j));
  WbcTask task;
  ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
  const Eigen::VectorXd tp = wbc.passive_torque();
  int near_b = 0;
  for (int j = 0; j < m.num_joints(); ++j) {
    const JointInfo& info = m.joint(j);
    const Vector6& sub = m.subspace(j + 1);
    const double inertia = sub.dot(m.inertia(j + 1) * sub);
    const double bh = info.damping / (1.0 + 0.001 * info.damping / inertia);
    EXPECT_NEAR(wbc.sampled_damping()(j), bh, 1e-12) << info.name;
    EXPECT_LE(wbc.sampled_damping()(j), info.damping) << info.name;
    near_b += wbc.sampled_damping()(j) > 0.9 * info.damping ? 1 : 0;
    std::printf("%s: b %.3f b_h %.3f (I %.2e)\n", info.name.c_str(), info.damping, wbc.sampled_damping()(j), inertia);
    EXPECT_NEAR(tp(j), bh * v(6 + j) + info.friction * std::tanh(v(6 + j) / 0.05), 1e-12) << info.name;
  }
  EXPECT_GT(near_b, 0);  // joints heavy enough for b_h ≈ b
  // The torques satisfy the equation of motion with the passive torque (legs: the QP's torque map;
  // upper body: the model at the solved accelerations).
  Data d(m);
  ASSERT_EQ(compute_all_terms(m, d, q, v), DynamicsStatus::ok);
  Eigen::VectorXd need = d.mass_matrix() * wbc.joint_acceleration() + d.nonlinear_effects();
  need.tail(m.num_joints()) += tp;
  for (int f = 0; f < 2; ++f) {
    Matrix6X jac(6, m.nv());
    const auto fi = static_cast<std::size_t>(f);
    ASSERT_EQ(frame_jacobian(m, d, st.sole_frame[fi], ReferenceFrame::local_world_aligned, jac), DynamicsStatus::ok);
    const Vector3 c = d.frame_placement(st.sole_frame[fi]).rotation * Vector3(st.sole_center[fi].x(), st.sole_center[fi].y(), 0.0);
    jac.topRows<3>() -= skew(c) * jac.bottomRows<3>();
    need -= jac.transpose() * wbc.contact_wrench(f);
  }
  for (int j = 0; j < m.num_joints(); ++j)
    EXPECT_NEAR(wbc.torque()(j), need(6 + j), 1e-8 * (1.0 + std::abs(need(6 + j)))) << m.joint(j).name;
  // The knee's damping at 0.9 rad/s is not negligible next to the 1e-8 above.
  const int knee = m.joint_id("LKneeSag");
  EXPECT_GT(std::abs(tp(knee)), 0.05);
  {  // Real-time code: the compensation allocates nothing.
    comand::test::AllocationCounter counter;
    for (int k = 0; k < 10; ++k) ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
    EXPECT_EQ(counter.count(), 0U);
  }
  // Switched off (parameter registry: wbc.joint_damping_fraction / joint_friction_fraction):
  // no passive torque; half: half of it.
  p.joint_damping_fraction = 0.0;
  p.joint_friction_fraction = 0.0;
  wbc.set_params(p);
  ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
  EXPECT_EQ(wbc.passive_torque().cwiseAbs().maxCoeff(), 0.0);
  p.joint_damping_fraction = 0.5;
  p.joint_friction_fraction = 0.5;
  wbc.set_params(p);
  ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
  EXPECT_NEAR(wbc.passive_torque()(knee), 0.5 * tp(knee), 1e-12);
  // Bad values are refused naming the parameter.
  p.joint_damping_fraction = -0.1;
  try {
    wbc.set_params(p);
    ADD_FAILURE() << "accepted a negative damping fraction";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("joint_damping_fraction"), std::string::npos) << e.what();
  }
}

// Issue 14: strider's legs (hip roll, hip pitch, knee, ankle pitch, ankle roll) cannot turn a sole
// about the vertical, so it cannot turn on its feet: derived from the model, the controller takes
// any yaw-rate command as 0 (the daemon refuses one, tests/daemon/test_scenario_runner.cpp).
TEST(RobotZoo, ARobotWithoutHipYawCannotTurnAndHoldsItsHeading) {
  const TurnAuthority s = turn_authority(strider());
  EXPECT_FALSE(s.can_turn);
  for (double a : s.per_leg) EXPECT_LT(a, TurnAuthority::kMinTurnAuthority);
  EXPECT_NE(s.reason.find("robot 'strider' cannot turn"), std::string::npos) << s.reason;
  EXPECT_NE(s.reason.find("l_hip_roll, l_hip_pitch, l_knee, l_ankle_pitch, l_ankle_roll"), std::string::npos) << s.reason;
  for (const Robot* r : {&zoo(), &coman()}) {
    const TurnAuthority t = turn_authority(*r);
    EXPECT_TRUE(t.can_turn) << r->description.name;
    EXPECT_TRUE(t.reason.empty()) << t.reason;
    for (double a : t.per_leg) EXPECT_GT(a, 0.9) << r->description.name;  // a hip yaw about the vertical
  }
  // The controller: a walk command with a yaw rate walks straight (heading held).
  for (const Robot* r : {&strider(), &zoo()}) {
    Controller c(*r, ControllerConfig{});
    const int nj = r->model.num_joints();
    std::vector<double> q(static_cast<std::size_t>(nj)), v(static_cast<std::size_t>(nj), 0.0);
    for (int j = 0; j < nj; ++j) q[static_cast<std::size_t>(j)] = r->indices.nominal_q(7 + j);
    ControllerInput in;
    in.joint_position_rad = q;
    in.joint_velocity_rad_s = v;
    Data d(r->model);
    ASSERT_EQ(forward_kinematics(r->model, d, r->indices.nominal_q), DynamicsStatus::ok);
    // The IMU at rest in its nominal orientation (the base level).
    in.imu_orientation = Eigen::Quaterniond(d.frame_placement(r->indices.imu_frame).rotation);
    in.imu_linear_acceleration_m_s2 = d.frame_placement(r->indices.imu_frame).rotation.transpose() * Vector3(0, 0, 9.81);
    ASSERT_EQ(c.reset(in), ControllerStatus::kOk);
    std::vector<double> tau(static_cast<std::size_t>(nj));
    ASSERT_EQ(c.update(in, VelocityCommand{0.1, 0.0, 0.3}, true, tau), ControllerStatus::kOk);
    EXPECT_EQ(c.turn().can_turn, r == &zoo());
    EXPECT_DOUBLE_EQ(c.gait_input().command.vx_mps, 0.1);
    EXPECT_DOUBLE_EQ(c.gait_input().command.wz_radps, r == &zoo() ? 0.3 : 0.0) << r->description.name;
  }
}

}  // namespace

namespace {

// strider's mimic joints: elbows = 0.5 shoulder + 0.3, r_grip_mirror = -r_grip.
TEST(RobotZoo, MimicJointsJoinTheUpperBodyAndFollowTheirLeaders) {
  const Robot& r = strider();
  const Model& m = r.model;
  ASSERT_EQ(m.mimic_joints().size(), 3U);
  const int elbow = m.joint_id("l_elbow");
  EXPECT_EQ(m.joint(elbow).mimic_leader, m.joint_id("l_shoulder"));
  EXPECT_DOUBLE_EQ(m.joint(elbow).mimic_multiplier, 0.5);
  EXPECT_DOUBLE_EQ(m.joint(elbow).mimic_offset, 0.3);
  EXPECT_EQ(m.joint(m.joint_id("r_grip_mirror")).mimic_leader, m.joint_id("r_grip"));
  // Not listed in robot.yaml, they join the upper body; the nominal posture puts them on the relation.
  for (const int j : m.mimic_joints())
    EXPECT_NE(std::find(r.indices.upper_body_joints.begin(), r.indices.upper_body_joints.end(), j),
              r.indices.upper_body_joints.end()) << m.joint(j).name;
  EXPECT_DOUBLE_EQ(r.indices.nominal_q(7 + elbow), 0.3);
}

TEST(RobotZoo, MimicJointsInTheNominalPostureAreRefused) {
  const std::string text = read_text(robots() / "strider/robot.yaml");
  const fs::path yaml = robots() / "strider/robot.yaml";
  auto expect_error = [&](const std::string& changed, const std::string& expected) {
    RobotDescription d = parse_robot_description(changed, yaml);
    const Model model = Model::from_urdf_file(d.urdf, model_options(d));
    try {
      (void)resolve_robot(d, model);
      ADD_FAILURE() << "expected an error containing " << expected;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  auto posture = text;
  posture.replace(posture.find("  l_hip_pitch: -0.35"), 0, "  l_elbow: 0.4\n");
  expect_error(posture, "key 'nominal_posture.l_elbow': value 'l_elbow': expected an independent joint (it mimics 'l_shoulder'");
}

// coman_zoo with `joint` made a mimic of `leader` (its <mimic> after its <limit>), resolved with
// legs.left replaced by `left_leg`: the error resolve_robot gives, "" if none.
std::string zoo_mimic_error(const std::string& joint, const std::string& leader, const std::string& left_leg) {
  const fs::path dir = robots() / "coman_zoo";
  std::string urdf = read_text(dir / "coman_zoo.urdf");
  const auto at = urdf.find("<limit", urdf.find("<joint name=\"" + joint + "\" type="));
  EXPECT_NE(at, std::string::npos) << joint;
  urdf.insert(at, "<mimic joint=\"" + leader + "\" multiplier=\"-0.5\" offset=\"0\"/>\n    ");
  std::string yaml = read_text(dir / "robot.yaml");
  const std::string leg = "[LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]";
  yaml.replace(yaml.find(leg), leg.size(), left_leg);
  const RobotDescription d = parse_robot_description(yaml, dir / "robot.yaml");
  const Model model = Model::from_urdf_string(urdf, "coman_zoo.urdf", model_options(d));
  EXPECT_EQ(model.mimic_joints().size(), 1U);
  try {
    (void)resolve_robot(d, model);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

// Issue 14: a mimic joint in a leg (a split knee, a linkage ankle) is a leg joint listed in its
// chain that follows a joint of the same leg; what the controller cannot take is refused naming
// the key, the joint and its leader.
TEST(RobotZoo, MimicJointsInALegChainLoadWhenListedAndAreRefusedOtherwise) {
  const std::string advice = "is listed in that leg's chain like any leg joint and must follow a joint of the same leg";
  // Listed in the leg, following a joint of that leg: loads.
  EXPECT_EQ(zoo_mimic_error("LAnkLat", "LHipLat", "[LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]"), "");
  // Following a joint of the other leg.
  std::string e = zoo_mimic_error("LAnkSag", "RKneeSag", "[LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]");
  EXPECT_NE(e.find("key 'legs.left[5]': value 'LAnkSag': expected a mimic joint that follows a joint of the left leg: "
                   "'LAnkSag' mimics 'RKneeSag'"),
            std::string::npos) << e;
  EXPECT_NE(e.find(advice), std::string::npos) << e;
  // Left out of the list, between the last listed joint and the foot ...
  e = zoo_mimic_error("LAnkSag", "LKneeSag", "[LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat]");
  EXPECT_NE(e.find("key 'feet.left.link': value 'LFoot': expected a link rigidly attached after the last leg joint 'LAnkLat', "
                   "but mimic joint 'LAnkSag' (it mimics 'LKneeSag') lies between them: list it as the leg's last joint"),
            std::string::npos) << e;
  // ... or between two listed joints (not reported as a chain-order mistake).
  e = zoo_mimic_error("LHipYaw", "LHipLat", "[LHipSag, LHipLat, LKneeSag, LAnkLat, LAnkSag]");
  EXPECT_NE(e.find("key 'legs.left[2]': value 'LKneeSag': expected the child of 'LHipLat' in the chain, but mimic joint "
                   "'LHipYaw' (it mimics 'LHipLat') lies between them: list it in the leg's chain"),
            std::string::npos) << e;
  EXPECT_EQ(e.find("chain order"), std::string::npos) << e;
  // A joint outside the legs that follows a leg joint.
  e = zoo_mimic_error("LElbj", "LKneeSag", "[LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]");
  EXPECT_NE(e.find("key 'legs.left[3]': value 'LKneeSag': expected a leg joint that only joints of its own leg mimic: 'LElbj' "
                   "(on link 'LElb') mimics it"),
            std::string::npos) << e;
  EXPECT_NE(e.find(advice), std::string::npos) << e;
  // The same mimic relation between two upper-body joints loads (held with the upper body).
  e = zoo_mimic_error("LShYaw", "LShSag", "[LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]");
  EXPECT_EQ(e, "");
}

// Public-URDF quirks (issue 14): a floating joint from a `world` root link is refused naming
// the joint (the floating base is the model's own: delete the joint and its `world` link); a
// sole link behind a chain of two fixed joints under the foot link is a frame of the foot's body.
TEST(RobotZoo, FloatingRootJointIsRefusedAndFixedChainsUnderTheFootAreFootFrames) {
  const fs::path dir = robots() / "coman_zoo";
  const std::string urdf = read_text(dir / "coman_zoo.urdf");
  const std::string yaml = read_text(dir / "robot.yaml");
  const RobotDescription d = parse_robot_description(yaml, dir / "robot.yaml");
  std::string floating = urdf;
  floating.insert(floating.find("<link name=\"base_link\""),
                  "<link name=\"world\"/>\n  <joint name=\"world_to_base\" type=\"floating\">\n    <parent link=\"world\"/>\n"
                  "    <child link=\"base_link\"/>\n  </joint>\n  ");
  try {
    (void)Model::from_urdf_string(floating, "coman_zoo.urdf", model_options(d));
    ADD_FAILURE() << "a floating joint from the world link loaded";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("coman_zoo.urdf: joint 'world_to_base' has type floating: unsupported inside the tree"), std::string::npos)
        << what;
    EXPECT_NE(what.find("the floating base is added by the model itself"), std::string::npos) << what;
  }
  std::string fixed_chain = urdf;
  fixed_chain.insert(fixed_chain.find("</robot>"),
                     "<link name=\"l_ankle_plate\"/>\n<joint name=\"l_plate\" type=\"fixed\"><parent link=\"LFoot\"/>"
                     "<child link=\"l_ankle_plate\"/><origin xyz=\"0 0 -0.05\" rpy=\"0 0 0\"/></joint>\n"
                     "<link name=\"l_sole_link\"/>\n<joint name=\"l_sole_joint\" type=\"fixed\"><parent link=\"l_ankle_plate\"/>"
                     "<child link=\"l_sole_link\"/><origin xyz=\"0.02 0 -0.04\" rpy=\"0 0 0\"/></joint>\n");
  const Model model = Model::from_urdf_string(fixed_chain, "coman_zoo.urdf", model_options(d));
  const auto sole = model.find_frame("l_sole_link");
  const auto foot = model.find_frame("LFoot");
  ASSERT_TRUE(sole && foot);
  EXPECT_EQ(model.frame(*sole).body, model.frame(*foot).body);
  Data data(model);
  ASSERT_EQ(forward_kinematics(model, data, model.neutral_configuration()), DynamicsStatus::ok);
  const Vector3 offset = data.frame_placement(*foot).rotation.transpose() *
                         (data.frame_placement(*sole).translation - data.frame_placement(*foot).translation);
  EXPECT_NEAR((offset - Vector3(0.02, 0.0, -0.09)).norm(), 0.0, 1e-12) << offset.transpose();
}

const Robot& knee() {
  static const Robot r = load_robot(robots() / "coman_knee/robot.yaml");
  return r;
}

// A split knee (coman_knee: KneeSag2 = KneeSag behind a 0.1 kg mid link): the QP keeps the
// follower's acceleration k times the leader's, gives it no torque and puts its EoM row (the
// linkage's torque) on the leader by virtual work; the leader's limit holds for that sum; the
// swing foot still tracks its task through both joints.
TEST(RobotZoo, WholeBodyControllerTreatsALegMimicJointAsDependent) {
  const Robot& r = knee();
  const Model& m = r.model;
  ASSERT_EQ(m.mimic_joints().size(), 2U);
  const WbcStructure st = wbc_structure(r);
  WbcParams p;
  WholeBodyController wbc(m, st, p);
  Eigen::VectorXd q = r.indices.nominal_q;
  Eigen::VectorXd v = Eigen::VectorXd::Zero(m.nv());
  const int lk = m.joint_id("LKneeSag"), rk = m.joint_id("RKneeSag");
  v(6 + lk) = 0.5;
  v(6 + rk) = -0.2;
  m.apply_mimic(q.tail(m.num_joints()), v.tail(m.num_joints()));
  std::vector<double> posture;
  for (const int j : st.upper_joints) posture.push_back(r.indices.nominal_q(7 + j));
  WbcTask task;  // right foot swinging upward: both knee joints move
  task.contact = {true, false};
  task.support_weight = {1.0, 0.0};
  task.foot_acc[1].setZero();  // (WbcTask leaves the Eigen vectors uninitialised)
  task.foot_acc[1](2) = 2.0;
  ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
  const Eigen::VectorXd& qdd = wbc.joint_acceleration();
  Data d(m);
  ASSERT_EQ(compute_all_terms(m, d, q, v), DynamicsStatus::ok);
  Eigen::VectorXd need = d.mass_matrix() * qdd + d.nonlinear_effects();
  need.tail(m.num_joints()) += wbc.passive_torque();
  for (int f = 0; f < 2; ++f) {
    Matrix6X jac(6, m.nv());
    ASSERT_EQ(frame_jacobian(m, d, st.sole_frame[static_cast<std::size_t>(f)], ReferenceFrame::local_world_aligned, jac),
              DynamicsStatus::ok);
    const Vector3 c = d.frame_placement(st.sole_frame[static_cast<std::size_t>(f)]).rotation *
                      Vector3(st.sole_center[static_cast<std::size_t>(f)].x(), st.sole_center[static_cast<std::size_t>(f)].y(), 0.0);
    jac.topRows<3>() -= skew(c) * jac.bottomRows<3>();
    need -= jac.transpose() * wbc.contact_wrench(f);
  }
  EXPECT_LT(need.head<6>().norm(), 1e-6);  // the unactuated base rows hold
  for (const int j : m.mimic_joints()) {
    const JointInfo& info = m.joint(j);
    const int l = info.mimic_leader;
    EXPECT_EQ(wbc.torque()(j), 0.0) << info.name;
    EXPECT_NEAR(qdd(6 + j), info.mimic_multiplier * qdd(6 + l), 1e-9) << info.name;
    const double expected = need(6 + l) + info.mimic_multiplier * need(6 + j);
    EXPECT_NEAR(wbc.torque()(l), expected, 1e-6 * (1.0 + std::abs(expected))) << m.joint(l).name;
    EXPECT_GT(std::abs(need(6 + j)), 1.0) << info.name << ": the linkage carries torque";
  }
  EXPECT_GT(std::abs(qdd(6 + rk)), 0.1);  // the swing knee does move
  // Real-time: the equality and the folding allocate nothing.
  comand::test::AllocationCounter counter;
  for (int k = 0; k < 5; ++k) ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
  EXPECT_EQ(counter.count(), 0U);
}

// The whole-body controller prescribes a mimic joint's acceleration from its leader's and puts
// its torque (the mechanism's) on the leader's actuator: by virtual work τ_l' = τ_l + k τ_m.
TEST(RobotZoo, WholeBodyControllerMapsMimicTorquesOntoTheLeader) {
  const Robot& r = strider();
  const Model& m = r.model;
  const WbcStructure st = wbc_structure(r);  // the controller's own mapping (control/controller.hpp)
  WbcParams p;  // upper_kp = upper_kd = 0: upper torques are the model's exactly
  ASSERT_EQ(p.upper_kp, 0.0);
  WholeBodyController wbc(m, st, p);
  // Arms swinging and the gripper closing: the posture task accelerates the leaders.
  Eigen::VectorXd q = r.indices.nominal_q;
  Eigen::VectorXd v = Eigen::VectorXd::Zero(m.nv());
  const int ls = m.joint_id("l_shoulder"), rs = m.joint_id("r_shoulder"), grip = m.joint_id("r_grip");
  q(7 + ls) = 0.4;
  q(7 + rs) = -0.3;
  q(7 + grip) = 0.01;
  v(6 + ls) = 0.8;
  v(6 + grip) = -0.02;
  m.apply_mimic(q.tail(m.num_joints()), v.tail(m.num_joints()));
  std::vector<double> posture;
  for (const int j : st.upper_joints) posture.push_back(r.indices.nominal_q(7 + j));
  WbcTask task;
  ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
  const Eigen::VectorXd& qdd = wbc.joint_acceleration();
  // Full equation of motion at the solution: the generalized force each coordinate needs.
  Data d(m);
  ASSERT_EQ(compute_all_terms(m, d, q, v), DynamicsStatus::ok);
  Eigen::VectorXd need = d.mass_matrix() * qdd + d.nonlinear_effects();
  need.tail(m.num_joints()) += wbc.passive_torque();  // strider's joint damping and friction (compensated)
  for (int f = 0; f < 2; ++f) {
    Matrix6X jac(6, m.nv());
    ASSERT_EQ(frame_jacobian(m, d, st.sole_frame[static_cast<std::size_t>(f)], ReferenceFrame::local_world_aligned, jac),
              DynamicsStatus::ok);
    const Vector3 c = d.frame_placement(st.sole_frame[static_cast<std::size_t>(f)]).rotation *
                      Vector3(st.sole_center[static_cast<std::size_t>(f)].x(), st.sole_center[static_cast<std::size_t>(f)].y(), 0.0);
    jac.topRows<3>() -= skew(c) * jac.bottomRows<3>();
    need -= jac.transpose() * wbc.contact_wrench(f);
  }
  double leader_acc = 0.0;
  for (const int j : m.mimic_joints()) {
    const JointInfo& info = m.joint(j);
    const int l = info.mimic_leader;
    EXPECT_EQ(wbc.torque()(j), 0.0) << info.name;  // no actuator
    EXPECT_NEAR(qdd(6 + j), info.mimic_multiplier * qdd(6 + l), 1e-12) << info.name;
    leader_acc = std::max(leader_acc, std::abs(qdd(6 + l)));
  }
  EXPECT_GT(leader_acc, 1.0);  // the leaders do accelerate (posture task), so the mapping is exercised
  for (const int l : {ls, rs, grip}) {
    double expected = need(6 + l);
    for (const int j : m.mimic_joints())
      if (m.joint(j).mimic_leader == l) expected += m.joint(j).mimic_multiplier * need(6 + j);
    EXPECT_NEAR(wbc.torque()(l), expected, 1e-9 * (1.0 + std::abs(expected))) << m.joint(l).name;
    EXPECT_GT(std::abs(expected - need(6 + l)), 1e-4) << m.joint(l).name << ": the mimic joint's share is not negligible";
  }
  // Real-time code: the mimic paths allocate nothing.
  comand::test::AllocationCounter counter;
  for (int k = 0; k < 10; ++k) {
    v(6 + ls) = 0.1 * k;
    m.apply_mimic(q.tail(m.num_joints()), v.tail(m.num_joints()));
    ASSERT_EQ(wbc.update(q, v, task, posture), WbcStatus::kOk);
  }
  EXPECT_EQ(counter.count(), 0U);
}

// ---- Full inertia tensors in turned inertial frames, turned joint frames (issue 14) ----

Matrix3 rpy_matrix(double r, double p, double y) {
  return (Eigen::AngleAxisd(y, Vector3::UnitZ()) * Eigen::AngleAxisd(p, Vector3::UnitY()) *
          Eigen::AngleAxisd(r, Vector3::UnitX())).toRotationMatrix();
}

Matrix3 skew3(const Vector3& v) {
  Matrix3 m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Spatial inertia [v; w] about a link frame of a body given as URDF writes it: mass, <inertial>
// origin xyz / rpy, inertia tensor in that (turned) frame.
Matrix6 urdf_spatial_inertia(double m, const Vector3& c, const Vector3& rpy, const Matrix3& tensor) {
  const Matrix3 r = rpy_matrix(rpy.x(), rpy.y(), rpy.z());
  const Matrix3 ic = r * tensor * r.transpose();
  const Matrix3 cx = skew3(c);
  Matrix6 y;
  y << m * Matrix3::Identity(), -m * cx, m * cx, ic - m * cx * cx;
  return y;
}

// A floating body and one revolute child, both with products of inertia in turned inertial
// frames, the joint origin turned by rpy="3.14159 0 1.5708" about a skew axis: the model's mass
// matrix at random configurations equals sum_i J_i^T Y_i J_i computed here from the URDF values
// (Y_i the link's spatial inertia about its frame, J_i its body velocity in its own frame).
TEST(RobotZoo, FullInertiaTensorsInTurnedInertialFramesGiveTheUrdfMassMatrix) {
  const double m0 = 3.0, m1 = 1.2;
  const Vector3 c0(0.02, -0.01, 0.05), rpy0(0.4, -0.3, 2.0), c1(0.1, 0.03, -0.2), rpy1(-1.2, 0.7, 3.0);
  Matrix3 i0, i1;
  i0 << 0.05, 0.004, -0.006, 0.004, 0.04, 0.002, -0.006, 0.002, 0.03;
  i1 << 0.02, -0.003, 0.001, -0.003, 0.025, 0.004, 0.001, 0.004, 0.01;
  const Vector3 joint_xyz(0.05, 0.1, -0.08), joint_rpy(3.14159, 0.0, 1.5708);
  const Vector3 axis = Vector3(0.3, -0.5, 0.8).normalized();
  auto inertial = [](double m, const Vector3& c, const Vector3& rpy, const Matrix3& i) {
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "<inertial><origin xyz=\"%.17g %.17g %.17g\" rpy=\"%.17g %.17g %.17g\"/><mass value=\"%.17g\"/>"
                  "<inertia ixx=\"%.17g\" ixy=\"%.17g\" ixz=\"%.17g\" iyy=\"%.17g\" iyz=\"%.17g\" izz=\"%.17g\"/></inertial>",
                  c.x(), c.y(), c.z(), rpy.x(), rpy.y(), rpy.z(), m, i(0, 0), i(0, 1), i(0, 2), i(1, 1), i(1, 2), i(2, 2));
    return std::string(buf);
  };
  char joint[512];
  std::snprintf(joint, sizeof joint,
                "<joint name=\"j\" type=\"revolute\"><parent link=\"base\"/><child link=\"arm\"/>"
                "<origin xyz=\"%.17g %.17g %.17g\" rpy=\"%.17g %.17g %.17g\"/><axis xyz=\"%.17g %.17g %.17g\"/>"
                "<limit lower=\"-3\" upper=\"3\" effort=\"10\" velocity=\"5\"/></joint>",
                joint_xyz.x(), joint_xyz.y(), joint_xyz.z(), joint_rpy.x(), joint_rpy.y(), joint_rpy.z(), axis.x(), axis.y(), axis.z());
  const std::string urdf = "<robot name=\"inertia\"><link name=\"base\">" + inertial(m0, c0, rpy0, i0) + "</link>" +
                           "<link name=\"arm\">" + inertial(m1, c1, rpy1, i1) + "</link>" + joint + "</robot>";
  const Model model = Model::from_urdf_string(urdf, "inertia.urdf");
  EXPECT_TRUE(model.warnings().empty());  // no inertia floor applied
  Data data(model);
  const Matrix6 y0 = urdf_spatial_inertia(m0, c0, rpy0, i0), y1 = urdf_spatial_inertia(m1, c1, rpy1, i1);
  const Matrix3 joint_r = rpy_matrix(joint_rpy.x(), joint_rpy.y(), joint_rpy.z());
  double worst = 0.0;
  for (const double qj : {0.0, 0.7, -2.1}) {
    Eigen::VectorXd q = model.neutral_configuration();
    const Eigen::Quaterniond b = Eigen::Quaterniond(0.3, -0.6, 0.2, 0.7).normalized();
    q.head<3>() = Vector3(0.4, -0.2, 1.1);
    q.segment<4>(3) = Eigen::Vector4d(b.x(), b.y(), b.z(), b.w());
    q(7) = qj;
    ASSERT_EQ(crba(model, data, q), DynamicsStatus::ok);
    // The arm frame in the base frame: joint origin, then the rotation about the axis.
    const Matrix3 r = joint_r * Eigen::AngleAxisd(qj, axis).toRotationMatrix();
    const Vector3 p = joint_xyz;
    // Base twist [v; w] (base frame) -> arm twist (arm frame), plus the joint's [0; axis].
    Eigen::Matrix<double, 6, 7> j1 = Eigen::Matrix<double, 6, 7>::Zero();
    j1.block<3, 3>(0, 0) = r.transpose();
    j1.block<3, 3>(0, 3) = -r.transpose() * skew3(p);
    j1.block<3, 3>(3, 3) = r.transpose();
    j1.block<3, 1>(3, 6) = axis;
    Eigen::Matrix<double, 6, 7> j0 = Eigen::Matrix<double, 6, 7>::Zero();
    j0.leftCols<6>().setIdentity();
    const Eigen::Matrix<double, 7, 7> want = j0.transpose() * y0 * j0 + j1.transpose() * y1 * j1;
    worst = std::max(worst, (data.mass_matrix() - want).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 1e-12) << "worst mass matrix entry difference " << worst;
}

// The frames robot (tests/data/robots/frames: every leg joint origin turned by rpy="3.14159 0
// 1.5708" and compensated) loads: its legs are found by their chain, and at zero joint angles
// the sole frames have the pelvis's orientation (the turns cancel, to 1e-12).
TEST(RobotZoo, TurnedJointFramesLoadAndCancel) {
  const Robot r = load_robot(robots() / "frames/robot.yaml");
  Data d(r.model);
  ASSERT_EQ(forward_kinematics(r.model, d, r.model.neutral_configuration()), DynamicsStatus::ok);
  for (int s = 0; s < 2; ++s) {
    const Se3& sole = d.frame_placement(r.indices.sole_frames[s]);
    EXPECT_LT((sole.rotation - d.body_placement(0).rotation).cwiseAbs().maxCoeff(), 1e-12) << "sole " << s;
    EXPECT_NEAR(sole.translation.z(), d.body_placement(0).translation.z() - 0.66, 1e-12) << "sole " << s;
  }
}

// Issue 14, published models: the short robot.yaml a new user writes (strider/robot_short.yaml)
// has no upper_body key (a robot without arms has none to list): every movable joint outside the
// legs is then the upper body, the same joints strider/robot.yaml lists one by one.
TEST(RobotZoo, UpperBodyLeftOutIsEveryJointOutsideTheLegs) {
  const Robot short_yaml = load_robot(robots() / "strider/robot_short.yaml");
  EXPECT_FALSE(short_yaml.description.upper_body_listed);
  EXPECT_TRUE(strider().description.upper_body_listed);
  auto sorted = [](std::vector<int> v) {
    std::sort(v.begin(), v.end());
    return v;
  };
  EXPECT_EQ(sorted(short_yaml.indices.upper_body_joints), sorted(strider().indices.upper_body_joints));
  EXPECT_EQ(short_yaml.indices.leg_joints, strider().indices.leg_joints);
  EXPECT_EQ(short_yaml.indices.upper_body_joints.size() + 10, static_cast<std::size_t>(short_yaml.model.num_joints()));
}

// A URDF without sole links (most published ones): naming a sole frame that is not there says how
// to give it as an offset from the foot link.
TEST(RobotZoo, AMissingSoleLinkSaysHowToGiveTheSoleAsAnOffset) {
  std::string yaml = read_text(robots() / "strider/robot_short.yaml");
  yaml.replace(yaml.find("sole_frame: l_sole"), 18, "sole_frame: l_sole_plate");
  const RobotDescription d = parse_robot_description(yaml, robots() / "strider/robot_short.yaml");
  const Model model = Model::from_urdf_file(d.urdf, model_options(d));
  try {
    (void)resolve_robot(d, model);
    ADD_FAILURE() << "a sole frame that is no link loaded";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("key 'feet.left.sole_frame': value 'l_sole_plate': expected a link of the URDF"), std::string::npos) << what;
    EXPECT_NE(what.find("give the sole as an offset from the foot link, feet.left.sole_offset: {xyz: [x, y, z], rpy: [r, p, y]}"),
              std::string::npos) << what;
  }
}

}  // namespace
