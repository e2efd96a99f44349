// Operator requests and gains: validated against the published state, then handed to the RT side
// through the lock-free mailbox (daemon/request_mailbox.hpp).
//
// Thread contract: every function here runs on normal threads (control-socket threads, tests),
// never on the RT thread. request_estop() takes no lock (an estop is never blocked by a gains
// request in progress); the others are serialised by request_mutex_, which the RT thread never
// takes.
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

#include "daemon/atomic_file.hpp"
#include "daemon/runtime.hpp"

namespace comand::daemon {

namespace fs = std::filesystem;

namespace {

RequestFailure wrong_state(const std::string& what, SupervisorState s) {
  return {"wrong_state", what + " (state is " + to_string(s) + ")"};
}

}  // namespace

RequestOutcome Runtime::request_walk(const control::VelocityCommand& c) {
  const std::lock_guard lock(request_mutex_);
  struct Bound {
    const char* name;
    double value;
    double limit;
    const char* unit;
  };
  // A robot whose legs cannot turn its soles (no hip yaw, control::turn_authority) cannot turn.
  // Checked first: the reason is clearer than a yaw-rate limit of 0 in its controller file.
  if (c.wz_radps != 0.0 && !controller_->turn().can_turn) {
    return RequestFailure{"invalid_argument", "walk: wz = " + std::to_string(c.wz_radps) + " rad/s: " + controller_->turn().reason};
  }
  // Limits from the controller parameters (walk.max_*; current_params_ is guarded by request_mutex_).
  const auto& lim = current_params_.walk;
  for (const Bound& b : {Bound{"vx", c.vx_mps, lim.max_vx_m_s, "m/s"}, Bound{"vy", c.vy_mps, lim.max_vy_m_s, "m/s"},
                         Bound{"wz", c.wz_radps, lim.max_wz_rad_s, "rad/s"}}) {
    if (!std::isfinite(b.value) || std::abs(b.value) > b.limit) {
      return RequestFailure{"invalid_argument", std::string("walk: ") + b.name + " = " +
                                                    std::to_string(b.value) + ": expected |" +
                                                    b.name + "| <= " + std::to_string(b.limit) +
                                                    " " + b.unit};
    }
  }
  const SupervisorState s = state_pub_.load();
  if (s != SupervisorState::kStanding && s != SupervisorState::kWalking) {
    return wrong_state("walk needs the robot standing or walking; arm it with 'reset' first", s);
  }
  mailbox_.post_walk(c);
  return std::nullopt;
}

RequestOutcome Runtime::request_fault(const std::string& kind, const std::string& target,
                                     std::uint16_t code) {
  const std::lock_guard lock(request_mutex_);
  const std::string what = "fault " + kind;
  if (!config_.testing.fault_injection) {
    return RequestFailure{"wrong_state",
                          what + ": fault injection is disabled; it needs 'testing: "
                                 "{fault_injection: true}' in the daemon configuration " +
                              config_.source.string() + " (test setups only, never on a robot)"};
  }
  PendingInjection p;
  auto joint_target = [&](bool imu_allowed) -> std::optional<RequestFailure> {
    for (const hal::JointConfig& j : plan_.joints) {
      if (j.name == target) {
        p.bus = static_cast<std::int16_t>(j.bus);
        p.node = j.node;
        return std::nullopt;
      }
    }
    if (imu_allowed && target == plan_.imu.name) {
      p.bus = static_cast<std::int16_t>(plan_.imu.bus);
      p.node = plan_.imu.node;
      return std::nullopt;
    }
    std::string names;
    for (const hal::JointConfig& j : plan_.joints) names += (names.empty() ? "" : ", ") + j.name;
    if (imu_allowed) names += ", " + plan_.imu.name;
    return RequestFailure{"invalid_argument", what + ": target '" + target + "' is not " +
                                                  (imu_allowed ? "a node" : "a joint") +
                                                  " of the bus plan " + config_.bus_plan.string() +
                                                  " (expected one of: " + names + ")"};
  };
  if (kind == "drive_fault") {
    p.fault = InjectedFault::kDriveFault;
    if (auto f = joint_target(false)) return f;
  } else if (kind == "silence") {
    p.fault = InjectedFault::kSilentNode;
    if (auto f = joint_target(true)) return f;
  } else if (kind == "bus_off") {
    p.fault = InjectedFault::kBusOff;
    const int b = plan_.bus_index(target);
    if (b < 0) {
      std::string names;
      for (const hal::BusConfig& bc : plan_.buses) names += (names.empty() ? "" : ", ") + bc.name;
      return RequestFailure{"invalid_argument", what + ": target '" + target +
                                                    "' is not a bus of the bus plan " +
                                                    config_.bus_plan.string() +
                                                    " (expected one of: " + names + ")"};
    }
    p.bus = static_cast<std::int16_t>(b);
  } else if (kind == "imu_fault" || kind == "imu_bad_data") {
    const bool emcy = kind == "imu_fault";
    p.fault = emcy ? InjectedFault::kImuFault : InjectedFault::kImuBadData;
    if (!target.empty() && target != plan_.imu.name) {
      return RequestFailure{"invalid_argument", what + ": target '" + target +
                                                    "' is not the IMU (expected '" +
                                                    plan_.imu.name + "' or nothing)"};
    }
    p.bus = static_cast<std::int16_t>(plan_.imu.bus);
    p.node = plan_.imu.node;
    if (emcy) p.code = code;
  } else if (kind == "clear") {
    if (!target.empty()) {
      return RequestFailure{"invalid_argument", what + ": takes no target (it ends every injected fault), got '" + target + "'"};
    }
    p.clear = true;
  } else {
    return RequestFailure{"invalid_argument", "fault: unknown kind '" + kind +
                                                  "' (expected drive_fault, silence, bus_off, "
                                                  "imu_fault, imu_bad_data or clear)"};
  }
  if (code != 0 && kind != "imu_fault") {
    return RequestFailure{"invalid_argument", what + ": code is only for imu_fault"};
  }
  if (!injections_.try_push(p)) {
    return RequestFailure{"wrong_state", what + ": too many injections pending (the RT loop is not cycling)"};
  }
  return std::nullopt;
}

RequestOutcome Runtime::request_output(const std::string& node, const std::string& object, double value) {
  const std::lock_guard lock(request_mutex_);
  hal::OutputTarget t;
  try {
    t = hal::resolve_output(plan_, node, object, value);
  } catch (const std::invalid_argument& e) {
    return RequestFailure{"invalid_argument", std::string("output: ") + e.what()};
  }
  if (!outputs_.try_push({t.node, t.output, t.raw, t.value})) {
    return RequestFailure{"wrong_state", "output: too many outputs pending (the RT loop is not cycling)"};
  }
  return std::nullopt;
}

RequestOutcome Runtime::request_stop() {
  const std::lock_guard lock(request_mutex_);
  mailbox_.post_stop();
  return std::nullopt;
}

RequestOutcome Runtime::request_estop() {
  mailbox_.post_estop();
  return std::nullopt;
}

RequestOutcome Runtime::request_reset() {
  const std::lock_guard lock(request_mutex_);
  const SupervisorState s = state_pub_.load();
  if (s != SupervisorState::kReady && s != SupervisorState::kDamping && s != SupervisorState::kEstop) {
    return wrong_state("reset arms the controller from ready, damping or estop", s);
  }
  mailbox_.post_reset();
  return std::nullopt;
}

control::ControllerConfig Runtime::params() const {
  const std::lock_guard lock(request_mutex_);
  return current_params_;
}

RequestOutcome Runtime::apply_config(const control::ControllerConfig& next) {
  // Caller holds request_mutex_.
  if (control::Controller::is_live_change(current_params_, next)) {
    if (options_.lockstep || !boot_done_) {
      if (!controller_->set_live_params(next)) return RequestFailure{"internal", "gains refused"};
    } else {
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
      std::uint64_t seq = 0;
      // The slot is busy only while the RT thread copies the previous configuration.
      while ((seq = mailbox_.try_post_params(next)) == 0) {
        if (std::chrono::steady_clock::now() > deadline) {
          return RequestFailure{"internal", "the RT loop holds the gains mailbox for 2 s (is it stalled?)"};
        }
        std::this_thread::yield();
      }
      while (mailbox_.params_applied() < seq) {
        if (std::chrono::steady_clock::now() > deadline) {
          return RequestFailure{"internal",
                                "the RT loop did not pick up the gains within 2 s (is it running?); "
                                "they apply at its next cycle"};
        }
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    }
    current_params_ = next;
    return std::nullopt;
  }
  // Footstep MPC parameters: re-factored here, only while the RT side leaves the controller alone.
  server_owns_controller_.store(true);  // seq_cst: pairs with arm_intent_ in apply_requests()
  const SupervisorState s = state_pub_.load();
  if (arm_intent_.load() || controller_active(s)) {
    server_owns_controller_.store(false);
    return wrong_state(
        "gait.mpc.*, controller.com_height_from_model and controller.com_height_offset_m "
        "re-factor the footstep MPC: change them "
        "while the controller is disarmed (ready, damping or estop)",
        s);
  }
  RequestOutcome out;
  try {
    controller_->set_params(next);
    current_params_ = next;
  } catch (const std::exception& ex) {
    out = RequestFailure{"invalid_argument", ex.what()};
  }
  server_owns_controller_.store(false);
  return out;
}

RequestOutcome Runtime::set_params(const std::vector<std::pair<std::string, double>>& values) {
  const std::lock_guard lock(request_mutex_);
  control::ControllerConfig next;
  try {
    next = control::with_controller_params(current_params_, values);
  } catch (const control::ParamError& e) {
    return RequestFailure{"invalid_argument", e.what()};
  }
  return apply_config(next);
}

RequestOutcome Runtime::load_params(const fs::path& file) {
  const std::lock_guard lock(request_mutex_);
  control::ControllerConfig next;
  try {
    next = load_controller_params_strict(file, current_params_);
  } catch (const std::exception& e) {
    return RequestFailure{"invalid_argument", e.what()};
  }
  next.period_s = current_params_.period_s;
  return apply_config(next);
}

fs::path Runtime::save_params(const fs::path& file) {
  const std::lock_guard lock(request_mutex_);
  const fs::path target = file.empty() ? config_.controller_params : file;
  if (target.empty()) {
    throw std::runtime_error(
        "gains save: no path given and the configuration has no controller_params file");
  }
  write_file_atomically(target, control::controller_params_yaml(current_params_));
  return target;
}

}  // namespace comand::daemon
