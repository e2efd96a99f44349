// What public humanoid URDFs contain, in one fixture written for the tests
// (tests/data/robots/quirks, make_robots.py; docs/new-robot.md): <transmission> and <gazebo>
// blocks (one holding an SDF <joint>), comments containing <joint and <link tags, a continuous and
// prismatic joints outside the legs, zero inertia on fixed dummy links, a massless root with the
// pelvis fixed to it, package:// meshes in millimetres, shin meshes that are missing, 46 joints (12
// of them mimic joints in the hands). Each case asserts the exact outcome of both loaders (the
// simulator's sim::load_robot_description and the controller's control::load_robot): what loads
// with which warnings, or which error naming what and where; and the robot stands through the
// default daemon path (coman-scenario, generated bus plan).

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "control/model.hpp"
#include "control/robot_description.hpp"
#include "sim/robot_description.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/process.hpp"

namespace {

using namespace comand::sim;
namespace fs = std::filesystem;
namespace ctl = comand::control;

fs::path quirks() { return comand::test::source_dir() / "tests/data/robots/quirks"; }
fs::path quirks_yaml() { return quirks() / "robot.yaml"; }

std::string read(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A copy of the fixture with robot.yaml replaced by `yaml` (URDF and foot mesh as shipped unless
// `with_foot_mesh` is false).
fs::path variant(const std::string& name, const std::string& yaml, bool with_foot_mesh = true) {
  const fs::path d = fs::temp_directory_path() / ("comand_quirks_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d / "meshes");
  fs::copy_file(quirks() / "quirks.urdf", d / "quirks.urdf");
  if (with_foot_mesh) fs::copy_file(quirks() / "meshes/foot.stl", d / "meshes/foot.stl");
  std::ofstream(d / "robot.yaml") << yaml;
  return d;
}

std::string replaced(const std::string& text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  std::string out = text;
  if (at != std::string::npos) out.replace(at, from.size(), to);
  return out;
}

std::string sim_error(const fs::path& yaml) {
  try {
    (void)load_robot_description(yaml);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

// The error for the left foot's missing collision mesh, with `paths` robot.yaml meshes.paths searched.
std::string missing_foot_mesh_error(const fs::path& yaml, int paths) {
  return yaml.string() + ": key 'feet.left.link': foot 'l_foot': link 'l_foot': collision mesh "
                         "'package://quirks_description/meshes/foot.stl' not found (searched the URDF's folder and " +
         std::to_string(paths) +
         " robot.yaml meshes.paths); a foot's collision is never left out: give robot.yaml meshes.paths to find it, "
         "or give the foot a box: collision_boxes: {l_foot: {size: [x, y, z], xyz: [..], rpy: [..]}}";
}

TEST(RobotZooPublicUrdf, TheFixtureHasWhatPublicUrdfsHave) {
  const std::string urdf = read(quirks() / "quirks.urdf");
  for (const char* s : {"<transmission", "<gazebo>", "<gazebo reference=\"l_knee\">", "<joint name=\"world_anchor\" type=\"fixed\">",
                        "<!-- Old versions had a toe joint: <joint name=\"l_toe\" type=\"revolute\">", "<joint name=\"r_toe\"",
                        "package://quirks_description/meshes/foot.stl\" scale=\"0.001 0.001 0.001\"",
                        "meshes/visual/pelvis.dae", "type=\"continuous\"", "type=\"prismatic\"", "<link name=\"base_link\"/>"})
    EXPECT_NE(urdf.find(s), std::string::npos) << s;
  EXPECT_FALSE(fs::exists(quirks() / "meshes/shin.stl"));
  EXPECT_FALSE(fs::exists(quirks() / "meshes/visual"));
}

// As shipped (missing meshes left out, the default): both loaders read the same 46 joints in document order, none
// from the transmissions, Gazebo blocks or comments; the only findings are the two missing shin
// meshes; the zero-inertia dummies need no inertia floor (they are merged into their bodies).
TEST(RobotZooPublicUrdf, LoadsWithExactlyTheMissingShinMeshWarnings) {
  const RobotDescription d = load_robot_description(quirks_yaml());
  ASSERT_EQ(d.joint_names.size(), 46U);
  EXPECT_EQ(urdf_movable_joint_order(d.urdf_path), d.joint_names);
  EXPECT_EQ(d.joint_names.front(), "waist_yaw");
  EXPECT_EQ(d.joint_names.back(), "r_ankle_roll");
  EXPECT_EQ(d.mimics.size(), 12U);
  for (const char* absent : {"world_anchor", "l_toe", "r_toe"}) EXPECT_EQ(d.joint_index(absent), -1) << absent;
  EXPECT_EQ(d.link_index("r_toe_link"), -1);
  EXPECT_EQ(d.link_index("world"), -1);
  ASSERT_EQ(d.warnings.size(), 2U);
  const std::string where = (quirks() / "quirks.urdf").string() + ": link '";
  const std::string what = "': collision mesh 'package://quirks_description/meshes/shin.stl' not found (searched the URDF's folder and 1 "
                           "robot.yaml meshes.paths; package://PKG/x is DIR/PKG/x or DIR/x): collision left out";
  EXPECT_EQ(d.warnings[0], where + "l_shin" + what);
  EXPECT_EQ(d.warnings[1], where + "r_shin" + what);
  EXPECT_TRUE(d.links[static_cast<std::size_t>(d.link_index("l_shin"))].collisions.empty());

  const ctl::Robot r = ctl::load_robot(quirks_yaml());
  ASSERT_EQ(r.model.num_joints(), 46);
  EXPECT_EQ(r.model.mimic_joints().size(), 12U);
  std::set<std::string> model_joints, sim_joints(d.joint_names.begin(), d.joint_names.end());
  for (const auto& j : r.model.joints()) model_joints.insert(j.name);
  EXPECT_EQ(model_joints, sim_joints);
  EXPECT_TRUE(r.model.warnings().empty()) << r.model.warnings().front();
  // The mimic joints (fingers, a chain: distal = 0.8 middle = 0.8 proximal) are held with the upper body.
  EXPECT_EQ(r.indices.upper_body_joints.size(), 22U + 12U);
  const ctl::JointInfo& distal = r.model.joint(r.model.joint_id("l_index_distal_joint"));
  EXPECT_EQ(r.model.joint(distal.mimic_leader).name, "l_index_proximal_joint");
  EXPECT_DOUBLE_EQ(distal.mimic_multiplier, 0.8);
  EXPECT_DOUBLE_EQ(r.indices.nominal_q(7 + r.model.joint_id("l_index_distal_joint")), 0.8 * 0.3);
}

TEST(RobotZooPublicUrdf, ZeroInertiaDummyLinksAndAMasslessRootAreMergedIntoTheirBodies) {
  const RobotDescription d = load_robot_description(quirks_yaml());
  for (const char* dummy : {"imu_link", "camera_link"}) {
    const LinkDescription& l = d.links[static_cast<std::size_t>(d.link_index(dummy))];
    EXPECT_EQ(l.mass_kg, 0.005) << dummy;
    for (double v : l.inertia_kgm2) EXPECT_EQ(v, 0.0) << dummy;
    EXPECT_EQ(l.joint_kind, JointKind::fixed) << dummy;
  }
  EXPECT_EQ(d.links[0].name, "base_link");
  EXPECT_EQ(d.links[0].mass_kg, 0.0);
  const ctl::Robot r = ctl::load_robot(quirks_yaml());
  EXPECT_EQ(r.model.frame(r.model.frame_id("imu_link")).body, 0);  // with the pelvis
  EXPECT_EQ(r.model.body_link(r.model.frame(r.model.frame_id("camera_link")).body), "head");
  EXPECT_NEAR(r.model.total_mass(), d.total_mass_kg(), 1e-12);
}

TEST(RobotZooPublicUrdf, BaseLinkFixedToTheUrdfRoot) {
  const RobotDescription d = load_robot_description(quirks_yaml());
  EXPECT_EQ(d.links[0].name, "base_link");
  EXPECT_EQ(d.links[static_cast<std::size_t>(d.base_link)].name, "pelvis");
  const ctl::Robot r = ctl::load_robot(quirks_yaml());
  EXPECT_EQ(r.model.root_link(), "base_link");
  EXPECT_EQ(r.model.body_link(0), "pelvis");
  // A base link behind a movable joint is refused by both, naming it.
  const std::string yaml = replaced(read(quirks_yaml()), "base_link: pelvis", "base_link: torso");
  const fs::path v = variant("base", yaml);
  EXPECT_NE(sim_error(v / "robot.yaml").find("key 'base_link': value 'torso': expected the URDF root link 'base_link' or a link fixed to it"),
            std::string::npos) << sim_error(v / "robot.yaml");
  try {
    (void)ctl::load_robot(v / "robot.yaml");
    ADD_FAILURE() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("base link 'torso' is connected to the root link 'base_link' through movable joints"),
              std::string::npos) << e.what();
  }
  fs::remove_all(v);
}

TEST(RobotZooPublicUrdf, ContinuousAndPrismaticJointsOutsideTheLegs) {
  const RobotDescription d = load_robot_description(quirks_yaml());
  const LinkDescription& lidar = d.links[static_cast<std::size_t>(d.joint_link[static_cast<std::size_t>(d.joint_index("lidar_spin"))])];
  EXPECT_EQ(lidar.joint_kind, JointKind::continuous);
  EXPECT_EQ(lidar.lower_rad, -std::numeric_limits<double>::infinity());
  EXPECT_EQ(lidar.upper_rad, std::numeric_limits<double>::infinity());
  EXPECT_EQ(lidar.effort_nm, 2.0);
  const LinkDescription& thumb = d.links[static_cast<std::size_t>(d.joint_link[static_cast<std::size_t>(d.joint_index("l_thumb_slide"))])];
  EXPECT_EQ(thumb.joint_kind, JointKind::prismatic);
  EXPECT_EQ(thumb.lower_rad, -0.02);
  EXPECT_EQ(thumb.upper_rad, 0.02);
  const ctl::Robot r = ctl::load_robot(quirks_yaml());
  const ctl::JointInfo& spin = r.model.joint(r.model.joint_id("lidar_spin"));
  EXPECT_EQ(spin.type, ctl::JointType::continuous);
  EXPECT_EQ(spin.lower, -std::numeric_limits<double>::infinity());
  EXPECT_EQ(r.model.joint(r.model.joint_id("r_thumb_slide")).type, ctl::JointType::prismatic);
}

// package://quirks_description/meshes/foot.stl is found as ./meshes/foot.stl through meshes.paths
// [.] (DIR/rest); the STL is in millimetres and the URDF's scale 0.001 makes it the 0.22 x 0.11 x
// 0.04 m foot. Visual meshes (not shipped) are not read.
TEST(RobotZooPublicUrdf, PackageMeshesResolveThroughTheSearchPathsAndScale) {
  const RobotDescription d = load_robot_description(quirks_yaml());
  for (const char* foot : {"l_foot", "r_foot"}) {
    const auto& c = d.links[static_cast<std::size_t>(d.link_index(foot))].collisions;
    ASSERT_EQ(c.size(), 1U) << foot;
    EXPECT_EQ(c[0].kind, CollisionPrimitive::Kind::convex_hull);
    EXPECT_TRUE(fs::equivalent(c[0].mesh_file, quirks() / "meshes/foot.stl")) << c[0].mesh_file;
    ASSERT_EQ(c[0].points_m.size(), 8U);
    for (const Vec3& p : c[0].points_m) {
      EXPECT_NEAR(std::abs(p[0]), 0.11, 1e-6);
      EXPECT_NEAR(std::abs(p[1]), 0.055, 1e-6);
      EXPECT_NEAR(std::abs(p[2]), 0.02, 1e-6);
    }
  }
  // Without the search path the package:// name is not found: a foot's mesh is never left out, an
  // error saying how to find it or give the foot a box.
  const std::string no_paths = replaced(read(quirks_yaml()), "meshes: {paths: [.]}", "");
  const fs::path v = variant("no_paths", no_paths);
  EXPECT_EQ(sim_error(v / "robot.yaml"), missing_foot_mesh_error(v / "robot.yaml", 0));
  fs::remove_all(v);
}

TEST(RobotZooPublicUrdf, MissingMeshesAreAWarningOrWhenStrictAnErrorAndAlwaysOnAFoot) {
  const std::string yaml = read(quirks_yaml());
  // meshes.missing: error (strict): the first missing collision mesh, its link and what to do.
  const fs::path strict = variant("strict", replaced(yaml, "meshes: {paths: [.]}", "meshes: {paths: [.], missing: error}"));
  EXPECT_EQ(sim_error(strict / "robot.yaml"),
            (strict / "quirks.urdf").string() +
                ": link 'l_shin': collision mesh 'package://quirks_description/meshes/shin.stl' not found (searched the URDF's folder "
                "and 1 robot.yaml meshes.paths; package://PKG/x is DIR/PKG/x or DIR/x); give robot.yaml meshes.paths, or "
                "collision_boxes.l_shin to replace it by a box, or drop meshes.missing: error to leave it out with a warning");
  fs::remove_all(strict);
  // The older name `skip` is the default `warn`: the same two shin warnings.
  const fs::path skip = variant("skip", yaml);
  const std::vector<std::string> by_default = load_robot_description(skip / "robot.yaml").warnings;
  EXPECT_EQ(by_default.size(), 2U);
  std::ofstream(skip / "robot.yaml") << replaced(yaml, "meshes: {paths: [.]}", "meshes: {paths: [.], missing: skip}");
  EXPECT_EQ(load_robot_description(skip / "robot.yaml").warnings, by_default);
  fs::remove_all(skip);
  // A missing foot mesh: an error on the foot in the default mode, naming the file and the box to give.
  const fs::path no_foot = variant("no_foot", yaml, false);
  EXPECT_EQ(sim_error(no_foot / "robot.yaml"), missing_foot_mesh_error(no_foot / "robot.yaml", 1));
  fs::remove_all(no_foot);
  // A foot with no collision shape at all (none in the URDF) is refused the same way.
  std::string urdf_no_foot = read(quirks() / "quirks.urdf");
  const std::regex foot_collision("(<link name=\"r_foot\">[\\s\\S]*?)<collision>[\\s\\S]*?</collision>");
  const std::string stripped = std::regex_replace(urdf_no_foot, foot_collision, "$1", std::regex_constants::format_first_only);
  ASSERT_NE(stripped, urdf_no_foot);
  const fs::path bare = variant("bare_foot", yaml);
  std::ofstream(bare / "quirks.urdf") << stripped;
  EXPECT_EQ(sim_error(bare / "robot.yaml"),
            (bare / "robot.yaml").string() + ": key 'feet.right.link': foot 'r_foot' has no collision shape; give it a box: "
                                             "collision_boxes: {r_foot: {size: [x, y, z], xyz: [..], rpy: [..]}}");
  fs::remove_all(bare);
  // With the boxes the message suggests, it loads: the two shin warnings (the boxes replace the
  // foot meshes, so theirs go), box feet.
  const fs::path boxed = variant("boxed", yaml + "collision_boxes:\n  l_foot: {size: [0.22, 0.11, 0.04], xyz: [0.03, 0, -0.05]}\n"
                                                 "  r_foot: {size: [0.22, 0.11, 0.04], xyz: [0.03, 0, -0.05]}\n",
                                 false);
  const RobotDescription d = load_robot_description(boxed / "robot.yaml");
  ASSERT_EQ(d.warnings.size(), 2U);
  for (const std::string& w : d.warnings) EXPECT_NE(w.find("collision left out"), std::string::npos) << w;
  EXPECT_NE(d.warnings[0].find("link 'l_shin'"), std::string::npos) << d.warnings[0];
  EXPECT_NE(d.warnings[1].find("link 'r_shin'"), std::string::npos) << d.warnings[1];
  const auto& c = d.links[static_cast<std::size_t>(d.link_index("r_foot"))].collisions;
  ASSERT_EQ(c.size(), 1U);
  EXPECT_EQ(c[0].kind, CollisionPrimitive::Kind::box);
  // The controller's model reads no meshes: the same files load there unchanged.
  EXPECT_EQ(ctl::load_robot(boxed / "robot.yaml").model.num_joints(), 46);
  fs::remove_all(boxed);
}

// 46 joints (34 driven, 12 mimic) through the default daemon path: coman-scenario with the built-in
// daemon defaults and a bus plan generated from the robot description; it stands 3 s.
TEST(RobotZooPublicUrdf, MoreThan32JointsStandThroughTheDaemonPath) {
  const fs::path program = comand::test::binary_dir() / "bin/coman-scenario";
  ASSERT_TRUE(fs::exists(program)) << "not built: " << program;
  const fs::path report = fs::temp_directory_path() / ("comand_quirks_stand_" + std::to_string(::getpid()) + ".json");
  const auto r = comand::test::run_command(program.string() + " " + (quirks() / "scenarios/stand.yaml").string() +
                                           " --no-timings --report " + report.string());
  ASSERT_EQ(r.status, 0) << r.out;
  std::ifstream in(report);
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  fs::remove(report);
  ASSERT_TRUE(j.is_object()) << r.out;
  EXPECT_NE(j["bus_plan"].get<std::string>().find("bus plan generated from"), std::string::npos) << j.dump();
  EXPECT_FALSE(j["fell"].get<bool>()) << j.dump();
  EXPECT_FALSE(j["supervisor"]["left_standing_walking"].get<bool>()) << j.dump();
  EXPECT_EQ(j["qp_failures"].get<int>(), 0) << j.dump();
  EXPECT_LT(j["max_tilt_deg"].get<double>(), 2.0) << j.dump();
}

}  // namespace
