#pragma once
// The control socket's requests (docs/comanctl.md) answered by a Runtime: status, walking
// commands, gains, bus, log level. Runs on the control server's thread.

#include <atomic>
#include <functional>

#include <nlohmann/json.hpp>

#include "daemon/control_protocol.hpp"
#include "daemon/runtime.hpp"

namespace comand::daemon {

// `extra_status` (optional) adds fields to the status result (e.g. the RT loop's statistics).
[[nodiscard]] RequestHandler make_runtime_handler(Runtime& runtime,
                                                  std::function<nlohmann::json()> extra_status = {});

// The control socket's handler from before the runtime exists until the daemon stops, so that the
// socket (and with it the check that no other daemon uses it) comes first and an estop sent while
// the daemon starts is never lost. Until attach(): estop is latched and answered with state
// "init", status answers {"state": "init", "estop_latched": ...}, every other command is refused
// with wrong_state. attach() installs the real handler and calls `estop` if one was latched; from
// then on every request goes to the real handler. Thread-safe; handler() stays valid while the gate
// lives.
class StartupGate {
 public:
  [[nodiscard]] RequestHandler handler();
  void attach(RequestHandler real, std::function<void()> estop);
  [[nodiscard]] bool estop_latched() const noexcept { return estop_latched_.load(); }

 private:
  nlohmann::json serve(const Request& request);
  std::atomic<bool> estop_latched_{false};
  std::atomic<bool> attached_{false};
  RequestHandler real_;          // written once before attached_ (release)
  std::function<void()> estop_;  // idem
};

// The status result object (also printed by comand at exit and used by the tests).
[[nodiscard]] nlohmann::json status_json(const Runtime& runtime);

}  // namespace comand::daemon
