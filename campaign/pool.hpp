#pragma once
// Runs a campaign (or one slice of it) in a pool of worker processes: each run is executed by
// daemon::run_scenario in a forked child, which sends its report back through a pipe; the parent
// stores one row per run. Runs already in the database (same hash) are not redone.

#include <cstddef>
#include <string>

#include "campaign/campaign.hpp"
#include "campaign/database.hpp"

namespace comand::campaign {

enum class Progress { automatic, bar, lines, none };  // automatic: bar on a TTY, lines otherwise

struct PoolOptions {
  unsigned jobs = 1;
  std::size_t slice = 0;
  std::size_t slice_count = 1;
  std::size_t max_runs = 0;      // stop after this many new runs (0: no limit)
  Progress progress = Progress::automatic;
  std::string worker_log_level = "off";  // spdlog level inside the workers
};

struct PoolResult {
  std::size_t ran = 0;       // executed now
  std::size_t skipped = 0;   // already in the database
  std::size_t fell = 0;      // of the executed ones
  std::size_t errors = 0;    // of the executed ones (configuration errors, crashed workers)
  bool interrupted = false;  // SIGINT/SIGTERM: runs in flight were dropped
  bool complete = false;     // every run of the slice is in the database
};

[[nodiscard]] PoolResult run_pool(const Campaign& c, Database& db, const PoolOptions& options);

// "3h04m", "12m05s", "41s".
[[nodiscard]] std::string format_duration(double seconds);

}  // namespace comand::campaign
