#pragma once
// A simulation scenario: robot, physics settings, terrain, initial posture, disturbances, sensor
// models and the velocity command profile that drives the controller. Parsed from YAML with strict
// validation (docs/scenarios.md); the defaults of every field are usable as-is from C++.

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace comand::sim {

struct PhysicsSettings {
  double control_period_s{0.001};   // one step() advances this much
  int substeps{1};                  // physics steps per control period
  int solver_iterations{20};        // sequential-impulse iterations per physics step
  double contact_erp{0.2};          // penetration recovery per step (Bullet m_erp2)
  std::array<double, 3> gravity_m_s2{0.0, 0.0, -9.81};
  bool fixed_base{false};           // pin the base link to the world (dynamics tests)
  bool joint_damping{true};         // URDF <dynamics damping> as viscous joint torque
  bool joint_friction{true};        // URDF <dynamics friction> as Coulomb joint friction
  bool self_collision{false};
};

struct TerrainSettings {
  enum class Kind { flat, slope, rough };
  Kind kind{Kind::flat};
  double friction{0.8};             // Coulomb μ between robot and ground
  // slope: the ground rises by angle in the horizontal direction direction (0 = +x, 90 = +y).
  double slope_angle_deg{0.0};
  double slope_direction_deg{0.0};
  // With a start: flat (z = 0) before distance start_m along the direction, inclined after it.
  bool slope_has_start{false};
  double slope_start_m{0.0};
  // rough: Gaussian random field, RMS height amplitude, correlation exp(-d²/(2 l²)).
  double rough_amplitude_m{0.01};
  double rough_correlation_length_m{0.2};
  double rough_resolution_m{0.02};   // grid spacing
  double rough_size_m{8.0};          // square patch edge, centred on the origin
  double rough_flat_radius_m{0.0};   // heights blend to 0 inside this radius (start area)
  std::uint64_t rough_seed{0};       // 0: derive from the scenario seed
};

struct InitialState {
  std::array<double, 2> base_xy_m{0.0, 0.0};
  double base_yaw_rad{0.0};
  double drop_height_m{0.0};        // lowest sole this high above the terrain at t = 0
  // Adapt the legs (inverse kinematics) so both soles lie flat on the terrain under their
  // nominal positions, the base upright at the nominal leg height (standing on a slope).
  bool feet_on_terrain{false};
  bool use_nominal_posture{true};   // robot.yaml nominal_posture, then the overrides below
  std::map<std::string, double> joint_positions_rad;  // overrides by joint name
};

struct Push {
  double start_s{0.0};
  double duration_s{0.0};
  std::string link;
  double force_n{0.0};
  std::array<double, 3> direction{1.0, 0.0, 0.0};  // world frame, normalised at configuration
  std::array<double, 3> offset_m{0.0, 0.0, 0.0};   // application point in the link frame
};

struct ExtraMass {
  std::string link;
  double mass_kg{0.0};
  std::array<double, 3> offset_m{0.0, 0.0, 0.0};   // in the link frame
};

struct FrictionChange {
  double time_s{0.0};
  double friction{0.8};
};

struct SensorNoise {
  double encoder_noise_std_rad{0.0};
  double encoder_resolution_rad{0.0};  // 0: no quantisation
  int encoder_delay_periods{0};
  double velocity_noise_std_rad_s{0.0};
  int velocity_delay_periods{0};
  double torque_noise_std_nm{0.0};
  int torque_delay_periods{0};
  double imu_orientation_noise_std_rad{0.0};    // per axis, small-angle rotation noise
  double imu_gyro_noise_std_rad_s{0.0};
  double imu_accel_noise_std_m_s2{0.0};
  int imu_delay_periods{0};
};

struct ActuatorSettings {
  int torque_delay_periods{0};  // a command takes effect this many control periods later
};

// A velocity set-point reached by a linear ramp that starts at time_s and lasts ramp_s.
struct CommandPoint {
  double time_s{0.0};
  double vx_m_s{0.0};
  double vy_m_s{0.0};
  double wz_rad_s{0.0};
  double ramp_s{0.0};
};

// Random steering (issue 12's long runs): from start_s on, a new set-point every period_s, each
// component drawn uniformly from its [lo, hi] and reached by a ramp of ramp_s. The draws come from
// the scenario seed (expand_random_command), so a run is reproducible and --seed varies it.
struct RandomCommand {
  double start_s{1.0};
  double period_s{5.0};
  double ramp_s{1.0};
  std::array<double, 2> vx_m_s{0.0, 0.0};
  std::array<double, 2> vy_m_s{0.0, 0.0};
  std::array<double, 2> wz_rad_s{0.0, 0.0};
};

struct VelocityCommand {
  double vx_m_s{0.0};
  double vy_m_s{0.0};
  double wz_rad_s{0.0};
};

// Command at time t (piecewise linear ramps; before the first point: zero). Real-time safe.
[[nodiscard]] VelocityCommand command_at(const std::vector<CommandPoint>& profile, double t_s) noexcept;

struct Scenario {
  std::string name;
  std::filesystem::path source;      // file it came from ("" when built in code)
  std::filesystem::path robot_yaml;  // absolute or relative to the working directory
  double duration_s{10.0};
  std::uint64_t seed{1};
  PhysicsSettings physics;
  TerrainSettings terrain;
  InitialState initial;
  std::vector<Push> pushes;
  std::vector<ExtraMass> extra_masses;
  std::vector<FrictionChange> friction_changes;
  SensorNoise sensors;
  ActuatorSettings actuators;
  std::vector<CommandPoint> command;
  std::optional<RandomCommand> random_command;  // exclusive with an explicit command list
  // Controller parameters of this robot setup, by registry name (docs/parameters.md), applied by
  // the scenario runner on top of its controller configuration. In file order.
  std::vector<std::pair<std::string, double>> controller_params;
};

// Regenerates `command` from `random_command` and `seed` (no-op without random_command). Called by
// parse_scenario; call it again after changing the seed.
void expand_random_command(Scenario& s);

// Parses a scenario file. Paths inside it are relative to the file. Throws std::runtime_error
// naming the file, key, value and what was expected.
[[nodiscard]] Scenario load_scenario(const std::filesystem::path& file);

// Same, from YAML text; `origin` names it in errors and `base_dir` resolves relative paths.
[[nodiscard]] Scenario parse_scenario(const std::string& yaml_text, const std::string& origin,
                                      const std::filesystem::path& base_dir);

}  // namespace comand::sim
