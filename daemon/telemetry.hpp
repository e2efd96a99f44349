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
  std::uint8_t num_joints = 0;                   // valid entries of q, qd, tau
  std::array<float, kTelemetryMaxJoints> q{};    // rad
  std::array<float, kTelemetryMaxJoints> qd{};   // rad/s
  std::array<float, kTelemetryMaxJoints> tau{};  // commanded torque, N·m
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

// Column names of the CSV header, in order (q_/qd_/tau_ columns for each joint name).
[[nodiscard]] std::vector<std::string> telemetry_columns(std::span<const std::string> joint_names);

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
  // decimation returns true.
  bool publish(const TelemetryRecord& record) noexcept;

  // Starts the writer thread: an existing non-empty <basename>.csv from an earlier run is rotated
  // away first, so a restart keeps the previous log. Throws std::logic_error when called twice.
  void start();
  // Writes what is still queued, flushes, closes the file and joins. Idempotent.
  void stop();

  [[nodiscard]] TelemetryStats stats() const;
  [[nodiscard]] const TelemetryOptions& options() const noexcept { return options_; }
  [[nodiscard]] std::filesystem::path file_path(int index) const;  // 0 = current file

 private:
  struct Entry {
    TelemetryRecord record;
    std::uint64_t dropped_before;  // cumulative drops when this record was published
  };
  using Ring = SpscRing<Entry, kTelemetryRingCapacity>;
  class Sink;

  void run();

  TelemetryOptions options_;
  std::unique_ptr<Ring> ring_;  // ~2 MB, allocated once in the constructor
  std::unique_ptr<Sink> sink_;
  std::thread thread_;
  std::atomic<bool> stop_requested_{false};
  bool started_ = false;
  bool stopped_ = false;
  std::uint64_t publish_calls_ = 0;  // producer-only
  std::atomic<std::uint64_t> published_{0};
  std::atomic<std::uint64_t> decimated_{0};
  std::atomic<std::uint64_t> dropped_{0};
  std::atomic<std::uint64_t> written_{0};
  std::atomic<std::uint64_t> files_rotated_{0};
  std::atomic<std::uint64_t> write_errors_{0};
};

}  // namespace comand::daemon
