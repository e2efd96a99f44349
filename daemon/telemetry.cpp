#include "daemon/telemetry.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string_view>
#include <system_error>
#include <ctime>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "control/controller.hpp"
#include "control/gait_generator.hpp"
#include "control/qp/qp_solver.hpp"
#include "daemon/supervisor.hpp"

namespace comand::daemon {

namespace {

constexpr std::size_t kMinFileBytes = 4096;
constexpr std::size_t kLineBytes = 16384;  // a full row is < 4 kB (32 joints)
constexpr std::size_t kStdioBufferBytes = std::size_t{256} * 1024;
constexpr auto kIdleSleep = std::chrono::milliseconds(2);

constexpr std::array<std::string_view, 11> kHeadColumns = {"cycle",
                                                           "time_s",
                                                           "supervisor_state",
                                                           "gait_phase",
                                                           "support",
                                                           "contact_mask",
                                                           "controller_status",
                                                           "qp_status",
                                                           "qp_iterations",
                                                           "overruns",
                                                           "dropped"};
constexpr std::array<std::string_view, 8> kScalarFloatColumns = {
    "cycle_us", "estimator_us", "mpc_us", "wbc_us", "latency_us", "cmd_vx", "cmd_vy", "cmd_wz"};

// Appends CSV fields to a fixed buffer; never allocates.
class LineBuilder {
 public:
  explicit LineBuilder(std::span<char> buffer)
      : begin_(buffer.data()), end_(begin_ + buffer.size()) {}
  void clear() noexcept {
    pos_ = begin_;
    first_ = true;
  }
  template <class V>
  void field(V value) noexcept {
    separator();
    const auto result = std::to_chars(pos_, end_, value);
    if (result.ec == std::errc{}) pos_ = result.ptr;
  }
  void text(std::string_view s) noexcept {
    separator();
    const std::size_t n = std::min(s.size(), static_cast<std::size_t>(end_ - pos_));
    std::memcpy(pos_, s.data(), n);
    pos_ += n;
  }
  void end_line() noexcept {
    if (pos_ < end_) *pos_++ = '\n';
  }
  [[nodiscard]] std::string_view view() const noexcept {
    return {begin_, static_cast<std::size_t>(pos_ - begin_)};
  }

 private:
  void separator() noexcept {
    if (!first_ && pos_ < end_) *pos_++ = ',';
    first_ = false;
  }
  char* begin_;
  char* end_;
  char* pos_ = begin_;
  bool first_ = true;
};

void validate(const TelemetryOptions& o) {
  auto bad = [](const std::string& key, const std::string& value, const std::string& expected) {
    throw std::invalid_argument("telemetry option '" + key + "' = '" + value + "': expected " +
                                expected);
  };
  if (o.directory.empty()) bad("directory", "", "a directory path");
  if (o.basename.empty() || o.basename.find('/') != std::string::npos)
    bad("basename", o.basename, "a non-empty file name without '/'");
  if (o.max_file_bytes < kMinFileBytes) {
    bad("max_file_bytes", std::to_string(o.max_file_bytes),
        "at least " + std::to_string(kMinFileBytes));
  }
  if (o.max_files < 1) bad("max_files", std::to_string(o.max_files), "at least 1");
  if (o.decimation < 1) bad("decimation", std::to_string(o.decimation), "at least 1");
  if (o.flush_interval.count() <= 0)
    bad("flush_interval", std::to_string(o.flush_interval.count()) + " ms", "a positive duration");
  if (o.joint_names.size() > kTelemetryMaxJoints) {
    bad("joint_names", std::to_string(o.joint_names.size()) + " names",
        "at most " + std::to_string(kTelemetryMaxJoints));
  }
  for (std::size_t i = 0; i < o.joint_names.size(); ++i) {
    const std::string& n = o.joint_names[i];
    if (n.empty() || n.find_first_of(",\"\n\r ") != std::string::npos) {
      bad("joint_names[" + std::to_string(i) + "]", n,
          "a non-empty name without commas, quotes, spaces or line breaks");
    }
  }
}

}  // namespace

std::vector<std::string> telemetry_columns(std::span<const std::string> joint_names) {
  std::vector<std::string> cols(kHeadColumns.begin(), kHeadColumns.end());
  cols.insert(cols.end(), kScalarFloatColumns.begin(), kScalarFloatColumns.end());
  const auto vec3 = [&cols](std::string_view base, std::array<std::string_view, 3> axes) {
    for (auto a : axes) cols.push_back(std::string(base) + "_" + std::string(a));
  };
  vec3("com", {"x", "y", "z"});
  vec3("com_vel", {"x", "y", "z"});
  vec3("com_ref", {"x", "y", "z"});
  cols.insert(cols.end(), {"base_roll", "base_pitch", "base_yaw"});
  vec3("foot_l", {"x", "y", "z"});
  vec3("foot_r", {"x", "y", "z"});
  cols.insert(cols.end(), {"next_step_x", "next_step_y"});
  vec3("base", {"x", "y", "z"});
  cols.insert(cols.end(), {"base_qw", "base_qx", "base_qy", "base_qz", "foot_l_yaw", "foot_r_yaw"});
  vec3("force_l", {"x", "y", "z"});
  vec3("force_r", {"x", "y", "z"});
  cols.insert(cols.end(), {"cop_l_x", "cop_l_y", "cop_r_x", "cop_r_y"});
  vec3("swing_ref", {"x", "y", "z"});
  cols.emplace_back("plan_steps");
  for (std::size_t i = 1; i <= kTelemetryPlanSteps; ++i) {
    const std::string p = "plan" + std::to_string(i) + "_";
    cols.insert(cols.end(), {p + "x", p + "y", p + "yaw"});
  }
  cols.emplace_back("truth_valid");
  vec3("truth_base", {"x", "y", "z"});
  cols.insert(cols.end(), {"truth_base_qw", "truth_base_qx", "truth_base_qy", "truth_base_qz"});
  vec3("truth_com", {"x", "y", "z"});
  cols.emplace_back("num_joints");
  for (const char* prefix : {"q_", "qd_", "tau_", "truth_q_"})
    for (const auto& j : joint_names) cols.push_back(prefix + j);
  return cols;
}

std::string telemetry_unit(const std::string& c) {
  const auto starts = [&c](std::string_view p) { return c.rfind(p, 0) == 0; };
  const auto ends = [&c](std::string_view p) {
    return c.size() >= p.size() && c.compare(c.size() - p.size(), p.size(), p) == 0;
  };
  if (c == "cycle" || c == "overruns" || c == "dropped" || c == "qp_iterations" ||
      c == "num_joints" || c == "plan_steps") {
    return "count";
  }
  if (c == "supervisor_state" || c == "gait_phase" || c == "support" || c == "controller_status" ||
      c == "qp_status") {
    return "enum";
  }
  if (c == "contact_mask") return "bitmask";
  if (c == "truth_valid") return "bool";
  if (c == "time_s") return "s";
  if (ends("_us")) return "us";
  if (c == "cmd_vx" || c == "cmd_vy" || starts("com_vel_")) return "m/s";
  if (c == "cmd_wz") return "rad/s";
  if (starts("qd_")) return "rad/s";
  if (starts("tau_")) return "N*m";
  if (starts("q_") || starts("truth_q_")) return "rad";
  if (starts("force_")) return "N";
  if (ends("_qw") || ends("_qx") || ends("_qy") || ends("_qz")) return "1";
  if (starts("base_roll") || starts("base_pitch") || ends("_yaw")) return "rad";
  return "m";  // positions: com, com_ref, foot, next_step, base, cop, swing_ref, plan, truth
}

std::string make_run_id() {
  std::random_device rd;  // the kernel's random source
  const std::uint64_t r = (static_cast<std::uint64_t>(rd()) << 32) ^ rd() ^
                          static_cast<std::uint64_t>(std::time(nullptr));
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(r));
  return buf;
}

namespace {

template <class E, class F>
nlohmann::json legend(F name) {
  nlohmann::json j = nlohmann::json::object();
  for (unsigned v = 0; v < 64; ++v) {
    const std::string n = name(static_cast<E>(v));
    if (n == "?" || n == "unknown") break;
    j[std::to_string(v)] = n;
  }
  return j;
}

std::string iso8601_utc(std::int64_t unix_ns) {
  const std::time_t t = static_cast<std::time_t>(unix_ns / 1'000'000'000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec,
                static_cast<int>((unix_ns / 1'000'000) % 1000));
  return buf;
}

}  // namespace

std::string telemetry_metadata_json(std::span<const std::string> joint_names,
                                    const std::string& run_id, std::int64_t start_unix_ns,
                                    int file_index) {
  nlohmann::json j;
  j["format"] = "comand telemetry CSV (docs/telemetry.md)";
  j["run_id"] = run_id;
  j["start_unix_s"] = 1e-9 * static_cast<double>(start_unix_ns);
  j["start_utc"] = iso8601_utc(start_unix_ns);
  j["file_index_at_start"] = file_index;
  j["joint_names"] = std::vector<std::string>(joint_names.begin(), joint_names.end());
  nlohmann::json cols = nlohmann::json::array();
  for (const std::string& c : telemetry_columns(joint_names)) {
    cols.push_back({{"name", c}, {"unit", telemetry_unit(c)}});
  }
  j["columns"] = cols;
  nlohmann::json e;
  e["supervisor_state"] = legend<SupervisorState>([](SupervisorState v) { return to_string(v); });
  e["gait_phase"] = legend<control::GaitPhase>([](control::GaitPhase v) { return control::to_string(v); });
  e["support"] = nlohmann::json{{"0", "left"}, {"1", "right"}};
  e["controller_status"] =
      legend<control::ControllerStatus>([](control::ControllerStatus v) { return control::to_string(v); });
  e["qp_status"] = legend<control::qp::QpStatus>([](control::qp::QpStatus v) { return control::qp::to_string(v); });
  e["contact_mask"] = nlohmann::json{{"1", "left foot in contact"}, {"2", "right foot in contact"}};
  j["enums"] = e;
  return j.dump(1) + "\n";
}

// The writer thread's file state: current FILE*, its size, the rotation and error handling.
class TelemetryWriter::Sink {
 public:
  Sink(const TelemetryOptions& options, TelemetryWriter& owner)
      : options_(options),
        owner_(owner),
        line_(kLineBytes),
        stdio_buffer_(kStdioBufferBytes),
        builder_(line_) {
    joint_names_ = options.joint_names;
  }
  ~Sink() { close(); }
  Sink(const Sink&) = delete;
  Sink& operator=(const Sink&) = delete;

  void open_initial() {
    std::error_code ec;
    const auto path = owner_.file_path(0);
    if (std::filesystem::exists(path, ec) && std::filesystem::file_size(path, ec) > 0 && !ec)
      rotate_files();
    open_new();
  }

  void write(const Entry& e) {
    if (!columns_known_) {
      if (joint_names_.empty()) {
        for (std::size_t i = 0; i < std::min<std::size_t>(e.record.num_joints, kTelemetryMaxJoints);
             ++i)
          joint_names_.push_back(std::string(1, 'j').append(std::to_string(i)));
      }
      header_ = join(telemetry_columns(joint_names_));
      columns_known_ = true;
    }
    format(e);
    const std::string_view row = builder_.view();
    if (file_ != nullptr && header_written_ && bytes_ + row.size() > options_.max_file_bytes) {
      close();
      rotate_files();
      owner_.files_rotated_.fetch_add(1, std::memory_order_relaxed);
      open_new();
    }
    if (file_ == nullptr) return;  // open failed (counted); the row is lost
    if (!header_written_) {
      if (!put(header_)) return;
      header_written_ = true;
      write_meta();
    }
    if (put(row)) owner_.written_.fetch_add(1, std::memory_order_relaxed);
  }

  void flush() {
    if (file_ == nullptr) return;
    if (std::fflush(file_) != 0) {
      error("flush", errno);
      std::clearerr(file_);
    }
  }

  void close() {
    if (file_ == nullptr) return;
    flush();
    if (std::fclose(file_) != 0) error("close", errno);
    file_ = nullptr;
  }

  void retry_open_if_closed() {
    if (file_ == nullptr) open_new();
  }

 private:
  static std::string join(const std::vector<std::string>& cols) {
    std::string s;
    for (std::size_t i = 0; i < cols.size(); ++i) {
      if (i != 0) s += ',';
      s += cols[i];
    }
    s += '\n';
    return s;
  }

  void format(const Entry& e) {
    const TelemetryRecord& r = e.record;
    auto& b = builder_;
    b.clear();
    b.field(r.cycle);
    b.field(r.time_s);
    for (unsigned v : {unsigned{r.supervisor_state}, unsigned{r.gait_phase}, unsigned{r.support},
                       unsigned{r.contact_mask}, unsigned{r.controller_status},
                       unsigned{r.qp_status}, unsigned{r.qp_iterations}})
      b.field(v);
    b.field(r.overruns);
    b.field(e.dropped_before);
    for (float v : {r.cycle_us, r.estimator_us, r.mpc_us, r.wbc_us, r.latency_us, r.cmd_vx,
                    r.cmd_vy, r.cmd_wz})
      b.field(v);
    for (const auto* a : {&r.com, &r.com_vel, &r.com_ref, &r.base_rpy, &r.foot_l, &r.foot_r})
      for (float v : *a) b.field(v);
    for (float v : r.next_step) b.field(v);
    for (float v : r.base_pos) b.field(v);
    for (float v : r.base_quat) b.field(v);
    for (float v : r.foot_yaw) b.field(v);
    for (const auto* a : {&r.force_l, &r.force_r, &r.swing_ref}) {
      if (a == &r.swing_ref) {
        for (float v : r.cop_l) b.field(v);
        for (float v : r.cop_r) b.field(v);
      }
      for (float v : *a) b.field(v);
    }
    b.field(unsigned{r.plan_steps});
    for (std::size_t i = 0; i < r.plan.size(); ++i) {
      if (i / 3 < r.plan_steps) {
        b.field(r.plan[i]);
      } else {
        b.text("nan");
      }
    }
    b.field(unsigned{r.truth_valid});
    for (const auto* a : {&r.truth_base_pos, &r.truth_com}) {
      if (a == &r.truth_com) {
        for (float v : r.truth_base_quat) {
          if (r.truth_valid != 0) {
            b.field(v);
          } else {
            b.text("nan");
          }
        }
      }
      for (float v : *a) {
        if (r.truth_valid != 0) {
          b.field(v);
        } else {
          b.text("nan");
        }
      }
    }
    b.field(unsigned{r.num_joints});
    const std::size_t n = joint_names_.size();
    const std::size_t valid = std::min<std::size_t>(r.num_joints, kTelemetryMaxJoints);
    for (const auto* a : {&r.q, &r.qd, &r.tau, &r.truth_q}) {
      const bool ok = a != &r.truth_q || r.truth_valid != 0;
      for (std::size_t i = 0; i < n; ++i) {
        if (i < valid && ok) {
          b.field((*a)[i]);
        } else {
          b.text("nan");
        }
      }
    }
    b.end_line();
  }

  bool put(std::string_view s) {
    if (std::fwrite(s.data(), 1, s.size(), file_) != s.size()) {
      error("write", errno);
      std::clearerr(file_);
      return false;
    }
    bytes_ += s.size();
    return true;
  }

  void rotate_files() {
    std::error_code ec;
    const int n = options_.max_files;
    std::filesystem::remove(owner_.file_path(n - 1), ec);
    std::filesystem::remove(owner_.meta_path(n - 1), ec);
    for (int i = n - 2; i >= 0; --i) {
      const auto meta = owner_.meta_path(i);
      if (std::filesystem::exists(meta, ec)) {
        std::filesystem::rename(meta, owner_.meta_path(i + 1), ec);
        if (ec) error("rename " + meta.string(), ec.value());
      }
      const auto from = owner_.file_path(i);
      if (!std::filesystem::exists(from, ec)) continue;
      std::filesystem::rename(from, owner_.file_path(i + 1), ec);
      if (ec) error("rename " + from.string(), ec.value());
    }
  }

  // The sidecar of the current file (written with its header, so it names the same columns).
  void write_meta() {
    const auto path = owner_.meta_path(0);
    std::ofstream f(path, std::ios::trunc);
    f << telemetry_metadata_json(joint_names_, options_.run_id, owner_.start_unix_ns_, files_opened_);
    if (!f.flush()) error("write " + path.string(), errno);
    ++files_opened_;
  }
  int files_opened_ = 0;

  void open_new() {
    const auto path = owner_.file_path(0);
    file_ = std::fopen(path.c_str(), "w");
    bytes_ = 0;
    header_written_ = false;
    if (file_ == nullptr) {
      error("open", errno);
      return;
    }
    std::setvbuf(file_, stdio_buffer_.data(), _IOFBF, stdio_buffer_.size());
  }

  void error(const std::string& what, int err) {
    owner_.write_errors_.fetch_add(1, std::memory_order_relaxed);
    if (error_logged_) return;
    error_logged_ = true;
    spdlog::error("telemetry: {} failed on '{}': {} (further errors are counted, not logged)", what,
                  owner_.file_path(0).string(), std::strerror(err));
  }

  const TelemetryOptions& options_;
  TelemetryWriter& owner_;
  std::vector<char> line_;
  std::vector<char> stdio_buffer_;
  LineBuilder builder_;
  std::vector<std::string> joint_names_;
  std::string header_;
  bool columns_known_ = false;
  std::FILE* file_ = nullptr;
  std::size_t bytes_ = 0;
  bool header_written_ = false;
  bool error_logged_ = false;
};

TelemetryWriter::TelemetryWriter(TelemetryOptions options) : options_(std::move(options)) {
  validate(options_);
  if (options_.run_id.empty()) options_.run_id = make_run_id();
  start_unix_ns_ = std::chrono::duration_cast<std::chrono::nanoseconds>(
                       std::chrono::system_clock::now().time_since_epoch())
                       .count();
  const std::string dir = options_.directory.string();
  std::error_code ec;
  std::filesystem::create_directories(options_.directory, ec);
  if (ec) {
    throw std::runtime_error("telemetry directory '" + dir +
                             "' cannot be created: " + ec.message());
  }
  if (!std::filesystem::is_directory(options_.directory, ec))
    throw std::runtime_error("telemetry directory '" + dir + "' is not a directory");
  const auto probe =
      options_.directory / ("." + options_.basename + ".probe-" + std::to_string(::getpid()));
  std::FILE* f = std::fopen(probe.c_str(), "w");
  if (f == nullptr) {
    throw std::runtime_error("telemetry directory '" + dir +
                             "' is not writable: " + std::strerror(errno));
  }
  const bool ok = std::fputs("probe\n", f) >= 0;
  const bool closed = std::fclose(f) == 0;
  std::filesystem::remove(probe, ec);
  if (!ok || !closed) {
    throw std::runtime_error("telemetry directory '" + dir +
                             "' is not writable: " + std::strerror(errno));
  }
  if (options_.inline_writes) {
    inline_entry_ = std::make_unique<Entry>();
  } else {
    ring_ = std::make_unique<Ring>();
  }
  sink_ = std::make_unique<Sink>(options_, *this);
}

TelemetryWriter::~TelemetryWriter() {
  stop();
  sink_.reset();  // closes a file still open while the counters it updates are alive
}

std::filesystem::path TelemetryWriter::meta_path(int index) const {
  if (index == 0) return options_.directory / (options_.basename + ".meta.json");
  return options_.directory / (options_.basename + "." + std::to_string(index) + ".meta.json");
}

std::filesystem::path TelemetryWriter::file_path(int index) const {
  if (index == 0) return options_.directory / (options_.basename + ".csv");
  return options_.directory / (options_.basename + "." + std::to_string(index) + ".csv");
}

bool TelemetryWriter::publish(const TelemetryRecord& record) noexcept {
  const std::uint64_t n = publish_calls_++;
  published_.store(publish_calls_, std::memory_order_relaxed);
  if (n % static_cast<std::uint64_t>(options_.decimation) != 0) {
    decimated_.fetch_add(1, std::memory_order_relaxed);
    return true;
  }
  if (options_.inline_writes) return write_inline(record);
  const std::uint64_t dropped = dropped_.load(std::memory_order_relaxed);
  const bool pushed = ring_->try_push_with([&](Entry& slot) {
    slot.record = record;
    slot.dropped_before = dropped;
  });
  if (!pushed) dropped_.fetch_add(1, std::memory_order_relaxed);
  return pushed;
}

bool TelemetryWriter::write_inline(const TelemetryRecord& record) noexcept {
  if (!started_ || stopped_) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  const std::uint64_t before = written_.load(std::memory_order_relaxed);
  try {
    inline_entry_->record = record;
    inline_entry_->dropped_before = dropped_.load(std::memory_order_relaxed);
    sink_->write(*inline_entry_);
  } catch (const std::exception&) {
    write_errors_.fetch_add(1, std::memory_order_relaxed);
  }
  return written_.load(std::memory_order_relaxed) != before;
}

void TelemetryWriter::start() {
  if (started_) throw std::logic_error("TelemetryWriter::start() called twice");
  started_ = true;
  sink_->open_initial();
  if (options_.inline_writes) return;
  thread_ = std::thread([this] { run(); });
}

void TelemetryWriter::stop() {
  if (!started_ || stopped_) return;
  stopped_ = true;
  if (options_.inline_writes) {
    sink_->close();
    return;
  }
  stop_requested_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

void TelemetryWriter::run() {
  using Clock = std::chrono::steady_clock;
  auto last_flush = Clock::now();
  auto last_retry = last_flush;
  Entry entry{};
  for (;;) {
    const bool stopping = stop_requested_.load(std::memory_order_acquire);
    bool any = false;
    while (ring_->try_pop(entry)) {
      sink_->write(entry);
      any = true;
    }
    const auto now = Clock::now();
    if (now - last_flush >= options_.flush_interval) {
      sink_->flush();
      last_flush = now;
    }
    if (now - last_retry >= options_.flush_interval) {
      sink_->retry_open_if_closed();
      last_retry = now;
    }
    if (stopping) break;  // the ring was drained after the stop request was seen
    if (!any) std::this_thread::sleep_for(kIdleSleep);
  }
  sink_->close();
}

TelemetryStats TelemetryWriter::stats() const {
  TelemetryStats s;
  s.published = published_.load(std::memory_order_relaxed);
  s.decimated = decimated_.load(std::memory_order_relaxed);
  s.dropped = dropped_.load(std::memory_order_relaxed);
  s.written = written_.load(std::memory_order_relaxed);
  s.files_rotated = files_rotated_.load(std::memory_order_relaxed);
  s.write_errors = write_errors_.load(std::memory_order_relaxed);
  s.current_file = file_path(0);
  return s;
}

}  // namespace comand::daemon
