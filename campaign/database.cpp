#include "campaign/database.hpp"

#include <sqlite3.h>
#include <unistd.h>

#include <ctime>
#include <stdexcept>

#ifndef COMAND_GIT_COMMIT
#define COMAND_GIT_COMMIT "unknown"
#endif

namespace comand::campaign {
namespace {

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS runs(
  hash TEXT PRIMARY KEY,
  campaign TEXT NOT NULL,
  run_index INTEGER NOT NULL,
  grp INTEGER NOT NULL,
  axes TEXT NOT NULL,
  status TEXT NOT NULL,
  error TEXT,
  fell INTEGER,
  fall_time_s REAL,
  fall_reason TEXT,
  sim_time_s REAL,
  wall_time_s REAL,
  distance_m REAL,
  velocity_tracking_rmse REAL,
  steps INTEGER,
  max_tilt_deg REAL,
  qp_failures INTEGER,
  report TEXT,
  timings TEXT,
  commit_id TEXT,
  machine TEXT,
  finished_at TEXT,
  slice TEXT);
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
)sql";

constexpr const char* kColumns =
    "hash, campaign, run_index, grp, axes, status, error, fell, fall_time_s, fall_reason, sim_time_s, "
    "wall_time_s, distance_m, velocity_tracking_rmse, steps, max_tilt_deg, qp_failures, report, "
    "timings, commit_id, machine, finished_at, slice";

class Statement {
 public:
  Statement(sqlite3* db, const std::string& sql, const std::filesystem::path& file) : file_(file) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st_, nullptr) != SQLITE_OK)
      throw std::runtime_error(file.string() + ": SQL error: " + sqlite3_errmsg(db) + " in: " + sql);
  }
  ~Statement() { sqlite3_finalize(st_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  void bind(int i, const std::string& s) { sqlite3_bind_text(st_, i, s.c_str(), -1, SQLITE_TRANSIENT); }
  void bind(int i, double v) { sqlite3_bind_double(st_, i, v); }
  void bind(int i, std::int64_t v) { sqlite3_bind_int64(st_, i, v); }
  bool step() {
    const int rc = sqlite3_step(st_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw std::runtime_error(file_.string() + ": SQL error: " + sqlite3_errmsg(sqlite3_db_handle(st_)));
  }
  std::string text(int i) const {
    const unsigned char* t = sqlite3_column_text(st_, i);
    return t == nullptr ? std::string() : reinterpret_cast<const char*>(t);
  }
  double real(int i) const { return sqlite3_column_double(st_, i); }
  std::int64_t integer(int i) const { return sqlite3_column_int64(st_, i); }
  int columns() const { return sqlite3_column_count(st_); }
  std::string name(int i) const { return sqlite3_column_name(st_, i); }

 private:
  sqlite3_stmt* st_ = nullptr;
  std::filesystem::path file_;
};

RunRow read_row(const Statement& s) {
  RunRow r;
  int i = 0;
  r.hash = s.text(i++);
  r.campaign = s.text(i++);
  r.run_index = s.integer(i++);
  r.group = s.integer(i++);
  r.axes = s.text(i++);
  r.status = s.text(i++);
  r.error = s.text(i++);
  r.fell = s.integer(i++) != 0;
  r.fall_time_s = s.real(i++);
  r.fall_reason = s.text(i++);
  r.sim_time_s = s.real(i++);
  r.wall_time_s = s.real(i++);
  r.distance_m = s.real(i++);
  r.velocity_tracking_rmse = s.real(i++);
  r.steps = s.integer(i++);
  r.max_tilt_deg = s.real(i++);
  r.qp_failures = s.integer(i++);
  r.report = s.text(i++);
  r.timings = s.text(i++);
  r.commit = s.text(i++);
  r.machine = s.text(i++);
  r.finished_at = s.text(i++);
  r.slice = s.text(i++);
  return r;
}

}  // namespace

Database::Database(const std::filesystem::path& file) : file_(file) {
  if (sqlite3_open_v2(file.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) != SQLITE_OK) {
    const std::string msg = db_ != nullptr ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    throw std::runtime_error(file.string() + ": cannot open the results database: " + msg);
  }
  sqlite3_busy_timeout(db_, 10000);
  try {
    exec(kSchema);
  } catch (...) {
    sqlite3_close(db_);
    throw;
  }
}

Database::~Database() { sqlite3_close(db_); }

void Database::exec(const std::string& sql) const {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err != nullptr ? err : "unknown error";
    sqlite3_free(err);
    throw std::runtime_error(file_.string() + ": SQL error: " + msg);
  }
}

void Database::set_meta(const std::string& key, const std::string& value) {
  Statement s(db_, "INSERT INTO meta(key, value) VALUES(?1, ?2) ON CONFLICT(key) DO UPDATE SET value = ?2", file_);
  s.bind(1, key);
  s.bind(2, value);
  (void)s.step();
}

std::optional<std::string> Database::meta(const std::string& key) const {
  Statement s(db_, "SELECT value FROM meta WHERE key = ?1", file_);
  s.bind(1, key);
  if (!s.step()) return std::nullopt;
  return s.text(0);
}

std::optional<RunRow> Database::find(const std::string& hash) const {
  Statement s(db_, std::string("SELECT ") + kColumns + " FROM runs WHERE hash = ?1", file_);
  s.bind(1, hash);
  if (!s.step()) return std::nullopt;
  return read_row(s);
}

void Database::insert(const RunRow& r) {
  Statement s(db_, std::string("INSERT OR IGNORE INTO runs(") + kColumns +
                       ") VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, "
                       "?17, ?18, ?19, ?20, ?21, ?22, ?23)",
              file_);
  int i = 1;
  s.bind(i++, r.hash);
  s.bind(i++, r.campaign);
  s.bind(i++, r.run_index);
  s.bind(i++, r.group);
  s.bind(i++, r.axes);
  s.bind(i++, r.status);
  s.bind(i++, r.error);
  s.bind(i++, static_cast<std::int64_t>(r.fell ? 1 : 0));
  s.bind(i++, r.fall_time_s);
  s.bind(i++, r.fall_reason);
  s.bind(i++, r.sim_time_s);
  s.bind(i++, r.wall_time_s);
  s.bind(i++, r.distance_m);
  s.bind(i++, r.velocity_tracking_rmse);
  s.bind(i++, r.steps);
  s.bind(i++, r.max_tilt_deg);
  s.bind(i++, r.qp_failures);
  s.bind(i++, r.report);
  s.bind(i++, r.timings);
  s.bind(i++, r.commit);
  s.bind(i++, r.machine);
  s.bind(i++, r.finished_at);
  s.bind(i++, r.slice);
  (void)s.step();  // autocommit: one transaction per run, so an interruption loses at most the runs in flight
}

std::vector<RunRow> Database::rows() const {
  Statement s(db_, std::string("SELECT ") + kColumns + " FROM runs ORDER BY grp, run_index, hash", file_);
  std::vector<RunRow> out;
  while (s.step()) out.push_back(read_row(s));
  return out;
}

std::size_t Database::count() const {
  Statement s(db_, "SELECT COUNT(*) FROM runs", file_);
  (void)s.step();
  return static_cast<std::size_t>(s.integer(0));
}

std::size_t Database::merge_from(const std::filesystem::path& other) {
  if (!std::filesystem::exists(other)) throw std::runtime_error(other.string() + ": no such database file");
  const std::size_t before = count();
  {
    Statement a(db_, "ATTACH DATABASE ?1 AS shard", file_);
    a.bind(1, other.string());
    (void)a.step();
  }
  try {
    exec("BEGIN");
    exec(std::string("INSERT OR IGNORE INTO runs(") + kColumns + ") SELECT " + kColumns + " FROM shard.runs");
    exec("INSERT OR IGNORE INTO meta(key, value) SELECT key, value FROM shard.meta");
    exec("COMMIT");
  } catch (const std::exception& e) {
    try { exec("ROLLBACK"); } catch (...) {}  // NOLINT(bugprone-empty-catch)
    exec("DETACH DATABASE shard");
    throw std::runtime_error(std::string(e.what()) + " (merging " + other.string() + ")");
  }
  exec("DETACH DATABASE shard");
  return count() - before;
}

Database::Table Database::query(const std::string& sql) const {
  Statement s(db_, sql, file_);
  Table t;
  for (int i = 0; i < s.columns(); ++i) t.columns.push_back(s.name(i));
  while (s.step()) {
    std::vector<std::string> row;
    for (int i = 0; i < s.columns(); ++i) row.push_back(s.text(i));
    t.rows.push_back(std::move(row));
  }
  return t;
}

std::string machine_name() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "unknown";
  return buf;
}

std::string build_commit() { return COMAND_GIT_COMMIT; }

std::string utc_now_iso() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace comand::campaign
