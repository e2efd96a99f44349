// comand and comanctl as processes: configuration errors (exit 1, message names file and key),
// --check, and a live daemon on the in-process simulator commanded through comanctl — status,
// gains list/get/set/save/load with bad requests, walk/stop, bus, log-level, estop/reset — then a
// clean SIGTERM shutdown.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <vector>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "control/params.hpp"
#include "daemon/control_client.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/process.hpp"

namespace comand::daemon {
namespace {

namespace fs = std::filesystem;

using Result = test::CommandResult;

Result run(const std::string& cmd) { return test::run_command(cmd); }

std::string bin(const char* name) { return (test::binary_dir() / "bin" / name).string(); }

fs::path temp_dir() {
  const fs::path d = fs::temp_directory_path() / ("comand_cli_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

std::string read(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// sim.yaml with absolute paths and the given replacement applied.
fs::path config_variant(const fs::path& dir, const std::string& name, const std::string& from,
                        const std::string& to) {
  std::string text = read(test::source_dir() / "config/comand/sim.yaml");
  const std::string base = (test::source_dir() / "config").string();
  for (std::size_t p = text.find(": ../"); p != std::string::npos; p = text.find(": ../")) {
    text.replace(p, 5, ": " + base + "/");
  }
  if (!from.empty()) {
    const std::size_t p = text.find(from);
    if (p == std::string::npos) throw std::runtime_error("config_variant: '" + from + "' not found");
    text.replace(p, from.size(), to);
  }
  const fs::path out = dir / name;
  std::ofstream(out) << text;
  return out;
}

TEST(ComandCli, ShippedSimConfigChecks) {
  const Result r = run(bin("comand") + " --config " + (test::source_dir() / "config/comand/sim.yaml").string() + " --check");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("is valid"), std::string::npos) << r.out;
}

TEST(ComandCli, CheckValidatesASocketCanConfigWithoutCanHardware) {
  // hil_vcan.yaml names vcan0..15 (the classic plan): --check opens no socket, so it passes where
  // they do not exist.
  const Result r = run(bin("comand") + " --config " + (test::source_dir() / "config/comand/hil_vcan.yaml").string() + " --check");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("is valid (socketcan, 23 joints on 16 buses)"), std::string::npos) << r.out;
}

TEST(ComandCli, ShippedRobotConfigChecksOnTheClassicPlanWithoutCanHardware) {
  // robot.yaml names can0..can15 (config/hal/coman_classic.yaml): no socket is opened.
  const Result r = run(bin("comand") + " --config " + (test::source_dir() / "config/comand/robot.yaml").string() + " --check");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("is valid (socketcan, 23 joints on 16 buses)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("bus leg_01 (can0, classic 1000/1000 kbit/s, 1 nodes, 1000 Hz SYNC): worst-case 52.5 %"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("bus imu (can15, classic"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("above 70 %"), std::string::npos) << r.out;
}

struct BadConfig {
  const char* name;
  const char* from;
  const char* to;
  const char* expect;  // in the message
};

class ComandBadConfig : public ::testing::TestWithParam<BadConfig> {};

TEST_P(ComandBadConfig, ExitsOneNamingTheProblem) {
  const BadConfig& c = GetParam();
  const fs::path dir = temp_dir();
  const fs::path file = config_variant(dir, std::string(c.name) + ".yaml", c.from, c.to);
  const Result r = run(bin("comand") + " --config " + file.string() + " --check");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find(c.expect), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(c.name), std::string::npos) << "message does not name the file: " << r.out;
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, ComandBadConfig,
    ::testing::Values(
        BadConfig{"missing_key", "robot: ", "#robot: ", "key 'robot': missing"},
        BadConfig{"wrong_type", "period_s: 0.001", "period_s: fast", "key 'period_s': expected a number"},
        BadConfig{"unknown_key", "period_s: 0.001", "perod_s: 0.001", "key 'perod_s': unknown key"},
        BadConfig{"bad_backend", "backend: inproc_sim", "backend: ethercat", "key 'backend'"},
        BadConfig{"bad_limit", "max_tilt_deg: 40", "max_tilt_deg: 400", "key 'supervisor.max_tilt_deg'"},
        BadConfig{"missing_file", "stand_flat.yaml", "nope.yaml", "does not exist"},
        BadConfig{"duplicate_key", "period_s: 0.001", "period_s: 0.001\nperiod_s: 0.002",
                  "key 'period_s' is given twice"},
        BadConfig{"duplicate_nested_key", "max_tilt_deg: 40", "max_tilt_deg: 40\n  max_tilt_deg: 20",
                  "key 'supervisor.max_tilt_deg' is given twice"},
        BadConfig{"gains_dirs_not_a_list", "directories: [../controller]", "directories: /x",
                  "key 'gains_files.directories': expected a list"}),
    [](const ::testing::TestParamInfo<BadConfig>& p) { return std::string(p.param.name); });

TEST(ComandCli, BusPlanErrorsExitOne) {
  const fs::path dir = temp_dir();
  std::string plan = read(test::source_dir() / "config/hal/coman_sim.yaml");
  std::string unknown = plan;
  unknown.replace(unknown.find("RKneeSag"), 8, "RKneeSog");
  std::ofstream(dir / "plan_unknown.yaml") << unknown;
  fs::path cfg = config_variant(dir, "unknown_joint.yaml", "bus_plan: " + (test::source_dir() / "config").string() + "/hal/coman_classic.yaml",
                                "bus_plan: " + (dir / "plan_unknown.yaml").string());
  Result r = run(bin("comand") + " --config " + cfg.string() + " --check");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("joint 'RKneeSog' is not a joint of the robot"), std::string::npos) << r.out;
  std::string over = plan;
  for (std::size_t p = over.find("rate_divider: 4"); p != std::string::npos; p = over.find("rate_divider: 4"))
    over.replace(p, 15, "rate_divider: 1");
  std::ofstream(dir / "plan_over.yaml") << over;
  cfg = config_variant(dir, "over_budget.yaml", "bus_plan: " + (test::source_dir() / "config").string() + "/hal/coman_classic.yaml",
                       "bus_plan: " + (dir / "plan_over.yaml").string());
  r = run(bin("comand") + " --config " + cfg.string() + " --check");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("exceeds 100 %"), std::string::npos) << r.out;
  r = run(bin("comand") + " --check");
  EXPECT_EQ(r.status, 2) << r.out;
  r = run(bin("comand") + " --config " + cfg.string() + " --duration nope");
  EXPECT_EQ(r.status, 2) << r.out;
  r = run(bin("comand") + " --config " + cfg.string() + " --log-level bogus --check");
  EXPECT_EQ(r.status, 2) << r.out;  // was: silently no logging at all
  EXPECT_NE(r.out.find("bogus"), std::string::npos) << r.out;
  fs::remove_all(dir);
}

// sim.yaml for a live daemon: absolute paths, the deadline-miss faults relaxed (so a loaded test
// machine cannot trip it; real-time behaviour is measured by the jitter run, not here), gains in
// `dir` (a copy of the shipped file), gains directories `dir` and the shipped config/controller.
fs::path live_config(const fs::path& dir) {
  const fs::path config =
      config_variant(dir, "live.yaml", "deadline_miss_streak: 20", "deadline_miss_streak: 100000");
  std::string text = read(config);
  const std::string key = "controller_params: ";
  const std::size_t p = text.find(key);
  const std::size_t e = text.find('\n', p);
  fs::copy_file(test::source_dir() / "config/controller/coman.yaml", dir / "gains.yaml",
                fs::copy_options::overwrite_existing);
  text.replace(p, e - p, key + (dir / "gains.yaml").string());
  const std::size_t g = text.find("gains_files:");
  const std::size_t ge = text.find('\n', g);
  text.replace(g, ge - g,
               "gains_files: {directories: [" + dir.string() + ", " +
                   (test::source_dir() / "config/controller").string() + "]}");
  // The windowed deadline rule too: only a window in which every cycle overran damps.
  const std::string window = "deadline_window_misses: 100";
  const std::size_t w = text.find(window);
  if (w == std::string::npos) throw std::runtime_error("live_config: '" + window + "' not found");
  text.replace(w, window.size(), "deadline_window_misses: 1000");
  text += "testing: {fault_injection: true}  # comanctl fault (issue 13)\n";
  std::ofstream(config) << text;
  return config;
}

// Starts comand on `config`; stdout/stderr to dir/comand.out, dir/comand.log.
pid_t start_comand(const fs::path& dir, const fs::path& config, const fs::path& socket) {
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string out = (dir / "comand.log").string();
    std::freopen(out.c_str(), "w", stderr);
    std::freopen((dir / "comand.out").c_str(), "w", stdout);
    execl(bin("comand").c_str(), "comand", "--config", config.c_str(), "--socket", socket.c_str(),
          "--telemetry-dir", (dir / "telemetry").c_str(), "--no-realtime", "--duration", "300",
          static_cast<char*>(nullptr));
    std::_Exit(127);
  }
  return pid;
}

// Waits (polling the file system) until `socket` exists; false if the process exits first.
bool wait_for_socket(pid_t pid, const fs::path& socket) {
  while (!fs::exists(socket)) {
    if (waitpid(pid, nullptr, WNOHANG) == pid) return false;
    std::this_thread::yield();
  }
  return true;
}

class LiveDaemon : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = temp_dir();
    socket_ = dir_ / "comand.sock";
    config_ = live_config(dir_);
    pid_ = start_comand(dir_, config_, socket_);
    ASSERT_GT(pid_, 0);
    ASSERT_TRUE(wait_for_socket(pid_, socket_)) << read(dir_ / "comand.log");
  }
  void TearDown() override {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    fs::remove_all(dir_);
  }
  Result ctl(const std::string& args) { return run(bin("comanctl") + " --socket " + socket_.string() + " " + args); }
  nlohmann::json status() {
    const Result r = ctl("--json status");
    EXPECT_EQ(r.status, 0) << r.out;
    return nlohmann::json::parse(r.out, nullptr, false);
  }
  // Polls status until `pred` holds or `sim_seconds` of simulated time pass (false then); time is
  // counted in control cycles of 1 ms (the in-process robot advances one period per cycle).
  template <class Pred>
  bool wait_until(Pred pred, double sim_seconds) {
    double t0 = -1.0;
    for (;;) {
      const nlohmann::json s = status();
      if (!s.is_object()) return false;
      if (pred(s)) return true;
      const double t = 1e-3 * s.value("cycle", 0.0);
      if (s.value("state", "") != "init") {
        if (t0 < 0.0) t0 = t;
        if (t - t0 > sim_seconds) return false;
      }
      std::this_thread::yield();
    }
  }
  bool wait_state(const std::string& state, double sim_seconds) {
    return wait_until([&](const nlohmann::json& s) { return s.value("state", "") == state; },
                      sim_seconds);
  }
  fs::path dir_, socket_, config_;
  pid_t pid_ = -1;
};

TEST_F(LiveDaemon, CommandsGainsAndShutdown) {
  ASSERT_TRUE(wait_state("standing", 30)) << read(dir_ / "comand.log");
  // Socket permissions: owner and group only.
  EXPECT_EQ(fs::status(socket_).permissions() & fs::perms::others_all, fs::perms::none);

  // Gains.
  Result r = ctl("gains get wbc.w_sigma");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("wbc.w_sigma"), std::string::npos) << r.out;
  r = ctl("gains set wbc.w_sigma=2000 gait.swing_clearance_m=0.045");
  EXPECT_EQ(r.status, 0) << r.out;
  r = ctl("--json gains get wbc.w_sigma");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(nlohmann::json::parse(r.out).at("value").get<double>(), 2000.0);
  r = ctl("gains set wbc.w_sigma=3000 wbc.upper_kp=-1");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("invalid_argument"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("wbc.upper_kp"), std::string::npos) << r.out;
  r = ctl("--json gains get wbc.w_sigma");
  EXPECT_EQ(nlohmann::json::parse(r.out).at("value").get<double>(), 2000.0);  // all or none
  r = ctl("gains set wbc.w_sigmaa=1");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("did you mean 'wbc.w_sigma'"), std::string::npos) << r.out;
  r = ctl("gains set gait.mpc.horizon=3");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("wrong_state"), std::string::npos) << r.out;
  r = ctl("gains list wbc.");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("wbc.friction_mu"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("gait.com_kp"), std::string::npos) << r.out;
  r = ctl("gains save");  // to controller_params of the configuration
  EXPECT_EQ(r.status, 0) << r.out;
  const control::ControllerConfig saved =
      control::load_controller_params(dir_ / "gains.yaml", control::ControllerConfig{});
  EXPECT_EQ(saved.wbc.w_sigma, 2000.0);
  EXPECT_EQ(saved.gait.swing_clearance_m, 0.045);
  r = ctl("gains save " + (dir_ / "copy.yaml").string());
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(read(dir_ / "copy.yaml"), read(dir_ / "gains.yaml"));
  r = ctl("gains set wbc.w_sigma=1000");
  EXPECT_EQ(r.status, 0) << r.out;
  r = ctl("gains load " + (dir_ / "gains.yaml").string());
  EXPECT_EQ(r.status, 0) << r.out;
  r = ctl("--json gains get wbc.w_sigma");
  EXPECT_EQ(nlohmann::json::parse(r.out).at("value").get<double>(), 2000.0);
  r = ctl("gains load " + (dir_ / "nope.yaml").string());
  EXPECT_EQ(r.status, 1) << r.out;
  r = ctl("gains set wbc.w_sigma=true");  // a real parameter: a boolean is a type error
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("'wbc.w_sigma' is a real parameter"), std::string::npos) << r.out;
  EXPECT_EQ(nlohmann::json::parse(ctl("--json gains get wbc.w_sigma").out).at("value").get<double>(), 2000.0);

  // Files: only regular .yaml files inside the gains directories, no symlinks, no content echoed.
  fs::create_directory(dir_ / "subdir.yaml");
  ASSERT_EQ(::mkfifo((dir_ / "fifo.yaml").c_str(), 0600), 0);
  std::ofstream(dir_ / "secret.yaml") << "supersecret-token: 1\n";
  std::ofstream(dir_ / "victim.yaml") << "keep\n";
  fs::create_symlink(dir_ / "victim.yaml", dir_ / "link.yaml");
  fs::create_directory(dir_ / "real");
  fs::create_directory_symlink(dir_ / "real", dir_ / "linkdir");
  struct Refusal {
    std::string args, expect;
  };
  for (const Refusal& c : std::vector<Refusal>{
           {"gains load " + (dir_ / "subdir.yaml").string(), "is a directory, not a regular file"},
           {"gains load " + (dir_ / "fifo.yaml").string(), "is a FIFO, not a regular file"},
           {"gains load " + (dir_ / "secret.yaml").string(), "unknown parameter"},
           {"gains load /etc/passwd", "must end in .yaml"},
           {"gains load " + (dir_ / ".." / "x.yaml").string(), "is outside the gains directories"},
           {"gains load " + (dir_ / "link.yaml").string(), "is a symbolic link"},
           {"gains load " + (dir_ / "linkdir" / "g.yaml").string(), "symbolic links are not followed"},
           {"gains load " + config_.string(), "daemon's configuration file"},
           {"gains save /tmp/comand-evil.yaml", "is outside the gains directories"},
           {"gains save " + (dir_ / "link.yaml").string(), "is a symbolic link; refusing to replace it"},
           {"gains save " + (dir_ / "linkdir" / "g.yaml").string(), "symbolic links are not followed"},
           {"gains save " + config_.string(), "daemon's configuration file"},
       }) {
    r = ctl(c.args);
    EXPECT_EQ(r.status, 1) << c.args << ": " << r.out;
    EXPECT_NE(r.out.find(c.expect), std::string::npos) << c.args << ": " << r.out;
    EXPECT_EQ(r.out.find("supersecret"), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("root:"), std::string::npos) << r.out;
  }
  EXPECT_EQ(read(dir_ / "victim.yaml"), "keep\n");
  EXPECT_TRUE(fs::is_symlink(dir_ / "link.yaml"));
  EXPECT_FALSE(fs::exists(dir_ / "real" / "g.yaml"));
  EXPECT_FALSE(fs::exists("/tmp/comand-evil.yaml"));
  EXPECT_EQ(status().value("state", ""), "standing");  // the FIFO blocked nothing
  // Back to the shipped gains for the walk.
  r = ctl("gains load " + (test::source_dir() / "config/controller/coman.yaml").string());
  EXPECT_EQ(r.status, 0) << r.out;

  // Walking.
  r = ctl("walk --vx 0.9");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("invalid_argument"), std::string::npos) << r.out;
  r = ctl("walk --vx 0.2");
  EXPECT_EQ(r.status, 0) << r.out;
  // Four steps take ~2.4 s of simulated time at the shipped step period.
  EXPECT_TRUE(wait_until([](const nlohmann::json& st) { return st["gait"]["steps"].get<int>() > 3; }, 6.0));
  nlohmann::json s = status();
  EXPECT_EQ(s.value("state", ""), "walking") << s.dump();
  EXPECT_GT(s["gait"]["steps"].get<int>(), 3) << s.dump();
  r = ctl("stop");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_TRUE(wait_state("standing", 20));

  // Bus and log level.
  r = ctl("bus");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("leg_01"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("upper_3"), std::string::npos) << r.out;
  {
    // Measured load from the traffic of the walking robot, per-bus state and error counters.
    r = ctl("--json bus");
    ASSERT_EQ(r.status, 0) << r.out;
    const nlohmann::json b = nlohmann::json::parse(r.out.substr(r.out.find('{')));
    ASSERT_EQ(b["buses"].size(), 16U) << r.out;  // sim.yaml: the classic plan
    for (const auto& bus : b["buses"]) {
      ASSERT_TRUE(bus["measured_load_percent"].is_number()) << bus.dump();
      EXPECT_GT(bus["measured_load_percent"].get<double>(), 5.0) << bus.dump();
      EXPECT_LT(bus["measured_load_percent"].get<double>(), bus["peak_load_percent"].get<double>()) << bus.dump();
      EXPECT_GT(bus["frames_per_s"].get<double>(), 1000.0) << bus.dump();  // at least the SYNCs
      EXPECT_EQ(bus["state"], "error active") << bus.dump();
      EXPECT_EQ(bus["errors"]["bus_off"], 0) << bus.dump();
    }
    // Per node: no TPDO missed in lockstep.
    ASSERT_EQ(b["nodes"].size(), 24U) << r.out;
    for (const auto& n : b["nodes"]) EXPECT_EQ(n["tpdo_misses"], 0) << n.dump();
    EXPECT_EQ(b["nodes"][23]["name"], "pelvis_imu") << r.out;
  }
  r = ctl("log-level debug");
  EXPECT_EQ(r.status, 0) << r.out;
  r = ctl("log-level loud");
  EXPECT_NE(r.status, 0) << r.out;

  // Fault injection (testing.fault_injection in this configuration): through the socket, the
  // daemon's HAL sees the knee drive in Fault and the supervisor damps on it.
  r = ctl("fault drive-fault NoSuchJoint");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("is not a joint of the bus plan"), std::string::npos) << r.out;
  r = ctl("fault drive-fault RKneeSag");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_TRUE(wait_state("damping", 1.0));
  s = status();
  EXPECT_EQ(s.value("fault", ""), "drive_fault") << s.dump();
  EXPECT_EQ(s["testing"]["injected_faults"], 1) << s.dump();
  // A silenced node: its TPDO misses count in `comanctl bus`, nobody else's.
  r = ctl("fault silence LAnkSag");
  EXPECT_EQ(r.status, 0) << r.out;
  nlohmann::json nodes;
  for (int i = 0; i < 200; ++i) {  // polls the counter (each bus request spans 250 ms of control time)
    r = ctl("--json bus");
    ASSERT_EQ(r.status, 0) << r.out;
    nodes = nlohmann::json::parse(r.out.substr(r.out.find('{')))["nodes"];
    if (nodes[5]["tpdo_misses"].get<std::uint64_t>() >= 10) break;
  }
  EXPECT_EQ(nodes[5]["name"], "LAnkSag") << nodes.dump();
  EXPECT_EQ(nodes[5]["bus"], "leg_06") << nodes.dump();
  EXPECT_EQ(nodes[5]["node"], 6) << nodes.dump();
  EXPECT_GE(nodes[5]["tpdo_misses"].get<std::uint64_t>(), 10U) << nodes.dump();
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (i != 5) {
      EXPECT_EQ(nodes[i]["tpdo_misses"], 0) << nodes[i].dump();
    }
  }
  r = ctl("bus");
  EXPECT_NE(r.out.find("tpdo_misses"), std::string::npos) << r.out;  // the text table has the column
  r = ctl("fault clear");
  EXPECT_EQ(r.status, 0) << r.out;

  // Emergency stop, refused requests, re-arm.
  r = ctl("estop");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_TRUE(wait_state("estop", 5));
  r = ctl("walk --vx 0.1");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("wrong_state"), std::string::npos) << r.out;
  r = ctl("reset");
  EXPECT_EQ(r.status, 0) << r.out;
  // The simulated robot fell while quick-stopped or stands: either way the request was acted on.
  EXPECT_TRUE(wait_until([](const nlohmann::json& st) { return st.value("state", "estop") != "estop"; }, 10.0));

  // Telemetry is being written.
  EXPECT_TRUE(fs::exists(dir_ / "telemetry" / "comand.csv"));

  // A second comand on this socket fails before it touches the running daemon's telemetry.
  std::vector<std::string> files_before;
  for (const auto& e : fs::directory_iterator(dir_ / "telemetry")) files_before.push_back(e.path().filename());
  const auto size_before = fs::file_size(dir_ / "telemetry" / "comand.csv");
  r = run(bin("comand") + " --config " + config_.string() + " --socket " + socket_.string() +
          " --telemetry-dir " + (dir_ / "telemetry").string() + " --no-realtime --duration 1");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("is in use by another process"), std::string::npos) << r.out;
  std::vector<std::string> files_after;
  for (const auto& e : fs::directory_iterator(dir_ / "telemetry")) files_after.push_back(e.path().filename());
  std::sort(files_before.begin(), files_before.end());
  std::sort(files_after.begin(), files_after.end());
  EXPECT_EQ(files_after, files_before);
  EXPECT_GE(fs::file_size(dir_ / "telemetry" / "comand.csv"), size_before);  // not rotated
  EXPECT_TRUE(status().is_object());  // the running daemon still answers

  // Clean shutdown on SIGTERM: exit 0, socket removed.
  ASSERT_EQ(kill(pid_, SIGTERM), 0);
  int raw = 0;
  waitpid(pid_, &raw, 0);
  pid_ = -1;
  EXPECT_TRUE(WIFEXITED(raw));
  EXPECT_EQ(WEXITSTATUS(raw), 0) << read(dir_ / "comand.log");
  EXPECT_FALSE(fs::exists(socket_));
  const std::string log = read(dir_ / "comand.log");
  EXPECT_NE(log.find("supervisor: ready -> arming"), std::string::npos) << log;
  EXPECT_NE(log.find("cause: estop_request"), std::string::npos) << log;
  EXPECT_NE(log.find("INJECTED FAULT drive_fault RKneeSag"), std::string::npos) << log;
  // No daemon: comanctl exits 3.
  r = ctl("status");
  EXPECT_EQ(r.status, 3) << r.out;
}

// An estop sent while comand starts (before the drives are booted) is latched and applied as soon
// as the supervisor leaves init: the robot never arms, although auto_arm is on.
TEST(ComandStartup, EstopWhileStartingIsNotDropped) {
  const fs::path dir = temp_dir();
  const fs::path socket = dir / "comand.sock";
  const pid_t pid = start_comand(dir, live_config(dir), socket);
  ASSERT_GT(pid, 0);
  ASSERT_TRUE(wait_for_socket(pid, socket)) << read(dir / "comand.log");
  const std::string ctl = bin("comanctl") + " --socket " + socket.string() + " --json ";
  {  // from this process, so that it arrives while the runtime is still being built
    ControlClient client(socket, std::chrono::milliseconds(10000));
    const nlohmann::json estop = client.call("estop");
    EXPECT_EQ(estop.value("state", ""), "init") << estop.dump();
  }
  Result r;
  // Poll until the daemon has run 2 s (of control cycles) in estop; it must never arm.
  nlohmann::json s;
  double t0 = -1.0;
  for (;;) {
    r = run(ctl + "status");
    ASSERT_EQ(r.status, 0) << r.out;
    s = nlohmann::json::parse(r.out);
    const std::string state = s.value("state", "");
    EXPECT_TRUE(state == "init" || state == "estop") << s.dump();
    const double t = 1e-3 * s.value("cycle", 0.0);  // 1 ms control cycles
    if (state == "estop" && t0 < 0.0) t0 = t;
    if (state == "estop" && t - t0 > 2.0) break;
    if (state != "init" && state != "estop") break;
    std::this_thread::yield();
  }
  EXPECT_EQ(s.value("state", ""), "estop") << s.dump();
  EXPECT_EQ(s.value("fault", ""), "estop_request") << s.dump();
  kill(pid, SIGTERM);
  waitpid(pid, nullptr, 0);
  const std::string log = read(dir / "comand.log");
  EXPECT_EQ(log.find("ready -> arming"), std::string::npos) << log;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace comand::daemon
