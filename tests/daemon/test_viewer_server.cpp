// The live view's server (daemon/web/viewer_server.*, docs/viewer.md) against a lockstep runtime:
// configuration rules, token, the Foxglove protocol (serverInfo, advertise, subscribe, message
// data, service calls through the control-socket handler), read-only mode, and that a client which
// never reads costs the RT cycle no allocation and the server bounded memory.
#include <gtest/gtest.h>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "daemon/control_handler.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/runtime.hpp"
#include "daemon/web/foxglove_protocol.hpp"
#include "daemon/web/mesh_files.hpp"
#include "daemon/web/viewer_source.hpp"
#include "daemon/web/viewer_server.hpp"
#include "sim/world.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace comand::daemon::web {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using nlohmann::json;

std::string to_string_kind(sim::TerrainSettings::Kind k) {
  return k == sim::TerrainSettings::Kind::flat ? "flat" : k == sim::TerrainSettings::Kind::slope ? "slope" : "rough";
}

DaemonConfig sim_config() {
  DaemonConfig c = load_daemon_config(test::source_dir() / "config/comand/sim.yaml");
  c.telemetry.enabled = false;
  c.viewer.port = 0;
  return c;
}

RuntimeOptions lockstep() {
  RuntimeOptions o;
  o.lockstep = true;
  o.telemetry = false;
  return o;
}

void arm(Runtime& rt) {
  rt.boot();
  for (int i = 0; i < 3000 && rt.supervisor().state() != SupervisorState::kStanding; ++i) rt.cycle();
  ASSERT_EQ(rt.supervisor().state(), SupervisorState::kStanding);
}

std::string config_error(const std::string& viewer_yaml) {
  std::ifstream in(test::source_dir() / "config/comand/sim.yaml");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  const auto p = text.find("viewer: {");
  const auto e = text.find("}", p);
  text.replace(p, e - p + 1, viewer_yaml);
  try {
    (void)parse_daemon_config(text, test::source_dir() / "config/comand/sim.yaml");
  } catch (const std::exception& ex) {
    return ex.what();
  }
  return "";
}

TEST(ViewerConfig, RulesNameTheKey) {
  EXPECT_EQ(config_error("viewer: {enabled: true, web_root: ../../web}"), "");
  EXPECT_NE(config_error("viewer: {enabled: true, address: 0.0.0.0, web_root: ../../web}")
                .find("key 'viewer.token': missing: required when viewer.address ('0.0.0.0') is not a loopback address"),
            std::string::npos);
  EXPECT_EQ(config_error("viewer: {enabled: true, address: 0.0.0.0, token: 0123456789abcdef0123, web_root: ../../web}"), "");
  EXPECT_NE(config_error("viewer: {enabled: true, token: short, web_root: ../../web}").find("key 'viewer.token'"),
            std::string::npos);
  EXPECT_NE(config_error("viewer: {enabled: true, web_root: ../robots}").find("has no index.html"), std::string::npos);
  EXPECT_NE(config_error("viewer: {enabled: true}").find("key 'viewer.web_root': missing"), std::string::npos);
  EXPECT_NE(config_error("viewer: {enabled: true, web_root: ../../web, colour: red}").find("key 'viewer.colour': unknown key"),
            std::string::npos);
  EXPECT_NE(config_error("viewer: {enabled: true, web_root: ../../web, rate_hz: 0}").find("key 'viewer.rate_hz'"),
            std::string::npos);
}

TEST(ViewerProtocol, ServiceCallFramesRoundTrip) {
  ServiceCall c{1, 42, "json", R"({"cmd":"status"})"};
  std::string frame = service_response_frame(c, c.payload);
  frame[0] = static_cast<char>(kOpClientServiceCall);  // same layout as a request
  std::string error;
  const auto parsed = parse_service_call(frame, error);
  ASSERT_TRUE(parsed) << error;
  EXPECT_EQ(parsed->service_id, 1U);
  EXPECT_EQ(parsed->call_id, 42U);
  EXPECT_EQ(parsed->encoding, "json");
  EXPECT_EQ(parsed->payload, c.payload);
  EXPECT_FALSE(parse_service_call(frame.substr(0, 12), error));
  EXPECT_NE(error.find("at least 13 bytes"), std::string::npos);
  std::string bad = frame;
  bad[9] = static_cast<char>(200);  // encoding length beyond the frame
  EXPECT_FALSE(parse_service_call(bad, error));
  EXPECT_NE(error.find("exceeds the frame"), std::string::npos);
}

// A Foxglove client on a blocking socket.
class Client {
 public:
  explicit Client(std::uint16_t port, const std::string& target = "/ws") : ws_(io_) {
    tcp::resolver r(io_);
    asio::connect(ws_.next_layer(), r.resolve("127.0.0.1", std::to_string(port)));
    ws_.set_option(websocket::stream_base::decorator([](websocket::request_type& req) {
      req.set(http::field::sec_websocket_protocol, std::string(kSubprotocol));
    }));
    ws_.handshake("127.0.0.1", target);
  }
  json text() {
    beast::flat_buffer b;
    ws_.read(b);
    EXPECT_TRUE(ws_.got_text());
    return json::parse(beast::buffers_to_string(b.data()));
  }
  std::string binary() {
    beast::flat_buffer b;
    ws_.read(b);
    EXPECT_TRUE(ws_.got_binary());
    return beast::buffers_to_string(b.data());
  }
  void send_text(const json& j) {
    ws_.text(true);
    ws_.write(asio::buffer(j.dump()));
  }
  // A service call of /comand/request; returns the response payload.
  json call(const json& request, std::uint32_t id) {
    std::string f;
    f.push_back(static_cast<char>(kOpClientServiceCall));
    const auto u32 = [&f](std::uint32_t v) {
      for (int i = 0; i < 4; ++i) f.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
    };
    u32(kRequestService);
    u32(id);
    u32(4);
    f += "json";
    f += request.dump();
    ws_.binary(true);
    ws_.write(asio::buffer(f));
    for (;;) {
      const std::string r = binary();
      if (static_cast<std::uint8_t>(r[0]) != kOpServiceCallResponse) continue;  // a message frame
      return json::parse(r.substr(13 + 4));
    }
  }
  websocket::stream<tcp::socket>& ws() { return ws_; }

 private:
  asio::io_context io_;
  websocket::stream<tcp::socket> ws_;
};

int http_status(std::uint16_t port, const std::string& target, std::string* cookie = nullptr) {
  asio::io_context io;
  tcp::socket s(io);
  tcp::resolver r(io);
  asio::connect(s, r.resolve("127.0.0.1", std::to_string(port)));
  http::request<http::empty_body> req(http::verb::get, target, 11);
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  if (cookie != nullptr) *cookie = std::string(res[http::field::set_cookie]);
  return static_cast<int>(res.result_int());
}

std::string http_body(std::uint16_t port, const std::string& target) {
  asio::io_context io;
  tcp::socket s(io);
  tcp::resolver r(io);
  asio::connect(s, r.resolve("127.0.0.1", std::to_string(port)));
  http::request<http::empty_body> req(http::verb::get, target, 11);
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  EXPECT_EQ(res.result_int(), 200U) << target;
  return res.body();
}

// The state carries the buses' loads measured from the master's traffic counters (no request, no
// blocking), /config.json the plan, /terrain.json the simulator's ground.
TEST(ViewerServer, LiveBusLoadsAndTerrain) {
  DaemonConfig c = sim_config();
  Runtime rt(c, lockstep());
  arm(rt);
  RuntimeSource src(rt);
  ASSERT_NE(src.terrain(), nullptr);
  EXPECT_TRUE(src.extra_state()["buses"].empty());  // the first call opens the window
  const std::int64_t t0 = rt.clock_ns();
  while (rt.clock_ns() - t0 < 400'000'000) rt.cycle();
  EXPECT_TRUE(src.extra_state()["buses"].empty());  // 0.4 s: the window is not over yet
  while (rt.clock_ns() - t0 < 600'000'000) rt.cycle();
  const json buses = src.extra_state()["buses"];
  const json plan = src.extra_config()["buses"];
  ASSERT_EQ(buses.size(), rt.bus_plan().buses.size());
  ASSERT_EQ(plan.size(), buses.size());
  for (std::size_t b = 0; b < buses.size(); ++b) {
    SCOPED_TRACE(buses[b].dump() + " plan " + plan[b].dump());
    EXPECT_EQ(buses[b]["name"], plan[b]["name"]);
    EXPECT_NEAR(buses[b]["window_s"].get<double>(), 0.6, 0.002);
    // Every cycle sends SYNC and PDOs: the load is real, and never above the plan's worst case.
    EXPECT_GT(buses[b]["load_percent"].get<double>(), 1.0);
    EXPECT_LE(buses[b]["load_percent"].get<double>(), plan[b]["peak_load_percent"].get<double>());
    EXPECT_GT(buses[b]["frames_per_s"].get<double>(), 1000.0 / (c.period_s * 1000.0));  // > 1 frame per cycle
    EXPECT_EQ(buses[b]["errors"], 0);
  }

  ViewerServer server(c.viewer, rt, make_runtime_handler(rt));
  server.start();
  const json terrain = json::parse(http_body(server.port(), "/terrain.json"));
  EXPECT_EQ(terrain["known"], true);
  EXPECT_EQ(terrain["kind"], to_string_kind(rt.world()->terrain().kind()));
  const json config = json::parse(http_body(server.port(), "/config.json"));
  EXPECT_EQ(config["mode"], "live");
  // The base frame the state's base pose is of: the base link turned by the model's base rotation.
  EXPECT_EQ(config["base_link"], rt.robot().description.base_link);
  const Eigen::Quaterniond br(rt.robot().indices.base_rotation);
  ASSERT_EQ(config["base_rotation_xyzw"].size(), 4U);
  EXPECT_NEAR(config["base_rotation_xyzw"][3].get<double>(), br.w(), 1e-12);
  EXPECT_NEAR(config["base_rotation_xyzw"][2].get<double>(), br.z(), 1e-12);
  EXPECT_EQ(config["buses"].size(), rt.bus_plan().buses.size());
  // A subscribed client gets the loads in the state.
  Client cl(server.port());
  for (int i = 0; i < 3; ++i) (void)cl.text();
  cl.send_text({{"op", "subscribe"}, {"subscriptions", {{{"id", 1}, {"channelId", 3}}}}});
  const std::int64_t t1 = rt.clock_ns();
  json state;
  // Poll: cycles advance the control clock until a state with measured loads arrives.
  for (int i = 0; i < 100 && (state.is_null() || state["buses"].empty()); ++i) {
    while (rt.clock_ns() - t1 < (i + 1) * 100'000'000LL) rt.cycle();
    state = json::parse(cl.binary().substr(13));
  }
  ASSERT_FALSE(state["buses"].empty());
  EXPECT_GT(state["buses"][0]["load_percent"].get<double>(), 1.0);
  server.stop();
}

TEST(ViewerServer, FoxgloveProtocolStateAndEstop) {
  DaemonConfig c = sim_config();
  Runtime rt(c, lockstep());
  arm(rt);
  ViewerServer server(c.viewer, rt, make_runtime_handler(rt));
  server.start();
  EXPECT_EQ(http_status(server.port(), "/"), 200);
  EXPECT_EQ(http_status(server.port(), "/robot.urdf"), 200);
  EXPECT_EQ(http_status(server.port(), "/../etc/passwd"), 400);
  EXPECT_EQ(http_status(server.port(), "/nothing.js"), 404);

  Client cl(server.port());
  const json info = cl.text();
  EXPECT_EQ(info["op"], "serverInfo");
  EXPECT_EQ(info["sessionId"], rt.run_id());
  const json adv = cl.text();
  ASSERT_EQ(adv["op"], "advertise");
  std::uint32_t state_channel = 0;
  for (const json& ch : adv["channels"]) {
    if (ch["topic"] == "/comand/state") state_channel = ch["id"];
  }
  ASSERT_NE(state_channel, 0U);
  EXPECT_EQ(cl.text()["op"], "advertiseServices");
  cl.send_text({{"op", "subscribe"}, {"subscriptions", {{{"id", 9}, {"channelId", state_channel}}}}});
  for (int i = 0; i < 50; ++i) rt.cycle();
  const std::uint64_t cycle_before = rt.status().cycle;
  const std::string m = cl.binary();
  ASSERT_GE(m.size(), 13U);
  EXPECT_EQ(static_cast<std::uint8_t>(m[0]), kOpMessageData);
  EXPECT_EQ(static_cast<std::uint8_t>(m[1]), 9U);  // our subscription id (LE)
  const json state = json::parse(m.substr(13));
  EXPECT_EQ(state["supervisor_state"], "standing");
  EXPECT_GT(state["cycle"].get<std::uint64_t>(), 0U);
  EXPECT_LE(state["cycle"].get<std::uint64_t>(), cycle_before);
  EXPECT_EQ(state["joints"]["names"].size(), 23U);

  // A gain out of range is refused with the control socket's message; estop is accepted.
  const json bad = cl.call({{"cmd", "gains_set"}, {"args", {{"values", {{"wbc.friction_mu", 50}}}}}}, 1);
  EXPECT_EQ(bad["ok"], false);
  EXPECT_EQ(bad["error"]["code"], "invalid_argument");
  EXPECT_NE(bad["error"]["message"].get<std::string>().find("wbc.friction_mu"), std::string::npos);
  const json unknown = cl.call({{"cmd", "fly"}}, 2);
  EXPECT_EQ(unknown["error"]["code"], "unknown_command");
  const json e = cl.call({{"cmd", "estop"}}, 3);
  EXPECT_EQ(e["ok"], true);
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), SupervisorState::kEstop);
  server.stop();
}

TEST(ViewerServer, ReadOnlyRefusesCommandsButNotEstop) {
  DaemonConfig c = sim_config();
  c.viewer.read_only = true;
  Runtime rt(c, lockstep());
  arm(rt);
  ViewerServer server(c.viewer, rt, make_runtime_handler(rt));
  server.start();
  Client cl(server.port());
  for (int i = 0; i < 3; ++i) (void)cl.text();
  const json walk = cl.call({{"cmd", "walk"}, {"args", {{"vx", 0.1}}}}, 1);
  EXPECT_EQ(walk["error"]["code"], "permission_denied");
  EXPECT_EQ(walk["error"]["message"], "walk: the viewer is read-only (viewer.read_only)");
  const json set = cl.call({{"cmd", "gains_set"}, {"args", {{"values", {{"wbc.friction_mu", 0.5}}}}}}, 2);
  EXPECT_EQ(set["error"]["code"], "permission_denied");
  EXPECT_EQ(cl.call({{"cmd", "status"}}, 3)["ok"], true);
  EXPECT_EQ(cl.call({{"cmd", "estop"}}, 4)["ok"], true);
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), SupervisorState::kEstop);
}

TEST(ViewerServer, TokenRequiredAndSetAsCookie) {
  DaemonConfig c = sim_config();
  c.viewer.token = "0123456789abcdef0123";
  Runtime rt(c, lockstep());
  ViewerServer server(c.viewer, rt, make_runtime_handler(rt));
  server.start();
  EXPECT_EQ(http_status(server.port(), "/"), 401);
  EXPECT_EQ(http_status(server.port(), "/?token=0123456789abcdef0124"), 401);
  std::string cookie;
  EXPECT_EQ(http_status(server.port(), "/?token=0123456789abcdef0123", &cookie), 200);
  EXPECT_NE(cookie.find("comand_token=0123456789abcdef0123"), std::string::npos);
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos);
  EXPECT_THROW(Client(server.port(), "/ws"), std::exception);  // upgrade refused without a token
  Client ok(server.port(), "/ws?token=0123456789abcdef0123");
  EXPECT_EQ(ok.text()["op"], "serverInfo");
  EXPECT_GE(server.stats().unauthorized, 3U);
}

// A client that subscribes to everything and never reads: the RT cycle allocates nothing and keeps
// publishing; the server drops frames for it (bounded queue) instead of growing.
TEST(ViewerServer, StalledClientCostsTheCycleNothing) {
  DaemonConfig c = sim_config();
  c.viewer.rate_hz = 200.0;
  Runtime rt(c, lockstep());
  arm(rt);
  for (int i = 0; i < 200; ++i) rt.cycle();  // as Runtime.RtCycleAllocatesNothing: settled standing
  ASSERT_FALSE(rt.request_walk({0.2, 0.0, 0.0}));
  ViewerServer server(c.viewer, rt, make_runtime_handler(rt));
  server.start();
  Client stalled(server.port());
  for (int i = 0; i < 3; ++i) (void)stalled.text();
  json subs = json::array();
  for (std::uint32_t ch = 1; ch <= 4; ++ch) subs.push_back({{"id", ch}, {"channelId", ch}});
  stalled.send_text({{"op", "subscribe"}, {"subscriptions", subs}});
  const std::uint64_t live0 = rt.live_records();
  std::size_t allocations = 0;
  // Run until the server has dropped frames for the stalled client (its socket buffers are full),
  // then as many cycles again, counting the RT side's allocations.
  int cycles = 0;
  while (server.stats().frames_dropped < 50 && cycles < 400000) {
    test::AllocationCounter counter;
    rt.cycle();
    allocations += counter.count();
    ++cycles;
  }
  for (int i = 0; i < 2000; ++i) {
    test::AllocationCounter counter;
    rt.cycle();
    allocations += counter.count();
  }
  EXPECT_GE(server.stats().frames_dropped, 50U) << "after " << cycles << " cycles";
  EXPECT_EQ(allocations, 0U);
  EXPECT_EQ(rt.live_records() - live0, static_cast<std::uint64_t>(cycles + 2000));
  EXPECT_EQ(rt.supervisor().state(), SupervisorState::kWalking);
  EXPECT_EQ(server.stats().clients, 1U);
  // /stats.json names the session that is behind: its drops, a bounded queue, its channels.
  const json st = json::parse(http_body(server.port(), "/stats.json"));
  ASSERT_EQ(st["sessions"].size(), 1U);
  EXPECT_GE(st["sessions"][0]["frames_dropped"].get<std::uint64_t>(), 50U);
  EXPECT_LE(st["sessions"][0]["queued"].get<std::uint64_t>(), 8U);
  EXPECT_EQ(st["sessions"][0]["channels"].size(), 4U);
  server.stop();
}

// ---- meshes ----

// A robot whose URDF names meshes: the project's coman_zoo (package://coman_zoo/meshes/*.stl,
// robot.yaml meshes.paths: [.]) in a temporary copy, beside a secret file and a symbolic link that
// points out of the mesh folder.
class ZooCopy {
 public:
  ZooCopy() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    root_ = std::filesystem::temp_directory_path() / ("comand_mesh_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(root_);
    std::filesystem::create_directories(root_);
    std::filesystem::copy(test::source_dir() / "tests/data/robots/coman_zoo", root_ / "zoo",
                          std::filesystem::copy_options::recursive);
    std::ofstream(root_ / "secret.stl") << "solid secret\n";
    std::filesystem::create_symlink(root_ / "secret.stl", root_ / "zoo/meshes/escape.stl");
  }
  ~ZooCopy() {
    std::error_code ec;
    std::filesystem::remove_all(root_, ec);
  }
  ZooCopy(const ZooCopy&) = delete;
  ZooCopy& operator=(const ZooCopy&) = delete;
  [[nodiscard]] std::filesystem::path robot_yaml() const { return root_ / "zoo/robot.yaml"; }
  [[nodiscard]] std::filesystem::path mesh(const std::string& name) const { return root_ / "zoo/meshes" / name; }

 private:
  std::filesystem::path root_;
};

TEST(ViewerMeshes, PackageAndRelativeNamesResolveInsideTheMeshFoldersOnly) {
  ZooCopy zoo;
  const control::Robot robot = control::load_robot(zoo.robot_yaml());
  const MeshRoots roots = mesh_roots(robot.description);
  ASSERT_EQ(roots.search_paths.size(), 1U);
  EXPECT_EQ(std::filesystem::canonical(roots.search_paths[0]), std::filesystem::canonical(zoo.robot_yaml().parent_path()));
  // The URDF's own names.
  MeshFile f = resolve_mesh_request("/mesh/package/coman_zoo/meshes/foot.stl", roots);
  ASSERT_EQ(f.result, MeshLookup::kOk) << f.reason;
  EXPECT_EQ(std::filesystem::canonical(f.file), std::filesystem::canonical(zoo.mesh("foot.stl")));
  f = resolve_mesh_request("/mesh/urdf/meshes/shank.stl", roots);
  ASSERT_EQ(f.result, MeshLookup::kOk) << f.reason;
  EXPECT_EQ(std::filesystem::canonical(f.file), std::filesystem::canonical(zoo.mesh("shank.stl")));
  EXPECT_EQ(resolve_mesh_request("/mesh/package/coman_zoo/meshes/fo%6Ft.stl", roots).result, MeshLookup::kOk);
  // Hostile names: traversal (plain, %-encoded, double-encoded), absolute, backslash, NUL, not a
  // mesh, malformed escapes, a symbolic link out of the folder.
  for (const char* t : {"/mesh/package/coman_zoo/../../secret.stl", "/mesh/package/coman_zoo/meshes/%2e%2e/%2e%2e/secret.stl",
                        "/mesh/package/coman_zoo/meshes/..%2F..%2F..%2Fsecret.stl", "/mesh/urdf/../secret.stl",
                        "/mesh/urdf//etc/passwd.stl", "/mesh/urdf/%2Fetc%2Fpasswd.stl", "/mesh/urdf/meshes\\..\\..\\secret.stl",
                        "/mesh/urdf/foot%00.stl", "/mesh/urdf/robot.yaml", "/mesh/urdf/coman_zoo.urdf",
                        "/mesh/package/coman_zoo/meshes/foot.stl%", "/mesh/urdf/%zz.stl", "/mesh/package/foot.stl",
                        "/mesh/../robot.urdf", "/mesh/urdf/./meshes/foot.stl"}) {
    SCOPED_TRACE(t);
    EXPECT_EQ(resolve_mesh_request(t, roots).result, MeshLookup::kBadPath);
  }
  f = resolve_mesh_request("/mesh/package/coman_zoo/meshes/%252e%252e/secret.stl", roots);
  EXPECT_NE(f.result, MeshLookup::kOk);
  f = resolve_mesh_request("/mesh/package/coman_zoo/meshes/escape.stl", roots);
  EXPECT_EQ(f.result, MeshLookup::kNotFound) << "a link out of the mesh folder is not served";
  EXPECT_EQ(f.reason, "outside the mesh folders");
  EXPECT_EQ(resolve_mesh_request("/mesh/package/coman_zoo/meshes/none.stl", roots).result, MeshLookup::kNotFound);
  // No folders configured (the project's COMAN): nothing is served, whatever the name.
  const control::Robot coman = control::load_robot(test::source_dir() / "config/robots/coman/robot.yaml");
  EXPECT_TRUE(mesh_roots(coman.description).search_paths.empty());
  EXPECT_EQ(resolve_mesh_request("/mesh/package/coman_zoo/meshes/foot.stl", mesh_roots(coman.description)).result,
            MeshLookup::kNotFound);
}

TEST(ViewerMeshes, ServedOverHttpWithTheFilesBytes) {
  ZooCopy zoo;
  auto robot = std::make_shared<const control::Robot>(control::load_robot(zoo.robot_yaml()));
  TelemetryLog log;
  for (int j = 0; j < robot->model.num_joints(); ++j) log.joint_names.push_back(robot->model.joint(j).name);
  TelemetryRecord r;
  r.num_joints = static_cast<std::uint8_t>(robot->model.num_joints());
  log.records.push_back(r);
  auto source = std::make_shared<ReplaySource>(std::move(log), robot, nullptr, false);
  DaemonConfig c = sim_config();
  ViewerServer server(c.viewer, source, [](const Request&) { return nlohmann::json::object(); });
  server.start();
  std::ifstream in(zoo.mesh("foot.stl"), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  ASSERT_GT(bytes.size(), 84U);
  EXPECT_EQ(http_body(server.port(), "/mesh/package/coman_zoo/meshes/foot.stl"), bytes);
  EXPECT_EQ(http_body(server.port(), "/mesh/urdf/meshes/foot.stl?x=1"), bytes);
  EXPECT_EQ(http_status(server.port(), "/mesh/package/coman_zoo/../../secret.stl"), 400);
  EXPECT_EQ(http_status(server.port(), "/mesh/package/coman_zoo/meshes/%2e%2e/%2e%2e/secret.stl"), 400);
  EXPECT_EQ(http_status(server.port(), "/mesh/package/coman_zoo/meshes/escape.stl"), 404);
  EXPECT_EQ(http_status(server.port(), "/mesh/urdf/robot.yaml"), 400);
  EXPECT_EQ(http_status(server.port(), "/mesh/package/coman_zoo/meshes/none.stl"), 404);
  server.stop();
}

}  // namespace
}  // namespace comand::daemon::web
