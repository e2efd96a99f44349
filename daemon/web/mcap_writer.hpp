#pragma once
// MCAP export of a recorded run (docs/viewer.md "MCAP"): the live view's channels (/tf,
// /truth/tf, /scene, /comand/state; JSON messages with JSON schemas, the Foxglove schema names) for
// every record of a telemetry log, in an MCAP file (https://mcap.dev/spec, version 0: magic,
// Header, Schema and Channel records, uncompressed Chunks of Message records each followed by its
// MessageIndex records, DataEnd with the data section's CRC-32, a Summary section with the
// schemas, channels, Statistics and a ChunkIndex per chunk, SummaryOffsets, Footer, magic):
// indexed readers (Foxglove, the mcap CLI, @mcap/core's McapIndexedReader) seek by time, stream
// readers read it front to back. Not real-time code.

#include <cstdint>
#include <filesystem>

// runtime.hpp first: control/footstep_mpc.hpp before control/side.hpp (-Wshadow).
#include "daemon/runtime.hpp"
#include "control/robot_description.hpp"
#include "daemon/web/telemetry_log.hpp"

namespace comand::daemon::web {

struct McapExportStats {
  std::uint64_t records = 0;   // log records exported
  std::uint64_t messages = 0;  // MCAP messages written
  std::uint64_t chunks = 0;    // chunks (about 1 MiB of messages each)
  std::uint64_t bytes = 0;     // file size
};

// Writes `log` as seen by the viewer at most `rate_hz` records per second of log time (0: every
// record). Message log and publish times: the sidecar's wall-clock start plus the record's time
// since the log's first record (ns since the Unix epoch; without a sidecar the record time itself).
// Throws std::runtime_error naming the file when it cannot be written, std::invalid_argument for a
// negative rate.
McapExportStats export_mcap(const TelemetryLog& log, const control::Robot& robot,
                            const std::filesystem::path& file, double rate_hz);

}  // namespace comand::daemon::web
