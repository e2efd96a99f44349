// The daemon runtime (daemon/runtime.*) in lockstep on the in-process simulator: HAL boot, arming,
// standing, walking, supervisor faults injected through the emulated drives (drive fault, silenced
// node), QP failures, deadline misses, estop and re-arm, gains at run time, zero allocations per
// RT cycle, determinism, configuration errors.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "control/params.hpp"
#include "daemon/runtime.hpp"
#include "hal/cia402.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/emulated_node.hpp"
#include "sim/world.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/runtime_fixture.hpp"

namespace comand::daemon {
namespace {

namespace fs = std::filesystem;
using namespace comand::daemon::test;  // NOLINT: the shared runtime fixture

TEST(Runtime, BootsArmsAndStands) {
  Runtime rt(sim_config(), lockstep());
  EXPECT_EQ(rt.supervisor().state(), S::kInit);
  rt.boot();
  EXPECT_EQ(rt.supervisor().state(), S::kReady);
  EXPECT_TRUE(rt.simulation_frozen());
  const sim::GroundTruth t0 = truth(rt);
  arm(rt);
  EXPECT_FALSE(rt.simulation_frozen());  // the virtual gantry released once standing
  run_until(rt, [] { return false; }, 3000);
  const sim::GroundTruth t1 = truth(rt);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);
  // The controller stands (and walks) with its CoM com_height_offset_m below the nominal posture on
  // purpose (the base drops further: the legs' own mass lowers less than the CoM).
  EXPECT_NEAR(t1.com_m[2], t0.com_m[2] + rt.params().com_height_offset_m, 0.015);
  EXPECT_LT(std::hypot(t1.com_m[0] - t0.com_m[0], t1.com_m[1] - t0.com_m[1]), 0.03);
  const RuntimeStatus s = rt.status();
  EXPECT_EQ(s.state, S::kStanding);
  EXPECT_EQ(s.qp_failures, 0u);
  EXPECT_EQ(s.hal_incomplete_cycles, 0u);
  EXPECT_EQ(s.controller_status, control::ControllerStatus::kOk);
  EXPECT_GT(rt.service(), 0u);  // transitions were logged
}

TEST(Runtime, WalksAndStopsOnRequest) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const sim::GroundTruth t0 = truth(rt);
  ASSERT_FALSE(rt.request_walk({0.2, 0.0, 0.0}));
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), S::kWalking);
  run_until(rt, [] { return false; }, 8000);
  const sim::GroundTruth t1 = truth(rt);
  EXPECT_EQ(rt.supervisor().state(), S::kWalking) << to_string(rt.supervisor().last_fault());
  EXPECT_GT(t1.com_m[0] - t0.com_m[0], 0.8);  // 8 s at 0.2 m/s, start included
  EXPECT_GT(rt.status().steps, 10);
  ASSERT_FALSE(rt.request_stop());
  const int n = run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 6000);
  EXPECT_LT(n, 6000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);
}

TEST(Runtime, WalkRequestsAreValidated) {
  Runtime rt(sim_config(false), lockstep());
  rt.boot();
  rt.cycle();
  auto r = rt.request_walk({0.1, 0.0, 0.0});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "wrong_state");
  EXPECT_NE(r->message.find("ready"), std::string::npos) << r->message;
  r = rt.request_walk({5.0, 0.0, 0.0});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "invalid_argument");
  EXPECT_NE(r->message.find("vx"), std::string::npos);
  r = rt.request_walk({0.0, std::nan(""), 0.0});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "invalid_argument");
  // The limits are controller parameters (walk.max_*): lowered, a command within the default
  // 0.6 m/s is refused, naming the new limit.
  ASSERT_FALSE(rt.set_params({{"walk.max_vx_m_s", 0.15}, {"walk.max_wz_rad_s", 0.2}}));
  r = rt.request_walk({0.2, 0.0, 0.0});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "invalid_argument");
  EXPECT_NE(r->message.find("0.15"), std::string::npos) << r->message;
  r = rt.request_walk({0.1, 0.0, 0.3});
  ASSERT_TRUE(r);
  EXPECT_NE(r->message.find("wz"), std::string::npos) << r->message;
  r = rt.request_reset();
  EXPECT_FALSE(r);
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  r = rt.request_reset();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "wrong_state");
}

// robot.yaml `controller:` names the robot's own parameter file: the daemon starts with it when
// its configuration gives no controller_params (which would take precedence).
TEST(Runtime, RobotYamlControllerKeyNamesTheRobotsParameterFile) {
  const fs::path dir = fs::temp_directory_path() / ("comand_robot_params_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ifstream in(comand::test::source_dir() / "config/robots/coman/robot.yaml");
  std::string yaml{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  const auto urdf = yaml.find("urdf: coman.urdf");
  ASSERT_NE(urdf, std::string::npos);
  yaml.replace(urdf, 16, "urdf: " + (comand::test::source_dir() / "config/robots/coman/coman.urdf").string() +
                             "\ncontroller: own_gains.yaml");
  std::ofstream(dir / "robot.yaml") << yaml;
  std::ofstream(dir / "own_gains.yaml") << "walk: {max_vx_m_s: 0.25}\nwbc.w_sigma: 1234\n";
  DaemonConfig c = sim_config();
  c.robot = dir / "robot.yaml";
  c.controller_params.clear();
  {
    Runtime rt(c, lockstep());
    EXPECT_DOUBLE_EQ(rt.params().walk.max_vx_m_s, 0.25);
    EXPECT_DOUBLE_EQ(rt.params().wbc.w_sigma, 1234.0);
  }
  c.controller_params = comand::test::source_dir() / "config/controller/coman.yaml";
  {
    Runtime rt(c, lockstep());
    EXPECT_DOUBLE_EQ(rt.params().walk.max_vx_m_s, control::ControllerConfig{}.walk.max_vx_m_s);
  }
  fs::remove_all(dir);
}

// A fault appears on the bus in cycle k: the same cycle already commands damping torques.
void expect_damping_in_event_cycle(Runtime& rt, hal::HalEventKind kind, int max_cycles,
                                   FaultCause cause) {
  const std::uint64_t before = rt.hardware().event_count(kind);
  int n = 0;
  while (n < max_cycles && rt.hardware().event_count(kind) == before) {
    ASSERT_NE(rt.supervisor().state(), S::kDamping) << "damped before the event";
    rt.cycle();
    ++n;
  }
  ASSERT_GT(rt.hardware().event_count(kind), before) << hal::to_string(kind) << " never came";
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), cause) << to_string(rt.supervisor().last_fault());
  const double lim = rt.config().damping.max_torque_nm;
  for (const double t : rt.commanded_torque()) EXPECT_LE(std::abs(t), lim + 1e-12);
}

TEST(Runtime, DriveFaultDampsWithinOneCycle) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  run_until(rt, [] { return false; }, 200);
  rt.drives()->drive(3).inject_fault(0x2310);  // over-current on a knee
  expect_damping_in_event_cycle(rt, hal::HalEventKind::kDriveFault, 10, FaultCause::kDriveFault);
}

TEST(Runtime, SilencedNodeDampsWhenDeclaredLost) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  rt.drives()->drive(7).faults.silent = true;
  expect_damping_in_event_cycle(rt, hal::HalEventKind::kNodeLost, 100, FaultCause::kNodeLost);
}

TEST(Runtime, QpFailureStreakDampsExactlyAtTheLimit) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const int limit = rt.config().supervisor.qp_failure_streak;
  rt.inject_qp_failures(limit - 1);
  run_until(rt, [] { return false; }, limit + 5);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);  // a shorter streak is survived
  EXPECT_EQ(rt.status().qp_failures, static_cast<std::uint64_t>(limit - 1));
  rt.inject_qp_failures(limit);
  for (int i = 1; i < limit; ++i) {
    rt.cycle();
    EXPECT_EQ(rt.supervisor().state(), S::kStanding);
  }
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kQpFailureStreak);
  expect_damping_torques_applied(rt, {});
  expect_reset_recovers_to_standing(rt);
}

TEST(Runtime, DeadlineMissStreakDamps) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const int limit = rt.config().supervisor.deadline_miss_streak;
  for (int i = 1; i < limit; ++i) rt.cycle(2'000'000, true);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);
  rt.cycle(2'000'000, true);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kDeadlineMisses);
  expect_damping_torques_applied(rt, {});
  expect_reset_recovers_to_standing(rt);
}

TEST(Runtime, EstopQuickStopsAndResetRearms) {
  Runtime rt(sim_config(false), lockstep());
  rt.boot();
  run_until(rt, [] { return false; }, 20);
  ASSERT_EQ(rt.supervisor().state(), S::kReady);
  ASSERT_FALSE(rt.request_estop());
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), S::kEstop);
  run_until(rt, [] { return false; }, 20);
  int disabled = 0;
  for (std::size_t j = 0; j < rt.drives()->drive_count(); ++j) {
    disabled += rt.drives()->drive(j).state() != hal::cia402::State::kOperationEnabled ? 1 : 0;
  }
  EXPECT_EQ(disabled, static_cast<int>(rt.drives()->drive_count()));  // every drive quick-stopped
  EXPECT_EQ(rt.supervisor().state(), S::kEstop);
  for (std::size_t j = 0; j < rt.drives()->drive_count(); ++j) {
    EXPECT_EQ(rt.commanded_torque()[j], 0.0) << j;
    EXPECT_EQ(rt.drives()->drive(j).applied_torque_nm(), 0.0) << j;
  }
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);
}

TEST(Runtime, DriveFaultIsResetOnRequestThenRearms) {
  Runtime rt(sim_config(false), lockstep());
  rt.boot();
  run_until(rt, [] { return false; }, 10);
  rt.drives()->drive(0).inject_fault(0x4310);  // over-temperature
  run_until(rt, [&] { return rt.supervisor().state() == S::kDamping; }, 20);
  ASSERT_EQ(rt.supervisor().state(), S::kDamping);
  run_until(rt, [] { return false; }, 50);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);  // latched
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);
  EXPECT_EQ(rt.drives()->drive(0).state(), hal::cia402::State::kOperationEnabled);
}

// A joint whose first TPDOs are late must not be read as angle 0 when arming (found in the HIL
// VM run: the controller was reset from zeros and damped on tilt one cycle later).
TEST(Runtime, ArmsOnlyOnceEveryJointHasReported) {
  Runtime rt(sim_config(false), lockstep());
  rt.boot();
  rt.drives()->drive(5).faults.drop_tpdos = 3;
  ASSERT_FALSE(rt.request_reset());
  for (int i = 0; i < 3; ++i) {
    rt.cycle();
    EXPECT_EQ(rt.supervisor().state(), S::kReady) << "cycle " << i;
  }
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding) << to_string(rt.supervisor().last_fault());
}

TEST(Runtime, GainsApplyAtRunTimeAllOrNone) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  // Live parameter while standing.
  EXPECT_FALSE(rt.set_params({{"wbc.w_sigma", 2500.0}, {"gait.swing_clearance_m", 0.05}}));
  rt.cycle();
  EXPECT_EQ(rt.controller().config().wbc.w_sigma, 2500.0);
  EXPECT_EQ(rt.controller().config().gait.swing_clearance_m, 0.05);
  EXPECT_EQ(rt.params().wbc.w_sigma, 2500.0);
  // Out of bounds: nothing changes.
  auto r = rt.set_params({{"wbc.w_sigma", 10.0}, {"wbc.upper_kp", -5.0}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "invalid_argument");
  EXPECT_NE(r->message.find("wbc.upper_kp"), std::string::npos);
  EXPECT_EQ(rt.params().wbc.w_sigma, 2500.0);
  // Footstep MPC parameters need the controller disarmed.
  const int horizon = rt.params().gait.mpc.horizon;
  r = rt.set_params({{"gait.mpc.horizon", 3.0}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "wrong_state");
  EXPECT_EQ(rt.params().gait.mpc.horizon, horizon);
  EXPECT_EQ(rt.controller().config().gait.mpc.horizon, horizon);
  ASSERT_FALSE(rt.request_estop());
  rt.cycle();
  ASSERT_EQ(rt.supervisor().state(), S::kEstop);
  EXPECT_FALSE(rt.set_params({{"gait.mpc.horizon", 3.0}}));
  EXPECT_EQ(rt.controller().config().gait.mpc.horizon, 3);
}

TEST(Runtime, GainsSaveAndLoadRoundTrip) {
  const fs::path dir = fs::temp_directory_path() / ("comand_gains_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  ASSERT_FALSE(rt.set_params({{"wbc.w_sigma", 3000.0}, {"gait.com_kd.z", 25.0}}));
  const fs::path saved = rt.save_params(dir / "gains.yaml");
  EXPECT_EQ(saved, dir / "gains.yaml");
  const control::ControllerConfig back =
      control::load_controller_params(saved, control::ControllerConfig{});
  EXPECT_EQ(back.wbc.w_sigma, 3000.0);
  EXPECT_EQ(back.gait.com_kd.z(), 25.0);
  // Change, then load the saved file back.
  ASSERT_FALSE(rt.set_params({{"wbc.w_sigma", 100.0}}));
  EXPECT_FALSE(rt.load_params(saved));
  rt.cycle();
  EXPECT_EQ(rt.controller().config().wbc.w_sigma, 3000.0);
  // A bad file changes nothing and names file and key.
  std::ofstream(dir / "bad.yaml") << "wbc: {w_sigma: 3}\ngait: {swing_kp: {q: 1}}\n";
  const auto r = rt.load_params(dir / "bad.yaml");
  ASSERT_TRUE(r);
  EXPECT_NE(r->message.find("bad.yaml"), std::string::npos) << r->message;
  EXPECT_NE(r->message.find("gait.swing_kp.q"), std::string::npos) << r->message;
  EXPECT_EQ(rt.params().wbc.w_sigma, 3000.0);
  // Saving into a missing directory fails cleanly and leaves nothing behind.
  EXPECT_THROW((void)rt.save_params(dir / "missing" / "gains.yaml"), std::runtime_error);
  fs::remove_all(dir);
}

// control/params merges a map given twice ("wbc:" twice with different entries) silently; every
// file the daemon loads controller parameters from refuses it with file, line and key.
TEST(Runtime, ControllerParameterFilesRefuseDuplicateKeys) {
  const fs::path dir = fs::temp_directory_path() / ("comand_dup_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path dup = dir / "dup.yaml";
  std::ofstream(dup) << "wbc: {w_sigma: 3000}\ngait: {com_kd: {z: 25}}\nwbc: {qp_max_iterations: 40}\n";
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const double before = rt.params().wbc.w_sigma;
  const auto r = rt.load_params(dup);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "invalid_argument");
  EXPECT_NE(r->message.find("dup.yaml:3:1: key 'wbc' is given twice"), std::string::npos) << r->message;
  EXPECT_EQ(rt.params().wbc.w_sigma, before);  // nothing applied
  // As the daemon configuration's controller_params: refused at load time.
  const fs::path cfg = dir / "comand.yaml";
  std::ifstream in(comand::test::source_dir() / "config/comand/sim.yaml");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const fs::path cdir = comand::test::source_dir() / "config/comand";
  for (const char* key : {"robot: ", "bus_plan: ", "  scenario: "}) {
    const auto at = text.find(key) + std::string(key).size();
    text.insert(at, cdir.string() + "/");
  }
  text.replace(text.find("../controller/coman.yaml"), std::string("../controller/coman.yaml").size(), dup.string());
  text.replace(text.find("[../controller]"), std::string("[../controller]").size(), "[" + dir.string() + "]");
  std::ofstream(cfg) << text;
  try {
    (void)load_daemon_config(cfg);
    ADD_FAILURE() << "accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("dup.yaml:3:1: key 'wbc' is given twice"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)load_controller_params_strict(dup, control::ControllerConfig{}), std::runtime_error);
  fs::remove_all(dir);
}

TEST(Runtime, RtCycleAllocatesNothing) {
  DaemonConfig c = sim_config();
  c.telemetry.enabled = true;
  c.telemetry.directory = fs::temp_directory_path() / ("comand_tel_" + std::to_string(::getpid()));
  RuntimeOptions o = lockstep();
  o.telemetry = true;
  Runtime rt(c, o);
  arm(rt);
  run_until(rt, [] { return false; }, 200);
  ASSERT_FALSE(rt.request_walk({0.2, 0.0, 0.1}));
  std::size_t allocations = 0;
  for (int i = 0; i < 3000; ++i) {
    comand::test::AllocationCounter counter;
    rt.cycle();
    allocations += counter.count();
    if (i == 1500) {
      ASSERT_FALSE(rt.set_params({{"wbc.w_sigma", 1500.0}}));  // applied inside the next cycle
    }
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(rt.supervisor().state(), S::kWalking);
  EXPECT_EQ(rt.controller().config().wbc.w_sigma, 1500.0);
  fs::remove_all(c.telemetry.directory);
}

TEST(Runtime, DeterministicInLockstep) {
  auto run = [] {
    Runtime rt(sim_config(), lockstep());
    rt.boot();
    run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
    (void)rt.request_walk({0.2, 0.05, 0.2});
    std::vector<double> trace;
    for (int i = 0; i < 3000; ++i) {
      rt.cycle();
      if (i % 100 == 0) {
        const sim::GroundTruth t = truth(rt);
        trace.insert(trace.end(), {t.com_m[0], t.com_m[1], t.com_m[2], t.base.rotation[2]});
      }
    }
    return trace;
  };
  EXPECT_EQ(run(), run());
}

fs::path write_temp(const std::string& name, const std::string& text) {
  const fs::path p = fs::temp_directory_path() / (std::to_string(::getpid()) + "_" + name);
  std::ofstream(p) << text;
  return p;
}

std::string construct_error(const DaemonConfig& c) {
  try {
    Runtime rt(c, lockstep());
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(Runtime, ConfigurationErrorsNameWhatIsWrong) {
  std::ifstream in(comand::test::source_dir() / "config/hal/coman_sim.yaml");
  const std::string plan((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // A bus plan joint the robot does not have.
  std::string bad = plan;
  bad.replace(bad.find("LHipYaw"), 7, "LHipYow");
  DaemonConfig c = sim_config();
  c.bus_plan = write_temp("unknown_joint.yaml", bad);
  std::string msg = construct_error(c);
  EXPECT_NE(msg.find("joint 'LHipYow' is not a joint of the robot"), std::string::npos) << msg;
  // Over budget: the 12-node upper bus at full rate.
  std::string over = plan;
  for (std::size_t p = over.find("rate_divider: 4"); p != std::string::npos; p = over.find("rate_divider: 4"))
    over.replace(p, 15, "rate_divider: 1");
  c.bus_plan = write_temp("over_budget.yaml", over);
  msg = construct_error(c);
  EXPECT_NE(msg.find("exceeds 100 %"), std::string::npos) << msg;
  EXPECT_NE(msg.find("upper"), std::string::npos) << msg;
  // Period mismatch with the bus plan.
  c = sim_config();
  c.period_s = 0.002;
  msg = construct_error(c);
  EXPECT_NE(msg.find("period_s"), std::string::npos) << msg;
  // Interface override for a bus the plan does not have.
  c = sim_config();
  c.interfaces["legs_z"] = "can9";
  msg = construct_error(c);
  EXPECT_NE(msg.find("interfaces.legs_z"), std::string::npos) << msg;
}

}  // namespace
}  // namespace comand::daemon
