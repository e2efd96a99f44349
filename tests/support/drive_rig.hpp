#pragma once
// The master (hal::RobotHardware) and the emulated robot (sim::DriveNetwork, the drives coman-sim
// runs) on the buses of one plan, with a lockstep clock in simulated time: every wait of the
// master is one 1 ms period in which the emulation handles what it was sent. One rig for the HAL
// end-to-end tests (tests/hal/e2e/test_e2e.cpp, test_bringup.cpp, test_other_nodes.cpp) and
// coman-sim's configuration test (tests/daemon/test_sim_config.cpp). In-process buses by default;
// a test may open other wires (test_e2e.cpp: kernel vcan) and poll the emulation its own way.
// Header-only: its users link the drive emulation, the support library does not.

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/can_transport.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/robot_hardware.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/joint_physics_port.hpp"

namespace comand::test {

struct DriveRig;

// The two ends of one bus: the master's and the emulation's.
struct DriveRigBusEnds {
  std::unique_ptr<hal::CanTransport> master, sim;
};

struct DriveRigOptions {
  // Changes to the plan the emulated drives are built from (how the drives really are).
  std::function<void(hal::BusPlan&)> edit_sim;
  // Start positions, IMU readings: before the drive network is built.
  std::function<void(sim::IntegratorPhysics&)> edit_physics;
  // Fixtures, faults: after the drive network is built, before it is powered on.
  std::function<void(DriveRig&)> edit_drives;
  // Powers the drives on in the constructor (else the test does, e.g. after silencing a node).
  bool power_on = true;
  // Opens the ends of one bus (default: one in-process bus, kept in DriveRig::buses).
  std::function<DriveRigBusEnds(DriveRig&, const hal::BusConfig&)> open_bus;
  // The emulation's turn after DriveRig::t_ns advanced by one period (default: net->poll(t_ns)).
  std::function<void(DriveRig&)> poll;
  // RobotHardwareOptions::read_timeout_ns (0: lockstep, the TPDOs are there at once).
  std::int64_t read_timeout_ns = 0;
};

struct DriveRig {
  static constexpr std::int64_t kPeriodNs = 1'000'000;
  using Ends = DriveRigBusEnds;
  using Options = DriveRigOptions;

  hal::BusPlan plan;
  std::vector<std::unique_ptr<hal::InprocBus>> buses;
  std::vector<std::unique_ptr<hal::CanTransport>> master_ends, sim_ends;
  std::unique_ptr<sim::IntegratorPhysics> physics;
  std::unique_ptr<sim::DriveNetwork> net;
  std::unique_ptr<hal::RobotHardware> hw;
  std::int64_t t_ns = 1'000'000'000;
  // Called after each period the master waits (not after step() or cycle() of the test itself).
  std::function<void()> on_step;

  explicit DriveRig(hal::BusPlan p, Options o = Options()) : plan(std::move(p)), poll_(std::move(o.poll)) {
    for (const hal::BusConfig& b : plan.buses) {
      Ends e;
      if (o.open_bus) {
        e = o.open_bus(*this, b);
      } else {
        buses.push_back(std::make_unique<hal::InprocBus>(b.name));
        e.master = buses.back()->open({.fd = b.fd(), .rx_capacity = 512});
        e.sim = buses.back()->open({.fd = b.fd(), .rx_capacity = 512});
      }
      master_ends.push_back(std::move(e.master));
      sim_ends.push_back(std::move(e.sim));
    }
    hal::BusPlan sim_plan = plan;
    if (o.edit_sim) o.edit_sim(sim_plan);
    physics = std::make_unique<sim::IntegratorPhysics>(plan.joints.size(), 0.05, 0.5, 0.0);
    if (o.edit_physics) o.edit_physics(*physics);
    net = std::make_unique<sim::DriveNetwork>(sim_plan, transports(sim_ends), *physics);
    if (o.edit_drives) o.edit_drives(*this);
    hal::RobotHardwareOptions ho;
    ho.clock = [this] { return t_ns; };
    ho.wait_hook = [this] {
      step();
      if (on_step) on_step();
    };
    ho.read_timeout_ns = o.read_timeout_ns;
    hw = std::make_unique<hal::RobotHardware>(plan, transports(master_ends), ho);
    if (o.power_on) net->power_on(t_ns);
  }

  // One period passes; the emulation handles whatever the master sent.
  void step() {
    t_ns += kPeriodNs;
    if (poll_) {
      poll_(*this);
    } else {
      (void)net->poll(t_ns);
    }
  }

  // The master's configure() error message, or "(no error)".
  std::string configure_error() {
    try {
      hw->configure();
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "(no error)";
  }

  // One lockstep cycle with zero torque.
  hal::CycleStatus cycle(hal::HardwareState& s) {
    (void)hw->sync();
    step();
    const hal::CycleStatus st = hw->read(s);
    const std::vector<double> tau(plan.joints.size(), 0.0);
    (void)hw->write(tau);
    return st;
  }

  static std::vector<hal::CanTransport*> transports(const std::vector<std::unique_ptr<hal::CanTransport>>& ends) {
    std::vector<hal::CanTransport*> v;
    for (const auto& e : ends) v.push_back(e.get());
    return v;
  }

 private:
  std::function<void(DriveRig&)> poll_;
};

}  // namespace comand::test
