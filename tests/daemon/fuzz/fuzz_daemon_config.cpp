// libFuzzer target: the daemon configuration loader on arbitrary YAML. It either returns a
// configuration or throws std::runtime_error (with a message); nothing else may escape or crash.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "daemon/daemon_config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const comand::daemon::DaemonConfig c = comand::daemon::parse_daemon_config(text, "/fuzz/comand.yaml");
    if (c.period_s <= 0.0) std::abort();
  } catch (const std::runtime_error& e) {
    if (std::string(e.what()).empty()) std::abort();
  }
  return 0;
}
