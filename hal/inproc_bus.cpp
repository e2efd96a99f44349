#include "hal/inproc_bus.hpp"

#include <algorithm>
#include <thread>

namespace comand::hal {

InprocEndpoint::InprocEndpoint(InprocBus& bus, const InprocEndpointOptions& options)
    : bus_(bus), options_(options), ring_(std::max<std::size_t>(options.rx_capacity, 1)) {}

InprocEndpoint::~InprocEndpoint() { bus_.detach(this); }

void InprocEndpoint::lock() const noexcept {
  while (lock_.test_and_set(std::memory_order_acquire)) {
  }
}
void InprocEndpoint::unlock() const noexcept { lock_.clear(std::memory_order_release); }

void InprocEndpoint::push_event(CanBusEvent::Kind k, std::uint32_t detail) noexcept {
  if (!events_.push(CanBusEvent{k, detail, 0})) ++counters_.events_dropped;
}

CanStatus InprocEndpoint::send(const CanFrame& frame) noexcept {
  if (!is_well_formed(frame) || (frame.is_fd() && !options_.fd)) {
    ++counters_.tx_errors;
    return CanStatus::kInvalidFrame;
  }
  if (state_ == BusState::kBusOff) {
    ++counters_.tx_errors;
    return CanStatus::kBusOff;
  }
  if (tx_full_) {
    ++counters_.tx_dropped;
    return CanStatus::kWouldBlock;
  }
  ++counters_.tx_frames;
  if (!disconnected_) bus_.transmit(*this, frame);
  return CanStatus::kOk;
}

void InprocEndpoint::deliver(const CanFrame& frame) noexcept {
  if (disconnected_ || state_ == BusState::kBusOff) return;
  lock();
  if ((frame.is_fd() && !options_.fd) || (!accept_all_ && !matches_any(filters_, frame))) {
    unlock();
    rx_filtered_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  if (size_ == ring_.size()) {
    unlock();
    rx_dropped_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  ring_[(head_ + size_) % ring_.size()] = frame;
  ++size_;
  unlock();
}

CanStatus InprocEndpoint::receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept {
  // The clock only for a wait: the cycle polls every bus with timeout 0, often on empty queues.
  std::chrono::steady_clock::time_point deadline{};
  bool deadline_set = false;
  for (;;) {
    lock();
    if (size_ > 0) {
      out = ring_[head_];
      head_ = (head_ + 1) % ring_.size();
      --size_;
      unlock();
      ++counters_.rx_frames;
      return CanStatus::kOk;
    }
    unlock();
    // Report queue overflow once per batch, as SO_RXQ_OVFL does with its counter delta.
    const std::uint64_t dropped = rx_dropped_.load(std::memory_order_relaxed);
    if (dropped != counters_.rx_dropped) {
      push_event(CanBusEvent::Kind::kRxOverflow,
                 static_cast<std::uint32_t>(dropped - counters_.rx_dropped));
      counters_.rx_dropped = dropped;
    }
    counters_.rx_filtered = rx_filtered_.load(std::memory_order_relaxed);
    if (timeout.count() <= 0) return CanStatus::kWouldBlock;
    const auto now = std::chrono::steady_clock::now();
    if (!deadline_set) {
      deadline = now + timeout;
      deadline_set = true;
    } else if (now >= deadline) {
      return CanStatus::kTimeout;
    }
    std::this_thread::yield();
  }
}

CanStatus InprocEndpoint::set_filters(std::span<const CanFilter> filters) noexcept {
  lock();
  filters_.assign(filters.begin(), filters.end());
  accept_all_ = false;
  unlock();
  return CanStatus::kOk;
}

bool InprocEndpoint::poll_event(CanBusEvent& out) noexcept { return events_.pop(out); }

std::size_t InprocEndpoint::rx_pending() const noexcept {
  lock();
  const std::size_t n = size_;
  unlock();
  return n;
}

void InprocEndpoint::inject_bus_state(BusState s) noexcept {
  if (s == state_) return;
  const BusState old = state_;
  state_ = s;
  switch (s) {
    case BusState::kBusOff:
      ++counters_.bus_off;
      push_event(CanBusEvent::Kind::kBusOff, 0);
      break;
    case BusState::kErrorPassive:
      ++counters_.error_passive;
      push_event(CanBusEvent::Kind::kErrorPassive, 0);
      break;
    case BusState::kErrorWarning:
      push_event(CanBusEvent::Kind::kErrorWarning, 0);
      break;
    case BusState::kErrorActive:
      break;
  }
  if (old == BusState::kBusOff) {
    ++counters_.restarted;
    push_event(CanBusEvent::Kind::kRestarted, 0);
  } else if (s == BusState::kErrorActive) {
    push_event(CanBusEvent::Kind::kBackToActive, 0);
  }
}

InprocBus::~InprocBus() = default;

std::unique_ptr<InprocEndpoint> InprocBus::open(const InprocEndpointOptions& options) {
  std::unique_ptr<InprocEndpoint> ep(new InprocEndpoint(*this, options));
  endpoints_.push_back(ep.get());
  return ep;
}

void InprocBus::detach(const InprocEndpoint* ep) noexcept {
  std::erase(endpoints_, ep);
}

void InprocBus::transmit(const InprocEndpoint& from, const CanFrame& frame) noexcept {
  frames_.fetch_add(1, std::memory_order_relaxed);
  for (InprocEndpoint* ep : endpoints_) {
    if (ep != &from) ep->deliver(frame);
  }
}

}  // namespace comand::hal
