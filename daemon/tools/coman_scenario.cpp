// coman-scenario SCENARIO.yaml [--seed N] [--report FILE] [--log FILE.csv]: runs a scenario
// headless, as fast as the machine allows, through the daemon runtime (emulated drives on
// in-process CAN, RobotHardware, supervisor, controller) and prints (or writes) the JSON report.
// --log writes the daemon's telemetry log (TelemetryWriter, docs/telemetry.md: CSV + sidecar)
// of every cycle of the scenario, so coman-view and coman-plot open it; --trace writes the
// scenario runner's own diagnostic CSV (docs/scenarios.md).
// With --dump-qp DIR it also writes the whole-body QP of every --dump-every-th cycle as
// DIR/wbc_<cycle>.qps (the QPS format that coman-qp reads), then prints a summary JSON instead of
// the report. Both go through the daemon runtime.
// With --view the live view (docs/viewer.md) serves the run (read-only: estop only), paced with
// --pace (1: real time) and kept open after the end with --view-hold until SIGINT/SIGTERM.
// Exit status (daemon/tools/tool_cli.hpp): 0 no fall, 3 fell, 1 configuration error, 2 bad command
// line. (`--direct`, the
// controller without HAL and supervisor, was removed: it is refused with a message.)
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "control/params.hpp"
#include "control/qp/qps_reader.hpp"
#include "daemon/control_handler.hpp"
#include "daemon/control_protocol.hpp"
#include "daemon/scenario_runner.hpp"
#include "daemon/telemetry.hpp"
#include "daemon/tools/tool_cli.hpp"
#include "daemon/web/viewer_server.hpp"

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int /*sig*/) { g_stop.store(true); }

// --view: the live view on the scenario's runtime, started when the session is armed, and the
// pacing of the run against the wall clock.
struct ScenarioView {
  int port = -1;       // viewer.port override (-1: the daemon configuration's)
  double pace = 0.0;   // scenario seconds per wall second; 0: as fast as possible
  bool serve = false;  // --view
  bool started = false;
  std::unique_ptr<comand::daemon::web::ViewerServer> server;
  std::chrono::steady_clock::time_point wall0;

  void on_step(comand::daemon::ScenarioSession& session, double t) {
    if (serve && !server) {
      comand::daemon::Runtime& rt = session.runtime();
      comand::daemon::ViewerConfig v = rt.config().viewer;
      if (v.web_root.empty()) {
        throw std::runtime_error("--view: the daemon configuration has no viewer.web_root (the page to serve)");
      }
      if (port >= 0) v.port = port;
      v.read_only = true;  // the scenario commands the robot; an observer may still estop it
      server = std::make_unique<comand::daemon::web::ViewerServer>(v, rt, comand::daemon::make_runtime_handler(rt));
      server->start();
      std::cerr << "coman-scenario: live view at http://" << v.address << ":" << server->port() << "/" << std::endl;
    }
    if (!started) {
      started = true;
      wall0 = std::chrono::steady_clock::now();
    }
    if (pace > 0.0) {
      std::this_thread::sleep_until(wall0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                std::chrono::duration<double>(t / pace)));
    }
  }
};

// --log: the runtime's telemetry record of every scenario step through the daemon's own writer
// (inline: lockstep runs faster than real time and must not drop records). Created at the first
// step, when the runtime (joint names, run id) exists.
struct ScenarioLog {
  std::filesystem::path file;  // <dir>/<basename>.csv
  int decimation = 1;
  std::unique_ptr<comand::daemon::TelemetryWriter> writer;

  void on_step(comand::daemon::ScenarioSession& session) {
    comand::daemon::Runtime& rt = session.runtime();
    if (!writer) {
      comand::daemon::TelemetryOptions o;
      o.directory = file.parent_path().empty() ? std::filesystem::path(".") : file.parent_path();
      o.basename = file.stem().string();
      o.max_file_bytes = std::numeric_limits<std::size_t>::max();  // one file, never rotated
      o.max_files = 1;                                              // an earlier file is replaced
      o.decimation = decimation;
      o.run_id = rt.run_id();
      o.inline_writes = true;
      const comand::control::Model& m = rt.robot().model;
      for (int j = 0; j < m.num_joints(); ++j) o.joint_names.push_back(m.joint(j).name);
      writer = std::make_unique<comand::daemon::TelemetryWriter>(o);
      writer->start();
    }
    (void)writer->publish(rt.live_record());
  }
  std::string error;  // set by finish() when rows were lost (reported after the run)
  // Closes the file. Does not throw: it runs in on_finish, while the live view may still read the
  // runtime.
  void finish() noexcept {
    if (!writer) return;
    writer->stop();
    const comand::daemon::TelemetryStats st = writer->stats();
    if (st.write_errors > 0 || st.dropped > 0) {
      error = "cannot write log file '" + file.string() + "': " + std::to_string(st.write_errors) +
              " write errors, " + std::to_string(st.dropped) + " rows lost";
    }
  }
};

// Runs the scenario on the direct path and writes the whole-body QP of every `every`-th cycle
// (from cycle `first`, at most `max_files`) to `dir`. Returns the exit status.
int dump_qps(const comand::sim::Scenario& scenario, const comand::control::ControllerConfig& config,
             const std::filesystem::path& dir, int every, int first, int max_files) {
  std::filesystem::create_directories(dir);
  comand::daemon::ScenarioSession loop(scenario, config);
  const double dt = scenario.physics.control_period_s;
  const auto ticks = static_cast<long>(std::llround(scenario.duration_s / dt));
  int written = 0;
  int failed = 0;
  long k = 0;
  for (; k < ticks && written < max_files; ++k) {
    const comand::sim::VelocityCommand c = comand::sim::command_at(scenario.command, static_cast<double>(k) * dt);
    const bool walk = std::abs(c.vx_m_s) + std::abs(c.vy_m_s) + std::abs(c.wz_rad_s) > 1e-3;
    const comand::control::ControllerStatus st = loop.step({c.vx_m_s, c.vy_m_s, c.wz_rad_s}, walk);
    failed += st != comand::control::ControllerStatus::kOk;
    if (k < first || (k - first) % every != 0) continue;
    const comand::control::qp::QpProblem& qp = loop.controller().wbc().last_problem();
    if (qp.dims().n == 0) continue;
    char name[64];
    std::snprintf(name, sizeof name, "wbc_%06ld", k);
    const std::filesystem::path file = dir / (std::string(name) + ".qps");
    std::ofstream out(file);
    out << "* whole-body QP of cycle " << k << " (t = " << static_cast<double>(k) * dt << " s) of scenario '"
        << scenario.name << "', seed " << scenario.seed << ": n = " << qp.dims().n << ", n_eq = "
        << qp.dims().n_eq << ", n_ineq = " << qp.dims().n_ineq << ", controller QP status "
        << comand::control::qp::to_string(loop.controller().wbc().qp_status()) << "\n"
        << "* objective " << std::setprecision(17) << loop.controller().wbc().qp_info().objective << "\n";
    comand::control::qp::write_qps(qp, name, out);
    if (!out) throw std::runtime_error("cannot write '" + file.string() + "'");
    ++written;
  }
  std::cout << "{ \"dump_dir\": \"" << dir.string() << "\", \"files\": " << written << ", \"cycles\": " << k
            << ", \"failed_cycles\": " << failed << " }\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Runs a comand scenario (daemon runtime + Bullet simulator, lockstep) and reports as JSON"};
  app.footer("Exit codes: 0 no fall, 1 bad input (scenario, configuration or parameter file), 2 bad "
             "command line, 3 the robot fell.");
  comand::tools::init_app(app, "coman-scenario");
  std::string scenario_file, report_file, log_file;
  std::uint64_t seed = 0;
  bool seed_given = false;
  bool no_timings = false;
  comand::daemon::ScenarioRunOptions run_options;
  std::string daemon_config;
  std::string params_file;
  app.add_option("scenario", scenario_file, "scenario YAML (docs/scenarios.md)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option_function<std::uint64_t>(
      "--seed", [&](std::uint64_t s) { seed = s, seed_given = true; },
      "override the scenario's seed");
  app.add_option("--report", report_file, "write the JSON report to this file (default: stdout)");
  ScenarioLog scenario_log;
  std::string trace_file;
  app.add_option("--log", log_file,
                 "write the telemetry log (docs/telemetry.md: CSV + LOG.meta.json sidecar, as comand "
                 "writes; coman-view and coman-plot read it) to this .csv file")
      ->check([](const std::string& f) {
        return std::filesystem::path(f).extension() == ".csv" && std::filesystem::path(f).stem() != ""
                   ? std::string()
                   : "the log file name must end in .csv (its sidecar is NAME.meta.json)";
      });
  app.add_option("--log-decimation", scenario_log.decimation, "with --log: write every N-th cycle")
      ->check(CLI::Range(1, 1000000));
  app.add_option("--trace", trace_file,
                 "write the scenario runner's diagnostic per-cycle CSV (ground truth, contact "
                 "estimator; docs/scenarios.md) to this file");
  app.add_flag("--no-timings", no_timings, "omit wall-clock fields (for comparing runs)");
  bool direct = false;
  app.add_flag("--direct", direct, "removed: every run goes through the daemon runtime");
  app.add_option("--daemon-config", daemon_config,
                 "daemon configuration for the runtime path (default: ../comand/sim.yaml next to the scenario)")
      ->check(CLI::ExistingFile);
  app.add_option("--params", params_file, "controller parameter file (YAML, docs/parameters.md); default: built-in defaults")
      ->check(CLI::ExistingFile);
  std::string dump_dir;
  int dump_every = 100;
  int dump_first = 0;
  int dump_max = 1000;
  app.add_option("--dump-qp", dump_dir,
                 "write whole-body QPs (QPS format, read by coman-qp) of the direct path to this directory "
                 "instead of reporting");
  app.add_option("--dump-every", dump_every, "with --dump-qp: every N-th control cycle")->check(CLI::Range(1, 1000000000));
  app.add_option("--dump-first", dump_first, "with --dump-qp: first cycle to write")->check(CLI::Range(0, 2000000000));
  app.add_option("--dump-max", dump_max, "with --dump-qp: at most this many files")->check(CLI::Range(1, 1000000000));
  std::string log_level = "warn";
  std::vector<std::string> levels;
  for (std::string_view l : comand::daemon::log_levels()) levels.emplace_back(l);
  app.add_option("--log-level", log_level, "daemon log level on stderr: trace, debug, info, warn, error, critical, off")
      ->check(CLI::IsMember(levels))
      ->capture_default_str();
  bool view = false, view_hold = false;
  ScenarioView viewer;
  app.add_flag("--view", view, "serve the live view of the run (docs/viewer.md; read-only: estop only)");
  app.add_option("--view-port", viewer.port, "with --view: port (overrides viewer.port; 0: any free port)")
      ->check(CLI::Range(0, 65535));
  app.add_option("--pace", viewer.pace, "run at this many times real time (1: real time; default: as fast as possible)")
      ->check(CLI::Range(0.01, 100.0));
  app.add_flag("--view-hold", view_hold, "with --view: keep serving after the run until SIGINT/SIGTERM");
  if (const auto rc = comand::tools::parse(app, "coman-scenario", argc, argv)) return *rc;
  if ((viewer.port >= 0 || view_hold) && !view) {
    return comand::tools::usage_error("coman-scenario", "--view-port and --view-hold need --view");
  }
  if (view && !dump_dir.empty()) return comand::tools::usage_error("coman-scenario", "--view and --dump-qp exclude each other");
  if (!dump_dir.empty() && (!log_file.empty() || !trace_file.empty())) {
    return comand::tools::usage_error("coman-scenario", "--log and --trace do not apply to --dump-qp");
  }
  if (direct) {
    return comand::tools::usage_error(
        "coman-scenario", "--direct was removed: every scenario runs through the daemon runtime "
                          "(HAL, emulated drives, supervisor); see docs/scenarios.md");
  }
  comand::tools::setup_logging("coman-scenario");
  spdlog::set_level(spdlog::level::from_str(log_level));
  run_options.daemon_config = daemon_config;
  viewer.serve = view;
  scenario_log.file = log_file;
  const bool paced_or_viewed = view || viewer.pace > 0.0;
  if (paced_or_viewed || !log_file.empty()) {
    run_options.on_step = [&viewer, &scenario_log, paced_or_viewed](comand::daemon::ScenarioSession& session,
                                                                    double t) {
      if (!scenario_log.file.empty()) scenario_log.on_step(session);
      if (paced_or_viewed) viewer.on_step(session, t);
    };
    // The server reads the session's runtime: it stops before run_scenario() destroys it.
    run_options.on_finish = [&viewer, &scenario_log, view_hold](comand::daemon::ScenarioSession&) {
      scenario_log.finish();
      if (!viewer.server) return;
      if (view_hold) {
        struct sigaction sa {};
        sa.sa_handler = on_signal;
        sigemptyset(&sa.sa_mask);
        sigaction(SIGINT, &sa, nullptr);
        sigaction(SIGTERM, &sa, nullptr);
        std::cerr << "coman-scenario: the run ended; the live view stays open (Ctrl-C to quit)" << std::endl;
        while (!g_stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      viewer.server->stop();
      viewer.server.reset();
    };
  }
  try {
    comand::sim::Scenario scenario = comand::sim::load_scenario(scenario_file);
    if (seed_given) {
      scenario.seed = seed;
      comand::sim::expand_random_command(scenario);
    }
    // No --params: the robot's own parameter file (robot.yaml `controller:`), if it names one.
    if (params_file.empty()) {
      const std::filesystem::path own = comand::control::load_robot_description(scenario.robot_yaml).controller_params;
      if (!own.empty()) {
        params_file = own.string();
        std::cerr << "coman-scenario: controller parameters from " << params_file << " (robot.yaml 'controller')\n";
      }
    }
    if (!dump_dir.empty()) {
      comand::control::ControllerConfig config;
      if (!params_file.empty()) config = comand::control::load_controller_params(params_file, config);
      config.period_s = scenario.physics.control_period_s;
      return dump_qps(scenario, config, dump_dir, dump_every, dump_first, dump_max);
    }
    std::FILE* log = nullptr;
    if (!trace_file.empty()) {
      log = std::fopen(trace_file.c_str(), "w");
      if (log == nullptr)
        throw std::runtime_error("cannot open trace file '" + trace_file + "' for writing");
    }
    comand::control::ControllerConfig config;
    if (!params_file.empty()) config = comand::control::load_controller_params(params_file, config);
    config.period_s = scenario.physics.control_period_s;
    const comand::daemon::ScenarioReport report =
        comand::daemon::run_scenario(scenario, config, log, run_options);
    if (log != nullptr) std::fclose(log);
    if (!scenario_log.error.empty()) throw std::runtime_error(scenario_log.error);
    const std::string json = comand::daemon::to_json(report, !no_timings);
    if (report_file.empty()) {
      std::cout << json << "\n";
    } else {
      std::ofstream out(report_file);
      if (!(out << json << "\n"))
        throw std::runtime_error("cannot write report file '" + report_file + "'");
    }
    return report.fell ? 3 : 0;
  } catch (const std::exception& e) {
    std::cerr << "coman-scenario: " << e.what() << "\n";
    return 1;
  }
}
