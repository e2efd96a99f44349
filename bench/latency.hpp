#pragma once
// Per-call latency percentiles for Google Benchmark loops: time one call with steady_clock and
// report p50_us / p99_us / max_us counters (Google Benchmark itself only reports means). The two
// clock reads add ~20-50 ns to each sample (visible for sub-0.1 µs calls).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <vector>

namespace comand::bench {

class Latency {
 public:
  Latency() { samples_.reserve(1u << 20); }
  template <class F>
  void time(F&& f) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    const auto t1 = std::chrono::steady_clock::now();
    if (samples_.size() < samples_.capacity()) samples_.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
  }
  void report(benchmark::State& state) {
    if (samples_.empty()) return;
    std::sort(samples_.begin(), samples_.end());
    auto pct = [&](double p) { return samples_[static_cast<std::size_t>(p * static_cast<double>(samples_.size() - 1))]; };
    state.counters["p50_us"] = pct(0.5);
    state.counters["p99_us"] = pct(0.99);
    state.counters["max_us"] = samples_.back();
  }

 private:
  std::vector<double> samples_;
};

}  // namespace comand::bench
