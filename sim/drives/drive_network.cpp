#include "sim/drives/drive_network.hpp"

#include "hal/protocol.hpp"

#include <stdexcept>
#include <string>

namespace comand::sim {

namespace co = hal::canopen;

DriveNetwork::DriveNetwork(const hal::BusPlan& plan, std::span<hal::CanTransport* const> buses,
                           JointPhysicsPort& physics)
    : period_s_(1.0 / plan.cycle_rate_hz), physics_(physics), wait_set_(buses) {
  if (buses.size() != plan.buses.size()) {
    throw std::invalid_argument("DriveNetwork: " + std::to_string(buses.size()) + " transports for " +
                                std::to_string(plan.buses.size()) + " buses in " + plan.source);
  }
  if (physics.joint_count() != plan.joints.size()) {
    throw std::invalid_argument("DriveNetwork: physics has " + std::to_string(physics.joint_count()) +
                                " joints, the plan " + plan.source + " has " +
                                std::to_string(plan.joints.size()));
  }
  buses_.resize(buses.size());
  for (std::size_t i = 0; i < buses.size(); ++i) buses_[i].transport = buses[i];
  for (std::size_t j = 0; j < plan.joints.size(); ++j) {
    const hal::JointConfig& c = plan.joints[j];
    Bus& b = buses_[static_cast<std::size_t>(c.bus)];
    drives_.push_back(std::make_unique<EmulatedDrive>(*b.transport, c.node, c.scaling, c.eds));
    b.by_id[c.node] = drives_.back().get();
    b.drives.push_back(j);
  }
  if (plan.imu.present) {
    Bus& b = buses_[static_cast<std::size_t>(plan.imu.bus)];
    imu_ = std::make_unique<EmulatedImu>(*b.transport, plan.imu.node, plan.imu.eds);
    b.by_id[plan.imu.node] = imu_.get();
    b.has_imu = true;
  }
  for (std::size_t k = 0; k < plan.nodes.size(); ++k) {
    const hal::OtherNodeConfig& c = plan.nodes[k];
    Bus& b = buses_[static_cast<std::size_t>(c.bus)];
    others_.push_back(std::make_unique<EmulatedGenericNode>(*b.transport, c.node, c.eds));
    b.by_id[c.node] = others_.back().get();
    b.others.push_back(k);
  }
  samples_.resize(plan.joints.size());
  torques_.resize(plan.joints.size(), 0.0);
}

void DriveNetwork::power_on(std::int64_t now_ns) noexcept {
  // The drives know where their joints are before the first SYNC (SDO reads, homing at boot).
  physics_.sample(samples_, imu_sample_);
  for (std::size_t j = 0; j < drives_.size(); ++j) drives_[j]->set_sample(samples_[j]);
  for (auto& d : drives_) d->power_on(now_ns);
  if (imu_) imu_->power_on(now_ns);
  for (auto& o : others_) o->power_on(now_ns);
}

void DriveNetwork::advance() noexcept {
  for (std::size_t j = 0; j < drives_.size(); ++j) torques_[j] = drives_[j]->applied_torque_nm();
  physics_.apply(torques_);
  physics_.advance(period_s_);
  ++steps_;
  sampled_ = false;
  for (Bus& b : buses_) b.synced = false;
}

void DriveNetwork::serve_sync(Bus& b, std::uint8_t counter, std::int64_t now_ns) noexcept {
  for (std::size_t j : b.drives) {
    drives_[j]->set_sample(samples_[j]);
    drives_[j]->on_sync(counter, now_ns);
  }
  if (b.has_imu) {
    imu_->set_sample(imu_sample_);
    imu_->on_sync(counter, now_ns);
  }
  for (std::size_t k : b.others) others_[k]->on_sync(counter, now_ns);
}

void DriveNetwork::on_sync(std::size_t bus, std::uint8_t counter, std::int64_t now_ns) noexcept {
  Bus& b = buses_[bus];
  last_sync_ns_ = now_ns;
  free_next_ns_ = 0;
  if (counter == 0) {
    // A SYNC without counter: cycles are told apart by a bus seeing its second SYNC.
    if (b.synced) advance();  // a new cycle began before every bus saw the last one (silent bus)
  } else if (!have_cycle_ || counter != cycle_counter_) {
    constexpr int kWrap = hal::protocol::kSyncCounterOverflow;
    // How far this counter is behind the cycle in progress (0: not behind).
    const int behind = have_cycle_ ? ((cycle_counter_ - counter) % kWrap + kWrap) % kWrap : 0;
    if (behind >= 1 && behind <= kMaxSyncBacklog) {
      // An older cycle's SYNC queued on this bus (this process lagged behind the master): the
      // nodes answer it (a drive answers every SYNC) from the current sample; the physics has
      // already moved past that cycle. Further behind is a new master counting from 1 again.
      if (!sampled_) {
        physics_.sample(samples_, imu_sample_);
        sampled_ = true;
      }
      serve_sync(b, counter, now_ns);
      return;
    }
    // The next cycle: the one in progress ends here if some bus never saw its SYNC.
    if (have_cycle_ && !cycle_advanced_) advance();
    have_cycle_ = true;
    cycle_counter_ = counter;
    cycle_advanced_ = false;
    for (Bus& x : buses_) x.synced = false;
  } else if (b.synced || cycle_advanced_) {
    return;  // the same counter twice on one bus, or after the cycle's step: nothing new
  }
  if (!sampled_) {
    physics_.sample(samples_, imu_sample_);
    sampled_ = true;
  }
  serve_sync(b, counter, now_ns);
  b.synced = true;
  for (const Bus& x : buses_) {
    if (!x.synced && x.has_nodes()) return;
  }
  advance();
  cycle_advanced_ = counter != 0;
}

void DriveNetwork::handle(std::size_t bus, const hal::CanFrame& f, std::int64_t now_ns) noexcept {
  Bus& b = buses_[bus];
  if (f.id == co::kSyncCobId) {
    std::uint8_t counter = 0;
    if (co::parse_sync(f, counter) != co::Parse::kOk) {
      ++bad_syncs_;
      return;
    }
    on_sync(bus, counter, now_ns);
    return;
  }
  // NMT and the master's heartbeat (consumed by every node, 0x1016) go to every node.
  if (f.id == co::kNmtCobId || f.id == 0x700U + hal::protocol::kMasterNodeId) {
    for (EmulatedNode* n : b.by_id) {
      if (n != nullptr) n->on_frame(f, now_ns);
    }
    return;
  }
  const std::uint32_t node = f.id & 0x7F;
  if (EmulatedNode* n = b.by_id[node]) n->on_frame(f, now_ns);
}

std::size_t DriveNetwork::poll(std::int64_t now_ns, std::chrono::nanoseconds wait) noexcept {
  std::size_t handled = 0;
  if (wait_set_.usable()) {
    handled = receive_waiting(now_ns, wait);
  } else {
    handled = receive_sweeping(now_ns, wait);
  }
  for (auto& d : drives_) d->poll(now_ns);
  if (imu_) imu_->poll(now_ns);
  for (auto& o : others_) o->poll(now_ns);
  if (free_run_after_ns_ > 0 && last_sync_ns_ != 0 && now_ns - last_sync_ns_ > free_run_after_ns_) {
    const auto period_ns = static_cast<std::int64_t>(period_s_ * 1e9 + 0.5);
    if (free_next_ns_ == 0) free_next_ns_ = now_ns;
    // Real time, but never a burst of more than 100 periods after a stall of this process.
    if (now_ns - free_next_ns_ > 100 * period_ns) free_next_ns_ = now_ns - 100 * period_ns;
    while (free_next_ns_ <= now_ns) {
      advance();
      ++free_run_steps_;
      free_next_ns_ += period_ns;
      for (auto& d : drives_) d->poll(free_next_ns_);
    }
  }
  return handled;
}

std::size_t DriveNetwork::receive_sweeping(std::int64_t now_ns, std::chrono::nanoseconds wait) noexcept {
  std::size_t handled = 0;
  for (std::size_t i = 0; i < buses_.size(); ++i) {
    Bus& b = buses_[i];
    hal::CanFrame f;
    std::chrono::nanoseconds w = i == 0 ? wait : std::chrono::nanoseconds(0);
    while (b.transport->receive(f, w) == hal::CanStatus::kOk) {
      w = std::chrono::nanoseconds(0);
      ++handled;
      handle(i, f, now_ns);
    }
    hal::CanBusEvent ev;
    while (b.transport->poll_event(ev)) {
    }
  }
  // A cycle began on some buses (the master sends its SYNCs one bus after the other): wait, within
  // `wait`, for its SYNC on the others, so that every node answers in this call rather than after
  // the next wait on the first bus (with 16 buses that cost several waits per cycle).
  if (wait.count() > 0 && have_cycle_ && !cycle_advanced_) {
    const auto deadline = std::chrono::steady_clock::now() + wait;
    while (!cycle_advanced_ && std::chrono::steady_clock::now() < deadline) {
      bool any = false;
      for (std::size_t i = 0; i < buses_.size() && !cycle_advanced_; ++i) {
        Bus& b = buses_[i];
        if (b.synced || !b.has_nodes()) continue;
        hal::CanFrame f;
        std::chrono::nanoseconds w = any ? std::chrono::nanoseconds(0) : std::chrono::nanoseconds(100'000);
        while (b.transport->receive(f, w) == hal::CanStatus::kOk) {
          w = std::chrono::nanoseconds(0);
          any = true;
          ++handled;
          handle(i, f, now_ns);
        }
      }
    }
  }
  return handled;
}

std::size_t DriveNetwork::receive_waiting(std::int64_t now_ns, std::chrono::nanoseconds wait) noexcept {
  // SocketCAN: one ppoll over every bus, reads (recvmmsg batches) only where frames arrived. It
  // returns once something was handled and no cycle is half served, else waits on within `wait`
  // from the first frame (as the sweep below does for a cycle whose SYNC is still missing somewhere).
  std::size_t handled = 0;
  bool extended = false;
  auto deadline = std::chrono::steady_clock::now() + wait;
  std::chrono::nanoseconds w(0);
  for (;;) {
    const std::uint64_t ready = wait_set_.wait(w);
    bool any = false;
    for (std::size_t i = 0; i < buses_.size(); ++i) {
      if ((ready & (std::uint64_t{1} << i)) == 0) continue;
      hal::CanFrame f;
      while (buses_[i].transport->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
        any = true;
        ++handled;
        handle(i, f, now_ns);
      }
    }
    for (Bus& b : buses_) {
      hal::CanBusEvent ev;
      while (b.transport->poll_event(ev)) {
      }
    }
    if (wait.count() <= 0) break;
    const bool cycle_open = have_cycle_ && !cycle_advanced_;
    if (any && cycle_open && !extended) {
      deadline = std::chrono::steady_clock::now() + wait;
      extended = true;
    }
    if (handled > 0 && !cycle_open) break;
    w = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - std::chrono::steady_clock::now());
    if (w.count() <= 0) break;
  }
  return handled;
}

}  // namespace comand::sim
