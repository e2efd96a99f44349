// The controller parameter registry (control/params.*): names, bounds, kinds, all-or-none updates,
// parameter files and their errors.
#include <gtest/gtest.h>

#include <set>
#include <string>

#include "control/params.hpp"

namespace comand::control {
namespace {

bool same_values(const ControllerConfig& a, const ControllerConfig& b) {
  for (const ParamSpec& s : controller_param_specs()) {
    if (s.get(a) != s.get(b)) return false;
  }
  return true;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(Params, NamesAreUniqueDottedAndDocumented) {
  std::set<std::string> names;
  for (const ParamSpec& s : controller_param_specs()) {
    EXPECT_TRUE(names.insert(s.name).second) << "duplicate " << s.name;
    EXPECT_NE(s.name.find('.'), std::string::npos) << s.name;
    EXPECT_FALSE(s.doc.empty()) << s.name;
    EXPECT_FALSE(s.unit.empty()) << s.name;
    EXPECT_LE(s.min, s.max) << s.name;
    EXPECT_EQ(find_controller_param(s.name), &s);
  }
  EXPECT_GT(names.size(), 60u);
  EXPECT_EQ(find_controller_param("wbc.nope"), nullptr);
}

TEST(Params, DefaultsAreWithinTheirBounds) {
  const ControllerConfig defaults;
  EXPECT_NO_THROW(validate(defaults));
  for (const ParamSpec& s : controller_param_specs()) {
    EXPECT_NO_THROW(check_param_value(s, s.get(defaults))) << s.name;
  }
}

TEST(Params, SetAndGetRoundTripEveryField) {
  ControllerConfig c;
  for (const ParamSpec& s : controller_param_specs()) {
    const double v = s.kind == ParamKind::kBoolean ? (s.get(c) != 0.0 ? 0.0 : 1.0)
                     : s.kind == ParamKind::kInteger ? s.min
                                                     : 0.5 * (s.min + s.max);
    ControllerConfig d = c;
    s.set(d, v);
    EXPECT_EQ(s.get(d), v) << s.name;
    // Only that one field changed.
    for (const ParamSpec& o : controller_param_specs()) {
      if (&o != &s) {
        EXPECT_EQ(o.get(d), o.get(c)) << s.name << " changed " << o.name;
      }
    }
  }
}

// The registry never offers a value the layers refuse (one parameter at a time, except the
// documented cross-field conditions swing_freeze_s < step_duration_s and
// min_step_width_m <= max_step_width_m).
TEST(Params, RegistryBoundsAreAcceptedByTheLayers) {
  for (const ParamSpec& s : controller_param_specs()) {
    for (const double v : {s.min, s.max}) {
      ControllerConfig c;
      s.set(c, v);
      if (s.name == "gait.swing_freeze_s" && v >= c.gait.mpc.step_duration_s) {
        EXPECT_THROW(validate(c), ParamError);
        continue;
      }
      if (s.name == "gait.mpc.step_duration_s" && v <= c.gait.swing_freeze_s) {
        EXPECT_THROW(validate(c), ParamError);
        continue;
      }
      // Cross-field: min_step_width_m <= max_step_width_m.
      if ((s.name == "gait.mpc.min_step_width_m" || s.name == "gait.mpc.max_step_width_m") &&
          c.gait.mpc.min_step_width_m > c.gait.mpc.max_step_width_m) {
        EXPECT_THROW(validate(c), ParamError);
        continue;
      }
      EXPECT_NO_THROW(validate(c)) << s.name << " = " << v;
    }
  }
}

TEST(Params, WithParamsAppliesAllOrNone) {
  const ControllerConfig base;
  const ControllerConfig c =
      with_controller_params(base, {{"wbc.w_sigma", 2000.0}, {"gait.com_kp.z", 80.0}, {"gait.mpc.horizon", 4.0}});
  EXPECT_EQ(c.wbc.w_sigma, 2000.0);
  EXPECT_EQ(c.gait.com_kp.z(), 80.0);
  EXPECT_EQ(c.gait.mpc.horizon, 4);
  EXPECT_EQ(c.gait.com_kp.x(), base.gait.com_kp.x());

  ControllerConfig target = base;
  const std::string msg = error_of([&] {
    target = with_controller_params(base, {{"wbc.w_sigma", 2000.0}, {"wbc.upper_kp", -1.0}});
  });
  EXPECT_NE(msg.find("wbc.upper_kp"), std::string::npos) << msg;
  EXPECT_NE(msg.find("-1"), std::string::npos) << msg;
  EXPECT_TRUE(same_values(target, base));  // nothing applied
}

TEST(Params, RefusesUnknownOutOfBoundsAndWrongKind) {
  const ControllerConfig base;
  std::string msg = error_of([&] { (void)with_controller_params(base, {{"wbc.w_sigm", 1.0}}); });
  EXPECT_NE(msg.find("unknown parameter 'wbc.w_sigm'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("did you mean 'wbc.w_sigma'"), std::string::npos) << msg;
  msg = error_of([&] { (void)with_controller_params(base, {{"gait.mpc.horizon", 2.5}}); });
  EXPECT_NE(msg.find("an integer in [1, 10]"), std::string::npos) << msg;
  msg = error_of([&] { (void)with_controller_params(base, {{"estimator.use_kalman", 2.0}}); });
  EXPECT_NE(msg.find("true or false"), std::string::npos) << msg;
  msg = error_of([&] { (void)with_controller_params(base, {{"wbc.friction_mu", 5.0}}); });
  EXPECT_NE(msg.find("wbc.friction_mu"), std::string::npos) << msg;
  msg = error_of([&] { (void)with_controller_params(base, {{"wbc.friction_mu", std::nan("")}}); });
  EXPECT_NE(msg.find("wbc.friction_mu"), std::string::npos) << msg;
  // Cross-field: the freeze time must be shorter than the step.
  msg = error_of([&] { (void)with_controller_params(base, {{"gait.swing_freeze_s", 1.0}}); });
  EXPECT_NE(msg.find("swing_freeze_s"), std::string::npos) << msg;
  EXPECT_EQ(get_controller_param(base, "wbc.w_sigma"), base.wbc.w_sigma);
  EXPECT_THROW((void)get_controller_param(base, "nope"), ParamError);
}

TEST(Params, YamlRoundTripOfEveryParameter) {
  ControllerConfig c;
  c.wbc.w_sigma = 1234.5;
  c.gait.swing_kp = Eigen::Vector3d(800.0, 810.0, 820.0);
  c.gait.mpc.weight_com_velocity = Eigen::Vector2d(3.25, 7.0);
  c.gait.mpc.horizon = 7;
  c.estimator.use_kalman = false;
  c.estimator.kf_accel_noise_m_s2 = 0.123456789012345;
  const std::string text = controller_params_yaml(c);
  const ControllerConfig back = parse_controller_params(text, "saved.yaml", ControllerConfig{});
  EXPECT_TRUE(same_values(back, c)) << text;
  EXPECT_NE(text.find("w_sigma: 1234.5"), std::string::npos);
}

TEST(Params, YamlAcceptsNestedDottedAndMixedKeys) {
  const ControllerConfig c = parse_controller_params(
      "wbc: {w_sigma: 500}\ngait.com_kp.x: 120\ngait:\n  mpc: {horizon: 3}\n  swing_kp: {z: 700}\n",
      "mixed.yaml", ControllerConfig{});
  EXPECT_EQ(c.wbc.w_sigma, 500.0);
  EXPECT_EQ(c.gait.com_kp.x(), 120.0);
  EXPECT_EQ(c.gait.mpc.horizon, 3);
  EXPECT_EQ(c.gait.swing_kp.z(), 700.0);
  EXPECT_EQ(c.gait.swing_kp.x(), ControllerConfig{}.gait.swing_kp.x());
  // An empty file keeps the base.
  EXPECT_TRUE(same_values(parse_controller_params("", "empty.yaml", c), c));
}

TEST(Params, YamlErrorsNameFileKeyAndValue) {
  const ControllerConfig base;
  auto err = [&](const std::string& text) {
    return error_of([&] { (void)parse_controller_params(text, "gains.yaml", base); });
  };
  std::string m = err("wbc: {w_sigmaa: 3}");
  EXPECT_NE(m.find("gains.yaml: key 'wbc.w_sigmaa': unknown parameter"), std::string::npos) << m;
  EXPECT_NE(m.find("did you mean 'wbc.w_sigma'"), std::string::npos) << m;
  m = err("wbc: {w_sigma: fast}");
  EXPECT_NE(m.find("key 'wbc.w_sigma'"), std::string::npos) << m;
  EXPECT_NE(m.find("'fast'"), std::string::npos) << m;
  m = err("wbc: {w_sigma: [1, 2]}");
  EXPECT_NE(m.find("got a list"), std::string::npos) << m;
  m = err("wbc: {w_sigma: 1e12}");
  EXPECT_NE(m.find("out of range"), std::string::npos) << m;
  EXPECT_NE(m.find("1e12"), std::string::npos) << m;
  m = err("gait: {com_kp: 100}");
  EXPECT_NE(m.find("key 'gait.com_kp': expected a map"), std::string::npos) << m;
  m = err("estimator: {use_kalman: maybe}");
  EXPECT_NE(m.find("expected true or false, got 'maybe'"), std::string::npos) << m;
  m = err("gait.mpc.horizon: 3\ngait: {mpc: {horizon: 4}}");
  EXPECT_NE(m.find("given twice"), std::string::npos) << m;
  // A map given twice is not merged (each half alone would be valid).
  m = err("wbc:\n  w_sigma: 1000\nwbc:\n  w_qdd: 0.001\n");
  EXPECT_NE(m.find("key 'wbc': given twice"), std::string::npos) << m;
  m = err("gait: {mpc: {horizon: 4}, mpc: {horizon: 5}}");
  EXPECT_NE(m.find("key 'gait.mpc': given twice"), std::string::npos) << m;
  m = err("wbc: [1, 2");
  EXPECT_NE(m.find("gains.yaml: not valid YAML"), std::string::npos) << m;
  m = err("- 1\n- 2\n");
  EXPECT_NE(m.find("expected a map of parameters at the top level"), std::string::npos) << m;
  m = err("gait: {swing_freeze_s: 0.5}");
  EXPECT_NE(m.find("gains.yaml"), std::string::npos) << m;
  EXPECT_NE(m.find("swing_freeze_s"), std::string::npos) << m;
  m = error_of([&] { (void)load_controller_params("/nonexistent/gains.yaml", base); });
  EXPECT_NE(m.find("/nonexistent/gains.yaml"), std::string::npos) << m;
}

}  // namespace
}  // namespace comand::control
