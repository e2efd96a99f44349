// The command-line conventions every program shares (daemon/tools/tool_cli.hpp, docs/tools.md):
// exit 0 / 1 bad input / 2 bad command line, "<program>: <message>" errors, --version, --help with
// the exit codes, unknown-command suggestions, and one log format.
#include "daemon/tools/tool_cli.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/process.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

namespace comand {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::StartsWith;

std::string bin(const std::string& tool) { return (test::binary_dir() / "bin" / tool).string(); }

fs::path temp_file(const std::string& name, const std::string& text) {
  const fs::path dir = fs::temp_directory_path() / ("comand-tool-cli-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path p = dir / name;
  std::ofstream(p) << text;
  return p;
}

const std::vector<std::string> kTools = {"comand",      "comanctl", "coman-sim",      "coman-scenario",
                                         "coman-model", "coman-qp", "coman-campaign", "rt-jitter",
                                         "coman-can",   "coman-view"};

TEST(ToolCli, VersionHelpAndBadOptionsAreTheSameEverywhere) {
  for (const std::string& t : kTools) {
    ASSERT_TRUE(fs::exists(bin(t))) << bin(t);
    test::CommandResult r = test::run_command(bin(t) + " --version");
    EXPECT_EQ(r.status, 0) << t << ": " << r.out;
    EXPECT_THAT(r.out, StartsWith(t + " 0.1.0")) << t;
    EXPECT_EQ(r.out.back(), '\n') << t;

    r = test::run_command(bin(t) + " --help");
    EXPECT_EQ(r.status, 0) << t << ": " << r.out;
    EXPECT_THAT(r.out, HasSubstr("--version")) << t;
    EXPECT_THAT(r.out, HasSubstr("Exit codes: 0 ")) << t;
    EXPECT_THAT(r.out, HasSubstr("2 bad command line")) << t;

    r = test::run_command(bin(t) + " --no-such-option");
    EXPECT_EQ(r.status, 2) << t << ": " << r.out;  // was CLI11's raw 109 for some programs
    EXPECT_THAT(r.out, StartsWith(t + ": ")) << t;
    EXPECT_THAT(r.out, HasSubstr("--no-such-option")) << t;
    EXPECT_THAT(r.out, HasSubstr("Run '" + t + " --help' for usage.\n")) << t;
  }
}

TEST(ToolCli, MissingOrMalformedArgumentsExitTwo) {
  const std::vector<std::string> commands = {
      "coman-qp",                                     // required file missing (CLI11: 106)
      "coman-qp --repeat 0 x.qps",                    // validator (CLI11: 105)
      "coman-scenario /nonexistent/scenario.yaml",    // not an existing file
      "coman-scenario --log-level loud config/scenarios/stand_flat.yaml",
      "coman-model",                                  // a subcommand is required
      "coman-sim --rt-priority 200",
      "comand --duration -1 --config config/comand/sim.yaml",
      "comand --jitter-report --status-json --config config/comand/sim.yaml",
      "comand",                                       // --config is required
      "rt-jitter --seconds 0",
      "coman-campaign export /nonexistent.sqlite --csv",
      "comanctl walk --vx",
      "coman-can",                                    // a subcommand is required
      "coman-can sdo read -n 300 -i vcan0 0x1000",    // node out of range
  };
  for (const std::string& c : commands) {
    const test::CommandResult r = test::run_command(bin(c.substr(0, c.find(' '))) +
                                                    (c.find(' ') == std::string::npos ? "" : c.substr(c.find(' '))));
    EXPECT_EQ(r.status, 2) << c << ": " << r.out;
    EXPECT_THAT(r.out, StartsWith(c.substr(0, c.find(' ')) + ": ")) << c;
  }
}

TEST(ToolCli, BadInputExitsOneNamingIt) {
  const fs::path bad_yaml = temp_file("bad.yaml", "physics: [unclosed\n");
  const fs::path bad_qps = temp_file("bad.qps", "NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ one\nENDATA\n");
  struct Case {
    std::string tool;
    std::string args;
    std::string names;  // what the message must name
  };
  const std::vector<Case> cases = {
      {"comand", "--check --config /nonexistent/comand.yaml", "/nonexistent/comand.yaml"},
      {"coman-sim", "--config /nonexistent/sim.yaml", "/nonexistent/sim.yaml"},
      {"coman-scenario", bad_yaml.string(), bad_yaml.string()},
      {"coman-model", "info /nonexistent/robot.urdf", "/nonexistent/robot.urdf"},
      {"coman-qp", bad_qps.string(), bad_qps.string() + ":5"},
      {"coman-campaign", "list " + bad_yaml.string(), bad_yaml.string()},
      {"coman-can", "eds info /nonexistent/drive.eds", "/nonexistent/drive.eds"},
  };
  for (const Case& c : cases) {
    const test::CommandResult r = test::run_command(bin(c.tool) + " " + c.args);
    EXPECT_EQ(r.status, 1) << c.tool << " " << c.args << ": " << r.out;
    EXPECT_THAT(r.out, HasSubstr(c.tool + ": ")) << c.tool;
    EXPECT_THAT(r.out, HasSubstr(c.names)) << c.tool;
  }
  fs::remove_all(bad_yaml.parent_path());
}

TEST(ToolCli, UnknownSubcommandsGetSuggestions) {
  test::CommandResult r = test::run_command(bin("coman-model") + " infoo config/robots/coman/coman.urdf");
  EXPECT_EQ(r.status, 2) << r.out;
  EXPECT_EQ(r.out,
            "coman-model: unknown command 'infoo' (did you mean 'info'?); commands: info, dynamics, check\n"
            "Run 'coman-model --help' for usage.\n");
  r = test::run_command(bin("coman-campaign") + " sumary x.sqlite");  // a campaign file 'sumary'
  EXPECT_EQ(r.status, 2) << r.out;
  EXPECT_THAT(r.out, StartsWith("coman-campaign: "));
}

TEST(ToolCli, SuggestionsAndEditDistance) {
  EXPECT_EQ(tools::edit_distance("walk", "walk"), 0u);
  EXPECT_EQ(tools::edit_distance("wlak", "walk"), 1u);  // transposition
  EXPECT_EQ(tools::edit_distance("stop", "estop"), 1u);
  EXPECT_EQ(tools::edit_distance("", "bus"), 3u);
  const std::vector<std::string> names = {"status", "walk", "stop", "estop", "reset", "bus", "gains"};
  EXPECT_EQ(tools::suggestions("wlak", names), std::vector<std::string>{"walk"});
  EXPECT_EQ(tools::suggestions("stp", names), std::vector<std::string>{"stop"});
  EXPECT_EQ(tools::suggestions("sto", names), std::vector<std::string>{"stop"});  // a prefix
  EXPECT_EQ(tools::suggestions("gain", names), std::vector<std::string>{"gains"});
  EXPECT_TRUE(tools::suggestions("fly", names).empty());
  EXPECT_TRUE(tools::suggestions("xyzzy", names).empty());
}

// One log format: "YYYY-MM-DD HH:MM:SS.mmm <program> <level>: message".
TEST(ToolCli, OneLogFormat) {
  const std::regex line(R"(^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3} (\S+) (trace|debug|info|warning|error|critical): .*)");
  const test::CommandResult r =
      test::run_command(bin("comand") + " --check --log-level info --config config/comand/sim.yaml");
  ASSERT_EQ(r.status, 0) << r.out;
  int log_lines = 0;
  std::istringstream in(r.out);
  for (std::string l; std::getline(in, l);) {
    if (l.rfind("comand: configuration", 0) == 0) continue;  // the --check result on stdout
    std::smatch m;
    ASSERT_TRUE(std::regex_match(l, m, line)) << "not in the log format: '" << l << "'";
    EXPECT_EQ(m[1], "comand");
    ++log_lines;
  }
  EXPECT_GT(log_lines, 3) << r.out;  // the bus-load table at least
}

// A bus plan above 100 % is an error (exit 1, message names the bus), never an info line.
TEST(ToolCli, OverloadedBusPlanIsAnError) {
  std::ifstream plan_in(test::source_dir() / "config/hal/coman_sim.yaml");
  std::string plan((std::istreambuf_iterator<char>(plan_in)), std::istreambuf_iterator<char>());
  // The upper-body bus at classic CAN 125 kbit/s without a data phase: far above 100 %.
  const std::string from = "{name: upper,  interface: vcan4, bitrate: 1000000, data_bitrate: 5000000}";
  const auto p = plan.find(from);
  ASSERT_NE(p, std::string::npos);
  plan.replace(p, from.size(), "{name: upper,  interface: vcan4, bitrate: 125000}");
  const fs::path plan_file = temp_file("overloaded_plan.yaml", plan);
  std::ifstream cfg_in(test::source_dir() / "config/comand/sim.yaml");
  std::string cfg((std::istreambuf_iterator<char>(cfg_in)), std::istreambuf_iterator<char>());
  const std::regex bus_plan_key(R"(\nbus_plan: [^\n]*)");
  ASSERT_TRUE(std::regex_search(cfg, bus_plan_key));
  cfg = std::regex_replace(cfg, bus_plan_key, "\nbus_plan: " + plan_file.string());
  // Relative paths in the copy resolve against its directory: make them absolute.
  cfg = std::regex_replace(cfg, std::regex(R"(: \.\./)"), ": " + (test::source_dir() / "config").string() + "/");
  const fs::path cfg_file = temp_file("overloaded.yaml", cfg);
  const test::CommandResult r =
      test::run_command(bin("comand") + " --check --log-level info --config " + cfg_file.string());
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_THAT(r.out, HasSubstr("bus 'upper' worst-case load")) << r.out;
  EXPECT_THAT(r.out, HasSubstr("exceeds 100 %")) << r.out;
  std::istringstream in(r.out);
  for (std::string l; std::getline(in, l);) {
    if (l.find(" info: ") != std::string::npos) {
      EXPECT_EQ(l.find("upper"), std::string::npos) << l;
    }
  }
  fs::remove_all(plan_file.parent_path());
}

}  // namespace
}  // namespace comand
