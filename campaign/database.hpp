#pragma once
// Campaign results in SQLite (docs/campaigns.md "Database"): table `runs`, one row per finished run
// keyed by the run hash, and table `meta` (campaign name, axis order, bisection axis). Not thread
// safe; one Database per process.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

struct sqlite3;

namespace comand::campaign {

struct RunRow {
  std::string hash;
  std::string campaign;
  std::int64_t run_index = 0;
  std::int64_t group = 0;
  std::string axes;      // JSON object, axis name -> value (YAML flow text)
  std::string status;    // "ok" or "error"
  std::string error;     // message when status == "error"
  bool fell = false;
  double fall_time_s = -1.0;
  std::string fall_reason;
  double sim_time_s = 0.0;
  double wall_time_s = 0.0;
  double distance_m = 0.0;
  double velocity_tracking_rmse = 0.0;
  std::int64_t steps = 0;
  double max_tilt_deg = 0.0;
  std::int64_t qp_failures = 0;
  std::string report;    // the scenario report JSON without timings (deterministic)
  std::string timings;   // the report's timing fields as JSON
  std::string commit;
  std::string machine;
  std::string finished_at;  // UTC, ISO 8601
  std::string slice;        // "i/n" of the process that ran it
};

class Database {
 public:
  explicit Database(const std::filesystem::path& file);  // creates the schema if needed
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  void set_meta(const std::string& key, const std::string& value);
  [[nodiscard]] std::optional<std::string> meta(const std::string& key) const;

  [[nodiscard]] std::optional<RunRow> find(const std::string& hash) const;
  void insert(const RunRow& row);  // one transaction; a duplicate hash is ignored
  [[nodiscard]] std::vector<RunRow> rows() const;  // ordered by group, run_index, hash
  [[nodiscard]] std::size_t count() const;

  // Copies every run and meta entry of another database file that this one lacks.
  // Returns the number of runs added.
  std::size_t merge_from(const std::filesystem::path& other);

  // Runs an arbitrary SQL statement; returns the column names and rows as text (NULL -> "").
  struct Table {
    std::vector<std::string> columns;
    std::vector<std::vector<std::string>> rows;
  };
  [[nodiscard]] Table query(const std::string& sql) const;

  [[nodiscard]] const std::filesystem::path& file() const { return file_; }

 private:
  std::filesystem::path file_;
  sqlite3* db_ = nullptr;
  void exec(const std::string& sql) const;
};

// The machine name (gethostname) and the build's commit (CMake definition, "unknown" without git).
[[nodiscard]] std::string machine_name();
[[nodiscard]] std::string build_commit();
[[nodiscard]] std::string utc_now_iso();

}  // namespace comand::campaign
