// coman-sim (daemon/tools/coman_sim.cpp) as a program: bad configurations exit 1 with a message
// naming the file, key and value; a SocketCAN failure names the interface; where vcan0..4 exist
// (natively or in the VM test) it boots, reports ready and stops cleanly on SIGTERM, and a
// RobotHardware master in this process boots all drives and runs two seconds of paced cycles.
#include <gtest/gtest.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/bus_transports.hpp"
#include "hal/robot_hardware.hpp"
#include "hal/socketcan.hpp"
#include "tests/support/paths.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;

fs::path program() {
  return comand::test::binary_dir() / "bin/coman-sim";
}

#define REQUIRE_PROGRAM()                                                   \
  do {                                                                      \
    if (!fs::exists(program())) GTEST_SKIP() << "not built: " << program(); \
  } while (false)

struct Outcome {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

// coman-sim as a child process; its stdout and stderr are collected through a pipe.
class Child {
 public:
  explicit Child(const std::vector<std::string>& args) {
    int pipe_fd[2];
    if (::pipe(pipe_fd) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, pipe_fd[1], STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&fa, pipe_fd[1], STDERR_FILENO);
    posix_spawn_file_actions_addclose(&fa, pipe_fd[0]);
    std::vector<std::string> full{program().string()};
    full.insert(full.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& a : full) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int rc = ::posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    ::close(pipe_fd[1]);
    if (rc != 0) {
      ::close(pipe_fd[0]);
      pid_ = -1;
      return;
    }
    fd_ = pipe_fd[0];
  }
  ~Child() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      (void)finish(std::chrono::seconds(5));
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  // Reads output until `text` appears (true), the child closes its output or the timeout passes.
  bool wait_for(const std::string& text, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (output_.find(text) == std::string::npos) {
      if (std::chrono::steady_clock::now() > deadline || !read_some(100)) return false;
    }
    return true;
  }
  // Reads until the child closes its output, then reaps it; SIGKILL after the timeout.
  Outcome finish(std::chrono::milliseconds timeout) {
    Outcome r;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    bool killed = false;
    while (fd_ >= 0 && read_some(100)) {
      if (std::chrono::steady_clock::now() > deadline) {
        ::kill(pid_, SIGKILL);
        killed = true;
        break;
      }
    }
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    int status = 0;
    if (pid_ > 0) ::waitpid(pid_, &status, 0);
    pid_ = -1;
    r.output = output_;
    if (killed) r.output += "\n[test: killed after timeout]";
    if (!killed && WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
    return r;
  }
  void signal(int sig) const {
    if (pid_ > 0) ::kill(pid_, sig);
  }
  [[nodiscard]] bool started() const { return pid_ > 0; }
  [[nodiscard]] const std::string& output() const { return output_; }

 private:
  // False once the pipe is closed (EOF).
  bool read_some(int timeout_ms) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) <= 0) return true;
    char buf[4096];
    const ssize_t n = ::read(fd_, buf, sizeof(buf));
    if (n <= 0) return false;
    output_.append(buf, static_cast<std::size_t>(n));
    return true;
  }
  pid_t pid_ = -1;
  int fd_ = -1;
  std::string output_;
};

// Runs coman-sim to completion; if sigterm_on is non-empty, sends SIGTERM once that text appears.
Outcome run(const std::vector<std::string>& args, const std::string& sigterm_on = "",
            std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
  Child c(args);
  if (!c.started()) return {};
  if (!sigterm_on.empty() && c.wait_for(sigterm_on, timeout)) c.signal(SIGTERM);
  return c.finish(timeout);
}

fs::path write_config(const std::string& name, const std::string& text) {
  const fs::path p = fs::path(::testing::TempDir()) / ("coman_sim_cli_" + name + ".yaml");
  std::ofstream(p) << text;
  return p;
}

std::string scenario_path() {
  return (comand::test::source_dir() / "config/scenarios/stand_flat.yaml").string();
}
std::string plan_path() {
  return (comand::test::source_dir() / "config/hal/coman_sim.yaml").string();
}
std::string good_keys() {
  return "scenario: " + scenario_path() + "\nbus_plan: " + plan_path() + "\n";
}

// The shipped config/sim/coman_sim.yaml (the classic plan, vcan0..15) on the CAN FD option
// instead (coman_sim.yaml, vcan0..4): the ComanSimVcan tests test the process pair, not the plan,
// and the FD plan's ~3x fewer frames per cycle keep their time in a TCG VM in bounds (the classic
// plan walks over kernel vcan in daemon_hil_vcan_vm).
fs::path shipped_config_on_the_fd_plan() {
  std::ifstream in(comand::test::source_dir() / "config/sim/coman_sim.yaml");
  std::string t{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  auto set_line = [&t](const std::string& key, const std::string& value) {
    const std::size_t at = t.find("\n" + key + ": ");
    if (at == std::string::npos) throw std::runtime_error("config/sim/coman_sim.yaml: no line '" + key + ": '");
    t.replace(at + 1, t.find('\n', at + 1) - at - 1, key + ": " + value);
  };
  set_line("scenario", scenario_path());
  set_line("bus_plan", plan_path());
  set_line("interfaces", "{legs_a: vcan0, legs_b: vcan1, legs_c: vcan2, legs_d: vcan3, upper: vcan4}");
  return write_config("shipped_on_fd", t);
}

bool have_plan_interfaces(const std::string& plan_file = plan_path()) {
  if (!comand::hal::SocketCanTransport::kernel_supports_can()) return false;
  const comand::hal::BusPlan plan = comand::hal::load_bus_plan(plan_file);
  for (const auto& b : plan.buses)
    if (if_nametoindex(b.interface.c_str()) == 0) return false;
  return true;
}

TEST(ComanSimCli, MissingConfigFileExitsOneNamingIt) {
  REQUIRE_PROGRAM();
  const Outcome r = run({"--config", "/nonexistent/coman_sim.yaml"});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("/nonexistent/coman_sim.yaml"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("not found"), std::string::npos) << r.output;
}

TEST(ComanSimCli, UnknownKeyExitsOneNamingFileAndKey) {
  REQUIRE_PROGRAM();
  const fs::path cfg = write_config("unknown_key", good_keys() + "bogus_key: 3\n");
  const Outcome r = run({"--config", cfg.string()});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(cfg.string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("'bogus_key'"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("unknown key"), std::string::npos) << r.output;
}

TEST(ComanSimCli, WrongTypesExitOneNamingKeyAndValue) {
  REQUIRE_PROGRAM();
  struct Case {
    std::string text, key, value;
  };
  const std::vector<Case> cases = {
      {good_keys() + "status_period_s: fast\n", "status_period_s", "'fast'"},
      {good_keys() + "log_level: loud\n", "log_level", "'loud'"},
      {good_keys() + "interfaces: [vcan0]\n", "interfaces", "a list"},
      {good_keys() + "hold_until_enabled: maybe\n", "hold_until_enabled", "'maybe'"},
      {good_keys() + "hold_release_delay_s: -1\n", "hold_release_delay_s", "'-1'"},
      {good_keys() + "hold_release_delay_s: [1]\n", "hold_release_delay_s", "a list"},
      {good_keys() + "free_run_after_s: -0.1\n", "free_run_after_s", "'-0.1'"},
      {good_keys() + "free_run_after_s: fast\n", "free_run_after_s", "'fast'"},
      {"scenario: [a, b]\nbus_plan: " + plan_path() + "\n", "scenario", "a list"},
      {"scenario: " + scenario_path() + "\n", "bus_plan", "missing"},
  };
  int i = 0;
  for (const Case& c : cases) {
    const fs::path cfg = write_config("type_" + std::to_string(i++), c.text);
    const Outcome r = run({"--config", cfg.string()});
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_NE(r.output.find(cfg.string()), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("'" + c.key + "'"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(c.value), std::string::npos) << r.output;
  }
}

TEST(ComanSimCli, MissingReferencedFileAndUnknownBusAreNamed) {
  REQUIRE_PROGRAM();
  {
    const fs::path cfg = write_config(
        "missing_scenario", "scenario: no_such_scenario.yaml\nbus_plan: " + plan_path() + "\n");
    const Outcome r = run({"--config", cfg.string()});
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_NE(r.output.find("no_such_scenario.yaml"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("not found"), std::string::npos) << r.output;
  }
  {
    const fs::path cfg = write_config("unknown_bus", good_keys() + "interfaces: {legs_z: vcan9}\n");
    const Outcome r = run({"--config", cfg.string()});
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_NE(r.output.find("'legs_z'"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("legs_a"), std::string::npos) << r.output;  // the buses that exist
  }
  {
    const Outcome r = run({"--bus-plan", plan_path()});
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_NE(r.output.find("--scenario"), std::string::npos) << r.output;
  }
}

// Runs everywhere: without AF_CAN socket() fails; with it, the interface nocan7 does not exist.
TEST(ComanSimCli, DefaultConfigPrintsBusLoadsThenNamesTheInterfaceItCannotOpen) {
  REQUIRE_PROGRAM();
  const Outcome r =
      run({"--config", (comand::test::source_dir() / "config/sim/coman_sim.yaml").string(),
           "--interface", "leg_01=nocan7"});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("bus leg_01 (nocan7, classic 1000/1000 kbit/s"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("bus imu (vcan15"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("'nocan7'"), std::string::npos) << r.output;  // the interface that failed
  if (!comand::hal::SocketCanTransport::kernel_supports_can()) {
    EXPECT_NE(r.output.find("socket(AF_CAN"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("no CAN support"), std::string::npos) << r.output;
  } else {
    EXPECT_NE(r.output.find("if_nametoindex"), std::string::npos) << r.output;
  }
  EXPECT_EQ(r.output.find("coman-sim ready"), std::string::npos) << r.output;
}

TEST(ComanSimCli, BootsReportsReadyAndStopsOnSigterm) {
  REQUIRE_PROGRAM();
  if (!have_plan_interfaces((comand::test::source_dir() / "config/hal/coman_classic.yaml").string()))
    GTEST_SKIP() << "no vcan0..15 here (see ctest sim_vcan_vm)";
  const Outcome r =
      run({"--config", (comand::test::source_dir() / "config/sim/coman_sim.yaml").string()},
          "coman-sim ready");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(
                "coman-sim ready: 23 drives + IMU on 16 buses (vcan0, vcan1, vcan2, vcan3, vcan4, vcan5, vcan6, vcan7, "
                "vcan8, vcan9, vcan10, vcan11, vcan12, vcan13, vcan14, vcan15)"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("SIGTERM received"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("coman-sim stopped"), std::string::npos) << r.output;
}

// The HIL setup of DESIGN.md §7: coman-sim and a RobotHardware master as separate processes over
// kernel vcan, the master paced by absolute 1 ms deadlines. Asserts behaviour, not timing.
TEST(ComanSimVcan, RobotHardwareMasterBootsAndRunsTheSimulatorForTwoSeconds) {
  REQUIRE_PROGRAM();
  if (!have_plan_interfaces()) GTEST_SKIP() << "no vcan0..4 here (see ctest sim_vcan_vm)";
  Child sim({"--config", shipped_config_on_the_fd_plan().string(), "--log-level", "info"});
  ASSERT_TRUE(sim.started());
  ASSERT_TRUE(sim.wait_for("coman-sim ready", std::chrono::seconds(120))) << sim.output();

  comand::hal::BusPlan plan = comand::hal::load_bus_plan(plan_path());
  // The master writes these to the drives (0x1017, 0x1400:5): a shared test machine or a TCG VM
  // stalls for tens of ms, so the robot's deadlines would fire spuriously (as in
  // test_hal_realtime).
  plan.rpdo_timeout_ms = 2000;
  plan.heartbeat_producer_ms = 500;
  plan.heartbeat_timeout_ms = 5000;
  plan.master_heartbeat_timeout_ms = 5000;  // the drives' watch on the master (0x1016): same reason
  plan.boot_timeout_ms = 10000;
  plan.sdo_timeout_ms = 1000;
  auto master_sock = comand::hal::open_socketcan_buses(plan);
  comand::hal::RobotHardwareOptions o;
  o.read_timeout_ns = 500'000'000;
  o.activation_max_cycles = 5000;
  o.wait_hook = [] { std::this_thread::sleep_for(std::chrono::milliseconds(1)); };
  comand::hal::RobotHardware hw(plan, comand::hal::raw(master_sock), o);
  hw.configure();
  hw.activate();
  comand::hal::HardwareState s = hw.make_state();
  const std::size_t n = plan.joints.size();
  std::vector<double> tau(n, 0.0), q0(n, 0.0), q_hold(n, 0.0);
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  const int cycles = 2000;
  const int kTorqueFrom = 1000;
  std::uint64_t sync_at_torque = 0;
  int ok = 0;
  double first_accel_norm = 0.0, first_quat_norm = 0.0;
  for (int c = 0; c < cycles; ++c) {
    next.tv_nsec += 1'000'000;
    if (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
    (void)hw.sync();
    if (c == kTorqueFrom) sync_at_torque = hw.cycle();
    if (hw.read(s) == comand::hal::CycleStatus::kOk) ++ok;
    if (c == 0) {
      for (std::size_t j = 0; j < n; ++j) q0[j] = s.position_rad[j];
      const auto& a = s.imu_acceleration_m_s2;
      const auto& q = s.imu_orientation_wxyz;
      first_accel_norm = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
      first_quat_norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    }
    // The shipped config holds the robot on the gantry (hold_until_enabled): zero torque until
    // cycle kTorqueFrom keeps the physics frozen; from then on hold the posture with a stiff PD
    // (enough to exercise the torque path, not to balance) plus a 2 N m bias, which releases the
    // hold hold_release_delay_s (0.5 s) later. (The PD target is taken once every joint has been
    // fresh: the 250 Hz upper-body joints are not in cycle 0.)
    if (c == kTorqueFrom - 1) q_hold.assign(s.position_rad.begin(), s.position_rad.end());
    for (std::size_t j = 0; j < n; ++j)
      tau[j] = c < kTorqueFrom ? 0.0
                               : 60.0 * (q_hold[j] - s.position_rad[j]) - 1.0 * s.velocity_rad_s[j] + 2.0;
    (void)hw.write(tau);
  }
  hw.deactivate();
  const std::uint64_t syncs = hw.cycle();
  std::this_thread::sleep_for(std::chrono::seconds(1));  // let the simulator drain its queues
  sim.signal(SIGTERM);
  const Outcome r = sim.finish(std::chrono::seconds(30));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ok, cycles);
  EXPECT_EQ(hw.event_count(comand::hal::HalEventKind::kTpdoMissed), 0U);
  EXPECT_EQ(hw.event_count(comand::hal::HalEventKind::kDriveFault), 0U);
  EXPECT_EQ(hw.event_count(comand::hal::HalEventKind::kHeartbeatTimeout), 0U);
  EXPECT_TRUE(s.imu_valid);
  // The Bullet world is behind the bus: the IMU reads gravity (robot starting at rest) and a unit
  // quaternion; the knees start bent (nominal posture), not at zero.
  EXPECT_GT(first_accel_norm, 5.0);  // 9.81 at rest; the limp activation cycles let it sag a little
  EXPECT_LT(first_accel_norm, 15.0);
  EXPECT_NEAR(first_quat_norm, 1.0, 1e-3);
  const std::size_t knee = 3;  // LKneeSag in plan order
  ASSERT_EQ(plan.joints[knee].name, "LKneeSag");
  EXPECT_GT(std::abs(q0[knee]), 0.05);
  // One physics step per SYNC the master sent.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.output, m, std::regex("coman-sim stopped: [^\\n]*"))) << r.output;
  std::printf("master: %d of %d cycles ok, %llu SYNCs; %s\n", ok, cycles,
              static_cast<unsigned long long>(syncs), m[0].str().c_str());
  ASSERT_TRUE(std::regex_search(r.output, m,
                                std::regex("coman-sim stopped: [0-9]+ frames, ([0-9]+) physics steps")))
      << r.output;
  EXPECT_EQ(std::stoull(m[1].str()), syncs) << r.output;
  EXPECT_NE(r.output.find("in fault 0"), std::string::npos) << r.output;
  // The hold: released 0.5 s of SYNCs after the first non-zero torque (a SYNC or two of RPDO
  // latency), and the world advanced only from then on.
  ASSERT_TRUE(std::regex_search(r.output, m, std::regex("hold released after ([0-9]+) SYNC periods")))
      << r.output;
  const auto released = static_cast<double>(std::stoull(m[1].str()));
  // SYNCs of the activation count too: measured at the cycle that first sent the torque.
  const auto first_torque_sync = static_cast<double>(sync_at_torque);
  EXPECT_GE(released, first_torque_sync + 500.0) << r.output;
  EXPECT_LE(released, first_torque_sync + 505.0) << r.output;
  ASSERT_TRUE(std::regex_search(r.output, m,
                                std::regex("coman-sim stopped: [^\\n]*physics steps \\(([0-9.]+) s simulated\\)")))
      << r.output;
  EXPECT_NEAR(std::stod(m[1].str()), (static_cast<double>(syncs) - released) * 1e-3, 2e-3) << r.output;
}

// SIGUSR2 hangs the robot on the gantry again: the physics stops at the next SYNC, stays frozen
// while the master keeps commanding torque (no new arming yet), and is released only after the
// master has let go (zero torque on every joint) and armed again, hold_release_delay_s later.
TEST(ComanSimVcan, Sigusr2HoldsTheRobotAgainUntilTheMasterArmsAnew) {
  REQUIRE_PROGRAM();
  if (!have_plan_interfaces()) GTEST_SKIP() << "no vcan0..4 here (see ctest sim_vcan_vm)";
  Child sim({"--config", shipped_config_on_the_fd_plan().string(), "--log-level", "info"});
  ASSERT_TRUE(sim.started());
  ASSERT_TRUE(sim.wait_for("coman-sim ready", std::chrono::seconds(120))) << sim.output();

  comand::hal::BusPlan plan = comand::hal::load_bus_plan(plan_path());
  // As in the test above (a shared machine or a TCG VM stalls for tens of ms).
  plan.rpdo_timeout_ms = 2000;
  plan.heartbeat_producer_ms = 500;
  plan.heartbeat_timeout_ms = 5000;
  plan.master_heartbeat_timeout_ms = 5000;
  plan.boot_timeout_ms = 10000;
  plan.sdo_timeout_ms = 1000;
  auto master_sock = comand::hal::open_socketcan_buses(plan);
  comand::hal::RobotHardwareOptions o;
  o.read_timeout_ns = 500'000'000;
  o.activation_max_cycles = 5000;
  o.wait_hook = [] { std::this_thread::sleep_for(std::chrono::milliseconds(1)); };
  comand::hal::RobotHardware hw(plan, comand::hal::raw(master_sock), o);
  hw.configure();
  hw.activate();
  comand::hal::HardwareState s = hw.make_state();
  const std::size_t n = plan.joints.size();
  std::vector<double> tau(n, 0.0), q_hold(n, 0.0);
  // Phases (cycles): zero torque, torque (first release), SIGUSR2 with the torque kept on, zero
  // torque (the master lets go), torque again (second release), end.
  constexpr int kTorque1 = 1000, kRehold = 2000, kLetGo = 3000, kTorque2 = 3200, kEnd = 4200;
  std::uint64_t sync_rehold = 0, sync_let_go = 0, sync_torque2 = 0;
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (int c = 0; c < kEnd; ++c) {
    next.tv_nsec += 1'000'000;
    if (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
    (void)hw.sync();
    if (c == kRehold) {
      sync_rehold = hw.cycle();
      sim.signal(SIGUSR2);
    }
    if (c == kLetGo) sync_let_go = hw.cycle();
    if (c == kTorque2) sync_torque2 = hw.cycle();
    (void)hw.read(s);
    if (c == kTorque1 - 1) q_hold.assign(s.position_rad.begin(), s.position_rad.end());
    const bool torque = (c >= kTorque1 && c < kLetGo) || c >= kTorque2;
    for (std::size_t j = 0; j < n; ++j)
      tau[j] = torque ? 60.0 * (q_hold[j] - s.position_rad[j]) - 1.0 * s.velocity_rad_s[j] + 2.0
                      : 0.0;
    (void)hw.write(tau);
  }
  hw.deactivate();
  const std::uint64_t syncs = hw.cycle();
  std::this_thread::sleep_for(std::chrono::seconds(1));  // let the simulator drain its queues
  sim.signal(SIGTERM);
  const Outcome r = sim.finish(std::chrono::seconds(30));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("in fault 0"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("SIGUSR2 received"), std::string::npos) << r.output;

  std::vector<double> released;
  const std::regex rel("hold released after ([0-9]+) SYNC periods\n");
  for (auto it = std::sregex_iterator(r.output.begin(), r.output.end(), rel);
       it != std::sregex_iterator(); ++it)
    released.push_back(std::stod((*it)[1].str()));
  ASSERT_EQ(released.size(), 2U) << r.output;  // once after each arming, never while torque stayed on
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.output, m, std::regex("hold engaged again at SYNC ([0-9]+)")))
      << r.output;
  const auto engaged = std::stod(m[1].str());
  // The main thread takes the signal within its 200 ms wait; the hold engages at the next physics
  // step, which can be that of the SYNC sent just before the signal (a step is counted when the
  // cycle's frames are all in, seen: SYNC 2016 for a signal after the master's SYNC 2017).
  EXPECT_GE(engaged, static_cast<double>(sync_rehold) - 1.0) << r.output;
  EXPECT_LT(engaged, static_cast<double>(sync_let_go)) << r.output;
  EXPECT_GT(released[1], static_cast<double>(sync_let_go)) << r.output;
  // Released hold_release_delay_s (500 SYNCs) after the new arming's first torque, not before.
  EXPECT_GE(released[1], static_cast<double>(sync_torque2) + 500.0) << r.output;
  EXPECT_LE(released[1], static_cast<double>(sync_torque2) + 505.0) << r.output;
  // The world advanced only while not held: from the first release to the re-hold, and from the
  // second release to the end.
  ASSERT_TRUE(std::regex_search(
      r.output, m, std::regex("coman-sim stopped: [^\\n]*physics steps \\(([0-9.]+) s simulated\\)")))
      << r.output;
  const double stepped = (engaged - released[0]) + (static_cast<double>(syncs) - released[1]);
  EXPECT_NEAR(std::stod(m[1].str()), stepped * 1e-3, 3e-3) << r.output;
  EXPECT_NE(r.output.find("SIGUSR2 holds: 1;"), std::string::npos) << r.output;
}

}  // namespace
