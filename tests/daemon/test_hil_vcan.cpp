// Hardware-in-the-loop over kernel vcan (issue 8): comand and coman-sim as separate processes,
// commanded by comanctl. coman-sim (config/sim/coman_sim.yaml semantics, hold until the master has
// armed) emulates every drive and the IMU on vcan0..4; comand runs config/comand/hil_vcan.yaml.
// The robot stands, walks 10 s of simulated time at 0.2 m/s, stops, with no fault; coman-sim's
// ground truth says it moved forward. A second test SIGKILLs comand mid-walk (the drives fault on
// their own, the robot falls); a third drills faults injected into the running daemon with
// `comanctl fault` (testing.fault_injection in its configuration copy only). Needs vcan0..4
// (natively, or the ctest daemon_hil_vcan_vm runs it inside the qemu VM); skips otherwise.
//
// Deliberate differences of the test's configuration copies from the shipped files, because a
// shared machine or a TCG VM (software-emulated CPU, ~5-20x slower) cannot meet 1 kHz:
//  - supervisor.deadline_miss_streak 100000 (the maximum): every cycle overruns in the VM, which
//    the shipped 50 would rightly turn into damping. Overruns are still counted and reported.
//    For the same reason supervisor.deadline_window_cycles/misses 100000/100000 (the windowed rule
//    as lenient as the streak) and stall_timeout_s 10 (TCG stalls of 150 ms would trip the
//    shipped 0.25 s).
//  - supervisor.shutdown_ramp_s 0: SIGTERM stands the robot, then ramps the torque to zero; with
//    the shipped 1 s the released robot sinks before coman-sim reports where it is.
//  - read_timeout_us 100000 (the maximum): coman-sim answers a SYNC after its physics step, which
//    takes milliseconds under TCG on a loaded host (cycles of 35 ms, stalls of 150 ms measured);
//    the shipped 600 us would make nearly every cycle incomplete.
//  - tpdo_miss_limit 100 in the bus plan copy: 5 incomplete cycles in a row (a 0.5 s VM stall)
//    would declare nodes lost, a fault.
//  - --no-realtime (see below), and
//  - auto_arm false, armed by `comanctl reset` after 200 cycles: the runtime arms on the first
//    cycle in which every drive is Operation Enabled and not lost, but its HardwareState holds
//    positions only from cycles in which a node's TPDOs arrived; when the first RT cycle is
//    incomplete (a VM stall) the controller is reset from zero joint angles and the supervisor
//    damps on tilt at once (seen in the VM; reported, daemon/runtime.cpp is not this test's).
//  - bus plan copy with rpdo_timeout_ms 2000, heartbeat_producer_ms 500, heartbeat_timeout_ms
//    5000, master_heartbeat_timeout_ms 5000, boot_timeout_ms 10000, sdo_timeout_ms 1000: these
//    deadlines are wall-clock (the master
//    writes them to the drives by SDO at boot); a VM stall of tens of ms would trip them.
// Simulated time is counted in control cycles: coman-sim steps physics once per SYNC, so comand's
// status cycle/time_s is the simulated time (sim_time_s is only filled by the in-process backend).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <net/if.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <memory>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon/control_client.hpp"
#include "hal/bus_plan.hpp"
#include "tests/daemon/hil_capture.hpp"
#include "hal/can_frame.hpp"
#include "hal/socketcan.hpp"
#include "tests/support/paths.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

constexpr double kWalkSeconds = 10.0;  // simulated (the opt-in long walk)
constexpr double kShortWalkSeconds = 2.0;  // simulated (the walk CI runs, see walk_and_capture)
constexpr double kWalkVx = 0.2;        // m/s
constexpr double kArmRampS = 0.5;      // hil_vcan.yaml supervisor.arm_ramp_s = coman-sim hold delay
// Liveness bound: the test fails if comand's cycle counter does not advance for this long (wall
// time). Not a speed limit: a stalled loop is a hang, however slow the machine.
constexpr auto kStall = 120s;
// Simulated-time bound of each step of the fault drills (a reaction that has not come by then
// will not come; detection takes at most tpdo_miss_limit = 100 cycles of the plan copy).
constexpr double kDrillBoundS = 5.0;

fs::path bin(const char* name) { return comand::test::binary_dir() / "bin" / name; }

std::string read(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void replace_once(std::string& text, const std::string& from, const std::string& to) {
  const std::size_t p = text.find(from);
  if (p == std::string::npos) throw std::runtime_error("config copy: '" + from + "' not found");
  text.replace(p, from.size(), to);
}

// Replaces the value of a top-level `key: value` line.
void set_line(std::string& text, const std::string& key, const std::string& value) {
  std::smatch m;
  const std::regex re("(^|\n)" + key + ": [^\n]*");
  if (!std::regex_search(text, m, re)) throw std::runtime_error("config copy: no key " + key);
  text.replace(static_cast<std::size_t>(m.position(0)), static_cast<std::size_t>(m.length(0)),
               m[1].str() + key + ": " + value);
}

bool have_vcan(const fs::path& plan_file) {
  if (!comand::hal::SocketCanTransport::kernel_supports_can()) return false;
  const comand::hal::BusPlan plan = comand::hal::load_bus_plan(plan_file);
  for (const auto& b : plan.buses)
    if (if_nametoindex(b.interface.c_str()) == 0) return false;
  return true;
}

// Every node's heartbeat as the buses carry it (its NMT state byte), read by the test on its own
// sockets: what the drives say about themselves, independent of comand and coman-sim's logs.
class HeartbeatWatch {
 public:
  explicit HeartbeatWatch(const comand::hal::BusPlan& plan) {
    for (const auto& b : plan.buses) {
      comand::hal::SocketCanOptions o;
      o.interface = b.interface;
      o.fd = b.fd();
      auto t = std::make_unique<comand::hal::SocketCanTransport>(o);
      const comand::hal::CanFilter heartbeats{0x700, 0x780, false};
      if (t->set_filters(std::span(&heartbeats, 1)) != comand::hal::CanStatus::kOk)
        throw std::runtime_error(b.interface + ": heartbeat filter refused");
      buses_.push_back(std::move(t));
    }
    for (const auto& j : plan.joints) nodes_.push_back({j.bus, j.node, j.name});
    if (plan.imu.present) nodes_.push_back({plan.imu.bus, plan.imu.node, plan.imu.name});
    last_.resize(buses_.size());
    for (auto& l : last_) l.fill(-1);
  }
  // Reads what arrived; true when the latest heartbeat of every node of the plan says `nmt`.
  bool all_in(std::uint8_t nmt) {
    comand::hal::CanFrame f;
    for (std::size_t b = 0; b < buses_.size(); ++b) {
      while (buses_[b]->receive(f, std::chrono::nanoseconds(0)) == comand::hal::CanStatus::kOk) {
        if (f.len >= 1 && f.id > 0x700 && f.id < 0x780) last_[b][f.id - 0x700] = f.data[0];
      }
    }
    for (const Node& n : nodes_) {
      if (last_[static_cast<std::size_t>(n.bus)][n.node] != nmt) return false;
    }
    return true;
  }
  std::string describe() const {
    std::string out;
    for (const Node& n : nodes_) {
      out += n.name + "=" + std::to_string(last_[static_cast<std::size_t>(n.bus)][n.node]) + " ";
    }
    return out;
  }

 private:
  struct Node {
    int bus;
    std::uint8_t node;
    std::string name;
  };
  std::vector<std::unique_ptr<comand::hal::SocketCanTransport>> buses_;
  std::vector<Node> nodes_;
  std::vector<std::array<int, 128>> last_;  // latest NMT state per node id, -1: none yet
};
constexpr std::uint8_t kNmtPreOperational = 0x7F;

// A child process with stdout and stderr in one file.
class Process {
 public:
  Process(const fs::path& program, const std::vector<std::string>& args, const fs::path& log)
      : log_(log) {
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, log.c_str(),
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, STDOUT_FILENO, STDERR_FILENO);
    std::vector<std::string> full{program.string()};
    full.insert(full.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& a : full) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (::posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  ~Process() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  [[nodiscard]] bool running() {
    if (pid_ <= 0) return false;
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      pid_ = -1;
      exit_code_ = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
      return false;
    }
    return true;
  }
  // Waits for `text` in the log while the process runs.
  bool wait_for(const std::string& text, std::chrono::seconds bound) {
    const auto end = std::chrono::steady_clock::now() + bound;
    while (std::chrono::steady_clock::now() < end) {
      if (log().find(text) != std::string::npos) return true;
      if (!running()) return log().find(text) != std::string::npos;
      std::this_thread::sleep_for(100ms);
    }
    return false;
  }
  // SIGTERM, then the exit code (-1: killed after `bound` or by a signal).
  int terminate(std::chrono::seconds bound) {
    if (pid_ > 0) ::kill(pid_, SIGTERM);
    const auto end = std::chrono::steady_clock::now() + bound;
    while (running() && std::chrono::steady_clock::now() < end) std::this_thread::sleep_for(50ms);
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
      pid_ = -1;
      exit_code_ = -1;
    }
    return exit_code_;
  }
  [[nodiscard]] std::string log() const { return read(log_); }
  // CPU time (user, system) and context switches (voluntary, involuntary) per thread so far, from
  // /proc: where the wall time of a HIL cycle goes (docs/hal.md "HIL").
  [[nodiscard]] std::string cpu_report() const {
    if (pid_ <= 0) return "(not running)";
    std::string out;
    const double tick = static_cast<double>(::sysconf(_SC_CLK_TCK));
    std::error_code ec;
    for (const auto& t : fs::directory_iterator("/proc/" + std::to_string(pid_) + "/task", ec)) {
      const std::string stat = read(t.path() / "stat");
      const std::size_t l = stat.find('('), r = stat.rfind(')');
      if (l == std::string::npos || r == std::string::npos) continue;
      std::istringstream f(stat.substr(r + 2));
      std::vector<std::string> v;
      for (std::string x; f >> x;) v.push_back(x);
      if (v.size() < 13) continue;  // fields 3.. : utime is field 14, stime 15
      const std::string st = read(t.path() / "status");
      auto field = [&](const std::string& key) {
        const std::size_t a = st.find(key + ":");
        return a == std::string::npos ? std::string("?") : std::to_string(std::stoll(st.substr(a + key.size() + 1)));
      };
      char line[256];
      std::snprintf(line, sizeof line, "  %-16s user %7.2f s  sys %7.2f s  ctx switches vol %s invol %s\n",
                    stat.substr(l + 1, r - l - 1).c_str(), std::stod(v[11]) / tick, std::stod(v[12]) / tick,
                    field("voluntary_ctxt_switches").c_str(), field("nonvoluntary_ctxt_switches").c_str());
      out += line;
    }
    return out;
  }
  // SIGKILL now (a crashed daemon), reaped.
  void kill_now() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
  }

 private:
  fs::path log_;
  pid_t pid_ = -1;
  int exit_code_ = -1;
};

struct CtlResult {
  int status = -1;
  std::string out;
};

class HilVcan : public ::testing::Test {
 protected:
  void SetUp() override {
    // The walk runs the default plan, the one hil_vcan.yaml and the robot configuration name
    // (classic CAN, 16 buses: the issue-16 evidence, ~55 ms per cycle under TCG here). The SIGKILL
    // and fault drills test the daemon's reactions, not the plan: they use the CAN FD option
    // (coman_sim.yaml) on vcan0..4 (~3x fewer frames per cycle), which keeps the VM test's time
    // in bounds.
    const std::string test_name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    const bool walk = test_name == "StandWalkTenSecondsAtPointTwoAndStopWithoutFault" ||
                      test_name == "StandWalkTwoSecondsOverClassicCanCaptured";
    const fs::path plan = walk ? comand::test::default_bus_plan()
                              : comand::test::source_dir() / "config/hal/coman_sim.yaml";
    if (!fs::exists(bin("comand")) || !fs::exists(bin("coman-sim")) || !fs::exists(bin("comanctl")))
      GTEST_SKIP() << "comand, coman-sim or comanctl not built under " << bin("");
    if (!have_vcan(plan))
      GTEST_SKIP() << "no vcan interfaces of " << plan << " on this kernel (ctest daemon_hil_vcan_vm runs this in a VM)";
    dir_ = fs::temp_directory_path() / ("comand_hil_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    socket_ = dir_ / "comand.sock";
    const std::string cfg = (comand::test::source_dir() / "config").string();

    std::string p = read(plan);
    set_line(p, "heartbeat_producer_ms", "500");
    set_line(p, "heartbeat_timeout_ms", "5000");
    set_line(p, "master_heartbeat_timeout_ms", "5000");
    set_line(p, "rpdo_timeout_ms", "2000");
    set_line(p, "sdo_timeout_ms", "1000");
    set_line(p, "boot_timeout_ms", "10000");
    set_line(p, "tpdo_miss_limit", "100");
    std::ofstream(dir_ / "bus_plan.yaml") << p;
    std::string interfaces = "{";
    for (const auto& b : comand::hal::load_bus_plan(plan).buses)
      interfaces += (interfaces.size() > 1 ? ", " : "") + b.name + ": " + b.interface;
    interfaces += "}";

    std::ofstream(dir_ / "coman_sim.yaml")
        << "scenario: " << cfg << "/scenarios/stand_flat.yaml\n"
        << "bus_plan: " << (dir_ / "bus_plan.yaml").string() << "\n"
        << "interfaces: " << interfaces << "\n"
        << "log_level: info\nstatus_period_s: 5\n"
        << "hold_until_enabled: true\nhold_release_delay_s: " << kArmRampS << "\n";
    // The same with the physics running on without SYNC (a dead comand lets the robot fall) and
    // a status line every second. 1 s: above the VM's SYNC gaps (150 ms measured).
    std::ofstream(dir_ / "coman_sim_free.yaml")
        << read(dir_ / "coman_sim.yaml") << "free_run_after_s: 1\n";
    {
      std::string t = read(dir_ / "coman_sim_free.yaml");
      set_line(t, "status_period_s", "1");
      std::ofstream(dir_ / "coman_sim_free.yaml") << t;
    }

    std::string c = read(comand::test::source_dir() / "config/comand/hil_vcan.yaml");
    for (std::size_t at = c.find(": ../"); at != std::string::npos; at = c.find(": ../"))
      c.replace(at, 5, ": " + cfg + "/");
    set_line(c, "bus_plan", (dir_ / "bus_plan.yaml").string());
    set_line(c, "interfaces", interfaces);
    set_line(c, "read_timeout_us", "100000");
    replace_once(c, "deadline_miss_streak: 50", "deadline_miss_streak: 100000");
    replace_once(c, "deadline_window_cycles: 1000, deadline_window_misses: 100",
                 "deadline_window_cycles: 100000, deadline_window_misses: 100000");
    replace_once(c, "stall_timeout_s: 0.25", "stall_timeout_s: 10");
    // SIGTERM ramps the torque to zero before disabling the drives (docs/safety-faults.md): the
    // robot then sinks. The test checks where the walk left it, so no ramp here.
    replace_once(c, "shutdown_ramp_s: 1.0", "shutdown_ramp_s: 0");
    // The hold delay above is the shipped arm ramp: coman-sim drops the robot at full torque.
    if (c.find("arm_ramp_s: 0.5") == std::string::npos)
      throw std::runtime_error("hil_vcan.yaml: expected supervisor arm_ramp_s: 0.5");
    replace_once(c, "auto_arm: true", "auto_arm: false");
    // Gains are saved next to controller_params: keep a private copy.
    fs::copy_file(cfg + "/controller/coman.yaml", dir_ / "gains.yaml");
    set_line(c, "controller_params", (dir_ / "gains.yaml").string());
    std::ofstream(dir_ / "comand.yaml") << c;
    // The same with the fault-injection requests (comanctl fault ...) enabled, for the drills.
    std::ofstream(dir_ / "comand_testing.yaml") << c << "testing: {fault_injection: true}\n";
  }
  void TearDown() override {
    comand_.reset();
    sim_.reset();
    if (!dir_.empty() && !HasFailure()) fs::remove_all(dir_);
  }

  CtlResult ctl(const std::string& args) {
    CtlResult r;
    const std::string cmd = bin("comanctl").string() + " --socket " + socket_.string() + " " + args +
                            " 2>&1";
    FILE* f = ::popen(cmd.c_str(), "r");
    if (f == nullptr) return r;
    char buf[4096];
    std::size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) r.out.append(buf, n);
    const int raw = ::pclose(f);
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    return r;
  }
  // comanctl --json status; records every state seen. Null json when comanctl failed.
  // Over one connection of the control protocol (ControlClient, what comanctl uses), not a
  // comanctl process per poll: under TCG those cost 128 s of CPU in a 326 s run, 20 % of the VM.
  nlohmann::json status() {
    if (!client_) client_ = std::make_unique<comand::daemon::ControlClient>(socket_, 10s);
    nlohmann::json j;
    try {
      j = client_->call("status");
    } catch (const std::exception&) {
      return nullptr;  // not up yet, or a timeout: the next poll reconnects
    }
    if (!j.is_object()) return nullptr;
    states_.insert(j.value("state", "?"));
    faults_.insert(j.value("fault", "?"));
    const auto cycle = j.value("cycle", std::uint64_t{0});
    if (cycle != last_cycle_) {
      last_cycle_ = cycle;
      last_progress_ = std::chrono::steady_clock::now();
    }
    return j;
  }
  // Polls status until pred(status) holds; false if comand died, stalled (kStall without a cycle)
  // or reached damping/estop.
  template <class Pred>
  bool poll_until(Pred pred, nlohmann::json& s, const char* what) {
    last_progress_ = std::chrono::steady_clock::now();
    for (;;) {
      s = status();
      if (s.is_object()) {
        if (pred(s)) return true;
        const std::string st = s.value("state", "");
        if ((st == "damping" && !allow_damping_) || st == "estop") {
          ADD_FAILURE() << "while waiting for " << what << ": comand in " << st << " (fault "
                        << s.value("fault", "?") << "): " << s.dump();
          return false;
        }
      }
      if (!comand_->running()) {
        ADD_FAILURE() << "while waiting for " << what << ": comand exited";
        return false;
      }
      if (std::chrono::steady_clock::now() - last_progress_ > kStall) {
        ADD_FAILURE() << "while waiting for " << what << ": comand's cycle counter stalled at "
                      << last_cycle_;
        return false;
      }
      std::this_thread::sleep_for(1s);  // each comanctl costs CPU the VM's processes need
    }
  }
  // Index of a joint in the bus plan (what status reports in hal_fault.joint and arm.joint).
  int joint_index(const std::string& name) const {
    const comand::hal::BusPlan plan = comand::hal::load_bus_plan(dir_ / "bus_plan.yaml");
    for (std::size_t j = 0; j < plan.joints.size(); ++j)
      if (plan.joints[j].name == name) return static_cast<int>(j);
    throw std::runtime_error("no joint " + name + " in the bus plan");
  }
  std::string logs() const {
    return "\n--- comand log ---\n" + (comand_ ? comand_->log() : "") +
           "\n--- coman-sim log ---\n" + (sim_ ? sim_->log() : "");
  }

  // Stand `stand_s`, walk `walk_s` of simulated time at 0.2 m/s, stop, no fault; the --can-log
  // capture exported from the VM with the walk's length (walk_seconds) for the host's tshark
  // check (HilCapture), or checked here when tshark is installed.
  void walk_and_capture(double stand_s, double walk_s, int min_steps);

  fs::path dir_, socket_;
  std::unique_ptr<comand::daemon::ControlClient> client_;
  std::unique_ptr<Process> sim_, comand_;
  std::set<std::string> states_, faults_;
  bool allow_damping_ = false;  // poll_until: damping is expected (fault drills)
  std::uint64_t last_cycle_ = 0;
  std::chrono::steady_clock::time_point last_progress_{};
};

// The CI's classic-CAN walk: the issue-16 evidence in the default suite (2 s of walking, ~5 200
// control cycles; docs/hal.md "HIL" has the wall times).
TEST_F(HilVcan, StandWalkTwoSecondsOverClassicCanCaptured) {
  walk_and_capture(0.5, kShortWalkSeconds, 2);
}

// The long walk (opt-in: -DCOMAND_HIL_CLASSIC_WALK_TEST=ON).
TEST_F(HilVcan, StandWalkTenSecondsAtPointTwoAndStopWithoutFault) {
  walk_and_capture(1.0, kWalkSeconds, 15);
}

void HilVcan::walk_and_capture(double stand_s, double walk_s, int min_steps) {
  // The 250 Hz drives of the classic plan get an RPDO every 4th cycle: at 200 ms per cycle under
  // TCG on a loaded host plus a stall, 2 s passed between two of them (EMCY 0x8250 seen in the VM).
  // This test faults nothing on purpose; the deadline stays 2 s for the SIGKILL test.
  {
    std::string p = read(dir_ / "bus_plan.yaml");
    set_line(p, "rpdo_timeout_ms", "10000");
    std::ofstream(dir_ / "bus_plan.yaml") << p;
  }
  sim_ = std::make_unique<Process>(bin("coman-sim"),
                                   std::vector<std::string>{"--config", (dir_ / "coman_sim.yaml").string()},
                                   dir_ / "coman_sim.log");
  ASSERT_TRUE(sim_->wait_for("coman-sim ready", 300s)) << logs();

  // Every frame comand sends or receives, in candump -L format: decoded by tshark below (natively)
  // or on the host after the VM (COMAND_VM_EXPORT, test HilCapture).
  std::vector<std::string> args{"--config",        (dir_ / "comand.yaml").string(),
                                "--socket",        socket_.string(),
                                "--telemetry-dir", (dir_ / "telemetry").string(),
                                "--can-log",       (dir_ / "can.log").string()};
  // Normal scheduling even as root (the VM runs as root): this test asserts behaviour, not
  // timing, and a SCHED_FIFO 80 comand on an emulated CPU preempts coman-sim at every frame it
  // waits for, which slows the pair down and starves the test's comanctl calls.
  args.emplace_back("--no-realtime");
  const auto comand_start = std::chrono::steady_clock::now();
  comand_ = std::make_unique<Process>(bin("comand"), args, dir_ / "comand.log");
  ASSERT_TRUE(comand_->wait_for("comand: running", 300s)) << logs();

  // Arm once every node has delivered data (see the header), then stand: torque ramp while
  // coman-sim holds the robot, released at full torque.
  nlohmann::json s;
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("cycle", 0) >= 200; }, s,
                         "200 cycles"))
      << logs();
  ASSERT_EQ(s.value("state", ""), "ready") << s.dump() << logs();
  std::printf("HIL: arming at cycle %llu, %llu incomplete cycles so far\n",
              s.value("cycle", 0ULL), s["counters"].value("hal_incomplete_cycles", 0ULL));
  CtlResult r = ctl("reset");
  ASSERT_EQ(r.status, 0) << r.out << logs();
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("state", "") == "standing"; },
                         s, "standing"))
      << logs();
  const double t_standing = s.value("time_s", 0.0);
  // Stand before walking (the hold is released at the end of the ramp).
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) { return j.value("time_s", 0.0) >= t_standing + stand_s; },
                         s, "standing"))
      << logs();
  ASSERT_EQ(s.value("state", ""), "standing") << s.dump() << logs();

  // Walk walk_s of simulated time at 0.2 m/s.
  r = ctl("walk --vx " + std::to_string(kWalkVx));
  ASSERT_EQ(r.status, 0) << r.out << logs();
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("state", "") == "walking"; }, s,
                         "walking"))
      << logs();
  const double t_walk = s.value("time_s", 0.0);
  const int steps_walk = s["gait"].value("steps", 0);
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) { return j.value("time_s", 0.0) >= t_walk + walk_s; },
                         s, "the walk"))
      << logs();
  EXPECT_EQ(s.value("state", ""), "walking") << s.dump();
  EXPECT_NEAR(s["command"].value("vx", 0.0), kWalkVx, 1e-9) << s.dump();
  const int steps = s["gait"].value("steps", 0) - steps_walk;
  EXPECT_GT(steps, min_steps) << s.dump();

  // Stop: the gait finishes its step and stands.
  r = ctl("stop");
  ASSERT_EQ(r.status, 0) << r.out << logs();
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("state", "") == "standing"; },
                         s, "standing after stop"))
      << logs();
  const nlohmann::json final_status = s;

  // No fault at any time.
  EXPECT_EQ(states_.count("damping"), 0U) << logs();
  EXPECT_EQ(states_.count("estop"), 0U) << logs();
  EXPECT_EQ(faults_, (std::set<std::string>{"none"})) << logs();

  // Both stop cleanly on SIGTERM. comand's last frames put every node into NMT pre-operational
  // (after disabling the drives); coman-sim is stopped only once every node's heartbeat says so,
  // i.e. it has taken every frame comand sent.
  std::printf("HIL: CPU per thread after cycle %llu (%.0f s wall since comand started):\ncomand\n%scoman-sim\n%s",
              final_status.value("cycle", 0ULL),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - comand_start).count(),
              comand_->cpu_report().c_str(), sim_->cpu_report().c_str());
  {
    rusage ru{};
    ::getrusage(RUSAGE_CHILDREN, &ru);  // the comanctl calls so far (reaped), with their shells
    rusage self{};
    ::getrusage(RUSAGE_SELF, &self);
    std::printf("HIL: comanctl calls user %.2f s sys %.2f s; this test process user %.2f s sys %.2f s\n",
                static_cast<double>(ru.ru_utime.tv_sec) + 1e-6 * static_cast<double>(ru.ru_utime.tv_usec),
                static_cast<double>(ru.ru_stime.tv_sec) + 1e-6 * static_cast<double>(ru.ru_stime.tv_usec),
                static_cast<double>(self.ru_utime.tv_sec) + 1e-6 * static_cast<double>(self.ru_utime.tv_usec),
                static_cast<double>(self.ru_stime.tv_sec) + 1e-6 * static_cast<double>(self.ru_stime.tv_usec));
  }
  HeartbeatWatch heartbeats(comand::hal::load_bus_plan(dir_ / "bus_plan.yaml"));
  const int comand_rc = comand_->terminate(120s);
  const auto hb_from = std::chrono::steady_clock::now();
  bool pre_op = false;
  while (!(pre_op = heartbeats.all_in(kNmtPreOperational)) && sim_->running() &&
         std::chrono::steady_clock::now() - hb_from < kStall) {
    std::this_thread::sleep_for(100ms);  // the heartbeats come every 500 ms (the plan copy)
  }
  EXPECT_TRUE(pre_op) << "heartbeats after comand's exit: " << heartbeats.describe() << logs();
  const int sim_rc = sim_->terminate(120s);
  const std::string sim_log = sim_->log();
  const std::string comand_log = comand_->log();
  EXPECT_EQ(comand_rc, 0) << logs();
  EXPECT_EQ(sim_rc, 0) << logs();
  EXPECT_EQ(comand_log.find("-> damping"), std::string::npos) << comand_log;
  EXPECT_NE(comand_log.find("supervisor: arming -> standing"), std::string::npos) << comand_log;

  // coman-sim's side: released by the hold, no drive in fault, the robot went forward and is up.
  EXPECT_NE(sim_log.find("in fault 0"), std::string::npos) << sim_log;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(sim_log, m, std::regex("hold released after ([0-9]+) SYNC periods")))
      << sim_log;
  ASSERT_TRUE(std::regex_search(
      sim_log, m,
      std::regex("base moved dx (-?[0-9.]+) m, dy (-?[0-9.]+) m, from \\(([-0-9.]+), ([-0-9.]+), "
                 "([-0-9.]+)\\) to \\(([-0-9.]+), ([-0-9.]+), ([-0-9.]+)\\)")))
      << sim_log;
  const double dx = std::stod(m[1].str());
  const double z0 = std::stod(m[5].str());
  const double z1 = std::stod(m[8].str());
  // 0.2 m/s for walk_s is commanded; the gait starts and stops within that, so at least half.
  EXPECT_GT(dx, 0.5 * kWalkVx * walk_s) << sim_log;
  EXPECT_GT(z1, z0 - 0.1) << "the pelvis dropped: the robot fell\n" << sim_log;
  std::smatch g;
  ASSERT_TRUE(std::regex_search(sim_log, g, std::regex("coman-sim ground truth: [^\n]*"))) << sim_log;
  std::smatch st;
  ASSERT_TRUE(std::regex_search(sim_log, st, std::regex("coman-sim stopped: [^\n]*"))) << sim_log;
  std::printf("HIL: %d steps in %.1f s of walking; final status: cycle %llu, time_s %.3f, overruns "
              "%llu, hal_incomplete_cycles %llu, qp_failures %llu, timing_us %s\n%s\n%s\n",
              steps, walk_s, final_status.value("cycle", 0ULL), final_status.value("time_s", 0.0),
              final_status["counters"].value("overruns", 0ULL),
              final_status["counters"].value("hal_incomplete_cycles", 0ULL),
              final_status["counters"].value("qp_failures", 0ULL),
              final_status["timing_us"].dump().c_str(), st[0].str().c_str(), g[0].str().c_str());

  // The capture of the whole run (boot, stand, walk, stop, shutdown).
  ASSERT_GT(fs::file_size(dir_ / "can.log"), 0U);
  if (const char* ex = std::getenv("COMAND_VM_EXPORT"); ex != nullptr && *ex != '\0') {
    fs::copy_file(dir_ / "can.log", fs::path(ex) / "can.log", fs::copy_options::overwrite_existing);
    fs::copy_file(dir_ / "bus_plan.yaml", fs::path(ex) / "bus_plan.yaml", fs::copy_options::overwrite_existing);
    std::ofstream(fs::path(ex) / "walk_seconds") << walk_s << "\n";
    std::printf("HIL: capture exported (%ju bytes) for the host's tshark check\n",
                static_cast<std::uintmax_t>(fs::file_size(dir_ / "can.log")));
  }
  if (comand::test::have_tshark()) comand::test::check_hil_capture(dir_ / "can.log", dir_ / "bus_plan.yaml", walk_s);
}

// The capture of the walk above, exported from the VM (ctest daemon_hil_vcan_vm,
// tests/daemon/hil_vcan_vm.sh) and decoded here on the host by Debian's tshark.
TEST(HilCapture, TheWalkOverClassicCanDecodesAsCanopenAtThePlannedRates) {
  const char* d = std::getenv("COMAND_HIL_CAPTURE_DIR");
  if (d == nullptr || *d == '\0') GTEST_SKIP() << "COMAND_HIL_CAPTURE_DIR not set (tests/daemon/hil_vcan_vm.sh sets it)";
  if (!comand::test::have_tshark()) GTEST_SKIP() << "tshark not installed (scripts/install-deps.sh)";
  const fs::path dir(d);
  ASSERT_TRUE(fs::exists(dir / "can.log")) << dir;
  double walk_s = 0;
  ASSERT_TRUE(static_cast<bool>(std::ifstream(dir / "walk_seconds") >> walk_s)) << dir / "walk_seconds";
  comand::test::check_hil_capture(dir / "can.log", dir / "bus_plan.yaml", walk_s);
}

// comand is killed (SIGKILL) mid-walk: every drive ends in Fault (RPDO deadline, master
// heartbeat) with zero torque, and coman-sim, keeping real time without SYNC, lets the robot fall.
TEST_F(HilVcan, KilledMidWalkTheDrivesFaultAndTheRobotFalls) {
  sim_ = std::make_unique<Process>(bin("coman-sim"),
                                   std::vector<std::string>{"--config", (dir_ / "coman_sim_free.yaml").string()},
                                   dir_ / "coman_sim.log");
  ASSERT_TRUE(sim_->wait_for("coman-sim ready", 300s)) << logs();
  comand_ = std::make_unique<Process>(
      bin("comand"),
      std::vector<std::string>{"--config", (dir_ / "comand.yaml").string(), "--socket", socket_.string(),
                               "--telemetry-dir", (dir_ / "telemetry").string(), "--no-realtime"},
      dir_ / "comand.log");
  ASSERT_TRUE(comand_->wait_for("comand: running", 300s)) << logs();
  nlohmann::json s;
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("cycle", 0) >= 200; }, s, "200 cycles"))
      << logs();
  ASSERT_EQ(ctl("reset").status, 0) << logs();
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("state", "") == "standing"; }, s,
                         "standing"))
      << logs();
  const double t_standing = s.value("time_s", 0.0);
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) { return j.value("time_s", 0.0) >= t_standing + 1.0; },
                         s, "one second of standing"))
      << logs();
  ASSERT_EQ(ctl("walk --vx " + std::to_string(kWalkVx)).status, 0) << logs();
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("state", "") == "walking"; }, s,
                         "walking"))
      << logs();
  const double t_walk = s.value("time_s", 0.0);
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) { return j.value("time_s", 0.0) >= t_walk + 2.0; }, s,
                         "2 s of walking"))
      << logs();
  ASSERT_EQ(s.value("state", ""), "walking") << s.dump() << logs();

  comand_->kill_now();
  // coman-sim's status lines: the base height, once a second, now advancing without SYNC.
  const std::regex base_re("base at \\(([-0-9.]+), ([-0-9.]+), ([-0-9.]+)\\) m");
  auto last_base_z = [&] {
    const std::string log = sim_->log();
    double z = 1e9;
    for (std::sregex_iterator it(log.begin(), log.end(), base_re), end; it != end; ++it) {
      z = std::stod((*it)[3].str());
    }
    return z;
  };
  const std::regex sim_time_re("\\(([0-9.]+) s simulated\\)");
  auto last_sim_time = [&] {
    const std::string log = sim_->log();
    double t = -1.0;
    for (std::sregex_iterator it(log.begin(), log.end(), sim_time_re), end; it != end; ++it) {
      t = std::stod((*it)[1].str());
    }
    return t;
  };
  const double z_walking = last_base_z();
  bool fell = false;
  double fall_sim_time = 0.0;
  // Until the robot has fallen and coman-sim's free-running world has advanced 3 s more (past the
  // drives' 2 s RPDO deadline and the master-heartbeat timeout), so that the drives' state at the
  // stop line is the settled one, whichever of fall and fault comes first.
  for (int i = 0; i < 600 && sim_->running(); ++i) {  // bound: 10 min of a slow VM
    if (!fell && last_base_z() < 0.25) {
      fell = true;
      fall_sim_time = last_sim_time();
    }
    if (fell && last_sim_time() >= fall_sim_time + 3.0) break;
    std::this_thread::sleep_for(1s);
  }
  const int sim_rc = sim_->terminate(120s);
  const std::string sim_log = sim_->log();
  EXPECT_EQ(sim_rc, 0) << sim_log;
  EXPECT_TRUE(fell) << "base z " << last_base_z() << " (walking: " << z_walking << ")\n" << sim_log;
  // Every drive in Fault (the RPDO deadline of the test's plan copy, 2 s) and so zero torque.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(sim_log, m, std::regex("drives enabled ([0-9]+), in fault ([0-9]+)"))) << sim_log;
  EXPECT_EQ(m[1].str(), "0") << sim_log;
  EXPECT_EQ(m[2].str(), "23") << sim_log;
  std::printf("HIL kill: base z %.3f while walking, %.3f at the end; %s\n", z_walking, last_base_z(),
              m[0].str().c_str());
}

// Fault drills over SocketCAN with the daemon's fault-injection requests (docs/safety.md "Fault
// injection"; comand with testing.fault_injection, the rest as above). From standing, an injected
// drive fault damps the robot at once with cause drive_fault naming the joint, and `reset` (whose
// fault-reset edge ends the injected fault) starts the arming again; a silenced node is reported
// lost with its joint, a reset waits naming it as what blocks the arming, and after `fault clear`
// the HAL fault is gone. Physical standing after the re-arm is not asserted: coman-sim does not
// catch the robot once it damps (docs/safety.md "Limits"), so it may damp again on tilt.
TEST_F(HilVcan, InjectedDriveFaultAndSilencedNodeAreDampedAndResetWaitsForTheCause) {
  sim_ = std::make_unique<Process>(bin("coman-sim"),
                                   std::vector<std::string>{"--config", (dir_ / "coman_sim.yaml").string()},
                                   dir_ / "coman_sim.log");
  ASSERT_TRUE(sim_->wait_for("coman-sim ready", 300s)) << logs();
  comand_ = std::make_unique<Process>(
      bin("comand"),
      std::vector<std::string>{"--config", (dir_ / "comand_testing.yaml").string(), "--socket", socket_.string(),
                               "--telemetry-dir", (dir_ / "telemetry").string(), "--no-realtime"},
      dir_ / "comand.log");
  ASSERT_TRUE(comand_->wait_for("comand: running", 300s)) << logs();
  nlohmann::json s;
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("cycle", 0) >= 200; }, s, "200 cycles"))
      << logs();
  ASSERT_TRUE(s.contains("testing")) << s.dump();
  EXPECT_EQ(s["testing"].value("injected_faults", -1), 0) << s.dump();
  ASSERT_EQ(ctl("reset").status, 0) << logs();
  ASSERT_TRUE(poll_until([](const nlohmann::json& j) { return j.value("state", "") == "standing"; }, s,
                         "standing"))
      << logs();
  auto injected = [](const nlohmann::json& j) {
    return j.value("testing", nlohmann::json::object()).value("injected_faults", -1);
  };
  auto arm = [](const nlohmann::json& j) { return j.value("arm", nlohmann::json::object()); };
  auto hal_joint = [](const nlohmann::json& j) {
    return j.value("hal_fault", nlohmann::json::object()).value("joint", -99);
  };
  auto log_count = [&](const std::string& text) {
    const std::string log = comand_->log();
    int n = 0;
    for (std::size_t at = log.find(text); at != std::string::npos; at = log.find(text, at + 1)) ++n;
    return n;
  };
  allow_damping_ = true;  // every drill below damps the robot

  // 1. The right knee's drive reports Fault (statusword and EMCY, as the HAL sees them).
  double t0 = s.value("time_s", 0.0);
  CtlResult r = ctl("fault drive-fault RKneeSag");
  ASSERT_EQ(r.status, 0) << r.out << logs();
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) {
                           return j.value("state", "") == "damping" || j.value("time_s", 0.0) > t0 + kDrillBoundS;
                         },
                         s, "damping after the drive fault"))
      << logs();
  ASSERT_EQ(s.value("state", ""), "damping") << s.dump();
  EXPECT_EQ(s.value("fault", ""), "drive_fault") << s.dump();
  EXPECT_EQ(hal_joint(s), joint_index("RKneeSag")) << s.dump();
  EXPECT_EQ(injected(s), 1) << s.dump();
  EXPECT_EQ(log_count("supervisor: damping -> arming"), 0) << logs();
  // The reset's fault-reset edge ends the drive's fault; the supervisor arms again.
  r = ctl("reset");
  ASSERT_EQ(r.status, 0) << r.out << logs();
  t0 = s.value("time_s", 0.0);
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) {
                           return (injected(j) == 0 && log_count("supervisor: damping -> arming") >= 1) ||
                                  arm(j).value("refused", false) || j.value("time_s", 0.0) > t0 + kDrillBoundS;
                         },
                         s, "the re-arming after the reset"))
      << logs();
  EXPECT_EQ(injected(s), 0) << s.dump();
  EXPECT_EQ(log_count("supervisor: damping -> arming"), 1) << logs();
  EXPECT_FALSE(arm(s).value("refused", true)) << s.dump();

  // 2. The left hip's node falls silent (no TPDO, heartbeat or EMCY reaches the master): lost,
  // after tpdo_miss_limit cycles without its TPDOs or its heartbeat timeout, whichever is first.
  r = ctl("fault silence LHipSag");
  ASSERT_EQ(r.status, 0) << r.out << logs();
  t0 = s.value("time_s", 0.0);
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) {
                           return (j.value("state", "") == "damping" && hal_joint(j) == joint_index("LHipSag")) ||
                                  j.value("time_s", 0.0) > t0 + kDrillBoundS;
                         },
                         s, "the silent node to be lost"))
      << logs();
  ASSERT_EQ(s.value("state", ""), "damping") << s.dump();
  ASSERT_EQ(hal_joint(s), joint_index("LHipSag")) << s.dump();
  const std::string lost = s.value("hal_fault", nlohmann::json::object()).value("cause", "");
  EXPECT_TRUE(lost == "node_lost" || lost == "heartbeat_timeout") << s.dump();
  EXPECT_EQ(injected(s), 1) << s.dump();
  // A reset now waits for the node: the arming is blocked by the HAL fault of that joint.
  r = ctl("reset");
  ASSERT_EQ(r.status, 0) << r.out << logs();
  t0 = s.value("time_s", 0.0);
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) {
                           return arm(j).value("pending", false) || arm(j).value("refused", false) ||
                                  j.value("time_s", 0.0) > t0 + kDrillBoundS;
                         },
                         s, "the reset's arming to wait"))
      << logs();
  EXPECT_TRUE(arm(s).value("pending", false) || arm(s).value("refused", false)) << s.dump();
  EXPECT_EQ(s.value("state", ""), "damping") << s.dump();
  EXPECT_EQ(arm(s).value("blocker", ""), "hal_fault") << s.dump();
  EXPECT_EQ(arm(s).value("joint", -99), joint_index("LHipSag")) << s.dump();
  // The injection ends: the node's frames reach the master again and the HAL fault is gone.
  r = ctl("fault clear");
  ASSERT_EQ(r.status, 0) << r.out << logs();
  t0 = s.value("time_s", 0.0);
  auto hal_cause = [](const nlohmann::json& j) {
    return j.value("hal_fault", nlohmann::json::object()).value("cause", "");
  };
  ASSERT_TRUE(poll_until([&](const nlohmann::json& j) {
                           return (injected(j) == 0 && hal_cause(j) == "none") || j.value("time_s", 0.0) > t0 + kDrillBoundS;
                         },
                         s, "the node to be back"))
      << logs();
  EXPECT_EQ(injected(s), 0) << s.dump();
  EXPECT_EQ(hal_cause(s), "none") << s.dump();
  allow_damping_ = false;

  EXPECT_EQ(comand_->terminate(120s), 0) << logs();
  const std::string comand_log = comand_->log();
  EXPECT_NE(comand_log.find("INJECTED FAULT"), std::string::npos) << comand_log;
  EXPECT_EQ(sim_->terminate(120s), 0) << logs();
}

}  // namespace
