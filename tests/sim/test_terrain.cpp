// Terrain geometry: slope and rough heightfield match their parameters, and the surface Bullet
// collides with (probed by ray casts) is the one Terrain::height_m() describes.

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "sim/rng.hpp"
#include "sim/terrain.hpp"
#include "sim/world.hpp"
#include "tests/support/paths.hpp"

namespace {

using namespace comand::sim;

const RobotDescription& coman() {
  static const RobotDescription d =
      load_robot_description(comand::test::source_dir() / "config/robots/coman/robot.yaml");
  return d;
}

Scenario with_terrain(const TerrainSettings& t) {
  Scenario s;
  s.terrain = t;
  return s;
}

TEST(Terrain, SlopeRisesAtTheConfiguredAngleInTheConfiguredDirection) {
  for (const auto& [angle, dir] : {std::pair{10.0, 0.0}, {15.0, 30.0}, {-8.0, 120.0}}) {
    TerrainSettings t;
    t.kind = TerrainSettings::Kind::slope;
    t.slope_angle_deg = angle;
    t.slope_direction_deg = dir;
    World w(with_terrain(t), coman());
    const double a = angle * std::numbers::pi / 180.0, d = dir * std::numbers::pi / 180.0;
    Rng rng(3);
    for (int i = 0; i < 50; ++i) {
      const double x = 4.0 * (rng.uniform() - 0.5), y = 4.0 * (rng.uniform() - 0.5);
      const double expect = std::tan(a) * (x * std::cos(d) + y * std::sin(d));
      EXPECT_NEAR(w.probe_ground_height_m(x, y), expect, 1e-9) << angle << " " << dir;
      EXPECT_NEAR(w.terrain().height_m(x, y), expect, 1e-12);
    }
    // Measured angle along the direction and level across it.
    const double h1 = w.probe_ground_height_m(std::cos(d), std::sin(d));
    const double h0 = w.probe_ground_height_m(0.0, 0.0);
    EXPECT_NEAR(std::atan2(h1 - h0, 1.0) * 180.0 / std::numbers::pi, angle, 1e-7);
    EXPECT_NEAR(w.probe_ground_height_m(-std::sin(d), std::cos(d)), h0, 1e-9);
    // The robot starts with its lowest sole corner on the slope.
    GroundTruth g;
    w.ground_truth(g);
    double gap = 1e9;
    for (const Pose* sole : {&g.left_sole, &g.right_sole})
      for (double sx : {coman().soles[0].x_min_m, coman().soles[0].x_max_m})
        for (double sy : {coman().soles[0].y_min_m, coman().soles[0].y_max_m}) {
          // sole frames are level (upright robot): corners are translations in the yawed frame
          const double x = sole->translation[0] + sx, y = sole->translation[1] + sy;
          gap = std::min(gap, sole->translation[2] - w.terrain().height_m(x, y));
        }
    EXPECT_NEAR(gap, 0.0, 1e-9);
  }
}

TEST(Terrain, SlopeWithAStartIsFlatBeforeTheLineAndInclinedAfterIt) {
  for (const auto& [angle, dir] : {std::pair{15.0, 0.0}, {-10.0, 45.0}}) {
    TerrainSettings t;
    t.kind = TerrainSettings::Kind::slope;
    t.slope_angle_deg = angle;
    t.slope_direction_deg = dir;
    t.slope_has_start = true;
    t.slope_start_m = 0.5;
    World w(with_terrain(t), coman());
    const double a = angle * std::numbers::pi / 180.0, d = dir * std::numbers::pi / 180.0;
    Rng rng(4);
    for (int i = 0; i < 100; ++i) {
      const double x = 6.0 * (rng.uniform() - 0.5), y = 6.0 * (rng.uniform() - 0.5);
      const double along = x * std::cos(d) + y * std::sin(d);
      const double expect = along < 0.5 ? 0.0 : std::tan(a) * (along - 0.5);
      EXPECT_NEAR(w.probe_ground_height_m(x, y), expect, 1e-9) << angle << " at " << along;
      EXPECT_NEAR(w.terrain().height_m(x, y), expect, 1e-12);
    }
    // The robot at the origin starts on the flat part, soles at z = 0.
    GroundTruth g;
    w.ground_truth(g);
    EXPECT_NEAR(std::min(g.left_sole.translation[2], g.right_sole.translation[2]), 0.0, 1e-9);
  }
}

TerrainSettings rough(double amplitude, double corr, std::uint64_t seed) {
  TerrainSettings t;
  t.kind = TerrainSettings::Kind::rough;
  t.rough_amplitude_m = amplitude;
  t.rough_correlation_length_m = corr;
  t.rough_resolution_m = 0.02;
  t.rough_size_m = 8.0;
  t.rough_seed = seed;
  return t;
}

TEST(Terrain, RoughHeightfieldHasTheConfiguredAmplitudeAndCorrelationLength) {
  const double amp = 0.03, corr = 0.2;
  const Terrain t(rough(amp, corr, 11), 1);
  const int n = t.samples_x();
  ASSERT_EQ(n, 401);
  const auto& h = t.heights();
  auto at = [&](int i, int j) { return h[static_cast<std::size_t>(j) * static_cast<std::size_t>(n) + static_cast<std::size_t>(i)]; };
  // Statistics away from the patch edge (which ramps to zero over one correlation length).
  const int lo = 30, hi = n - 30;
  double sum = 0.0, sum2 = 0.0;
  int count = 0;
  for (int j = lo; j < hi; ++j)
    for (int i = lo; i < hi; ++i) {
      sum += at(i, j);
      sum2 += at(i, j) * at(i, j);
      ++count;
    }
  const double mean = sum / count;
  const double rms = std::sqrt(sum2 / count - mean * mean);
  RecordProperty("rms_m", std::to_string(rms));
  EXPECT_NEAR(rms, amp, 0.05 * amp);
  EXPECT_LT(std::abs(mean), 0.1 * amp);
  // Autocorrelation at lags l and 2 l (field spec: exp(-d^2 / (2 l^2))).
  auto corr_at = [&](int lag) {
    double c = 0.0;
    int m = 0;
    for (int j = lo; j < hi; ++j)
      for (int i = lo; i < hi - lag; ++i) {
        c += (at(i, j) - mean) * (at(i + lag, j) - mean) + (at(j, i) - mean) * (at(j, i + lag) - mean);
        m += 2;
      }
    return c / m / (rms * rms);
  };
  const int lag = static_cast<int>(std::lround(corr / 0.02));
  const double c1 = corr_at(lag), c2 = corr_at(2 * lag);
  RecordProperty("corr_at_l", std::to_string(c1));
  RecordProperty("corr_at_2l", std::to_string(c2));
  EXPECT_NEAR(c1, std::exp(-0.5), 0.06);
  EXPECT_NEAR(c2, std::exp(-2.0), 0.06);
  // Seeded: same seed same field, another seed another field.
  const Terrain same(rough(amp, corr, 11), 1);
  EXPECT_EQ(same.heights(), t.heights());
  const Terrain other(rough(amp, corr, 12), 1);
  EXPECT_NE(other.heights(), t.heights());
}

TEST(Terrain, BulletCollidesWithTheDescribedHeightfield) {
  TerrainSettings ts = rough(0.02, 0.15, 5);
  ts.rough_size_m = 3.0;
  World w(with_terrain(ts), coman());
  Rng rng(9);
  double max_err = 0.0;
  for (int i = 0; i < 400; ++i) {
    const double x = 2.8 * (rng.uniform() - 0.5), y = 2.8 * (rng.uniform() - 0.5);
    max_err = std::max(max_err, std::abs(w.probe_ground_height_m(x, y) - w.terrain().height_m(x, y)));
  }
  RecordProperty("max_probe_error_m", std::to_string(max_err));
  EXPECT_LT(max_err, 1e-9);
  // Outside the patch the safety floor catches the robot.
  EXPECT_NEAR(w.probe_ground_height_m(5.0, 0.0), w.terrain().floor_height_m(), 1e-9);
}

TEST(Terrain, FlatStartAreaIsFlat) {
  TerrainSettings ts = rough(0.03, 0.2, 2);
  ts.rough_flat_radius_m = 0.5;
  const Terrain t(ts, 1);
  for (double r : {0.0, 0.2, 0.45})
    for (double a : {0.0, 1.0, 2.5, 4.0}) EXPECT_EQ(t.height_m(r * std::cos(a), r * std::sin(a)), 0.0);
  double far = 0.0;
  for (double a = 0.0; a < 6.28; a += 0.1) far = std::max(far, std::abs(t.height_m(1.5 * std::cos(a), 1.5 * std::sin(a))));
  EXPECT_GT(far, 0.01);
}

TEST(Terrain, PdHeldRobotKeepsStandingOnRoughTerrain) {
  // 2 s of standing on a 0.02 m grid (flat start area): both feet keep their contacts. (With a
  // 0.05 m grid Bullet's box-triangle contacts leave one foot without support and the robot falls;
  // docs/simulator.md.)
  Scenario s;
  s.terrain = rough(0.02, 0.25, 4);
  s.terrain.rough_size_m = 4.0;
  s.terrain.rough_flat_radius_m = 0.3;
  World w(s, coman());
  GroundTruth g;
  std::vector<double> tau(w.joint_count(), 0.0);
  const auto& q0 = coman().nominal_posture_rad;
  for (int k = 0; k < 2000; ++k) {
    w.ground_truth(g);
    for (std::size_t j = 0; j < tau.size(); ++j) tau[j] = 300.0 * (q0[j] - g.joint_position_rad[j]) - 5.0 * g.joint_velocity_rad_s[j];
    ASSERT_EQ(w.set_joint_torques(tau), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    if (k >= 200) {
      w.ground_truth(g);
      ASSERT_GE(g.left_foot.point_count, 3U) << "step " << k;
      ASSERT_GE(g.right_foot.point_count, 3U) << "step " << k;
      ASSERT_EQ(g.other_contact_points, 0U) << "step " << k;
    }
  }
  EXPECT_GT(g.base.translation[2], 0.45);
  EXPECT_LT(g.max_penetration_m, 0.002);
}

TEST(Terrain, FootForcesOnAHeightfieldAreSteadyLikeOnAPlane) {
  // A PD-held robot standing still: the vertical force on each foot stays steady on a heightfield
  // as on a plane. One box on a heightfield has one manifold of at most 4 points for all the
  // triangles it touches; they thrashed from step to step and a foot's force jumped between 0 and
  // 800 N (standard deviation 45 N) until the soles were resolved by a grid of spheres.
  const auto force_spread = [](const TerrainSettings& terrain, std::size_t& min_points) {
    Scenario s;
    s.terrain = terrain;
    World w(s, coman());
    GroundTruth g;
    std::vector<double> tau(w.joint_count(), 0.0);
    const auto& q0 = coman().nominal_posture_rad;
    double sum[2] = {0, 0}, sq[2] = {0, 0};
    int n = 0;
    min_points = 1000;
    for (int k = 0; k < 1500; ++k) {
      w.ground_truth(g);
      for (std::size_t j = 0; j < tau.size(); ++j)
        tau[j] = 300.0 * (q0[j] - g.joint_position_rad[j]) - 5.0 * g.joint_velocity_rad_s[j];
      EXPECT_EQ(w.set_joint_torques(tau), SimStatus::ok);
      EXPECT_EQ(w.step(), SimStatus::ok);
      if (k < 500) continue;
      w.ground_truth(g);
      const double f[2] = {g.left_foot.force_n[2], g.right_foot.force_n[2]};
      for (int i = 0; i < 2; ++i) sum[i] += f[i], sq[i] += f[i] * f[i];
      min_points = std::min({min_points, g.left_foot.point_count, g.right_foot.point_count});
      ++n;
    }
    double spread = 0.0;
    for (int i = 0; i < 2; ++i) spread = std::max(spread, std::sqrt(std::max(0.0, sq[i] / n - (sum[i] / n) * (sum[i] / n))));
    return spread;
  };
  std::size_t plane_points = 0, field_points = 0;
  const double plane = force_spread(TerrainSettings{}, plane_points);
  TerrainSettings field = rough(0.02, 0.25, 11);
  field.rough_size_m = 4.0;
  field.rough_flat_radius_m = 0.4;
  const double heightfield = force_spread(field, field_points);
  RecordProperty("plane_force_sd_n", std::to_string(plane));
  RecordProperty("heightfield_force_sd_n", std::to_string(heightfield));
  EXPECT_LT(plane, 5.0);
  EXPECT_LT(heightfield, 5.0);
  EXPECT_GE(field_points, 6U);
}

TEST(Terrain, RobotStandsOnRoughTerrainWithoutInitialPenetration) {
  Scenario s;
  s.terrain = rough(0.02, 0.2, 4);
  s.terrain.rough_size_m = 3.0;
  World w(s, coman());
  ASSERT_EQ(w.step(), SimStatus::ok);
  GroundTruth g;
  w.ground_truth(g);
  EXPECT_LT(g.max_penetration_m, 0.002);
  EXPECT_GT(g.left_foot.point_count + g.right_foot.point_count, 0U);
}

}  // namespace
