// daemon/tools/comanctl.cpp (the comanctl program) against an in-test ControlServer with a fake
// handler: every subcommand sends the right request and prints the expected table or JSON; exit
// codes 1 (refused), 2 (bad command line), 3 (no daemon). Skipped when the program is not built.

#include "daemon/control_protocol.hpp"
#include "daemon/control_server.hpp"
#include "tests/support/paths.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

namespace comand::daemon {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

std::filesystem::path program() {
  return test::binary_dir() / "bin" / "comanctl";
}

struct CliRun {
  int status = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Fields split on runs of spaces.
std::vector<std::string> fields(const std::string& line) {
  std::istringstream s(line);
  std::vector<std::string> out;
  for (std::string w; s >> w;) out.push_back(w);
  return out;
}

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream s(text);
  for (std::string l; std::getline(s, l);) out.push_back(l);
  return out;
}

class Comanctl : public ::testing::Test {
 protected:
  void SetUp() override {
    COMAND_REQUIRE_PATH(program());
    std::string tmpl = (std::filesystem::temp_directory_path() / "comanctl-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    ControlServerOptions options;
    options.socket_path = dir_ / "comand.sock";
    server_ = std::make_unique<ControlServer>(options, [this](const Request& r) {
      std::lock_guard lock(mutex_);
      calls_.push_back(r);
      if (r.cmd == refuse_cmd_) throw RequestError(ErrorCode::wrong_state, refuse_message_);
      if (const auto it = results_.find(r.cmd); it != results_.end()) return it->second;
      return json::object();
    });
    server_->start();
  }
  void TearDown() override {
    server_.reset();
    std::error_code ec;
    if (!dir_.empty()) std::filesystem::remove_all(dir_, ec);
  }

  // Runs comanctl with `args` against the test server (unless `socket` is given).
  CliRun run(const std::string& args, const std::string& env = "") {
    return run_raw(env + " " + program().string() + " --socket " + socket().string() + " " + args);
  }
  CliRun run_raw(const std::string& command) {
    const auto err_file = dir_ / "stderr.txt";
    const std::string cmd = command + " 2>" + err_file.string();
    CliRun r;
    FILE* p = ::popen(cmd.c_str(), "r");
    if (p == nullptr) return r;
    char buf[4096];
    std::size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
    const int raw = ::pclose(p);
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.err = slurp(err_file);
    return r;
  }
  std::filesystem::path socket() const { return dir_ / "comand.sock"; }
  std::vector<Request> calls() {
    std::lock_guard lock(mutex_);
    return calls_;
  }
  void reset_calls() {
    std::lock_guard lock(mutex_);
    calls_.clear();
  }
  void result(const std::string& cmd, json j) {
    std::lock_guard lock(mutex_);
    results_[cmd] = std::move(j);
  }
  void refuse(const std::string& cmd, const std::string& message) {
    std::lock_guard lock(mutex_);
    refuse_cmd_ = cmd;
    refuse_message_ = message;
  }
  // The single request the last run sent.
  Request only_call() {
    const auto c = calls();
    EXPECT_EQ(c.size(), 1u);
    return c.empty() ? Request{} : c.back();
  }

  std::filesystem::path dir_;
  std::unique_ptr<ControlServer> server_;
  std::mutex mutex_;
  std::vector<Request> calls_;
  std::map<std::string, json> results_;
  std::string refuse_cmd_;
  std::string refuse_message_;
};

json status_result() {
  return {{"state", "walking"},
          {"estimate", {{"com", {{"x", 0.012}, {"y", -0.004}, {"z", 0.521}}}}},
          {"command", {{"vx", 0.2}, {"vy", 0.0}, {"wz", 0.0}}},
          {"cycle_us", {{"p50", 210.5}, {"p99", 480.25}}},
          {"joint_torque_nm", {1.5, -2.25, 0.0}},
          {"faults", json::array()},
          {"fault", nullptr}};
}

TEST_F(Comanctl, StatusPrintsAFlattenedTable) {
  result("status", status_result());
  const CliRun r = run("status");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const Request call = only_call();
  EXPECT_EQ(call.cmd, "status");
  EXPECT_TRUE(call.args.empty());
  std::map<std::string, std::string> table;
  for (const auto& l : lines(r.out)) {
    const auto gap = l.find("  ");
    ASSERT_NE(gap, std::string::npos) << l;
    table[l.substr(0, gap)] = l.substr(l.find_first_not_of(' ', gap));
  }
  EXPECT_EQ(table["state"], "walking");
  EXPECT_EQ(table["estimate.com.x"], "0.012");
  EXPECT_EQ(table["estimate.com.y"], "-0.004");
  EXPECT_EQ(table["estimate.com.z"], "0.521");
  EXPECT_EQ(table["command.vx"], "0.2");
  EXPECT_EQ(table["cycle_us.p99"], "480.25");
  EXPECT_EQ(table["joint_torque_nm"], "[1.5, -2.25, 0]");
  EXPECT_EQ(table["faults"], "[]");
  EXPECT_EQ(table["fault"], "-");
  EXPECT_EQ(table.size(), 12u) << r.out;
  // Values start in one column.
  const auto value_column = [](const std::string& l) {
    return l.find_first_not_of(' ', l.find("  "));
  };
  for (const auto& l : lines(r.out)) EXPECT_EQ(value_column(l), value_column(lines(r.out)[0])) << l;
}

TEST_F(Comanctl, JsonPrintsTheResultObject) {
  result("status", status_result());
  for (const std::string args : {"--json status", "status --json"}) {
    const CliRun r = run(args);
    ASSERT_EQ(r.status, 0) << args << ": " << r.err;
    EXPECT_EQ(json::parse(r.out), status_result()) << args;
  }
}

TEST_F(Comanctl, SocketFromEnvironment) {
  const CliRun r =
      run_raw("COMAND_SOCKET=" + socket().string() + " " + program().string() + " stop");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().cmd, "stop");
  EXPECT_EQ(r.out, "ok\n");  // an empty result
}

TEST_F(Comanctl, WalkSendsTheVelocity) {
  CliRun r = run("walk --vx 0.2 --vy -0.05 --wz=-0.3");
  ASSERT_EQ(r.status, 0) << r.err;
  Request call = only_call();
  EXPECT_EQ(call.cmd, "walk");
  EXPECT_EQ(call.args, (json{{"vx", 0.2}, {"vy", -0.05}, {"wz", -0.3}}));
  reset_calls();
  r = run("walk --vx 0.1");
  ASSERT_EQ(r.status, 0) << r.err;
  call = only_call();
  EXPECT_EQ(call.args, (json{{"vx", 0.1}, {"vy", 0.0}, {"wz", 0.0}}));
}

TEST_F(Comanctl, SimpleCommands) {
  for (const std::string cmd : {"stop", "estop", "reset", "bus", "status"}) {
    reset_calls();
    const CliRun r = run(cmd);
    ASSERT_EQ(r.status, 0) << cmd << ": " << r.err;
    const Request call = only_call();
    EXPECT_EQ(call.cmd, cmd);
    EXPECT_TRUE(call.args.empty()) << cmd;
  }
}

TEST_F(Comanctl, FaultSendsKindTargetAndCode) {
  struct Case {
    std::string args;
    json expected;
  };
  for (const Case& c : {Case{"fault drive-fault RKneeSag", {{"kind", "drive_fault"}, {"target", "RKneeSag"}}},
                        Case{"fault silence pelvis_imu", {{"kind", "silence"}, {"target", "pelvis_imu"}}},
                        Case{"fault bus-off legs_d", {{"kind", "bus_off"}, {"target", "legs_d"}}},
                        Case{"fault imu-fault --code 20480", {{"kind", "imu_fault"}, {"code", 20480}}},
                        Case{"fault imu-bad-data", {{"kind", "imu_bad_data"}}},
                        Case{"fault clear", {{"kind", "clear"}}}}) {
    reset_calls();
    const CliRun r = run(c.args);
    ASSERT_EQ(r.status, 0) << c.args << ": " << r.err;
    const Request call = only_call();
    EXPECT_EQ(call.cmd, "fault") << c.args;
    EXPECT_EQ(call.args, c.expected) << c.args << ": " << call.args.dump();
  }
  // Checked before anything is sent: exit 2.
  for (const std::string bad : {"fault", "fault melt", "fault drive-fault", "fault bus-off",
                                "fault clear LHipSag", "fault silence LHipSag --code 5",
                                "fault imu-fault --code 70000"}) {
    reset_calls();
    const CliRun r = run(bad);
    EXPECT_EQ(r.status, 2) << bad << ": " << r.err;
    EXPECT_TRUE(calls().empty()) << bad;
  }
  // The daemon's refusal (testing disabled) is printed and exits 1.
  refuse("fault", "fault drive_fault: fault injection is disabled");
  const CliRun r = run("fault drive-fault RKneeSag");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("wrong_state: fault drive_fault: fault injection is disabled"));
}

TEST_F(Comanctl, OutputSendsNodeObjectAndValue) {
  struct Case {
    std::string args;
    json expected;
  };
  for (const Case& c : {Case{"output hand_io 0x6200:01 0xA5", {{"node", "hand_io"}, {"object", "0x6200:01"}, {"value", 165.0}}},
                        Case{"output hand_io 0x6411:03 12.25", {{"node", "hand_io"}, {"object", "0x6411:03"}, {"value", 12.25}}},
                        Case{"output hand_io 0x6411:01 -- -300", {{"node", "hand_io"}, {"object", "0x6411:01"}, {"value", -300.0}}}}) {
    reset_calls();
    const CliRun r = run(c.args);
    ASSERT_EQ(r.status, 0) << c.args << ": " << r.err;
    const Request call = only_call();
    EXPECT_EQ(call.cmd, "output") << c.args;
    EXPECT_EQ(call.args, c.expected) << c.args << ": " << call.args.dump();
  }
  // Checked before anything is sent: exit 2.
  for (const std::string bad : {"output", "output hand_io", "output hand_io 0x6200:01", "output hand_io 0x6200:01 on",
                                "output hand_io 0x6200:01 0x1FFFFFFFF", "output hand_io 0x6200:01 0xZZ",
                                "output hand_io 0x6200:01 1e999"}) {
    reset_calls();
    const CliRun r = run(bad);
    EXPECT_EQ(r.status, 2) << bad << ": " << r.err;
    EXPECT_TRUE(calls().empty()) << bad;
  }
  const CliRun on = run("output hand_io 0x6200:01 on");
  EXPECT_THAT(on.err, HasSubstr("comanctl: output: VALUE 'on' is not a finite number"));
  // The daemon's refusal (its reason) is printed and exits 1.
  refuse("output", "output: node hand_io: output 0x6200:01 'Write output 1h to 8h' (UNSIGNED8): value 256 is out of range [0, 255]");
  const CliRun r = run("output hand_io 0x6200:01 256");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("value 256 is out of range [0, 255]"));
}

TEST_F(Comanctl, LogLevel) {
  const CliRun r = run("log-level debug");
  ASSERT_EQ(r.status, 0) << r.err;
  const Request call = only_call();
  EXPECT_EQ(call.cmd, "log_level");
  EXPECT_EQ(call.args, (json{{"level", "debug"}}));
  const CliRun bad = run("log-level loud");
  EXPECT_EQ(bad.status, 2);
  EXPECT_THAT(bad.err, HasSubstr("loud"));
  EXPECT_EQ(calls().size(), 1u);  // not sent
}

json params() {
  return json::array({
      {{"name", "wbc.w_com"},
       {"value", 10.0},
       {"unit", "1"},
       {"min", 0.0},
       {"max", 1000.0},
       {"doc", "CoM task weight"}},
      {{"name", "gait.step_period_s"},
       {"value", 0.5},
       {"unit", "s"},
       {"min", 0.3},
       {"max", 1.2},
       {"doc", "step duration — both phases"}},
  });
}

TEST_F(Comanctl, GainsListPrintsATable) {
  result("gains_list", {{"params", params()}});
  CliRun r = run("gains list");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().cmd, "gains_list");
  EXPECT_TRUE(only_call().args.empty());
  const auto l = lines(r.out);
  ASSERT_EQ(l.size(), 3u) << r.out;
  EXPECT_EQ(fields(l[0]), (std::vector<std::string>{"name", "value", "unit", "min", "max", "doc"}));
  EXPECT_EQ(fields(l[1]), (std::vector<std::string>{"wbc.w_com", "10", "1", "0", "1000",
                                                    "CoM", "task", "weight"}));
  EXPECT_EQ(fields(l[2])[0], "gait.step_period_s");
  EXPECT_EQ(fields(l[2])[1], "0.5");
  // Columns line up (the doc column starts at the same character on every line; the dash is one
  // character wide although three bytes).
  const auto col = [](const std::string& s, const std::string& word) {
    const auto pos = s.find(word);
    std::size_t chars = 0;
    for (std::size_t k = 0; k < pos; ++k)
      if ((static_cast<unsigned char>(s[k]) & 0xC0) != 0x80) ++chars;
    return chars;
  };
  EXPECT_EQ(col(l[0], "doc"), col(l[1], "CoM"));
  EXPECT_EQ(col(l[0], "doc"), col(l[2], "step duration"));
  EXPECT_EQ(col(l[0], "max"), col(l[1], "1000"));

  reset_calls();
  r = run("gains list wbc.");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().args, (json{{"prefix", "wbc."}}));
  // --json gives the result as it came.
  r = run("--json gains list");
  EXPECT_EQ(json::parse(r.out), (json{{"params", params()}}));
}

TEST_F(Comanctl, BusTableWithNestedCountersAndOtherKeys) {
  result("bus", {{"period_s", 0.001},
                 {"buses",
                  {{{"name", "can0"}, {"load", 0.42}, {"errors", {{"rx", 0}, {"tx", 3}}}},
                   {{"name", "can1"}, {"load", 0.38}, {"errors", {{"rx", 1}, {"tx", 0}}}}}}});
  const CliRun r = run("bus");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto l = lines(r.out);
  ASSERT_EQ(l.size(), 6u) << r.out;
  EXPECT_EQ(fields(l[0]), (std::vector<std::string>{"period_s", "0.001"}));
  EXPECT_EQ(l[1], "");
  EXPECT_EQ(l[2], "buses:");
  EXPECT_EQ(fields(l[3]), (std::vector<std::string>{"name", "errors.rx", "errors.tx", "load"}));
  EXPECT_EQ(fields(l[4]), (std::vector<std::string>{"can0", "0", "3", "0.42"}));
  EXPECT_EQ(fields(l[5]), (std::vector<std::string>{"can1", "1", "0", "0.38"}));
}

TEST_F(Comanctl, GainsGetSetSaveLoad) {
  result("gains_get", params()[0]);
  CliRun r = run("gains get wbc.w_com");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().cmd, "gains_get");
  EXPECT_EQ(only_call().args, (json{{"name", "wbc.w_com"}}));
  EXPECT_THAT(r.out, ::testing::ContainsRegex("value +10\n"));

  reset_calls();
  r =
      run("gains set wbc.w_com=12.5 gait.step_period_s=0.6 est.use_imu=true wbc.k=-3e-2 "
          "mpc.horizon=4");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().cmd, "gains_set");  // one request for all
  EXPECT_EQ(only_call().args, (json{{"values",
                                     {{"wbc.w_com", 12.5},
                                      {"gait.step_period_s", 0.6},
                                      {"est.use_imu", true},
                                      {"wbc.k", -0.03},
                                      {"mpc.horizon", 4}}}}));
  EXPECT_TRUE(only_call().args["values"]["mpc.horizon"].is_number_integer());
  EXPECT_TRUE(only_call().args["values"]["wbc.w_com"].is_number_float());

  reset_calls();
  r = run("gains save");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().cmd, "gains_save");
  EXPECT_TRUE(only_call().args.empty());

  reset_calls();
  r = run("gains save /tmp/comand-gains.yaml");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().args, (json{{"path", "/tmp/comand-gains.yaml"}}));

  reset_calls();
  r = run("gains load config/tuned.yaml");  // relative: resolved against comanctl's cwd
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(only_call().cmd, "gains_load");
  EXPECT_EQ(only_call().args,
            (json{{"path", (std::filesystem::current_path() / "config/tuned.yaml").string()}}));
}

TEST_F(Comanctl, GainsSetValidatesLocally) {
  struct Case {
    std::string args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"gains set foo", "comanctl: gains set: expected NAME=VALUE, got 'foo'\n"},
      {"gains set =3", "comanctl: gains set: expected NAME=VALUE, got '=3'\n"},
      {"gains set a=1 kp=fast",
       "comanctl: gains set: value of 'kp' must be a number or true/false, got 'fast'\n"},
      {"gains set kp=",
       "comanctl: gains set: value of 'kp' must be a number or true/false, got ''\n"},
      {"gains set kp=1e999",
       "comanctl: gains set: value of 'kp' must be a number or true/false, got '1e999'\n"},
      {"gains set kp=1 kp=2", "comanctl: gains set: 'kp' is given twice\n"},
  };
  for (const Case& c : cases) {
    const CliRun r = run(c.args);
    EXPECT_EQ(r.status, 2) << c.args;
    EXPECT_EQ(r.err, c.message) << c.args;
    EXPECT_EQ(r.out, "");
  }
  EXPECT_TRUE(calls().empty());
}

TEST_F(Comanctl, RefusedRequestExitsOne) {
  refuse("walk", "walk: the supervisor is in damping; run 'comanctl reset' first");
  const CliRun r = run("walk --vx 0.2");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err,
            "comanctl: wrong_state: walk: the supervisor is in damping; run 'comanctl "
            "reset' first\n");
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(only_call().cmd, "walk");
  // --json does not change that.
  EXPECT_EQ(run("--json walk").status, 1);
}

TEST_F(Comanctl, BadCommandLineExitsTwo) {
  for (const std::string args :
       {"walk --vx fast", "", "fly", "walk --speed 1", "gains", "gains get", "gains load",
        "--timeout-ms 0 status", "walk --vx nan", "walk --wz=-inf"}) {
    const CliRun r = run(args);
    EXPECT_EQ(r.status, 2) << "'" << args << "': " << r.out << r.err;
    EXPECT_NE(r.err, "") << args;
  }
  EXPECT_THAT(run("walk --vx fast").err, HasSubstr("--vx"));
  EXPECT_EQ(run("walk --vx nan").err, "comanctl: walk: --vx must be a finite number, got nan\n");
  EXPECT_TRUE(calls().empty());
  const CliRun help = run("--help");
  EXPECT_EQ(help.status, 0);
  EXPECT_THAT(help.out, HasSubstr("gains"));
  EXPECT_THAT(help.out, HasSubstr("Exit codes"));
}

TEST_F(Comanctl, NoDaemonExitsThree) {
  const auto missing = dir_ / "missing.sock";
  const CliRun r = run_raw(program().string() + " --socket " + missing.string() + " status");
  EXPECT_EQ(r.status, 3);
  EXPECT_EQ(r.err, "comanctl: cannot connect to " + missing.string() +
                       ": No such file or directory — is comand running?\n");
  EXPECT_EQ(r.out, "");
}

TEST_F(Comanctl, SilentDaemonTimesOutWithThree) {
  // Something listens but never answers.
  const auto path = dir_ / "silent.sock";
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(fd, 4), 0);
  const CliRun r =
      run_raw(program().string() + " --socket " + path.string() + " --timeout-ms 300 status");
  ::close(fd);
  EXPECT_EQ(r.status, 3);
  EXPECT_EQ(r.err, "comanctl: no response from comand on " + path.string() + " within 300 ms\n");
}

// Real numbers are rounded to 6 significant digits for people (--json keeps them exact); integer
// and boolean parameters show their bounds as integers and false/true.
TEST_F(Comanctl, NumbersAreRoundedToTheirMeaning) {
  const json list = json::array({
      {{"name", "gait.com_height_m"}, {"value", 40.77499999999999}, {"unit", "m"}, {"min", 1e-5},
       {"max", 1000000.0}, {"kind", "real"}, {"doc", "real"}},
      {{"name", "wbc.qp_max_iterations"}, {"value", 50}, {"unit", "-"}, {"min", 1.0},
       {"max", 100000.0}, {"kind", "integer"}, {"doc", "integer"}},
      {{"name", "estimator.use_contact"}, {"value", true}, {"unit", "-"}, {"min", 0.0},
       {"max", 1.0}, {"kind", "boolean"}, {"doc", "boolean"}},
      {{"name", "x.small"}, {"value", -0.000123456789}, {"unit", "-"}, {"min", -2.5e-7},
       {"max", 123456789.123}, {"kind", "real"}, {"doc", "small"}},
  });
  result("gains_list", {{"params", list}});
  CliRun r = run("gains list");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto l = lines(r.out);
  ASSERT_EQ(l.size(), 5u) << r.out;
  EXPECT_EQ(fields(l[0]), (std::vector<std::string>{"name", "value", "unit", "min", "max", "kind", "doc"}));
  EXPECT_EQ(fields(l[1]), (std::vector<std::string>{"gait.com_height_m", "40.775", "m", "1e-05",
                                                    "1000000", "real", "real"}));
  EXPECT_EQ(fields(l[2]), (std::vector<std::string>{"wbc.qp_max_iterations", "50", "-", "1",
                                                    "100000", "integer", "integer"}));
  EXPECT_EQ(fields(l[3]), (std::vector<std::string>{"estimator.use_contact", "true", "-", "false",
                                                    "true", "boolean", "boolean"}));
  EXPECT_EQ(fields(l[4]), (std::vector<std::string>{"x.small", "-0.000123457", "-", "-2.5e-07",
                                                    "123456789", "real", "small"}));
  // One parameter (gains get) is formatted the same way.
  result("gains_get", list[1]);
  r = run("gains get wbc.qp_max_iterations");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("min    1\n"));
  EXPECT_THAT(r.out, HasSubstr("max    100000\n"));
  // --json is the daemon's result unchanged.
  r = run("--json gains list");
  EXPECT_EQ(json::parse(r.out), (json{{"params", list}}));
}

TEST_F(Comanctl, UnknownCommandSuggestsTheClosest) {
  struct Case {
    std::string args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"wlak --vx 0.2",
       "comanctl: unknown command 'wlak' (did you mean 'walk'?); commands: status, walk, stop, "
       "estop, reset, bus, log-level, gains, fault, output, calibrate\nRun 'comanctl --help' for usage.\n"},
      {"--timeout-ms 500 stauts",
       "comanctl: unknown command 'stauts' (did you mean 'status'?); commands: status, walk, stop, "
       "estop, reset, bus, log-level, gains, fault, output, calibrate\nRun 'comanctl --help' for usage.\n"},
      {"gains lsit",
       "comanctl: unknown command 'gains lsit' (did you mean 'gains list'?); 'gains' takes: list, "
       "get, set, save, load\nRun 'comanctl --help' for usage.\n"},
      {"fly",
       "comanctl: unknown command 'fly'; commands: status, walk, stop, estop, reset, bus, "
       "log-level, gains, fault, output, calibrate\nRun 'comanctl --help' for usage.\n"},
  };
  for (const Case& c : cases) {
    const CliRun r = run(c.args);
    EXPECT_EQ(r.status, 2) << c.args;
    EXPECT_EQ(r.err, c.message) << c.args;
    EXPECT_EQ(r.out, "");
  }
  EXPECT_TRUE(calls().empty());
}

TEST_F(Comanctl, CalibrateWritesTheOffsetsOfAPoseAtomicallyWithoutTheDaemon) {
  // Emulated drives mounted as the plan says (offsets from its offsets_file) standing at the pose:
  // the offsets comanctl computes from their counts are the plan's own.
  std::ifstream in(test::source_dir() / "config/hal/coman_sim.yaml");
  std::stringstream plan;
  plan << in.rdbuf();
  std::ofstream(dir_ / "plan.yaml") << plan.str() << "offsets_file: mounted.yaml\n";
  std::ofstream(dir_ / "mounted.yaml") << "offsets: {LHipSag: 0.25, RElbj: -0.125}\n";
  std::ofstream(dir_ / "pose.yaml") << "joints: {LHipSag: 0.1, LHipLat: 0, LHipYaw: 0, LKneeSag: 0.3, LAnkLat: 0, LAnkSag: 0, "
                                       "RHipSag: 0, RHipLat: 0, RHipYaw: 0, RKneeSag: 0, RAnkLat: 0, RAnkSag: 0, WaistLat: 0, "
                                       "WaistSag: 0, WaistYaw: 0, LShSag: 0, LShLat: 0, LShYaw: 0, LElbj: 0, RShSag: 0, "
                                       "RShLat: 0, RShYaw: 0, RElbj: -0.5}\n";
  const std::string plan_file = (dir_ / "plan.yaml").string();
  CliRun r = run("calibrate --emulate --bus-plan " + plan_file + " --pose " + (dir_ / "pose.yaml").string() + " --out " +
                 (dir_ / "offsets.yaml").string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("wrote " + (dir_ / "offsets.yaml").string() + " (23 joints)"));
  EXPECT_TRUE(calls().empty());  // the daemon is not involved
  const YAML::Node written = YAML::LoadFile((dir_ / "offsets.yaml").string());
  const double count_rad = 2 * 3.14159265358979 / (4096.0 * 100.0);
  EXPECT_NEAR(written["offsets"]["LHipSag"].as<double>(), 0.25, count_rad);
  EXPECT_NEAR(written["offsets"]["RElbj"].as<double>(), -0.125, count_rad);
  EXPECT_NEAR(written["offsets"]["LKneeSag"].as<double>(), 0.0, count_rad);
  EXPECT_EQ(written["offsets"].size(), 23U);
  for (const auto& e : std::filesystem::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();  // no temporary left
  }
  // Default --out: the plan's offsets_file, replaced in place; the plan loads it.
  r = run("calibrate --emulate --bus-plan " + plan_file + " --pose " + (dir_ / "pose.yaml").string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(slurp(dir_ / "mounted.yaml"), HasSubstr("written by comanctl calibrate"));
  EXPECT_NEAR(YAML::LoadFile((dir_ / "mounted.yaml").string())["offsets"]["LHipSag"].as<double>(), 0.25, count_rad);
  // Errors: an incomplete pose (exit 1, nothing written), no plan (exit 2).
  std::ofstream(dir_ / "half.yaml") << "joints: {LHipSag: 0.1}\n";
  r = run("calibrate --emulate --bus-plan " + plan_file + " --pose " + (dir_ / "half.yaml").string() + " --out " +
          (dir_ / "never.yaml").string());
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("comanctl: calibrate: " + (dir_ / "half.yaml").string() +
                               ": key 'joints': the pose must give every joint; missing: LHipLat"));
  EXPECT_FALSE(std::filesystem::exists(dir_ / "never.yaml"));
  r = run("calibrate --emulate");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--bus-plan is required"));
}

}  // namespace
}  // namespace comand::daemon
