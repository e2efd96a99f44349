#pragma once
// Service-manager notifications: READY, STATUS, WATCHDOG, STOPPING. SystemdNotifier speaks the
// sd_notify protocol (libsystemd when built with it); RecordingNotifier keeps the calls for tests.
// None of these is real-time safe: call them from a normal thread (the watchdog feeder, the
// supervisor's status updater), never from the RT cycle.

#include <chrono>
#include <cstddef>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace comand::daemon {

class Notifier {
 public:
  virtual ~Notifier() = default;
  virtual void ready() = 0;                        // READY=1: configured and drives checked
  virtual void status(std::string_view text) = 0;  // STATUS=<text>, e.g. the supervisor state
  virtual void watchdog() = 0;                     // WATCHDOG=1: the RT loop is advancing
  virtual void stopping() = 0;                     // STOPPING=1: orderly shutdown begins
  // The service manager's watchdog timeout (WatchdogSec=), when one is armed for this process.
  [[nodiscard]] virtual std::optional<std::chrono::microseconds> watchdog_interval() const = 0;
};

// Notifies systemd through $NOTIFY_SOCKET. When the process was not started by systemd (the
// variable is unset) every call is a harmless no-op and watchdog_interval() is empty.
class SystemdNotifier final : public Notifier {
 public:
  SystemdNotifier() = default;
  void ready() override;
  void status(std::string_view text) override;
  void watchdog() override;
  void stopping() override;
  [[nodiscard]] std::optional<std::chrono::microseconds> watchdog_interval() const override;
  // True when $NOTIFY_SOCKET is set (running under a service manager).
  [[nodiscard]] static bool available();
  // sd_notify failures seen (a full or vanished socket); logged once.
  [[nodiscard]] std::size_t errors() const;

 private:
  void send(const std::string& message);
  mutable std::mutex mutex_;
  std::size_t errors_ = 0;
};

// Records every call with a steady-clock timestamp. Thread-safe.
class RecordingNotifier final : public Notifier {
 public:
  enum class Kind { ready, status, watchdog, stopping };
  struct Event {
    Kind kind;
    std::string text;  // the STATUS text, else empty
    std::chrono::steady_clock::time_point time;
  };

  explicit RecordingNotifier(std::optional<std::chrono::microseconds> interval = std::nullopt)
      : interval_(interval) {}
  void ready() override { record(Kind::ready, {}); }
  void status(std::string_view text) override { record(Kind::status, text); }
  void watchdog() override { record(Kind::watchdog, {}); }
  void stopping() override { record(Kind::stopping, {}); }
  [[nodiscard]] std::optional<std::chrono::microseconds> watchdog_interval() const override {
    return interval_;
  }

  [[nodiscard]] std::vector<Event> events() const;
  [[nodiscard]] std::size_t count(Kind kind) const;
  // Events of `kind` with from <= time < to.
  [[nodiscard]] std::size_t count_between(Kind kind, std::chrono::steady_clock::time_point from,
                                          std::chrono::steady_clock::time_point to) const;
  [[nodiscard]] std::optional<std::string> last_status() const;

 private:
  void record(Kind kind, std::string_view text);
  std::optional<std::chrono::microseconds> interval_;
  mutable std::mutex mutex_;
  std::vector<Event> events_;
};

}  // namespace comand::daemon
