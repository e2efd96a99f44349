// Runtime wiring: loading and cross-checking the configuration, building the HAL, the controller,
// the supervisor and (inproc_sim) the simulator, boot and shutdown.
//
// Thread contract: everything here runs on one normal thread while the RT loop is not running
// (before RtLoop::start(), after RtLoop::stop()). Not real-time code: it allocates, throws and
// logs.
#include "daemon/runtime.hpp"

#include <chrono>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "daemon/bus_plan_generator.hpp"
#include "daemon/runtime_internal.hpp"
#include "hal/bus_transports.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"

namespace comand::daemon {

namespace {

// The controller parameters: given by the caller (coman-scenario), else the daemon
// configuration's controller_params, else the robot's own file (robot.yaml `controller:`), else the
// built-in defaults.
control::ControllerConfig initial_params(const DaemonConfig& c, const RuntimeOptions& o, const control::Robot& robot) {
  control::ControllerConfig p;
  if (o.controller) {
    p = *o.controller;
  } else if (!c.controller_params.empty()) {
    p = load_controller_params_strict(c.controller_params, p);
  } else if (!robot.description.controller_params.empty()) {
    p = load_controller_params_strict(robot.description.controller_params, p);
  }
  p.period_s = c.period_s;
  control::validate(p);
  return p;
}

}  // namespace

Runtime::Runtime(DaemonConfig config, RuntimeOptions options)
    : config_(std::move(config)),
      options_(std::move(options)),
      robot_(std::make_unique<control::Robot>(control::load_robot(config_.robot))),
      plan_(config_.bus_plan.empty() ? generate_bus_plan(*robot_, 1.0 / config_.period_s)
                                     : hal::load_bus_plan(config_.bus_plan)),
      supervisor_(config_.supervisor),
      monitor_(robot_->model, robot_->indices, control::default_controller_estimator_params()),
      monitor_out_(robot_->model) {
  const std::string where = config_.source.string();
  // Interface overrides.
  for (const auto& [bus, iface] : config_.interfaces) {
    const int b = plan_.bus_index(bus);
    if (b < 0) {
      throw std::runtime_error(where + ": key 'interfaces." + bus + "': no bus '" + bus +
                               "' in the bus plan " + plan_.source);
    }
    plan_.buses[static_cast<std::size_t>(b)].interface = iface;
  }
  const double plan_period = 1.0 / plan_.cycle_rate_hz;
  if (std::abs(plan_period - config_.period_s) > 1e-9) {
    throw std::runtime_error(where + ": key 'period_s': " + std::to_string(config_.period_s) +
                             " s differs from the SYNC period of the bus plan " +
                             plan_.source + " (" + std::to_string(plan_period) + " s)");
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
      throw std::runtime_error(plan_.source + ": joint '" + plan_.joints[p].name +
                               "' is not a joint of the robot " + config_.robot.string());
    }
    if (model.joint(found).is_mimic()) {
      throw std::runtime_error(plan_.source + ": joint '" + plan_.joints[p].name + "' mimics '" +
                               model.joint(model.joint(found).mimic_leader).name +
                               "' (URDF <mimic>): it has no drive of its own; remove it from the bus plan");
    }
    plan_of_model_[static_cast<std::size_t>(found)] = static_cast<int>(p);
  }
  for (int j = 0; j < nj; ++j) {
    if (plan_of_model_[static_cast<std::size_t>(j)] < 0 && !model.joint(j).is_mimic()) {
      throw std::runtime_error(plan_.source + ": robot joint '" + model.joint(j).name +
                               "' has no drive in the bus plan");
    }
  }
  if (!plan_.imu.present) {
    throw std::runtime_error(plan_.source + ": the plan has no IMU (imu.present)");
  }

  current_params_ = initial_params(config_, options_, *robot_);
  controller_ = std::make_unique<control::Controller>(*robot_, current_params_);
  monitor_.set_params(current_params_.estimator);
  monitor_q_ = robot_->indices.nominal_q;

  std::vector<hal::CanTransport*> master;
  if (config_.backend == Backend::kInprocSim) {
    sim_ = std::make_unique<InprocSimulator>(
        plan_, options_.scenario != nullptr ? *options_.scenario : sim::load_scenario(config_.scenario),
        config_.period_s, where);
    master = sim_->master_side();
  } else {
    if (options_.lockstep) throw std::runtime_error("lockstep runs need backend inproc_sim");
    if (options_.offline) {
      for (const hal::BusConfig& b : plan_.buses) {
        offline_buses_.push_back(std::make_unique<hal::InprocBus>(b.name));
        master_ends_.push_back(offline_buses_.back()->open({.fd = b.fd()}));
      }
    } else {
      master_ends_ = hal::open_socketcan_buses(plan_);
    }
    master = hal::raw(master_ends_);
  }
  // Every master end is measured (comanctl bus) and, with --can-log, recorded.
  if (!options_.can_log.empty()) can_log_ = std::make_unique<hal::CanLog>(options_.can_log, [this] { return now_ns(); }, options_.lockstep);
  for (std::size_t b = 0; b < master.size(); ++b) {
    measured_.push_back(std::make_unique<hal::LoggingTransport>(*master[b], can_log_.get(), plan_.buses[b].interface));
    master[b] = measured_.back().get();
  }

  if (config_.testing.fault_injection) {
    for (hal::CanTransport*& t : master) {
      injectors_.push_back(std::make_unique<FaultInjectingTransport>(*t));
      t = injectors_.back().get();
    }
  }

  hal::RobotHardwareOptions ho;
  ho.clock = [this] { return now_ns(); };
  if (sim_) {
    ho.wait_hook = [this] {
      check_boot_estop();
      sim_->tick();
      if (!options_.lockstep) std::this_thread::sleep_for(std::chrono::microseconds(200));
      sim_->poll();
    };
  } else {
    ho.wait_hook = [this] {
      check_boot_estop();
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    };
    ho.read_timeout_ns = config_.read_timeout_us * 1000;
  }
  hw_ = std::make_unique<hal::RobotHardware>(plan_, master, std::move(ho));
  hw_state_ = hw_->make_state();

  q_.assign(static_cast<std::size_t>(nj), 0.0);
  qd_.assign(q_.size(), 0.0);
  tau_model_.assign(q_.size(), 0.0);
  tau_applied_.assign(q_.size(), 0.0);
  commanded_.assign(q_.size(), 1);
  tau_held_.assign(plan_.joints.size(), 0.0);
  tau_plan_.assign(plan_.joints.size(), 0.0);
  for (const hal::JointConfig& j : plan_.joints) target_modes_ = target_modes_ || j.mode != hal::cia402::kModeCyclicSyncTorque;
  q_des_.assign(q_.size(), 0.0);
  v_des_.assign(q_.size(), 0.0);
  pos_plan_.assign(plan_.joints.size(), 0.0);
  vel_plan_.assign(plan_.joints.size(), 0.0);
  ever_fresh_.assign(plan_.joints.size(), 0);

  run_id_ = make_run_id();
  if (sim_) {
    truth_ = std::make_unique<sim::GroundTruth>();
    for (int j = 0; j < nj; ++j) sim_of_model_.push_back(sim_->world().joint_index(model.joint(j).name));
  }
  if (options_.telemetry && config_.telemetry.enabled) {
    TelemetryOptions to;
    to.run_id = run_id_;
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

control::ControllerConfig load_controller_params_strict(const std::filesystem::path& file,
                                                        const control::ControllerConfig& base) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("controller parameter file '" + file.string() + "' cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  reject_duplicate_keys(ss.str(), file);
  return control::parse_controller_params(ss.str(), file.string(), base);
}

std::int64_t Runtime::now_ns() const noexcept {
  // The in-process simulated robot lives in simulated time (one period per SYNC).
  return sim_ ? sim_->now_ns() : detail::monotonic_ns();
}

bool Runtime::simulation_frozen() const noexcept { return sim_ != nullptr && sim_->frozen(); }

namespace {

struct EstopDuringBoot : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace

void Runtime::check_boot_estop() const {
  // An estop while the drives boot aborts the boot: the drives must not be enabled after it.
  if (booting_ && mailbox_.estop_seq() != 0) {
    throw EstopDuringBoot("estop requested during boot: boot aborted, drives disabled");
  }
}

void Runtime::boot() {
  try {
    booting_ = true;
    check_boot_estop();
    if (sim_) sim_->power_on();
    hw_->configure();
    hw_->activate();
    booting_ = false;
    if (mailbox_.estop_seq() != 0) throw EstopDuringBoot("estop requested during boot: boot aborted, drives disabled");
  } catch (const EstopDuringBoot&) {
    booting_ = false;
    SupervisorInput in;
    in.estop_request = true;
    (void)supervisor_.step(in, cycle_);  // init -> estop
    state_pub_.store(supervisor_.state());
    SupervisorTransition t;
    while (supervisor_.poll_transition(t)) push_event({RuntimeEvent::Kind::kTransition, t, {}, cycle_});
    try {
      hw_->deactivate();  // drives that were enabled already are disabled again
    } catch (...) {
    }
    throw;
  } catch (...) {
    booting_ = false;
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
  if (config_.auto_arm) {
    reset_pending_ = true;
    arm_pending_since_ = cycle_;
  }
  boot_done_ = true;
  if (telemetry_) telemetry_->start();
}

void Runtime::shutdown() {
  if (hw_->active()) hw_->deactivate();
}

std::optional<TelemetryStats> Runtime::telemetry_stats() const {
  if (!telemetry_) return std::nullopt;
  return telemetry_->stats();
}

}  // namespace comand::daemon
