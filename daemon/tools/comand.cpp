// comand: the COMAN walking controller daemon (docs/daemon.md).
//
//   comand --config config/comand/sim.yaml                 run (until SIGINT/SIGTERM)
//   comand --config /etc/comand/comand.yaml --check        validate the configuration and exit
//                                                          (no CAN socket is opened)
//   comand --config FILE --can-log FILE                    record every CAN frame (candump -L)
//   comand --config FILE --duration 60 --jitter-report     run 60 s, print the RT histogram
//   comand --config FILE --status-json                     at exit, print the final status as JSON
//   comand --print-params [--config FILE]                  the controller parameters as YAML
//
// Validates the whole configuration, builds the HAL and the controller, boots the drives, then runs
// the control cycle on a SCHED_FIFO thread against absolute deadlines, serves the control socket
// for comanctl, writes telemetry, and notifies systemd (READY=1 once the drives are checked,
// WATCHDOG=1 only while the RT loop advances, STATUS= with the supervisor state).
//
// Exit status (daemon/tools/tool_cli.hpp): 0 clean shutdown; 1 configuration or boot error (the
// message names file, key, value / bus, node); 2 bad command line. stdout carries only what a flag
// asks for (--print-params, --check, --jitter-report, --status-json); logs go to stderr.
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>
#include <grp.h>

#include <CLI/CLI.hpp>

#include "daemon/tools/tool_cli.hpp"
#include <atomic>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "control/params.hpp"
#include "daemon/control_handler.hpp"
#include "daemon/control_server.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/notifier.hpp"
#include "daemon/rt_loop.hpp"
#include "daemon/runtime.hpp"
#include "daemon/watchdog.hpp"
#include "daemon/web/viewer_server.hpp"

namespace {

std::atomic<bool> g_stop{false};

void on_signal(int /*sig*/) { g_stop.store(true); }

}  // namespace

int main(int argc, char** argv) {
  using namespace comand;
  CLI::App app{"comand: COMAN walking controller daemon"};
  std::string config_path;
  std::string socket_override;
  std::string telemetry_override;
  std::string can_log;
  std::string log_level;
  double duration_s = 0.0;
  bool check_only = false;
  bool print_params = false;
  bool jitter_report = false;
  bool status_json = false;
  bool no_rt = false;
  int viewer_port = -1;
  app.add_option("--config", config_path, "daemon configuration (config/comand/*.yaml)");
  app.add_option("--socket", socket_override, "control socket path (overrides control_socket.path)");
  app.add_option("--telemetry-dir", telemetry_override, "telemetry directory (overrides telemetry.directory)");
  app.add_option("--can-log", can_log, "write every CAN frame of every bus to FILE in candump -L format");
  std::vector<std::string> levels;
  for (std::string_view l : daemon::log_levels()) levels.emplace_back(l);
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical, off")
      ->check(CLI::IsMember(levels));
  app.add_option("--duration", duration_s, "stop after this many seconds (0: run until a signal)")
      ->check(CLI::Range(0.0, 1e7));
  app.add_flag("--check", check_only, "validate the configuration (and build everything), then exit");
  app.add_flag("--print-params", print_params, "print the controller parameters as YAML and exit");
  auto* jitter_flag =
      app.add_flag("--jitter-report", jitter_report, "at exit, print the RT cycle/latency histograms (text)");
  app.add_flag("--status-json", status_json, "at exit, print the final status as JSON")->excludes(jitter_flag);
  app.add_flag("--no-realtime", no_rt, "normal scheduling, no memory locking (development)");
  app.add_option("--viewer-port", viewer_port, "live view port (overrides viewer.port; 0: any free port)")
      ->check(CLI::Range(0, 65535));
  app.footer("Exit codes: 0 clean shutdown, 1 bad input (configuration) or boot error, 2 bad command line.");
  tools::init_app(app, "comand");
  if (const auto rc = tools::parse(app, "comand", argc, argv)) return *rc;
  tools::setup_logging("comand");

  if (print_params && config_path.empty()) {
    std::cout << control::controller_params_yaml(control::ControllerConfig{});
    return 0;
  }
  if (config_path.empty()) {
    return tools::usage_error("comand", "--config FILE is required (e.g. config/comand/sim.yaml)");
  }

  daemon::DaemonConfig config;
  try {
    config = daemon::load_daemon_config(config_path);
    if (!socket_override.empty()) config.socket.path = socket_override;
    if (!telemetry_override.empty()) config.telemetry.directory = telemetry_override;
    if (!log_level.empty()) config.log_level = log_level;
    if (viewer_port >= 0) config.viewer.port = viewer_port;
    spdlog::set_level(spdlog::level::from_str(config.log_level));
    if (print_params) {
      control::ControllerConfig p;
      if (!config.controller_params.empty()) p = control::load_controller_params(config.controller_params, p);
      std::cout << control::controller_params_yaml(p);
      return 0;
    }
  } catch (const std::exception& e) {
    std::cerr << "comand: " << e.what() << "\n";
    return 1;
  }
  std::unique_ptr<daemon::Runtime> rt;
  if (check_only) {
    try {
      daemon::RuntimeOptions opts;
      opts.telemetry = false;
      opts.offline = true;  // validate without opening a CAN socket: works without CAN hardware
      rt = std::make_unique<daemon::Runtime>(config, opts);
    } catch (const std::exception& e) {
      std::cerr << "comand: " << e.what() << "\n";
      return 1;
    }
    std::cout << "comand: configuration " << config_path << " is valid (" << to_string(config.backend)
              << ", " << rt->bus_plan().joints.size() << " joints on " << rt->bus_plan().buses.size()
              << " buses)\n";
    return 0;
  }

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);

  // The control socket comes first: a second comand on a socket in use stops here, before it
  // touches telemetry or drives, and an estop sent while starting is latched (StartupGate).
  daemon::ControlServerOptions so;
  so.socket_path = config.socket.path;
  so.mode = config.socket.mode;
  so.max_clients = config.socket.max_clients;
  so.read_timeout_ms = config.socket.read_timeout_ms;
  so.write_timeout_ms = config.socket.write_timeout_ms;
  so.idle_timeout_ms = config.socket.idle_timeout_ms;
  if (config.socket.group) {
    const group* g = getgrnam(config.socket.group->c_str());
    if (g == nullptr) {
      std::cerr << "comand: " << config.source.string() << ": key 'control_socket.group': no group '"
                << *config.socket.group << "' on this system\n";
      return 1;
    }
    so.group = g->gr_gid;
  }
  daemon::StartupGate gate;
  daemon::ControlServer server(so, gate.handler());
  try {
    server.start();
  } catch (const std::exception& e) {
    std::cerr << "comand: control socket: " << e.what() << "\n";
    return 1;
  }

  try {
    daemon::RuntimeOptions opts;
    opts.telemetry = true;
    opts.can_log = can_log;
    rt = std::make_unique<daemon::Runtime>(config, opts);
  } catch (const std::exception& e) {
    std::cerr << "comand: " << e.what() << "\n";
    return 1;
  }

  // The live view (its own thread; requests through the same gate as the control socket).
  std::unique_ptr<daemon::web::ViewerServer> viewer;
  if (config.viewer.enabled) {
    // The view is auxiliary: a port in use (a second daemon, a test) must not stop the controller.
    try {
      viewer = std::make_unique<daemon::web::ViewerServer>(config.viewer, *rt, gate.handler());
    } catch (const std::exception& e) {
      spdlog::error("{} (comand runs without the live view)", e.what());
    }
    if (viewer) {
      viewer->start();
      spdlog::info("viewer: serving http://{}:{}/{}", config.viewer.address, viewer->port(),
                   config.viewer.read_only ? " (read-only)" : "");
    }
  }

  std::unique_ptr<daemon::RtLoop> loop;
  std::uint64_t last_overruns = 0;
  daemon::RtOptions ro;
  ro.period_ns = static_cast<std::int64_t>(std::llround(config.period_s * 1e9));
  ro.priority = no_rt ? 0 : config.realtime.priority;
  ro.cpu = config.realtime.cpu;
  ro.lock_memory = !no_rt && config.realtime.lock_memory;
  loop = std::make_unique<daemon::RtLoop>(ro, [&rt, &last_overruns](const daemon::RtTick& t) {
    const bool overrun = t.overruns != last_overruns;
    last_overruns = t.overruns;
    rt->cycle(t.latency_ns, overrun);
  });
  daemon::SystemdNotifier notifier;
  try {
    notifier.status("booting drives");
    spdlog::info("comand: {} backend, {} joints, bus plan {}", to_string(config.backend),
                 rt->bus_plan().joints.size(), config.bus_plan.string());
    rt->boot();
    rt->service();
  } catch (const std::exception& e) {
    if (viewer) viewer->stop();
    server.stop();
    rt->service();
    spdlog::critical("boot failed: {}", e.what());
    std::cerr << "comand: boot failed: " << e.what() << "\n";
    return 1;
  }

  // Requests reach the runtime only now (no request thread touches it while it boots); an estop
  // latched while starting is forwarded here, before the first cycle.
  daemon::RtLoop& loop_ref = *loop;
  gate.attach(daemon::make_runtime_handler(*rt, [&loop_ref] {
                const daemon::RtStats s = loop_ref.stats();
                return nlohmann::json{{"rt",
                                       {{"cycles", s.cycles},
                                        {"overruns", s.overruns},
                                        {"max_latency_us", 1e-3 * static_cast<double>(s.max_latency_ns)},
                                        {"max_cycle_us", 1e-3 * static_cast<double>(s.max_cycle_ns)},
                                        {"fifo", loop_ref.applied().fifo}}}};
              }),
              [&rt] { (void)rt->request_estop(); });

  loop->start();
  if (!loop->applied().warnings.empty()) spdlog::warn("{}", loop->applied().warnings);

  std::unique_ptr<daemon::WatchdogFeeder> feeder;
  if (const auto interval = notifier.watchdog_interval()) {
    feeder = std::make_unique<daemon::WatchdogFeeder>(notifier, [&rt] { return rt->progress(); },
                                                      *interval);
    feeder->start();
  }
  notifier.ready();
  spdlog::info("comand: running; control socket {}", config.socket.path.string());

  const auto t_start = std::chrono::steady_clock::now();
  daemon::SupervisorState last_state = daemon::SupervisorState::kInit;
  auto last_status = t_start;
  while (!g_stop.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    rt->service();
    if (const auto err = loop->error()) {
      spdlog::critical("RT loop ended: {}", *err);
      break;
    }
    const daemon::RuntimeStatus s = rt->status();
    const auto now = std::chrono::steady_clock::now();
    if (s.state != last_state || now - last_status > std::chrono::seconds(1)) {
      last_state = s.state;
      last_status = now;
      notifier.status(std::string(to_string(s.state)) +
                      (s.fault != daemon::FaultCause::kNone ? std::string(" (") + to_string(s.fault) + ")" : "") +
                      ", cycle " + std::to_string(s.cycle));
    }
    if (duration_s > 0.0 && std::chrono::duration<double>(now - t_start).count() >= duration_s) break;
  }
  spdlog::info("comand: stopping");
  notifier.stopping();
  // A walking robot is stopped and stood, then its torque ramps to zero, before the drives are
  // disabled (a real robot would drop otherwise). Bounded: stand timeout + ramp + 1 s.
  if (!loop->error()) {
    rt->request_shutdown();
    const auto bound = std::chrono::duration<double>(config.supervisor.shutdown_stand_timeout_s +
                                                     config.supervisor.shutdown_ramp_s + 1.0);
    const auto t_stop = std::chrono::steady_clock::now();
    while (!rt->shutdown_done() && std::chrono::steady_clock::now() - t_stop < bound) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      rt->service();
    }
    if (!rt->shutdown_done()) spdlog::warn("shutdown: the robot did not come to a stand and ramp down in time");
  }
  if (feeder) feeder->stop();
  if (viewer) viewer->stop();
  server.stop();
  loop->stop();
  rt->service();
  try {
    rt->shutdown();
  } catch (const std::exception& e) {
    spdlog::warn("shutdown: {}", e.what());
  }
  if (jitter_report) {
    std::cout << daemon::format_rt_report(loop->stats(), loop->applied(), ro.period_ns) << std::flush;
  }
  if (status_json) std::cout << daemon::status_json(*rt).dump(2) << "\n";
  return 0;
}
