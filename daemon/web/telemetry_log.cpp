#include "daemon/web/telemetry_log.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <regex>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

namespace comand::daemon::web {

namespace fs = std::filesystem;

namespace {

using Setter = std::function<void(TelemetryRecord&, double)>;

template <typename T>
Setter integer(T TelemetryRecord::*field) {
  return [field](TelemetryRecord& r, double v) { r.*field = static_cast<T>(v); };
}
Setter real(float TelemetryRecord::*field) {
  return [field](TelemetryRecord& r, double v) { r.*field = static_cast<float>(v); };
}
template <std::size_t N>
Setter element(std::array<float, N> TelemetryRecord::*field, std::size_t i) {
  return [field, i](TelemetryRecord& r, double v) { (r.*field)[i] = static_cast<float>(v); };
}

// Every column of the log format (telemetry_columns) with the field it fills; "dropped" is a
// writer counter, not part of the record.
std::map<std::string, Setter> setters(const std::vector<std::string>& joints) {
  std::map<std::string, Setter> s;
  s["cycle"] = {};  // parsed as an integer separately
  s["time_s"] = [](TelemetryRecord& r, double v) { r.time_s = v; };
  s["supervisor_state"] = integer(&TelemetryRecord::supervisor_state);
  s["gait_phase"] = integer(&TelemetryRecord::gait_phase);
  s["support"] = integer(&TelemetryRecord::support);
  s["contact_mask"] = integer(&TelemetryRecord::contact_mask);
  s["controller_status"] = integer(&TelemetryRecord::controller_status);
  s["qp_status"] = integer(&TelemetryRecord::qp_status);
  s["qp_iterations"] = integer(&TelemetryRecord::qp_iterations);
  s["overruns"] = integer(&TelemetryRecord::overruns);
  s["dropped"] = [](TelemetryRecord&, double) {};
  s["cycle_us"] = real(&TelemetryRecord::cycle_us);
  s["estimator_us"] = real(&TelemetryRecord::estimator_us);
  s["mpc_us"] = real(&TelemetryRecord::mpc_us);
  s["wbc_us"] = real(&TelemetryRecord::wbc_us);
  s["latency_us"] = real(&TelemetryRecord::latency_us);
  s["cmd_vx"] = real(&TelemetryRecord::cmd_vx);
  s["cmd_vy"] = real(&TelemetryRecord::cmd_vy);
  s["cmd_wz"] = real(&TelemetryRecord::cmd_wz);
  const auto vec3 = [&s](const std::string& base, std::array<float, 3> TelemetryRecord::*f,
                         std::array<const char*, 3> axes) {
    for (std::size_t i = 0; i < 3; ++i) s[base + "_" + axes[i]] = element(f, i);
  };
  vec3("com", &TelemetryRecord::com, {"x", "y", "z"});
  vec3("com_vel", &TelemetryRecord::com_vel, {"x", "y", "z"});
  vec3("com_ref", &TelemetryRecord::com_ref, {"x", "y", "z"});
  vec3("base", &TelemetryRecord::base_rpy, {"roll", "pitch", "yaw"});
  vec3("foot_l", &TelemetryRecord::foot_l, {"x", "y", "z"});
  vec3("foot_r", &TelemetryRecord::foot_r, {"x", "y", "z"});
  s["next_step_x"] = element(&TelemetryRecord::next_step, 0);
  s["next_step_y"] = element(&TelemetryRecord::next_step, 1);
  vec3("base", &TelemetryRecord::base_pos, {"x", "y", "z"});
  const std::array<const char*, 4> wxyz{"qw", "qx", "qy", "qz"};
  for (std::size_t i = 0; i < 4; ++i) s[std::string("base_") + wxyz[i]] = element(&TelemetryRecord::base_quat, i);
  s["foot_l_yaw"] = element(&TelemetryRecord::foot_yaw, 0);
  s["foot_r_yaw"] = element(&TelemetryRecord::foot_yaw, 1);
  vec3("force_l", &TelemetryRecord::force_l, {"x", "y", "z"});
  vec3("force_r", &TelemetryRecord::force_r, {"x", "y", "z"});
  s["cop_l_x"] = element(&TelemetryRecord::cop_l, 0);
  s["cop_l_y"] = element(&TelemetryRecord::cop_l, 1);
  s["cop_r_x"] = element(&TelemetryRecord::cop_r, 0);
  s["cop_r_y"] = element(&TelemetryRecord::cop_r, 1);
  vec3("swing_ref", &TelemetryRecord::swing_ref, {"x", "y", "z"});
  s["plan_steps"] = integer(&TelemetryRecord::plan_steps);
  for (std::size_t i = 0; i < kTelemetryPlanSteps; ++i) {
    const std::string p = "plan" + std::to_string(i + 1) + "_";
    s[p + "x"] = element(&TelemetryRecord::plan, 3 * i);
    s[p + "y"] = element(&TelemetryRecord::plan, 3 * i + 1);
    s[p + "yaw"] = element(&TelemetryRecord::plan, 3 * i + 2);
  }
  s["truth_valid"] = integer(&TelemetryRecord::truth_valid);
  vec3("truth_base", &TelemetryRecord::truth_base_pos, {"x", "y", "z"});
  for (std::size_t i = 0; i < 4; ++i) {
    s[std::string("truth_base_") + wxyz[i]] = element(&TelemetryRecord::truth_base_quat, i);
  }
  vec3("truth_com", &TelemetryRecord::truth_com, {"x", "y", "z"});
  s["num_joints"] = integer(&TelemetryRecord::num_joints);
  for (std::size_t j = 0; j < joints.size(); ++j) {
    s["q_" + joints[j]] = element(&TelemetryRecord::q, j);
    s["qd_" + joints[j]] = element(&TelemetryRecord::qd, j);
    s["tau_" + joints[j]] = element(&TelemetryRecord::tau, j);
    s["truth_q_" + joints[j]] = element(&TelemetryRecord::truth_q, j);
  }
  return s;
}

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t pos = 0;
  while (true) {
    const std::size_t c = line.find(',', pos);
    out.push_back(line.substr(pos, c == std::string_view::npos ? std::string_view::npos : c - pos));
    if (c == std::string_view::npos) break;
    pos = c + 1;
  }
  return out;
}

struct FileRows {
  std::vector<std::string> joints;
  std::vector<TelemetryRecord> records;
};

FileRows read_file(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("telemetry log '" + file.string() + "': cannot open");
  std::string line;
  if (!std::getline(in, line) || line.empty()) {
    throw std::runtime_error("telemetry log '" + file.string() + "': empty (no header line)");
  }
  const auto header_views = split(line);
  const std::vector<std::string> header(header_views.begin(), header_views.end());
  FileRows out;
  // The joints are the q_<joint> columns (truth_q_ and qd_ start differently).
  for (const std::string& c : header) {
    if (c.rfind("q_", 0) == 0) out.joints.push_back(c.substr(2));
  }
  const auto where = [&file](std::size_t line_no) {
    return "telemetry log '" + file.string() + "', line " + std::to_string(line_no);
  };
  if (out.joints.size() > kTelemetryMaxJoints) {
    throw std::runtime_error(where(1) + ": " + std::to_string(out.joints.size()) + " joints (q_ columns), at most " +
                             std::to_string(kTelemetryMaxJoints) + " are supported");
  }
  const std::map<std::string, Setter> all = setters(out.joints);
  std::vector<const Setter*> by_index(header.size(), nullptr);
  std::size_t cycle_index = header.size();
  for (const auto& [name, setter] : all) {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end()) {
      throw std::runtime_error(where(1) + ": column '" + name +
                               "' missing (not a comand telemetry log? docs/telemetry.md)");
    }
    const auto i = static_cast<std::size_t>(it - header.begin());
    if (name == "cycle") {
      cycle_index = i;
    } else {
      by_index[i] = &setter;
    }
  }
  std::size_t line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    const auto cells = split(line);
    if (cells.size() != header.size()) {
      throw std::runtime_error(where(line_no) + ": " + std::to_string(cells.size()) + " fields, the header has " +
                               std::to_string(header.size()));
    }
    TelemetryRecord r;
    for (std::size_t i = 0; i < cells.size(); ++i) {
      const std::string_view c = cells[i];
      if (i == cycle_index) {
        const auto res = std::from_chars(c.data(), c.data() + c.size(), r.cycle);
        if (res.ec != std::errc{} || res.ptr != c.data() + c.size()) {
          throw std::runtime_error(where(line_no) + ", column 'cycle': not a count: '" + std::string(c) + "'");
        }
        continue;
      }
      if (by_index[i] == nullptr) continue;
      double v = 0.0;
      const auto res = std::from_chars(c.data(), c.data() + c.size(), v);
      if (res.ec != std::errc{} || res.ptr != c.data() + c.size()) {
        throw std::runtime_error(where(line_no) + ", column '" + header[i] + "': not a number: '" +
                                 std::string(c) + "'");
      }
      (*by_index[i])(r, v);
    }
    if (r.num_joints > out.joints.size()) {
      throw std::runtime_error(where(line_no) + ", column 'num_joints': " + std::to_string(r.num_joints) +
                               " but the header has " + std::to_string(out.joints.size()) + " joints");
    }
    // nan marks the plan beyond plan_steps, joints beyond num_joints and the truth without a
    // simulator: back to the defaults.
    for (std::size_t i = r.num_joints; i < kTelemetryMaxJoints; ++i) r.q[i] = r.qd[i] = r.tau[i] = r.truth_q[i] = 0.0F;
    for (std::size_t i = 3U * r.plan_steps; i < r.plan.size(); ++i) r.plan[i] = 0.0F;
    if (r.truth_valid == 0) {
      const TelemetryRecord d;
      r.truth_base_pos = d.truth_base_pos, r.truth_base_quat = d.truth_base_quat;
      r.truth_com = d.truth_com, r.truth_q = d.truth_q;
    }
    out.records.push_back(r);
  }
  return out;
}

void read_sidecar(const fs::path& csv, TelemetryLog& log) {
  fs::path meta = csv;
  meta.replace_extension(".meta.json");
  std::ifstream in(meta);
  if (!in) return;
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    log.run_id = j.value("run_id", "");
    log.start_utc = j.value("start_utc", "");
    log.start_unix_s = j.value("start_unix_s", 0.0);
  } catch (const std::exception& e) {
    throw std::runtime_error("telemetry sidecar '" + meta.string() + "': " + e.what());
  }
}

}  // namespace

TelemetryLog read_telemetry_log(const fs::path& path, const std::string& basename) {
  TelemetryLog log;
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    const std::regex rotated(basename + R"(\.(\d+)\.csv)");
    std::vector<std::pair<int, fs::path>> found;
    for (const auto& e : fs::directory_iterator(path)) {
      const std::string name = e.path().filename().string();
      std::smatch m;
      if (name == basename + ".csv") {
        found.emplace_back(0, e.path());
      } else if (std::regex_match(name, m, rotated)) {
        found.emplace_back(std::stoi(m[1].str()), e.path());
      }
    }
    if (found.empty()) {
      throw std::runtime_error("telemetry log directory '" + path.string() + "': no " + basename + ".csv");
    }
    std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    for (const auto& f : found) log.files.push_back(f.second);
  } else if (fs::is_regular_file(path, ec)) {
    log.files.push_back(path);
  } else {
    throw std::runtime_error("telemetry log '" + path.string() + "': no such file or directory");
  }
  for (const fs::path& f : log.files) {
    FileRows rows = read_file(f);
    if (!log.records.empty() && rows.joints != log.joint_names) {
      throw std::runtime_error("telemetry log '" + f.string() + "': other joints than '" + log.files.front().string() +
                               "'");
    }
    log.joint_names = std::move(rows.joints);
    for (const TelemetryRecord& r : rows.records) {
      if (!log.records.empty() && r.cycle < log.records.back().cycle) {  // a new run starts
        log.records.clear();
        ++log.skipped_runs;
      }
      log.records.push_back(r);
    }
  }
  if (log.records.empty()) throw std::runtime_error("telemetry log '" + path.string() + "': no rows");
  read_sidecar(log.files.back(), log);
  return log;
}

}  // namespace comand::daemon::web
