// Campaign files (campaign/campaign.*): strict parsing with errors naming file, key and value;
// grid, random and bisection expansion; resolved scenarios and parameters; stable run hashes.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <stdexcept>
#include <string>

#include "campaign/campaign.hpp"
#include "control/params.hpp"
#include "tests/support/paths.hpp"

namespace cc = comand::campaign;

namespace {

std::filesystem::path data_dir() { return comand::test::source_dir() / "tests/data/campaign"; }

// Parses campaign text as if it were tests/data/campaign/x.yaml.
cc::Campaign parse(const std::string& text) { return cc::parse_campaign(text, "x.yaml", data_dir()); }

std::string error_of(const std::string& text) {
  try {
    (void)parse(text);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

const std::string kHead = "scenario: ../../../config/scenarios/walk_0p2_30s.yaml\nduration_s: 2\n";

}  // namespace

TEST(CampaignFile, UnknownTopLevelKeyIsNamed) {
  const std::string e = error_of(kHead + "axis: {}\n");
  EXPECT_NE(e.find("x.yaml: key 'axis': unknown key (expected one of:"), std::string::npos) << e;
}

TEST(CampaignFile, MissingScenarioIsNamed) {
  EXPECT_NE(error_of("name: a\n").find("x.yaml: key 'scenario': missing"), std::string::npos);
  EXPECT_NE(error_of("scenario: nope.yaml\n").find("key 'scenario': value '"), std::string::npos);
}

TEST(CampaignFile, BadAxesAreNamed) {
  std::string e = error_of(kHead + "axes: {seed: {linspace: [0, 1]}}\n");
  EXPECT_NE(e.find("key 'axes.seed.linspace': value '[0, 1]' has the wrong shape"), std::string::npos) << e;
  e = error_of(kHead + "axes: {seed: {values: [1], uniform: [0, 1]}}\n");
  EXPECT_NE(e.find("key 'axes.seed': expected exactly one of"), std::string::npos) << e;
  e = error_of(kHead + "axes: {seed: {uniform: [0, 1]}}\n");
  EXPECT_NE(e.find("need mode: random"), std::string::npos) << e;
  e = error_of(kHead + "axes: {seed: []}\n");
  EXPECT_NE(e.find("key 'axes.seed': has no values"), std::string::npos) << e;
  e = error_of(kHead + "axes: {seed: 3}\n");
  EXPECT_NE(e.find("key 'axes.seed': value '3' is not a list"), std::string::npos) << e;
  e = error_of(kHead + "axes: {seed: {values: [1], step: 2}}\n");
  EXPECT_NE(e.find("key 'axes.seed.step': unknown key"), std::string::npos) << e;
}

TEST(CampaignFile, PushAxesNeedAPushSectionAndKnownFields) {
  std::string e = error_of(kHead + "axes: {push.force_n: [1]}\n");
  EXPECT_NE(e.find("key 'axes.push.force_n': sets 'push.force_n' but the campaign has no 'push:' section"),
            std::string::npos) << e;
  e = error_of(kHead + "push: {}\naxes: {push.strength: [1]}\n");
  EXPECT_NE(e.find("key 'axes.push.strength': unknown push field 'strength'"), std::string::npos) << e;
  e = error_of(kHead + "push: {force: 3}\n");
  EXPECT_NE(e.find("key 'push.force': unknown key"), std::string::npos) << e;
  e = error_of(kHead + "push: {}\naxes: {push.force_n: [abc]}\n");
  EXPECT_NE(e.find("key 'axes.push.force_n': value 'abc' is not a number"), std::string::npos) << e;
}

TEST(CampaignFile, UnknownControllerParameterGetsASuggestion) {
  const std::string e = error_of(kHead + "axes: {param.gait.com_kp.z2: [1]}\n");
  EXPECT_NE(e.find("unknown controller parameter 'gait.com_kp.z2' (did you mean 'gait.com_kp."), std::string::npos) << e;
  const std::string e2 = error_of(kHead + "axes: {param.gait.mpc.step_duration_s: [9]}\n");
  EXPECT_NE(e2.find("x.yaml (run param.gait.mpc.step_duration_s=9)"), std::string::npos) << e2;
  EXPECT_NE(e2.find("gait.mpc.step_duration_s"), std::string::npos) << e2;
}

TEST(CampaignFile, ScenarioKeysAreCheckedByTheScenarioParser) {
  // A value the scenario parser refuses: the error names the run and the scenario key.
  std::string e = error_of(kHead + "axes: {terrain.friction: [0.5, 99]}\n");
  EXPECT_EQ(e, "(no error)");  // only the first run is resolved at load time...
  EXPECT_THROW((void)cc::expand(parse(kHead + "axes: {terrain.friction: [0.5, 99]}\n")), std::runtime_error);
  try {
    (void)cc::expand(parse(kHead + "axes: {terrain.friction: [0.5, 99]}\n"));
  } catch (const std::exception& ex) {
    e = ex.what();
  }
  EXPECT_NE(e.find("x.yaml (run terrain.friction=99): key 'terrain.friction': value '99' out of range"), std::string::npos) << e;
  e = error_of(kHead + "axes: {terrain.frction: [0.5]}\n");
  EXPECT_NE(e.find("key 'terrain.frction': unknown key"), std::string::npos) << e;
  e = error_of(kHead + "axes:\n  pushes[3].force_n: [1]\n");
  EXPECT_NE(e.find("index 3 of 'pushes' does not exist"), std::string::npos) << e;
}

TEST(CampaignFile, ModeAndBisectionAreChecked) {
  EXPECT_NE(error_of(kHead + "mode: sweep\n").find("key 'mode': value 'sweep' is not one of grid, random, bisect"),
            std::string::npos);
  EXPECT_NE(error_of(kHead + "mode: random\n").find("key 'samples': missing"), std::string::npos);
  EXPECT_NE(error_of(kHead + "mode: bisect\n").find("key 'bisect': missing"), std::string::npos);
  const std::string e = error_of(kHead + "push: {}\nmode: bisect\nbisect: {axis: push.force_n, low: 5, high: 1, tolerance: 1}\n");
  EXPECT_NE(e.find("key 'bisect.high': value '1' must be > bisect.low"), std::string::npos) << e;
  EXPECT_NE(error_of(kHead + "bisect: {axis: a}\n").find("key 'bisect': only valid with mode: bisect"), std::string::npos);
}

TEST(CampaignExpand, GridIsTheCartesianProductFirstAxisSlowest) {
  const cc::Campaign c = cc::load_campaign(data_dir() / "expand_grid.yaml");
  const auto runs = cc::expand(c);
  ASSERT_EQ(runs.size(), 12U);
  std::set<std::string> hashes;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(runs[i].index, i);
    hashes.insert(runs[i].hash);
  }
  EXPECT_EQ(hashes.size(), 12U) << "every run has its own hash";
  // Run 7 = direction index 1 (90°), phase index 0 (0.0), force index 1 (20 N).
  const auto& r = runs[7];
  ASSERT_EQ(r.axes.size(), 3U);
  EXPECT_EQ(r.axes[0], (std::pair<std::string, std::string>{"push.direction_deg", "90"}));
  EXPECT_EQ(r.axes[1], (std::pair<std::string, std::string>{"push.phase", "0"}));
  EXPECT_EQ(r.axes[2], (std::pair<std::string, std::string>{"push.force_n", "20"}));
  EXPECT_EQ(runs[1].axes[1].second, "0");
  EXPECT_EQ(runs[2].axes[1].second, "0.25");
  EXPECT_EQ(runs[4].axes[1].second, "0.5");

  const comand::sim::Scenario s = cc::scenario_of(c, r);
  EXPECT_DOUBLE_EQ(s.duration_s, 2.0);
  EXPECT_EQ(s.seed, 7U);  // set: {seed: 7}
  ASSERT_EQ(s.pushes.size(), 1U);
  EXPECT_DOUBLE_EQ(s.pushes[0].force_n, 20.0);
  EXPECT_NEAR(s.pushes[0].direction[0], 0.0, 1e-12);
  EXPECT_NEAR(s.pushes[0].direction[1], 1.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.pushes[0].duration_s, 0.2);
  EXPECT_EQ(s.pushes[0].link, "DWYTorso");
  // Phase 0.5 of one step: the push starts half a step duration after push.time_s.
  const auto config = cc::config_of(c, runs[4]);
  const double step = comand::control::get_controller_param(config, "gait.mpc.step_duration_s");
  EXPECT_NEAR(cc::scenario_of(c, runs[4]).pushes[0].start_s, 1.0 + 0.5 * step, 1e-9);
  EXPECT_DOUBLE_EQ(comand::control::get_controller_param(config, "gait.com_kp.x"), 50.0);  // params:
}

TEST(CampaignExpand, ParameterAxesGoThroughTheRegistry) {
  const cc::Campaign c = parse(kHead + "axes: {param.gait.mpc.step_duration_s: [0.4, 0.6]}\n");
  const auto runs = cc::expand(c);
  ASSERT_EQ(runs.size(), 2U);
  EXPECT_NE(runs[0].params_yaml, runs[1].params_yaml);
  EXPECT_NE(runs[0].hash, runs[1].hash);
  EXPECT_EQ(runs[0].scenario_yaml, runs[1].scenario_yaml);
  EXPECT_DOUBLE_EQ(comand::control::get_controller_param(cc::config_of(c, runs[1]), "gait.mpc.step_duration_s"), 0.6);
}

TEST(CampaignExpand, LinkedKeysSetTogether) {
  const cc::Campaign c = parse(kHead + "axes:\n  delay:\n    keys: [sensors.encoder.delay_periods, sensors.imu.delay_periods]\n"
                                       "    values: [0, 4]\n");
  const auto runs = cc::expand(c);
  ASSERT_EQ(runs.size(), 2U);
  const auto s = cc::scenario_of(c, runs[1]);
  EXPECT_EQ(s.sensors.encoder_delay_periods, 4);
  EXPECT_EQ(s.sensors.imu_delay_periods, 4);
  EXPECT_EQ(s.sensors.velocity_delay_periods, 0);
}

TEST(CampaignExpand, RandomSamplesAreSeededAndInRange) {
  const std::string text = kHead + "mode: random\nsamples: 20\nseed: SEED\naxes:\n"
                                   "  terrain.friction: {uniform: [0.3, 0.9]}\n  seed: {integers: [1, 4]}\n"
                                   "  terrain.type: [flat]\n";
  auto with_seed = [&](const std::string& s) {
    std::string t = text;
    t.replace(t.find("SEED"), 4, s);
    return cc::expand(parse(t));
  };
  const auto a = with_seed("5"), b = with_seed("5"), d = with_seed("6");
  ASSERT_EQ(a.size(), 20U);
  std::set<std::string> seeds;
  bool differs = false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].hash, b[i].hash);
    differs = differs || a[i].hash != d[i].hash;
    const double mu = std::stod(a[i].axes[0].second);
    EXPECT_GE(mu, 0.3);
    EXPECT_LE(mu, 0.9);
    seeds.insert(a[i].axes[1].second);
  }
  EXPECT_TRUE(differs) << "another seed draws other samples";
  for (const auto& s : seeds) EXPECT_TRUE(s == "1" || s == "2" || s == "3" || s == "4") << s;
  EXPECT_GE(seeds.size(), 3U) << "20 draws cover most of 4 integers";
}

TEST(CampaignPlanner, BisectionFindsTheLimitPerGroup) {
  const cc::Campaign c = cc::load_campaign(data_dir() / "bisect.yaml");
  cc::Planner p(c);
  // Synthetic outcome: survives below 37.3 N forward, 101 N backward.
  std::size_t runs = 0;
  std::map<std::string, std::pair<double, double>> bounds;  // direction -> (max survived, min fell)
  while (!p.finished()) {
    auto r = p.next();
    ASSERT_TRUE(r.has_value()) << "nothing in flight, so a run must be ready";
    ++runs;
    ASSERT_EQ(r->axes.size(), 2U);
    const std::string dir = r->axes[0].second;
    const double f = std::stod(r->axes[1].second);
    const bool ok = f < (dir == "0" ? 37.3 : 101.0);
    auto& b = bounds.try_emplace(dir, -1.0, 1e9).first->second;
    if (ok) b.first = std::max(b.first, f);
    else b.second = std::min(b.second, f);
    p.report(*r, ok);
  }
  EXPECT_LE(runs, p.expected_total());
  ASSERT_EQ(bounds.size(), 2U);
  EXPECT_LE(bounds["0"].second - bounds["0"].first, 5.0);
  EXPECT_LT(bounds["0"].first, 37.3);
  EXPECT_GE(bounds["0"].second, 37.3);
  EXPECT_LE(bounds["180"].second - bounds["180"].first, 5.0);
  EXPECT_LT(bounds["180"].first, 101.0);
  EXPECT_GE(bounds["180"].second, 101.0);
}

TEST(CampaignPlanner, BisectionGroupsRunInParallelAndSlicesSplitGroups) {
  const cc::Campaign c = cc::load_campaign(data_dir() / "bisect.yaml");
  cc::Planner p(c);
  const auto a = p.next(), b = p.next();
  ASSERT_TRUE(a && b);
  EXPECT_NE(a->group, b->group) << "one run per group in flight";
  EXPECT_FALSE(p.next().has_value()) << "both groups wait for their first result";
  cc::Planner s0(c, 0, 2), s1(c, 1, 2);
  EXPECT_EQ(s0.next()->group, 0U);
  EXPECT_EQ(s1.next()->group, 1U);
  EXPECT_FALSE(s0.next().has_value());
}

TEST(CampaignPlanner, SlicesPartitionTheGrid) {
  const cc::Campaign c = cc::load_campaign(data_dir() / "expand_grid.yaml");
  std::set<std::string> all;
  for (std::size_t i = 0; i < 5; ++i) {
    cc::Planner p(c, i, 5);
    while (auto r = p.next()) {
      EXPECT_EQ(r->index % 5, i);
      EXPECT_TRUE(all.insert(r->hash).second);
    }
  }
  EXPECT_EQ(all.size(), 12U);
}

TEST(CampaignHash, SameCampaignSameHashes) {
  const auto a = cc::expand(cc::load_campaign(data_dir() / "expand_grid.yaml"));
  const auto b = cc::expand(cc::load_campaign(data_dir() / "expand_grid.yaml"));
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].hash, b[i].hash);
  EXPECT_EQ(cc::fnv1a_hex(""), "cbf29ce484222325");
  EXPECT_EQ(cc::fnv1a_hex("a"), "af63dc4c8601ec8c");
}
