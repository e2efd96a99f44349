// Running campaigns (campaign/pool.*, database.*, results.*): rows in SQLite, resume after an
// interruption, determinism across runs and job counts, exports, summaries, shard merging.
// Uses tests/data/campaign/tiny_grid.yaml: three 1.2 s runs, one of which falls.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "campaign/campaign.hpp"
#include "campaign/database.hpp"
#include "campaign/pool.hpp"
#include "campaign/results.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/process.hpp"

namespace cc = comand::campaign;
namespace fs = std::filesystem;

namespace {

fs::path tmp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("comand_test_campaign_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

cc::Campaign tiny() { return cc::load_campaign(comand::test::source_dir() / "tests/data/campaign/tiny_grid.yaml"); }

cc::PoolOptions quiet(unsigned jobs) {
  cc::PoolOptions o;
  o.jobs = jobs;
  o.progress = cc::Progress::none;
  return o;
}

}  // namespace

// One test runs the campaign three ways (interrupted + resumed with one worker, in one go with two
// workers, in two slices merged) and compares them: 3 + 3 + 3 runs of 1.2 s simulated time.
TEST(CampaignRun, ResumeDeterminismRowsExportAndMerge) {
  const fs::path d = tmp_dir("run");
  const cc::Campaign c = tiny();
  const auto runs = cc::expand(c);
  ASSERT_EQ(runs.size(), 3U);

  // Interrupted after one run, then resumed: only the other two run.
  cc::Database a(d / "a.sqlite");
  cc::PoolOptions o = quiet(1);
  o.max_runs = 1;
  cc::PoolResult r = cc::run_pool(c, a, o);
  EXPECT_EQ(r.ran, 1U);
  EXPECT_FALSE(r.complete);
  EXPECT_EQ(a.count(), 1U);
  ASSERT_TRUE(a.find(runs[0].hash).has_value());
  o.max_runs = 0;
  r = cc::run_pool(c, a, o);
  EXPECT_EQ(r.skipped, 1U);
  EXPECT_EQ(r.ran, 2U);
  EXPECT_TRUE(r.complete);
  EXPECT_EQ(r.errors, 0U);
  EXPECT_EQ(a.count(), 3U);
  r = cc::run_pool(c, a, o);
  EXPECT_EQ(r.ran, 0U) << "a finished campaign runs nothing";
  EXPECT_EQ(r.skipped, 3U);

  // Rows: axes, report fields, commit, machine.
  const auto rows = a.rows();
  ASSERT_EQ(rows.size(), 3U);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(rows[i].hash, runs[i].hash);
    EXPECT_EQ(rows[i].status, "ok") << rows[i].error;
    EXPECT_EQ(rows[i].campaign, "tiny_grid");
    EXPECT_EQ(nlohmann::json::parse(rows[i].axes)["push.force_n"], runs[i].axes[0].second);
    EXPECT_FALSE(rows[i].commit.empty());
    EXPECT_EQ(rows[i].machine, cc::machine_name());
    EXPECT_GT(rows[i].wall_time_s, 0.0);
    const auto rep = nlohmann::json::parse(rows[i].report);
    EXPECT_EQ(rep["fell"].get<bool>(), rows[i].fell);
    EXPECT_FALSE(rep.contains("wall_time_s")) << "the stored report is the deterministic one";
    EXPECT_TRUE(nlohmann::json::parse(rows[i].timings).contains("wall_time_s"));
  }
  EXPECT_FALSE(rows[0].fell);
  EXPECT_NEAR(rows[0].sim_time_s, 1.2, 1e-6);
  EXPECT_FALSE(rows[1].fell);
  EXPECT_TRUE(rows[2].fell) << "400 N x 0.3 s on the torso knocks COMAN over";
  EXPECT_LT(rows[2].sim_time_s, 1.2);

  // The same campaign in one go with two workers: the same rows apart from timings.
  cc::Database b(d / "b.sqlite");
  r = cc::run_pool(c, b, quiet(2));
  EXPECT_EQ(r.ran, 3U);
  const cc::ExportOptions no_t{false};
  EXPECT_EQ(cc::export_csv(a, no_t), cc::export_csv(b, no_t));
  EXPECT_EQ(cc::export_json(a, no_t), cc::export_json(b, no_t));
  EXPECT_NE(cc::export_csv(a), cc::export_csv(b)) << "with timings the exports differ (wall time, slice)";

  // Two slices into shards, merged: the same rows again.
  for (std::size_t i = 0; i < 2; ++i) {
    cc::Database s(d / ("shard-" + std::to_string(i) + ".sqlite"));
    cc::PoolOptions so = quiet(1);
    so.slice = i;
    so.slice_count = 2;
    r = cc::run_pool(c, s, so);
    EXPECT_EQ(r.ran, i == 0 ? 2U : 1U);
    EXPECT_TRUE(s.meta("slice_done." + std::to_string(i) + "/2").has_value());
  }
  cc::Database m(d / "merged.sqlite");
  EXPECT_EQ(m.merge_from(d / "shard-0.sqlite"), 2U);
  EXPECT_EQ(m.merge_from(d / "shard-1.sqlite"), 1U);
  EXPECT_EQ(m.merge_from(d / "shard-1.sqlite"), 0U) << "merging twice adds nothing";
  EXPECT_EQ(cc::export_csv(a, no_t), cc::export_csv(m, no_t));

  // Export format: header with the axis column, one line per run.
  const std::string csv = cc::export_csv(a, no_t);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "hash,campaign,group,run_index,push.force_n,status,error,fell,fall_time_s,fall_reason,sim_time_s,"
            "distance_m,velocity_tracking_rmse,steps,max_tilt_deg,qp_failures,commit");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 4);
  const auto j = nlohmann::json::parse(cc::export_json(a));
  ASSERT_EQ(j.size(), 3U);
  EXPECT_EQ(j[2]["axes"]["push.force_n"], "400");
  EXPECT_TRUE(j[2]["report"]["fell"].get<bool>());

  // Summary: success rate per force, limit (5 N survived, 400 N fell).
  const std::string sum = cc::summary_markdown(a);
  EXPECT_NE(sum.find("3 runs, 2 survived, 1 fell, 0 errors"), std::string::npos) << sum;
  EXPECT_NE(sum.find("| push.force_n | 400 | 1 | 0 | 0.0 % |"), std::string::npos) << sum;
  const auto lim = cc::limits(a, "push.force_n");
  ASSERT_EQ(lim.size(), 1U);
  ASSERT_TRUE(lim[0].limit && lim[0].first_fall);
  EXPECT_DOUBLE_EQ(*lim[0].limit, 5.0);
  EXPECT_DOUBLE_EQ(*lim[0].first_fall, 400.0);

  // The command line on the same database: query and CSV export.
  const std::string bin = (comand::test::binary_dir() / "bin/coman-campaign").string();
  auto q = comand::test::run_command(bin + " query " + (d / "a.sqlite").string() +
                                     " 'SELECT COUNT(*) AS n, SUM(fell) AS f FROM runs'");
  EXPECT_EQ(q.status, 0) << q.out;
  EXPECT_EQ(q.out, "n\tf\n3\t1\n");
  q = comand::test::run_command(bin + " export " + (d / "a.sqlite").string() + " --csv --no-timings");
  EXPECT_EQ(q.status, 0);
  EXPECT_EQ(q.out, csv);

  // coman-plot on the same database: PNG files, and a clear error for an axis it does not have.
  const std::string plot = (comand::test::source_dir() / "scripts/coman-plot").string();
  const fs::path png = d / "map.png";
  q = comand::test::run_command(plot + " map " + (d / "a.sqlite").string() + " --x push.force_n --y push.force_n --out " + png.string());
  EXPECT_EQ(q.status, 0) << q.out;
  std::ifstream in(png, std::ios::binary);
  std::string magic(8, '\0');
  in.read(magic.data(), 8);
  EXPECT_EQ(magic, "\x89PNG\r\n\x1a\n");
  EXPECT_GT(fs::file_size(png), 5000U);
  q = comand::test::run_command(plot + " polar " + (d / "a.sqlite").string() + " --out " + (d / "p.png").string());
  EXPECT_EQ(q.status, 1);
  EXPECT_NE(q.out.find("--direction-axis 'push.direction_deg' is not an axis of this campaign (axes: push.force_n)"),
            std::string::npos) << q.out;
  fs::remove_all(d);
}

TEST(CampaignRun, WorkerErrorsAreRowsNotCrashes) {
  const fs::path d = tmp_dir("err");
  // A push on a link the robot does not have: parsing accepts it, building the world refuses it.
  const cc::Campaign c = cc::parse_campaign(
      "scenario: ../../../config/scenarios/walk_0p2_30s.yaml\nduration_s: 0.2\n"
      "push: {time_s: 0.1, link: NoSuchLink}\naxes: {push.force_n: [1]}\n",
      "err.yaml", comand::test::source_dir() / "tests/data/campaign");
  cc::Database db(d / "e.sqlite");
  const cc::PoolResult r = cc::run_pool(c, db, quiet(1));
  EXPECT_EQ(r.ran, 1U);
  EXPECT_EQ(r.errors, 1U);
  const auto rows = db.rows();
  ASSERT_EQ(rows.size(), 1U);
  EXPECT_EQ(rows[0].status, "error");
  EXPECT_NE(rows[0].error.find("NoSuchLink"), std::string::npos) << rows[0].error;
  fs::remove_all(d);
}

TEST(CampaignCli, BadCampaignFileExitsOneNamingTheKey) {
  const fs::path d = tmp_dir("cli");
  const fs::path f = d / "bad.yaml";
  std::ofstream(f) << "scenario: " << (comand::test::source_dir() / "config/scenarios/walk_0p2_30s.yaml").string()
                   << "\naxes: {push.force_n: [1]}\n";
  const std::string bin = (comand::test::binary_dir() / "bin/coman-campaign").string();
  const auto r = comand::test::run_command(bin + " " + f.string() + " --db " + (d / "x.sqlite").string());
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find(f.string() + ": key 'axes.push.force_n': sets 'push.force_n' but the campaign has no 'push:' section"),
            std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "x.sqlite")) << "nothing is created for a bad file";
  fs::remove_all(d);
}
