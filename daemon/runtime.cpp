#include "daemon/runtime.hpp"

#include <spdlog/spdlog.h>

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <thread>

#include "daemon/atomic_file.hpp"
#include "hal/bus_transports.hpp"
#include "hal/cia402.hpp"
#include "hal/inproc_bus.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"
#include "sim/world_port.hpp"

namespace comand::daemon {

namespace fs = std::filesystem;

// The simulated robot hangs on a virtual gantry until the controller is armed and standing: the
// physics does not advance before that, so booting the drives (zero torque) does not drop it.
class Runtime::FreezablePort final : public sim::JointPhysicsPort {
 public:
  explicit FreezablePort(sim::JointPhysicsPort& inner) : inner_(inner) {}
  [[nodiscard]] std::size_t joint_count() const noexcept override { return inner_.joint_count(); }
  void sample(std::span<sim::JointSample> joints, sim::ImuSample& imu) noexcept override {
    inner_.sample(joints, imu);
  }
  void apply(std::span<const double> torque_nm) noexcept override { inner_.apply(torque_nm); }
  void advance(double period_s) noexcept override {
    if (!frozen_) inner_.advance(period_s);
  }
  bool frozen_ = true;

 private:
  sim::JointPhysicsPort& inner_;
};

namespace {

std::int64_t monotonic_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

bool is_fault_event(hal::HalEventKind k, bool estop) noexcept {
  switch (k) {
    case hal::HalEventKind::kDriveFault:
    case hal::HalEventKind::kNodeLost:
    case hal::HalEventKind::kHeartbeatTimeout:
    case hal::HalEventKind::kNmtStateChanged:
    case hal::HalEventKind::kNodeRebooted:
    case hal::HalEventKind::kBusOff:
      return true;
    case hal::HalEventKind::kDriveDisabled:
      return !estop;  // a quick stop we asked for is not a fault
    default:
      return false;
  }
}

control::ControllerConfig initial_params(const DaemonConfig& c, const RuntimeOptions& o) {
  control::ControllerConfig p;
  if (o.controller) {
    p = *o.controller;
  } else if (!c.controller_params.empty()) {
    p = control::load_controller_params(c.controller_params, p);
  }
  p.period_s = c.period_s;
  control::validate(p);
  return p;
}

std::array<double, 3> rpy_of(const Eigen::Quaterniond& q) noexcept {
  const Eigen::Matrix3d r = q.normalized().toRotationMatrix();
  const double pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  return {std::atan2(r(2, 1), r(2, 2)), pitch, std::atan2(r(1, 0), r(0, 0))};
}

}  // namespace

Runtime::Runtime(DaemonConfig config, RuntimeOptions options)
    : config_(std::move(config)),
      options_(std::move(options)),
      robot_(std::make_unique<control::Robot>(control::load_robot(config_.robot))),
      plan_(hal::load_bus_plan(config_.bus_plan)),
      supervisor_(config_.supervisor) {
  const std::string where = config_.source.string();
  // Interface overrides.
  for (const auto& [bus, iface] : config_.interfaces) {
    const int b = plan_.bus_index(bus);
    if (b < 0) {
      throw std::runtime_error(where + ": key 'interfaces." + bus + "': no bus '" + bus +
                               "' in the bus plan " + config_.bus_plan.string());
    }
    plan_.buses[static_cast<std::size_t>(b)].interface = iface;
  }
  const double plan_period = 1.0 / plan_.cycle_rate_hz;
  if (std::abs(plan_period - config_.period_s) > 1e-9) {
    throw std::runtime_error(where + ": key 'period_s': " + std::to_string(config_.period_s) +
                             " s differs from the SYNC period of the bus plan " +
                             config_.bus_plan.string() + " (" + std::to_string(plan_period) + " s)");
  }
  // Joints: the plan must drive exactly the model's joints.
  const control::Model& model = robot_->model;
  const int nj = model.num_joints();
  plan_of_model_.assign(static_cast<std::size_t>(nj), -1);
  for (std::size_t p = 0; p < plan_.joints.size(); ++p) {
    int found = -1;
    for (int j = 0; j < nj; ++j) {
      if (model.joint(j).name == plan_.joints[p].name) found = j;
    }
    if (found < 0) {
      throw std::runtime_error(config_.bus_plan.string() + ": joint '" + plan_.joints[p].name +
                               "' is not a joint of the robot " + config_.robot.string());
    }
    plan_of_model_[static_cast<std::size_t>(found)] = static_cast<int>(p);
  }
  for (int j = 0; j < nj; ++j) {
    if (plan_of_model_[static_cast<std::size_t>(j)] < 0) {
      throw std::runtime_error(config_.bus_plan.string() + ": robot joint '" + model.joint(j).name +
                               "' has no drive in the bus plan");
    }
  }
  if (!plan_.imu.present) {
    throw std::runtime_error(config_.bus_plan.string() + ": the plan has no IMU (imu.present)");
  }

  current_params_ = initial_params(config_, options_);
  controller_ = std::make_unique<control::Controller>(*robot_, current_params_);

  std::vector<hal::CanTransport*> master;
  if (config_.backend == Backend::kInprocSim) {
    scenario_ = std::make_unique<sim::Scenario>(
        options_.scenario != nullptr ? *options_.scenario : sim::load_scenario(config_.scenario));
    if (std::abs(scenario_->physics.control_period_s - config_.period_s) > 1e-12) {
      throw std::runtime_error("scenario '" + scenario_->name + "': control period " +
                               std::to_string(scenario_->physics.control_period_s) +
                               " s differs from period_s of " + where);
    }
    world_ = std::make_unique<sim::World>(*scenario_);
    std::vector<std::string> names;
    for (const hal::JointConfig& j : plan_.joints) names.push_back(j.name);
    world_port_ = std::make_unique<sim::WorldPhysicsPort>(*world_, names);
    port_ = std::make_unique<FreezablePort>(*world_port_);
    inproc_ = std::make_unique<hal::InprocBuses>(hal::open_inproc_buses(plan_, 2, 512));
    const std::vector<hal::CanTransport*> sim_side = inproc_->side(1);
    net_ = std::make_unique<sim::DriveNetwork>(plan_, sim_side, *port_);
    master = inproc_->side(0);
  } else {
    if (options_.lockstep) throw std::runtime_error("lockstep runs need backend inproc_sim");
    master_ends_ = hal::open_socketcan_buses(plan_);
    master = hal::raw(master_ends_);
  }

  hal::RobotHardwareOptions ho;
  ho.clock = [this] { return now_ns(); };
  if (net_) {
    ho.wait_hook = [this] {
      sim_clock_ns_ += static_cast<std::int64_t>(std::llround(config_.period_s * 1e9));
      if (!options_.lockstep) std::this_thread::sleep_for(std::chrono::microseconds(200));
      (void)net_->poll(now_ns());
    };
  } else {
    ho.wait_hook = [] { std::this_thread::sleep_for(std::chrono::microseconds(500)); };
    ho.read_timeout_ns = config_.read_timeout_us * 1000;
  }
  hw_ = std::make_unique<hal::RobotHardware>(plan_, master, std::move(ho));
  hw_state_ = hw_->make_state();

  q_.assign(static_cast<std::size_t>(nj), 0.0);
  qd_.assign(q_.size(), 0.0);
  tau_model_.assign(q_.size(), 0.0);
  tau_plan_.assign(plan_.joints.size(), 0.0);
  ever_fresh_.assign(plan_.joints.size(), 0);

  if (options_.telemetry && config_.telemetry.enabled) {
    TelemetryOptions to;
    to.directory = config_.telemetry.directory;
    to.basename = "comand";
    to.max_file_bytes = config_.telemetry.max_file_mb << 20U;
    to.max_files = config_.telemetry.max_files;
    to.decimation = config_.telemetry.decimation;
    for (int j = 0; j < nj; ++j) to.joint_names.push_back(model.joint(j).name);
    telemetry_ = std::make_unique<TelemetryWriter>(to);
  }
}

Runtime::~Runtime() {
  if (telemetry_) telemetry_->stop();
}

std::int64_t Runtime::now_ns() const noexcept {
  // The in-process simulated robot lives in simulated time (one period per SYNC): a stalled
  // process stalls its physics too, so the emulated drives must not see wall-clock timeouts.
  return net_ ? sim_clock_ns_ : monotonic_ns();
}

bool Runtime::simulation_frozen() const noexcept { return port_ != nullptr && port_->frozen_; }

void Runtime::boot() {
  try {
    if (net_) net_->power_on(now_ns());
    hw_->configure();
    hw_->activate();
  } catch (...) {
    supervisor_.boot_done(false, cycle_);
    state_pub_.store(supervisor_.state());
    throw;
  }
  supervisor_.boot_done(true, cycle_);
  state_pub_.store(supervisor_.state());
  // Drain the boot's events (logged by service()).
  hal::HalEvent e;
  while (hw_->poll_event(e)) push_event({RuntimeEvent::Kind::kHal, {}, e, cycle_});
  SupervisorTransition t;
  while (supervisor_.poll_transition(t)) push_event({RuntimeEvent::Kind::kTransition, t, {}, cycle_});
  if (config_.auto_arm) reset_pending_ = true;
  boot_done_ = true;
  if (telemetry_) telemetry_->start();
}

void Runtime::shutdown() {
  if (hw_->active()) hw_->deactivate();
}

void Runtime::push_event(const RuntimeEvent& e) noexcept {
  if (!events_.try_push(e)) events_dropped_.fetch_add(1, std::memory_order_relaxed);
}

void Runtime::apply_requests(SupervisorInput& in) noexcept {
  const std::uint64_t estop = estop_seq_.load(std::memory_order_acquire);
  if (estop != seen_estop_) {
    seen_estop_ = estop;
    in.estop_request = true;
    reset_pending_ = false;
  }
  const std::uint64_t reset = reset_seq_.load(std::memory_order_acquire);
  if (reset != seen_reset_) {
    seen_reset_ = reset;
    reset_pending_ = true;
    hw_->request_fault_reset();
    hw_->enable();
  }
  const std::uint64_t walk = walk_seq_.load(std::memory_order_acquire);
  if (walk != seen_walk_) {
    seen_walk_ = walk;
    command_.vx_mps = cmd_vx_.load(std::memory_order_relaxed);
    command_.vy_mps = cmd_vy_.load(std::memory_order_relaxed);
    command_.wz_radps = cmd_wz_.load(std::memory_order_relaxed);
    in.walk_request = true;
  }
  const std::uint64_t stop = stop_seq_.load(std::memory_order_acquire);
  if (stop != seen_stop_) {
    seen_stop_ = stop;
    command_ = {};
    in.stop_request = true;
  }
  const std::uint64_t params = params_seq_.load(std::memory_order_acquire);
  if (params != seen_params_) {
    seen_params_ = params;
    if (controller_->set_live_params(pending_params_)) {
      ++stat_.params_applied;
      push_event({RuntimeEvent::Kind::kParamsApplied, {}, {}, cycle_});
    }
    params_applied_seq_.store(params, std::memory_order_release);
  }
  if (reset_pending_) {
    // Arm only with every drive enabled and delivering data.
    // A joint whose TPDO never arrived since boot still holds the default state (angle 0): the
    // controller must not be reset from it.
    bool drives_ready = true;
    for (std::size_t j = 0; j < hw_state_.drive_state.size(); ++j) {
      drives_ready = drives_ready && hw_state_.valid[j] != 0 && ever_fresh_[j] != 0 &&
                     hw_state_.drive_state[j] == hal::cia402::State::kOperationEnabled;
    }
    drives_ready = drives_ready && hw_state_.imu_valid && imu_ever_fresh_;
    if (drives_ready) {
      arm_intent_.store(true);  // seq_cst: pairs with server_owns_controller_ in apply_config()
      if (server_owns_controller_.load()) {
        ++stat_.requests_deferred;  // a parameter change holds the controller; retry next cycle
      } else {
        in.reset_request = true;
        reset_pending_ = false;
      }
    }
  }
}

void Runtime::build_input() noexcept {
  for (std::size_t j = 0; j < q_.size(); ++j) {
    const auto p = static_cast<std::size_t>(plan_of_model_[j]);
    q_[j] = hw_state_.position_rad[p];
    qd_[j] = hw_state_.velocity_rad_s[p];
  }
  input_.joint_position_rad = q_;
  input_.joint_velocity_rad_s = qd_;
  const auto& o = hw_state_.imu_orientation_wxyz;
  input_.imu_orientation = Eigen::Quaterniond(o[0], o[1], o[2], o[3]);
  const auto& w = hw_state_.imu_angular_velocity_rad_s;
  const auto& a = hw_state_.imu_acceleration_m_s2;
  input_.imu_angular_velocity_rad_s = {w[0], w[1], w[2]};
  input_.imu_linear_acceleration_m_s2 = {a[0], a[1], a[2]};
}

void Runtime::cycle(std::int64_t latency_ns, bool overrun) noexcept {
  const std::int64_t t0 = monotonic_ns();
  ++cycle_;
  if (net_) sim_clock_ns_ += static_cast<std::int64_t>(std::llround(config_.period_s * 1e9));
  (void)hw_->sync();
  if (net_) (void)net_->poll(now_ns());
  const hal::CycleStatus rs = hw_->read(hw_state_);
  if (rs == hal::CycleStatus::kIncomplete) ++stat_.hal_incomplete_cycles;

  for (std::size_t j = 0; j < ever_fresh_.size(); ++j) ever_fresh_[j] |= hw_state_.fresh[j];
  imu_ever_fresh_ = imu_ever_fresh_ || hw_state_.imu_fresh;

  SupervisorInput in;
  in.dt_s = config_.period_s;
  in.overrun = overrun;
  hal::HalEvent e;
  while (hw_->poll_event(e)) {
    if (is_fault_event(e.kind, estop_sent_)) in.hal_fault = true;
    push_event({RuntimeEvent::Kind::kHal, {}, e, cycle_});
  }
  apply_requests(in);
  build_input();

  // Run the controller first when armed, so that a failure seen now damps this very cycle.
  const SupervisorState before = supervisor_.state();
  control::ControllerStatus cs = control::ControllerStatus::kNotReset;
  if (controller_active(before)) {
    cs = controller_->update(input_, command_, supervisor_.walking_requested(), tau_model_);
    if (injected_qp_failures_.load(std::memory_order_relaxed) > 0) {
      injected_qp_failures_.fetch_sub(1, std::memory_order_relaxed);
      cs = control::ControllerStatus::kWbcFailed;
    }
    in.qp_failed = cs == control::ControllerStatus::kWbcFailed;
    in.estimator_failed = cs == control::ControllerStatus::kEstimatorFailed;
    if (in.qp_failed) ++stat_.qp_failures;
    if (in.estimator_failed) ++stat_.estimator_failures;
    const Eigen::VectorXd& q = controller_->estimate().q;
    const Eigen::Quaterniond base(q(6), q(3), q(4), q(5));
    const double cz = std::clamp(base.normalized().toRotationMatrix()(2, 2), -1.0, 1.0);
    in.tilt_deg = std::acos(cz) * 180.0 / std::numbers::pi;
    stat_.tilt_deg = in.tilt_deg;
    in.gait_standing = controller_->gait().phase == control::GaitPhase::kStanding;
  }
  SupervisorState state = supervisor_.step(in, cycle_);
  if (supervisor_.arm_started()) {
    const control::ControllerStatus rst = controller_->reset(input_);
    if (rst != control::ControllerStatus::kOk) {
      supervisor_.arm_failed(cycle_);
      state = supervisor_.state();
    }
    cs = rst;
    estop_sent_ = false;  // drives re-enabled: a disabled drive is a fault again
    std::fill(tau_model_.begin(), tau_model_.end(), 0.0);
    command_ = {};
  }
  if (!controller_active(state)) arm_intent_.store(false);
  state_pub_.store(state, std::memory_order_release);
  if (state == SupervisorState::kStanding && port_ != nullptr) port_->frozen_ = false;

  // Output.
  switch (state) {
    case SupervisorState::kArming:
    case SupervisorState::kStanding:
    case SupervisorState::kWalking: {
      // A failed cycle (below the streak limit) holds the previous command.
      if (cs == control::ControllerStatus::kOk || supervisor_.arm_started()) {
        const double scale = supervisor_.torque_scale();
        for (std::size_t j = 0; j < tau_model_.size(); ++j) {
          tau_plan_[static_cast<std::size_t>(plan_of_model_[j])] = scale * tau_model_[j];
        }
      }
      break;
    }
    case SupervisorState::kDamping: {
      const double kd = config_.damping.kd_nm_s_rad;
      const double lim = config_.damping.max_torque_nm;
      for (std::size_t p = 0; p < tau_plan_.size(); ++p) {
        tau_plan_[p] = std::clamp(-kd * hw_state_.velocity_rad_s[p], -lim, lim);
      }
      break;
    }
    case SupervisorState::kEstop:
      if (before != SupervisorState::kEstop) {  // on entry only: a reset re-enables meanwhile
        hw_->quick_stop();
        estop_sent_ = true;
      }
      std::fill(tau_plan_.begin(), tau_plan_.end(), 0.0);
      break;
    case SupervisorState::kInit:
    case SupervisorState::kReady:
      std::fill(tau_plan_.begin(), tau_plan_.end(), 0.0);
      break;
  }
  (void)hw_->write(tau_plan_);

  SupervisorTransition t;
  while (supervisor_.poll_transition(t)) push_event({RuntimeEvent::Kind::kTransition, t, {}, cycle_});
  stat_.controller_status = cs;
  const double cycle_us = 1e-3 * static_cast<double>(monotonic_ns() - t0);
  publish(state, overrun, cycle_us, latency_ns);
  progress_.store(cycle_, std::memory_order_relaxed);
}

void Runtime::publish(const SupervisorState state, bool overrun, double cycle_us,
                      std::int64_t latency_ns) noexcept {
  RuntimeStatus& s = stat_;
  s.cycle = cycle_;
  s.time_s = static_cast<double>(cycle_) * config_.period_s;
  s.state = state;
  if (state == SupervisorState::kDamping || state == SupervisorState::kEstop) {
    if (s.fault != supervisor_.last_fault()) s.fault_cycle = cycle_;
    s.fault = supervisor_.last_fault();
  } else if (controller_active(state)) {
    s.fault = FaultCause::kNone;
  }
  if (overrun) ++s.overruns;
  s.cycle_us = cycle_us;
  s.torque_scale = controller_active(state) ? supervisor_.torque_scale() : 0.0;
  s.command = {command_.vx_mps, command_.vy_mps, command_.wz_radps};
  s.sim_time_s = world_port_ != nullptr && !port_->frozen_ ? s.sim_time_s + config_.period_s : s.sim_time_s;
  for (std::size_t k = 0; k < hal::kHalEventKinds; ++k) {
    s.hal_events[k] = hw_->event_count(static_cast<hal::HalEventKind>(k));
  }
  const bool active = controller_active(state);
  if (active) {
    const control::EstimatorOutput& est = controller_->estimate();
    const control::GaitOutput& g = controller_->gait();
    s.gait_phase = static_cast<std::uint8_t>(g.phase);
    s.support = static_cast<std::uint8_t>(g.support);
    s.steps = g.steps;
    s.com = {est.com.x(), est.com.y(), est.com.z()};
    s.com_velocity = {est.com_velocity.x(), est.com_velocity.y(), est.com_velocity.z()};
    s.base_rpy = rpy_of(Eigen::Quaterniond(est.q(6), est.q(3), est.q(4), est.q(5)));
    s.timings = controller_->timings();
  }
  status_.publish(s);

  if (telemetry_) {
    TelemetryRecord r{};
    {
      r.cycle = cycle_;
      r.time_s = s.time_s;
      r.supervisor_state = static_cast<std::uint8_t>(state);
      r.gait_phase = s.gait_phase;
      r.support = s.support;
      r.controller_status = static_cast<std::uint8_t>(s.controller_status);
      r.overruns = static_cast<std::uint32_t>(s.overruns);
      r.cycle_us = static_cast<float>(cycle_us);
      r.latency_us = static_cast<float>(1e-3 * static_cast<double>(latency_ns));
      r.cmd_vx = static_cast<float>(command_.vx_mps);
      r.cmd_vy = static_cast<float>(command_.vy_mps);
      r.cmd_wz = static_cast<float>(command_.wz_radps);
      if (active) {
        const control::EstimatorOutput& est = controller_->estimate();
        const control::GaitOutput& g = controller_->gait();
        const control::ControllerTimings& tm = controller_->timings();
        r.contact_mask = static_cast<std::uint8_t>((g.contact[0] ? 1U : 0U) | (g.contact[1] ? 2U : 0U));
        r.qp_status = static_cast<std::uint8_t>(controller_->wbc().qp_status());
        r.estimator_us = static_cast<float>(tm.estimator_us);
        r.mpc_us = static_cast<float>(tm.mpc_us);
        r.wbc_us = static_cast<float>(tm.wbc_us);
        for (int k = 0; k < 3; ++k) {
          const auto i = static_cast<std::size_t>(k);
          r.com[i] = static_cast<float>(est.com(k));
          r.com_vel[i] = static_cast<float>(est.com_velocity(k));
          r.com_ref[i] = static_cast<float>(g.com_ref(k));
          r.base_rpy[i] = static_cast<float>(s.base_rpy[i]);
          r.foot_l[i] = static_cast<float>(est.sole[0].translation(k));
          r.foot_r[i] = static_cast<float>(est.sole[1].translation(k));
        }
        if (g.plan.horizon > 0) {
          r.next_step = {static_cast<float>(g.plan.footstep_m[1].x()),
                         static_cast<float>(g.plan.footstep_m[1].y())};
        }
      }
      const std::size_t n = std::min(q_.size(), kTelemetryMaxJoints);
      r.num_joints = static_cast<std::uint8_t>(n);
      for (std::size_t j = 0; j < n; ++j) {
        r.q[j] = static_cast<float>(q_[j]);
        r.qd[j] = static_cast<float>(qd_[j]);
        r.tau[j] = static_cast<float>(tau_plan_[static_cast<std::size_t>(plan_of_model_[j])]);
      }
    }
    (void)telemetry_->publish(r);
  }
}

std::size_t Runtime::service() {
  std::size_t n = 0;
  RuntimeEvent e;
  while (events_.try_pop(e)) {
    ++n;
    switch (e.kind) {
      case RuntimeEvent::Kind::kTransition: {
        const auto& t = e.transition;
        const bool fault = t.to == SupervisorState::kDamping || t.to == SupervisorState::kEstop;
        if (fault) {
          spdlog::error("supervisor: {} -> {} at cycle {} (cause: {})", to_string(t.from),
                        to_string(t.to), t.cycle, to_string(t.cause));
        } else {
          spdlog::info("supervisor: {} -> {} at cycle {}", to_string(t.from), to_string(t.to), t.cycle);
        }
        break;
      }
      case RuntimeEvent::Kind::kHal: {
        const hal::HalEvent& h = e.hal;
        std::string joint = "-";
        if (h.joint >= 0 && static_cast<std::size_t>(h.joint) < plan_.joints.size()) {
          joint = plan_.joints[static_cast<std::size_t>(h.joint)].name;
        } else if (h.joint == hal::kImuJoint) {
          joint = "imu";
        }
        const std::string bus = h.bus >= 0 && static_cast<std::size_t>(h.bus) < plan_.buses.size()
                                    ? plan_.buses[static_cast<std::size_t>(h.bus)].name
                                    : "-";
        const bool fault = is_fault_event(h.kind, true);  // a disabled drive is reported by the supervisor
        auto level = fault ? spdlog::level::err : spdlog::level::warn;
        if (h.kind == hal::HalEventKind::kTpdoMissed) level = spdlog::level::debug;
        spdlog::log(level, "hal: {} (bus {}, node {}, joint {}, code 0x{:x}) at cycle {}",
                    hal::to_string(h.kind), bus, h.node, joint, h.code, h.cycle);
        break;
      }
      case RuntimeEvent::Kind::kParamsApplied:
        spdlog::info("gains applied at cycle {}", e.cycle);
        break;
      case RuntimeEvent::Kind::kRequestDeferred:
        break;
    }
  }
  const std::uint64_t dropped = events_dropped_.exchange(0);
  if (dropped > 0) spdlog::warn("runtime: {} log events dropped (ring full)", dropped);
  return n;
}

RuntimeStatus Runtime::status() const {
  const std::lock_guard lock(status_read_mutex_);
  return status_.read();
}

std::optional<TelemetryStats> Runtime::telemetry_stats() const {
  if (!telemetry_) return std::nullopt;
  return telemetry_->stats();
}

// ---------------------------------------------------------------------------------------------
// Requests (normal threads).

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
  for (const Bound& b : {Bound{"vx", c.vx_mps, 0.6, "m/s"}, Bound{"vy", c.vy_mps, 0.3, "m/s"},
                         Bound{"wz", c.wz_radps, 1.0, "rad/s"}}) {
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
  cmd_vx_.store(c.vx_mps, std::memory_order_relaxed);
  cmd_vy_.store(c.vy_mps, std::memory_order_relaxed);
  cmd_wz_.store(c.wz_radps, std::memory_order_relaxed);
  walk_seq_.fetch_add(1, std::memory_order_release);
  return std::nullopt;
}

RequestOutcome Runtime::request_stop() {
  const std::lock_guard lock(request_mutex_);
  stop_seq_.fetch_add(1, std::memory_order_release);
  return std::nullopt;
}

RequestOutcome Runtime::request_estop() {
  estop_seq_.fetch_add(1, std::memory_order_release);
  return std::nullopt;
}

RequestOutcome Runtime::request_reset() {
  const std::lock_guard lock(request_mutex_);
  const SupervisorState s = state_pub_.load();
  if (s != SupervisorState::kReady && s != SupervisorState::kDamping && s != SupervisorState::kEstop) {
    return wrong_state("reset arms the controller from ready, damping or estop", s);
  }
  reset_seq_.fetch_add(1, std::memory_order_release);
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
      const std::uint64_t seq = params_seq_.load() + 1;
      pending_params_ = next;
      params_seq_.store(seq, std::memory_order_release);
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
      while (params_applied_seq_.load(std::memory_order_acquire) != seq) {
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
    next = control::load_controller_params(file, current_params_);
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
