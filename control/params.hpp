#pragma once
// The controller's parameter registry: every tunable field of ControllerConfig (estimator, gait
// generator with its footstep MPC, whole-body QP) under a dotted name ("wbc.w_sigma",
// "gait.com_kp.x", "gait.mpc.weight_com_velocity.y"), with unit, inclusive bounds, kind and a
// one-line doc. Used by the daemon's `comanctl gains` and by controller parameter files
// (YAML, nested maps or dotted keys; docs/parameters.md). Configuration-time code: may allocate
// and throw; nothing here runs in the control cycle.

#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "control/controller.hpp"

namespace comand::control {

enum class ParamKind : std::uint8_t { kReal, kInteger, kBoolean };

[[nodiscard]] const char* to_string(ParamKind kind) noexcept;

struct ParamSpec {
  std::string name;  // dotted: layer.field[.component]
  std::string unit;  // "-" when dimensionless
  double min = 0.0;  // inclusive bounds (booleans: 0, 1)
  double max = 0.0;
  ParamKind kind = ParamKind::kReal;
  std::string doc;
  std::function<double(const ControllerConfig&)> get;
  std::function<void(ControllerConfig&, double)> set;
};

// A parameter request that cannot be honoured (unknown name, out of bounds, wrong kind, or a
// combination the layers refuse). The message names the parameter, the value and what was expected.
class ParamError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Every registered parameter, in a stable order (estimator, gait, gait.mpc, wbc, controller).
[[nodiscard]] const std::vector<ParamSpec>& controller_param_specs();

// nullptr when unknown.
[[nodiscard]] const ParamSpec* find_controller_param(std::string_view name);

// The registered name closest to `name` (edit distance), for "did you mean" messages; "" if none is
// reasonably close.
[[nodiscard]] std::string closest_controller_param(std::string_view name);

// The value of a registered parameter; throws ParamError for an unknown name.
[[nodiscard]] double get_controller_param(const ControllerConfig& config, std::string_view name);

// Validates one value against its spec (finite, bounds, integer/boolean kind); throws ParamError.
void check_param_value(const ParamSpec& spec, double value);

// Validates the whole configuration with every layer's own checks (cross-field conditions
// included); throws ParamError naming the parameter.
void validate(const ControllerConfig& config);

// A copy of `base` with the given parameters changed, all or none: every name and value is checked,
// then the result is validated as a whole. Throws ParamError; `base` is never modified.
[[nodiscard]] ControllerConfig with_controller_params(
    const ControllerConfig& base, const std::vector<std::pair<std::string, double>>& values);

// Formats a value for its kind ("true", "3", "0.001").
[[nodiscard]] std::string format_param_value(const ParamSpec& spec, double value);

// Parameter files. Keys are nested maps following the dotted names, or dotted keys, or a mix:
//   wbc: {w_sigma: 1000}     gait.com_kp.x: 120     gait: {mpc: {horizon: 5}}
// Parameters not in the file keep their value from `base`. Errors (std::runtime_error) name the
// file (`origin`), the key and the value: not YAML, unknown parameter (with a suggestion), wrong
// type, out of bounds, a combination the layers refuse.
[[nodiscard]] ControllerConfig parse_controller_params(const std::string& yaml_text,
                                                       const std::string& origin,
                                                       const ControllerConfig& base);
[[nodiscard]] ControllerConfig load_controller_params(const std::filesystem::path& file,
                                                      const ControllerConfig& base);

// Every registered parameter of `config` as a nested YAML document with one comment per parameter
// (unit, bounds, doc); parse_controller_params() reads it back to the same values.
[[nodiscard]] std::string controller_params_yaml(const ControllerConfig& config);

}  // namespace comand::control
