#include "campaign/results.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "campaign/campaign.hpp"

namespace comand::campaign {
namespace {

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char ch : s) {
    if (ch == '"') out += '"';
    out += ch;
  }
  return out + "\"";
}

nlohmann::ordered_json axes_of(const RunRow& r) {
  try {
    return nlohmann::ordered_json::parse(r.axes);
  } catch (const std::exception&) {
    return nlohmann::ordered_json::object();
  }
}

std::optional<double> numeric(const std::string& s) {
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size()) return v;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

bool survived(const RunRow& r) { return r.status == "ok" && !r.fell; }

// Sorts axis value texts numerically when they all are numbers.
void sort_values(std::vector<std::string>& v) {
  const bool all_numeric = std::all_of(v.begin(), v.end(), [](const std::string& s) { return numeric(s).has_value(); });
  if (all_numeric) std::sort(v.begin(), v.end(), [](const std::string& a, const std::string& b) { return *numeric(a) < *numeric(b); });
  else std::sort(v.begin(), v.end());
}

}  // namespace

std::vector<std::string> axis_names(const Database& db) {
  std::vector<std::string> names;
  if (const auto m = db.meta("axes")) {
    for (const auto& n : nlohmann::json::parse(*m)) names.push_back(n.get<std::string>());
    return names;
  }
  for (const auto& r : db.rows()) {
    const auto ax = axes_of(r);
    for (auto it = ax.begin(); it != ax.end(); ++it)
      if (std::find(names.begin(), names.end(), it.key()) == names.end()) names.push_back(it.key());
  }
  return names;
}

std::string export_csv(const Database& db, const ExportOptions& o) {
  const auto names = axis_names(db);
  std::ostringstream out;
  out << "hash,campaign,group,run_index";
  for (const auto& n : names) out << ',' << csv_field(n);
  out << ",status,error,fell,fall_time_s,fall_reason,sim_time_s,distance_m,velocity_tracking_rmse,steps,"
         "max_tilt_deg,qp_failures,commit";
  if (o.timings) out << ",wall_time_s,machine,finished_at,slice";
  out << '\n';
  for (const auto& r : db.rows()) {
    const auto ax = axes_of(r);
    out << r.hash << ',' << csv_field(r.campaign) << ',' << r.group << ',' << r.run_index;
    for (const auto& n : names) out << ',' << csv_field(ax.contains(n) ? ax[n].get<std::string>() : std::string());
    out << ',' << r.status << ',' << csv_field(r.error) << ',' << (r.fell ? 1 : 0) << ','
        << (r.fall_time_s >= 0 ? number_text(r.fall_time_s) : std::string()) << ',' << r.fall_reason << ','
        << number_text(r.sim_time_s) << ',' << number_text(r.distance_m) << ','
        << number_text(r.velocity_tracking_rmse) << ',' << r.steps << ',' << number_text(r.max_tilt_deg) << ','
        << r.qp_failures << ',' << r.commit;
    if (o.timings) out << ',' << number_text(r.wall_time_s) << ',' << csv_field(r.machine) << ',' << r.finished_at << ',' << r.slice;
    out << '\n';
  }
  return out.str();
}

std::string export_json(const Database& db, const ExportOptions& o) {
  nlohmann::ordered_json all = nlohmann::ordered_json::array();
  for (const auto& r : db.rows()) {
    nlohmann::ordered_json j;
    j["hash"] = r.hash;
    j["campaign"] = r.campaign;
    j["group"] = r.group;
    j["run_index"] = r.run_index;
    j["axes"] = axes_of(r);
    j["status"] = r.status;
    if (!r.error.empty()) j["error"] = r.error;
    j["report"] = r.report.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json::parse(r.report);
    j["commit"] = r.commit;
    if (o.timings) {
      j["wall_time_s"] = r.wall_time_s;
      j["timings"] = r.timings.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json::parse(r.timings);
      j["machine"] = r.machine;
      j["finished_at"] = r.finished_at;
      j["slice"] = r.slice;
    }
    all.push_back(std::move(j));
  }
  return all.dump(2) + "\n";
}

std::vector<LimitRow> limits(const Database& db, const std::string& axis, std::vector<std::string> by) {
  const auto names = axis_names(db);
  if (by.empty()) {
    if (axis != "push.direction_deg" && std::find(names.begin(), names.end(), "push.direction_deg") != names.end())
      by = {"push.direction_deg"};
    else
      for (const auto& n : names)
        if (n != axis) by.push_back(n);
  }
  std::map<std::vector<std::string>, std::vector<std::pair<double, bool>>> groups;
  for (const auto& r : db.rows()) {
    if (r.status != "ok") continue;
    const auto ax = axes_of(r);
    if (!ax.contains(axis)) continue;
    const auto v = numeric(ax[axis].get<std::string>());
    if (!v) continue;
    std::vector<std::string> key;
    for (const auto& b : by) key.push_back(ax.contains(b) ? ax[b].get<std::string>() : std::string());
    groups[key].emplace_back(*v, survived(r));
  }
  std::vector<std::vector<std::string>> keys;
  for (const auto& [k, v] : groups) keys.push_back(k);
  std::sort(keys.begin(), keys.end(), [](const auto& a, const auto& b) {
    for (std::size_t i = 0; i < a.size(); ++i) {
      if (a[i] == b[i]) continue;
      const auto x = numeric(a[i]), y = numeric(b[i]);
      if (x && y) return *x < *y;
      return a[i] < b[i];
    }
    return false;
  });
  std::vector<LimitRow> out;
  for (const auto& k : keys) {
    const auto& runs = groups[k];
    LimitRow l;
    for (std::size_t i = 0; i < by.size(); ++i) l.group.emplace_back(by[i], k[i]);
    l.runs = runs.size();
    for (const auto& [v, ok] : runs)
      if (!ok && (!l.first_fall || v < *l.first_fall)) l.first_fall = v;
    for (const auto& [v, ok] : runs)
      if (ok && (!l.first_fall || v < *l.first_fall) && (!l.limit || v > *l.limit)) l.limit = v;
    out.push_back(std::move(l));
  }
  return out;
}

std::string summary_markdown(const Database& db, std::string limit_axis, const std::vector<std::string>& by) {
  const auto names = axis_names(db);
  const auto rows = db.rows();
  std::ostringstream out;
  std::size_t ok = 0, fell = 0, err = 0;
  for (const auto& r : rows) (r.status != "ok" ? err : r.fell ? fell : ok)++;
  const auto campaign = db.meta("campaign");
  out << "Campaign `" << (campaign ? *campaign : std::string("?")) << "`: " << rows.size() << " runs, " << ok
      << " survived, " << fell << " fell, " << err << " errors.\n\n";
  if (limit_axis.empty()) {
    if (const auto b = db.meta("bisect_axis")) limit_axis = *b;
    else if (std::find(names.begin(), names.end(), "push.force_n") != names.end()) limit_axis = "push.force_n";
  }
  // A bisection's success rates only reflect the search path: its result is the limits table.
  const auto bisect_axis = db.meta("bisect_axis");
  if (!bisect_axis) out << "| axis | value | runs | survived | success rate |\n|---|---|---|---|---|\n";
  for (const auto& n : names) {
    if (bisect_axis) break;
    std::map<std::string, std::pair<std::size_t, std::size_t>> per;
    for (const auto& r : rows) {
      const auto ax = axes_of(r);
      if (!ax.contains(n)) continue;
      auto& c = per[ax[n].get<std::string>()];
      ++c.first;
      if (survived(r)) ++c.second;
    }
    std::vector<std::string> values;
    for (const auto& [v, c] : per) values.push_back(v);
    sort_values(values);
    for (const auto& v : values) {
      const auto [runs, s] = per[v];
      char rate[32];
      std::snprintf(rate, sizeof rate, "%.1f %%", 100.0 * static_cast<double>(s) / static_cast<double>(runs));
      out << "| " << n << " | " << v << " | " << runs << " | " << s << " | " << rate << " |\n";
    }
  }
  if (!limit_axis.empty()) {
    const auto ls = limits(db, limit_axis, by);
    if (!ls.empty()) {
      out << (bisect_axis ? "" : "\n") << "Limits on `" << limit_axis << "` (largest survived value below the smallest that fell):\n\n|";
      for (const auto& [k, v] : ls.front().group) out << ' ' << k << " |";
      out << " limit | first fall | runs |\n|";
      for (std::size_t i = 0; i < ls.front().group.size() + 3; ++i) out << "---|";
      out << '\n';
      for (const auto& l : ls) {
        out << '|';
        for (const auto& [k, v] : l.group) out << ' ' << v << " |";
        out << ' ' << (l.limit ? number_text(*l.limit) : std::string("none survived")) << " | "
            << (l.first_fall ? number_text(*l.first_fall) : std::string("none fell")) << " | " << l.runs << " |\n";
      }
    }
  }
  return out.str();
}

}  // namespace comand::campaign
