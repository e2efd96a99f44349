// Tests of daemon/spsc_ring.hpp and daemon/telemetry.*: the lock-free ring under two threads, the
// CSV round trip, rotation, drop accounting, decimation, write errors and option validation.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <fstream>

#include "daemon/supervisor.hpp"
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon/rt_loop.hpp"
#include "daemon/spsc_ring.hpp"
#include "daemon/telemetry.hpp"
#include "tests/support/alloc_counter.hpp"

namespace comand::daemon {
namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// SpscRing

TEST(SpscRing, FillsToCapacityThenRefusesAndKeepsOrder) {
  SpscRing<std::uint64_t, 8> ring;
  for (std::uint64_t i = 0; i < 8; ++i) EXPECT_TRUE(ring.try_push(i));
  EXPECT_FALSE(ring.try_push(99));
  EXPECT_EQ(ring.size_approx(), 8U);
  std::uint64_t v = 0;
  for (std::uint64_t i = 0; i < 8; ++i) {
    ASSERT_TRUE(ring.try_pop(v));
    EXPECT_EQ(v, i);
  }
  EXPECT_FALSE(ring.try_pop(v));
  EXPECT_EQ(ring.size_approx(), 0U);
  // Wrap around the storage several times.
  for (std::uint64_t i = 0; i < 100; ++i) {
    ASSERT_TRUE(ring.try_push(i));
    ASSERT_TRUE(ring.try_pop(v));
    EXPECT_EQ(v, i);
  }
}

struct RingRun {
  std::uint64_t popped = 0;
  std::uint64_t drops = 0;
  std::uint64_t reorders = 0;  // popped value not greater than the previous one
  std::size_t producer_allocations = 0;
  std::size_t consumer_allocations = 0;
};

// Producer pushes 0..n-1 (retrying when `retry`, else counting a drop); consumer pops until the
// producer is done and the ring is empty.
RingRun run_two_threads(std::uint64_t n, bool retry) {
  static SpscRing<std::uint64_t, 1024> ring;  // static: reused storage, tests run sequentially
  RingRun run;
  std::atomic<bool> done{false};
  std::thread producer([&] {
    test::AllocationCounter counter;
    for (std::uint64_t i = 0; i < n; ++i) {
      if (retry) {
        while (!ring.try_push(i)) std::this_thread::yield();
      } else if (!ring.try_push(i)) {
        ++run.drops;
      }
    }
    run.producer_allocations = counter.count();
    done.store(true, std::memory_order_release);
  });
  std::thread consumer([&] {
    test::AllocationCounter counter;
    std::uint64_t v = 0;
    std::int64_t last = -1;
    for (;;) {
      if (ring.try_pop(v)) {
        if (static_cast<std::int64_t>(v) <= last) ++run.reorders;
        last = static_cast<std::int64_t>(v);
        ++run.popped;
      } else if (done.load(std::memory_order_acquire) && ring.size_approx() == 0) {
        break;
      } else {
        std::this_thread::yield();
      }
    }
    run.consumer_allocations = counter.count();
  });
  producer.join();
  consumer.join();
  return run;
}

TEST(SpscRing, MillionSequenceNumbersAcrossThreadsWithoutLossOrReorder) {
  const RingRun run = run_two_threads(1'000'000, /*retry=*/true);
  EXPECT_EQ(run.popped, 1'000'000U);
  EXPECT_EQ(run.drops, 0U);
  EXPECT_EQ(run.reorders, 0U);
  EXPECT_EQ(run.producer_allocations, 0U);
  EXPECT_EQ(run.consumer_allocations, 0U);
}

TEST(SpscRing, MillionSequenceNumbersWithDropsCountedExactly) {
  const RingRun run = run_two_threads(1'000'000, /*retry=*/false);
  EXPECT_EQ(run.popped + run.drops, 1'000'000U);
  EXPECT_EQ(run.reorders, 0U);
  EXPECT_EQ(run.producer_allocations, 0U);
  EXPECT_EQ(run.consumer_allocations, 0U);
}

// ---------------------------------------------------------------------------------------------
// Telemetry helpers

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("comand_telemetry_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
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

struct Csv {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::map<std::string, std::size_t> index;
  [[nodiscard]] const std::string& at(std::size_t row, const std::string& column) const {
    return rows.at(row).at(index.at(column));
  }
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, ',')) out.push_back(field);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

Csv read_csv(const fs::path& path) {
  std::ifstream in(path);
  Csv csv;
  std::string line;
  if (!std::getline(in, line)) return csv;
  csv.header = split(line);
  for (std::size_t i = 0; i < csv.header.size(); ++i) csv.index[csv.header[i]] = i;
  while (std::getline(in, line)) csv.rows.push_back(split(line));
  return csv;
}

template <class V>
V parse(const std::string& s) {
  V v{};
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  EXPECT_EQ(r.ec, std::errc{}) << "cannot parse '" << s << "'";
  EXPECT_EQ(r.ptr, s.data() + s.size()) << "trailing characters in '" << s << "'";
  return v;
}

TelemetryRecord random_record(std::uint64_t cycle, std::mt19937& rng, std::uint8_t joints) {
  std::uniform_real_distribution<float> u(-10.0F, 10.0F);
  std::uniform_int_distribution<int> byte(0, 255);
  TelemetryRecord r;
  r.cycle = cycle;
  r.time_s = static_cast<double>(cycle) * 1e-3 + 1e-9 * static_cast<double>(byte(rng));
  r.supervisor_state = static_cast<std::uint8_t>(byte(rng));
  r.gait_phase = static_cast<std::uint8_t>(byte(rng));
  r.support = static_cast<std::uint8_t>(byte(rng));
  r.contact_mask = static_cast<std::uint8_t>(byte(rng) & 3);
  r.controller_status = static_cast<std::uint8_t>(byte(rng));
  r.qp_status = static_cast<std::uint8_t>(byte(rng));
  r.qp_iterations = static_cast<std::uint16_t>(byte(rng) * 200);
  r.overruns = static_cast<std::uint32_t>(cycle / 7);
  r.cycle_us = u(rng);
  r.estimator_us = u(rng);
  r.mpc_us = u(rng);
  r.wbc_us = u(rng);
  r.latency_us = u(rng);
  r.cmd_vx = u(rng);
  r.cmd_vy = u(rng);
  r.cmd_wz = u(rng);
  for (auto* a : {&r.com, &r.com_vel, &r.com_ref, &r.base_rpy, &r.foot_l, &r.foot_r})
    for (float& v : *a) v = u(rng);
  for (float& v : r.next_step) v = u(rng);
  for (auto* a : {&r.base_pos, &r.force_l, &r.force_r, &r.swing_ref, &r.truth_base_pos, &r.truth_com})
    for (float& v : *a) v = u(rng);
  for (auto* a : {&r.base_quat, &r.truth_base_quat})
    for (float& v : *a) v = u(rng);
  for (auto* a : {&r.foot_yaw, &r.cop_l, &r.cop_r})
    for (float& v : *a) v = u(rng);
  for (float& v : r.plan) v = u(rng);
  r.plan_steps = static_cast<std::uint8_t>(byte(rng) % (kTelemetryPlanSteps + 1));
  r.truth_valid = static_cast<std::uint8_t>(byte(rng) & 1);
  r.num_joints = joints;
  for (std::size_t i = 0; i < kTelemetryMaxJoints; ++i) {
    r.q[i] = u(rng);
    r.qd[i] = u(rng);
    r.tau[i] = u(rng);
    r.truth_q[i] = u(rng);
  }
  return r;
}

TelemetryOptions options_in(const TempDir& dir, std::vector<std::string> joints) {
  TelemetryOptions o;
  o.directory = dir.path() / "log";
  o.joint_names = std::move(joints);
  return o;
}

// ---------------------------------------------------------------------------------------------
// Telemetry

TEST(Telemetry, RecordsRoundTripThroughCsv) {
  TempDir dir;
  const std::vector<std::string> joints = {"LHipSag", "RKneeSag", "WaistYaw"};
  std::mt19937 rng(42);
  std::vector<TelemetryRecord> sent;
  TelemetryWriter writer(options_in(dir, joints));
  for (std::uint64_t c = 0; c < 50; ++c) sent.push_back(random_record(c, rng, 3));
  sent.push_back(random_record(50, rng, 2));  // one joint missing -> nan
  for (const auto& r : sent) ASSERT_TRUE(writer.publish(r));
  writer.start();
  for (std::uint64_t c = 51; c < 100; ++c) {  // published while the writer runs
    sent.push_back(random_record(c, rng, 3));
    ASSERT_TRUE(writer.publish(sent.back()));
  }
  writer.stop();

  const TelemetryStats s = writer.stats();
  EXPECT_EQ(s.published, 100U);
  EXPECT_EQ(s.written, 100U);
  EXPECT_EQ(s.dropped, 0U);
  EXPECT_EQ(s.write_errors, 0U);
  EXPECT_EQ(s.current_file, dir.path() / "log" / "comand.csv");

  const Csv csv = read_csv(s.current_file);
  EXPECT_EQ(csv.header, telemetry_columns(joints));
  ASSERT_EQ(csv.rows.size(), sent.size());
  for (std::size_t i = 0; i < sent.size(); ++i) {
    const TelemetryRecord& r = sent[i];
    ASSERT_EQ(csv.rows[i].size(), csv.header.size()) << "row " << i;
    EXPECT_EQ(parse<std::uint64_t>(csv.at(i, "cycle")), r.cycle);
    EXPECT_EQ(parse<double>(csv.at(i, "time_s")), r.time_s);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "supervisor_state")), r.supervisor_state);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "gait_phase")), r.gait_phase);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "support")), r.support);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "contact_mask")), r.contact_mask);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "controller_status")), r.controller_status);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "qp_status")), r.qp_status);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "qp_iterations")), r.qp_iterations);
    EXPECT_EQ(parse<std::uint32_t>(csv.at(i, "overruns")), r.overruns);
    EXPECT_EQ(parse<std::uint64_t>(csv.at(i, "dropped")), 0U);
    EXPECT_EQ(parse<float>(csv.at(i, "cycle_us")), r.cycle_us);
    EXPECT_EQ(parse<float>(csv.at(i, "estimator_us")), r.estimator_us);
    EXPECT_EQ(parse<float>(csv.at(i, "mpc_us")), r.mpc_us);
    EXPECT_EQ(parse<float>(csv.at(i, "wbc_us")), r.wbc_us);
    EXPECT_EQ(parse<float>(csv.at(i, "latency_us")), r.latency_us);
    EXPECT_EQ(parse<float>(csv.at(i, "cmd_vx")), r.cmd_vx);
    EXPECT_EQ(parse<float>(csv.at(i, "cmd_vy")), r.cmd_vy);
    EXPECT_EQ(parse<float>(csv.at(i, "cmd_wz")), r.cmd_wz);
    const char* axes[] = {"x", "y", "z"};
    for (std::size_t k = 0; k < 3; ++k) {
      EXPECT_EQ(parse<float>(csv.at(i, std::string("com_") + axes[k])), r.com[k]);
      EXPECT_EQ(parse<float>(csv.at(i, std::string("com_vel_") + axes[k])), r.com_vel[k]);
      EXPECT_EQ(parse<float>(csv.at(i, std::string("com_ref_") + axes[k])), r.com_ref[k]);
      EXPECT_EQ(parse<float>(csv.at(i, std::string("foot_l_") + axes[k])), r.foot_l[k]);
      EXPECT_EQ(parse<float>(csv.at(i, std::string("foot_r_") + axes[k])), r.foot_r[k]);
    }
    EXPECT_EQ(parse<float>(csv.at(i, "base_roll")), r.base_rpy[0]);
    EXPECT_EQ(parse<float>(csv.at(i, "base_pitch")), r.base_rpy[1]);
    EXPECT_EQ(parse<float>(csv.at(i, "base_yaw")), r.base_rpy[2]);
    EXPECT_EQ(parse<float>(csv.at(i, "next_step_x")), r.next_step[0]);
    EXPECT_EQ(parse<float>(csv.at(i, "next_step_y")), r.next_step[1]);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "num_joints")), r.num_joints);
    for (std::size_t k = 0; k < 3; ++k) {
      EXPECT_EQ(parse<float>(csv.at(i, std::string("base_") + axes[k])), r.base_pos[k]);
      EXPECT_EQ(parse<float>(csv.at(i, std::string("force_l_") + axes[k])), r.force_l[k]);
      EXPECT_EQ(parse<float>(csv.at(i, std::string("force_r_") + axes[k])), r.force_r[k]);
      EXPECT_EQ(parse<float>(csv.at(i, std::string("swing_ref_") + axes[k])), r.swing_ref[k]);
      if (r.truth_valid != 0) {
        EXPECT_EQ(parse<float>(csv.at(i, std::string("truth_base_") + axes[k])), r.truth_base_pos[k]);
        EXPECT_EQ(parse<float>(csv.at(i, std::string("truth_com_") + axes[k])), r.truth_com[k]);
      } else {
        EXPECT_EQ(csv.at(i, std::string("truth_com_") + axes[k]), "nan");
      }
    }
    const char* quat[] = {"qw", "qx", "qy", "qz"};
    for (std::size_t k = 0; k < 4; ++k) {
      EXPECT_EQ(parse<float>(csv.at(i, std::string("base_") + quat[k])), r.base_quat[k]);
      if (r.truth_valid != 0) {
        EXPECT_EQ(parse<float>(csv.at(i, std::string("truth_base_") + quat[k])), r.truth_base_quat[k]);
      }
    }
    EXPECT_EQ(parse<float>(csv.at(i, "foot_l_yaw")), r.foot_yaw[0]);
    EXPECT_EQ(parse<float>(csv.at(i, "foot_r_yaw")), r.foot_yaw[1]);
    EXPECT_EQ(parse<float>(csv.at(i, "cop_l_x")), r.cop_l[0]);
    EXPECT_EQ(parse<float>(csv.at(i, "cop_r_y")), r.cop_r[1]);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "truth_valid")), r.truth_valid);
    EXPECT_EQ(parse<unsigned>(csv.at(i, "plan_steps")), r.plan_steps);
    for (std::size_t k = 0; k < kTelemetryPlanSteps; ++k) {
      const std::string p = "plan" + std::to_string(k + 1) + "_";
      if (k < r.plan_steps) {
        EXPECT_EQ(parse<float>(csv.at(i, p + "x")), r.plan[3 * k]);
        EXPECT_EQ(parse<float>(csv.at(i, p + "y")), r.plan[3 * k + 1]);
        EXPECT_EQ(parse<float>(csv.at(i, p + "yaw")), r.plan[3 * k + 2]);
      } else {
        EXPECT_EQ(csv.at(i, p + "x"), "nan");
      }
    }
    for (std::size_t j = 0; j < joints.size(); ++j) {
      if (j < r.num_joints && r.truth_valid != 0) {
        EXPECT_EQ(parse<float>(csv.at(i, "truth_q_" + joints[j])), r.truth_q[j]);
      } else {
        EXPECT_EQ(csv.at(i, "truth_q_" + joints[j]), "nan");
      }
      if (j < r.num_joints) {
        EXPECT_EQ(parse<float>(csv.at(i, "q_" + joints[j])), r.q[j]);
        EXPECT_EQ(parse<float>(csv.at(i, "qd_" + joints[j])), r.qd[j]);
        EXPECT_EQ(parse<float>(csv.at(i, "tau_" + joints[j])), r.tau[j]);
      } else {
        EXPECT_EQ(csv.at(i, "q_" + joints[j]), "nan");
        EXPECT_EQ(csv.at(i, "tau_" + joints[j]), "nan");
      }
    }
  }
}

TEST(Telemetry, SidecarGivesRunIdUnitsAndEnumLegends) {
  TempDir dir;
  std::mt19937 rng(4);
  TelemetryOptions o = options_in(dir, {"LHipSag", "RKneeSag"});
  o.run_id = "0123456789abcdef";
  TelemetryWriter writer(o);
  ASSERT_TRUE(writer.publish(random_record(0, rng, 2)));
  writer.start();
  writer.stop();
  std::ifstream in(writer.meta_path(0));
  ASSERT_TRUE(in) << writer.meta_path(0);
  const nlohmann::json m = nlohmann::json::parse(in);
  EXPECT_EQ(m["run_id"], "0123456789abcdef");
  EXPECT_GT(m["start_unix_s"].get<double>(), 1.7e9);  // a wall-clock time (after 2023)
  const auto cols = telemetry_columns(o.joint_names);
  ASSERT_EQ(m["columns"].size(), cols.size());
  for (std::size_t i = 0; i < cols.size(); ++i) EXPECT_EQ(m["columns"][i]["name"], cols[i]);
  const auto unit = [&m](const std::string& c) {
    for (const auto& e : m["columns"]) if (e["name"] == c) return e["unit"].get<std::string>();
    return std::string("absent");
  };
  EXPECT_EQ(unit("time_s"), "s");
  EXPECT_EQ(unit("com_vel_x"), "m/s");
  EXPECT_EQ(unit("foot_r_yaw"), "rad");
  EXPECT_EQ(unit("tau_RKneeSag"), "N*m");
  EXPECT_EQ(unit("qd_LHipSag"), "rad/s");
  EXPECT_EQ(unit("force_l_z"), "N");
  EXPECT_EQ(unit("supervisor_state"), "enum");
  EXPECT_EQ(m["enums"]["supervisor_state"]["0"], "init");
  EXPECT_EQ(m["enums"]["supervisor_state"]["5"], to_string(SupervisorState::kDamping));
  EXPECT_EQ(m["enums"]["gait_phase"]["2"], "single_support");
  EXPECT_EQ(m["enums"]["support"]["1"], "right");
  EXPECT_TRUE(m["enums"]["qp_status"].contains("0"));
}

TEST(Telemetry, ColumnsNamedFromFirstRecordWhenNoJointNamesGiven) {
  TempDir dir;
  std::mt19937 rng(1);
  TelemetryWriter writer(options_in(dir, {}));
  ASSERT_TRUE(writer.publish(random_record(0, rng, 2)));
  writer.start();
  writer.stop();
  const Csv csv = read_csv(writer.stats().current_file);
  EXPECT_EQ(csv.header, telemetry_columns(std::vector<std::string>{"j0", "j1"}));
  ASSERT_EQ(csv.rows.size(), 1U);
  EXPECT_EQ(csv.rows[0].size(), csv.header.size());
}

// Rows of the whole file set, oldest file first; checks that every file starts with the header
// and stays within the size limit.
std::vector<std::uint64_t> cycles_across_files(const TelemetryWriter& w, int files,
                                               std::size_t max_bytes) {
  std::vector<std::uint64_t> cycles;
  const auto header = telemetry_columns(w.options().joint_names);
  for (int i = files - 1; i >= 0; --i) {
    const fs::path p = w.file_path(i);
    EXPECT_TRUE(fs::exists(p)) << p;
    EXPECT_LE(fs::file_size(p), max_bytes) << p;
    const Csv csv = read_csv(p);
    EXPECT_EQ(csv.header, header) << p;
    EXPECT_FALSE(csv.rows.empty()) << p;
    for (std::size_t r = 0; r < csv.rows.size(); ++r)
      cycles.push_back(parse<std::uint64_t>(csv.at(r, "cycle")));
  }
  return cycles;
}

TEST(Telemetry, RotationKeepsEveryRowWithHeaderInEachFile) {
  TempDir dir;
  std::mt19937 rng(7);
  TelemetryOptions o = options_in(dir, {"a", "b", "c"});
  o.max_file_bytes = 8192;
  o.max_files = 100;  // keep everything: nothing may be lost at a boundary
  TelemetryWriter writer(o);
  constexpr std::uint64_t kRows = 300;
  for (std::uint64_t c = 0; c < kRows; ++c) ASSERT_TRUE(writer.publish(random_record(c, rng, 3)));
  writer.start();
  writer.stop();
  const TelemetryStats s = writer.stats();
  EXPECT_EQ(s.written, kRows);
  ASSERT_GE(s.files_rotated, 3U);  // ~400 bytes a row, 8 kB a file
  const int files = static_cast<int>(s.files_rotated) + 1;
  EXPECT_FALSE(fs::exists(writer.file_path(files)));
  const auto cycles = cycles_across_files(writer, files, o.max_file_bytes);
  ASSERT_EQ(cycles.size(), kRows);
  for (std::uint64_t c = 0; c < kRows; ++c) EXPECT_EQ(cycles[c], c);
}

TEST(Telemetry, RotationDeletesOldestBeyondMaxFiles) {
  TempDir dir;
  std::mt19937 rng(8);
  TelemetryOptions o = options_in(dir, {"a", "b", "c"});
  o.max_file_bytes = 8192;
  o.max_files = 3;
  TelemetryWriter writer(o);
  constexpr std::uint64_t kRows = 300;
  for (std::uint64_t c = 0; c < kRows; ++c) ASSERT_TRUE(writer.publish(random_record(c, rng, 3)));
  writer.start();
  writer.stop();
  const TelemetryStats s = writer.stats();
  EXPECT_GE(s.files_rotated, 3U);
  EXPECT_EQ(s.written, kRows);
  EXPECT_FALSE(fs::exists(writer.file_path(3)));
  std::size_t count = 0;
  std::size_t sidecars = 0;
  for (const auto& e : fs::directory_iterator(o.directory)) {
    const std::string name = e.path().filename().string();
    const bool meta = name.size() > 10 && name.substr(name.size() - 10) == ".meta.json";
    (meta ? sidecars : count) += 1;
  }
  EXPECT_EQ(count, 3U);
  EXPECT_EQ(sidecars, 3U);  // each file keeps its sidecar through the rotation
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(fs::exists(writer.meta_path(i))) << writer.meta_path(i);
  const auto cycles = cycles_across_files(writer, 3, o.max_file_bytes);
  ASSERT_FALSE(cycles.empty());
  EXPECT_EQ(cycles.back(), kRows - 1);  // the newest rows are kept, contiguous
  for (std::size_t i = 1; i < cycles.size(); ++i) EXPECT_EQ(cycles[i], cycles[i - 1] + 1);
}

TEST(Telemetry, RestartRotatesThePreviousLogAway) {
  TempDir dir;
  std::mt19937 rng(9);
  const TelemetryOptions o = options_in(dir, {"a"});
  {
    TelemetryWriter first(o);
    ASSERT_TRUE(first.publish(random_record(111, rng, 1)));
    first.start();
  }  // destructor stops
  TelemetryWriter second(o);
  ASSERT_TRUE(second.publish(random_record(222, rng, 1)));
  second.start();
  second.stop();
  const Csv old_log = read_csv(second.file_path(1));
  const Csv new_log = read_csv(second.file_path(0));
  ASSERT_EQ(old_log.rows.size(), 1U);
  ASSERT_EQ(new_log.rows.size(), 1U);
  EXPECT_EQ(old_log.at(0, "cycle"), "111");
  EXPECT_EQ(new_log.at(0, "cycle"), "222");
}

TEST(Telemetry, DropsCountedWhenTheRingFillsBeforeStart) {
  TempDir dir;
  std::mt19937 rng(3);
  TelemetryWriter writer(options_in(dir, {"a"}));
  const TelemetryRecord r = random_record(0, rng, 1);
  std::size_t accepted = 0;
  for (std::size_t i = 0; i < kTelemetryRingCapacity + 904; ++i) {
    TelemetryRecord ri = r;
    ri.cycle = i;
    accepted += writer.publish(ri) ? 1 : 0;
  }
  EXPECT_EQ(accepted, kTelemetryRingCapacity);
  EXPECT_EQ(writer.stats().dropped, 904U);
  writer.start();
  writer.stop();
  const TelemetryStats s = writer.stats();
  EXPECT_EQ(s.published, kTelemetryRingCapacity + 904);
  EXPECT_EQ(s.written, kTelemetryRingCapacity);
  const Csv csv = read_csv(s.current_file);
  ASSERT_EQ(csv.rows.size(), kTelemetryRingCapacity);
  EXPECT_EQ(csv.at(kTelemetryRingCapacity - 1, "cycle"),
            std::to_string(kTelemetryRingCapacity - 1));
}

TEST(Telemetry, DroppedColumnReportsDropsBeforeEachRow) {
  TempDir dir;
  std::mt19937 rng(4);
  TelemetryWriter writer(options_in(dir, {"a"}));
  TelemetryRecord r = random_record(0, rng, 1);
  for (std::size_t i = 0; i < kTelemetryRingCapacity + 10; ++i) {
    r.cycle = i;
    (void)writer.publish(r);
  }
  writer.start();
  // Poll until the queued rows are written (no time limit: a writer that never gets there hangs
  // the test, and ctest's timeout reports it).
  while (writer.stats().written < kTelemetryRingCapacity) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(writer.stats().written, kTelemetryRingCapacity);
  r.cycle = 99999;
  ASSERT_TRUE(writer.publish(r));
  writer.stop();
  const Csv csv = read_csv(writer.stats().current_file);
  ASSERT_EQ(csv.rows.size(), kTelemetryRingCapacity + 1);
  EXPECT_EQ(csv.at(0, "dropped"), "0");
  EXPECT_EQ(csv.at(kTelemetryRingCapacity - 1, "dropped"), "0");
  EXPECT_EQ(csv.at(kTelemetryRingCapacity, "cycle"), "99999");
  EXPECT_EQ(csv.at(kTelemetryRingCapacity, "dropped"), "10");
}

TEST(Telemetry, DecimationWritesEveryNthRecord) {
  TempDir dir;
  std::mt19937 rng(5);
  TelemetryOptions o = options_in(dir, {"a"});
  o.decimation = 3;
  TelemetryWriter writer(o);
  TelemetryRecord r = random_record(0, rng, 1);
  for (std::uint64_t c = 0; c < 30; ++c) {
    r.cycle = c;
    ASSERT_TRUE(writer.publish(r));
  }
  writer.start();
  writer.stop();
  const TelemetryStats s = writer.stats();
  EXPECT_EQ(s.published, 30U);
  EXPECT_EQ(s.decimated, 20U);
  EXPECT_EQ(s.written, 10U);
  const Csv csv = read_csv(s.current_file);
  ASSERT_EQ(csv.rows.size(), 10U);
  for (std::size_t i = 0; i < 10; ++i) EXPECT_EQ(csv.at(i, "cycle"), std::to_string(3 * i));
}

// Lockstep tools (coman-scenario --log) write on the calling thread: nothing is dropped however
// fast records come (more than the ring holds, without a reader), and the rows are those the
// writer thread makes of the same records.
TEST(Telemetry, InlineWritesKeepEveryRecordInTheThreadedFormat) {
  TempDir dir;
  const std::size_t n = kTelemetryRingCapacity + 1000;
  std::vector<TelemetryRecord> records;
  std::mt19937 rng(8);
  for (std::size_t i = 0; i < n; ++i) records.push_back(random_record(i, rng, 3));
  TelemetryOptions threaded = options_in(dir, {"a", "b", "c"});
  threaded.basename = "threaded";
  TelemetryOptions inlined = threaded;
  inlined.basename = "inline";
  inlined.inline_writes = true;
  TelemetryWriter inline_writer(inlined);
  EXPECT_FALSE(inline_writer.publish(records[0])) << "a row before start() is not written";
  EXPECT_EQ(inline_writer.stats().dropped, 1U);
  inline_writer.start();
  for (const TelemetryRecord& r : records) ASSERT_TRUE(inline_writer.publish(r));
  EXPECT_EQ(inline_writer.stats().written, n) << "written at publish(), before stop()";
  inline_writer.stop();
  EXPECT_FALSE(inline_writer.publish(records[0])) << "a row after stop() is not written";
  TelemetryWriter thread_writer(threaded);
  thread_writer.start();
  for (const TelemetryRecord& r : records) {
    while (!thread_writer.publish(r)) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  thread_writer.stop();
  const TelemetryStats s = inline_writer.stats();
  EXPECT_EQ(s.written, n);
  EXPECT_EQ(s.write_errors, 0U);
  // The threaded writer saw drops while its ring was full (the `dropped` column), the inline one
  // the record before start(); compare the rows without that column.
  const Csv a = read_csv(s.current_file);
  const Csv b = read_csv(thread_writer.stats().current_file);
  ASSERT_EQ(a.header, b.header);
  ASSERT_EQ(a.rows.size(), b.rows.size());
  const std::size_t dropped_col = a.index.at("dropped");
  for (std::size_t i = 0; i < n; ++i) {
    std::vector<std::string> ra = a.rows[i], rb = b.rows[i];
    EXPECT_EQ(ra[dropped_col], "1") << "the record published before start() counts as dropped";
    ra.erase(ra.begin() + static_cast<std::ptrdiff_t>(dropped_col));
    rb.erase(rb.begin() + static_cast<std::ptrdiff_t>(dropped_col));
    ASSERT_EQ(ra, rb) << "row " << i;
  }
  EXPECT_TRUE(fs::exists(inline_writer.meta_path(0)));
}

TEST(Telemetry, PublishAllocatesNothing) {
  TempDir dir;
  std::mt19937 rng(6);
  TelemetryWriter writer(options_in(dir, {"a", "b"}));
  writer.start();
  TelemetryRecord r = random_record(0, rng, 2);
  std::size_t allocations = 0;
  {
    test::AllocationCounter counter;
    for (std::uint64_t c = 0; c < 20000; ++c) {  // beyond the ring: some may be dropped too
      r.cycle = c;
      (void)writer.publish(r);
    }
    allocations = counter.count();
  }
  writer.stop();
  EXPECT_EQ(allocations, 0U);
  const TelemetryStats s = writer.stats();
  EXPECT_EQ(s.published, 20000U);
  EXPECT_EQ(s.written + s.dropped, 20000U);
}

// The way the daemon uses it: the RT loop fills a record from its tick and publishes it every
// cycle; the RT thread allocates nothing and every cycle reaches the file.
TEST(Telemetry, PublishedFromTheRtLoopWithoutAllocation) {
  TempDir dir;
  TelemetryWriter writer(options_in(dir, {"a", "b"}));
  writer.start();
  constexpr std::uint64_t kCycles = 300;
  std::optional<test::AllocationCounter> counter;
  std::atomic<std::size_t> allocations{999};
  std::atomic<std::uint64_t> rejected{0};
  TelemetryRecord record;
  record.num_joints = 2;
  RtOptions o;
  o.priority = 0;
  o.lock_memory = false;
  o.prefault_stack_bytes = 64 * 1024;
  RtLoop* self = nullptr;
  RtLoop loop(o, [&](const RtTick& t) {
    if (t.cycle == 0) counter.emplace();
    record.cycle = t.cycle;
    record.time_s = static_cast<double>(t.deadline_ns) * 1e-9;
    record.overruns = static_cast<std::uint32_t>(t.overruns);
    record.latency_us = static_cast<float>(t.latency_ns) * 1e-3F;
    record.cycle_us = static_cast<float>(t.previous_cycle_ns) * 1e-3F;
    record.q[0] = static_cast<float>(t.cycle);
    if (!writer.publish(record)) rejected.fetch_add(1);
    if (t.cycle + 1 == kCycles) {
      allocations.store(counter->count());
      counter.reset();
      self->request_stop();
    }
  });
  self = &loop;
  loop.start();
  while (loop.running()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  loop.stop();
  writer.stop();
  EXPECT_EQ(allocations.load(), 0U);
  EXPECT_EQ(rejected.load(), 0U);  // 300 records fit the ring even if the writer never ran
  const TelemetryStats s = writer.stats();
  EXPECT_EQ(s.published, kCycles);
  EXPECT_EQ(s.written, kCycles);
  const Csv csv = read_csv(s.current_file);
  ASSERT_EQ(csv.rows.size(), kCycles);
  for (std::size_t i = 0; i < kCycles; ++i) {
    EXPECT_EQ(csv.at(i, "cycle"), std::to_string(i));
    EXPECT_EQ(parse<float>(csv.at(i, "q_a")), static_cast<float>(i));
    EXPECT_GE(parse<float>(csv.at(i, "latency_us")), 0.0F);
  }
}

TEST(Telemetry, WriteErrorIsCountedAndPublishKeepsWorking) {
  TempDir dir;
  std::mt19937 rng(10);
  TelemetryWriter writer(options_in(dir, {"a", "b", "c"}));
  // Emulate a full disk: a 16 kB file size limit makes writes beyond it fail with EFBIG.
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  auto* old_handler = ::signal(SIGXFSZ, SIG_IGN);
  rlimit small = old;
  small.rlim_cur = 16 * 1024;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  writer.start();
  bool all_accepted = true;
  TelemetryRecord r = random_record(0, rng, 3);
  for (std::uint64_t c = 0; c < 2000; ++c) {
    r.cycle = c;
    all_accepted = writer.publish(r) && all_accepted;
    if (c % 100 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  writer.stop();
  ::setrlimit(RLIMIT_FSIZE, &old);
  ::signal(SIGXFSZ, old_handler);
  const TelemetryStats s = writer.stats();
  EXPECT_GE(s.write_errors, 1U);
  EXPECT_EQ(s.published, 2000U);
  EXPECT_LE(fs::file_size(s.current_file), 16U * 1024U);
  (void)all_accepted;  // drops are allowed; what matters is that nothing crashed
}

TEST(Telemetry, BadDirectoryGivesErrorNamingIt) {
  TempDir dir;
  fs::create_directories(dir.path());
  const fs::path file = dir.path() / "plain_file";
  std::ofstream(file) << "x";
  TelemetryOptions o;
  o.directory = file / "telemetry";
  try {
    TelemetryWriter writer(o);
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(o.directory.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("cannot be created"), std::string::npos) << e.what();
  }
  o.directory = file;  // exists but is a file
  try {
    TelemetryWriter writer(o);
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
  }
}

TEST(Telemetry, InvalidOptionsNameTheKeyAndValue) {
  TempDir dir;
  auto expect_invalid = [&](TelemetryOptions o, const std::string& key, const std::string& value) {
    try {
      TelemetryWriter writer(std::move(o));
      ADD_FAILURE() << "expected std::invalid_argument for " << key;
    } catch (const std::invalid_argument& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("'" + key + "'"), std::string::npos) << msg;
      EXPECT_NE(msg.find(value), std::string::npos) << msg;
      EXPECT_NE(msg.find("expected"), std::string::npos) << msg;
    }
  };
  TelemetryOptions base = options_in(dir, {"a"});
  TelemetryOptions o = base;
  o.decimation = 0;
  expect_invalid(o, "decimation", "0");
  o = base;
  o.max_files = 0;
  expect_invalid(o, "max_files", "0");
  o = base;
  o.max_file_bytes = 100;
  expect_invalid(o, "max_file_bytes", "100");
  o = base;
  o.basename = "a/b";
  expect_invalid(o, "basename", "a/b");
  o = base;
  o.joint_names = {"ok", "bad,name"};
  expect_invalid(o, "joint_names[1]", "bad,name");
  o = base;
  o.joint_names.assign(kTelemetryMaxJoints + 1, "j");
  expect_invalid(o, "joint_names", "33 names");
  EXPECT_FALSE(fs::exists(base.directory));  // nothing created for invalid options
}

}  // namespace
}  // namespace comand::daemon
