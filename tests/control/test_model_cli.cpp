// daemon/tools/coman_model.cpp (the coman-model program): output equals the library's results,
// bad input gives exit code 1 and a clear message. Skipped when the program is not built.

#include "control/dynamics.hpp"
#include "control/robot_description.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

namespace comand::control {
namespace {

std::filesystem::path program() { return test::binary_dir() / "bin" / "coman-model"; }
std::filesystem::path robot_yaml() { return test::source_dir() / "config" / "robots" / "coman" / "robot.yaml"; }

using Result = test::CommandResult;

Result run(const std::string& args) { return test::run_command(program().string() + " " + args); }

std::string join(const Eigen::VectorXd& x) {
  std::ostringstream s;
  s.precision(17);
  for (Eigen::Index k = 0; k < x.size(); ++k) s << (k ? "," : "") << x(k);
  return s.str();
}

class ComanModelCli : public ::testing::Test {
 protected:
  void SetUp() override {
    COMAND_REQUIRE_PATH(program());
    COMAND_REQUIRE_PATH(robot_yaml());
    COMAND_REQUIRE_PATH(test::source_dir() / "config" / "robots" / "coman" / "coman.urdf");
  }
};

TEST_F(ComanModelCli, InfoReportsModel) {
  const Robot robot = load_robot(robot_yaml());
  const Result r = run("info --robot " + robot_yaml().string() + " --json");
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["nq"], robot.model.nq());
  EXPECT_EQ(j["joints"].size(), static_cast<std::size_t>(robot.model.num_joints()));
  EXPECT_EQ(j["joints"][3]["name"], robot.model.joint(3).name);
  EXPECT_DOUBLE_EQ(j["total_mass_kg"].get<double>(), robot.model.total_mass());
  const Result text = run("info --robot " + robot_yaml().string());
  ASSERT_EQ(text.status, 0);
  EXPECT_NE(text.out.find("total mass"), std::string::npos);
  EXPECT_NE(text.out.find("CoM at the nominal posture"), std::string::npos);
  // A robot.yaml without upper_body: the joints held are listed as resolved (all outside the legs).
  const std::filesystem::path short_yaml = test::source_dir() / "tests/data/robots/strider/robot_short.yaml";
  const Result s = run("info --robot " + short_yaml.string() + " --json");
  ASSERT_EQ(s.status, 0) << s.out;
  const nlohmann::json js = nlohmann::json::parse(s.out);
  const Robot strider = load_robot(short_yaml);
  ASSERT_EQ(js["robot"]["upper_body"].size(), strider.indices.upper_body_joints.size());
  EXPECT_EQ(js["robot"]["upper_body"].size() + 10, static_cast<std::size_t>(strider.model.num_joints()));
  for (std::size_t k = 0; k < strider.indices.upper_body_joints.size(); ++k)
    EXPECT_EQ(js["robot"]["upper_body"][k], strider.model.joint(strider.indices.upper_body_joints[k]).name);
}

// `coman-model check`: what is missing or suspicious, before running a robot.
TEST_F(ComanModelCli, CheckListsFindingsAndFailsOnErrors) {
  const std::filesystem::path strider = test::source_dir() / "tests/data/robots/strider/robot.yaml";
  Result r = run("check " + strider.string() + " --json");
  ASSERT_EQ(r.status, 0) << r.out;
  nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["errors"], 0);
  bool imu_noted = false;
  for (const auto& f : j["findings"]) imu_noted = imu_noted || (f["what"] == "imu" && f["message"].get<std::string>().find("chest") != std::string::npos);
  EXPECT_TRUE(imu_noted) << r.out;  // the IMU on the torso, behind a joint
  // strider's legs have no hip yaw: the check says it cannot turn and that the daemon refuses yaw
  // commands by itself (control::turn_authority); it no longer asks for walk.max_wz_rad_s: 0.
  int turning = 0;
  for (const auto& f : j["findings"]) {
    if (f["what"] != "turning") continue;
    ++turning;
    EXPECT_EQ(f["severity"], "warning");
    const std::string m = f["message"].get<std::string>();
    EXPECT_EQ(m.find("robot 'strider' cannot turn on its feet: the left leg (l_hip_roll, l_hip_pitch, l_knee, l_ankle_pitch, l_ankle_roll) "
                     "turns its sole about the vertical by at most 0.000000 rad/s per rad/s of a joint; the right leg"),
              0U) << m;
    EXPECT_NE(m.find("the daemon refuses walk commands with a yaw rate (comanctl walk --wz) and walks it straight, holding its heading; "
                     "nothing to configure"),
              std::string::npos) << m;
  }
  EXPECT_EQ(turning, 1) << r.out;
  EXPECT_EQ(r.out.find("max_wz_rad_s"), std::string::npos) << r.out;
  EXPECT_EQ(j["turning"]["can_turn"], false);
  EXPECT_NEAR(j["turning"]["per_leg"][0].get<double>(), 0.0, 1e-9);
  // COMAN turns with its hip yaw: nothing said about turning.
  const Result coman = run("check " + robot_yaml().string() + " --json");
  ASSERT_EQ(coman.status, 0) << coman.out;
  const nlohmann::json jc = nlohmann::json::parse(coman.out);
  EXPECT_EQ(jc["turning"]["can_turn"], true);
  EXPECT_NEAR(jc["turning"]["per_leg"][0].get<double>(), 1.0, 0.05);
  for (const auto& f : jc["findings"]) EXPECT_NE(f["what"], "turning") << coman.out;
  // The same robot with the knee's effort limit removed and a right knee too weak to carry it.
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("comand_check_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::ifstream in(strider.parent_path() / "strider.urdf");
  std::string urdf{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  const auto knee = urdf.find("effort=\"110\"", urdf.find("name=\"l_knee\""));
  ASSERT_NE(knee, std::string::npos);
  urdf.replace(knee, 12, "effort=\"0\"");
  const auto other_knee = urdf.find("effort=\"110\"", urdf.find("name=\"r_knee\""));
  ASSERT_NE(other_knee, std::string::npos);
  urdf.replace(other_knee, 12, "effort=\"20\"");
  std::ofstream(dir / "strider.urdf") << urdf;
  std::ifstream yin(strider);
  std::string yaml{std::istreambuf_iterator<char>(yin), std::istreambuf_iterator<char>()};
  std::ofstream(dir / "robot.yaml") << yaml;
  // Whether its controller file sets walk.max_wz_rad_s or not (here: missing) changes nothing about turning.
  r = run("check " + (dir / "robot.yaml").string());
  EXPECT_NE(r.out.find("error: controller: controller parameter file"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("warning: turning: robot 'strider' cannot turn on its feet"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("max_wz_rad_s"), std::string::npos) << r.out;
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("error: limits: joint 'l_knee': no effort limit"), std::string::npos) << r.out;
  // What a joint without effort usually is in a published URDF (Cassie's passive ankle, its
  // closing rod cut out), and the two ways out.
  EXPECT_NE(r.out.find("a joint without an actuator (a passive joint of a closed linkage that the URDF cuts open) cannot be "
                       "controlled: give its drive's effort limit, or a <mimic> relation to the joint that moves it"),
            std::string::npos) << r.out;
  EXPECT_NE(r.out.find("effort limit must be > 0 (the simulated actuator's torque limit), got 0.000000; a passive joint of "
                       "a closed linkage that the URDF cuts open has no actuator"),
            std::string::npos) << r.out;
  EXPECT_NE(r.out.find("joint 'r_knee': standing on the right leg"), std::string::npos) << r.out;
  std::filesystem::remove_all(dir);
}

// Issue 14, published models: a 5-joint leg without ankle roll (as Unitree H1's) cannot rotate its
// sole about a horizontal axis without moving it; the check says so, per leg, naming the axis. The
// fixture is coman_zoo with its ankle roll joints made fixed. A leg without hip yaw (strider: it
// cannot turn, said under "turning") and a 6-joint leg get no such warning.
TEST_F(ComanModelCli, CheckWarnsOfALegThatCannotRollItsSole) {
  const std::filesystem::path zoo = test::source_dir() / "tests/data/robots/coman_zoo";
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("comand_noroll_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  auto read = [](const std::filesystem::path& file) {
    std::ifstream in(file);
    return std::string{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  };
  std::string urdf = read(zoo / "coman_zoo.urdf");
  for (const std::string joint : {"LAnkLat", "RAnkLat"}) {
    const std::string from = "<joint name=\"" + joint + "\" type=\"revolute\"";
    const auto at = urdf.find(from);
    ASSERT_NE(at, std::string::npos) << joint;
    urdf.replace(at, from.size(), "<joint name=\"" + joint + "\" type=\"fixed\"");
  }
  std::ofstream(dir / "coman_zoo.urdf") << urdf;
  std::string yaml = read(zoo / "robot.yaml");
  for (const std::string side : {"L", "R"}) {
    const std::string leg = side + "AnkLat, ";
    const auto at = yaml.find(leg);
    ASSERT_NE(at, std::string::npos) << leg;
    yaml.erase(at, leg.size());
  }
  yaml.replace(yaml.find("meshes: {paths: [.]}"), 20, "meshes: {paths: [" + zoo.string() + "]}");
  std::ofstream(dir / "robot.yaml") << yaml;
  const Result r = run("check " + (dir / "robot.yaml").string() + " --json");
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  int legs = 0;
  for (const auto& f : j["findings"]) {
    if (f["what"] != "legs") continue;
    ++legs;
    const std::string m = f["message"].get<std::string>();
    EXPECT_EQ(f["severity"], "warning");
    EXPECT_NE(m.find(legs == 1 ? "the left leg (LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkSag) cannot rotate its sole about the horizontal axis (1.00, "
                               : "the right leg (RHipSag, RHipLat, RHipYaw, RKneeSag, RAnkSag) cannot rotate its sole about the horizontal axis (1.00, "),
              std::string::npos) << m;
    EXPECT_NE(m.find("in single support the pelvis' tilt about that axis is tied to where the leg puts the body"), std::string::npos) << m;
  }
  EXPECT_EQ(legs, 2) << r.out;
  std::filesystem::remove_all(dir);
  for (const std::filesystem::path& ok : {zoo / "robot.yaml", test::source_dir() / "tests/data/robots/strider/robot.yaml"}) {
    const Result c = run("check " + ok.string() + " --json");
    ASSERT_EQ(c.status, 0) << c.out;
    for (const auto& f : nlohmann::json::parse(c.out)["findings"]) EXPECT_NE(f["what"], "legs") << ok << c.out;
  }
}

TEST_F(ComanModelCli, DynamicsEqualsLibrary) {
  const Robot robot = load_robot(robot_yaml());
  const Model& m = robot.model;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::VectorXd q(m.nq());
  Eigen::VectorXd v(m.nv());
  for (int k = 0; k < m.nq(); ++k) q(k) = u(rng);
  q.segment<4>(3).normalize();
  for (int k = 0; k < m.nv(); ++k) v(k) = u(rng);
  const Result r = run("dynamics --robot " + robot_yaml().string() + " --q " + join(q) + " --v " + join(v) + " --frames l_sole,imu_link");
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  Data data(m);
  ASSERT_EQ(compute_all_terms(m, data, q, v), DynamicsStatus::ok);
  double worst = 0.0;
  for (int a = 0; a < m.nv(); ++a) {
    worst = std::max(worst, std::abs(j["M"][a][a].get<double>() - data.mass_matrix()(a, a)));
    for (int b = 0; b < m.nv(); ++b) worst = std::max(worst, std::abs(j["M"][a][b].get<double>() - data.mass_matrix()(a, b)));
    worst = std::max(worst, std::abs(j["h"][a].get<double>() - data.nonlinear_effects()(a)));
    worst = std::max(worst, std::abs(j["g"][a].get<double>() - data.generalized_gravity()(a)));
  }
  Matrix6X jac(6, m.nv());
  ASSERT_EQ(frame_jacobian(m, data, m.frame_id("l_sole"), ReferenceFrame::local_world_aligned, jac), DynamicsStatus::ok);
  for (int r6 = 0; r6 < 6; ++r6)
    for (int c = 0; c < m.nv(); ++c)
      worst = std::max(worst, std::abs(j["frames"]["l_sole"]["jacobian_local_world_aligned"][r6][c].get<double>() - jac(r6, c)));
  for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(j["com"][k].get<double>() - data.com()(k)));
  EXPECT_LT(worst, 1e-14);  // same computation; only the decimal round trip of q differs
  EXPECT_TRUE(j["frames"].contains("imu_link"));
}

TEST_F(ComanModelCli, BadInputIsRejected) {
  const std::string base = "dynamics --robot " + robot_yaml().string();
  Result r = run(base + " --q 1,2,3");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("q has 3 values; expected nq = "), std::string::npos) << r.out;
  r = run(base + " --frames l_sole,nose");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("unknown frame 'nose'"), std::string::npos) << r.out;
  const Robot robot = load_robot(robot_yaml());
  Eigen::VectorXd q = robot.indices.nominal_q;
  q.segment<4>(3) << 0, 0, 0, 2;
  r = run(base + " --q " + join(q));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("has norm 2"), std::string::npos) << r.out;
  r = run(base + " --normalize --q " + join(q));
  EXPECT_EQ(r.status, 0) << r.out;
  r = run("dynamics " + (test::source_dir() / "tests" / "data" / "urdf" / "two_roots.urdf").string());
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("two_roots.urdf"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace comand::control
