#pragma once
// Simulation campaigns (docs/campaigns.md): a base scenario plus axes expanded into fully resolved
// runs (grid, seeded random samples, or a bisection on one axis per group of the others). A run is
// keyed by the hash of its resolved scenario YAML, controller parameters and run options, so
// finished runs are found again in the results database (resume, Slurm shards). Configuration-time
// code: allocates and throws std::runtime_error naming the file, key and value.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "control/controller.hpp"
#include "sim/scenario.hpp"

namespace comand::campaign {

// One axis: a name and the key(s) it sets, with either a list of values (grid, random choice) or a
// uniform range (random only). Keys: "push.<field>" (the campaign's generated push), "param.<name>"
// (control/params.hpp registry) or a scenario key path ("terrain.rough.seed", "pushes[0].force_n").
struct Axis {
  std::string name;
  std::vector<std::string> keys;
  std::vector<YAML::Node> values;  // empty for a uniform range
  bool uniform = false;
  double low = 0.0, high = 0.0;
  bool integer = false;  // uniform: draw integers in [low, high]
};

struct PushTemplate {
  double time_s = 4.0;      // start before the phase offset
  double phase = 0.0;       // fraction of one step (gait.mpc.step_duration_s) added to time_s
  double duration_s = 0.3;
  std::string link = "DWYTorso";
  double force_n = 10.0;
  double direction_deg = 0.0;  // horizontal, world frame: 0 = +x (forward), 90 = +y (left)
  std::array<double, 3> offset_m{0.0, 0.0, 0.0};
};

struct Bisection {
  std::string axis;      // the bisected axis (its key must be numeric)
  double low = 0.0;      // assumed survivable end (it is run too)
  double high = 0.0;     // assumed failing end (it is run too)
  double tolerance = 1.0;  // stop when high - low <= tolerance
};

enum class Mode { grid, random, bisect };

struct Campaign {
  std::string name;
  std::filesystem::path source;         // the campaign file
  std::filesystem::path scenario_file;  // base scenario (absolute or relative to the cwd)
  YAML::Node base;                      // base scenario YAML with the campaign's `set` applied
  std::optional<PushTemplate> push;     // a push appended to the scenario's own pushes
  std::filesystem::path params_file;    // controller parameter file, "" = defaults
  control::ControllerConfig base_config;
  std::vector<std::pair<std::string, double>> base_params;  // campaign `params:` overrides
  std::filesystem::path daemon_config;  // "" = the runner's default next to the scenario
  bool direct = false;
  Mode mode = Mode::grid;
  std::vector<Axis> axes;
  std::size_t samples = 0;  // random
  std::uint64_t seed = 1;   // random
  Bisection bisect;
};

// A fully resolved run.
struct RunSpec {
  std::size_t index = 0;  // grid/random: position in the expansion; bisect: step within the group
  std::size_t group = 0;  // bisect: group (combination of the other axes); else == index
  std::vector<std::pair<std::string, std::string>> axes;  // axis name -> value (YAML flow text)
  std::string scenario_yaml;  // resolved scenario, parsed by sim::parse_scenario
  std::string params_yaml;    // resolved controller parameters (control::controller_params_yaml)
  std::string hash;           // 16 hex digits, FNV-1a 64 over the three texts and options
};

[[nodiscard]] Campaign load_campaign(const std::filesystem::path& file);
[[nodiscard]] Campaign parse_campaign(const std::string& yaml_text, const std::string& origin,
                                      const std::filesystem::path& base_dir);

// The resolved run for one assignment of axis values (in axis order). Throws naming the campaign,
// the axis and the value when the scenario or parameter registry refuses it.
[[nodiscard]] RunSpec resolve_run(const Campaign& c,
                                  const std::vector<std::pair<std::string, YAML::Node>>& values);

// Static expansion: grid (first axis slowest) or random samples. Not for bisect campaigns.
[[nodiscard]] std::vector<RunSpec> expand(const Campaign& c);

// The scenario and controller configuration of a resolved run (what the worker executes).
[[nodiscard]] sim::Scenario scenario_of(const Campaign& c, const RunSpec& run);
[[nodiscard]] control::ControllerConfig config_of(const Campaign& c, const RunSpec& run);

[[nodiscard]] std::string fnv1a_hex(const std::string& text);
[[nodiscard]] std::string flow(const YAML::Node& node);  // one-line YAML of a value

// Produces the runs of a campaign, possibly depending on earlier results (bisection). `slice`
// keeps only runs (or bisection groups) with index % count == slice.
class Planner {
 public:
  Planner(const Campaign& c, std::size_t slice = 0, std::size_t slice_count = 1);
  // The next run to execute, or nullopt when none is ready (all remaining ones wait for results,
  // or the plan is finished).
  [[nodiscard]] std::optional<RunSpec> next();
  void report(const RunSpec& run, bool survived);
  [[nodiscard]] bool finished() const;
  // Runs expected in total (bisect: an upper bound from the tolerance).
  [[nodiscard]] std::size_t expected_total() const { return expected_total_; }

 private:
  struct Group {
    std::size_t id = 0;
    std::vector<std::pair<std::string, YAML::Node>> others;  // values of the other axes
    double lo = 0.0, hi = 0.0;
    int stage = 0;  // 0: run low, 1: run high, 2: bisecting, 3: done
    bool waiting = false;
    std::size_t step = 0;
  };
  const Campaign* c_;
  std::vector<RunSpec> static_runs_;
  std::size_t cursor_ = 0;
  std::vector<Group> groups_;
  std::size_t expected_total_ = 0;
  std::size_t outstanding_ = 0;
  std::map<std::string, std::size_t> group_of_hash_;
  [[nodiscard]] RunSpec make_bisect_run(Group& g, double value);
};

// Canonical number text used for axis values ("%.12g").
[[nodiscard]] std::string number_text(double v);

}  // namespace comand::campaign
