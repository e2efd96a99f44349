#pragma once
// Every emulated drive and the IMU of a bus plan, on one CAN transport per bus, driven by SYNC:
// at each SYNC a node samples the physics state and answers with its TPDOs; torques received by
// RPDO are latched at the SYNC after they arrive; once every bus has seen the SYNC of a cycle the
// physics advances by exactly one control period. The caller decides the pacing: lockstep (poll
// right after the master's SYNC) or real time (poll in a loop with a bounded wait).

#include <array>
#include <memory>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/can_transport.hpp"
#include "hal/can_wait.hpp"
#include "sim/drives/emulated_node.hpp"
#include "sim/drives/joint_physics_port.hpp"

namespace comand::sim {

class DriveNetwork {
 public:
  // One transport per plan bus (same order); physics.joint_count() must equal plan.joints.size().
  // Throws std::invalid_argument on a size mismatch (configuration time).
  DriveNetwork(const hal::BusPlan& plan, std::span<hal::CanTransport* const> buses,
               JointPhysicsPort& physics);

  // Power on every node (boot-up messages) at time now_ns.
  void power_on(std::int64_t now_ns) noexcept;
  // Process every frame waiting on every bus (waiting at most `wait` on the first bus if nothing
  // is pending), then run time-driven duties. Returns the number of frames handled. Real-time safe.
  std::size_t poll(std::int64_t now_ns, std::chrono::nanoseconds wait = std::chrono::nanoseconds(0)) noexcept;

  [[nodiscard]] EmulatedDrive& drive(std::size_t joint) noexcept { return *drives_[joint]; }
  [[nodiscard]] std::size_t drive_count() const noexcept { return drives_.size(); }
  [[nodiscard]] EmulatedImu* imu() noexcept { return imu_.get(); }
  // The plan's other nodes (plan.nodes order).
  [[nodiscard]] EmulatedGenericNode& other(std::size_t k) noexcept { return *others_[k]; }
  [[nodiscard]] std::size_t other_count() const noexcept { return others_.size(); }
  // Physics periods advanced so far.
  [[nodiscard]] std::uint64_t steps() const noexcept { return steps_; }
  // Keep real time without SYNC: once a SYNC has been seen and then none for after_ns, poll()
  // advances the physics by itself, one period per period of now_ns, with the torques the drives
  // apply (0 once they faulted: a dead master lets the robot fall). 0 = off (default: physics
  // advances only on SYNC). Configuration time.
  void set_free_run_after(std::int64_t after_ns) noexcept { free_run_after_ns_ = after_ns; }
  // Periods advanced without SYNC so far.
  [[nodiscard]] std::uint64_t free_run_steps() const noexcept { return free_run_steps_; }
  // SYNC frames with a bad length or counter (CiA 301 EMCY 0x8240 in a real node), ignored.
  [[nodiscard]] std::uint64_t bad_syncs() const noexcept { return bad_syncs_; }

 private:
  void on_sync(std::size_t bus, std::uint8_t counter, std::int64_t now_ns) noexcept;
  void advance() noexcept;

  struct Bus {
    hal::CanTransport* transport = nullptr;
    std::array<EmulatedNode*, 128> by_id{};
    std::vector<std::size_t> drives;  // joint indices on this bus
    bool has_imu = false;
    std::vector<std::size_t> others;  // plan.nodes indices on this bus
    bool synced = false;
    [[nodiscard]] bool has_nodes() const noexcept { return !drives.empty() || has_imu || !others.empty(); }
  };
  // poll()'s receive part: one ppoll over every bus (SocketCAN) or a sweep of every transport.
  std::size_t receive_waiting(std::int64_t now_ns, std::chrono::nanoseconds wait) noexcept;
  std::size_t receive_sweeping(std::int64_t now_ns, std::chrono::nanoseconds wait) noexcept;
  void serve_sync(Bus& b, std::uint8_t counter, std::int64_t now_ns) noexcept;
  void handle(std::size_t bus, const hal::CanFrame& f, std::int64_t now_ns) noexcept;
  double period_s_;
  JointPhysicsPort& physics_;
  std::vector<Bus> buses_;
  hal::CanWaitSet wait_set_;  // one ppoll over every bus when all are SocketCAN
  std::vector<std::unique_ptr<EmulatedDrive>> drives_;
  std::unique_ptr<EmulatedImu> imu_;
  std::vector<std::unique_ptr<EmulatedGenericNode>> others_;
  std::vector<JointSample> samples_;
  std::vector<double> torques_;
  ImuSample imu_sample_{};
  bool sampled_ = false;
  // The cycle in progress, by its SYNC counter (1..240): a SYNC with a newer counter starts the
  // next cycle (advancing the physics once if some bus missed the last one), a SYNC with an older
  // one is a bus's backlog: its nodes answer it, the physics does not move.
  static constexpr int kMaxSyncBacklog = 32;  // SYNCs a lagging bus may hold before a restart is assumed
  bool have_cycle_ = false;
  bool cycle_advanced_ = false;
  std::uint8_t cycle_counter_ = 0;
  std::uint64_t steps_ = 0;
  std::uint64_t bad_syncs_ = 0;
  std::int64_t free_run_after_ns_ = 0;
  std::int64_t last_sync_ns_ = 0;  // 0: no SYNC seen yet
  std::int64_t free_next_ns_ = 0;  // next free-run step; 0: not free running
  std::uint64_t free_run_steps_ = 0;
};

}  // namespace comand::sim
