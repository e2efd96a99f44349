// control/robot_description: robot.yaml loading and validation against the URDF.

#include "control/dynamics.hpp"
#include "control/robot_description.hpp"
#include "tests/support/paths.hpp"

#include <gtest/gtest.h>

#include <cctype>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>

namespace comand::control {
namespace {

std::filesystem::path robot_yaml() { return test::source_dir() / "config" / "robots" / "coman" / "robot.yaml"; }
std::filesystem::path project_urdf() { return test::source_dir() / "config" / "robots" / "coman" / "coman.urdf"; }
std::filesystem::path reference_urdf() { return test::reference_dir() / "coman" / "coman.urdf"; }

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(RobotDescription, ProjectComanLoadsAndResolves) {
  COMAND_REQUIRE_PATH(robot_yaml());
  COMAND_REQUIRE_PATH(project_urdf());
  const Robot robot = load_robot(robot_yaml());
  const RobotDescription& d = robot.description;
  EXPECT_EQ(d.name, "coman");
  EXPECT_EQ(std::filesystem::weakly_canonical(d.urdf), std::filesystem::weakly_canonical(project_urdf()));
  EXPECT_EQ(d.legs[kLeft][3], "LKneeSag");
  EXPECT_EQ(d.upper_body.size(), 11U);
  EXPECT_DOUBLE_EQ(d.sole.x_max_m, 0.13);
  EXPECT_EQ(robot.model.body_link(0), "Waist");
  const RobotIndices& idx = robot.indices;
  for (int s = 0; s < 2; ++s) {
    int parent = 0;
    ASSERT_EQ(idx.leg_joints[static_cast<std::size_t>(s)].size(), 6U);
    for (int k = 0; k < 6; ++k) {
      const int j = idx.leg_joints[static_cast<std::size_t>(s)][static_cast<std::size_t>(k)];
      EXPECT_EQ(robot.model.joint(j).name, d.legs[static_cast<std::size_t>(s)][static_cast<std::size_t>(k)]);
      EXPECT_EQ(robot.model.parent(j + 1), parent);
      parent = j + 1;
    }
    EXPECT_EQ(robot.model.frame(idx.sole_frames[static_cast<std::size_t>(s)]).body, parent);
  }
  EXPECT_EQ(robot.model.frame(idx.imu_frame).name, "imu_link");
  // Nominal posture: listed values set, the lower sole on z = 0, soles level (flat feet).
  EXPECT_DOUBLE_EQ(idx.nominal_q(7 + robot.model.joint_id("LKneeSag")), 0.60);
  EXPECT_DOUBLE_EQ(idx.nominal_q(7 + robot.model.joint_id("WaistYaw")), 0.0);
  Data data(robot.model);
  ASSERT_EQ(forward_kinematics(robot.model, data, idx.nominal_q), DynamicsStatus::ok);
  const Se3& l = data.frame_placement(idx.sole_frames[kLeft]);
  const Se3& r = data.frame_placement(idx.sole_frames[kRight]);
  EXPECT_NEAR(std::min(l.translation.z(), r.translation.z()), 0.0, 1e-12);
  EXPECT_NEAR(l.translation.z(), r.translation.z(), 1e-9);
  EXPECT_GT(l.translation.y(), r.translation.y());  // left is +y
}

TEST(RobotDescription, ReferenceUrdfIsRejectedForItsUnlistedWristJoints) {
  COMAND_REQUIRE_PATH(robot_yaml());
  COMAND_REQUIRE_PATH(reference_urdf());
  try {
    (void)load_robot(robot_yaml(), reference_urdf());
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(robot_yaml().string()), std::string::npos) << m;
    EXPECT_NE(m.find("LWrj1"), std::string::npos) << m;
    EXPECT_NE(m.find("in legs or upper_body"), std::string::npos) << m;
  }
}

struct BadYaml {
  const char* what;
  const char* from;      // text replaced in robot.yaml ...
  const char* to;        // ... by this
  const char* key;       // the message must name this key
  const char* expected;  // and contain this
};

void PrintTo(const BadYaml& c, std::ostream* os) { *os << c.what; }

std::string case_name(const ::testing::TestParamInfo<BadYaml>& info) {
  std::string n = info.param.what;
  for (char& ch : n)
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  return n;
}

class RobotDescriptionBad : public ::testing::TestWithParam<BadYaml> {};

TEST_P(RobotDescriptionBad, ReportsFileKeyValueAndExpectation) {
  COMAND_REQUIRE_PATH(robot_yaml());
  COMAND_REQUIRE_PATH(project_urdf());
  const BadYaml c = GetParam();
  std::string text = read_text(robot_yaml());
  const std::size_t pos = text.find(c.from);
  ASSERT_NE(pos, std::string::npos) << "robot.yaml changed: '" << c.from << "' not found";
  text.replace(pos, std::string(c.from).size(), c.to);
  ModelOptions options;
  options.base_link = "Waist";
  const Model model = Model::from_urdf_file(project_urdf(), options);
  try {
    const RobotDescription d = parse_robot_description(text, robot_yaml());
    (void)resolve_robot(d, model);
    FAIL() << c.what << ": accepted";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    std::cout << c.what << " -> " << m << "\n";
    EXPECT_NE(m.find(robot_yaml().string()), std::string::npos) << m;
    EXPECT_NE(m.find(c.key), std::string::npos) << c.what << ": " << m;
    EXPECT_NE(m.find(c.expected), std::string::npos) << c.what << ": " << m;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, RobotDescriptionBad,
    ::testing::Values(
        BadYaml{"unknown key", "name: coman", "name: coman\ncolour: red", "'colour'", "unknown key"},
        BadYaml{"missing key", "imu:\n  frame: imu_link", "", "'imu'", "it is missing"},
        BadYaml{"unknown imu key", "frame: imu_link", "frame: imu_link\n  rate_hz: 100", "imu.rate_hz", "unknown key"},
        BadYaml{"four leg joints", "LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]", "LHipSag, LHipLat, LHipYaw, LKneeSag]",
                "'legs.left'", "5 to 7 joints forming a chain"},
        BadYaml{"five leg joints short of the foot", "LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]",
                "LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat]", "feet.left.link", "rigidly attached after the last leg joint 'LAnkLat'"},
        BadYaml{"unknown leg joint", "LHipYaw,", "LHipYawX,", "'legs.left[2]': value 'LHipYawX'", "movable joint of the URDF"},
        BadYaml{"leg not a chain", "LHipSag, LHipLat,", "LHipLat, LHipSag,", "legs.left[0]", "hang from the base link"},
        BadYaml{"leg joints from two legs", "RHipSag, RHipLat, RHipYaw", "RHipSag, LHipLat, RHipYaw", "legs.right[1]", "listed once"},
        BadYaml{"leg given as a map", "right: [RHipSag, RHipLat, RHipYaw, RKneeSag, RAnkLat, RAnkSag]", "right: {hip: RHipSag}",
                "'legs.right'", "list of names"},
        BadYaml{"duplicate joint in upper body", "WaistYaw,", "WaistYaw, LKneeSag,", "upper_body[3]", "listed once"},
        BadYaml{"unknown foot link", "link: LFoot", "link: LFooot", "feet.left.link", "a link of the URDF"},
        BadYaml{"foot on the wrong leg", "link: LFoot", "link: RFoot", "feet.left.link", "rigidly attached after the last leg joint"},
        BadYaml{"sole frame on the other foot", "sole_frame: l_sole", "sole_frame: r_sole", "feet.left.sole_frame", "rigidly attached to the foot"},
        BadYaml{"unknown imu frame", "frame: imu_link", "frame: imu", "imu.frame': value 'imu'", "a link of the URDF"},
        BadYaml{"imu on a leg", "frame: imu_link", "frame: LFoot", "imu.frame", "moves with leg joint"},
        BadYaml{"empty sole rectangle", "x_min: -0.07", "x_min: 0.2", "sole.x_min", "x_min < x_max"},
        BadYaml{"sole value not a number", "y_max: 0.05", "y_max: wide", "sole.y_max': value 'wide'", "finite number"},
        BadYaml{"posture outside the limits", "LKneeSag: 0.60", "LKneeSag: 3.0", "nominal_posture.LKneeSag", "within the joint limits"},
        BadYaml{"posture of an unknown joint", "LKneeSag: 0.60", "LKnee: 0.60", "nominal_posture.LKnee", "movable joint"},
        BadYaml{"posture listed twice", "LKneeSag: 0.60", "LKneeSag: 0.60\n  LKneeSag: 0.50", "nominal_posture.LKneeSag", ""},
        BadYaml{"base link not the model's", "base_link: Waist", "base_link: DWYTorso", "'base_link': value 'DWYTorso'", "floating-base link"},
        BadYaml{"yaml syntax", "legs:", "legs: [", "", "YAML syntax error"}),
    case_name);

TEST(RobotDescription, MissingFileIsReported) {
  try {
    (void)load_robot_description("/nonexistent/robot.yaml");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/robot.yaml: cannot open"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace comand::control
