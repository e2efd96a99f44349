#pragma once
// The in-process simulator of the daemon runtime (backend inproc_sim, docs/daemon.md): the Bullet
// world of a scenario, one emulated CiA 402 drive per joint plus the IMU node on in-process CAN
// buses, a simulated clock, and the virtual gantry that holds the robot until it stands.
//
// Thread contract: built on the thread that builds the Runtime; after boot() every call comes
// from the one thread that runs Runtime::cycle() (the RT thread, or the caller in lockstep).
// tick(), poll(), release() and the accessors are real-time safe (no allocation, no lock).

#include <cstdint>
#include <memory>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/can_transport.hpp"

namespace comand::hal {
struct InprocBuses;
class InprocEndpoint;
}  // namespace comand::hal

namespace comand::sim {
class World;
class WorldPhysicsPort;
class DriveNetwork;
struct Scenario;
}  // namespace comand::sim

namespace comand::daemon {

class InprocSimulator {
 public:
  // Builds the world of `scenario` and the emulated nodes of `plan`. Throws std::runtime_error
  // when the scenario's control period differs from period_s (`where` names the config file).
  InprocSimulator(const hal::BusPlan& plan, const sim::Scenario& scenario, double period_s,
                  const std::string& where);
  ~InprocSimulator();
  InprocSimulator(const InprocSimulator&) = delete;
  InprocSimulator& operator=(const InprocSimulator&) = delete;

  // The master ends of the in-process buses, plan bus order (owned by this object).
  [[nodiscard]] std::vector<hal::CanTransport*> master_side() const;

  // Simulated time in ns: one period per tick(). The simulated robot lives in this time, so a
  // stalled process stalls its physics too and the emulated drives never see wall-clock timeouts.
  [[nodiscard]] std::int64_t now_ns() const noexcept { return clock_ns_; }
  void tick() noexcept { clock_ns_ += period_ns_; }
  // Lets every emulated node handle the frames waiting for it (SYNC, RPDOs, SDO, NMT).
  void poll() noexcept;
  // Boot-up messages of every node.
  void power_on() noexcept;

  // The virtual gantry: the physics does not advance until released (once the robot stands).
  [[nodiscard]] bool frozen() const noexcept;
  void release() noexcept;
  // Tests: the gantry catches the robot where it is (physics stops until the next release()), so
  // a test can fault, reset and re-arm without the damped robot collapsing meanwhile.
  void hold() noexcept;

  // The endpoints of bus `bus` (plan order): side 0 the master's, side 1 the emulated nodes'
  // (fault injection: bus-off, disconnection, frames the nodes did not send).
  [[nodiscard]] hal::InprocEndpoint& endpoint(std::size_t side, std::size_t bus) noexcept;

  [[nodiscard]] sim::World& world() noexcept { return *world_; }
  [[nodiscard]] sim::DriveNetwork& drives() noexcept { return *net_; }

 private:
  class FreezablePort;

  std::int64_t period_ns_;
  std::int64_t clock_ns_ = 1'000'000'000;
  std::unique_ptr<sim::Scenario> scenario_;
  std::unique_ptr<sim::World> world_;
  std::unique_ptr<sim::WorldPhysicsPort> world_port_;
  std::unique_ptr<FreezablePort> port_;
  std::unique_ptr<hal::InprocBuses> inproc_;
  std::unique_ptr<sim::DriveNetwork> net_;
};

}  // namespace comand::daemon
