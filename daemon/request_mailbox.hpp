#pragma once
// The lock-free mailbox between the operator's request threads (control socket, tests) and the
// RT thread of the daemon runtime (docs/daemon.md, "Thread contracts").
//
// Thread contract: the post_* functions are called from normal threads; post_walk() and
// post_params() by one thread at a time (Runtime serialises them with its request mutex);
// post_estop() from any thread at any time, without a lock. take() and the params_* functions
// are called only by the RT thread; they are real-time safe (no allocation, no lock, no wait).
//
// Operator events are sequence counters: the RT side acts on each new value once. The velocity
// command travels in a triple buffer, so the RT side never sees half of one command and half of
// the next. The gains slot has an explicit owner at every instant (empty → writing → full →
// reading → empty): the RT thread copies from it only while it owns it, and a request thread
// writes it only while it owns it, so neither side ever reads a half-written configuration.

#include <atomic>
#include <cstdint>

#include "control/controller.hpp"
#include "daemon/latest.hpp"

namespace comand::daemon {

class RequestMailbox {
 public:
  // What the RT side takes at a cycle boundary.
  struct Taken {
    bool estop = false;
    bool reset = false;
    bool walk = false;
    bool stop = false;
    control::VelocityCommand command{};  // valid when walk
  };

  // ---- request side ----
  void post_walk(const control::VelocityCommand& c) noexcept {
    command_.publish(c);
    walk_seq_.fetch_add(1, std::memory_order_release);
  }
  void post_stop() noexcept { stop_seq_.fetch_add(1, std::memory_order_release); }
  void post_estop() noexcept { estop_seq_.fetch_add(1, std::memory_order_release); }
  void post_reset() noexcept { reset_seq_.fetch_add(1, std::memory_order_release); }
  [[nodiscard]] bool estop_pending(std::uint64_t seen) const noexcept {
    return estop_seq_.load(std::memory_order_acquire) != seen;
  }
  [[nodiscard]] std::uint64_t estop_seq() const noexcept {
    return estop_seq_.load(std::memory_order_acquire);
  }

  // Fills the gains slot with `c` and returns its sequence number (> 0), or 0 when the RT thread
  // is copying the previous configuration right now (the caller retries; this lasts one copy).
  // An earlier configuration the RT side has not taken yet is replaced.
  [[nodiscard]] std::uint64_t try_post_params(const control::ControllerConfig& c) noexcept {
    std::uint8_t s = kEmpty;
    if (!slot_state_.compare_exchange_strong(s, kWriting, std::memory_order_acquire)) {
      s = kFull;
      if (!slot_state_.compare_exchange_strong(s, kWriting, std::memory_order_acquire)) return 0;
    }
    slot_ = c;
    const std::uint64_t seq = ++slot_seq_;
    slot_state_.store(kFull, std::memory_order_release);
    return seq;
  }
  [[nodiscard]] std::uint64_t params_applied() const noexcept {
    return applied_seq_.load(std::memory_order_acquire);
  }

  // ---- RT side ----
  // Every operator event since the last call.
  [[nodiscard]] Taken take() noexcept {
    Taken t;
    t.estop = changed(estop_seq_, seen_estop_);
    t.reset = changed(reset_seq_, seen_reset_);
    t.walk = changed(walk_seq_, seen_walk_);
    if (t.walk) t.command = command_.read();
    t.stop = changed(stop_seq_, seen_stop_);
    return t;
  }
  // The posted configuration, now owned by the RT side until params_done(); nullptr if none.
  [[nodiscard]] const control::ControllerConfig* params_claim() noexcept {
    std::uint8_t s = kFull;
    if (!slot_state_.compare_exchange_strong(s, kReading, std::memory_order_acquire)) return nullptr;
    return &slot_;
  }
  // Gives the slot back after a params_claim() that returned non-null.
  void params_done() noexcept {
    applied_seq_.store(slot_seq_, std::memory_order_release);
    slot_state_.store(kEmpty, std::memory_order_release);
  }
  // Test hook: the slot's owner state (kEmpty, kWriting, kFull, kReading).
  [[nodiscard]] std::uint8_t slot_state() const noexcept { return slot_state_.load(); }
  static constexpr std::uint8_t kEmpty = 0, kWriting = 1, kFull = 2, kReading = 3;

 private:
  static bool changed(const std::atomic<std::uint64_t>& seq, std::uint64_t& seen) noexcept {
    const std::uint64_t v = seq.load(std::memory_order_acquire);
    if (v == seen) return false;
    seen = v;
    return true;
  }

  std::atomic<std::uint64_t> walk_seq_{0}, stop_seq_{0}, estop_seq_{0}, reset_seq_{0};
  Latest<control::VelocityCommand> command_;
  std::uint64_t seen_walk_ = 0, seen_stop_ = 0, seen_estop_ = 0, seen_reset_ = 0;  // RT-owned

  std::atomic<std::uint8_t> slot_state_{kEmpty};
  control::ControllerConfig slot_{};  // owned by whoever holds slot_state_ in kWriting/kReading
  std::uint64_t slot_seq_ = 0;        // written with the slot, read by the RT side after acquire
  std::atomic<std::uint64_t> applied_seq_{0};
};

}  // namespace comand::daemon
