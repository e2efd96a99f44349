#include "daemon/runtime_gantry.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <stdexcept>
#include <string>

#include "hal/bus_transports.hpp"
#include "hal/inproc_bus.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"
#include "sim/world_port.hpp"

namespace comand::daemon {

// The simulated robot hangs on a virtual gantry until the controller is armed and standing: the
// physics does not advance before that, so booting the drives (zero torque) does not drop it.
class InprocSimulator::FreezablePort final : public sim::JointPhysicsPort {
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

InprocSimulator::InprocSimulator(const hal::BusPlan& plan, const sim::Scenario& scenario,
                                 double period_s, const std::string& where)
    : period_ns_(static_cast<std::int64_t>(std::llround(period_s * 1e9))),
      scenario_(std::make_unique<sim::Scenario>(scenario)) {
  if (std::abs(scenario_->physics.control_period_s - period_s) > 1e-12) {
    throw std::runtime_error("scenario '" + scenario_->name + "': control period " +
                             std::to_string(scenario_->physics.control_period_s) +
                             " s differs from period_s of " + where);
  }
  world_ = std::make_unique<sim::World>(*scenario_);
  for (const std::string& w : world_->robot().warnings) spdlog::warn("{}", w);  // e.g. meshes left out
  std::vector<std::string> names;
  for (const hal::JointConfig& j : plan.joints) names.push_back(j.name);
  world_port_ = std::make_unique<sim::WorldPhysicsPort>(*world_, names);
  port_ = std::make_unique<FreezablePort>(*world_port_);
  inproc_ = std::make_unique<hal::InprocBuses>(hal::open_inproc_buses(plan, 2, 512));
  const std::vector<hal::CanTransport*> sim_side = inproc_->side(1);
  net_ = std::make_unique<sim::DriveNetwork>(plan, sim_side, *port_);
}

InprocSimulator::~InprocSimulator() = default;

std::vector<hal::CanTransport*> InprocSimulator::master_side() const { return inproc_->side(0); }

hal::InprocEndpoint& InprocSimulator::endpoint(std::size_t side, std::size_t bus) noexcept {
  return *inproc_->endpoints[side][bus];
}

void InprocSimulator::poll() noexcept { (void)net_->poll(clock_ns_); }

void InprocSimulator::power_on() noexcept { net_->power_on(clock_ns_); }

bool InprocSimulator::frozen() const noexcept { return port_->frozen_; }

void InprocSimulator::release() noexcept { port_->frozen_ = false; }

void InprocSimulator::hold() noexcept { port_->frozen_ = true; }

}  // namespace comand::daemon
