#pragma once
// Telemetry: the RT loop copies one fixed-size TelemetryRecord per cycle into a lock-free ring
// (publish(), real-time safe); a writer thread formats the records as CSV into a size-rotated file
// set <dir>/<basename>.csv, <basename>.1.csv, ... (docs/telemetry.md describes every column).

#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "daemon/spsc_ring.hpp"

namespace comand::daemon {

inline constexpr std::size_t kTelemetryMaxJoints = 32;
inline constexpr std::size_t kTelemetryRingCapacity = 4096;  // ~4 s at 1 kHz
inline constexpr std::size_t kTelemetryPlanSteps = 4;  // footsteps of the layer-3 plan kept

// One control cycle. Units: s, m, m/s, rad, N·m, µs; positions in the world (odometry) frame of
// the estimator, base_rpy = roll, pitch, yaw of the pelvis (rad, ZYX). Enumerations are stored as
// their underlying integer (the daemon documents the values).
struct TelemetryRecord {
  std::uint64_t cycle = 0;
  double time_s = 0.0;
  std::uint8_t supervisor_state = 0;
  std::uint8_t gait_phase = 0;
  std::uint8_t support = 0;
  std::uint8_t contact_mask = 0;  // bit 0 left foot, bit 1 right foot
  std::uint8_t controller_status = 0;
  std::uint8_t qp_status = 0;
  std::uint16_t qp_iterations = 0;
  std::uint32_t overruns = 0;  // cumulative RT deadline overruns
  float cycle_us = 0.0F;       // execution time of the previous cycle
  float estimator_us = 0.0F;
  float mpc_us = 0.0F;
  float wbc_us = 0.0F;
  float latency_us = 0.0F;  // wake-up lateness of this cycle
  float cmd_vx = 0.0F;      // commanded velocity (m/s, m/s, rad/s)
  float cmd_vy = 0.0F;
  float cmd_wz = 0.0F;
  std::array<float, 3> com{};
  std::array<float, 3> com_vel{};
  std::array<float, 3> com_ref{};
  std::array<float, 3> base_rpy{};
  std::array<float, 3> foot_l{};
  std::array<float, 3> foot_r{};
  std::array<float, 2> next_step{};              // planned next footstep (x, y)
  // Full estimated configuration for replay: base (pelvis) position and orientation (w, x, y, z).
  std::array<float, 3> base_pos{};
  std::array<float, 4> base_quat{1.0F, 0.0F, 0.0F, 0.0F};
  std::array<float, 2> foot_yaw{};  // left, right sole yaw, rad (world z)
  // Contact forces of the whole-body QP per foot (world, N) and their centres of pressure (world
  // x, y, m; on the sole plane). Zero for a swing foot.
  std::array<float, 3> force_l{};
  std::array<float, 3> force_r{};
  std::array<float, 2> cop_l{};
  std::array<float, 2> cop_r{};
  std::array<float, 3> swing_ref{};  // layer-2 swing foot reference position, m, world
  std::uint8_t plan_steps = 0;       // valid entries of plan (the next steps of layer 3)
  std::array<float, 3 * kTelemetryPlanSteps> plan{};  // x, y (m), heading (rad) per planned step
  // Simulator ground truth (backend inproc_sim only; truth_valid = 0 otherwise): base pose, CoM.
  std::uint8_t truth_valid = 0;
  std::array<float, 3> truth_base_pos{};
  std::array<float, 4> truth_base_quat{1.0F, 0.0F, 0.0F, 0.0F};
  std::array<float, 3> truth_com{};
  std::uint8_t num_joints = 0;                   // valid entries of q, qd, tau
  std::array<float, kTelemetryMaxJoints> q{};    // rad
  std::array<float, kTelemetryMaxJoints> qd{};   // rad/s
  std::array<float, kTelemetryMaxJoints> tau{};  // commanded torque, N·m
  std::array<float, kTelemetryMaxJoints> truth_q{};  // simulator joint positions, rad
};
static_assert(std::is_trivially_copyable_v<TelemetryRecord>,
              "TelemetryRecord is copied through a lock-free ring");
static_assert(std::is_standard_layout_v<TelemetryRecord>);

struct TelemetryOptions {
  std::filesystem::path directory;  // created if missing
  std::string basename = "comand";  // file names <basename>.csv, <basename>.<i>.csv
  std::size_t max_file_bytes = std::size_t{64} << 20;  // rotate before a file would exceed this
  int max_files = 5;   // files kept, the current one included; older ones are deleted
  int decimation = 1;  // write every n-th published record
  // One name per joint column; when empty the first record's num_joints sizes the columns
  // (named j0, j1, ...). Records with fewer joints leave "nan" in the missing columns.
  std::vector<std::string> joint_names;
  std::chrono::milliseconds flush_interval{500};  // the file is flushed at least this often
  // Written into every file's sidecar <file>.meta.json (with the wall-clock start of the run and
  // the units and enum legends of the columns). Empty: one is made at construction.
  std::string run_id;
  // false (the daemon): a writer thread drains the ring. true (lockstep tools such as
  // coman-scenario --log, which run faster than real time and must not drop records): no thread,
  // publish() formats and writes the record on the calling thread — then not real-time safe.
  bool inline_writes = false;
};

struct TelemetryStats {
  std::uint64_t published = 0;  // publish() calls
  std::uint64_t decimated = 0;  // skipped by decimation
  std::uint64_t dropped = 0;    // lost because the ring was full
  std::uint64_t written = 0;    // rows written to a file
  std::uint64_t files_rotated = 0;
  std::uint64_t write_errors = 0;  // failed writes/flushes/opens (rows lost with them)
  std::filesystem::path current_file;
};

// Column names of the CSV header, in order (q_/qd_/tau_/truth_q_ columns for each joint name).
[[nodiscard]] std::vector<std::string> telemetry_columns(std::span<const std::string> joint_names);
// Unit of a column ("s", "m", "rad", "N", "enum", "count", ... ; "" for none), from its name.
[[nodiscard]] std::string telemetry_unit(const std::string& column);
// A run id: 16 hex digits from the kernel's random source and the wall clock.
[[nodiscard]] std::string make_run_id();
// The sidecar of a log file: run id, wall-clock start, joint names, every column with its unit,
// and the legend (value -> name) of every enumeration column, as JSON text.
[[nodiscard]] std::string telemetry_metadata_json(std::span<const std::string> joint_names,
                                                  const std::string& run_id,
                                                  std::int64_t start_unix_ns, int file_index);

class TelemetryWriter {
 public:
  // Validates the options and checks that the directory can be created and written. Throws
  // std::invalid_argument naming the option and value, std::runtime_error naming the directory.
  // Nothing is written (and no file rotated) until start().
  explicit TelemetryWriter(TelemetryOptions options);
  ~TelemetryWriter();  // stop()
  TelemetryWriter(const TelemetryWriter&) = delete;
  TelemetryWriter& operator=(const TelemetryWriter&) = delete;

  // RT side, one producer thread only: copies the record into the ring. Lock-free, no allocation,
  // never blocks. False when the record was dropped (ring full, counted). A record skipped by
  // decimation returns true. With inline_writes: writes the row at once (after start(), before
  // stop(); not real-time safe); false when it was not written (not started, or a write error).
  bool publish(const TelemetryRecord& record) noexcept;

  // Starts the writer thread (inline_writes: only opens the file): an existing non-empty
  // <basename>.csv from an earlier run is rotated away first, so a restart keeps the previous log.
  // Throws std::logic_error when called twice.
  void start();
  // Writes what is still queued, flushes, closes the file and joins. Idempotent.
  void stop();

  [[nodiscard]] TelemetryStats stats() const;
  [[nodiscard]] const TelemetryOptions& options() const noexcept { return options_; }
  [[nodiscard]] std::filesystem::path file_path(int index) const;  // 0 = current file
  [[nodiscard]] std::filesystem::path meta_path(int index) const;  // its sidecar (.meta.json)

 private:
  struct Entry {
    TelemetryRecord record;
    std::uint64_t dropped_before;  // cumulative drops when this record was published
  };
  using Ring = SpscRing<Entry, kTelemetryRingCapacity>;
  class Sink;

  void run();
  bool write_inline(const TelemetryRecord& record) noexcept;

  TelemetryOptions options_;
  std::unique_ptr<Ring> ring_;  // ~2 MB, allocated once in the constructor (not with inline_writes)
  std::unique_ptr<Entry> inline_entry_;  // inline_writes: the row being written
  std::unique_ptr<Sink> sink_;
  std::thread thread_;
  std::atomic<bool> stop_requested_{false};
  bool started_ = false;
  bool stopped_ = false;
  std::uint64_t publish_calls_ = 0;  // producer-only
  std::int64_t start_unix_ns_ = 0;   // wall clock at construction (the sidecar's run start)
  std::atomic<std::uint64_t> published_{0};
  std::atomic<std::uint64_t> decimated_{0};
  std::atomic<std::uint64_t> dropped_{0};
  std::atomic<std::uint64_t> written_{0};
  std::atomic<std::uint64_t> files_rotated_{0};
  std::atomic<std::uint64_t> write_errors_{0};
};

}  // namespace comand::daemon
