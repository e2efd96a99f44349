// coman-view LOG --config DAEMON.yaml: replays a recorded telemetry log (docs/telemetry.md) in the
// live view's page (docs/viewer.md) with play/pause, speed and a time slider. LOG is a CSV file or
// a telemetry directory (comand.csv and its rotated predecessors; the last run is shown). The robot
// (its URDF, joint names) and the viewer settings (address, port, token, web_root, rate_hz) come
// from the daemon configuration; --scenario draws that scenario's terrain. No robot is commanded:
// walk, gains and estop are refused. Runs until SIGINT/SIGTERM. With --export-mcap FILE it writes
// the view's channels of the log as MCAP instead (daemon/web/mcap_writer.hpp) and exits.
// Exit status (daemon/tools/tool_cli.hpp): 0 stopped by a signal, 1 bad input, 2 bad command line.
#include <signal.h>

#include <atomic>
#include <chrono>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

// runtime.hpp (through viewer_server.hpp) first: control/footstep_mpc.hpp before control/side.hpp.
#include "daemon/web/viewer_server.hpp"
#include "control/robot_description.hpp"
#include "daemon/control_protocol.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/tools/tool_cli.hpp"
#include "daemon/web/mcap_writer.hpp"
#include "daemon/web/telemetry_log.hpp"
#include "daemon/web/viewer_source.hpp"
#include "sim/scenario.hpp"
#include "sim/terrain.hpp"

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int /*sig*/) { g_stop.store(true); }
}  // namespace

int main(int argc, char** argv) {
  namespace daemon = comand::daemon;
  CLI::App app{"Replays a recorded comand telemetry log in the live view's page (docs/viewer.md)"};
  app.footer("Exit codes: 0 stopped by SIGINT/SIGTERM, 1 bad input (log, configuration, scenario), 2 bad "
             "command line.");
  comand::tools::init_app(app, "coman-view");
  std::string log_path, config_path, scenario_file, address, token;
  int port = -1;
  double speed = 1.0;
  bool loop = false, paused = false;
  app.add_option("log", log_path, "telemetry CSV file, or a telemetry directory (comand.csv, comand.N.csv)")
      ->required();
  app.add_option("--config", config_path,
                 "daemon configuration of the recorded run: robot and viewer settings (e.g. config/comand/sim.yaml)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--scenario", scenario_file, "scenario YAML whose terrain to draw (default: flat ground)")
      ->check(CLI::ExistingFile);
  app.add_option("--port", port, "listen port (overrides viewer.port; 0: any free port)")->check(CLI::Range(0, 65535));
  app.add_option("--address", address, "listen address (overrides viewer.address; not loopback: needs a token)");
  app.add_option("--token", token, "access token (overrides viewer.token)");
  app.add_option("--speed", speed, "replay speed, times real time")->check(CLI::Range(0.01, 100.0))->capture_default_str();
  app.add_flag("--loop", loop, "start over at the end");
  app.add_flag("--paused", paused, "start paused at the first record");
  std::string mcap_file;
  double mcap_rate = 50.0;
  app.add_option("--export-mcap", mcap_file,
                 "write the view's channels (/tf, /truth/tf, /scene, /comand/state) as MCAP to this file and exit");
  app.add_option("--mcap-rate", mcap_rate, "with --export-mcap: records per second of log time (0: every record)")
      ->check(CLI::Range(0.0, 10000.0))
      ->capture_default_str();
  if (const auto rc = comand::tools::parse(app, "coman-view", argc, argv)) return *rc;
  comand::tools::setup_logging("coman-view");

  std::unique_ptr<daemon::web::ViewerServer> server;
  std::shared_ptr<daemon::web::ReplaySource> source;
  try {
    daemon::DaemonConfig config = daemon::load_daemon_config(config_path);
    daemon::ViewerConfig v = config.viewer;
    if (port >= 0) v.port = port;
    if (!address.empty()) v.address = address;
    if (!token.empty()) v.token = token;
    if (v.web_root.empty()) {
      throw std::runtime_error(config_path + ": key 'viewer.web_root': missing (the page to serve)");
    }
    if (!token.empty() && token.size() < 16) throw std::runtime_error("--token: expected at least 16 characters");
    if (v.token.empty() && !daemon::is_loopback_address(v.address)) {
      throw std::runtime_error("--address " + v.address + " is not a loopback address: give --token");
    }
    auto robot = std::make_shared<const comand::control::Robot>(comand::control::load_robot(config.robot));
    std::unique_ptr<comand::sim::Terrain> terrain;
    if (!scenario_file.empty()) {
      const comand::sim::Scenario s = comand::sim::load_scenario(scenario_file);
      terrain = std::make_unique<comand::sim::Terrain>(s.terrain, s.seed);
    }
    daemon::web::TelemetryLog log = daemon::web::read_telemetry_log(log_path);
    if (!mcap_file.empty()) {
      const daemon::web::McapExportStats s = daemon::web::export_mcap(log, *robot, mcap_file, mcap_rate);
      std::cout << "coman-view: wrote " << mcap_file << ": " << s.records << " of " << log.records.size()
                << " records, " << s.messages << " messages in " << s.chunks << " chunks, " << s.bytes << " bytes" << std::endl;
      return 0;
    }
    const std::size_t n = log.records.size();
    source = std::make_shared<daemon::web::ReplaySource>(std::move(log), robot, std::move(terrain), loop);
    // Commands for the robot are refused by the source; this handler is never reached for them.
    daemon::RequestHandler refuse = [](const daemon::Request& r) -> nlohmann::json {
      throw daemon::RequestError(daemon::ErrorCode::wrong_state,
                                 r.cmd + ": this is a replay of a recorded log (coman-view): there is no robot to command");
    };
    server = std::make_unique<daemon::web::ViewerServer>(v, source, refuse);
    if (!paused) source->play(speed);
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);
    signal(SIGPIPE, SIG_IGN);
    server->start();
    std::cout << "coman-view: serving http://" << v.address << ":" << server->port() << "/ (" << n
              << " records, " << source->start_s() << " to " << source->end_s() << " s)" << std::endl;
  } catch (const std::exception& e) {
    std::cerr << "coman-view: " << e.what() << "\n";
    return comand::tools::kExitInput;
  }
  while (!g_stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  server->stop();
  return 0;
}
