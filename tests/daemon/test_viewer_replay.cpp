// The replay side of the live view (docs/viewer.md): daemon/web/telemetry_log.* reads comand's
// telemetry logs back (every field as written, rotated files, the last run, errors naming the file,
// line and column), daemon/web/viewer_source.* replays them (seek, play, pause, refusals), the
// terrain as the page gets it (/terrain.json) and the live bus loads of a running runtime.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "daemon/web/viewer_source.hpp"
#include "daemon/web/mcap_writer.hpp"
#include "daemon/web/telemetry_log.hpp"
#include "sim/terrain.hpp"
#include "tests/support/paths.hpp"

namespace comand::daemon::web {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() / ("comand_replay_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

TelemetryRecord random_record(std::uint64_t cycle, std::mt19937& rng, std::uint8_t joints) {
  std::uniform_real_distribution<float> u(-10.0F, 10.0F);
  std::uniform_int_distribution<int> byte(0, 255);
  TelemetryRecord r;
  r.cycle = cycle;
  r.time_s = static_cast<double>(cycle) * 1e-3 + 1e-9 * static_cast<double>(byte(rng));
  for (auto* v : {&r.supervisor_state, &r.gait_phase, &r.support, &r.controller_status, &r.qp_status})
    *v = static_cast<std::uint8_t>(byte(rng));
  r.contact_mask = static_cast<std::uint8_t>(byte(rng) & 3);
  r.qp_iterations = static_cast<std::uint16_t>(byte(rng) * 200);
  r.overruns = static_cast<std::uint32_t>(cycle / 7);
  for (float* v : {&r.cycle_us, &r.estimator_us, &r.mpc_us, &r.wbc_us, &r.latency_us, &r.cmd_vx, &r.cmd_vy, &r.cmd_wz})
    *v = u(rng);
  for (auto* a : {&r.com, &r.com_vel, &r.com_ref, &r.base_rpy, &r.foot_l, &r.foot_r, &r.base_pos, &r.force_l,
                  &r.force_r, &r.swing_ref, &r.truth_base_pos, &r.truth_com})
    for (float& v : *a) v = u(rng);
  for (auto* a : {&r.base_quat, &r.truth_base_quat})
    for (float& v : *a) v = u(rng);
  for (auto* a : {&r.next_step, &r.foot_yaw, &r.cop_l, &r.cop_r})
    for (float& v : *a) v = u(rng);
  for (float& v : r.plan) v = u(rng);
  r.plan_steps = static_cast<std::uint8_t>(byte(rng) % (kTelemetryPlanSteps + 1));
  r.truth_valid = static_cast<std::uint8_t>(byte(rng) & 1);
  r.num_joints = joints;
  for (std::size_t i = 0; i < kTelemetryMaxJoints; ++i) r.q[i] = u(rng), r.qd[i] = u(rng), r.tau[i] = u(rng), r.truth_q[i] = u(rng);
  return r;
}

// What a record reads back as: the fields the log holds (the plan up to plan_steps, the truth only
// when valid, joints up to num_joints), the rest at their defaults.
TelemetryRecord as_logged(TelemetryRecord r) {
  const TelemetryRecord d;
  for (std::size_t i = 3U * r.plan_steps; i < r.plan.size(); ++i) r.plan[i] = 0.0F;
  if (r.truth_valid == 0) {
    r.truth_base_pos = d.truth_base_pos, r.truth_base_quat = d.truth_base_quat, r.truth_com = d.truth_com;
    r.truth_q = d.truth_q;
  }
  for (std::size_t i = r.num_joints; i < kTelemetryMaxJoints; ++i) r.q[i] = r.qd[i] = r.tau[i] = r.truth_q[i] = 0.0F;
  return r;
}

void expect_same(const TelemetryRecord& a, const TelemetryRecord& b, std::size_t row) {
  // Every member (their text in the log round-trips exactly).
  SCOPED_TRACE("record " + std::to_string(row) + " (cycle " + std::to_string(b.cycle) + ")");
#define COMAND_SAME(m) EXPECT_EQ(a.m, b.m) << #m
  COMAND_SAME(cycle); COMAND_SAME(time_s); COMAND_SAME(supervisor_state); COMAND_SAME(gait_phase);
  COMAND_SAME(support); COMAND_SAME(contact_mask); COMAND_SAME(controller_status); COMAND_SAME(qp_status);
  COMAND_SAME(qp_iterations); COMAND_SAME(overruns); COMAND_SAME(cycle_us); COMAND_SAME(estimator_us);
  COMAND_SAME(mpc_us); COMAND_SAME(wbc_us); COMAND_SAME(latency_us); COMAND_SAME(cmd_vx); COMAND_SAME(cmd_vy);
  COMAND_SAME(cmd_wz); COMAND_SAME(com); COMAND_SAME(com_vel); COMAND_SAME(com_ref); COMAND_SAME(base_rpy);
  COMAND_SAME(foot_l); COMAND_SAME(foot_r); COMAND_SAME(next_step); COMAND_SAME(base_pos); COMAND_SAME(base_quat);
  COMAND_SAME(foot_yaw); COMAND_SAME(force_l); COMAND_SAME(force_r); COMAND_SAME(cop_l); COMAND_SAME(cop_r);
  COMAND_SAME(swing_ref); COMAND_SAME(plan_steps); COMAND_SAME(plan); COMAND_SAME(truth_valid);
  COMAND_SAME(truth_base_pos); COMAND_SAME(truth_base_quat); COMAND_SAME(truth_com); COMAND_SAME(num_joints);
  COMAND_SAME(q); COMAND_SAME(qd); COMAND_SAME(tau); COMAND_SAME(truth_q);
#undef COMAND_SAME
}

std::vector<TelemetryRecord> write_log(const fs::path& dir, const std::vector<std::string>& joints,
                                       std::uint64_t first, std::uint64_t n, std::size_t max_bytes,
                                       std::uint8_t num_joints, std::uint32_t seed) {
  TelemetryOptions o;
  o.directory = dir;
  o.joint_names = joints;
  o.max_file_bytes = max_bytes;
  o.max_files = 20;
  std::mt19937 rng(seed);
  std::vector<TelemetryRecord> sent;
  TelemetryWriter w(o);
  w.start();
  for (std::uint64_t c = first; c < first + n; ++c) {
    TelemetryRecord r = random_record(c, rng, num_joints);
    sent.push_back(as_logged(r));
    while (!w.publish(r)) {
    }
  }
  w.stop();
  return sent;
}

TEST(TelemetryLog, EveryFieldReadsBackAsWritten) {
  TempDir dir;
  const std::vector<std::string> joints = {"LHipSag", "RKneeSag", "WaistYaw"};
  std::vector<TelemetryRecord> sent = write_log(dir.path(), joints, 0, 300, std::size_t{64} << 20, 3, 7);
  const TelemetryLog log = read_telemetry_log(dir.path() / "comand.csv");
  EXPECT_EQ(log.joint_names, joints);
  ASSERT_EQ(log.records.size(), sent.size());
  for (std::size_t i = 0; i < sent.size(); ++i) {
    expect_same(log.records[i], sent[i], i);
    if (::testing::Test::HasFailure()) break;
  }
  EXPECT_EQ(log.run_id.size(), 16U);  // from the sidecar
  EXPECT_FALSE(log.start_utc.empty());
}

TEST(TelemetryLog, DirectoryReadsRotatedFilesOldestFirstAndKeepsTheLastRun) {
  TempDir dir;
  const std::vector<std::string> joints = {"a", "b"};
  // First run, then a second one (its start rotates the first away); small files rotate often.
  (void)write_log(dir.path(), joints, 0, 100, 16384, 2, 1);
  const std::vector<TelemetryRecord> second = write_log(dir.path(), joints, 0, 200, 16384, 2, 2);
  ASSERT_TRUE(fs::exists(dir.path() / "comand.3.csv"));  // several files
  const TelemetryLog log = read_telemetry_log(dir.path());
  EXPECT_GE(log.files.size(), 4U);
  EXPECT_EQ(log.files.back().filename(), "comand.csv");
  EXPECT_EQ(log.skipped_runs, 1U);
  ASSERT_EQ(log.records.size(), second.size());
  for (std::size_t i = 0; i < second.size(); ++i) {
    expect_same(log.records[i], second[i], i);
    if (::testing::Test::HasFailure()) break;
  }
}

std::string read_error(const fs::path& file) {
  try {
    (void)read_telemetry_log(file);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(TelemetryLog, BadInputNamesFileLineAndColumn) {
  TempDir dir;
  (void)write_log(dir.path(), {"j0"}, 0, 5, std::size_t{64} << 20, 1, 3);
  const fs::path good = dir.path() / "comand.csv";
  std::ifstream in(good);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  const auto write = [&](const std::string& name, const std::vector<std::string>& ls) {
    std::ofstream out(dir.path() / name);
    for (const auto& l : ls) out << l << "\n";
    return dir.path() / name;
  };
  // A missing column.
  std::vector<std::string> no_com = lines;
  no_com[0].replace(no_com[0].find(",com_x,"), 7, ",cam_x,");
  EXPECT_NE(read_error(write("a.csv", no_com)).find("line 1: column 'com_x' missing"), std::string::npos)
      << read_error(write("a.csv", no_com));
  // A bad number: line 3, column time_s.
  std::vector<std::string> bad = lines;
  const auto comma = bad[2].find(',');
  bad[2].replace(comma + 1, bad[2].find(',', comma + 1) - comma - 1, "1.2.3");
  EXPECT_NE(read_error(write("b.csv", bad)).find("b.csv', line 3, column 'time_s': not a number: '1.2.3'"),
            std::string::npos)
      << read_error(write("b.csv", bad));
  // A short row.
  std::vector<std::string> cut = lines;
  cut[4] = cut[4].substr(0, cut[4].rfind(','));
  EXPECT_NE(read_error(write("c.csv", cut)).find("line 5: "), std::string::npos);
  EXPECT_NE(read_error(write("d.csv", {lines[0]})).find("no rows"), std::string::npos);
  EXPECT_NE(read_error(dir.path() / "none.csv").find("no such file or directory"), std::string::npos);
  const fs::path empty = dir.path() / "empty";
  fs::create_directories(empty);
  EXPECT_NE(read_error(empty).find("no comand.csv"), std::string::npos);
}

// A log of the COMAN model: 23 joints, time 0.01 s per record.
TelemetryLog coman_log(std::size_t n) {
  const control::Robot robot = control::load_robot(test::source_dir() / "config/robots/coman/robot.yaml");
  TelemetryLog log;
  for (int j = 0; j < robot.model.num_joints(); ++j) log.joint_names.push_back(robot.model.joint(j).name);
  for (std::size_t i = 0; i < n; ++i) {
    TelemetryRecord r;
    r.cycle = i * 10;
    r.time_s = 1.0 + 0.01 * static_cast<double>(i);
    r.num_joints = static_cast<std::uint8_t>(robot.model.num_joints());
    r.q[0] = static_cast<float>(i);
    r.supervisor_state = static_cast<std::uint8_t>(SupervisorState::kWalking);
    log.records.push_back(r);
  }
  log.run_id = "0123456789abcdef";
  return log;
}

std::shared_ptr<const control::Robot> coman() {
  return std::make_shared<const control::Robot>(
      control::load_robot(test::source_dir() / "config/robots/coman/robot.yaml"));
}

TEST(ReplaySource, SeekShowsTheRecordOfThatTimeAndRequestsAreChecked) {
  ReplaySource src(coman_log(200), coman(), nullptr, false);
  EXPECT_DOUBLE_EQ(src.start_s(), 1.0);
  EXPECT_DOUBLE_EQ(src.end_s(), 2.99);
  EXPECT_EQ(src.record().cycle, 0U);  // paused at the start
  const json seek = *src.local_request({{"cmd", "replay_seek"}, {"args", {{"time_s", 1.505}}}, {"id", 4}});
  EXPECT_EQ(seek["ok"], true) << seek.dump();
  EXPECT_EQ(seek["id"], 4);
  EXPECT_DOUBLE_EQ(seek["result"]["time_s"].get<double>(), 1.505);
  EXPECT_EQ(seek["result"]["state"], "walking");
  EXPECT_EQ(src.record().cycle, 500U);  // the last record at or before 1.505 s: t = 1.50
  EXPECT_EQ(src.record().q[0], 50.0F);
  EXPECT_EQ(src.status().state, SupervisorState::kWalking);
  // Seeking outside the log clamps to it.
  (void)src.local_request({{"cmd", "replay_seek"}, {"args", {{"time_s", -5.0}}}});
  EXPECT_EQ(src.record().cycle, 0U);
  (void)src.local_request({{"cmd", "replay_seek"}, {"args", {{"time_s", 99.0}}}});
  EXPECT_EQ(src.record().cycle, 1990U);
  // Bad arguments and robot commands are refused with a message.
  const json no_t = *src.local_request({{"cmd", "replay_seek"}});
  EXPECT_EQ(no_t["error"]["code"], "invalid_argument");
  EXPECT_NE(no_t["error"]["message"].get<std::string>().find("'time_s' missing"), std::string::npos);
  const json fast = *src.local_request({{"cmd", "replay_play"}, {"args", {{"speed", 500}}}});
  EXPECT_EQ(fast["error"]["code"], "invalid_argument");
  EXPECT_NE(fast["error"]["message"].get<std::string>().find("out of range (0, 100]"), std::string::npos);
  const json walk = *src.local_request({{"cmd", "walk"}, {"args", {{"vx", 0.1}}}});
  EXPECT_EQ(walk["error"]["code"], "wrong_state");
  EXPECT_NE(walk["error"]["message"].get<std::string>().find("replay of a recorded log"), std::string::npos);
  EXPECT_EQ((*src.local_request({{"cmd", "estop"}}))["error"]["code"], "wrong_state");
  EXPECT_EQ(src.extra_config()["mode"], "replay");
}

TEST(ReplaySource, PlayAdvancesWithTheClockAndStopsAtTheEnd) {
  ReplaySource src(coman_log(20), coman(), nullptr, false);  // 0.19 s of log
  const json play = *src.local_request({{"cmd", "replay_play"}, {"args", {{"speed", 4.0}}}});
  EXPECT_EQ(play["result"]["playing"], true);
  // Poll the replay clock (no sleep): it reaches the end and stops there.
  double t = src.now_s();
  for (int i = 0; i < 100000000 && src.extra_state()["replay"]["playing"] == true; ++i) {
    const double now = src.now_s();
    ASSERT_GE(now, t);  // never backwards
    t = now;
  }
  EXPECT_EQ(src.extra_state()["replay"]["playing"], false);
  EXPECT_DOUBLE_EQ(src.now_s(), src.end_s());
  EXPECT_EQ(src.record().cycle, 190U);
  // Pause holds the time.
  src.seek(1.05);
  src.pause();
  EXPECT_DOUBLE_EQ(src.now_s(), 1.05);
  EXPECT_DOUBLE_EQ(src.now_s(), 1.05);
}

TEST(ReplaySource, ALogOfAnotherRobotIsRefused) {
  TelemetryLog log = coman_log(3);
  log.joint_names[5] = "Elsewhere";
  try {
    ReplaySource src(std::move(log), coman(), nullptr, false);
    FAIL() << "accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("joint 5 of the log is 'Elsewhere'"), std::string::npos) << e.what();
  }
  TelemetryLog fewer = coman_log(3);
  fewer.joint_names.pop_back();
  EXPECT_THROW(ReplaySource(std::move(fewer), coman(), nullptr, false), std::runtime_error);
}

// The file format itself is checked by an independent reader (@mcap/core, web_mcap_export); here the
// decimation and the errors.
TEST(McapExport, DecimatesToTheRateAndNamesErrors) {
  TempDir dir;
  const TelemetryLog log = coman_log(200);  // 100 records per second, 1.0 to 2.99 s
  const auto robot = coman();
  const McapExportStats all = export_mcap(log, *robot, dir.path() / "all.mcap", 0.0);
  EXPECT_EQ(all.records, 200U);
  EXPECT_EQ(all.messages, 3U * 200U);  // /tf, /scene, /comand/state (no truth in this log)
  EXPECT_EQ(all.bytes, fs::file_size(dir.path() / "all.mcap"));
  const McapExportStats ten = export_mcap(log, *robot, dir.path() / "ten.mcap", 10.0);
  EXPECT_EQ(ten.records, 20U);  // 1.0, 1.1, ..., 2.9 s
  std::ifstream in(dir.path() / "ten.mcap", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_GE(bytes.size(), 16U);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89MCAP0\r\n", 8));
  EXPECT_EQ(bytes.substr(bytes.size() - 8), std::string("\x89MCAP0\r\n", 8));
  try {
    (void)export_mcap(log, *robot, dir.path() / "no/such/dir/x.mcap", 0.0);
    FAIL() << "wrote into a missing directory";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot open '" + (dir.path() / "no/such/dir/x.mcap").string() + "'"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW((void)export_mcap(log, *robot, dir.path() / "x.mcap", -1.0), std::invalid_argument);
}

TEST(TerrainJson, DescribesTheSimulatorsGround) {
  EXPECT_EQ(terrain_json(nullptr)["known"], false);
  sim::TerrainSettings flat;
  EXPECT_EQ(terrain_json(std::make_unique<sim::Terrain>(flat, 1).get())["kind"], "flat");

  sim::TerrainSettings slope;
  slope.kind = sim::TerrainSettings::Kind::slope;
  slope.slope_angle_deg = 12.0;
  slope.slope_direction_deg = 30.0;
  slope.slope_has_start = true;
  slope.slope_start_m = 0.4;
  const json js = terrain_json(std::make_unique<sim::Terrain>(slope, 1).get());
  EXPECT_EQ(js["kind"], "slope");
  EXPECT_DOUBLE_EQ(js["angle_deg"].get<double>(), 12.0);
  EXPECT_DOUBLE_EQ(js["direction_deg"].get<double>(), 30.0);
  EXPECT_DOUBLE_EQ(js["start_m"].get<double>(), 0.4);
  slope.slope_has_start = false;
  EXPECT_TRUE(terrain_json(std::make_unique<sim::Terrain>(slope, 1).get())["start_m"].is_null());

  sim::TerrainSettings rough;
  rough.kind = sim::TerrainSettings::Kind::rough;
  rough.rough_amplitude_m = 0.02;
  rough.rough_size_m = 2.0;
  rough.rough_resolution_m = 0.05;
  const sim::Terrain t(rough, 9);
  const json jr = terrain_json(&t);
  ASSERT_EQ(jr["kind"], "rough");
  const int nx = jr["nx"], ny = jr["ny"];
  EXPECT_EQ(nx, t.samples_x());
  ASSERT_EQ(jr["heights"].size(), static_cast<std::size_t>(nx * ny));
  const double x0 = jr["x0"], y0 = jr["y0"], dx = jr["resolution_m"];
  // Sample (i, j) at (x0 + i dx, y0 + j dx) is the physics' surface there (0.01 mm steps).
  double worst = 0.0;
  for (int j = 0; j < ny; j += 3) {
    for (int i = 0; i < nx; i += 3) {
      const double h = jr["heights"][static_cast<std::size_t>(j * nx + i)];
      worst = std::max(worst, std::abs(h - t.height_m(x0 + i * dx, y0 + j * dx)));
    }
  }
  EXPECT_LE(worst, 0.5e-5);
  EXPECT_GT(t.max_height_m() - t.min_height_m(), 0.01);  // not flat: the comparison means something
  EXPECT_DOUBLE_EQ(jr["floor_m"].get<double>(), t.floor_height_m());
}

// The terrain entity Foxglove gets: its points lie on the physics' surface.
TEST(TerrainScene, TrianglesOnTheSurface) {
  EXPECT_TRUE(terrain_scene(nullptr).is_null());
  const auto worst_off_surface = [](const sim::Terrain& t, const json& scene) {
    const json& tri = scene["entities"][0]["triangles"][0];
    double worst = 0.0;
    for (const json& p : tri["points"]) {
      const double x = p["x"], y = p["y"], z = p["z"];
      if (std::abs(x) < 19.0) worst = std::max(worst, std::abs(z - t.height_m(x, y)));  // not the floor's corners
    }
    return worst;
  };
  sim::TerrainSettings slope;
  slope.kind = sim::TerrainSettings::Kind::slope;
  slope.slope_angle_deg = 10.0;
  slope.slope_direction_deg = 90.0;
  slope.slope_has_start = true;
  slope.slope_start_m = 0.5;
  const sim::Terrain ts(slope, 1);
  const json s = terrain_scene(&ts);
  ASSERT_EQ(s["entities"].size(), 1U);
  EXPECT_EQ(s["entities"][0]["id"], "terrain");
  EXPECT_EQ(s["entities"][0]["triangles"][0]["points"].size(), 8U);   // two quads
  EXPECT_EQ(s["entities"][0]["triangles"][0]["indices"].size(), 12U);
  EXPECT_LE(worst_off_surface(ts, s), 0.5e-5);

  sim::TerrainSettings rough;
  rough.kind = sim::TerrainSettings::Kind::rough;
  rough.rough_size_m = 4.0;
  rough.rough_resolution_m = 0.02;  // 201 samples per side -> every 2nd: 101
  const sim::Terrain tr(rough, 5);
  const json r = terrain_scene(&tr, 101);
  const json& tri = r["entities"][0]["triangles"][0];
  EXPECT_EQ(tri["points"].size(), 101U * 101U + 4U);  // the grid and the floor
  EXPECT_EQ(tri["indices"].size(), 6U * (100U * 100U + 1U));
  for (const json& i : tri["indices"]) ASSERT_LT(i.get<std::size_t>(), tri["points"].size());
  EXPECT_LE(worst_off_surface(tr, r), 0.5e-5);  // samples are vertices of the physics' surface
}

}  // namespace
}  // namespace comand::daemon::web
