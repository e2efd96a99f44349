// libFuzzer target: scenario files (sim/scenario.hpp) and the duplicate-key check the daemon
// applies to them (daemon/daemon_config.hpp). Either a scenario or std::runtime_error.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "daemon/daemon_config.hpp"
#include "sim/scenario.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    comand::daemon::reject_duplicate_keys(text, "/fuzz/scenario.yaml");
  } catch (const std::runtime_error&) {
  }
  try {
    (void)comand::sim::parse_scenario(text, "/fuzz/scenario.yaml", "/fuzz");
  } catch (const std::runtime_error& e) {
    if (std::string(e.what()).empty()) std::abort();
  }
  return 0;
}
