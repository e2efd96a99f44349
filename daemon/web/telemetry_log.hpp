#pragma once
// Reading comand's telemetry CSV logs back into TelemetryRecords (docs/telemetry.md), for the
// replay of a recorded run in the live view (coman-view, docs/viewer.md). Not real-time code.

#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "daemon/telemetry.hpp"

namespace comand::daemon::web {

struct TelemetryLog {
  std::vector<std::filesystem::path> files;  // read, oldest first
  std::vector<std::string> joint_names;      // from the header's q_<joint> columns
  std::string run_id;                        // from the sidecar <name>.meta.json ("" without one)
  std::string start_utc;                     // from the sidecar
  double start_unix_s = 0.0;                 // from the sidecar (0 without one)
  std::vector<TelemetryRecord> records;      // time order
  std::size_t skipped_runs = 0;              // earlier runs in the files, not kept
};

// Reads a log. `path` is a CSV file (that file only) or a telemetry directory: then <basename>.csv
// and its rotated predecessors <basename>.N.csv, oldest first, of which the last run is kept (a new
// run starts where `cycle` goes down). Every column of telemetry_columns() must be present; extra
// columns are ignored. Throws std::runtime_error naming the file, the line and the column of bad
// input (missing column, unparsable number, more joints than kTelemetryMaxJoints, no rows).
[[nodiscard]] TelemetryLog read_telemetry_log(const std::filesystem::path& path,
                                              const std::string& basename = "comand");

}  // namespace comand::daemon::web
