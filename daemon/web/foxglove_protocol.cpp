#include "daemon/web/foxglove_protocol.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <charconv>
#include <cstring>

#include "control/controller.hpp"
#include "control/dynamics.hpp"
#include "control/gait_generator.hpp"
#include "control/qp/qp_solver.hpp"

namespace comand::daemon::web {

using nlohmann::json;

namespace {

// Minimal JSON schemas: Foxglove identifies the built-in types by schemaName.
constexpr std::string_view kVec3Schema =
    R"({"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}})";

std::string transforms_schema() {
  return std::string(R"({"type":"object","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{)"
                     R"("timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},)"
                     R"("parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":)") +
         std::string(kVec3Schema) +
         R"(,"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}})";
}

json channel(Channel id, const char* topic, const char* schema_name, const std::string& schema) {
  return json{{"id", static_cast<std::uint32_t>(id)}, {"topic", topic}, {"encoding", "json"},
              {"schemaName", schema_name}, {"schema", schema}, {"schemaEncoding", "jsonschema"}};
}

void put_u32(std::string& s, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) s.push_back(static_cast<char>((v >> (8 * i)) & 0xFFU));
}
void put_u64(std::string& s, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) s.push_back(static_cast<char>((v >> (8 * i)) & 0xFFU));
}
std::uint32_t get_u32(std::string_view s, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<std::uint8_t>(s[at + static_cast<std::size_t>(i)]);
  return v;
}

json stamp(double t_s) {
  const double sec = std::floor(t_s);
  return json{{"sec", static_cast<std::int64_t>(sec)},
              {"nsec", static_cast<std::int64_t>(std::llround((t_s - sec) * 1e9)) % 1'000'000'000}};
}
json vec3(double x, double y, double z) { return json{{"x", x}, {"y", y}, {"z", z}}; }
json quat_json(const Eigen::Quaterniond& q) {
  return json{{"x", q.x()}, {"y", q.y()}, {"z", q.z()}, {"w", q.w()}};
}
json yaw_quat(double yaw) {
  return json{{"x", 0.0}, {"y", 0.0}, {"z", std::sin(yaw / 2)}, {"w", std::cos(yaw / 2)}};
}
json color(double r, double g, double b, double a = 1.0) {
  return json{{"r", r}, {"g", g}, {"b", b}, {"a", a}};
}
json pose(const json& position, const json& orientation) {
  return json{{"position", position}, {"orientation", orientation}};
}
json identity_pose() { return pose(vec3(0, 0, 0), yaw_quat(0.0)); }

json entity(const std::string& id, double t_s) {
  return json{{"timestamp", stamp(t_s)}, {"frame_id", "world"}, {"id", id},
              {"lifetime", {{"sec", 0}, {"nsec", 0}}}, {"frame_locked", false},
              {"metadata", json::array()}, {"arrows", json::array()}, {"cubes", json::array()},
              {"spheres", json::array()}, {"cylinders", json::array()}, {"lines", json::array()},
              {"triangles", json::array()}, {"texts", json::array()}, {"models", json::array()}};
}

json sphere(double x, double y, double z, double d, const json& c) {
  return json{{"pose", pose(vec3(x, y, z), yaw_quat(0.0))}, {"size", vec3(d, d, d)}, {"color", c}};
}

json line(int type, const std::vector<json>& points, double thickness, const json& c) {
  return json{{"type", type},          {"pose", identity_pose()}, {"thickness", thickness},
              {"scale_invariant", false}, {"points", points},     {"color", c},
              {"colors", json::array()},  {"indices", json::array()}};
}

// Corners of the sole rectangle at (x, y, z) with yaw, counter-clockwise.
std::array<Eigen::Vector2d, 4> sole_corners(const control::SoleRectangle& s, double x, double y,
                                             double yaw) {
  const Eigen::Rotation2Dd r(yaw);
  const Eigen::Vector2d o(x, y);
  return {o + r * Eigen::Vector2d(s.x_min_m, s.y_min_m), o + r * Eigen::Vector2d(s.x_max_m, s.y_min_m),
          o + r * Eigen::Vector2d(s.x_max_m, s.y_max_m), o + r * Eigen::Vector2d(s.x_min_m, s.y_max_m)};
}

// Convex hull (monotone chain), counter-clockwise.
std::vector<Eigen::Vector2d> hull(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (p.size() < 3) return p;
  std::vector<Eigen::Vector2d> h(2 * p.size());
  std::size_t k = 0;
  const auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
  };
  for (const auto& q : p) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], q) <= 0) --k;
    h[k++] = q;
  }
  for (std::size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

// A float as the double of its shortest decimal text: JSON then carries "0.461", not
// "0.46100002527236938" (half the bytes; the same float when read back).
double compact(float v) {
  if (!std::isfinite(v)) return 0.0;
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  double d = 0.0;
  std::from_chars(buf, r.ptr, d);
  return d;
}

}  // namespace

json server_info(const std::string& session_id, bool read_only) {
  return json{{"op", "serverInfo"},
              {"name", "comand"},
              {"capabilities", json::array({"services"})},
              {"supportedEncodings", json::array({"json"})},
              {"metadata", {{"read_only", read_only ? "true" : "false"}, {"run_id", session_id}}},
              {"sessionId", session_id}};
}

json advertise_channels() {
  const std::string tf = transforms_schema();
  json channels = json::array();
  channels.push_back(channel(Channel::kTransforms, "/tf", "foxglove.FrameTransforms", tf));
  channels.push_back(channel(Channel::kScene, "/scene", "foxglove.SceneUpdate",
                             R"({"type":"object","properties":{"deletions":{"type":"array"},"entities":{"type":"array"}}})"));
  channels.push_back(channel(Channel::kState, "/comand/state", "comand.State",
                             R"({"type":"object","description":"comand telemetry record and status - docs/viewer.md"})"));
  channels.push_back(channel(Channel::kTruth, "/truth/tf", "foxglove.FrameTransforms", tf));
  return json{{"op", "advertise"}, {"channels", channels}};
}

json advertise_services() {
  const char* schema = R"({"type":"object","description":"a control-socket request / response - docs/comanctl.md"})";
  json svc{{"id", kRequestService},
           {"name", "/comand/request"},
           {"type", "comand.Request"},
           {"requestSchema", schema},
           {"responseSchema", schema}};
  return json{{"op", "advertiseServices"}, {"services", json::array({svc})}};
}

json status_message(int level, const std::string& message) {
  return json{{"op", "status"}, {"level", level}, {"message", message}};
}

std::string message_frame(std::uint32_t subscription, std::uint64_t time_ns, std::string_view payload) {
  std::string s;
  s.reserve(13 + payload.size());
  s.push_back(static_cast<char>(kOpMessageData));
  put_u32(s, subscription);
  put_u64(s, time_ns);
  s.append(payload);
  return s;
}

std::optional<ServiceCall> parse_service_call(std::string_view f, std::string& error) {
  if (f.size() < 13 || static_cast<std::uint8_t>(f[0]) != kOpClientServiceCall) {
    error = "service call: expected opcode 0x02 and at least 13 bytes, got " + std::to_string(f.size());
    return std::nullopt;
  }
  ServiceCall c;
  c.service_id = get_u32(f, 1);
  c.call_id = get_u32(f, 5);
  const std::uint32_t n = get_u32(f, 9);
  if (13 + static_cast<std::size_t>(n) > f.size()) {
    error = "service call: encoding length " + std::to_string(n) + " exceeds the frame";
    return std::nullopt;
  }
  c.encoding = std::string(f.substr(13, n));
  c.payload = std::string(f.substr(13 + n));
  return c;
}

std::string service_response_frame(const ServiceCall& call, std::string_view payload) {
  std::string s;
  s.push_back(static_cast<char>(kOpServiceCallResponse));
  put_u32(s, call.service_id);
  put_u32(s, call.call_id);
  put_u32(s, static_cast<std::uint32_t>(call.encoding.size()));
  s.append(call.encoding);
  s.append(payload);
  return s;
}

SceneBuilder::SceneBuilder(const control::Robot& robot)
    : robot_(robot), data_(robot.model), q_(robot.indices.nominal_q) {}

json SceneBuilder::link_transforms(const Eigen::VectorXd& q, double t, const std::string& prefix) {
  json list = json::array();
  if (control::forward_kinematics(robot_.model, data_, q) != control::DynamicsStatus::ok) return list;
  const json ts = stamp(t);
  for (int f = 0; f < robot_.model.num_frames(); ++f) {
    const control::Se3& p = data_.frame_placement(f);
    const Eigen::Quaterniond rq(p.rotation);
    list.push_back({{"timestamp", ts},
                    {"parent_frame_id", "world"},
                    {"child_frame_id", prefix + robot_.model.frame(f).name},
                    {"translation", vec3(p.translation.x(), p.translation.y(), p.translation.z())},
                    {"rotation", quat_json(rq)}});
  }
  return list;
}

json SceneBuilder::transforms(const TelemetryRecord& r) {
  for (int k = 0; k < 3; ++k) q_(k) = r.base_pos[static_cast<std::size_t>(k)];
  Eigen::Quaterniond b(r.base_quat[0], r.base_quat[1], r.base_quat[2], r.base_quat[3]);
  if (b.norm() < 1e-6) b = Eigen::Quaterniond::Identity();
  b.normalize();
  q_(3) = b.x(), q_(4) = b.y(), q_(5) = b.z(), q_(6) = b.w();
  const int nj = std::min<int>(robot_.model.num_joints(), r.num_joints);
  for (int j = 0; j < nj; ++j) q_(7 + j) = r.q[static_cast<std::size_t>(j)];
  return json{{"transforms", link_transforms(q_, r.time_s, "")}};
}

json SceneBuilder::truth_transforms(const TelemetryRecord& r) {
  if (r.truth_valid == 0) return nullptr;
  Eigen::VectorXd q = q_;
  for (int k = 0; k < 3; ++k) q(k) = r.truth_base_pos[static_cast<std::size_t>(k)];
  Eigen::Quaterniond b(r.truth_base_quat[0], r.truth_base_quat[1], r.truth_base_quat[2],
                       r.truth_base_quat[3]);
  b.normalize();
  q(3) = b.x(), q(4) = b.y(), q(5) = b.z(), q(6) = b.w();
  const int nj = std::min<int>(robot_.model.num_joints(), r.num_joints);
  for (int j = 0; j < nj; ++j) q(7 + j) = r.truth_q[static_cast<std::size_t>(j)];
  json out{{"transforms", link_transforms(q, r.time_s, "truth/")}};
  return out;
}

json SceneBuilder::scene(const TelemetryRecord& r) const {
  const double t = r.time_s;
  const control::SoleRectangle& sole = robot_.description.sole;
  const double ground = std::min(r.foot_l[2], r.foot_r[2]);
  json entities = json::array();

  // Footstep plan of layer 3: rotated footprints.
  json steps = entity("footsteps", t);
  for (std::size_t i = 0; i < r.plan_steps && i < kTelemetryPlanSteps; ++i) {
    const double x = r.plan[3 * i], y = r.plan[3 * i + 1], yaw = r.plan[3 * i + 2];
    const double cx = 0.5 * (sole.x_min_m + sole.x_max_m), cy = 0.5 * (sole.y_min_m + sole.y_max_m);
    const Eigen::Vector2d c = Eigen::Vector2d(x, y) + Eigen::Rotation2Dd(yaw) * Eigen::Vector2d(cx, cy);
    steps["cubes"].push_back({{"pose", pose(vec3(c.x(), c.y(), ground + 0.002), yaw_quat(yaw))},
                              {"size", vec3(sole.x_max_m - sole.x_min_m, sole.y_max_m - sole.y_min_m, 0.004)},
                              {"color", color(0.2, 0.5, 1.0, 0.35 + 0.15 * static_cast<double>(i == 0))}});
  }
  entities.push_back(steps);

  // Soles, support polygon, CoP and contact forces.
  json feet = entity("feet", t);
  std::vector<Eigen::Vector2d> support;
  const std::array<const std::array<float, 3>*, 2> foot{&r.foot_l, &r.foot_r};
  const std::array<const std::array<float, 3>*, 2> force{&r.force_l, &r.force_r};
  const std::array<const std::array<float, 2>*, 2> cop{&r.cop_l, &r.cop_r};
  for (std::size_t f = 0; f < 2; ++f) {
    const auto corners = sole_corners(sole, (*foot[f])[0], (*foot[f])[1], r.foot_yaw[f]);
    std::vector<json> pts;
    for (const auto& c : corners) pts.push_back(vec3(c.x(), c.y(), (*foot[f])[2] + 0.001));
    const bool contact = (r.contact_mask & (1U << f)) != 0;
    feet["lines"].push_back(line(1, pts, 0.004, contact ? color(0.1, 0.8, 0.2) : color(0.6, 0.6, 0.6)));
    if (!contact) continue;
    support.insert(support.end(), corners.begin(), corners.end());
    const double fz = (*force[f])[2];
    feet["spheres"].push_back(sphere((*cop[f])[0], (*cop[f])[1], (*foot[f])[2], 0.02, color(1.0, 0.2, 0.1)));
    const Eigen::Vector3d fv((*force[f])[0], (*force[f])[1], fz);
    if (fv.norm() > 1.0) {
      const Eigen::Quaterniond q = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitX(), fv);
      feet["arrows"].push_back({{"pose", pose(vec3((*cop[f])[0], (*cop[f])[1], (*foot[f])[2]), quat_json(q))},
                                {"shaft_length", 0.001 * fv.norm()},  // 1 mm per N
                                {"shaft_diameter", 0.008},
                                {"head_length", 0.03},
                                {"head_diameter", 0.02},
                                {"color", color(1.0, 0.5, 0.0)}});
    }
  }
  entities.push_back(feet);
  json poly = entity("support_polygon", t);
  if (!support.empty()) {
    std::vector<json> pts;
    for (const auto& p : hull(support)) pts.push_back(vec3(p.x(), p.y(), ground + 0.003));
    poly["lines"].push_back(line(1, pts, 0.006, color(1.0, 1.0, 0.2)));
  }
  entities.push_back(poly);

  // CoM, its ground projection, the MPC's CoM reference and the swing reference of layer 2.
  json com = entity("com", t);
  com["spheres"].push_back(sphere(r.com[0], r.com[1], r.com[2], 0.04, color(0.9, 0.1, 0.9)));
  com["spheres"].push_back(sphere(r.com[0], r.com[1], ground, 0.025, color(0.9, 0.1, 0.9, 0.6)));
  com["spheres"].push_back(sphere(r.com_ref[0], r.com_ref[1], ground, 0.02, color(0.3, 0.9, 0.9, 0.8)));
  com["lines"].push_back(line(0, {vec3(r.com[0], r.com[1], r.com[2]), vec3(r.com[0], r.com[1], ground)},
                              0.003, color(0.9, 0.1, 0.9, 0.6)));
  entities.push_back(com);
  json swing = entity("swing", t);
  if (r.gait_phase == static_cast<std::uint8_t>(control::GaitPhase::kSingleSupport)) {
    swing["spheres"].push_back(sphere(r.swing_ref[0], r.swing_ref[1], r.swing_ref[2], 0.02, color(0.2, 1.0, 1.0)));
  }
  entities.push_back(swing);
  return json{{"deletions", json::array()}, {"entities", entities}};
}

json SceneBuilder::state(const TelemetryRecord& r, const RuntimeStatus& s) const {
  const auto arr = [](const auto& a, std::size_t n) {
    json j = json::array();
    for (std::size_t i = 0; i < n; ++i) j.push_back(compact(a[i]));
    return j;
  };
  json j;
  j["cycle"] = r.cycle;
  j["time_s"] = r.time_s;
  j["sim_time_s"] = s.sim_time_s;
  j["supervisor_state"] = to_string(static_cast<SupervisorState>(r.supervisor_state));
  j["fault"] = to_string(s.fault);
  j["hal_fault"] = to_string(s.hal_fault);
  j["gait_phase"] = control::to_string(static_cast<control::GaitPhase>(r.gait_phase));
  j["support"] = r.support == 0 ? "left" : "right";
  j["steps"] = s.steps;
  j["contact"] = {(r.contact_mask & 1U) != 0, (r.contact_mask & 2U) != 0};
  j["controller_status"] = control::to_string(static_cast<control::ControllerStatus>(r.controller_status));
  j["qp_status"] = control::qp::to_string(static_cast<control::qp::QpStatus>(r.qp_status));
  j["qp_iterations"] = r.qp_iterations;
  j["timing_us"] = {{"cycle", compact(r.cycle_us)}, {"estimator", compact(r.estimator_us)},
                    {"mpc", compact(r.mpc_us)}, {"wbc", compact(r.wbc_us)}, {"latency", compact(r.latency_us)}};
  j["cmd"] = {{"vx", compact(r.cmd_vx)}, {"vy", compact(r.cmd_vy)}, {"wz", compact(r.cmd_wz)}};
  j["com"] = arr(r.com, 3);
  j["com_vel"] = arr(r.com_vel, 3);
  j["com_ref"] = arr(r.com_ref, 3);
  j["base_pos"] = arr(r.base_pos, 3);
  j["base_quat_wxyz"] = arr(r.base_quat, 4);
  j["base_rpy"] = arr(r.base_rpy, 3);
  j["foot_l"] = arr(r.foot_l, 3);
  j["foot_r"] = arr(r.foot_r, 3);
  j["foot_yaw"] = arr(r.foot_yaw, 2);
  j["force_l"] = arr(r.force_l, 3);
  j["force_r"] = arr(r.force_r, 3);
  j["cop_l"] = arr(r.cop_l, 2);
  j["cop_r"] = arr(r.cop_r, 2);
  j["swing_ref"] = arr(r.swing_ref, 3);
  json plan = json::array();
  for (std::size_t i = 0; i < r.plan_steps && i < kTelemetryPlanSteps; ++i) plan.push_back(arr(&r.plan[3 * i], 3));
  j["plan"] = plan;
  const std::size_t n = std::min<std::size_t>(r.num_joints, static_cast<std::size_t>(robot_.model.num_joints()));
  json names = json::array();
  for (std::size_t i = 0; i < n; ++i) names.push_back(robot_.model.joint(static_cast<int>(i)).name);
  j["joints"] = {{"names", names}, {"q", arr(r.q, n)}, {"qd", arr(r.qd, n)}, {"tau", arr(r.tau, n)}};
  if (r.truth_valid != 0) {
    j["truth"] = {{"base_pos", arr(r.truth_base_pos, 3)}, {"base_quat_wxyz", arr(r.truth_base_quat, 4)},
                  {"com", arr(r.truth_com, 3)}, {"q", arr(r.truth_q, n)}};
  }
  j["counters"] = {{"overruns", s.overruns},           {"qp_failures", s.qp_failures},
                   {"estimator_failures", s.estimator_failures},
                   {"hal_incomplete_cycles", s.hal_incomplete_cycles},
                   {"held_cycles", s.held_cycles},     {"invalid_torques", s.invalid_torques},
                   {"params_applied", s.params_applied}, {"max_stall_s", s.max_stall_s}};
  j["torque_scale"] = s.torque_scale;
  j["estimate_valid"] = s.estimate_valid;
  j["arm"] = {{"pending", s.arm_pending}, {"blocker", to_string(s.arm_blocker)}, {"refused", s.arm_refused}};
  return j;
}

}  // namespace comand::daemon::web
