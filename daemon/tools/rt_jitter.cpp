// rt-jitter: runs daemon::RtLoop with an empty (or busy-waiting) cycle and prints the wake-up
// latency and cycle-time histograms, like cyclictest for this daemon's own loop.
//
//   rt-jitter --seconds 60
//   rt-jitter --seconds 60 --priority 80 --cpu 1 --load-us 300
//
// Exit status (daemon/tools/tool_cli.hpp): 0 after the run, 1 when the loop cannot run (the message
// says why), 2 bad command line.
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <exception>
#include <thread>

#include "daemon/rt_loop.hpp"
#include "daemon/tools/tool_cli.hpp"

namespace {

std::atomic<bool> g_interrupted{false};

extern "C" void on_signal(int /*signal*/) {
  g_interrupted.store(true);
}

int run(int argc, char** argv) {
  CLI::App app{
      "Real-time loop jitter: runs the daemon's RT loop and prints latency/cycle histograms"};
  double seconds = 10.0;
  double period_us = 1000.0;
  int priority = 80;
  int cpu = -1;
  double load_us = 0.0;
  bool no_mlock = false;
  std::size_t rows = 30;
  app.add_option("--seconds", seconds, "run time in seconds")->check(CLI::Range(1e-3, 1e7));
  app.add_option("--period-us", period_us, "loop period in microseconds")
      ->check(CLI::Range(10.0, 1e6));
  app.add_option("--priority", priority, "SCHED_FIFO priority (0: SCHED_OTHER)")
      ->check(CLI::Range(0, 99));
  app.add_option("--cpu", cpu, "pin the loop to this CPU (-1: no affinity)")
      ->check(CLI::Range(-1, 4095));
  app.add_option("--load-us", load_us, "busy-wait this long in every cycle")
      ->check(CLI::Range(0.0, 1e6));
  app.add_flag("--no-mlock", no_mlock, "do not lock memory");
  app.add_option("--rows", rows, "histogram rows")->check(CLI::Range(1, 2001));
  app.footer("Exit codes: 0 after the run, 1 the loop cannot run, 2 bad command line.");
  comand::tools::init_app(app, "rt-jitter");
  if (const auto rc = comand::tools::parse(app, "rt-jitter", argc, argv)) return *rc;
  comand::tools::setup_logging("rt-jitter");
  ::signal(SIGINT, on_signal);
  ::signal(SIGTERM, on_signal);

  try {
    comand::daemon::RtOptions options;
    options.period_ns = static_cast<std::int64_t>(period_us * 1000.0);
    options.priority = priority;
    options.cpu = cpu;
    options.lock_memory = !no_mlock;
    const auto load_ns = static_cast<std::int64_t>(load_us * 1000.0);
    comand::daemon::RtLoop loop(options, [load_ns](const comand::daemon::RtTick& tick) {
      if (load_ns <= 0) return;
      while (comand::daemon::monotonic_now_ns() - tick.wake_ns < load_ns) {
      }
    });
    loop.start();
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < end && !g_interrupted.load() && loop.running())
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    loop.stop();
    if (const auto err = loop.error()) throw std::runtime_error(*err);
    const auto stats = loop.stats();
    std::fputs(
        comand::daemon::format_rt_report(stats, loop.applied(), options.period_ns, rows).c_str(),
        stdout);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rt-jitter: %s\n", e.what());
    return comand::tools::kExitInput;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (...) {
    std::fputs("rt-jitter: unexpected error\n", stderr);
    return 1;
  }
}
