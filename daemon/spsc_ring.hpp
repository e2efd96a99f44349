#pragma once
// Single-producer single-consumer lock-free ring buffer with inline storage. One thread calls
// try_push(), one (other) thread calls try_pop(); both are wait-free, noexcept and allocation-free,
// so the producer may be the real-time thread. The indices are free-running 64-bit counters (no
// wrap in practice) on separate cache lines, published with release and read with acquire.

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace comand::daemon {

// Assumed destructive-interference size (x86-64 and most ARM64 cores).
inline constexpr std::size_t kCacheLineBytes = 64;

template <class T, std::size_t Capacity>
class SpscRing {
  static_assert(std::is_trivially_copyable_v<T>, "SpscRing holds trivially copyable records");
  static_assert(Capacity >= 2 && (Capacity & (Capacity - 1)) == 0,
                "SpscRing capacity must be a power of two");

 public:
  static constexpr std::size_t capacity = Capacity;

  SpscRing() noexcept = default;
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  // Producer side. Copies `value` in; false when the ring is full (nothing written — the caller
  // counts a drop). Real-time safe.
  bool try_push(const T& value) noexcept {
    const std::uint64_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_cache_ >= Capacity) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head - tail_cache_ >= Capacity) return false;
    }
    slots_[head & kMask] = value;
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  // Producer side, in place: calls fill(T& slot) on the free slot and publishes it; false (fill
  // not called) when the ring is full. Saves a copy of large records. Real-time safe if fill is.
  template <class Fill>
  bool try_push_with(Fill&& fill) noexcept {
    const std::uint64_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_cache_ >= Capacity) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head - tail_cache_ >= Capacity) return false;
    }
    fill(slots_[head & kMask]);
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  // Consumer side. Copies the oldest element out; false when the ring is empty. Real-time safe.
  bool try_pop(T& out) noexcept {
    const std::uint64_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_cache_) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (tail == head_cache_) return false;
    }
    out = slots_[tail & kMask];
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

  // Number of elements queued; exact only when neither side is running. Any thread.
  [[nodiscard]] std::size_t size_approx() const noexcept {
    const std::uint64_t tail = tail_.load(std::memory_order_acquire);
    const std::uint64_t head = head_.load(std::memory_order_acquire);
    return head >= tail ? static_cast<std::size_t>(head - tail) : 0;
  }

  [[nodiscard]] bool empty_approx() const noexcept { return size_approx() == 0; }

 private:
  static constexpr std::uint64_t kMask = Capacity - 1;

  // Producer-owned line: write index and its cached view of the consumer's index.
  alignas(kCacheLineBytes) std::atomic<std::uint64_t> head_{0};
  std::uint64_t tail_cache_ = 0;
  // Consumer-owned line.
  alignas(kCacheLineBytes) std::atomic<std::uint64_t> tail_{0};
  std::uint64_t head_cache_ = 0;
  alignas(kCacheLineBytes) std::array<T, Capacity> slots_{};
};

}  // namespace comand::daemon
