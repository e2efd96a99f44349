// Tests of daemon/watchdog.* and daemon/notifier.*: the watchdog is fed only while progress
// advances (a fake counter and a real RtLoop that stalls), and SystemdNotifier speaks the
// sd_notify protocol on a real datagram socket. Windows are counted in watchdog checks, not time.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon/notifier.hpp"
#include "daemon/rt_loop.hpp"
#include "daemon/watchdog.hpp"
#include "tests/support/paths.hpp"

namespace comand::daemon {
namespace {

using Kind = RecordingNotifier::Kind;
using std::chrono::microseconds;
using std::chrono::milliseconds;
using Clock = std::chrono::steady_clock;

// Blocks until the feeder has completed at least `n` checks (no time limit: it always gets there).
void wait_for_checks(const WatchdogFeeder& feeder, std::uint64_t n) {
  while (feeder.checks() < n) std::this_thread::sleep_for(milliseconds(1));
}

TEST(WatchdogFeeder, CheckOncePingsOnlyWhenProgressAdvanced) {
  RecordingNotifier notifier;
  std::uint64_t progress = 0;
  WatchdogFeeder feeder(
      notifier, [&] { return progress; }, milliseconds(100));
  EXPECT_EQ(feeder.check_period(), milliseconds(50));
  EXPECT_FALSE(feeder.check_once());  // baseline 0, still 0
  EXPECT_TRUE(feeder.stalled());
  progress = 5;
  EXPECT_TRUE(feeder.check_once());
  EXPECT_FALSE(feeder.stalled());
  EXPECT_FALSE(feeder.check_once());  // no change since the previous check
  EXPECT_FALSE(feeder.check_once());
  progress = 6;
  EXPECT_TRUE(feeder.check_once());
  EXPECT_EQ(feeder.checks(), 5U);
  EXPECT_EQ(feeder.pings(), 2U);
  EXPECT_EQ(notifier.count(Kind::watchdog), 2U);
}

TEST(WatchdogFeeder, PingsWhileAdvancingNoneWhileFrozenAndResumes) {
  RecordingNotifier notifier;
  std::atomic<bool> frozen{false};
  std::atomic<std::uint64_t> counter{0};
  // The fake RT loop advances between any two looks unless frozen.
  WatchdogFeeder feeder(
      notifier, [&] { return frozen.load() ? counter.load() : counter.fetch_add(1) + 1; },
      milliseconds(10));
  feeder.start();

  wait_for_checks(feeder, 10);
  const std::uint64_t checks_a = feeder.checks();
  EXPECT_EQ(feeder.pings(), checks_a);  // every check saw progress
  EXPECT_FALSE(feeder.stalled());

  frozen.store(true);
  wait_for_checks(feeder, feeder.checks() + 2);  // the first check after the freeze may still ping
  const std::uint64_t pings_at_stall = feeder.pings();
  const auto stall_begin = Clock::now();
  const std::uint64_t stall_checks_begin = feeder.checks();
  wait_for_checks(feeder, stall_checks_begin + 20);
  const auto stall_end = Clock::now();
  EXPECT_EQ(feeder.pings(), pings_at_stall) << "pinged while the loop was frozen";
  EXPECT_EQ(notifier.count_between(Kind::watchdog, stall_begin, stall_end), 0U);
  EXPECT_TRUE(feeder.stalled());

  frozen.store(false);
  const std::uint64_t resume_checks = feeder.checks();
  wait_for_checks(feeder, resume_checks + 10);
  feeder.stop();
  EXPECT_GE(feeder.pings(), pings_at_stall + 9);  // all but possibly the first check after resume
  EXPECT_FALSE(feeder.stalled());
  EXPECT_EQ(notifier.count(Kind::watchdog), feeder.pings());
  EXPECT_FALSE(feeder.running());  // stop() joined the thread: no check can follow
  const std::uint64_t after_stop = feeder.checks();
  feeder.stop();  // idempotent
  EXPECT_EQ(feeder.checks(), after_stop);
}

TEST(WatchdogFeeder, StalledRtLoopStopsFeedingTheWatchdog) {
  RecordingNotifier notifier(milliseconds(40));
  std::atomic<bool> stall{false};
  std::atomic<bool> in_stall{false};
  RtOptions o;
  o.priority = 0;
  o.lock_memory = false;
  o.prefault_stack_bytes = 64 * 1024;
  RtLoop loop(o, [&](const RtTick&) {
    while (stall.load()) {  // a hung cycle: e.g. a blocking call that never returns
      in_stall.store(true);
      std::this_thread::sleep_for(milliseconds(1));
    }
    in_stall.store(false);
  });
  ASSERT_TRUE(notifier.watchdog_interval().has_value());
  WatchdogFeeder feeder(
      notifier, [&] { return loop.progress(); }, *notifier.watchdog_interval());
  loop.start();
  feeder.start();

  wait_for_checks(feeder, 10);
  EXPECT_GE(feeder.pings(), 1U);

  stall.store(true);
  while (!in_stall.load()) std::this_thread::sleep_for(milliseconds(1));
  wait_for_checks(feeder, feeder.checks() + 2);
  const std::uint64_t pings_at_stall = feeder.pings();
  const std::uint64_t cycle_at_stall = loop.progress();
  const auto stall_begin = Clock::now();
  wait_for_checks(feeder, feeder.checks() + 10);
  const auto stall_end = Clock::now();
  EXPECT_EQ(loop.progress(), cycle_at_stall);
  EXPECT_EQ(feeder.pings(), pings_at_stall);
  EXPECT_EQ(notifier.count_between(Kind::watchdog, stall_begin, stall_end), 0U);
  EXPECT_TRUE(feeder.stalled());

  stall.store(false);
  while (loop.progress() == cycle_at_stall) std::this_thread::sleep_for(milliseconds(1));
  const std::uint64_t pings_before_resume = feeder.pings();
  wait_for_checks(feeder, feeder.checks() + 10);
  EXPECT_GT(feeder.pings(), pings_before_resume);
  feeder.stop();
  loop.stop();
}

TEST(WatchdogFeeder, RejectsBadArguments) {
  RecordingNotifier notifier;
  EXPECT_THROW(WatchdogFeeder(
                   notifier, [] { return std::uint64_t{0}; }, microseconds(0)),
               std::invalid_argument);
  EXPECT_THROW(WatchdogFeeder(notifier, std::function<std::uint64_t()>{}, milliseconds(10)),
               std::invalid_argument);
}

TEST(RecordingNotifier, RecordsEveryCallInOrder) {
  RecordingNotifier n(microseconds(250000));
  n.ready();
  n.status("standing");
  n.watchdog();
  n.status("walking");
  n.stopping();
  const auto events = n.events();
  ASSERT_EQ(events.size(), 5U);
  EXPECT_EQ(events[0].kind, Kind::ready);
  EXPECT_EQ(events[1].text, "standing");
  EXPECT_EQ(events[2].kind, Kind::watchdog);
  EXPECT_EQ(events[4].kind, Kind::stopping);
  for (std::size_t i = 1; i < events.size(); ++i) EXPECT_GE(events[i].time, events[i - 1].time);
  EXPECT_EQ(n.count(Kind::status), 2U);
  EXPECT_EQ(n.last_status(), "walking");
  EXPECT_EQ(n.watchdog_interval(), microseconds(250000));
}

// A datagram socket standing in for systemd's notify socket.
class NotifySocket {
 public:
  NotifySocket() {
    path_ = (std::filesystem::temp_directory_path() /
             ("comand_notify_" + std::to_string(::getpid()) + ".sock"))
                .string();
    ::unlink(path_.c_str());
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    path_.copy(addr.sun_path, sizeof addr.sun_path - 1);
    ok_ = fd_ >= 0 && ::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0;
  }
  ~NotifySocket() {
    if (fd_ >= 0) ::close(fd_);
    ::unlink(path_.c_str());
  }
  NotifySocket(const NotifySocket&) = delete;
  NotifySocket& operator=(const NotifySocket&) = delete;
  [[nodiscard]] bool ok() const { return ok_; }
  [[nodiscard]] const std::string& path() const { return path_; }
  // The next queued message, or "" when none (sd_notify sends synchronously).
  std::string receive() const {
    char buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
  }

 private:
  std::string path_;
  int fd_ = -1;
  bool ok_ = false;
};

TEST(SystemdNotifier, SendsTheNotifyProtocolToNotifySocket) {
  NotifySocket sock;
  ASSERT_TRUE(sock.ok());
  ASSERT_EQ(::setenv("NOTIFY_SOCKET", sock.path().c_str(), 1), 0);
  SystemdNotifier n;
  EXPECT_TRUE(SystemdNotifier::available());
  n.ready();
  EXPECT_EQ(sock.receive(), "READY=1");
  n.status("walking vx=0.2\nsecond line");
  EXPECT_EQ(sock.receive(), "STATUS=walking vx=0.2 second line");
  n.watchdog();
  EXPECT_EQ(sock.receive(), "WATCHDOG=1");
  n.stopping();
  EXPECT_EQ(sock.receive(), "STOPPING=1");
  EXPECT_EQ(sock.receive(), "");
  EXPECT_EQ(n.errors(), 0U);
  ::unsetenv("NOTIFY_SOCKET");
}

TEST(SystemdNotifier, WatchdogIntervalFromEnvironmentForThisProcessOnly) {
  SystemdNotifier n;
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
  EXPECT_FALSE(n.watchdog_interval().has_value());
  ::setenv("WATCHDOG_USEC", "500000", 1);
  ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  EXPECT_EQ(n.watchdog_interval(), microseconds(500000));
  ::setenv("WATCHDOG_PID", std::to_string(::getpid() + 1).c_str(), 1);  // meant for another pid
  EXPECT_FALSE(n.watchdog_interval().has_value());
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
}

TEST(SystemdNotifier, HarmlessWithoutServiceManager) {
  ::unsetenv("NOTIFY_SOCKET");
  SystemdNotifier n;
  EXPECT_FALSE(SystemdNotifier::available());
  n.ready();
  n.status("init");
  n.watchdog();
  n.stopping();
  EXPECT_EQ(n.errors(), 0U);
}

TEST(SystemdNotifier, VanishedSocketIsCountedNotFatal) {
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("comand_notify_missing_" + std::to_string(::getpid()) + ".sock"))
                               .string();
  ::unlink(path.c_str());
  ::setenv("NOTIFY_SOCKET", path.c_str(), 1);
  SystemdNotifier n;
  n.watchdog();
  n.watchdog();
  EXPECT_EQ(n.errors(), 2U);
  ::unsetenv("NOTIFY_SOCKET");
}

// The generated unit files (build tree, from systemd/*.service.in) declare what the notifier and
// the feeder rely on, and systemd-analyze accepts them (ExecStart= replaced by an existing binary).
std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string with_existing_exec(const std::string& unit, const std::string& binary) {
  std::istringstream in(unit);
  std::string out, line;
  while (std::getline(in, line)) {
    for (const char* key : {"ExecStart=", "ExecReload="}) {
      if (line.rfind(key, 0) == 0) {
        const auto space = line.find(' ');
        line = std::string(key) + binary + (space == std::string::npos ? "" : line.substr(space));
      }
    }
    out += line + "\n";
  }
  return out;
}

TEST(SystemdUnits, ComandUnitDeclaresNotifyWatchdogAndRtLimits) {
  const auto unit_path = test::binary_dir() / "systemd" / "comand.service";
  COMAND_REQUIRE_PATH(unit_path);
  const std::string unit = read_text(unit_path);
  for (const char* line :
       {"Type=notify", "NotifyAccess=main", "WatchdogSec=1s", "Restart=on-failure",
        "LimitRTPRIO=95", "LimitMEMLOCK=infinity", "RuntimeDirectory=comand",
        "RuntimeDirectoryMode=0750", "LogsDirectory=comand", "User=comand", "Group=comand",
        "AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK", "ProtectSystem=strict",
        "NoNewPrivileges=yes", "ProtectHome=yes"})
    EXPECT_NE(unit.find(std::string("\n") + line + "\n"), std::string::npos) << line;
  // The daemon schedules only its RT thread; a unit-wide policy would make every thread RT.
  EXPECT_EQ(unit.find("\nCPUSchedulingPolicy="), std::string::npos);
  EXPECT_EQ(unit.find("\nRestrictRealtime=yes"), std::string::npos);
  EXPECT_FALSE(std::regex_search(unit, std::regex("@[A-Z_]+@"))) << "unsubstituted @VAR@";
  // systemctl reload re-reads the gains file through the control socket.
  EXPECT_TRUE(std::regex_search(unit, std::regex("\nExecReload=\\S*/comanctl --socket /run/comand/comand.sock --timeout-ms 10000 gains load \\S*/gains.yaml\n")))
      << unit;
}

TEST(SystemdUnits, SystemdAnalyzeVerifyAcceptsBothUnits) {
  ASSERT_EQ(std::system("command -v systemd-analyze >/dev/null 2>&1"), 0)
      << "systemd-analyze is not installed (scripts/install-deps.sh installs systemd)";
  const auto gen = test::binary_dir() / "systemd";
  COMAND_REQUIRE_PATH(gen / "comand.service");
  const auto dir =
      std::filesystem::temp_directory_path() / ("comand_units_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string exe = "/bin/true";
  for (const char* name : {"comand.service", "coman-sim.service"}) {
    std::ofstream(dir / name) << with_existing_exec(read_text(gen / name), exe);
  }
  const auto log = dir / "verify.log";
  const std::string cmd = "cd " + dir.string() + " && systemd-analyze verify comand.service " +
                          "coman-sim.service >" + log.string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  const std::string output = read_text(log);
  std::filesystem::remove_all(dir);
  EXPECT_EQ(rc, 0) << output;
  EXPECT_EQ(output, "") << output;
}

}  // namespace
}  // namespace comand::daemon
