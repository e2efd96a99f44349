#pragma once
// Latest<T>: one writer publishes snapshots, one reader takes the newest — a lock-free triple
// buffer (no allocation, wait-free on both sides). The writer never blocks on the reader; the
// reader may see the same snapshot twice but never a torn one.

#include <array>
#include <atomic>
#include <cstdint>
#include <type_traits>

namespace comand::daemon {

template <class T>
class Latest {
  static_assert(std::is_trivially_copyable_v<T>, "snapshots are copied between threads");

 public:
  // Writer side (e.g. the RT thread). Real-time safe.
  void publish(const T& value) noexcept {
    slots_[back_] = value;
    const std::uint8_t prev = middle_.exchange(static_cast<std::uint8_t>(back_ | kFresh),
                                               std::memory_order_acq_rel);
    back_ = prev & kIndex;
  }
  // Reader side: the newest published snapshot (a default T before the first publish).
  [[nodiscard]] T read() noexcept {
    if ((middle_.load(std::memory_order_relaxed) & kFresh) != 0) {
      const std::uint8_t prev = middle_.exchange(front_, std::memory_order_acq_rel);
      front_ = prev & kIndex;
    }
    return slots_[front_];
  }

 private:
  static constexpr std::uint8_t kFresh = 0x4;
  static constexpr std::uint8_t kIndex = 0x3;
  std::array<T, 3> slots_{};
  std::uint8_t back_ = 0;                  // writer-owned
  std::uint8_t front_ = 1;                 // reader-owned
  std::atomic<std::uint8_t> middle_{2};    // shared: index | fresh
};

}  // namespace comand::daemon
