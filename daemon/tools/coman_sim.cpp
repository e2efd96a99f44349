// coman-sim: the Bullet simulator of COMAN as its own process on SocketCAN. Every CiA 402 drive and
// the IMU of the bus plan are emulated on one raw socket per bus exactly as docs/can-protocol.md
// says; each SYNC received advances the physics by one control period, so the master's pacing
// decides real time or lockstep. Runs until SIGINT/SIGTERM (exit 0).
//
// With hold_until_enabled (the HIL "virtual gantry", like comand's in-process simulator) the
// physics is frozen until every drive is Operation Enabled and the master commands a non-zero
// torque, plus hold_release_delay_s of SYNC periods (the master's arm ramp), or until SIGUSR1.
// SIGUSR2 hangs the robot on the gantry again (with or without hold_until_enabled): from the next
// SYNC the physics is frozen in the pose the robot has then, until the master arms anew (a drive
// out of Operation Enabled or zero torque on every joint first, then the release rule above), as a
// lab lifts the robot on its gantry while the controller restarts (docs/hal.md, "The gantry").
//
//   coman-sim --config config/sim/coman_sim.yaml
//   coman-sim --config config/sim/coman_sim.yaml --interface-prefix vcan --log-level debug
//   coman-sim --bus-plan config/hal/coman_sim.yaml --scenario config/scenarios/walk_flat.yaml
//
// Exit status (daemon/tools/tool_cli.hpp): 0 clean shutdown, 1 configuration error (message names
// file, key, value) or a SocketCAN error (message names the bus and the interface), 2 bad command
// line.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>
#include <CLI/CLI.hpp>

#include "daemon/tools/tool_cli.hpp"

#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <time.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "daemon/sim_config.hpp"
#include "hal/bus_plan.hpp"
#include "hal/bus_transports.hpp"
#include "hal/cia402.hpp"
#include "hal/socketcan.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/realtime_runner.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"
#include "sim/world_port.hpp"

namespace {

namespace fs = std::filesystem;

using comand::daemon::SimConfig;

// The HIL gantry and the ground truth published to the main thread. Wraps the world's port: while
// held, advance() does not step the world (the robot hangs in its initial posture, as comand's
// in-process FreezablePort does); released once every drive is Operation Enabled and a non-zero
// torque was applied, after `delay_periods` more SYNC periods (the master's arm ramp, so the robot
// is dropped at full torque), or on release(). rehold() hangs it up again at the next SYNC, where
// it is; the next release then needs a new arming: the master must first have left the armed
// state (a drive not Operation Enabled, or zero torque on every joint) before a torque counts.
// Real-time safe (runs on the runner thread).
class HoldPort final : public comand::sim::JointPhysicsPort {
 public:
  HoldPort(comand::sim::World& world, comand::sim::WorldPhysicsPort& inner, bool hold,
           std::uint64_t delay_periods)
      : world_(world), inner_(inner), held_(hold), delay_periods_(delay_periods) {
    world_.ground_truth(truth_);
    start_ = truth_.base.translation;
    publish();
  }
  void attach(comand::sim::DriveNetwork* net) noexcept { net_ = net; }

  [[nodiscard]] std::size_t joint_count() const noexcept override { return inner_.joint_count(); }
  void sample(std::span<comand::sim::JointSample> joints,
              comand::sim::ImuSample& imu) noexcept override {
    inner_.sample(joints, imu);
  }
  void apply(std::span<const double> torque_nm) noexcept override {
    inner_.apply(torque_nm);
    bool any = false;
    for (const double t : torque_nm) any = any || t != 0.0;
    if (await_disarm_) {
      if (!any) await_disarm_ = false;  // the master let go: its next torque is a new arming
    } else {
      torque_seen_ = torque_seen_ || any;
    }
  }
  void advance(double period_s) noexcept override {
    ++syncs_;
    if (rehold_requested_.exchange(false, std::memory_order_acq_rel)) {
      held_.store(true);
      release_requested_.store(false);
      torque_seen_ = false;
      armed_periods_ = 0;
      await_disarm_ = true;
      hold_sync_.store(syncs_, std::memory_order_relaxed);
      holds_.fetch_add(1, std::memory_order_release);
      publish();
    }
    if (held_.load(std::memory_order_relaxed) && !release_due()) return;
    if (held_.exchange(false)) {
      release_sync_.store(syncs_, std::memory_order_relaxed);
      releases_.fetch_add(1, std::memory_order_release);
    }
    inner_.advance(period_s);
    if (++steps_ % 10 == 0) publish();
  }

  // Explicit release (SIGUSR1); any thread.
  void release() noexcept { release_requested_.store(true); }
  // Hang the robot up again at the next SYNC (SIGUSR2); any thread.
  void rehold() noexcept { rehold_requested_.store(true, std::memory_order_release); }
  [[nodiscard]] bool held() const noexcept { return held_.load(); }
  // SYNC periods (advance calls) before the last release; 0 when never held or not yet released.
  [[nodiscard]] std::uint64_t release_sync() const noexcept { return release_sync_.load(); }
  // Releases so far, and holds engaged again by rehold() with the SYNC of the last one.
  [[nodiscard]] std::uint64_t releases() const noexcept { return releases_.load(); }
  [[nodiscard]] std::uint64_t reholds() const noexcept { return holds_.load(); }
  [[nodiscard]] std::uint64_t rehold_sync() const noexcept { return hold_sync_.load(); }
  [[nodiscard]] std::uint64_t steps() const noexcept { return steps_published_.load(); }
  [[nodiscard]] double time_s() const noexcept { return time_s_.load(); }
  [[nodiscard]] comand::sim::Vec3 base() const noexcept {
    return {base_[0].load(), base_[1].load(), base_[2].load()};
  }
  [[nodiscard]] const comand::sim::Vec3& start() const noexcept { return start_; }
  // Exact final state, for the report after the runner has stopped (main thread).
  void final_truth(comand::sim::GroundTruth& out) const noexcept { world_.ground_truth(out); }

 private:
  bool release_due() noexcept {
    if (release_requested_.load(std::memory_order_relaxed)) return true;
    bool enabled = net_ != nullptr;
    for (std::size_t j = 0; enabled && j < net_->drive_count(); ++j)
      enabled = net_->drive(j).state() == comand::hal::cia402::State::kOperationEnabled;
    if (!enabled) {  // a drive dropped out again: wait for the next arming
      torque_seen_ = false;
      armed_periods_ = 0;
      await_disarm_ = false;
      return false;
    }
    if (!torque_seen_) return false;
    return armed_periods_++ >= delay_periods_;
  }
  void publish() noexcept {
    world_.ground_truth(truth_);
    for (std::size_t k = 0; k < 3; ++k)
      base_[k].store(truth_.base.translation[k], std::memory_order_relaxed);
    time_s_.store(world_.time_s(), std::memory_order_relaxed);
    steps_published_.store(steps_, std::memory_order_relaxed);
  }

  comand::sim::World& world_;
  comand::sim::WorldPhysicsPort& inner_;
  comand::sim::DriveNetwork* net_ = nullptr;
  std::atomic<bool> held_;
  std::atomic<bool> release_requested_{false};
  std::atomic<bool> rehold_requested_{false};
  std::atomic<std::uint64_t> release_sync_{0};
  std::atomic<std::uint64_t> releases_{0};
  std::atomic<std::uint64_t> holds_{0};
  std::atomic<std::uint64_t> hold_sync_{0};
  bool await_disarm_ = false;
  const std::uint64_t delay_periods_;
  bool torque_seen_ = false;
  std::uint64_t armed_periods_ = 0;
  std::uint64_t syncs_ = 0;
  std::uint64_t steps_ = 0;
  comand::sim::GroundTruth truth_{};
  comand::sim::Vec3 start_{};
  std::array<std::atomic<double>, 3> base_{};
  std::atomic<double> time_s_{0.0};
  std::atomic<std::uint64_t> steps_published_{0};
};

// The gantry's part of the final report.
std::string hold_summary(bool hold_until_enabled, const HoldPort& hold) {
  if (!hold_until_enabled && hold.reholds() == 0) return "no hold";
  const std::string last =
      hold.release_sync() > 0
          ? "released after " + std::to_string(hold.release_sync()) + " SYNC periods"
          : std::string("never released");
  std::string out = hold.held() ? "still held (" + last + ")" : "hold " + last;
  if (hold.reholds() > 0)
    out += ", SIGUSR2 holds: " + std::to_string(hold.reholds());
  return out;
}

// Interface overrides: first the config's map, then --interface-prefix, then --interface BUS=IFACE.
void apply_interfaces(comand::hal::BusPlan& plan, const std::map<std::string, std::string>& by_bus,
                      const std::string& origin) {
  for (const auto& [bus, iface] : by_bus) {
    const int b = plan.bus_index(bus);
    if (b < 0) {
      std::string names;
      for (const auto& x : plan.buses) names += std::string(names.empty() ? "" : ", ") + x.name;
      throw std::runtime_error(origin + ": bus '" + bus + "' is not a bus of " + plan.source +
                               " (buses: " + names + ")");
    }
    plan.buses[static_cast<std::size_t>(b)].interface = iface;
  }
}

std::string num(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

std::string interface_list(const comand::hal::BusPlan& plan) {
  std::string out;
  for (const auto& b : plan.buses) out += std::string(out.empty() ? "" : ", ") + b.interface;
  return out;
}

// SIGINT/SIGTERM are blocked in every thread and taken synchronously by the main thread.
sigset_t stop_signals() {
  sigset_t s;
  sigemptyset(&s);
  sigaddset(&s, SIGINT);
  sigaddset(&s, SIGTERM);
  sigaddset(&s, SIGUSR1);  // releases the hold
  sigaddset(&s, SIGUSR2);  // holds the robot again (until the next arming)
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "COMAN simulator on SocketCAN: emulates every CiA 402 drive and the IMU of a bus plan; "
      "physics advances one control period per SYNC received"};
  std::string config_file, scenario_file, bus_plan_file, interface_prefix, log_level;
  std::vector<std::string> interface_overrides;
  double duration_s = 0.0;
  int rt_priority = 0;
  app.add_option("--config", config_file,
                 "coman-sim YAML (config/sim/coman_sim.yaml): scenario, bus plan, interfaces");
  app.add_option("--scenario", scenario_file, "scenario YAML (overrides the config's)");
  app.add_option("--bus-plan", bus_plan_file, "bus plan YAML (overrides the config's)");
  app.add_option("--interface-prefix", interface_prefix,
                 "bus k (plan order) uses interface PREFIXk, e.g. 'vcan' -> vcan0, vcan1, ...");
  app.add_option("--interface", interface_overrides,
                 "BUS=IFACE: put one plan bus on another interface (repeatable)");
  app.add_option("--log-level", log_level,
                 "trace, debug, info, warn, error, critical, off (default: the config's, info)");
  app.add_option("--duration-s", duration_s,
                 "stop after this many seconds of wall time (0: until SIGINT/SIGTERM)")
      ->check(CLI::Range(0.0, 1e9));
  app.add_option("--rt-priority", rt_priority,
                 "SCHED_FIFO priority of the emulation thread, with mlockall (0: off)")
      ->check(CLI::Range(0, 99));
  app.footer("Signals: SIGINT/SIGTERM stop; SIGUSR1 releases the gantry hold now; SIGUSR2 holds "
             "the robot again where it is until the master arms anew.\nExit codes: 0 clean "
             "shutdown, 1 bad input (configuration, bus plan, scenario) or a SocketCAN error, 2 bad "
             "command line.");
  comand::tools::init_app(app, "coman-sim");
  if (const auto rc = comand::tools::parse(app, "coman-sim", argc, argv)) return *rc;
  comand::tools::setup_logging("coman-sim");

  try {
    if (!log_level.empty() && !comand::daemon::valid_sim_log_level(log_level))
      throw std::runtime_error("--log-level '" + log_level + "' is not one of " + comand::daemon::sim_log_level_list());
    SimConfig cfg;
    if (!config_file.empty()) {
      cfg = comand::daemon::load_sim_config(config_file);
    } else if (scenario_file.empty() || bus_plan_file.empty()) {
      throw std::runtime_error("give --config FILE, or both --scenario FILE and --bus-plan FILE");
    }
    if (!scenario_file.empty()) cfg.scenario = scenario_file;
    if (!bus_plan_file.empty()) cfg.bus_plan = bus_plan_file;
    spdlog::set_level(spdlog::level::from_str(log_level.empty() ? cfg.log_level : log_level));
    const std::string cfg_origin =
        cfg.source.empty() ? std::string("command line") : cfg.source.string();

    // Bus plan: loads checked (refused above 100 %), interfaces overridden as asked.
    for (const fs::path& p : {cfg.bus_plan, cfg.scenario}) {
      if (!fs::exists(p))
        throw std::runtime_error(cfg_origin + ": file '" + p.string() + "' not found");
    }
    comand::hal::BusPlan plan = comand::hal::load_bus_plan(cfg.bus_plan);
    apply_interfaces(plan, cfg.interfaces, cfg_origin + " (interfaces)");
    if (!interface_prefix.empty()) {
      for (std::size_t k = 0; k < plan.buses.size(); ++k)
        plan.buses[k].interface = interface_prefix + std::to_string(k);
    }
    std::map<std::string, std::string> cli_ifaces;
    for (const std::string& o : interface_overrides) {
      const auto eq = o.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == o.size())
        throw std::runtime_error("--interface '" + o + "': expected BUS=IFACE (e.g. legs_a=vcan0)");
      cli_ifaces[o.substr(0, eq)] = o.substr(eq + 1);
    }
    apply_interfaces(plan, cli_ifaces, "--interface");
    comand::daemon::check_homing_fixtures(cfg, plan);  // before any socket is opened
    const std::vector<comand::hal::BusLoad> loads = comand::hal::compute_bus_loads(plan);
    const std::vector<std::string> warnings =
        comand::hal::check_bus_loads(loads, plan);  // throws above 100 %
    spdlog::info("bus plan {}:", plan.source);
    std::string report = comand::hal::format_bus_loads(loads, plan);
    std::size_t start = 0;
    while (start < report.size()) {
      const std::size_t end = report.find('\n', start);
      const std::string line =
          report.substr(start, end == std::string::npos ? std::string::npos : end - start);
      if (!line.empty()) spdlog::info("  {}", line);
      if (end == std::string::npos) break;
      start = end + 1;
    }
    for (const std::string& w : warnings) spdlog::warn("{}", w);

    // World: one control period per SYNC, so the plan's SYNC rate must be the world's step.
    const comand::sim::Scenario scenario = comand::sim::load_scenario(cfg.scenario);
    const double sync_period_s = 1.0 / plan.cycle_rate_hz;
    if (std::abs(sync_period_s - scenario.physics.control_period_s) > 1e-9) {
      throw std::runtime_error(cfg.scenario.string() + ": key 'physics.control_period_s': value " +
                               num(scenario.physics.control_period_s) + " s does not match " +
                               plan.source + " cycle_rate_hz " + num(plan.cycle_rate_hz) +
                               " (one SYNC advances one control period: expected " +
                               num(sync_period_s) + " s)");
    }
    comand::sim::World world(scenario);
    for (const std::string& w : world.robot().warnings) spdlog::warn("{}", w);  // e.g. meshes left out
    std::vector<std::string> joint_names;
    for (const auto& j : plan.joints) joint_names.push_back(j.name);
    comand::sim::WorldPhysicsPort port(world, joint_names);
    const auto delay_periods = static_cast<std::uint64_t>(
        std::llround(cfg.hold_release_delay_s * plan.cycle_rate_hz));
    HoldPort hold(world, port, cfg.hold_until_enabled, delay_periods);
    spdlog::info("scenario {} ({}): {} joints in the world, {} on the buses, terrain friction {}",
                 scenario.name, cfg.scenario.string(), world.joint_count(), plan.joints.size(),
                 scenario.terrain.friction);

    // Sockets last: every configuration error is reported before touching the kernel.
    if (!comand::hal::SocketCanTransport::kernel_supports_can()) {
      const int err = errno;
      throw std::runtime_error(
          "cannot open bus '" + plan.buses.front().name + "' on SocketCAN interface '" +
          plan.buses.front().interface +
          "': socket(AF_CAN, SOCK_RAW, CAN_RAW) failed: " + std::strerror(err) +
          " (this kernel has no CAN support: load can, can-raw and vcan, e.g. "
          "'modprobe vcan && ip link add dev vcan0 type vcan && ip link set vcan0 mtu 72 up')");
    }
    std::vector<std::unique_ptr<comand::hal::CanTransport>> transports;
    try {
      transports = comand::hal::open_socketcan_buses(plan);
    } catch (const std::exception& e) {
      throw std::runtime_error(
          std::string(e.what()) + " (interfaces of the plan: " + interface_list(plan) +
          "; create a vcan with 'ip link add dev IFACE type vcan && ip link set IFACE mtu 72 up')");
    }
    const std::vector<comand::hal::CanTransport*> buses = comand::hal::raw(transports);
    comand::sim::DriveNetwork net(plan, buses, hold);
    hold.attach(&net);
    comand::daemon::apply_homing_fixtures(cfg, plan, net);
    for (const auto& [joint, fx] : cfg.homing_fixtures) {
      spdlog::info("homing fixture on {}: limit switches {} / {} rad, home switch {}..{} rad, index pulse {} "
                   "(phase {} counts)",
                   joint, fx.negative_limit_rad, fx.positive_limit_rad, fx.home_switch_rad,
                   fx.home_switch_upper_rad, fx.index_pulse ? "on" : "off", fx.index_phase_counts);
    }
    net.set_free_run_after(static_cast<std::int64_t>(std::llround(cfg.free_run_after_s * 1e9)));

    if (rt_priority > 0) {
      if (::mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
        throw std::runtime_error(std::string("--rt-priority: mlockall failed: ") +
                                 std::strerror(errno));
      sched_param sp{};
      sp.sched_priority = rt_priority;
      // Inherited by the emulation thread (PTHREAD_INHERIT_SCHED is the default).
      if (const int rc = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &sp); rc != 0)
        throw std::runtime_error("--rt-priority " + std::to_string(rt_priority) +
                                 ": pthread_setschedparam(SCHED_FIFO) failed: " +
                                 std::strerror(rc) + " (needs CAP_SYS_NICE or an rtprio limit)");
    }

    const sigset_t signals = stop_signals();
    if (const int rc = ::pthread_sigmask(SIG_BLOCK, &signals, nullptr); rc != 0)
      throw std::runtime_error(std::string("pthread_sigmask failed: ") + std::strerror(rc));
    comand::sim::DriveNetworkRunner runner(net);
    runner.start();
    spdlog::info(
        "coman-sim ready: {} drives{} on {} buses ({}), scenario {}, {} ms physics per SYNC",
        net.drive_count(), net.imu() != nullptr ? " + IMU" : "", plan.buses.size(),
        interface_list(plan), scenario.name, scenario.physics.control_period_s * 1e3);
    if (cfg.hold_until_enabled) {
      spdlog::info(
          "hold: physics frozen until every drive is Operation Enabled and a torque is commanded, "
          "then {} s (SIGUSR1 releases now, SIGUSR2 holds again)",
          cfg.hold_release_delay_s);
    }
    spdlog::default_logger()->flush();

    const auto t0 = std::chrono::steady_clock::now();
    auto next_status = t0 + std::chrono::duration<double>(cfg.status_period_s);
    std::uint64_t last_frames = 0;
    int stop_signal = 0;
    std::uint64_t releases_reported = 0;
    std::uint64_t reholds_reported = 0;
    for (;;) {
      const auto now = std::chrono::steady_clock::now();
      if (duration_s > 0.0 && now - t0 >= std::chrono::duration<double>(duration_s)) break;
      timespec ts{0, 200'000'000};  // wake up for the status line and --duration-s
      const int s = ::sigtimedwait(&signals, nullptr, &ts);
      if (s == SIGINT || s == SIGTERM) {
        stop_signal = s;
        break;
      }
      if (s == SIGUSR1 && hold.held()) {
        hold.release();
        spdlog::info("SIGUSR1 received: releasing the hold at the next SYNC");
      }
      if (s == SIGUSR2) {
        hold.rehold();
        spdlog::info(
            "SIGUSR2 received: holding the robot again from the next SYNC, where it is, until "
            "the master arms anew");
      }
      if (const std::uint64_t h = hold.reholds(); h != reholds_reported) {
        reholds_reported = h;
        spdlog::info("hold engaged again at SYNC {} (base at {:.3f} m): physics frozen until the "
                     "next arming",
                     hold.rehold_sync(), hold.base()[2]);
      }
      if (const std::uint64_t r = hold.releases(); r != releases_reported) {
        releases_reported = r;
        spdlog::info("hold released after {} SYNC periods", hold.release_sync());
      }
      if (cfg.status_period_s > 0.0 && std::chrono::steady_clock::now() >= next_status) {
        const std::uint64_t f = runner.frames();
        const comand::sim::Vec3 b = hold.base();
        spdlog::info(
            "status: {} frames received ({:.0f}/s), {} physics steps ({:.3f} s simulated), base "
            "at ({:.3f}, {:.3f}, {:.3f}) m{}",
            f, static_cast<double>(f - last_frames) / cfg.status_period_s, hold.steps(),
            hold.time_s(), b[0], b[1], b[2], hold.held() ? ", held" : "");
        last_frames = f;
        next_status += std::chrono::duration<double>(cfg.status_period_s);
      }
    }
    runner.stop();
    if (stop_signal != 0) {
      spdlog::info("{} received, shutting down", stop_signal == SIGINT ? "SIGINT" : "SIGTERM");
    }
    std::size_t enabled = 0, faulted = 0;
    for (std::size_t j = 0; j < net.drive_count(); ++j) {
      const auto st = net.drive(j).state();
      enabled += st == comand::hal::cia402::State::kOperationEnabled;
      faulted += st == comand::hal::cia402::State::kFault ||
                 st == comand::hal::cia402::State::kFaultReactionActive;
    }
    spdlog::info(
        "coman-sim stopped: {} frames, {} physics steps ({:.3f} s simulated), {} bad SYNCs, {} "
        "step failures, "
        "{} period mismatches; drives enabled {}, in fault {}",
        runner.frames(), net.steps(), world.time_s(), net.bad_syncs(), port.step_failures(),
        port.period_mismatches(), enabled, faulted);
    // Ground truth (never seen by the master): where the robot went, whether it is still up.
    comand::sim::GroundTruth gt;
    hold.final_truth(gt);
    const comand::sim::Vec3& b0 = hold.start();
    const comand::sim::Quat& r = gt.base.rotation;  // x y z w
    const double yaw = std::atan2(2.0 * (r[3] * r[2] + r[0] * r[1]),
                                  1.0 - 2.0 * (r[1] * r[1] + r[2] * r[2]));
    spdlog::info(
        "coman-sim ground truth: base moved dx {:.3f} m, dy {:.3f} m, from ({:.3f}, {:.3f}, "
        "{:.3f}) to ({:.3f}, {:.3f}, {:.3f}) m, yaw {:.1f} deg; {}; non-foot contacts {}",
        gt.base.translation[0] - b0[0], gt.base.translation[1] - b0[1], b0[0], b0[1], b0[2],
        gt.base.translation[0], gt.base.translation[1], gt.base.translation[2],
        yaw * 180.0 / std::numbers::pi,
        hold_summary(cfg.hold_until_enabled, hold), 
        gt.other_contact_points);
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "coman-sim: " << e.what() << '\n';
    return comand::tools::kExitInput;
  }
}
