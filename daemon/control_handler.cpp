#include "daemon/control_handler.hpp"

#include <chrono>
#include <thread>
#include <spdlog/spdlog.h>

#include <cmath>
#include <numbers>
#include <string>

#include "control/gait_generator.hpp"
#include "control/params.hpp"
#include "daemon/control_files.hpp"

namespace comand::daemon {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const char* phase_name(std::uint8_t p) {
  switch (static_cast<control::GaitPhase>(p)) {
    case control::GaitPhase::kStanding:
      return "standing";
    case control::GaitPhase::kStartShift:
      return "start_shift";
    case control::GaitPhase::kSingleSupport:
      return "single_support";
    case control::GaitPhase::kStopShift:
      return "stop_shift";
  }
  return "?";
}

json param_json(const control::ParamSpec& s, double value) {
  json j{{"name", s.name}, {"unit", s.unit}, {"min", s.min}, {"max", s.max},
         {"kind", control::to_string(s.kind)}, {"doc", s.doc}};
  if (s.kind == control::ParamKind::kBoolean) {
    j["value"] = value != 0.0;
  } else if (s.kind == control::ParamKind::kInteger) {
    j["value"] = static_cast<long long>(std::llround(value));
  } else {
    j["value"] = value;
  }
  // Keep "name, value" first for tables.
  return json{{"name", j["name"]}, {"value", j["value"]}, {"unit", j["unit"]}, {"min", j["min"]},
              {"max", j["max"]}, {"kind", j["kind"]}, {"doc", j["doc"]}};
}

void check(const RequestOutcome& r) {
  if (!r) return;
  ErrorCode code = ErrorCode::internal;
  if (const auto parsed = parse_error_code(r->code)) code = *parsed;
  throw RequestError(code, r->message);
}

json accepted(const Runtime& rt) {
  return json{{"accepted", true}, {"state", to_string(rt.status().state)}};
}

GainsFilePolicy gains_policy(const DaemonConfig& c) {
  GainsFilePolicy p;
  p.directories = c.gains_files.directories;
  p.max_bytes = c.gains_files.max_bytes;
  p.daemon_config = c.source.empty() ? fs::path() : fs::absolute(c.source);
  return p;
}

// The mapped values of other node k (plan.nodes, role other) as {"0xIIII:SS": value} in TPDO
// order, with its flags: what `comanctl status` and `comanctl bus` show of it.
json other_node_json(const hal::BusPlan& plan, const RuntimeStatus& s, std::size_t k) {
  const hal::OtherNodeConfig& c = plan.nodes[k];
  json j{{"name", c.name}, {"bus", plan.buses[static_cast<std::size_t>(c.bus)].name}, {"node", c.node}};
  if (k >= RuntimeStatus::kStatusOtherNodes) {
    j["values"] = nullptr;  // beyond the status record's capacity
    return j;
  }
  const hal::OtherNodeData& d = s.other_nodes[k];
  j["valid"] = d.valid;
  j["fresh"] = d.fresh;
  j["error"] = d.error;
  json values = json::object();
  for (std::size_t i = 0; i < c.values.size() && i < d.count; ++i) values[c.values[i].object] = d.value[i];
  j["values"] = values;
  if (!c.outputs.empty()) {
    json outputs = json::object();  // what the master sends in the node's RPDO now
    for (std::size_t i = 0; i < c.outputs.size() && i < d.output_count; ++i) outputs[c.outputs[i].object] = d.output[i];
    j["outputs"] = outputs;
  }
  return j;
}

}  // namespace

json status_json(const Runtime& rt) {
  const RuntimeStatus s = rt.status();
  const double deg = 180.0 / std::numbers::pi;
  json j;
  j["state"] = to_string(s.state);
  j["fault"] = to_string(s.fault);
  j["cycle"] = s.cycle;
  j["time_s"] = s.time_s;
  j["sim_time_s"] = s.sim_time_s;
  j["controller"] = control::to_string(s.controller_status);
  j["gait"] = {{"phase", phase_name(s.gait_phase)}, {"steps", s.steps}};
  j["command"] = {{"vx", s.command[0]}, {"vy", s.command[1]}, {"wz", s.command[2]}};
  j["estimate"] = {{"com", s.com},
                   {"com_velocity", s.com_velocity},
                   {"base_rpy_deg", {s.base_rpy[0] * deg, s.base_rpy[1] * deg, s.base_rpy[2] * deg}},
                   {"tilt_deg", s.tilt_deg},
                   {"valid", s.estimate_valid}};
  j["hal_fault"] = {{"cause", to_string(s.hal_fault)}, {"joint", s.hal_fault_joint}};
  j["arm"] = {{"pending", s.arm_pending},
              {"blocker", to_string(s.arm_blocker)},
              {"joint", s.arm_blocker_joint},
              {"refused", s.arm_refused}};
  j["shutdown"] = to_string(s.shutdown);
  if (rt.config().testing.fault_injection) {
    j["testing"] = {{"fault_injection", true}, {"injected_faults", s.injected_faults}};
  }
  j["torque_scale"] = s.torque_scale;
  j["timing_us"] = {{"cycle", s.cycle_us},
                    {"estimator", s.timings.estimator_us},
                    {"mpc", s.timings.mpc_us},
                    {"wbc", s.timings.wbc_us}};
  j["counters"] = {{"overruns", s.overruns},
                   {"qp_failures", s.qp_failures},
                   {"estimator_failures", s.estimator_failures},
                   {"hal_incomplete_cycles", s.hal_incomplete_cycles},
                   {"held_cycles", s.held_cycles},
                   {"invalid_torques", s.invalid_torques},
                   {"max_stall_s", s.max_stall_s},
                   {"params_applied", s.params_applied}};
  if (const hal::BusPlan& plan = rt.bus_plan(); !plan.nodes.empty()) {
    json nodes = json::array();
    for (std::size_t k = 0; k < plan.nodes.size(); ++k) nodes.push_back(other_node_json(plan, s, k));
    j["nodes"] = nodes;
  }
  if (const auto t = rt.telemetry_stats()) {
    j["telemetry"] = {{"file", t->current_file.string()},
                      {"written", t->written},
                      {"dropped", t->dropped}};
  }
  return j;
}

RequestHandler make_runtime_handler(Runtime& rt, std::function<json()> extra_status) {
  return [&rt, extra = std::move(extra_status)](const Request& req) -> json {
    const json& a = req.args;
    if (req.cmd == "status") {
      json j = status_json(rt);
      if (extra) j.update(extra());
      return j;
    }
    if (req.cmd == "walk") {
      check(rt.request_walk({a.value("vx", 0.0), a.value("vy", 0.0), a.value("wz", 0.0)}));
      spdlog::info("request from uid {}: walk vx={} vy={} wz={}", req.peer.uid, a.value("vx", 0.0),
                   a.value("vy", 0.0), a.value("wz", 0.0));
      return accepted(rt);
    }
    if (req.cmd == "stop") {
      check(rt.request_stop());
      spdlog::info("request from uid {}: stop", req.peer.uid);
      return accepted(rt);
    }
    if (req.cmd == "estop") {
      check(rt.request_estop());
      spdlog::warn("request from uid {}: EMERGENCY STOP", req.peer.uid);
      return accepted(rt);
    }
    if (req.cmd == "reset") {
      check(rt.request_reset());
      spdlog::info("request from uid {}: reset (re-arm)", req.peer.uid);
      return accepted(rt);
    }
    if (req.cmd == "gains_list") {
      const std::string prefix = a.value("prefix", std::string());
      const control::ControllerConfig p = rt.params();
      json list = json::array();
      for (const control::ParamSpec& s : control::controller_param_specs()) {
        if (s.name.rfind(prefix, 0) == 0) list.push_back(param_json(s, s.get(p)));
      }
      if (list.empty()) {
        throw RequestError(ErrorCode::invalid_argument,
                           "gains list: no parameter starts with '" + prefix + "'");
      }
      return json{{"params", list}};
    }
    if (req.cmd == "gains_get") {
      const std::string name = a.at("name").get<std::string>();
      const control::ParamSpec* s = control::find_controller_param(name);
      if (s == nullptr) {
        std::string msg = "unknown parameter '" + name + "'";
        const std::string close = control::closest_controller_param(name);
        if (!close.empty()) msg += " (did you mean '" + close + "'?)";
        throw RequestError(ErrorCode::invalid_argument, msg);
      }
      return param_json(*s, s->get(rt.params()));
    }
    if (req.cmd == "gains_set") {
      std::vector<std::pair<std::string, double>> values;
      for (const auto& [name, v] : a.at("values").items()) {
        const control::ParamSpec* s = control::find_controller_param(name);
        if (s != nullptr && v.is_boolean() && s->kind != control::ParamKind::kBoolean) {
          throw RequestError(ErrorCode::invalid_argument,
                             "gains set: '" + name + "' is " +
                                 (s->kind == control::ParamKind::kInteger ? "an integer" : "a real") +
                                 " parameter; got " + (v.get<bool>() ? "true" : "false") +
                                 ", expected a number");
        }
        values.emplace_back(name, v.is_boolean() ? (v.get<bool>() ? 1.0 : 0.0) : v.get<double>());
      }
      if (values.empty()) throw RequestError(ErrorCode::invalid_argument, "gains set: no values given");
      const control::ControllerConfig before = rt.params();
      check(rt.set_params(values));
      const control::ControllerConfig after = rt.params();
      json changed = json::array();
      for (const auto& [name, v] : values) {
        const control::ParamSpec* s = control::find_controller_param(name);
        changed.push_back({{"name", name}, {"old", s->get(before)}, {"new", s->get(after)}});
      }
      spdlog::info("request from uid {}: gains set ({} parameters)", req.peer.uid, values.size());
      return json{{"changed", changed}};
    }
    if (req.cmd == "gains_save") {
      const fs::path requested = a.contains("path") ? fs::path(a.at("path").get<std::string>())
                                                    : rt.config().controller_params;
      if (requested.empty()) {
        throw RequestError(ErrorCode::invalid_argument,
                           "gains save: no path given and the configuration has no "
                           "controller_params file");
      }
      const GainsFilePolicy policy = gains_policy(rt.config());
      try {
        const GainsFileLocation loc = locate_gains_file(policy, fs::absolute(requested));
        write_gains_file(policy, loc, control::controller_params_yaml(rt.params()));
        spdlog::info("request from uid {}: gains saved to {}", req.peer.uid, loc.full().string());
        return json{{"path", loc.full().string()}};
      } catch (const std::exception& e) {
        throw RequestError(ErrorCode::invalid_argument, std::string("gains save: ") + e.what());
      }
    }
    if (req.cmd == "gains_load") {
      const fs::path requested = a.at("path").get<std::string>();
      const GainsFilePolicy policy = gains_policy(rt.config());
      std::vector<std::pair<std::string, double>> values;
      std::string shown;
      try {
        const GainsFileLocation loc = locate_gains_file(policy, requested);
        shown = loc.full().string();
        values = parse_gains_yaml(read_gains_file(policy, loc), shown);
      } catch (const std::exception& e) {
        throw RequestError(ErrorCode::invalid_argument, std::string("gains load: ") + e.what());
      }
      const control::ControllerConfig before = rt.params();
      if (!values.empty()) check(rt.set_params(values));
      const control::ControllerConfig after = rt.params();
      int changed = 0;
      for (const control::ParamSpec& s : control::controller_param_specs()) {
        changed += s.get(before) != s.get(after) ? 1 : 0;
      }
      spdlog::info("request from uid {}: gains loaded from {} ({} changed)", req.peer.uid, shown,
                   changed);
      return json{{"path", shown}, {"changed", changed}};
    }
    if (req.cmd == "bus") {
      const RuntimeStatus s = rt.status();
      json buses = json::array();
      const hal::BusPlan& plan = rt.bus_plan();
      const auto loads = hal::compute_bus_loads(plan);
      // Measured load: the bits of the frames the master sent and received over a 250 ms window
      // of the control clock (simulated time with the in-process simulator).
      std::vector<hal::BusTraffic> t0, t1;
      const std::int64_t c0 = rt.clock_ns();
      const auto w0 = std::chrono::steady_clock::now();
      for (std::size_t b = 0; b < plan.buses.size(); ++b) t0.push_back(rt.bus_traffic(b));
      while (rt.clock_ns() - c0 < 250'000'000 && std::chrono::steady_clock::now() - w0 < std::chrono::seconds(2)) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      const double window_s = static_cast<double>(rt.clock_ns() - c0) * 1e-9;
      for (std::size_t b = 0; b < plan.buses.size(); ++b) t1.push_back(rt.bus_traffic(b));
      for (std::size_t b = 0; b < plan.buses.size(); ++b) {
        const hal::BusConfig& bc = plan.buses[b];
        const double nominal = static_cast<double>(t1[b].nominal_bits - t0[b].nominal_bits) / bc.bitrate;
        const double data = bc.fd() ? static_cast<double>(t1[b].data_bits - t0[b].data_bits) / bc.data_bitrate : 0.0;
        json measured = nullptr;
        if (window_s > 0.0) measured = 100.0 * (nominal + data) / window_s;
        buses.push_back({{"name", bc.name},
                         {"interface", bc.interface},
                         {"bitrate", bc.bitrate},
                         {"data_bitrate", bc.data_bitrate},
                         {"nodes", loads[b].nodes},
                         {"peak_load_percent", 100.0 * loads[b].peak},
                         {"average_load_percent", 100.0 * loads[b].average},
                         {"measured_load_percent", measured},
                         {"measured_window_s", window_s},
                         {"frames_per_s", window_s > 0.0 ? static_cast<double>(t1[b].frames - t0[b].frames) / window_s : 0.0},
                         {"frames", t1[b].frames},
                         {"state", hal::to_string(t1[b].state)},
                         {"errors", {{"tx_dropped", t1[b].tx_dropped}, {"tx_errors", t1[b].tx_errors},
                                     {"rx_dropped", t1[b].rx_dropped}, {"error_frames", t1[b].error_frames},
                                     {"bus_off", t1[b].bus_off}, {"error_passive", t1[b].error_passive},
                                     {"restarted", t1[b].restarted}}}});
      }
      json events = json::object();
      for (std::size_t k = 0; k < hal::kHalEventKinds; ++k) {
        events[hal::to_string(static_cast<hal::HalEventKind>(k))] = s.hal_events[k];
      }
      // Per node: cycles in which its TPDOs were due and did not all arrive by the read deadline.
      json nodes = json::array();
      auto node_row = [&](const std::string& name, const char* role, int bus, int id, std::size_t index) {
        nodes.push_back({{"name", name},
                         {"role", role},
                         {"bus", plan.buses[static_cast<std::size_t>(bus)].name},
                         {"node", id},
                         {"tpdo_misses", index < RuntimeStatus::kStatusNodes ? json(s.hal_tpdo_misses[index]) : json(nullptr)}});
      };
      for (std::size_t j = 0; j < plan.joints.size(); ++j) node_row(plan.joints[j].name, "drive", plan.joints[j].bus, plan.joints[j].node, j);
      if (plan.imu.present) node_row(plan.imu.name, "imu", plan.imu.bus, plan.imu.node, plan.joints.size());
      // Other nodes: also their values (as in status).
      const std::size_t first_other = plan.joints.size() + (plan.imu.present ? 1 : 0);
      for (std::size_t k = 0; k < plan.nodes.size(); ++k) {
        node_row(plan.nodes[k].name, "other", plan.nodes[k].bus, plan.nodes[k].node, first_other + k);
        const json o = other_node_json(plan, s, k);
        for (const char* key : {"valid", "error", "values"}) {
          if (o.contains(key)) nodes.back()[key] = o[key];
        }
      }
      return json{{"buses", buses}, {"nodes", nodes}, {"events", events}, {"incomplete_cycles", s.hal_incomplete_cycles}};
    }
    if (req.cmd == "fault") {
      const std::string kind = a.at("kind").get<std::string>();
      const std::string target = a.value("target", std::string());
      std::uint16_t code = 0;
      if (a.contains("code")) {
        const double c = a.at("code").get<double>();
        if (!(c >= 1.0 && c <= 65535.0) || c != std::floor(c)) {
          throw RequestError(ErrorCode::invalid_argument,
                             "fault: code must be an EMCY error code, an integer in [1, 65535]");
        }
        code = static_cast<std::uint16_t>(c);
      }
      check(rt.request_fault(kind, target, code));
      spdlog::warn("request from uid {}: INJECTED FAULT {}{}{}", req.peer.uid, kind,
                   target.empty() ? "" : " ", target);
      json j = accepted(rt);
      j["fault"] = kind;
      if (!target.empty()) j["target"] = target;
      return j;
    }
    if (req.cmd == "output") {
      const std::string node = a.at("node").get<std::string>();
      const std::string object = a.at("object").get<std::string>();
      const double value = a.at("value").get<double>();
      check(rt.request_output(node, object, value));
      const hal::OutputTarget t = hal::resolve_output(rt.bus_plan(), node, object, value);
      const hal::OtherNodeConfig::Output& o =
          rt.bus_plan().nodes[static_cast<std::size_t>(t.node)].outputs[static_cast<std::size_t>(t.output)];
      spdlog::info("request from uid {}: output {} {} '{}' = {}", req.peer.uid, node, o.object, o.name, value);
      json j = accepted(rt);
      j["node"] = node;
      j["object"] = o.object;
      j["name"] = o.name;
      j["value"] = value;
      return j;
    }
    if (req.cmd == "log_level") {
      const std::string level = a.at("level").get<std::string>();
      const auto l = spdlog::level::from_str(level);
      if (l == spdlog::level::off && level != "off") {
        throw RequestError(ErrorCode::invalid_argument, "unknown log level '" + level + "'");
      }
      spdlog::set_level(l);
      return json{{"level", level}};
    }
    throw RequestError(ErrorCode::unknown_command, "no handler for '" + req.cmd + "'");
  };
}

RequestHandler StartupGate::handler() {
  return [this](const Request& r) { return serve(r); };
}

void StartupGate::attach(RequestHandler real, std::function<void()> estop) {
  real_ = std::move(real);
  estop_ = std::move(estop);
  attached_.store(true);  // seq_cst: pairs with the latch in serve()
  if (estop_latched_.load() && estop_) {
    spdlog::warn("estop requested while starting: applied now");
    estop_();
  }
}

json StartupGate::serve(const Request& req) {
  if (req.cmd == "estop") {
    estop_latched_.store(true);  // before looking at attached_: attach() then sees the latch
    if (attached_.load()) return real_(req);
    spdlog::warn("request from uid {}: EMERGENCY STOP while starting (latched)", req.peer.uid);
    return json{{"accepted", true}, {"state", "init"}};
  }
  if (attached_.load()) return real_(req);
  if (req.cmd == "status") return json{{"state", "init"}, {"estop_latched", estop_latched_.load()}};
  throw RequestError(ErrorCode::wrong_state,
                     req.cmd + ": comand is starting (state is init); only status and estop are "
                               "served until the drives are booted");
}

}  // namespace comand::daemon
