// Uses two installed comand libraries: the controller parameter registry (comand::control) and
// the control-socket command table (comand::daemon). Prints what it found.
#include "control/params.hpp"
#include "daemon/control_protocol.hpp"

#include <cstdio>

int main() {
  const auto& specs = comand::control::controller_param_specs();
  const bool has_status = comand::daemon::find_command("status") != nullptr;
  std::printf("params %zu status %s\n", specs.size(), has_status ? "yes" : "no");
  return specs.empty() || !has_status ? 1 : 0;
}
