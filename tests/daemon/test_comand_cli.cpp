// comand and comanctl as processes: configuration errors (exit 1, message names file and key),
// --check, and a live daemon on the in-process simulator commanded through comanctl — status,
// gains list/get/set/save/load with bad requests, walk/stop, bus, log-level, estop/reset — then a
// clean SIGTERM shutdown.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "control/params.hpp"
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
        BadConfig{"missing_file", "stand_flat.yaml", "nope.yaml", "does not exist"}),
    [](const ::testing::TestParamInfo<BadConfig>& p) { return std::string(p.param.name); });

TEST(ComandCli, BusPlanErrorsExitOne) {
  const fs::path dir = temp_dir();
  std::string plan = read(test::source_dir() / "config/hal/coman_sim.yaml");
  std::string unknown = plan;
  unknown.replace(unknown.find("RKneeSag"), 8, "RKneeSog");
  std::ofstream(dir / "plan_unknown.yaml") << unknown;
  fs::path cfg = config_variant(dir, "unknown_joint.yaml", "bus_plan: " + (test::source_dir() / "config").string() + "/hal/coman_sim.yaml",
                                "bus_plan: " + (dir / "plan_unknown.yaml").string());
  Result r = run(bin("comand") + " --config " + cfg.string() + " --check");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("joint 'RKneeSog' is not a joint of the robot"), std::string::npos) << r.out;
  std::string over = plan;
  for (std::size_t p = over.find("rate_divider: 4"); p != std::string::npos; p = over.find("rate_divider: 4"))
    over.replace(p, 15, "rate_divider: 1");
  std::ofstream(dir / "plan_over.yaml") << over;
  cfg = config_variant(dir, "over_budget.yaml", "bus_plan: " + (test::source_dir() / "config").string() + "/hal/coman_sim.yaml",
                       "bus_plan: " + (dir / "plan_over.yaml").string());
  r = run(bin("comand") + " --config " + cfg.string() + " --check");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("exceeds 100 %"), std::string::npos) << r.out;
  r = run(bin("comand") + " --check");
  EXPECT_EQ(r.status, 2) << r.out;
  r = run(bin("comand") + " --config " + cfg.string() + " --duration nope");
  EXPECT_EQ(r.status, 2) << r.out;
  fs::remove_all(dir);
}

// A live daemon on the simulator (normal scheduling; the deadline-miss fault disabled so a loaded
// test machine cannot trip it — real-time behaviour is measured by the jitter run, not here).
class LiveDaemon : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = temp_dir();
    socket_ = dir_ / "comand.sock";
    config_ = config_variant(dir_, "live.yaml", "deadline_miss_streak: 20", "deadline_miss_streak: 100000");
    // Gains are saved next to the config (controller_params); keep the shipped file untouched.
    std::string text = read(config_);
    const std::string key = "controller_params: ";
    const std::size_t p = text.find(key);
    const std::size_t e = text.find('\n', p);
    fs::copy_file(test::source_dir() / "config/controller/coman.yaml", dir_ / "gains.yaml");
    text.replace(p, e - p, key + (dir_ / "gains.yaml").string());
    std::ofstream(config_) << text;
    pid_ = fork();
    if (pid_ == 0) {
      const std::string out = (dir_ / "comand.log").string();
      std::freopen(out.c_str(), "w", stderr);
      std::freopen((dir_ / "comand.out").c_str(), "w", stdout);
      execl(bin("comand").c_str(), "comand", "--config", config_.c_str(), "--socket", socket_.c_str(),
            "--telemetry-dir", (dir_ / "telemetry").c_str(), "--no-realtime", "--duration", "300",
            static_cast<char*>(nullptr));
      std::_Exit(127);
    }
    ASSERT_GT(pid_, 0);
    for (int i = 0; i < 600 && !fs::exists(socket_); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    ASSERT_TRUE(fs::exists(socket_)) << read(dir_ / "comand.log");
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
  bool wait_state(const std::string& state, int seconds) {
    for (int i = 0; i < seconds * 10; ++i) {
      const nlohmann::json s = status();
      if (s.is_object() && s.value("state", "") == state) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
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
  // Back to the shipped gains for the walk.
  r = ctl("gains load " + (test::source_dir() / "config/controller/coman.yaml").string());
  EXPECT_EQ(r.status, 0) << r.out;

  // Walking.
  r = ctl("walk --vx 0.9");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("invalid_argument"), std::string::npos) << r.out;
  r = ctl("walk --vx 0.2");
  EXPECT_EQ(r.status, 0) << r.out;
  std::this_thread::sleep_for(std::chrono::seconds(4));
  nlohmann::json s = status();
  EXPECT_EQ(s.value("state", ""), "walking") << s.dump();
  EXPECT_GT(s["gait"]["steps"].get<int>(), 3) << s.dump();
  r = ctl("stop");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_TRUE(wait_state("standing", 20));

  // Bus and log level.
  r = ctl("bus");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("legs_a"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("upper"), std::string::npos) << r.out;
  r = ctl("log-level debug");
  EXPECT_EQ(r.status, 0) << r.out;
  r = ctl("log-level loud");
  EXPECT_NE(r.status, 0) << r.out;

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
  bool left_estop = false;
  for (int i = 0; i < 100 && !left_estop; ++i) {
    left_estop = status().value("state", "estop") != "estop";
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(left_estop);

  // Telemetry is being written.
  EXPECT_TRUE(fs::exists(dir_ / "telemetry" / "comand.csv"));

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
  // No daemon: comanctl exits 3.
  r = ctl("status");
  EXPECT_EQ(r.status, 3) << r.out;
}

}  // namespace
}  // namespace comand::daemon
