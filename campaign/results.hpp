#pragma once
// Exports and summaries of a campaign database: CSV/JSON with one column per axis, success rates
// per axis value and survivable limits (e.g. the largest push force per direction).

#include <optional>
#include <string>
#include <vector>

#include "campaign/database.hpp"

namespace comand::campaign {

struct ExportOptions {
  bool timings = true;  // false: drop wall_time_s, timings, machine, finished_at, slice (comparable)
};

[[nodiscard]] std::string export_csv(const Database& db, const ExportOptions& o = {});
[[nodiscard]] std::string export_json(const Database& db, const ExportOptions& o = {});

// Axis names in campaign order (meta "axes"), or the union found in the rows.
[[nodiscard]] std::vector<std::string> axis_names(const Database& db);

struct LimitRow {
  std::vector<std::pair<std::string, std::string>> group;  // values of the `by` axes
  std::optional<double> limit;        // largest survived value below the first fall; nullopt: none survived
  std::optional<double> first_fall;   // smallest value that fell; nullopt: none fell (limit >= tested range)
  std::size_t runs = 0;
};

// Groups the successful-status rows by `by` (default: push.direction_deg if present, else every
// axis but `axis`) and computes the survivable limit on `axis` per group.
[[nodiscard]] std::vector<LimitRow> limits(const Database& db, const std::string& axis,
                                           std::vector<std::string> by = {});

// Markdown: success rate per axis value, and limits when a limit axis is known (meta bisect_axis,
// `limit_axis`, or push.force_n if it is an axis).
[[nodiscard]] std::string summary_markdown(const Database& db, std::string limit_axis = {},
                                           const std::vector<std::string>& by = {});

}  // namespace comand::campaign
