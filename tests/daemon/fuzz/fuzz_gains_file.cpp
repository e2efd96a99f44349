// libFuzzer target: gains (controller parameter) files as `comanctl gains load` parses them
// (daemon/control_files.hpp). Either std::runtime_error, or pairs of registered names and values
// that pass their parameter's checks; an error message never contains the marker text the seeds
// plant in keys and values.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "control/params.hpp"
#include "daemon/control_files.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    for (const auto& [name, value] : comand::daemon::parse_gains_yaml(text, "/fuzz/gains.yaml")) {
      const comand::control::ParamSpec* spec = comand::control::find_controller_param(name);
      if (spec == nullptr) std::abort();
      comand::control::check_param_value(*spec, value);  // throws ParamError: a bug, aborts below
    }
  } catch (const comand::control::ParamError&) {
    std::abort();
  } catch (const std::runtime_error& e) {
    if (std::string(e.what()).find("SECRET") != std::string::npos) std::abort();
  }
  return 0;
}
