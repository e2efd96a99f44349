#include "daemon/web/viewer_server.hpp"

#include <spdlog/spdlog.h>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <deque>
#include <fstream>
#include <set>
#include <sstream>

#include "daemon/web/foxglove_protocol.hpp"
#include "daemon/web/mesh_files.hpp"

namespace comand::daemon::web {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

constexpr std::size_t kMaxQueuedFrames = 8;  // per client; beyond this channel frames are dropped
constexpr std::size_t kMaxQueuedReplies = 64;  // replies beyond this close the session
constexpr std::size_t kMaxMessageBytes = 64 * 1024;
constexpr int kSendBufferBytes = 64 * 1024;  // SO_SNDBUF of a WebSocket (Linux doubles it)

std::string mime_of(const fs::path& p) {
  const std::string e = p.extension().string();
  if (e == ".html") return "text/html; charset=utf-8";
  if (e == ".js" || e == ".mjs") return "text/javascript; charset=utf-8";
  if (e == ".css") return "text/css; charset=utf-8";
  if (e == ".json" || e == ".map") return "application/json";
  if (e == ".png") return "image/png";
  if (e == ".svg") return "image/svg+xml";
  if (e == ".urdf" || e == ".xml" || e == ".dae") return "application/xml";
  if (e == ".stl") return "model/stl";
  if (e == ".obj") return "text/plain";
  if (e == ".jpg" || e == ".jpeg") return "image/jpeg";
  return "application/octet-stream";
}

std::optional<std::string> read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The value of `key` in a query string or a cookie header ("" when absent).
std::string param(std::string_view text, std::string_view key, char sep) {
  std::size_t pos = 0;
  while (pos <= text.size()) {
    std::size_t end = text.find(sep, pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view item = text.substr(pos, end - pos);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    if (item.size() > key.size() && item.substr(0, key.size()) == key && item[key.size()] == '=') {
      return std::string(item.substr(key.size() + 1));
    }
    pos = end + 1;
  }
  return {};
}

// Constant-time comparison (the token is a secret).
bool same(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d |= static_cast<unsigned>(a[i] ^ b[i]);
  return d == 0;
}

}  // namespace

bool read_only_allowed(const std::string& cmd) noexcept {
  return cmd == "status" || cmd == "gains_list" || cmd == "gains_get" || cmd == "bus" || cmd == "estop";
}

class WsSession;

struct ViewerServer::Impl {
  Impl(const ViewerConfig& c, std::shared_ptr<ViewerSource> src, RequestHandler h)
      : config(c),
        source(std::move(src)),
        handler(std::move(h)),
        acceptor(io),
        timer(io),
        scene(source->robot()),
        terrain(terrain_json(source->terrain()).dump()),
        meshes(mesh_roots(source->robot().description)) {
    const json ts = terrain_scene(source->terrain());
    if (!ts.is_null()) terrain_scene_msg = ts.dump();
  }

  ViewerConfig config;
  std::shared_ptr<ViewerSource> source;
  RequestHandler handler;
  asio::io_context io;
  tcp::acceptor acceptor;
  asio::steady_timer timer;
  std::chrono::steady_clock::time_point next_tick{};  // when the next frames are due
  SceneBuilder scene;
  std::string terrain;  // /terrain.json, built once (the ground does not change)
  MeshRoots meshes;     // the folders /mesh/ serves from (robot.yaml meshes.paths, the URDF folder)
  std::string terrain_scene_msg;  // the "terrain" entity, sent once per /scene subscription
  std::set<std::shared_ptr<WsSession>> sessions;
  std::uint64_t last_live = 0;
  std::atomic<std::uint64_t> clients{0}, sessions_total{0}, frames_sent{0}, frames_dropped{0},
      http_requests{0}, unauthorized{0}, requests{0};

  [[nodiscard]] bool authorized(const http::request<http::string_body>& req) const {
    if (config.token.empty()) return true;
    const std::string_view target(req.target().data(), req.target().size());
    const auto q = target.find('?');
    if (q != std::string_view::npos && same(param(target.substr(q + 1), "token", '&'), config.token)) return true;
    const auto cookie = req.find(http::field::cookie);
    if (cookie != req.end()) {
      const std::string_view c(cookie->value().data(), cookie->value().size());
      if (same(param(c, "comand_token", ';'), config.token)) return true;
    }
    const auto auth = req.find(http::field::authorization);
    if (auth != req.end()) {
      const std::string_view a(auth->value().data(), auth->value().size());
      if (a.size() > 7 && a.substr(0, 7) == "Bearer " && same(std::string(a.substr(7)), config.token)) return true;
    }
    return false;
  }

  void accept();
  void tick();
  json handle_request(const std::string& payload);
};

// One WebSocket client: Foxglove protocol, bounded send queue, one write in flight.
class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(tcp::socket socket, ViewerServer::Impl& server, std::uint64_t number)
      : ws_(std::move(socket)), server_(server), number_(number) {}

  void run(http::request<http::string_body> req) {
    beast::get_lowest_layer(ws_).expires_never();  // the websocket stream keeps its own timeouts
    // A small kernel send buffer: a client that reads slowly fills it within a few frames and
    // the bounded queue's latest-wins rule takes over, instead of megabytes (seconds) of stale
    // frames waiting in the socket (loopback autotunes it to 4 MB).
    beast::error_code buffer_ec;  // best effort: without it the queue still bounds the memory
    beast::get_lowest_layer(ws_).socket().set_option(asio::socket_base::send_buffer_size(kSendBufferBytes), buffer_ec);
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(kMaxMessageBytes);
    const bool foxglove = beast::string_view(req[http::field::sec_websocket_protocol]).find(
                              std::string(kSubprotocol)) != beast::string_view::npos;
    ws_.set_option(websocket::stream_base::decorator([foxglove](websocket::response_type& res) {
      res.set(http::field::server, "comand");
      if (foxglove) res.set(http::field::sec_websocket_protocol, std::string(kSubprotocol));
    }));
    ws_.async_accept(req, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->close();
      self->open_ = true;
      self->send_text(server_info(self->server_.source->run_id(), self->server_.config.read_only).dump());
      self->send_text(advertise_channels().dump());
      self->send_text(advertise_services().dump());
      self->read();
    });
  }

  // Sends a channel's frame; while an older frame of the same channel still waits in the queue it
  // is replaced (latest wins, counted as dropped), so a slow client gets fewer but current frames.
  void offer(Channel channel, std::uint64_t time_ns, const std::string& payload) {
    const auto it = subscription_.find(static_cast<std::uint32_t>(channel));
    if (it == subscription_.end() || !open_) return;
    auto frame = std::make_shared<std::string>(message_frame(it->second, time_ns, payload));
    for (std::size_t i = 1; i < queue_.size(); ++i) {  // [0] is being written
      if (queue_[i].channel == static_cast<std::uint32_t>(channel)) {
        queue_[i].data = std::move(frame);
        server_.frames_dropped.fetch_add(1, std::memory_order_relaxed);
        ++dropped_;
        return;
      }
    }
    if (queue_.size() >= kMaxQueuedFrames) {
      server_.frames_dropped.fetch_add(1, std::memory_order_relaxed);
      ++dropped_;
      return;
    }
    server_.frames_sent.fetch_add(1, std::memory_order_relaxed);
    ++sent_;
    push(std::move(frame), true, static_cast<std::uint32_t>(channel));
  }
  [[nodiscard]] bool subscribed(Channel c) const { return subscription_.count(static_cast<std::uint32_t>(c)) > 0; }
  // This client's counters (/stats.json "sessions").
  [[nodiscard]] json stats() const {
    json subs = json::array();
    for (const auto& [channel, id] : subscription_) subs.push_back(channel);
    return json{{"session", number_}, {"channels", subs}, {"frames_sent", sent_}, {"frames_dropped", dropped_},
                {"queued", queue_.size()}};
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    open_ = false;
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
    server_.sessions.erase(shared_from_this());
    server_.clients.store(server_.sessions.size());
  }

 private:
  void send_text(std::string s) { push(std::make_shared<std::string>(std::move(s)), false); }

  void push(std::shared_ptr<std::string> s, bool binary, std::uint32_t channel = 0) {
    if (queue_.size() >= kMaxQueuedReplies) {
      spdlog::warn("viewer: a client does not read its socket; closing it");
      return close();
    }
    queue_.push_back({std::move(s), binary, channel});
    if (queue_.size() == 1) write();
  }

  void write() {
    ws_.binary(queue_.front().binary);
    ws_.async_write(asio::buffer(*queue_.front().data),
                    [self = shared_from_this()](beast::error_code ec, std::size_t) {
                      if (ec) return self->close();
                      self->queue_.pop_front();
                      if (!self->queue_.empty()) self->write();
                    });
  }

  void read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->close();
      const std::string data = beast::buffers_to_string(self->buffer_.data());
      self->buffer_.consume(self->buffer_.size());
      if (self->ws_.got_text()) {
        self->on_text(data);
      } else {
        self->on_binary(data);
      }
      if (!self->closed_) self->read();
    });
  }

  void on_text(const std::string& text) {
    json m;
    try {
      m = json::parse(text);
    } catch (const std::exception& e) {
      return send_text(status_message(2, std::string("not JSON: ") + e.what()).dump());
    }
    const std::string op = m.value("op", "");
    if (op == "subscribe") {
      for (const json& s : m.value("subscriptions", json::array())) {
        const auto channel = s.value("channelId", 0U);
        if (channel < 1 || channel > 4) {
          send_text(status_message(1, "subscribe: no channel " + std::to_string(channel)).dump());
          continue;
        }
        subscription_[channel] = s.value("id", 0U);
        // The ground, once: Foxglove keeps an entity until it is replaced.
        if (channel == static_cast<std::uint32_t>(Channel::kScene) && !server_.terrain_scene_msg.empty()) {
          push(std::make_shared<std::string>(message_frame(subscription_[channel], 0, server_.terrain_scene_msg)), true);
        }
      }
    } else if (op == "unsubscribe") {
      for (const json& id : m.value("subscriptionIds", json::array())) {
        for (auto it = subscription_.begin(); it != subscription_.end();) {
          it = it->second == id.get<std::uint32_t>() ? subscription_.erase(it) : std::next(it);
        }
      }
    } else {
      send_text(status_message(1, "unsupported op '" + op + "'").dump());
    }
  }

  void on_binary(const std::string& data) {
    std::string error;
    const std::optional<ServiceCall> call = parse_service_call(data, error);
    if (!call) return send_text(status_message(2, error).dump());
    if (call->service_id != kRequestService) {
      return send_text(json{{"op", "serviceCallFailure"}, {"serviceId", call->service_id},
                            {"callId", call->call_id}, {"message", "no such service"}}
                           .dump());
    }
    const json response = server_.handle_request(call->payload);
    push(std::make_shared<std::string>(service_response_frame(*call, response.dump())), true);
  }

  struct Out {
    std::shared_ptr<std::string> data;
    bool binary;
    std::uint32_t channel;  // 0: a reply (never replaced)
  };
  websocket::stream<beast::tcp_stream> ws_;
  ViewerServer::Impl& server_;
  beast::flat_buffer buffer_;
  std::deque<Out> queue_;
  std::map<std::uint32_t, std::uint32_t> subscription_;  // channel -> subscription id
  bool open_ = false;
  bool closed_ = false;
  std::uint64_t number_;         // 1, 2, ... in the order the sessions were accepted
  std::uint64_t sent_ = 0;       // channel frames queued for this client
  std::uint64_t dropped_ = 0;    // channel frames replaced or not queued (the client was behind)
};

// One HTTP connection: files of the page, /robot.urdf, /config.json; upgrades to WsSession.
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket socket, ViewerServer::Impl& server) : stream_(std::move(socket)), server_(server) {}
  void run() { read(); }

 private:
  void read() {
    req_ = {};
    stream_.expires_after(std::chrono::seconds(30));
    http::async_read(stream_, buffer_, req_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->close();
      self->handle();
    });
  }

  void close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  void handle() {
    server_.http_requests.fetch_add(1, std::memory_order_relaxed);
    if (!server_.authorized(req_)) {
      server_.unauthorized.fetch_add(1, std::memory_order_relaxed);
      return reply(http::status::unauthorized, "text/plain",
                   "comand viewer: a token is required (open the page as /?token=...)\n");
    }
    if (websocket::is_upgrade(req_)) {
      if (server_.sessions.size() >= static_cast<std::size_t>(server_.config.max_clients)) {
        return reply(http::status::service_unavailable, "text/plain", "comand viewer: too many clients\n");
      }
      const std::uint64_t number = server_.sessions_total.fetch_add(1, std::memory_order_relaxed) + 1;
      auto ws = std::make_shared<WsSession>(stream_.release_socket(), server_, number);
      server_.sessions.insert(ws);
      server_.clients.store(server_.sessions.size());
      ws->run(std::move(req_));
      return;
    }
    if (req_.method() != http::verb::get && req_.method() != http::verb::head) {
      return reply(http::status::method_not_allowed, "text/plain", "GET only\n");
    }
    std::string target(req_.target().data(), req_.target().size());
    target = target.substr(0, target.find('?'));
    if (target == "/robot.urdf") {
      if (auto body = read_file(server_.source->robot().description.urdf)) {
        return reply(http::status::ok, "application/xml", std::move(*body));
      }
      return reply(http::status::not_found, "text/plain", "URDF not readable\n");
    }
    if (target == "/config.json") {
      const control::Model& m = server_.source->robot().model;
      json joints = json::array();
      for (int j = 0; j < m.num_joints(); ++j) joints.push_back(m.joint(j).name);
      // The state's base pose is that of the base frame: the base link turned by base_rotation
      // (control/robot_description.hpp); the page needs both to place the URDF.
      const Eigen::Quaterniond br(server_.source->robot().indices.base_rotation);
      json c{{"run_id", server_.source->run_id()}, {"read_only", server_.config.read_only},
             {"base_rotation_xyzw", {br.x(), br.y(), br.z(), br.w()}},
             {"rate_hz", server_.config.rate_hz}, {"joint_names", joints},
             {"base_link", server_.source->robot().description.base_link},
             {"simulated", server_.source->simulated()}};
      c.update(server_.source->extra_config());
      return reply(http::status::ok, "application/json", c.dump());
    }
    if (target == "/terrain.json") return reply(http::status::ok, "application/json", server_.terrain);
    if (target == "/stats.json") {
      json c{{"clients", server_.clients.load()}, {"sessions_total", server_.sessions_total.load()},
             {"frames_sent", server_.frames_sent.load()}, {"frames_dropped", server_.frames_dropped.load()},
             {"http_requests", server_.http_requests.load()}, {"requests", server_.requests.load()},
             {"unauthorized", server_.unauthorized.load()}};
      json per = json::array();
      for (const auto& w : server_.sessions) per.push_back(w->stats());
      std::sort(per.begin(), per.end(), [](const json& a, const json& b) { return a["session"] < b["session"]; });
      c["sessions"] = per;
      return reply(http::status::ok, "application/json", c.dump());
    }
    if (target.rfind("/mesh/", 0) == 0) {
      const MeshFile mesh = resolve_mesh_request(target, server_.meshes);
      if (mesh.result == MeshLookup::kBadPath) return reply(http::status::bad_request, "text/plain", "bad mesh path: " + mesh.reason + "\n");
      std::optional<std::string> body;
      if (mesh.result == MeshLookup::kOk) body = read_file(mesh.file);
      if (!body) return reply(http::status::not_found, "text/plain", "mesh not found\n");
      return reply(http::status::ok, mime_of(mesh.file), std::move(*body));
    }
    if (target == "/" || target.empty()) target = "/index.html";
    const fs::path rel = fs::path(target.substr(1)).lexically_normal();
    if (rel.empty() || rel.is_absolute() || *rel.begin() == "..") {
      return reply(http::status::bad_request, "text/plain", "bad path\n");
    }
    const fs::path file = server_.config.web_root / rel;
    std::error_code ec;
    if (!fs::is_regular_file(file, ec)) return reply(http::status::not_found, "text/plain", "not found\n");
    auto body = read_file(file);
    if (!body) return reply(http::status::not_found, "text/plain", "not readable\n");
    reply(http::status::ok, mime_of(file), std::move(*body));
  }

  void reply(http::status status, const std::string& type, std::string body) {
    auto res = std::make_shared<http::response<http::string_body>>(status, req_.version());
    res->set(http::field::server, "comand");
    res->set(http::field::content_type, type);
    res->set(http::field::cache_control, "no-cache");
    if (!server_.config.token.empty() && status == http::status::ok) {
      res->set(http::field::set_cookie,
               "comand_token=" + server_.config.token + "; Path=/; HttpOnly; SameSite=Strict");
    }
    res->keep_alive(req_.keep_alive());
    if (req_.method() != http::verb::head) res->body() = std::move(body);
    res->prepare_payload();
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
      if (ec || !res->keep_alive()) return self->close();
      self->read();
    });
  }

  beast::tcp_stream stream_;
  ViewerServer::Impl& server_;
  beast::flat_buffer buffer_;
  http::request<http::string_body> req_;
};

void ViewerServer::Impl::accept() {
  acceptor.async_accept([this](beast::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted) return;
    if (!ec) std::make_shared<HttpSession>(std::move(socket), *this)->run();
    accept();
  });
}

void ViewerServer::Impl::tick() {
  // A fixed rate: the next tick is one period after the last one was due, not after its work
  // ended (the work would otherwise lower the rate: 50 Hz became 45); a server that fell more
  // than a period behind (a stalled machine) starts over from now instead of sending a burst.
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(1.0 / config.rate_hz));
  const auto now = std::chrono::steady_clock::now();
  next_tick = next_tick.time_since_epoch().count() == 0 || now - next_tick > period ? now + period : next_tick + period;
  timer.expires_at(next_tick);
  timer.async_wait([this](beast::error_code ec) {
    if (ec) return;
    if (!sessions.empty()) {
      const TelemetryRecord r = source->record();
      const RuntimeStatus s = source->status();
      const auto t_ns = static_cast<std::uint64_t>(std::llround(r.time_s * 1e9));
      bool tf = false, truth = false, sc = false, st = false;
      for (const auto& w : sessions) {
        tf = tf || w->subscribed(Channel::kTransforms);
        truth = truth || w->subscribed(Channel::kTruth);
        sc = sc || w->subscribed(Channel::kScene);
        st = st || w->subscribed(Channel::kState);
      }
      // Built once per tick for every client; copies keep a session closing meanwhile harmless.
      const std::string tf_msg = tf ? scene.transforms(r).dump() : std::string();
      const json truth_json = truth ? scene.truth_transforms(r) : json();
      const std::string truth_msg = truth && !truth_json.is_null() ? truth_json.dump() : std::string();
      const std::string scene_msg = sc ? scene.scene(r).dump() : std::string();
      std::string state_msg;
      if (st) {
        json state = scene.state(r, s);
        state.update(source->extra_state());
        // When the server sent it (Unix time, s): a client on the same clock sees how late a
        // message arrives and the rate at which they were sent, whatever the control clock does.
        state["sent_unix_s"] =
            std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
        state_msg = state.dump();
      }
      const std::vector<std::shared_ptr<WsSession>> targets(sessions.begin(), sessions.end());
      for (const auto& w : targets) {
        if (tf) w->offer(Channel::kTransforms, t_ns, tf_msg);
        if (!truth_msg.empty()) w->offer(Channel::kTruth, t_ns, truth_msg);
        if (sc) w->offer(Channel::kScene, t_ns, scene_msg);
        if (st) w->offer(Channel::kState, t_ns, state_msg);
      }
    }
    tick();
  });
}

json ViewerServer::Impl::handle_request(const std::string& payload) {
  requests.fetch_add(1, std::memory_order_relaxed);
  PeerCredentials peer;
  peer.pid = 0;
  peer.uid = static_cast<uid_t>(-1);  // a web client has no Unix credentials
  peer.gid = static_cast<gid_t>(-1);
  nlohmann::json id;
  try {
    const json parsed = json::parse(payload);
    if (parsed.is_object()) {
      if (auto local = source->local_request(parsed)) return *local;
    }
  } catch (const std::exception&) {
    // not JSON: respond() below answers bad_request
  }
  if (config.read_only) {
    try {
      const Request req = parse_request(payload, id);
      if (!read_only_allowed(req.cmd)) {
        return make_error_response(ErrorCode::permission_denied,
                                   req.cmd + ": the viewer is read-only (viewer.read_only)", id);
      }
    } catch (const RequestError& e) {
      return make_error_response(e.code, e.what(), id);
    }
  }
  json response = respond(payload, peer, handler);
  if (!response.value("ok", false)) {
    spdlog::info("viewer: request refused: {}", payload.substr(0, 200));
  } else {
    try {
      const json p = json::parse(payload);
      if (p.value("cmd", "") != "status" && p.value("cmd", "") != "bus" &&
          p.value("cmd", "").rfind("gains_l", 0) != 0) {
        spdlog::info("viewer: request {}", p.dump());
      }
    } catch (const std::exception&) {
    }
  }
  return response;
}

ViewerServer::ViewerServer(const ViewerConfig& config, Runtime& runtime, RequestHandler handler)
    : ViewerServer(config, std::make_shared<RuntimeSource>(runtime), std::move(handler)) {}

ViewerServer::ViewerServer(const ViewerConfig& config, std::shared_ptr<ViewerSource> source,
                           RequestHandler handler)
    : impl_(std::make_unique<Impl>(config, std::move(source), std::move(handler))) {
  beast::error_code ec;
  const auto address = asio::ip::make_address(config.address == "localhost" ? "127.0.0.1" : config.address, ec);
  const std::string where = "viewer: " + config.address + ":" + std::to_string(config.port);
  if (ec) throw std::runtime_error(where + ": not an IP address: " + ec.message());
  const tcp::endpoint ep(address, static_cast<std::uint16_t>(config.port));
  tcp::acceptor& a = impl_->acceptor;
  a.open(ep.protocol(), ec);
  if (!ec) a.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) a.bind(ep, ec);
  if (!ec) a.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) throw std::runtime_error(where + ": cannot listen: " + ec.message());
  port_ = a.local_endpoint().port();
}

ViewerServer::~ViewerServer() { stop(); }

void ViewerServer::start() {
  if (started_) return;
  started_ = true;
  impl_->accept();
  impl_->tick();
  thread_ = std::thread([this] {
    try {
      impl_->io.run();
    } catch (const std::exception& e) {
      spdlog::error("viewer: server thread ended: {}", e.what());
    }
  });
}

void ViewerServer::stop() {
  if (!started_) return;
  started_ = false;
  asio::post(impl_->io, [this] {
    beast::error_code ec;
    impl_->acceptor.close(ec);
    impl_->timer.cancel();
    const std::vector<std::shared_ptr<WsSession>> all(impl_->sessions.begin(), impl_->sessions.end());
    for (const auto& s : all) s->close();
    impl_->io.stop();
  });
  if (thread_.joinable()) thread_.join();
}

ViewerStats ViewerServer::stats() const noexcept {
  const Impl& i = *impl_;
  return {i.clients.load(), i.sessions_total.load(), i.frames_sent.load(), i.frames_dropped.load(),
          i.http_requests.load(), i.unauthorized.load(), i.requests.load()};
}

}  // namespace comand::daemon::web
