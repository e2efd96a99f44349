// The simulator on robots unlike the project's COMAN (tests/data/robots/, docs/new-robot.md):
// <transmission> blocks, STL collision meshes (package:// paths, missing files), a base link fixed
// to the URDF root with a backward pelvis frame, zero inertias, prismatic/continuous joints,
// mimic joints (model, simulator, errors), more than 32 joints, 5-joint legs and a foot box below its sole frame,
// turned joint frames, several collisions per link, full inertia tensors in turned frames.

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <fstream>
#include <iostream>
#include <numbers>
#include <regex>
#include <string>
#include <vector>

#include "control/dynamics.hpp"
#include "control/model.hpp"
#include "sim/mesh.hpp"
#include "sim/rng.hpp"
#include "sim/world.hpp"
#include "tests/support/paths.hpp"

namespace {

using namespace comand::sim;
namespace fs = std::filesystem;

fs::path robots() { return comand::test::source_dir() / "tests/data/robots"; }
fs::path zoo_yaml() { return robots() / "coman_zoo/robot.yaml"; }
fs::path strider_yaml() { return robots() / "strider/robot.yaml"; }
fs::path coman_yaml() { return comand::test::source_dir() / "config/robots/coman/robot.yaml"; }

Scenario scenario_for(const fs::path& yaml) {
  Scenario s;
  s.robot_yaml = yaml;
  return s;
}

// A scratch folder for modified copies of the zoo robot.
fs::path scratch(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("comand_zoo_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string read(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write(const fs::path& p, const std::string& text) {
  std::ofstream out(p);
  out << text;
}

double yaw_of(const Quat& q) {
  return std::atan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]));
}

// Joint-space PD about the nominal posture from ground truth.
void pd_torques(const World& w, const GroundTruth& g, std::vector<double>& tau) {
  const auto& q0 = w.robot().nominal_posture_rad;
  for (std::size_t j = 0; j < tau.size(); ++j)
    tau[j] = 300.0 * (q0[j] - g.joint_position_rad[j]) - 5.0 * g.joint_velocity_rad_s[j];
}

TEST(RobotZoo, TransmissionBlocksAreNotJointsOfTheTree) {
  // coman_zoo.urdf names every movable joint a second time inside a <transmission>.
  ASSERT_NE(read(robots() / "coman_zoo/coman_zoo.urdf").find("<transmission"), std::string::npos);
  const RobotDescription zoo = load_robot_description(zoo_yaml());
  const RobotDescription coman = load_robot_description(coman_yaml());
  EXPECT_EQ(zoo.joint_names, coman.joint_names);  // same 23 joints, same document order
  EXPECT_EQ(urdf_movable_joint_order(zoo.urdf_path).size(), 23U);
}

TEST(RobotZoo, MeshCollisionsAreConvexHullsOfTheStlFiles) {
  const RobotDescription zoo = load_robot_description(zoo_yaml());
  const LinkDescription& foot = zoo.links[static_cast<std::size_t>(zoo.link_index("LFoot"))];
  ASSERT_EQ(foot.collisions.size(), 1U);
  const CollisionPrimitive& c = foot.collisions[0];
  EXPECT_EQ(c.kind, CollisionPrimitive::Kind::convex_hull);
  EXPECT_EQ(c.mesh_file.filename(), "foot.stl");
  // The STL is the 0.2 x 0.1 x 0.04 m box: 8 distinct vertices at the half sizes.
  ASSERT_EQ(c.points_m.size(), 8U);
  for (const Vec3& p : c.points_m) {
    EXPECT_NEAR(std::abs(p[0]), 0.1, 1e-6);
    EXPECT_NEAR(std::abs(p[1]), 0.05, 1e-6);
    EXPECT_NEAR(std::abs(p[2]), 0.02, 1e-6);
  }
  // Standing on the hulls under PD: both feet carry the weight, nothing else touches.
  World w(scenario_for(zoo_yaml()), zoo);
  GroundTruth g = w.make_ground_truth();
  std::vector<double> tau(w.joint_count(), 0.0);
  double fz = 0.0;
  for (int k = 0; k < 1000; ++k) {
    w.ground_truth(g);
    pd_torques(w, g, tau);
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok) << "step " << k;
    if (k >= 900) fz += (g.left_foot.force_n[2] + g.right_foot.force_n[2]) / 100.0;
  }
  w.ground_truth(g);
  EXPECT_TRUE(g.left_foot.in_contact);
  EXPECT_TRUE(g.right_foot.in_contact);
  EXPECT_EQ(g.other_contact_points, 0U);
  EXPECT_LT(g.max_penetration_m, 0.003);
  EXPECT_NEAR(fz, g.mass_kg * 9.81, 0.02 * g.mass_kg * 9.81);
}

TEST(RobotZoo, PackagePathsResolveAgainstTheSearchPaths) {
  const fs::path dir = robots() / "coman_zoo";
  const auto direct = resolve_mesh_path("package://coman_zoo/meshes/foot.stl", "/nonexistent", {dir});
  ASSERT_TRUE(direct);
  EXPECT_EQ(direct->filename(), "foot.stl");
  const auto with_package = resolve_mesh_path("package://coman_zoo/meshes/foot.stl", "/nonexistent", {robots()});
  ASSERT_TRUE(with_package);  // DIR/PKG/rest
  EXPECT_FALSE(resolve_mesh_path("package://coman_zoo/meshes/none.stl", dir, {dir}));
  EXPECT_TRUE(resolve_mesh_path("meshes/foot.stl", dir, {}));  // relative to the URDF's folder
}

// A missing collision mesh is left out with a warning naming the link and the file (the default),
// an error with meshes.missing: error, and on a foot always an error saying how to give it a box.
TEST(RobotZoo, MissingMeshIsAWarningExceptOnAFootOrWhenStrict) {
  const fs::path d = scratch("missing");
  std::string urdf = read(robots() / "coman_zoo/coman_zoo.urdf");
  urdf = std::regex_replace(urdf, std::regex("meshes/shank.stl"), "meshes/gone.stl");
  write(d / "coman_zoo.urdf", urdf);
  fs::create_directories(d / "meshes");
  fs::copy_file(robots() / "coman_zoo/meshes/foot.stl", d / "meshes/foot.stl");
  const std::string yaml = read(zoo_yaml());
  write(d / "robot.yaml", yaml);
  // The default leaves the shank collisions out with a warning each.
  const RobotDescription skipped = load_robot_description(d / "robot.yaml");
  EXPECT_TRUE(skipped.links[static_cast<std::size_t>(skipped.link_index("LLowLeg"))].collisions.empty());
  EXPECT_TRUE(skipped.links[static_cast<std::size_t>(skipped.link_index("RLowLeg"))].collisions.empty());
  EXPECT_EQ(skipped.links[static_cast<std::size_t>(skipped.link_index("LLowLeg"))].missing_meshes,
            std::vector<std::string>{"package://coman_zoo/meshes/gone.stl"});
  ASSERT_EQ(skipped.warnings.size(), 2U);
  for (const std::string& w : skipped.warnings) {
    EXPECT_NE(w.find("LowLeg': collision mesh 'package://coman_zoo/meshes/gone.stl' not found"), std::string::npos) << w;
    EXPECT_NE(w.find("collision left out"), std::string::npos) << w;
  }
  // meshes.missing: error refuses it, naming the file, the link and what to do.
  const std::string strict = std::regex_replace(yaml, std::regex("meshes: \\{paths: \\[\\.\\]\\}"), "meshes: {paths: [.], missing: error}");
  ASSERT_NE(strict, yaml);
  write(d / "robot.yaml", strict);
  try {
    (void)load_robot_description(d / "robot.yaml");
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("package://coman_zoo/meshes/gone.stl"), std::string::npos) << m;
    EXPECT_NE(m.find("link 'RLowLeg'"), std::string::npos) << m;  // first in document order
    EXPECT_NE(m.find("collision_boxes.RLowLeg to replace it by a box"), std::string::npos) << m;
  }
  write(d / "robot.yaml", std::regex_replace(yaml, std::regex("meshes: \\{paths: \\[\\.\\]\\}"), "meshes: {paths: [.], missing: never}"));
  try {
    (void)load_robot_description(d / "robot.yaml");
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("key 'meshes.missing': value 'never': expected warn or error"), std::string::npos) << e.what();
  }
  // A foot's missing mesh is an error in the default mode too, saying how to give the foot a box ...
  write(d / "robot.yaml", yaml);
  fs::remove(d / "meshes/foot.stl");
  try {
    (void)load_robot_description(d / "robot.yaml");
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("key 'feet.left.link': foot 'LFoot': link 'LFoot': collision mesh 'package://coman_zoo/meshes/foot.stl' not found"),
              std::string::npos) << m;
    EXPECT_NE(m.find("collision_boxes: {LFoot: {size:"), std::string::npos) << m;
  }
  // ... and collision_boxes replaces it (the foot's "left out" warnings go: the box replaces the mesh).
  std::string boxed = yaml;
  boxed += "collision_boxes:\n  LFoot: {size: [0.2, 0.1, 0.04], xyz: [0.03, 0, -0.07]}\n  RFoot: {size: [0.2, 0.1, 0.04], xyz: [0.03, 0, -0.07]}\n";
  write(d / "robot.yaml", boxed);
  const RobotDescription with_boxes = load_robot_description(d / "robot.yaml");
  const auto& c = with_boxes.links[static_cast<std::size_t>(with_boxes.link_index("RFoot"))].collisions;
  ASSERT_EQ(c.size(), 1U);
  EXPECT_EQ(c[0].kind, CollisionPrimitive::Kind::box);
  EXPECT_DOUBLE_EQ(c[0].origin.translation[2], -0.07);
  ASSERT_EQ(with_boxes.warnings.size(), 2U);
  for (const std::string& w : with_boxes.warnings) EXPECT_NE(w.find("LowLeg'"), std::string::npos) << w;
  fs::remove_all(d);
}

TEST(RobotZoo, BaseLinkFixedToTheRootWithABackwardPelvisFrame) {
  const RobotDescription zoo = load_robot_description(zoo_yaml());
  EXPECT_EQ(zoo.links[0].name, "base_link");  // the URDF root
  EXPECT_EQ(zoo.links[static_cast<std::size_t>(zoo.base_link)].name, "Waist");
  World w(scenario_for(zoo_yaml()), zoo);
  GroundTruth g = w.make_ground_truth();
  // The base frame is the pelvis turned onto the soles: it and the soles face +x (the scenario's
  // yaw 0), although the Waist link's own x axis points backward.
  EXPECT_NEAR(yaw_of(g.base.rotation), 0.0, 1e-6);
  EXPECT_NEAR(yaw_of(g.left_sole.rotation), 0.0, 1e-6);
  EXPECT_NEAR(yaw_of(g.right_sole.rotation), 0.0, 1e-6);
  // Same robot as COMAN: the soles sit where COMAN's do relative to the base frame.
  World c(scenario_for(coman_yaml()));
  GroundTruth gc = c.make_ground_truth();
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(g.left_sole.translation[i] - g.base.translation[i], gc.left_sole.translation[i] - gc.base.translation[i], 1e-6) << i;
    EXPECT_NEAR(g.com_m[i] - g.base.translation[i], gc.com_m[i] - gc.base.translation[i], 1e-6) << i;
  }
  EXPECT_NEAR(g.mass_kg, gc.mass_kg, 1e-9);
}

TEST(RobotZoo, ZeroInertiaLinksAreSimulable) {
  // LHipMot/RHipMot have zero inertia in coman_zoo.urdf (bodies of their own between two joints).
  const RobotDescription zoo = load_robot_description(zoo_yaml());
  const auto& in = zoo.links[static_cast<std::size_t>(zoo.link_index("LHipMot"))].inertia_kgm2;
  for (double v : in) ASSERT_EQ(v, 0.0);
  Scenario s = scenario_for(zoo_yaml());
  s.initial.drop_height_m = 0.05;  // a passive drop excites every joint
  World w(s, zoo);
  std::vector<double> zero(w.joint_count(), 0.0);
  GroundTruth g = w.make_ground_truth();
  double fastest = 0.0;  // rad/s, over every joint and step: a diverging body shows here first
  for (int k = 0; k < 1500; ++k) {
    ASSERT_EQ(w.set_joint_torques(zero), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok) << "diverged at step " << k;
    w.ground_truth(g);
    for (double v : g.joint_velocity_rad_s) fastest = std::max(fastest, std::abs(v));
  }
  EXPECT_LT(fastest, 30.0);
  EXPECT_LT(g.max_penetration_m, 0.005);
}

TEST(RobotZoo, StartHeightComesFromTheFootCollisionShapes) {
  // strider's foot boxes reach 1 cm below the sole frames: the boxes touch the ground at the
  // start, the sole frames are 1 cm above it, nothing penetrates.
  World w(scenario_for(strider_yaml()));
  GroundTruth g = w.make_ground_truth();
  EXPECT_NEAR(g.left_sole.translation[2], 0.01, 1e-6);
  EXPECT_NEAR(g.right_sole.translation[2], 0.01, 1e-6);
  std::vector<double> tau(w.joint_count(), 0.0);
  w.ground_truth(g);
  pd_torques(w, g, tau);
  ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
  ASSERT_EQ(w.step(), SimStatus::ok);
  w.ground_truth(g);
  EXPECT_TRUE(g.left_foot.in_contact);
  EXPECT_LT(g.max_penetration_m, 1e-3);
}

TEST(RobotZoo, FiveJointLegsStandUnderPd) {
  World w(scenario_for(strider_yaml()));
  ASSERT_EQ(w.joint_count(), 17U);  // 14 actuated joints and 3 mimic joints (elbows, gripper mirror)
  GroundTruth g = w.make_ground_truth();
  const double z0 = g.com_m[2];
  std::vector<double> tau(w.joint_count(), 0.0);
  for (int k = 0; k < 2000; ++k) {
    w.ground_truth(g);
    pd_torques(w, g, tau);
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
  }
  w.ground_truth(g);
  EXPECT_NEAR(g.com_m[2], z0, 0.02);
  EXPECT_EQ(g.other_contact_points, 0U);
}

// Fixed base, `samples` random states (seeded): τ = control::rnea(q, q̇, q̈_des) applied in the
// simulator for one step; the largest |q̈ − q̈_des| over the joints, rad/s² (m/s²). The base is
// lifted by `lift_m` (feet clear of the ground). As for COMAN (test_rnea_agreement): the step's
// (q̇' − q̇)/h is the acceleration at the state.
double worst_rnea_acceleration_error(const fs::path& urdf, unsigned seed, int samples, double lift_m) {
  const auto model = comand::control::Model::from_urdf_file(urdf);
  comand::control::Data data(model);
  RobotDescription d = load_urdf_description(urdf);
  Scenario s;
  s.physics.fixed_base = true;
  s.physics.joint_damping = false;
  s.physics.joint_friction = false;
  World w(s, d);
  const std::size_t n = w.joint_count();
  std::vector<int> to_ctrl(n);
  for (std::size_t j = 0; j < n; ++j) to_ctrl[j] = model.joint_id(w.joint_names()[j]);
  GroundTruth g = w.make_ground_truth();
  g.base.translation[2] += lift_m;
  Eigen::VectorXd q = model.neutral_configuration();
  q.head<3>() = Eigen::Vector3d(g.base.translation[0], g.base.translation[1], g.base.translation[2]);
  q.segment<4>(3) = Eigen::Vector4d(g.base.rotation[0], g.base.rotation[1], g.base.rotation[2], g.base.rotation[3]);
  Eigen::VectorXd v = Eigen::VectorXd::Zero(model.nv()), a = Eigen::VectorXd::Zero(model.nv());
  std::vector<double> qs(n), vs(n), tau(n), qdd(n), want(n);
  Rng rng(seed);
  double worst = 0.0;
  for (int k = 0; k < samples; ++k) {
    for (std::size_t j = 0; j < n; ++j) {
      const auto& info = model.joint(to_ctrl[j]);
      const bool bounded = std::isfinite(info.lower);  // a continuous joint: anywhere in ±6 rad
      qs[j] = bounded ? 0.5 * (info.lower + info.upper) + 0.3 * (info.upper - info.lower) * (2.0 * rng.uniform() - 1.0)
                      : 6.0 * (2.0 * rng.uniform() - 1.0);
      vs[j] = 0.5 * (2.0 * rng.uniform() - 1.0);
      want[j] = 2.0 * (2.0 * rng.uniform() - 1.0);
      q[7 + to_ctrl[j]] = qs[j];
      v[6 + to_ctrl[j]] = vs[j];
      a[6 + to_ctrl[j]] = want[j];
    }
    if (comand::control::rnea(model, data, q, v, a) != comand::control::DynamicsStatus::ok) {
      ADD_FAILURE() << "rnea failed on " << urdf;
      return std::numeric_limits<double>::infinity();
    }
    for (std::size_t j = 0; j < n; ++j) tau[j] = data.tau()[6 + to_ctrl[j]];
    w.set_state(g.base, qs, vs);
    if (w.set_joint_torques(tau) != SimStatus::ok || w.step() != SimStatus::ok) {
      ADD_FAILURE() << "simulator step failed on " << urdf;
      return std::numeric_limits<double>::infinity();
    }
    w.last_joint_accelerations(qdd);
    for (std::size_t j = 0; j < n; ++j) worst = std::max(worst, std::abs(qdd[j] - want[j]));
  }
  return worst;
}

// Fixed base: τ = control::rnea(q, q̇, q̈_des) applied in the simulator gives q̈_des, for a model
// with a tilted revolute, a prismatic and a continuous joint (the simulator accepted only
// revolute and fixed joints before).
TEST(RobotZoo, PrismaticAndContinuousJointsAgreeWithTheModel) {
  const fs::path urdf = comand::test::source_dir() / "tests/data/urdf/mixed_joints.urdf";
  ASSERT_EQ(load_urdf_description(urdf).joint_names.size(), 3U);
  const double worst = worst_rnea_acceleration_error(urdf, 7, 20, 0.0);
  EXPECT_LT(worst, 1e-8) << "worst joint acceleration error " << worst << " rad/s^2";
}

// mixed_joints.urdf with `slide` mimicking `shoulder` (and, with `chain`, `spin` mimicking `slide`).
std::string mimic_urdf(const std::string& slide_mimic, const std::string& spin_mimic = "") {
  std::string urdf = read(comand::test::source_dir() / "tests/data/urdf/mixed_joints.urdf");
  urdf = std::regex_replace(urdf, std::regex("<limit lower=\"-0.1\" upper=\"0.3\" effort=\"50\" velocity=\"1\"/>"),
                            "<limit lower=\"-0.1\" upper=\"0.3\" effort=\"50\" velocity=\"1\"/>" + slide_mimic);
  if (!spin_mimic.empty())
    urdf = std::regex_replace(urdf, std::regex("<axis xyz=\"0 0 1\"/>\n  </joint>\n  <joint name=\"tip_fix\""),
                              "<axis xyz=\"0 0 1\"/>" + spin_mimic + "\n  </joint>\n  <joint name=\"tip_fix\"");
  return urdf;
}

// Both loaders must refuse the URDF with a message containing `expected`.
void expect_refused(const std::string& name, const std::string& urdf, const std::string& expected) {
  const fs::path d = scratch(name);
  write(d / "m.urdf", urdf);
  try {
    (void)load_urdf_description(d / "m.urdf");
    ADD_FAILURE() << "simulator: expected an error containing " << expected;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
  }
  try {
    (void)comand::control::Model::from_urdf_file(d / "m.urdf");
    ADD_FAILURE() << "model: expected an error containing " << expected;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
  }
  fs::remove_all(d);
}

TEST(RobotZoo, MimicJointsAreDependentCoordinatesInModelAndSimulator) {
  // spin = 2 slide - 0.1 and slide = 0.1 shoulder + 0.05: spin = 0.2 shoulder + 0 (composed).
  const fs::path d = scratch("mimic");
  write(d / "m.urdf", mimic_urdf("<mimic joint=\"shoulder\" multiplier=\"0.1\" offset=\"0.05\"/>",
                                 "<mimic joint=\"slide\" multiplier=\"2\" offset=\"-0.1\"/>"));
  const comand::control::Model model = comand::control::Model::from_urdf_file(d / "m.urdf");
  ASSERT_EQ(model.mimic_joints().size(), 2U);
  const int shoulder = model.joint_id("shoulder");
  const auto& slide = model.joint(model.joint_id("slide"));
  const auto& spin = model.joint(model.joint_id("spin"));
  EXPECT_FALSE(model.joint(shoulder).is_mimic());
  EXPECT_EQ(slide.mimic_leader, shoulder);
  EXPECT_DOUBLE_EQ(slide.mimic_multiplier, 0.1);
  EXPECT_DOUBLE_EQ(slide.mimic_offset, 0.05);
  EXPECT_EQ(spin.mimic_leader, shoulder);  // the chain ends at the independent joint
  EXPECT_DOUBLE_EQ(spin.mimic_multiplier, 0.2);
  EXPECT_NEAR(spin.mimic_offset, 0.0, 1e-15);
  Eigen::VectorXd q = Eigen::VectorXd::Zero(model.num_joints());
  Eigen::VectorXd v = Eigen::VectorXd::Zero(model.num_joints());
  q(shoulder) = 0.7;
  v(shoulder) = -1.5;
  model.apply_mimic(q, v);
  EXPECT_DOUBLE_EQ(q(model.joint_id("slide")), 0.1 * 0.7 + 0.05);
  EXPECT_DOUBLE_EQ(v(model.joint_id("slide")), 0.1 * -1.5);
  EXPECT_NEAR(q(model.joint_id("spin")), 0.2 * 0.7, 1e-15);
  EXPECT_DOUBLE_EQ(model.neutral_configuration()(7 + model.joint_id("slide")), 0.05);

  // The simulator reads the same relation and its gear constraints enforce it while the leader
  // is driven (fixed base, no gravity; the mimic joints get no torque).
  const RobotDescription rd = load_urdf_description(d / "m.urdf");
  ASSERT_EQ(rd.mimics.size(), 2U);
  const int s_sh = rd.joint_index("shoulder");
  const int s_sl = rd.joint_index("slide");
  const int s_sp = rd.joint_index("spin");
  EXPECT_EQ(rd.mimics[0].leader, s_sh);
  EXPECT_EQ(rd.mimics[1].leader, s_sh);
  Scenario sc;
  sc.physics.fixed_base = true;
  sc.physics.gravity_m_s2 = {0.0, 0.0, 0.0};
  World w(sc, rd);
  GroundTruth g = w.make_ground_truth();
  w.ground_truth(g);
  EXPECT_NEAR(g.joint_position_rad[static_cast<std::size_t>(s_sl)], 0.05, 1e-9);  // starts on the relation
  std::vector<double> tau(w.joint_count(), 0.0);
  double worst = 0.0, travel = 0.0;
  for (int k = 0; k < 2000; ++k) {
    tau[static_cast<std::size_t>(s_sh)] = 2.0 * (0.8 * std::sin(0.003 * k) - g.joint_position_rad[static_cast<std::size_t>(s_sh)]) -
                                          0.2 * g.joint_velocity_rad_s[static_cast<std::size_t>(s_sh)];
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    w.ground_truth(g);
    const double qs = g.joint_position_rad[static_cast<std::size_t>(s_sh)];
    travel = std::max(travel, std::abs(qs));
    worst = std::max(worst, std::abs(g.joint_position_rad[static_cast<std::size_t>(s_sl)] - (0.1 * qs + 0.05)));
    worst = std::max(worst, std::abs(g.joint_position_rad[static_cast<std::size_t>(s_sp)] - 0.2 * qs));
  }
  std::cout << "mimic relation: largest deviation " << worst << " while the leader travelled to " << travel << " rad\n";
  EXPECT_GT(travel, 0.3);  // the leader moved
  EXPECT_LT(worst, 1e-3) << "largest deviation from the mimic relation " << worst;
  fs::remove_all(d);
}

// A split knee (coman_knee: each knee two parallel joints 3 cm apart, a 0.1 kg mid link, the
// lower joint a mimic of the upper): the initial posture's leg inverse kinematics moves only the
// independent joints (the follower starts on the relation, the soles flat); with the base fixed
// and gravity on, the shanks and feet hang on the linkage while the driven knee joints swing
// 0.6 rad under a PD (no torque on the followers), and the coupling row holds the relation at
// the default 20 solver iterations. Bullet's own gear constraint, whose effective mass misses
// the two joints' cross term, fails this test (measured: 198 rad, the mid link spinning) and
// let coman_knee fall 0.11 s into standing (44 rad).
TEST(RobotZoo, SplitKneeMimicJointsHoldTheirRelationUnderLoad) {
  {
    World w(scenario_for(robots() / "coman_knee/robot.yaml"));
    ASSERT_EQ(w.robot().mimics.size(), 2U);
    GroundTruth g = w.make_ground_truth();
    w.ground_truth(g);
    EXPECT_LT(g.mimic_error, 1e-12);
    for (const Pose* sole : {&g.left_sole, &g.right_sole}) {
      EXPECT_NEAR(sole->rotation[0], 0.0, 1e-6);
      EXPECT_NEAR(sole->rotation[1], 0.0, 1e-6);
    }
  }
  Scenario sc = scenario_for(robots() / "coman_knee/robot.yaml");
  sc.physics.fixed_base = true;
  World w(sc);
  const RobotDescription& rd = w.robot();
  GroundTruth g = w.make_ground_truth();
  w.ground_truth(g);
  std::vector<double> tau(w.joint_count(), 0.0);
  double worst = 0.0, travel = 0.0;
  const std::size_t lk = static_cast<std::size_t>(rd.joint_index("LKneeSag"));
  for (int k = 0; k < 3000; ++k) {
    pd_torques(w, g, tau);
    tau[lk] += 300.0 * 0.3 * std::sin(0.004 * k);  // the left knee swings about its nominal angle
    for (const MimicJoint& m : rd.mimics) tau[static_cast<std::size_t>(m.joint)] = 0.0;  // no drive
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    w.ground_truth(g);
    worst = std::max(worst, g.mimic_error);
    travel = std::max(travel, std::abs(g.joint_position_rad[lk] - rd.nominal_posture_rad[lk]));
  }
  std::cout << "split knee, hanging legs: largest mimic error " << worst << " rad while the knee travelled " << travel << " rad\n";
  EXPECT_GT(travel, 0.1);
  EXPECT_LT(worst, 1e-4);
}

// A floating joint from a `world` root link (public URDFs written for a fixed-base tool) is
// refused by the simulator's loader too, naming the joint (the model's message: test_robot_zoo
// in tests/control).
TEST(RobotZoo, FloatingRootJointIsRefusedNamingIt) {
  const fs::path d = scratch("floating_root");
  std::string urdf = read(robots() / "coman_zoo/coman_zoo.urdf");
  urdf.insert(urdf.find("<link name=\"base_link\""),
              "<link name=\"world\"/>\n  <joint name=\"world_to_base\" type=\"floating\">\n    <parent link=\"world\"/>\n"
              "    <child link=\"base_link\"/>\n  </joint>\n  ");
  write(d / "f.urdf", urdf);
  try {
    (void)load_urdf_description(d / "f.urdf");
    ADD_FAILURE() << "a floating joint from the world link loaded";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("joint 'world_to_base': type floating is not supported inside the tree"), std::string::npos) << what;
    EXPECT_NE(what.find("f.urdf"), std::string::npos) << what;
  }
  fs::remove_all(d);
}

TEST(RobotZoo, MimicErrorsNameTheJoint) {
  expect_refused("mimic_missing", mimic_urdf("<mimic joint=\"elbow\" multiplier=\"0.1\"/>"),
                 "joint 'slide' mimics 'elbow': no joint of that name");
  expect_refused("mimic_fixed", mimic_urdf("<mimic joint=\"plate_fix\" multiplier=\"0.1\"/>"),
                 "joint 'slide' mimics 'plate_fix', which is not a movable joint");
  expect_refused("mimic_cycle",
                 mimic_urdf("<mimic joint=\"spin\" multiplier=\"0.1\"/>", "<mimic joint=\"slide\" multiplier=\"2\"/>"),
                 "mimic cycle 'slide' -> 'spin' -> 'slide'");
  expect_refused("mimic_zero", mimic_urdf("<mimic joint=\"shoulder\" multiplier=\"0\"/>"), "joint 'slide' <mimic joint='shoulder'");
}

TEST(RobotZoo, MoreThan32JointsAreSupported) {
  // A 40-joint serial chain, fixed base: every joint is read and commanded.
  std::string urdf = "<?xml version=\"1.0\"?>\n<robot name=\"chain\">\n<link name=\"l0\"><inertial><mass value=\"1\"/>"
                     "<inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial></link>\n";
  for (int k = 1; k <= 40; ++k) {
    urdf += "<link name=\"l" + std::to_string(k) + "\"><inertial><origin xyz=\"0 0 0.05\"/><mass value=\"0.1\"/>"
            "<inertia ixx=\"1e-4\" ixy=\"0\" ixz=\"0\" iyy=\"1e-4\" iyz=\"0\" izz=\"1e-4\"/></inertial></link>\n";
    urdf += "<joint name=\"j" + std::to_string(k) + "\" type=\"revolute\"><parent link=\"l" + std::to_string(k - 1) +
            "\"/><child link=\"l" + std::to_string(k) + "\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"" +
            (k % 2 == 0 ? "1 0 0" : "0 1 0") + "\"/><limit lower=\"-1\" upper=\"1\" effort=\"100\" velocity=\"5\"/></joint>\n";
  }
  urdf += "</robot>\n";
  const fs::path d = scratch("chain");
  write(d / "chain.urdf", urdf);
  Scenario s;
  s.physics.fixed_base = true;
  s.physics.gravity_m_s2 = {0.0, 0.0, 0.0};
  World w(s, load_urdf_description(d / "chain.urdf"));
  ASSERT_EQ(w.joint_count(), 40U);
  std::vector<double> tau(40, 0.0);
  tau[39] = 0.01;  // only the last joint is driven
  ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
  for (int k = 0; k < 10; ++k) ASSERT_EQ(w.step(), SimStatus::ok);
  SensorFrame f = w.make_sensor_frame();
  ASSERT_EQ(f.joint_count, 40U);
  ASSERT_EQ(f.joint_position_rad.size(), 40U);
  EXPECT_GT(f.joint_position_rad[39], 0.0);
  EXPECT_EQ(f.joint_torque_nm[39], 0.01);
  fs::remove_all(d);
}

// ---- frames (tests/data/robots/frames): turned joint frames, several collisions, full inertias ----
fs::path frames_dir() { return robots() / "frames"; }

Eigen::Matrix3d rotation_of(const Quat& q) { return Eigen::Quaterniond(q[3], q[0], q[1], q[2]).toRotationMatrix(); }

// Every leg joint origin has rpy="3.14159 0 1.5708" (its axis, inertial, collisions and child
// joints re-expressed in the turned frames): at random joint configurations and base poses the
// simulator's sole frames are where the model's forward kinematics puts them (1e-9 m, 1e-9 rad).
TEST(RobotZoo, TurnedJointFramesGiveTheModelsKinematicsInTheSimulator) {
  World w(scenario_for(frames_dir() / "robot.yaml"));
  const auto model = comand::control::Model::from_urdf_file(frames_dir() / "frames.urdf");
  comand::control::Data data(model);
  const std::size_t n = w.joint_count();
  ASSERT_EQ(n, 12U);
  std::vector<int> to_ctrl(n);
  for (std::size_t j = 0; j < n; ++j) to_ctrl[j] = model.joint_id(w.joint_names()[j]);
  const int sole_frame[2] = {model.frame_id("l_sole"), model.frame_id("r_sole")};
  GroundTruth g = w.make_ground_truth();
  Rng rng(11);
  std::vector<double> qs(n), vs(n, 0.0);
  Eigen::VectorXd q = model.neutral_configuration();
  double worst_p = 0.0, worst_r = 0.0;
  for (int k = 0; k < 5; ++k) {
    Pose base;
    base.translation = {rng.uniform() - 0.5, rng.uniform() - 0.5, 1.0 + rng.uniform()};
    Eigen::Quaterniond b(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
    b.normalize();
    base.rotation = {b.x(), b.y(), b.z(), b.w()};
    for (std::size_t j = 0; j < n; ++j) {
      const auto& info = model.joint(to_ctrl[j]);
      qs[j] = info.lower + (info.upper - info.lower) * rng.uniform();
      q[7 + to_ctrl[j]] = qs[j];
    }
    q.head<3>() = Eigen::Vector3d(base.translation[0], base.translation[1], base.translation[2]);
    q.segment<4>(3) = Eigen::Vector4d(b.x(), b.y(), b.z(), b.w());
    w.set_state(base, qs, vs);
    w.ground_truth(g);
    ASSERT_EQ(comand::control::forward_kinematics(model, data, q), comand::control::DynamicsStatus::ok);
    const Pose* sim_sole[2] = {&g.left_sole, &g.right_sole};
    for (int s = 0; s < 2; ++s) {
      const auto& m = data.frame_placement(sole_frame[s]);
      const Eigen::Vector3d p(sim_sole[s]->translation[0], sim_sole[s]->translation[1], sim_sole[s]->translation[2]);
      worst_p = std::max(worst_p, (p - m.translation).norm());
      const Eigen::AngleAxisd err(rotation_of(sim_sole[s]->rotation).transpose() * m.rotation);
      worst_r = std::max(worst_r, std::abs(err.angle()));
    }
  }
  EXPECT_LT(worst_p, 1e-9) << "worst sole position difference " << worst_p << " m";
  EXPECT_LT(worst_r, 1e-9) << "worst sole rotation difference " << worst_r << " rad";
}

// A foot of three <collision> boxes (an ankle cover first, 2.5 cm above the sole, then a heel and
// a toe box whose bottoms are the sole) and two <visual>s: the start height puts the heel and toe
// boxes on the ground (the sole frames at z 0; with the first collision only they would start
// 2.5 cm below it), and standing, each foot touches the ground under both the heel and the toe box.
TEST(RobotZoo, EveryCollisionElementOfALinkIsUsed) {
  World w(scenario_for(frames_dir() / "robot.yaml"));
  GroundTruth g = w.make_ground_truth();
  EXPECT_NEAR(g.left_sole.translation[2], 0.0, 1e-6);
  EXPECT_NEAR(g.right_sole.translation[2], 0.0, 1e-6);
  std::vector<double> tau(w.joint_count(), 0.0);
  for (int k = 0; k < 200; ++k) {
    w.ground_truth(g);
    pd_torques(w, g, tau);
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
  }
  w.ground_truth(g);
  EXPECT_LT(g.max_penetration_m, 2e-3);
  EXPECT_EQ(g.other_contact_points, 0U);
  const FootContact* feet[2] = {&g.left_foot, &g.right_foot};
  const Pose* soles[2] = {&g.left_sole, &g.right_sole};
  for (int s = 0; s < 2; ++s) {
    ASSERT_TRUE(feet[s]->in_contact) << "foot " << s;
    const Eigen::Matrix3d r = rotation_of(soles[s]->rotation);
    const Eigen::Vector3d o(soles[s]->translation[0], soles[s]->translation[1], soles[s]->translation[2]);
    double heel_n = 0.0, toe_n = 0.0;  // normal force under the heel box (x < 0.02) and the toe box
    for (std::size_t i = 0; i < feet[s]->point_count; ++i) {
      const ContactPoint& c = feet[s]->points[i];
      const double x = (r.transpose() * (Eigen::Vector3d(c.position_m[0], c.position_m[1], c.position_m[2]) - o)).x();
      (x < 0.02 ? heel_n : toe_n) += c.force_n[2];
    }
    EXPECT_GT(heel_n, 5.0) << "foot " << s << ": no support under the heel box";
    EXPECT_GT(toe_n, 5.0) << "foot " << s << ": no support under the toe box";
  }
}

// Thighs and feet with full inertia tensors (products of inertia) in turned inertial frames
// (<inertial><origin rpy>), all link frames turned: with the base fixed, tau = control::rnea(q,
// q̇, q̈_des) applied in the simulator gives q̈_des, i.e. both loaders build the same spatial
// inertias (the model's against a reference from the URDF values: tests/control/test_robot_zoo).
TEST(RobotZoo, FullInertiaTensorsInTurnedFramesAgreeWithTheModel) {
  const double worst = worst_rnea_acceleration_error(frames_dir() / "frames.urdf", 5, 10, 1.0);
  EXPECT_LT(worst, 1e-8) << "worst joint acceleration error " << worst << " rad/s^2";
}

}  // namespace
