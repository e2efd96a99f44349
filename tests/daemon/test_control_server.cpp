// daemon/control_protocol.*, control_server.*, control_client.*: the control socket. A server on a
// temporary socket with a fake handler: requests reach the handler with their parsed arguments,
// malformed ones are answered with the right code and never reach it, clients are served
// independently, the socket file is created, protected and removed as documented.

#include "daemon/atomic_file.hpp"
#include "daemon/control_client.hpp"
#include "daemon/control_files.hpp"
#include "daemon/control_handler.hpp"
#include "daemon/control_protocol.hpp"
#include "daemon/control_server.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <grp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace comand::daemon {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

// A hang guard for reads in these tests (not a speed requirement).
constexpr int kGuardMs = 10000;

class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "comand-ctl-XXXXXX").string();
    if (::mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Records every request; answers by command: a result, a RequestError or a runtime_error.
class FakeHandler {
 public:
  json operator()(const Request& r) {
    std::unique_lock lock(mutex_);
    calls_.push_back(r);
    if (r.cmd == held_) {
      ++holding_;
      cv_.notify_all();
      cv_.wait(lock, [&] { return held_.empty(); });
    }
    if (const auto it = refuse_.find(r.cmd); it != refuse_.end())
      throw RequestError(it->second.first, it->second.second);
    if (const auto it = crash_.find(r.cmd); it != crash_.end())
      throw std::runtime_error(it->second);
    if (const auto it = results_.find(r.cmd); it != results_.end()) return it->second;
    return json{{"echo_cmd", r.cmd}, {"echo_args", r.args}};
  }
  void refuse(const std::string& cmd, ErrorCode code, const std::string& message) {
    std::lock_guard lock(mutex_);
    refuse_[cmd] = {code, message};
  }
  void crash(const std::string& cmd, const std::string& what) {
    std::lock_guard lock(mutex_);
    crash_[cmd] = what;
  }
  void result(const std::string& cmd, json j) {
    std::lock_guard lock(mutex_);
    results_[cmd] = std::move(j);
  }
  std::vector<Request> calls() {
    std::lock_guard lock(mutex_);
    return calls_;
  }
  // Requests `cmd` block in the handler until release().
  void hold(const std::string& cmd) {
    std::lock_guard lock(mutex_);
    held_ = cmd;
  }
  void wait_until_holding(int n) {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return holding_ >= n; });
  }
  void release() {
    std::lock_guard lock(mutex_);
    held_.clear();
    cv_.notify_all();
  }
  bool called(const std::string& cmd) {
    std::lock_guard lock(mutex_);
    return std::any_of(calls_.begin(), calls_.end(), [&](const Request& r) { return r.cmd == cmd; });
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  std::string held_;
  int holding_ = 0;
  std::vector<Request> calls_;
  std::map<std::string, std::pair<ErrorCode, std::string>> refuse_;
  std::map<std::string, std::string> crash_;
  std::map<std::string, json> results_;
};

// A raw protocol connection, for what ControlClient would never send.
class RawConnection {
 public:
  explicit RawConnection(const std::filesystem::path& path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
    if (::connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0)
      throw std::runtime_error("connect failed: " + std::string(std::strerror(errno)));
  }
  ~RawConnection() { ::close(fd_); }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;

  void send(const std::string& data) {
    std::size_t sent = 0;
    while (sent < data.size()) {
      const ssize_t n = ::send(fd_, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) throw std::runtime_error("send failed");
      sent += static_cast<std::size_t>(n);
    }
  }
  void shutdown_write() { ::shutdown(fd_, SHUT_WR); }
  [[nodiscard]] int fd() const { return fd_; }
  // The next line, without its newline; "" when the connection closed or the guard expired.
  std::string read_line() {
    for (;;) {
      if (const auto nl = buffer_.find('\n'); nl != std::string::npos) {
        std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return line;
      }
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, kGuardMs) <= 0) return "";
      char buf[4096];
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) return "";
      buffer_.append(buf, static_cast<std::size_t>(n));
    }
  }
  json read_json() {
    const std::string line = read_line();
    if (line.empty()) return json();
    return json::parse(line);
  }
  // True when the server closed the connection (EOF or reset) with nothing more to read.
  bool closed_by_server() {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, kGuardMs) <= 0) return false;
    char c = 0;
    return ::recv(fd_, &c, 1, 0) <= 0 && buffer_.empty();
  }

 private:
  int fd_ = -1;
  std::string buffer_;
};

class ControlServerTest : public ::testing::Test {
 protected:
  void SetUp() override { options_.socket_path = dir_.path() / "comand.sock"; }
  void start() {
    server_ =
        std::make_unique<ControlServer>(options_, [this](const Request& r) { return handler_(r); });
    server_->start();
  }
  json request(const std::string& cmd, json args = json::object()) {
    ControlClient client(options_.socket_path, std::chrono::milliseconds(kGuardMs));
    return client.request(cmd, std::move(args));
  }

  TempDir dir_;
  ControlServerOptions options_;
  FakeHandler handler_;
  std::unique_ptr<ControlServer> server_;
};

// ---- the protocol, without a socket ------------------------------------------------------------

TEST(ControlProtocol, ErrorCodeNamesRoundTrip) {
  for (ErrorCode c : {ErrorCode::bad_request, ErrorCode::unknown_command,
                      ErrorCode::invalid_argument, ErrorCode::wrong_state, ErrorCode::internal,
                      ErrorCode::permission_denied, ErrorCode::too_large}) {
    const auto back = parse_error_code(error_code_name(c));
    ASSERT_TRUE(back.has_value()) << error_code_name(c);
    EXPECT_EQ(*back, c);
  }
  EXPECT_EQ(error_code_name(ErrorCode::wrong_state), "wrong_state");
  EXPECT_FALSE(parse_error_code("nope").has_value());
}

TEST(ControlProtocol, CommandTableHasTheContractCommands) {
  std::vector<std::string> names;
  for (const CommandSpec& c : commands()) names.emplace_back(c.name);
  EXPECT_THAT(names, ::testing::ElementsAre("status", "walk", "stop", "estop", "reset",
                                            "gains_list", "gains_get", "gains_set", "gains_save",
                                            "gains_load", "bus", "log_level", "fault", "output"));
  ASSERT_NE(find_command("gains_set"), nullptr);
  EXPECT_EQ(find_command("gains_set")->args.size(), 1u);
  EXPECT_EQ(find_command("fly"), nullptr);
}

TEST(ControlProtocol, WalkArgumentsDefaultToZero) {
  json id;
  const Request r = parse_request(R"({"cmd": "walk", "args": {"vx": 0.25}, "id": 7})", id);
  EXPECT_EQ(r.cmd, "walk");
  EXPECT_DOUBLE_EQ(r.args["vx"].get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(r.args["vy"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(r.args["wz"].get<double>(), 0.0);
  EXPECT_EQ(id, json(7));
  EXPECT_EQ(r.id, json(7));
}

TEST(ControlProtocol, ArgsMayBeOmittedOrNull) {
  json id;
  EXPECT_TRUE(parse_request(R"({"cmd": "status"})", id).args.empty());
  EXPECT_TRUE(parse_request(R"({"cmd": "status", "args": null})", id).args.empty());
  EXPECT_TRUE(id.is_null());
  // Extra top-level fields are allowed (the protocol may grow).
  EXPECT_EQ(parse_request(R"({"cmd": "stop", "args": {}, "client": "x"})", id).cmd, "stop");
}

struct BadCase {
  std::string line;
  ErrorCode code;
  std::string message_part;
};

std::vector<BadCase> bad_cases() {
  return {
      {"this is not json", ErrorCode::bad_request, "not valid JSON"},
      {"{\"cmd\": \"status\"", ErrorCode::bad_request, "not valid JSON"},
      {"[1, 2]", ErrorCode::bad_request, "must be a JSON object, got array"},
      {"42", ErrorCode::bad_request, "must be a JSON object, got number"},
      {R"({"args": {}})", ErrorCode::bad_request, "no \"cmd\" field"},
      {R"({"cmd": 3})", ErrorCode::bad_request, "\"cmd\" must be a string, got number"},
      {R"({"cmd": "fly"})", ErrorCode::unknown_command, "unknown command 'fly'; expected one of"},
      {R"({"cmd": "status", "args": [1]})", ErrorCode::bad_request,
       "status: \"args\" must be an object, got array"},
      {R"({"cmd": "walk", "args": {"vx": "fast"}})", ErrorCode::bad_request,
       "walk: args.vx must be a number, got string \"fast\""},
      {R"({"cmd": "walk", "args": {"vx": true}})", ErrorCode::bad_request,
       "walk: args.vx must be a number, got boolean"},
      {R"({"cmd": "walk", "args": {"speed": 1}})", ErrorCode::invalid_argument,
       "walk: unknown argument 'speed'; expected vx, vy, wz"},
      {R"({"cmd": "status", "args": {"verbose": true}})", ErrorCode::invalid_argument,
       "status: unknown argument 'verbose'; expected no arguments"},
      {R"({"cmd": "gains_get", "args": {}})", ErrorCode::bad_request,
       "gains_get: missing required argument args.name"},
      {R"({"cmd": "gains_get", "args": {"name": 5}})", ErrorCode::bad_request,
       "gains_get: args.name must be a string, got number"},
      {R"({"cmd": "gains_set", "args": {"values": [1]}})", ErrorCode::bad_request,
       "gains_set: args.values must be an object"},
      {R"({"cmd": "gains_set", "args": {"values": {}}})", ErrorCode::invalid_argument,
       "gains_set: args.values is empty"},
      {R"({"cmd": "gains_set", "args": {"values": {"wbc.kp": "high"}}})", ErrorCode::bad_request,
       "gains_set: args.values.wbc.kp must be a number or a boolean, got string"},
      {R"({"cmd": "gains_load", "args": {}})", ErrorCode::bad_request,
       "gains_load: missing required argument args.path"},
      {R"({"cmd": "gains_list", "args": {"prefix": 1}})", ErrorCode::bad_request,
       "gains_list: args.prefix must be a string"},
      {R"({"cmd": "log_level", "args": {"level": "loud"}})", ErrorCode::invalid_argument,
       "log_level: unknown level 'loud'; expected one of trace, debug, info, warn, error, "
       "critical, off"},
  };
}

TEST(ControlProtocol, MalformedRequestsNeverReachTheHandler) {
  int calls = 0;
  const RequestHandler handler = [&](const Request&) {
    ++calls;
    return json::object();
  };
  for (const BadCase& c : bad_cases()) {
    const json r = respond(c.line, PeerCredentials{}, handler);
    EXPECT_EQ(r["ok"], false) << c.line;
    EXPECT_EQ(r["error"]["code"], std::string(error_code_name(c.code))) << c.line;
    EXPECT_THAT(r["error"]["message"].get<std::string>(), HasSubstr(c.message_part)) << c.line;
  }
  EXPECT_EQ(calls, 0);
}

TEST(ControlProtocol, HandlerErrorsBecomeResponses) {
  const PeerCredentials peer{};
  const json refused = respond(R"({"cmd": "walk", "id": "a"})", peer, [](const Request&) -> json {
    throw RequestError(ErrorCode::wrong_state, "walk: not allowed in damping; run reset first");
  });
  EXPECT_EQ(refused["ok"], false);
  EXPECT_EQ(refused["error"]["code"], "wrong_state");
  EXPECT_EQ(refused["error"]["message"], "walk: not allowed in damping; run reset first");
  EXPECT_EQ(refused["id"], "a");

  const json crashed = respond(R"({"cmd": "bus"})", peer, [](const Request&) -> json {
    throw std::runtime_error("bus 2 is gone");
  });
  EXPECT_EQ(crashed["error"]["code"], "internal");
  EXPECT_EQ(crashed["error"]["message"], "bus: bus 2 is gone");
  EXPECT_FALSE(crashed.contains("id"));

  const json not_object =
      respond(R"({"cmd": "bus"})", peer, [](const Request&) { return json::array({1}); });
  EXPECT_EQ(not_object["error"]["code"], "internal");
  EXPECT_THAT(not_object["error"]["message"].get<std::string>(), HasSubstr("array"));

  const json null_result =
      respond(R"({"cmd": "stop"})", peer, [](const Request&) { return json(); });
  EXPECT_EQ(null_result["ok"], true);
  EXPECT_EQ(null_result["result"], json::object());
}

TEST(ControlProtocol, ToLineIsOneLine) {
  const std::string line = to_line(json{{"a", "x\ny"}, {"b", {1, 2}}});
  EXPECT_EQ(line.back(), '\n');
  EXPECT_EQ(line.find('\n'), line.size() - 1);
  EXPECT_EQ(json::parse(line), (json{{"a", "x\ny"}, {"b", {1, 2}}}));
}

// ---- permission decision -----------------------------------------------------------------------

TEST(PeerAllowed, RootAndOwnerAlwaysGroupOnlyWhenConfigured) {
  const uid_t self = 1000;
  const std::vector<gid_t> none;
  const std::vector<gid_t> supplementary = {27, 150, 300};
  EXPECT_TRUE(peer_allowed({1, 0, 0}, self, std::nullopt, none));        // root
  EXPECT_TRUE(peer_allowed({1, 1000, 1000}, self, std::nullopt, none));  // the daemon's uid
  EXPECT_FALSE(peer_allowed({1, 1001, 1001}, self, std::nullopt, supplementary));
  EXPECT_TRUE(peer_allowed({1, 1001, 150}, self, gid_t{150}, none));            // primary group
  EXPECT_TRUE(peer_allowed({1, 1001, 1001}, self, gid_t{150}, supplementary));  // supplementary
  EXPECT_FALSE(peer_allowed({1, 1001, 1001}, self, gid_t{151}, supplementary));
  EXPECT_FALSE(peer_allowed({1, 1001, 1001}, self, gid_t{150}, none));
}

TEST(PeerAllowed, SupplementaryGroupsComeFromTheSocketNotProc) {
  // SO_PEERGROUPS records the groups at connect(): they are known after the peer has exited, where
  // /proc/<pid>/status is gone (and under ProtectProc=invisible it is never visible).
  TempDir dir;
  const auto path = dir.path() / "g.sock";
  const int listener = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
  ASSERT_EQ(::bind(listener, reinterpret_cast<const sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(listener, 4), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    _exit(::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0 ? 0 : 1);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);  // the peer is gone before we look
  ASSERT_EQ(WEXITSTATUS(status), 0);
  const int fd = ::accept(listener, nullptr, nullptr);
  ASSERT_GE(fd, 0);
  std::vector<gid_t> expected(static_cast<std::size_t>(::getgroups(0, nullptr)));
  ASSERT_EQ(::getgroups(static_cast<int>(expected.size()), expected.data()),
            static_cast<int>(expected.size()));
  std::vector<gid_t> got = peer_supplementary_groups(fd);
  std::sort(expected.begin(), expected.end());
  std::sort(got.begin(), got.end());
  EXPECT_EQ(got, expected);
  EXPECT_TRUE(peer_supplementary_groups(-1).empty());
  ::close(fd);
  ::close(listener);
}

// ---- the handler while comand starts (control_handler.hpp) -----------------------------------

TEST(StartupGate, LatchesEstopServesStatusRefusesTheRestUntilAttached) {
  StartupGate gate;
  const RequestHandler h = gate.handler();
  Request r;
  r.cmd = "status";
  EXPECT_EQ(h(r), (json{{"state", "init"}, {"estop_latched", false}}));
  r.cmd = "walk";
  try {
    (void)h(r);
    FAIL() << "walk served while starting";
  } catch (const RequestError& e) {
    EXPECT_EQ(e.code, ErrorCode::wrong_state);
    EXPECT_THAT(std::string(e.what()), HasSubstr("comand is starting"));
  }
  r.cmd = "estop";
  EXPECT_EQ(h(r), (json{{"accepted", true}, {"state", "init"}}));
  EXPECT_TRUE(gate.estop_latched());
  int estops = 0;
  std::vector<std::string> forwarded;
  gate.attach(
      [&](const Request& q) {
        forwarded.push_back(q.cmd);
        return json{{"real", true}};
      },
      [&] { ++estops; });
  EXPECT_EQ(estops, 1);  // the latched estop reaches the runtime at attach()
  r.cmd = "walk";
  EXPECT_EQ(h(r), (json{{"real", true}}));
  r.cmd = "estop";
  EXPECT_EQ(h(r), (json{{"real", true}}));
  EXPECT_EQ(forwarded, (std::vector<std::string>{"walk", "estop"}));
  EXPECT_EQ(estops, 1);
}

// ---- files the socket touches (atomic_file.*, control_files.*) --------------------------------

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(AtomicFile, TemporaryFileCannotBePlantedOrRedirected) {
  TempDir dir;
  const auto victim = dir.path() / "victim";
  std::ofstream(victim) << "root only\n";
  // The old temporary name was predictable (.NAME.tmp.PID) and opened following symlinks.
  const auto planted = dir.path() / (".g.yaml.tmp." + std::to_string(::getpid()));
  std::filesystem::create_symlink(victim, planted);
  write_file_atomically(dir.path() / "g.yaml", "new content\n");
  EXPECT_EQ(slurp(victim), "root only\n");
  EXPECT_EQ(slurp(dir.path() / "g.yaml"), "new content\n");
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) names.push_back(e.path().filename());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{planted.filename().string(), "g.yaml", "victim"}));
  // Replacing a symlinked target replaces the link, never the file it points to.
  std::filesystem::create_symlink(victim, dir.path() / "l.yaml");
  write_file_atomically(dir.path() / "l.yaml", "x\n");
  EXPECT_EQ(slurp(victim), "root only\n");
  EXPECT_FALSE(std::filesystem::is_symlink(dir.path() / "l.yaml"));
}

TEST(GainsFiles, SizeLimitExtensionAndConfinement) {
  TempDir dir;
  GainsFilePolicy policy;
  policy.directories = {dir.path()};
  policy.max_bytes = 1024;
  std::ofstream(dir.path() / "big.yaml") << std::string(2000, '#');
  const auto loc = locate_gains_file(policy, dir.path() / "big.yaml");
  EXPECT_EQ(loc.relative, "big.yaml");
  try {
    (void)read_gains_file(policy, loc);
    FAIL() << "an oversize file was read";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("is 2000 bytes; gains files are limited to 1024 bytes"));
  }
  EXPECT_THROW((void)locate_gains_file(policy, "relative.yaml"), std::runtime_error);
  EXPECT_THROW((void)locate_gains_file(policy, dir.path() / "g.txt"), std::runtime_error);
  EXPECT_THROW((void)locate_gains_file(policy, dir.path() / ".." / "g.yaml"), std::runtime_error);
  EXPECT_THROW((void)locate_gains_file(GainsFilePolicy{}, dir.path() / "g.yaml"), std::runtime_error);
  EXPECT_THROW((void)locate_gains_file(policy, dir.path()), std::runtime_error);
}

TEST(GainsFiles, ParsingIsStrictAndNeverQuotesTheFile) {
  const auto ok = parse_gains_yaml("wbc:\n  w_sigma: 1500\n", "g.yaml");
  ASSERT_EQ(ok.size(), 1u);
  EXPECT_EQ(ok[0].first, "wbc.w_sigma");
  EXPECT_EQ(ok[0].second, 1500.0);
  struct Bad {
    std::string text, expect;
  };
  for (const Bad& b : std::vector<Bad>{
           {"wbc:\n  w_sigma: 1000\nwbc:\n  w_com: 1\n", "g.yaml:3:1: duplicate key 'wbc'"},
           {"wbc: {w_sigma: 1, w_sigma: 2}\n", "duplicate key 'wbc.w_sigma'"},
           {"wbc.w_sigma: 1\nwbc: {w_sigma: 2}\n", "parameter 'wbc.w_sigma' is given twice"},
           {"zz_secret_key: 1\n", "g.yaml:1:1: unknown parameter"},
           {"wbc: {w_sigma: zz_secret_value}\n", "parameter 'wbc.w_sigma': expected a number"},
           {"wbc: {w_sigma: -1e300}\n", "value out of range"},
           {"[zz_secret, 1]\n", "expected a map of parameters"},
           {"wbc: {w_sigma: [1\n", "not valid YAML"},
       }) {
    try {
      (void)parse_gains_yaml(b.text, "g.yaml");
      FAIL() << b.text;
    } catch (const std::runtime_error& e) {
      EXPECT_THAT(std::string(e.what()), HasSubstr(b.expect)) << b.text;
      EXPECT_THAT(std::string(e.what()), ::testing::Not(HasSubstr("zz_secret"))) << b.text;
    }
  }
}

// ---- the live server -----------------------------------------------------------------------

TEST_F(ControlServerTest, EveryCommandReachesTheHandlerWithItsArgs) {
  start();
  const std::vector<std::pair<std::string, json>> sent = {
      {"status", json::object()},
      {"walk", {{"vx", 0.2}, {"vy", -0.05}, {"wz", 0.3}}},
      {"stop", json::object()},
      {"estop", json::object()},
      {"reset", json::object()},
      {"gains_list", {{"prefix", "wbc."}}},
      {"gains_get", {{"name", "wbc.w_com"}}},
      {"gains_set", {{"values", {{"wbc.w_com", 12.5}, {"gait.double_support", true}}}}},
      {"gains_save", {{"path", "/tmp/g.yaml"}}},
      {"gains_load", {{"path", "/tmp/g.yaml"}}},
      {"bus", json::object()},
      {"log_level", {{"level", "debug"}}},
  };
  ControlClient client(options_.socket_path, std::chrono::milliseconds(kGuardMs));
  for (const auto& [cmd, args] : sent) {
    const json r = client.request(cmd, args);
    ASSERT_EQ(r["ok"], true) << cmd << ": " << r.dump();
    EXPECT_EQ(r["result"]["echo_cmd"], cmd);
    EXPECT_EQ(r["result"]["echo_args"], args);
  }
  const auto calls = handler_.calls();
  ASSERT_EQ(calls.size(), sent.size());
  for (std::size_t k = 0; k < sent.size(); ++k) {
    EXPECT_EQ(calls[k].cmd, sent[k].first);
    EXPECT_EQ(calls[k].args, sent[k].second) << calls[k].cmd;
    EXPECT_EQ(calls[k].peer.uid, ::geteuid());
    EXPECT_EQ(calls[k].peer.gid, ::getegid());
    EXPECT_EQ(calls[k].peer.pid, ::getpid());
    EXPECT_EQ(calls[k].id, json(k + 1));  // ControlClient numbers its requests
  }
  EXPECT_EQ(server_->connections_accepted(), 1u);  // one connection for all twelve
}

TEST_F(ControlServerTest, MalformedRequestsOverTheSocket) {
  start();
  RawConnection c(options_.socket_path);
  for (const BadCase& bad : bad_cases()) {
    c.send(bad.line + "\n");
    const json r = c.read_json();
    ASSERT_TRUE(r.is_object()) << bad.line;
    EXPECT_EQ(r["ok"], false) << bad.line;
    EXPECT_EQ(r["error"]["code"], std::string(error_code_name(bad.code))) << bad.line;
    EXPECT_THAT(r["error"]["message"].get<std::string>(), HasSubstr(bad.message_part));
  }
  EXPECT_TRUE(handler_.calls().empty());
  // The connection survives malformed requests.
  c.send("{\"cmd\": \"status\", \"id\": 1}\n");
  EXPECT_EQ(c.read_json()["ok"], true);
  EXPECT_EQ(handler_.calls().size(), 1u);
}

TEST_F(ControlServerTest, HandlerRefusalsAndCrashesAreAnswered) {
  handler_.refuse("walk", ErrorCode::wrong_state, "walk: the supervisor is in damping");
  handler_.crash("bus", "cannot read the bus counters");
  start();
  const json refused = request("walk", {{"vx", 0.1}});
  EXPECT_EQ(refused["ok"], false);
  EXPECT_EQ(refused["error"]["code"], "wrong_state");
  EXPECT_EQ(refused["error"]["message"], "walk: the supervisor is in damping");
  const json crashed = request("bus");
  EXPECT_EQ(crashed["error"]["code"], "internal");
  EXPECT_EQ(crashed["error"]["message"], "bus: cannot read the bus counters");
  // The server thread survives both.
  EXPECT_EQ(request("status")["ok"], true);
}

TEST_F(ControlServerTest, SeveralRequestsOnOneConnectionAnsweredInOrder) {
  start();
  RawConnection c(options_.socket_path);
  // One write carrying four requests (one malformed, one blank line that is skipped), then a
  // request split over two writes.
  c.send(
      "{\"cmd\": \"status\", \"id\": 1}\n{\"cmd\": \"walk\", \"args\": {\"vx\": 0.1}, \"id\": 2}\n"
      "\n{\"cmd\": 5, \"id\": 3}\r\n{\"cmd\": \"stop\", \"id\": 4}\n{\"cmd\": \"bu");
  c.send("s\", \"id\": 5}\n");
  std::vector<json> ids;
  for (int k = 0; k < 5; ++k) ids.push_back(c.read_json()["id"]);
  EXPECT_EQ(ids, (std::vector<json>{1, 2, 3, 4, 5}));
  const auto calls = handler_.calls();
  ASSERT_EQ(calls.size(), 4u);
  EXPECT_EQ(calls[0].cmd, "status");
  EXPECT_EQ(calls[1].cmd, "walk");
  EXPECT_EQ(calls[2].cmd, "stop");
  EXPECT_EQ(calls[3].cmd, "bus");
}

TEST_F(ControlServerTest, IdIsEchoedWhateverItsType) {
  start();
  RawConnection c(options_.socket_path);
  for (const json& id : {json(17), json("req-a"), json({{"n", 1}}), json(2.5)}) {
    c.send(to_line(json{{"cmd", "status"}, {"id", id}}));
    EXPECT_EQ(c.read_json()["id"], id);
    c.send(to_line(json{{"cmd", "nope"}, {"id", id}}));  // errors echo it too
    const json e = c.read_json();
    EXPECT_EQ(e["error"]["code"], "unknown_command");
    EXPECT_EQ(e["id"], id);
  }
  c.send("{\"cmd\": \"status\"}\n");
  EXPECT_FALSE(c.read_json().contains("id"));
}

TEST_F(ControlServerTest, LastRequestWithoutNewlineIsAnsweredAtEndOfInput) {
  start();
  RawConnection c(options_.socket_path);
  c.send("{\"cmd\": \"estop\", \"id\": 9}");
  c.shutdown_write();
  const json r = c.read_json();
  EXPECT_EQ(r["ok"], true);
  EXPECT_EQ(r["id"], 9);
  EXPECT_TRUE(c.closed_by_server());
  ASSERT_EQ(handler_.calls().size(), 1u);
  EXPECT_EQ(handler_.calls()[0].cmd, "estop");
}

TEST_F(ControlServerTest, OversizeLineIsRefusedAndClosed) {
  options_.max_request_bytes = 1024;
  start();
  {
    RawConnection c(options_.socket_path);
    c.send(R"({"cmd": "gains_get", "args": {"name": ")" + std::string(2000, 'k') + "\"}}\n");
    const json r = c.read_json();
    EXPECT_EQ(r["error"]["code"], "too_large");
    EXPECT_THAT(r["error"]["message"].get<std::string>(), HasSubstr("limit of 1024 bytes"));
    EXPECT_TRUE(c.closed_by_server());
  }
  {
    RawConnection c(options_.socket_path);  // no newline at all: refused once over the limit
    c.send(std::string(1500, ' '));
    EXPECT_EQ(c.read_json()["error"]["code"], "too_large");
    EXPECT_TRUE(c.closed_by_server());
  }
  EXPECT_TRUE(handler_.calls().empty());
  // A request just under the limit is fine.
  const std::string name(1024 - 60, 'k');
  EXPECT_EQ(request("gains_get", {{"name", name}})["ok"], true);
}

TEST_F(ControlServerTest, StuckClientDoesNotBlockOthers) {
  start();
  RawConnection stuck(options_.socket_path);
  stuck.send("{\"cmd\": \"walk\", \"args\": {\"vx\": 0.");  // and never finishes the line
  RawConnection silent(options_.socket_path);
  // Sends many requests and never reads the answers.
  std::string many;
  for (int k = 0; k < 2000; ++k)
    many += "{\"cmd\": \"status\", \"id\": " + std::to_string(k) + "}\n";
  silent.send(many);
  for (int k = 0; k < 3; ++k) {
    const json r = request("gains_get", {{"name", "n" + std::to_string(k)}});
    EXPECT_EQ(r["ok"], true);
    EXPECT_EQ(r["result"]["echo_args"]["name"], "n" + std::to_string(k));
  }
  // The stuck client is still served once it completes its line.
  stuck.send("1}, \"id\": \"late\"}\n");
  const json late = stuck.read_json();
  EXPECT_EQ(late["id"], "late");
  EXPECT_EQ(late["ok"], true);
  const auto calls = handler_.calls();
  EXPECT_EQ(calls.back().cmd, "walk");
  EXPECT_DOUBLE_EQ(calls.back().args["vx"].get<double>(), 0.1);
}

TEST_F(ControlServerTest, ConcurrentClientsFromThreads) {
  start();
  constexpr int kThreads = 4;
  constexpr int kRequests = 25;
  std::vector<std::thread> threads;
  std::array<int, kThreads> ok{};
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      ControlClient client(options_.socket_path, std::chrono::milliseconds(kGuardMs));
      for (int k = 0; k < kRequests; ++k) {
        const json r = client.request("gains_get", {{"name", std::to_string(t * 1000 + k)}});
        if (r["ok"] == true && r["result"]["echo_args"]["name"] == std::to_string(t * 1000 + k))
          ++ok[static_cast<std::size_t>(t)];
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < kThreads; ++t) EXPECT_EQ(ok[static_cast<std::size_t>(t)], kRequests);
  EXPECT_EQ(handler_.calls().size(), static_cast<std::size_t>(kThreads * kRequests));
}

TEST_F(ControlServerTest, FullServerStillTakesEstopInAReservedSlot) {
  options_.max_clients = 2;
  options_.reserved_clients = 1;
  start();
  RawConnection a(options_.socket_path);
  RawConnection b(options_.socket_path);
  a.send("{\"cmd\": \"status\"}\n");  // both are accepted and served
  b.send("{\"cmd\": \"status\"}\n");
  EXPECT_EQ(a.read_json()["ok"], true);
  EXPECT_EQ(b.read_json()["ok"], true);
  // The general slots are taken (and stay idle): a third connection serves estop and status only.
  RawConnection third(options_.socket_path);
  third.send("{\"cmd\": \"walk\", \"id\": 1}\n{\"cmd\": \"estop\", \"id\": 2}\n");
  const json refused = third.read_json();
  EXPECT_EQ(refused["id"], 1);
  EXPECT_EQ(refused["error"]["code"], "internal");
  EXPECT_THAT(refused["error"]["message"].get<std::string>(), HasSubstr("too many control connections"));
  EXPECT_THAT(refused["error"]["message"].get<std::string>(), HasSubstr("reserved slot"));
  const json estop = third.read_json();
  EXPECT_EQ(estop["id"], 2);
  EXPECT_EQ(estop["ok"], true);
  // A fourth takes the reserved slot over: the oldest reserved connection is closed.
  RawConnection fourth(options_.socket_path);
  fourth.send("{\"cmd\": \"estop\", \"id\": 3}\n");
  EXPECT_EQ(fourth.read_json()["ok"], true);
  EXPECT_EQ(third.read_json()["error"]["code"], "internal");  // told why, then closed
  EXPECT_TRUE(third.closed_by_server());
  const auto calls = handler_.calls();
  EXPECT_EQ(std::count_if(calls.begin(), calls.end(), [](const Request& r) { return r.cmd == "estop"; }), 2);
  EXPECT_EQ(std::count_if(calls.begin(), calls.end(), [](const Request& r) { return r.cmd == "walk"; }), 0);
}

TEST_F(ControlServerTest, IdleAndHalfSentConnectionsTimeOut) {
  options_.idle_timeout_ms = 50;
  options_.read_timeout_ms = 50;
  start();
  RawConnection idle(options_.socket_path);
  const json r = idle.read_json();  // blocks until the server gives up on it
  EXPECT_EQ(r["error"]["code"], "bad_request");
  EXPECT_THAT(r["error"]["message"].get<std::string>(), HasSubstr("no request for 50 ms"));
  EXPECT_TRUE(idle.closed_by_server());
  RawConnection partial(options_.socket_path);
  partial.send("{\"cmd\": \"sta");
  const json p = partial.read_json();
  EXPECT_THAT(p["error"]["message"].get<std::string>(), HasSubstr("not completed within 50 ms"));
  EXPECT_TRUE(partial.closed_by_server());
  EXPECT_EQ(server_->connections_timed_out(), 2u);
  EXPECT_TRUE(handler_.calls().empty());
}

TEST_F(ControlServerTest, ClientThatNeverReadsIsDisconnectedAndMemoryStaysBounded) {
  options_.write_timeout_ms = 100;
  options_.max_output_bytes = 16 * 1024;
  handler_.result("status", json{{"padding", std::string(1000, 'x')}});
  start();
  RawConnection greedy(options_.socket_path);
  // Pipeline requests without reading, until the server stops taking them (send would block).
  std::string req;
  for (int k = 0; k < 64; ++k) req += "{\"cmd\": \"status\"}\n";
  std::size_t sent = 0;
  for (;;) {  // until the socket buffers are full (EAGAIN)
    const ssize_t n = ::send(greedy.fd(), req.data(), req.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n <= 0) break;
    sent += static_cast<std::size_t>(n);
  }
  const std::size_t requests_sent = sent / (req.size() / 64);
  // The server disconnects it once its answers make no progress for write_timeout_ms.
  while (server_->connections_timed_out() == 0) std::this_thread::yield();
  const std::size_t answered = handler_.calls().size();
  EXPECT_LT(answered, requests_sent);
  // Answered at most: max_output_bytes queued plus what the kernel buffers took (~200 kB).
  EXPECT_LT(answered, 500u);
  EXPECT_EQ(request("status")["ok"], true);  // and the server is responsive
}

TEST_F(ControlServerTest, SlowRequestNeverDelaysEstop) {
  handler_.hold("gains_set");
  start();
  RawConnection slow(options_.socket_path);
  slow.send(to_line(json{{"cmd", "gains_set"}, {"args", {{"values", {{"a", 1}}}}}, {"id", 1}}));
  handler_.wait_until_holding(1);
  // Another connection: estop and status are answered while gains_set is still in the handler.
  EXPECT_EQ(request("estop")["ok"], true);
  EXPECT_EQ(request("status")["ok"], true);
  // The same connection: its estop acts at once, its answer follows the gains_set answer.
  slow.send(to_line(json{{"cmd", "estop"}, {"id", 2}}));
  auto estops = [&] {
    const auto calls = handler_.calls();
    return std::count_if(calls.begin(), calls.end(), [](const Request& r) { return r.cmd == "estop"; });
  };
  while (estops() < 2) std::this_thread::yield();
  handler_.release();
  EXPECT_EQ(slow.read_json()["id"], 1);
  EXPECT_EQ(slow.read_json()["id"], 2);
}

TEST_F(ControlServerTest, SocketFileModeGroupAndParentDirectory) {
  options_.socket_path = dir_.path() / "run" / "comand" / "comand.sock";
  options_.group = ::getegid();
  start();
  struct stat st {};
  ASSERT_EQ(::lstat(options_.socket_path.c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 07777, 0660u);
  EXPECT_EQ(st.st_gid, ::getegid());
  for (const auto& d : {dir_.path() / "run", dir_.path() / "run" / "comand"}) {
    ASSERT_EQ(::stat(d.c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 07777, 0750u) << d;
  }
  server_->stop();
  EXPECT_FALSE(std::filesystem::exists(options_.socket_path));

  options_.mode = 0600;
  options_.group.reset();
  start();
  ASSERT_EQ(::lstat(options_.socket_path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0600u);
  EXPECT_EQ(request("status")["ok"], true);
}

TEST_F(ControlServerTest, StopUnlinksTheSocketAndIsIdempotent) {
  start();
  EXPECT_TRUE(server_->running());
  EXPECT_TRUE(std::filesystem::exists(options_.socket_path));
  RawConnection open_client(options_.socket_path);
  server_->stop();
  EXPECT_FALSE(server_->running());
  EXPECT_FALSE(std::filesystem::exists(options_.socket_path));
  EXPECT_TRUE(open_client.closed_by_server());
  server_->stop();
  // And it can start again on the same path.
  server_->start();
  EXPECT_EQ(request("status")["ok"], true);
}

TEST_F(ControlServerTest, StaleSocketFileIsReplaced) {
  {  // a socket file nobody listens on, as a crashed daemon leaves it
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, options_.socket_path.c_str(), sizeof addr.sun_path - 1);
    ASSERT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr), 0);
    ::close(fd);
  }
  ASSERT_TRUE(std::filesystem::is_socket(options_.socket_path));
  start();
  EXPECT_EQ(request("status")["ok"], true);
}

TEST_F(ControlServerTest, LiveSocketIsNotTakenOver) {
  start();
  ControlServer second(options_, [](const Request&) { return json::object(); });
  try {
    second.start();
    FAIL() << "a second server started on a live socket";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()),
              "socket " + options_.socket_path.string() + " is in use by another process");
  }
  EXPECT_FALSE(second.running());
  // The first server is untouched.
  EXPECT_TRUE(std::filesystem::exists(options_.socket_path));
  EXPECT_EQ(request("status")["ok"], true);
}

TEST_F(ControlServerTest, NonSocketFileIsNeverRemoved) {
  { std::ofstream(options_.socket_path) << "keep me\n"; }
  ControlServer server(options_, [](const Request&) { return json::object(); });
  try {
    server.start();
    FAIL() << "started over a regular file";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("exists and is not a socket"));
    EXPECT_THAT(std::string(e.what()), HasSubstr(options_.socket_path.string()));
  }
  std::ifstream in(options_.socket_path);
  std::string content;
  std::getline(in, content);
  EXPECT_EQ(content, "keep me");
}

TEST_F(ControlServerTest, BadOptionsAreRejectedAndLeaveNothingBehind) {
  options_.socket_path = dir_.path() / "new-dir" / std::string(120, 's');
  ControlServer server(options_, [](const Request&) { return json::object(); });
  try {
    server.start();
    FAIL() << "started with a too long path";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("is too long"));
  }
  EXPECT_FALSE(std::filesystem::exists(dir_.path() / "new-dir"));
}

TEST_F(ControlServerTest, OtherUsersAreRefusedWithPermissionDenied) {
  // CI runs as root; elsewhere the test fails unless skipping is asked for explicitly.
  if (::geteuid() != 0) {
    if (std::getenv("COMAND_TESTS_UNPRIVILEGED") != nullptr)
      GTEST_SKIP() << "needs root to connect as another uid";
    FAIL() << "needs root to connect as another uid (set COMAND_TESTS_UNPRIVILEGED=1 to skip)";
  }
  options_.mode = 0666;  // let the kernel pass the connect; the server's check must refuse
  ::chmod(dir_.path().c_str(), 0755);
  start();
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // Only async-signal-safe calls here (the parent is multithreaded).
    const gid_t nogroup = 65534;
    if (::setgroups(0, nullptr) != 0 || ::setgid(nogroup) != 0 || ::setuid(65534) != 0) _exit(10);
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, options_.socket_path.c_str(), sizeof addr.sun_path - 1);
    if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) _exit(11);
    const char req[] = "{\"cmd\": \"estop\"}\n";
    (void)::send(fd, req, sizeof req - 1, MSG_NOSIGNAL);  // may fail: the server closes early
    char buf[1024];
    std::size_t got = 0;
    for (;;) {
      const ssize_t n = ::read(fd, buf + got, sizeof buf - 1 - got);
      if (n <= 0) break;
      got += static_cast<std::size_t>(n);
    }
    buf[got] = '\0';
    if (std::strstr(buf, "\"permission_denied\"") == nullptr) _exit(12);
    if (std::strstr(buf, "uid 65534") == nullptr) _exit(13);
    _exit(0);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "10 setuid, 11 connect, 12 no permission_denied, 13 no uid";
  EXPECT_TRUE(handler_.calls().empty());  // the estop never reached the handler
  EXPECT_EQ(server_->connections_refused(), 1u);
  EXPECT_EQ(request("status")["ok"], true);  // root/owner still served
}

// ---- the client's errors -------------------------------------------------------------------

TEST(ControlClientErrors, NoDaemon) {
  TempDir dir;
  const auto path = dir.path() / "comand.sock";
  ControlClient client(path, std::chrono::milliseconds(500));
  try {
    client.request("status");
    FAIL() << "no exception";
  } catch (const ClientError& e) {
    EXPECT_EQ(std::string(e.what()), "cannot connect to " + path.string() +
                                         ": No such file or directory — is comand running?");
  }
}

// A listener that accepts and answers each request line with a fixed text.
class FixedAnswerServer {
 public:
  FixedAnswerServer(const std::filesystem::path& path, std::string answer, bool accept)
      : answer_(std::move(answer)) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0 ||
        ::listen(fd_, 4) != 0)
      throw std::runtime_error("listen failed");
    if (accept) {
      thread_ = std::thread([this] {
        const int c = ::accept(fd_, nullptr, nullptr);
        if (c < 0) return;
        char buf[1024];
        if (::read(c, buf, sizeof buf) > 0) (void)!::write(c, answer_.data(), answer_.size());
        ::shutdown(c, SHUT_WR);
        while (::read(c, buf, sizeof buf) > 0) {
        }
        ::close(c);
      });
    }
  }
  ~FixedAnswerServer() {
    ::shutdown(fd_, SHUT_RDWR);
    if (thread_.joinable()) thread_.join();
    ::close(fd_);
  }

 private:
  std::string answer_;
  int fd_ = -1;
  std::thread thread_;
};

TEST(ControlClientErrors, TimeoutWhenNobodyAnswers) {
  TempDir dir;
  const auto path = dir.path() / "comand.sock";
  FixedAnswerServer server(path, "", /*accept=*/false);  // listens, never answers
  ControlClient client(path, std::chrono::milliseconds(200));
  try {
    client.request("status");
    FAIL() << "no exception";
  } catch (const ClientError& e) {
    EXPECT_EQ(std::string(e.what()),
              "no response from comand on " + path.string() + " within 200 ms");
  }
}

TEST(ControlClientErrors, TimeoutWhenTheBacklogIsFull) {
  TempDir dir;
  const auto path = dir.path() / "comand.sock";
  const int listener = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
  ASSERT_EQ(::bind(listener, reinterpret_cast<const sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(listener, 0), 0);  // never accepts
  // Fill the backlog with non-blocking connections.
  std::vector<int> pending;
  for (int k = 0; k < 4; ++k) {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      ::close(fd);
      break;
    }
    pending.push_back(fd);
  }
  ControlClient client(path, std::chrono::milliseconds(200));
  try {
    client.request("status");
    ADD_FAILURE() << "no exception";
  } catch (const ClientError& e) {
    EXPECT_EQ(std::string(e.what()), "timed out after 200 ms connecting to " + path.string() +
                                         " (comand is not accepting connections)");
  }
  for (int fd : pending) ::close(fd);
  ::close(listener);
}

TEST_F(ControlServerTest, StopFromTheHandlerIsRefused) {
  server_ = std::make_unique<ControlServer>(options_, [this](const Request&) -> json {
    server_->stop();
    return json::object();
  });
  server_->start();
  const json r = request("stop");
  EXPECT_EQ(r["error"]["code"], "internal");
  EXPECT_THAT(r["error"]["message"].get<std::string>(),
              HasSubstr("stop() called from its own request handler"));
  EXPECT_TRUE(server_->running());
}

TEST(ControlClientErrors, MalformedResponses) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"hello\n", "not JSON"},
      {"[1]\n", "not a JSON object"},
      {"{\"result\": {}}\n", "no boolean \"ok\""},
      {"{\"ok\": true}\n", "without a \"result\" object"},
      {"{\"ok\": false, \"error\": {\"code\": 1}}\n", "without an \"error\""},
      {"{\"ok\": true, \"result\": {}, \"id\": 99}\n", "answers request id 99, expected 1"},
      {"", "closed the connection"},
  };
  for (const auto& [answer, why] : cases) {
    TempDir dir;
    const auto path = dir.path() / "comand.sock";
    FixedAnswerServer server(path, answer, /*accept=*/true);
    ControlClient client(path, std::chrono::milliseconds(kGuardMs));
    try {
      client.request("status");
      ADD_FAILURE() << "no exception for " << answer;
    } catch (const ClientError& e) {
      EXPECT_THAT(std::string(e.what()), HasSubstr(why)) << answer;
      EXPECT_THAT(std::string(e.what()), HasSubstr(path.string()));
    }
  }
}

TEST_F(ControlServerTest, CallReturnsResultOrThrowsRemoteError) {
  handler_.result("status", json{{"state", "standing"}});
  handler_.refuse("reset", ErrorCode::wrong_state, "reset: not in damping");
  start();
  ControlClient client(options_.socket_path, std::chrono::milliseconds(kGuardMs));
  EXPECT_EQ(client.call("status"), (json{{"state", "standing"}}));
  try {
    client.call("reset");
    FAIL() << "no exception";
  } catch (const RemoteError& e) {
    EXPECT_EQ(e.code, "wrong_state");
    EXPECT_EQ(std::string(e.what()), "reset: not in damping");
  }
  // The client reconnects after the server went away and came back.
  server_->stop();
  EXPECT_THROW(client.call("status"), ClientError);
  server_->start();
  EXPECT_EQ(client.call("status"), (json{{"state", "standing"}}));
}

}  // namespace
}  // namespace comand::daemon
