// Controller gains scaled to the robot (controller.gains_from_model, control/gain_scaling.hpp,
// docs/new-robot.md "Derived defaults"): the project COMAN is the reference and keeps every
// built-in value bit for bit; COMAN scaled to 1.6 m / 90 kg gets each gain scaled by its rule.

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <string>

#include "control/controller.hpp"
#include "control/gain_scaling.hpp"
#include "control/params.hpp"
#include "tests/support/paths.hpp"

namespace {

using namespace comand::control;

const Robot& coman() {
  static const Robot r = load_robot(comand::test::source_dir() / "config/robots/coman/robot.yaml");
  return r;
}
const Robot& big() {
  static const Robot r = load_robot(comand::test::source_dir() / "tests/data/robots/coman_big/robot.yaml");
  return r;
}

// The parameters as the layers run them.
ControllerConfig effective(const Controller& c) {
  ControllerConfig e = c.config();
  e.gait = c.gait_generator().params();
  e.wbc = c.wbc().params();
  e.contact = c.contact_estimator().params();
  return e;
}

// Derived from the robot by other rules (CoM height, step geometry).
bool derived_otherwise(const std::string& name) {
  return name == "gait.mpc.com_height_m" || name == "gait.mpc.half_step_width_m" ||
         name == "gait.mpc.min_step_width_m" || name == "gait.mpc.max_step_length_m" ||
         name == "gait.mpc.max_step_width_m";
}

// Expected factor per scaled parameter (name prefix before the axis), from λ, μ, φ.
std::map<std::string, double> factors(double l, double m, double f) {
  std::map<std::string, double> x;
  for (const char* n : {"gait.com_kp", "gait.base_kp", "gait.swing_kp", "gait.swing_rot_kp", "wbc.upper_acc_kp"}) x[n] = 1.0 / l;
  for (const char* n : {"gait.com_kd", "gait.base_kd", "gait.swing_kd", "gait.swing_rot_kd", "wbc.upper_acc_kd", "wbc.stance_damping"})
    x[n] = 1.0 / std::sqrt(l);
  for (const char* n : {"gait.mpc.step_duration_s", "gait.start_shift_s", "gait.stop_shift_s", "gait.swing_freeze_s",
                        "gait.step_timing_resolution_s"})
    x[n] = std::sqrt(l);
  x["gait.swing_clearance_m"] = l;
  x["gait.mpc.weight_com_velocity"] = l;
  x["wbc.min_normal_force_n"] = m;
  x["contact.touchdown_force_n"] = m;
  x["wbc.w_force"] = 1.0 / (m * m);
  x["wbc.w_sigma"] = 1.0 / (m * m);
  x["wbc.w_torque"] = 1.0 / (m * l * m * l);
  x["wbc.w_moment"] = 1.0 / (m * l * m * l);
  x["wbc.yaw_friction_mu"] = f;
  x["wbc.cop_margin_m"] = f;
  return x;
}

double factor_of(const std::map<std::string, double>& x, const std::string& name) {
  for (const auto& [prefix, k] : x) {
    if (name == prefix || (name.rfind(prefix + ".", 0) == 0 && name.size() == prefix.size() + 2)) return k;
  }
  return 1.0;
}

TEST(GainScaling, ReferenceComanKeepsEveryBuiltInValueExactly) {
  const GainScaling s = gain_scaling(coman());
  EXPECT_EQ(s.length, 1.0);
  EXPECT_EQ(s.mass, 1.0);
  EXPECT_EQ(s.sole, 1.0);
  EXPECT_DOUBLE_EQ(s.leg_length_m, 0.517);
  EXPECT_DOUBLE_EQ(s.mass_kg, 32.1);
  EXPECT_DOUBLE_EQ(s.sole_length_m, 0.2);
  // Built-in defaults and the shipped gains file: the layers run the registry values bit for bit.
  const ControllerConfig builtin;
  const ControllerConfig shipped =
      load_controller_params(comand::test::source_dir() / "config/controller/coman.yaml", builtin);
  for (const ControllerConfig& cfg : {builtin, shipped}) {
    ASSERT_TRUE(cfg.gains_from_model);
    const ControllerConfig e = effective(Controller(coman(), cfg));
    for (const ParamSpec& p : controller_param_specs()) {
      if (derived_otherwise(p.name)) continue;
      EXPECT_EQ(p.get(e), p.get(cfg)) << p.name;
    }
  }
}

TEST(GainScaling, ComanFromPublishedStyleUrdfsRoundsToTheReference) {
  for (const char* r : {"coman_zoo", "coman_published"}) {
    const GainScaling s = gain_scaling(load_robot(comand::test::source_dir() / "tests/data/robots" / r / "robot.yaml"));
    EXPECT_EQ(s.length, 1.0) << r;
    EXPECT_EQ(s.mass, 1.0) << r;
    EXPECT_EQ(s.sole, 1.0) << r;
  }
}

TEST(GainScaling, ScaledComanGetsEachGainScaledByItsRule) {
  const GainScaling s = gain_scaling(big());
  // coman_big is COMAN × 1.693 in length and 90 kg (tests/data/robots/make_robots.py).
  EXPECT_NEAR(s.length, 1.693, 0.002);
  EXPECT_DOUBLE_EQ(s.mass_kg, 90.0);
  EXPECT_DOUBLE_EQ(s.mass, 90.0 / 32.1);  // ratio of the rounded masses
  EXPECT_NEAR(s.sole, 1.69, 1e-12);  // 0.338 m / 0.200 m
  const ControllerConfig cfg;
  const ControllerConfig e = effective(Controller(big(), cfg));
  const auto x = factors(s.length, s.mass, s.sole);
  int scaled = 0;
  for (const ParamSpec& p : controller_param_specs()) {
    if (derived_otherwise(p.name)) continue;
    const double k = factor_of(x, p.name);
    scaled += k != 1.0 ? 1 : 0;
    EXPECT_NEAR(p.get(e), k * p.get(cfg), 1e-12 * std::abs(k * p.get(cfg))) << p.name;
  }
  // every rule applied: 13 stiffnesses, 14 dampings, 5 times, clearance, 2 MPC velocity weights,
  // 2 force thresholds, 4 QP weights, 2 sole lengths
  EXPECT_EQ(scaled, 13 + 14 + 5 + 1 + 2 + 2 + 4 + 2);
  // The physical reading: the CoM stiffness is COMAN's relative to ω0² = g / leg length; the
  // 90 kg robot's step lasts 0.4 s × √1.693.
  EXPECT_NEAR(e.gait.com_kp.x(), 100.0 * 0.517 / 0.875, 1e-9);
  EXPECT_NEAR(e.gait.mpc.step_duration_s, 0.4 * std::sqrt(0.875 / 0.517), 1e-12);
  EXPECT_NEAR(e.contact.touchdown_force_n, 60.0 * 900.0 / 321.0, 1e-9);
}

TEST(GainScaling, OffTheLayersRunTheGivenValues) {
  ControllerConfig cfg;
  cfg.gains_from_model = false;
  const ControllerConfig e = effective(Controller(big(), cfg));
  for (const ParamSpec& p : controller_param_specs()) {
    if (derived_otherwise(p.name)) continue;
    EXPECT_EQ(p.get(e), p.get(cfg)) << p.name;
  }
  // A robot's own parameter file (robot.yaml `controller:`) can turn it off by name.
  const ControllerConfig f = parse_controller_params("controller: {gains_from_model: false}", "test", ControllerConfig{});
  EXPECT_FALSE(f.gains_from_model);
}

TEST(GainScaling, LiveAndStructuralChangesAreScaledToo) {
  ControllerConfig cfg;
  Controller c(big(), cfg);
  const GainScaling& s = c.gain_scaling();
  ControllerConfig live = cfg;
  live.gait.com_kp.x() = 50.0;
  live.wbc.w_torque = 2e-3;
  live.contact.touchdown_force_n = 30.0;
  ASSERT_TRUE(Controller::is_live_change(cfg, live));
  ASSERT_TRUE(c.set_live_params(live));
  EXPECT_NEAR(c.gait_generator().params().com_kp.x(), 50.0 / s.length, 1e-12);
  EXPECT_NEAR(c.wbc().params().w_torque, 2e-3 / std::pow(s.mass * s.length, 2), 1e-15);
  EXPECT_NEAR(c.contact_estimator().params().touchdown_force_n, 30.0 * s.mass, 1e-9);
  ControllerConfig structural = live;
  structural.gait.mpc.step_duration_s = 0.5;
  EXPECT_FALSE(Controller::is_live_change(live, structural));
  c.set_params(structural);
  EXPECT_NEAR(c.gait_generator().params().mpc.step_duration_s, 0.5 * std::sqrt(s.length), 1e-12);
  // Switching the scaling changes the footstep MPC's step duration: not a live change.
  ControllerConfig off = structural;
  off.gains_from_model = false;
  EXPECT_FALSE(Controller::is_live_change(structural, off));
  c.set_params(off);
  EXPECT_EQ(c.gait_generator().params().mpc.step_duration_s, 0.5);
  EXPECT_EQ(c.gait_generator().params().com_kp.x(), 50.0);
}

}  // namespace
