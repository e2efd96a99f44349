#include "campaign/pool.hpp"

#include <poll.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <map>
#include <stdexcept>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "daemon/scenario_runner.hpp"

namespace comand::campaign {
namespace {

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_stop_signal(int /*sig*/) { g_stop = 1; }

struct Worker {
  pid_t pid = -1;
  int fd = -1;
  RunSpec run;
  std::string out;
  std::chrono::steady_clock::time_point start;
};

void write_all(int fd, const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::write(fd, s.data() + off, s.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;
    off += static_cast<std::size_t>(n);
  }
}

// Child side: run, send "ok\n<report without timings><kSeparator><report with timings>" or
// "error\n<msg>".
constexpr const char* kSeparator = "\n\x1e\n";
[[noreturn]] void child_main(const Campaign& c, const RunSpec& run, int fd, const std::string& level) {
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  spdlog::set_level(spdlog::level::from_str(level));
  std::string out;
  try {
    const sim::Scenario s = scenario_of(c, run);
    control::ControllerConfig config = config_of(c, run);
    config.period_s = s.physics.control_period_s;
    daemon::ScenarioRunOptions o;
    o.daemon_config = c.daemon_config;
    const daemon::ScenarioReport r = daemon::run_scenario(s, config, nullptr, o);
    out = "ok\n" + daemon::to_json(r, false) + kSeparator + daemon::to_json(r, true);
  } catch (const std::exception& e) {
    out = std::string("error\n") + e.what();
  }
  write_all(fd, out);
  ::close(fd);
  std::fflush(nullptr);
  ::_exit(0);
}

std::string axes_json(const RunSpec& run) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const auto& [k, v] : run.axes) j[k] = v;
  return j.dump();
}

RunRow make_row(const Campaign& c, const Worker& w, int status, const PoolOptions& o) {
  RunRow row;
  row.hash = w.run.hash;
  row.campaign = c.name;
  row.run_index = static_cast<std::int64_t>(w.run.index);
  row.group = static_cast<std::int64_t>(w.run.group);
  row.axes = axes_json(w.run);
  row.commit = build_commit();
  row.machine = machine_name();
  row.finished_at = utc_now_iso();
  row.slice = std::to_string(o.slice) + "/" + std::to_string(o.slice_count);
  row.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - w.start).count();
  if (w.out.rfind("ok\n", 0) == 0) {
    const std::size_t sep = w.out.find(kSeparator, 3);
    const std::string det = w.out.substr(3, sep == std::string::npos ? std::string::npos : sep - 3);
    const std::string full = sep == std::string::npos ? std::string() : w.out.substr(sep + 3);
    try {
      const auto j = nlohmann::json::parse(det);
      row.status = "ok";
      row.report = det;
      row.fell = j.value("fell", false);
      row.fall_time_s = j.contains("fall_time_s") && j["fall_time_s"].is_number() ? j["fall_time_s"].get<double>() : -1.0;
      row.fall_reason = j.value("fall_reason", std::string());
      row.sim_time_s = j.value("sim_time_s", 0.0);
      row.distance_m = j.value("distance_m", 0.0);
      row.velocity_tracking_rmse = j.value("velocity_tracking_rmse", 0.0);
      row.steps = j.value("steps", std::int64_t{0});
      row.max_tilt_deg = j.value("max_tilt_deg", 0.0);
      row.qp_failures = j.value("qp_failures", std::int64_t{0});
      const auto f = nlohmann::json::parse(full);
      nlohmann::json t = nlohmann::json::object();
      if (f.contains("wall_time_s")) t["wall_time_s"] = f["wall_time_s"];
      if (f.contains("timing_us")) t["timing_us"] = f["timing_us"];
      row.timings = t.dump();
    } catch (const std::exception& e) {
      row.status = "error";
      row.error = std::string("unreadable worker report: ") + e.what();
    }
  } else if (w.out.rfind("error\n", 0) == 0) {
    row.status = "error";
    row.error = w.out.substr(6);
  } else {
    row.status = "error";
    if (WIFSIGNALED(status))
      row.error = "worker killed by signal " + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
    else
      row.error = "worker exited with status " + std::to_string(WEXITSTATUS(status)) + " without a report";
  }
  return row;
}

class ProgressPrinter {
 public:
  ProgressPrinter(Progress mode, std::size_t total) : total_(total) {
    if (mode == Progress::automatic) mode = ::isatty(STDERR_FILENO) != 0 ? Progress::bar : Progress::lines;
    mode_ = mode;
    start_ = std::chrono::steady_clock::now();
  }
  void update(const PoolResult& r, const RunRow* row, std::size_t in_flight, bool bisect) {
    if (mode_ == Progress::none) return;
    const std::size_t done = r.ran + r.skipped;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const std::size_t left = total_ > done ? total_ - done : 0;
    std::string eta = "--";
    if (r.ran > 0) eta = format_duration(elapsed / static_cast<double>(r.ran) * static_cast<double>(left));
    const std::string elapsed_text = format_duration(elapsed);
    const std::string of = (bisect ? "<=" : "") + std::to_string(total_);
    if (mode_ == Progress::bar) {
      const int width = 30;
      const double frac = total_ > 0 ? std::min(1.0, static_cast<double>(done) / static_cast<double>(total_)) : 1.0;
      const int fill = static_cast<int>(frac * width);
      std::fprintf(stderr, "\r[%s%s] %zu/%s %3.0f%%  ran %zu skipped %zu fell %zu errors %zu  running %zu  %s  ETA %s   ",
                   std::string(static_cast<std::size_t>(fill), '#').c_str(),
                   std::string(static_cast<std::size_t>(width - fill), '.').c_str(), done, of.c_str(),
                   frac * 100.0, r.ran, r.skipped, r.fell, r.errors, in_flight, elapsed_text.c_str(), eta.c_str());
      std::fflush(stderr);
      bar_drawn_ = true;
    } else if (row != nullptr) {
      const char* what = row->status != "ok" ? "ERROR" : row->fell ? "fell" : "survived";
      std::fprintf(stderr, "coman-campaign: [%zu/%s] %s %s: %s (%.1f s wall) ETA %s\n", done, of.c_str(),
                   row->hash.c_str(), row->axes.c_str(), what, row->wall_time_s, eta.c_str());
    }
  }
  [[nodiscard]] bool redraws() const { return mode_ == Progress::bar; }
  void finish() {
    if (bar_drawn_) std::fprintf(stderr, "\n");
  }

 private:
  Progress mode_ = Progress::lines;
  std::size_t total_;
  std::chrono::steady_clock::time_point start_;
  bool bar_drawn_ = false;
};

}  // namespace

std::string format_duration(double s) {
  if (!(s >= 0)) return "--";
  const auto t = static_cast<long long>(s + 0.5);
  char buf[32];
  if (t >= 3600) std::snprintf(buf, sizeof buf, "%lldh%02lldm", t / 3600, (t % 3600) / 60);
  else if (t >= 60) std::snprintf(buf, sizeof buf, "%lldm%02llds", t / 60, t % 60);
  else std::snprintf(buf, sizeof buf, "%llds", t);
  return buf;
}

PoolResult run_pool(const Campaign& c, Database& db, const PoolOptions& o) {
  Planner planner(c, o.slice, o.slice_count);
  {
    nlohmann::json names = nlohmann::json::array();
    for (const auto& a : c.axes) names.push_back(a.name);
    if (c.mode == Mode::bisect) names.push_back(c.bisect.axis);
    db.set_meta("campaign", c.name);
    db.set_meta("axes", names.dump());
    db.set_meta("mode", c.mode == Mode::grid ? "grid" : c.mode == Mode::random ? "random" : "bisect");
    if (c.mode == Mode::bisect) db.set_meta("bisect_axis", c.bisect.axis);
  }
  PoolResult result;
  ProgressPrinter progress(o.progress, planner.expected_total());
  g_stop = 0;
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  struct sigaction old_int {}, old_term {};
  sigaction(SIGINT, &sa, &old_int);
  sigaction(SIGTERM, &sa, &old_term);
  std::map<int, Worker> workers;  // by pipe fd
  const unsigned jobs = o.jobs == 0 ? 1 : o.jobs;
  bool limit_reached = false;
  std::fflush(nullptr);

  auto launch = [&](RunSpec run) {
    int fds[2];
    if (::pipe(fds) != 0) throw std::runtime_error(std::string("pipe: ") + std::strerror(errno));
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
    if (pid == 0) {
      ::close(fds[0]);
      for (const auto& [fd, w] : workers) ::close(fd);
      child_main(c, run, fds[1], o.worker_log_level);
    }
    ::close(fds[1]);
    Worker w;
    w.pid = pid;
    w.fd = fds[0];
    w.run = std::move(run);
    w.start = std::chrono::steady_clock::now();
    workers.emplace(w.fd, std::move(w));
  };

  while (!g_stop) {
    // Dispatch: finished runs are answered from the database, the rest go to free workers.
    while (!g_stop && workers.size() < jobs && !limit_reached) {
      std::optional<RunSpec> run = planner.next();
      if (!run) break;
      if (const auto row = db.find(run->hash)) {
        ++result.skipped;
        planner.report(*run, row->status == "ok" && !row->fell);
        progress.update(result, nullptr, workers.size(), c.mode == Mode::bisect);
        continue;
      }
      if (o.max_runs > 0 && result.ran + workers.size() >= o.max_runs) {
        limit_reached = true;
        break;
      }
      launch(std::move(*run));
    }
    if (workers.empty()) break;
    std::vector<pollfd> pfds;
    for (const auto& [fd, w] : workers) pfds.push_back({fd, POLLIN, 0});
    // The bar is redrawn every second (elapsed time, ETA); lines only when a run finishes.
    const int n = ::poll(pfds.data(), pfds.size(), progress.redraws() ? 1000 : -1);
    if (n == 0) progress.update(result, nullptr, workers.size(), c.mode == Mode::bisect);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(std::string("poll: ") + std::strerror(errno));
    }
    for (const auto& p : pfds) {
      if ((p.revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
      Worker& w = workers.at(p.fd);
      char buf[65536];
      const ssize_t got = ::read(p.fd, buf, sizeof buf);
      if (got > 0) {
        w.out.append(buf, static_cast<std::size_t>(got));
        continue;
      }
      if (got < 0 && errno == EINTR) continue;
      int status = 0;
      while (::waitpid(w.pid, &status, 0) < 0 && errno == EINTR) {}
      ::close(p.fd);
      const bool killed_by_stop = WIFSIGNALED(status) &&
          (WTERMSIG(status) == SIGINT || WTERMSIG(status) == SIGTERM || WTERMSIG(status) == SIGKILL ||
           WTERMSIG(status) == SIGHUP);
      if (killed_by_stop || (g_stop && w.out.empty())) {
        g_stop = 1;  // an interrupted worker is not a result
        workers.erase(p.fd);
        continue;
      }
      const RunRow row = make_row(c, w, status, o);
      db.insert(row);
      ++result.ran;
      if (row.status != "ok") ++result.errors;
      else if (row.fell) ++result.fell;
      planner.report(w.run, row.status == "ok" && !row.fell);
      workers.erase(p.fd);
      progress.update(result, &row, workers.size(), c.mode == Mode::bisect);
    }
  }
  if (g_stop) {
    result.interrupted = true;
    for (auto& [fd, w] : workers) ::kill(w.pid, SIGKILL);
    for (auto& [fd, w] : workers) {
      int status = 0;
      while (::waitpid(w.pid, &status, 0) < 0 && errno == EINTR) {}
      ::close(fd);
    }
    workers.clear();
  }
  progress.finish();
  sigaction(SIGINT, &old_int, nullptr);
  sigaction(SIGTERM, &old_term, nullptr);
  result.complete = !result.interrupted && !limit_reached && planner.finished();
  if (result.complete)
    db.set_meta("slice_done." + std::to_string(o.slice) + "/" + std::to_string(o.slice_count), utc_now_iso());
  return result;
}

}  // namespace comand::campaign
