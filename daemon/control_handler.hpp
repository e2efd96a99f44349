#pragma once
// The control socket's requests (docs/comanctl.md) answered by a Runtime: status, walking
// commands, gains, bus, log level. Runs on the control server's thread.

#include <functional>

#include <nlohmann/json.hpp>

#include "daemon/control_protocol.hpp"
#include "daemon/runtime.hpp"

namespace comand::daemon {

// `extra_status` (optional) adds fields to the status result (e.g. the RT loop's statistics).
[[nodiscard]] RequestHandler make_runtime_handler(Runtime& runtime,
                                                  std::function<nlohmann::json()> extra_status = {});

// The status result object (also printed by comand at exit and used by the tests).
[[nodiscard]] nlohmann::json status_json(const Runtime& runtime);

}  // namespace comand::daemon
