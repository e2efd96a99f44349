// coman-scenario SCENARIO.yaml [--seed N] [--report FILE] [--log FILE]: runs a scenario
// headless, as fast as the machine allows, through the daemon runtime (emulated drives on
// in-process CAN, RobotHardware, supervisor, controller) and prints (or writes) the JSON report.
// Exit status: 0 no fall, 3 fell, 1 configuration error, 2 bad command line. (`--direct`, the
// controller without HAL and supervisor, was removed: it is refused with a message.)
#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>
#include <string>

#include <CLI/CLI.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "control/params.hpp"
#include "daemon/scenario_runner.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "Runs a comand scenario (daemon runtime + Bullet simulator, lockstep) and reports as JSON"};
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
  app.add_option("--log", log_file, "write a per-cycle CSV log to this file");
  app.add_flag("--no-timings", no_timings, "omit wall-clock fields (for comparing runs)");
  bool direct = false;
  app.add_flag("--direct", direct, "removed: every run goes through the daemon runtime");
  app.add_option("--daemon-config", daemon_config,
                 "daemon configuration for the runtime path (default: ../comand/sim.yaml next to the scenario)")
      ->check(CLI::ExistingFile);
  app.add_option("--params", params_file, "controller parameter file (YAML, docs/parameters.md); default: built-in defaults")
      ->check(CLI::ExistingFile);
  std::string log_level = "warn";
  app.add_option("--log-level", log_level, "daemon log level on stderr (trace .. off)");
  CLI11_PARSE(app, argc, argv);
  if (direct) {
    std::cerr << "coman-scenario: --direct was removed: every scenario runs through the daemon "
                 "runtime (HAL, emulated drives, supervisor); see docs/scenarios.md\n";
    return 2;
  }
  spdlog::set_default_logger(spdlog::stderr_color_mt("coman-scenario"));
  spdlog::set_level(spdlog::level::from_str(log_level));
  run_options.daemon_config = daemon_config;
  try {
    comand::sim::Scenario scenario = comand::sim::load_scenario(scenario_file);
    if (seed_given) scenario.seed = seed;
    std::FILE* log = nullptr;
    if (!log_file.empty()) {
      log = std::fopen(log_file.c_str(), "w");
      if (log == nullptr)
        throw std::runtime_error("cannot open log file '" + log_file + "' for writing");
    }
    comand::control::ControllerConfig config;
    if (!params_file.empty()) config = comand::control::load_controller_params(params_file, config);
    config.period_s = scenario.physics.control_period_s;
    const comand::daemon::ScenarioReport report =
        comand::daemon::run_scenario(scenario, config, log, run_options);
    if (log != nullptr) std::fclose(log);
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
