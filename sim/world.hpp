#pragma once
// The simulated world: the robot (Bullet btMultiBody, double precision) on a terrain, driven by
// joint torques only, with sensor models and scripted disturbances.
//
// Lifecycle: construct from a Scenario (loads URDF + robot.yaml, builds the world; throws on bad
// configuration) -> per control period: set_joint_torques(), step(), read_sensors(). Ground truth
// is for tests and reports only, never for the controller.
// step(), set_joint_torques(), read_sensors() and ground_truth() are noexcept; they do not throw,
// lock or log (Bullet may grow internal arrays the first time a new contact appears).
// Deterministic: the same scenario (seed) and torque sequence give bit-identical states.

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "sim/robot_description.hpp"
#include "sim/scenario.hpp"
#include "sim/terrain.hpp"

namespace comand::sim {

inline constexpr std::size_t kMaxFootContactPoints = 8;

// What the robot's sensors report for one control period. The joint arrays have one entry per
// joint of the world: make them with World::make_sensor_frame() (or fill once) and reading into
// them never allocates.
struct SensorFrame {
  std::uint64_t step{0};   // control period of the newest sample in this frame
  double time_s{0.0};
  std::size_t joint_count{0};
  std::vector<double> joint_position_rad;    // encoders (noise, quantisation)
  std::vector<double> joint_velocity_rad_s;
  std::vector<double> joint_torque_nm;       // applied actuator torque (after limits)
  Quat imu_orientation{0.0, 0.0, 0.0, 1.0};               // IMU frame in the world, x y z w
  Vec3 imu_angular_velocity_rad_s{0.0, 0.0, 0.0};         // IMU frame
  Vec3 imu_linear_acceleration_m_s2{0.0, 0.0, 0.0};       // specific force a - g, IMU frame
};

struct ContactPoint {
  Vec3 position_m{0.0, 0.0, 0.0};   // world, on the terrain surface
  Vec3 normal{0.0, 0.0, 1.0};       // world, from terrain into the robot
  Vec3 force_n{0.0, 0.0, 0.0};      // world, on the robot (normal + friction)
  double penetration_m{0.0};        // >= 0
};

struct FootContact {
  bool in_contact{false};
  std::size_t point_count{0};
  std::array<ContactPoint, kMaxFootContactPoints> points{};
  Vec3 force_n{0.0, 0.0, 0.0};      // total, world, averaged over the control period
  Vec3 cop_m{0.0, 0.0, 0.0};        // force-weighted centre of the contact points (world)
};

struct GroundTruth {
  std::uint64_t step{0};
  double time_s{0.0};
  // Base frame in the world: robot.yaml base_link (the pelvis), its axes turned onto the soles'
  // at the nominal posture when they differ (a backward pelvis frame), as control/ does.
  Pose base;
  Vec3 base_linear_velocity_m_s{};    // world, of the base link origin
  Vec3 base_angular_velocity_rad_s{}; // world
  Vec3 com_m{};                       // whole-body centre of mass, world
  Vec3 com_velocity_m_s{};
  Vec3 linear_momentum_kg_m_s{};
  double mass_kg{0.0};                // includes scenario extra masses
  std::size_t joint_count{0};
  std::vector<double> joint_position_rad;     // one per joint (World::make_ground_truth())
  std::vector<double> joint_velocity_rad_s;
  std::vector<double> joint_torque_nm;
  Pose left_sole, right_sole;         // sole frames in the world
  FootContact left_foot, right_foot;
  std::size_t other_contact_points{0};  // any contact of a non-foot link with the terrain
  int other_contact_link{-1};           // RobotDescription link index of the first such contact
  Vec3 other_contact_force_n{};
  std::size_t self_contact_points{0};   // robot-robot contacts (only with physics.self_collision)
  double max_penetration_m{0.0};
  std::uint64_t torque_saturations{0};  // joint-periods whose command was clipped to the limit
  // Largest |q_m − k q_l − b| over the mimic joints now (0 without any), rad or m.
  double mimic_error{0.0};
};

enum class SimStatus {
  ok,
  bad_input,  // wrong torque count or non-finite torque (nothing applied)
  unstable,   // the state became non-finite (world is unusable)
};

class World {
 public:
  // Loads scenario.robot_yaml and builds the world.
  explicit World(const Scenario& scenario);
  // Uses an already loaded robot description (the scenario's robot_yaml is ignored).
  World(const Scenario& scenario, RobotDescription robot);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  [[nodiscard]] const RobotDescription& robot() const noexcept { return robot_; }
  [[nodiscard]] const Scenario& scenario() const noexcept { return scenario_; }
  [[nodiscard]] const Terrain& terrain() const noexcept { return *terrain_; }
  [[nodiscard]] std::size_t joint_count() const noexcept { return robot_.joint_names.size(); }
  [[nodiscard]] const std::vector<std::string>& joint_names() const noexcept { return robot_.joint_names; }
  [[nodiscard]] int joint_index(std::string_view name) const noexcept;  // -1 if absent
  [[nodiscard]] double control_period_s() const noexcept { return scenario_.physics.control_period_s; }
  [[nodiscard]] double time_s() const noexcept;
  [[nodiscard]] std::uint64_t step_count() const noexcept { return step_; }

  // Torques held for the following step() (N m, joint order = joint_names()). Values beyond a
  // joint's effort limit are clipped (counted). Real-time safe.
  [[nodiscard]] SimStatus set_joint_torques(std::span<const double> torque_nm) noexcept;
  // Advances one control period (substeps physics steps) with the held torques. Real-time safe.
  [[nodiscard]] SimStatus step() noexcept;
  // Sensor readings (noise and delay applied as configured). Real-time safe (no allocation once
  // `out` has been sized: make_sensor_frame() or an earlier call).
  void read_sensors(SensorFrame& out) const noexcept;
  // Exact state and contacts; never for the controller. Real-time safe (as read_sensors).
  void ground_truth(GroundTruth& out) const noexcept;
  // Frames with their joint arrays sized for this world (configuration time).
  [[nodiscard]] SensorFrame make_sensor_frame() const;
  [[nodiscard]] GroundTruth make_ground_truth() const;

  // Test and scenario-runner helpers (configuration time, may allocate).
  // Sets joint positions/velocities and the base pose (GroundTruth::base's frame) and twist
  // (world), zeroes held torques.
  void set_state(const Pose& base, std::span<const double> q_rad, std::span<const double> qd_rad_s,
                 const Vec3& base_linear_velocity_m_s = {0, 0, 0},
                 const Vec3& base_angular_velocity_rad_s = {0, 0, 0});
  // Joint accelerations of the last physics step, (qd_new - qd_old) / h.
  void last_joint_accelerations(std::span<double> qdd_rad_s2) const noexcept;
  // Height of the collision surface under (x, y) by a ray cast into the Bullet world from z = 5 m
  // down to -5 m (NaN: none). For tests: the geometry physics really collides with.
  [[nodiscard]] double probe_ground_height_m(double x_m, double y_m) const;
  // Changes the ground friction now (as a scenario friction change would).
  void set_friction(double mu) noexcept;
  // Bytes of the full physical state (base, joints, held torques, time, RNG) for determinism checks.
  [[nodiscard]] std::vector<double> state_vector() const;

  struct Impl;

 private:
  // initial.feet_on_terrain: soles flat on the terrain under their nominal positions, base
  // upright at the nominal leg height above them (leg inverse kinematics, sim/world_ik.cpp).
  void place_feet_on_terrain(Pose& base_pose, std::vector<double>& q0);
  // Builds bodies, multibody, colliders, terrain and disturbances (sim/world_model.cpp).
  void build();
  // Initial posture and height: the lowest point of the feet's collision shapes on the terrain.
  void place_initial_state();

  Scenario scenario_;
  RobotDescription robot_;
  std::unique_ptr<Terrain> terrain_;
  std::unique_ptr<Impl> impl_;
  std::uint64_t step_{0};
};

}  // namespace comand::sim
