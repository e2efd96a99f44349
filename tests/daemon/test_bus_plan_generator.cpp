// The bus plan generated from a robot description (daemon/bus_plan_generator.*) when a daemon
// configuration names none: every joint but the mimic joints driven with its URDF torque limit, the IMU present, bus
// loads within the limit; a joint without an effort limit is refused naming it.
#include "daemon/bus_plan_generator.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <set>
#include <string>

#include "tests/support/paths.hpp"

namespace comand::daemon {
namespace {

namespace fs = std::filesystem;

fs::path robots() { return test::source_dir() / "tests/data/robots"; }

TEST(BusPlanGenerator, EveryJointGetsADriveWithItsUrdfTorqueLimit) {
  for (const char* name : {"coman_big", "strider", "coman_published", "coman_knee"}) {
    const control::Robot robot = control::load_robot(robots() / name / "robot.yaml");
    const hal::BusPlan plan = generate_bus_plan(robot, 1000.0);
    EXPECT_NE(plan.source.find("generated from"), std::string::npos) << plan.source;
    EXPECT_NE(plan.source.find(std::string(name) + "/robot.yaml"), std::string::npos) << plan.source;
    // Every joint but the mimic joints (strider's elbows and gripper mirror: no drive of their own).
    ASSERT_EQ(plan.joints.size(), static_cast<std::size_t>(robot.model.num_joints()) - robot.model.mimic_joints().size()) << name;
    if (std::string(name) == "strider") {
      EXPECT_EQ(robot.model.mimic_joints().size(), 3U);
    }
    if (std::string(name) == "coman_knee") {  // split knees: the lower knee joints are moved by the linkage
      EXPECT_EQ(robot.model.mimic_joints().size(), 2U);
      EXPECT_EQ(plan.joints.size(), 23U);  // 6 + 6 leg drives, 11 upper body
    }
    std::set<int> nodes;
    for (const hal::JointConfig& j : plan.joints) {
      const control::JointInfo& info = robot.model.joint(robot.model.joint_id(j.name));
      EXPECT_FALSE(info.is_mimic()) << name << " " << j.name;
      EXPECT_DOUBLE_EQ(j.max_torque_nm, info.effort_limit) << name << " " << j.name;
      EXPECT_TRUE(nodes.insert(j.node).second) << "node id used twice: " << int(j.node);
    }
    EXPECT_TRUE(plan.imu.present);
    EXPECT_TRUE(nodes.insert(plan.imu.node).second);
    // Leg joints at the full rate, at most kLegJointsPerBus per bus.
    for (const auto& leg : robot.indices.leg_joints) {
      for (int j : leg) {
        for (const hal::JointConfig& c : plan.joints) {
          if (c.name != robot.model.joint(j).name) continue;
          EXPECT_EQ(c.rate_divider, 1) << c.name;
          int on_bus = 0;
          for (const hal::JointConfig& o : plan.joints) on_bus += o.bus == c.bus ? 1 : 0;
          EXPECT_LE(on_bus, kLegJointsPerBus) << c.name;
        }
      }
    }
    for (const hal::BusLoad& load : hal::compute_bus_loads(plan)) EXPECT_LT(load.peak, hal::kBusLoadWarn) << name << " " << load.bus;
  }
}

TEST(BusPlanGenerator, AJointWithoutEffortLimitIsRefusedNamingIt) {
  // The model as a URDF without the knee's effort limit would give (effort_limit 0).
  const fs::path dir = fs::temp_directory_path() / ("comand_busgen_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ifstream in(robots() / "strider/strider.urdf");
  std::string urdf{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  const std::string knee = "name=\"l_knee\" type=\"revolute\"";
  const auto at = urdf.find(knee);
  ASSERT_NE(at, std::string::npos);
  const auto effort = urdf.find("effort=\"110\"", at);
  ASSERT_NE(effort, std::string::npos);
  urdf.replace(effort, 12, "effort=\"0\"");
  std::ofstream(dir / "strider.urdf") << urdf;
  const control::Robot bad = control::load_robot(robots() / "strider/robot.yaml", dir / "strider.urdf");
  try {
    (void)generate_bus_plan(bad, 1000.0);
    ADD_FAILURE() << "a joint without effort limit accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("'l_knee'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("effort limit"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace comand::daemon
