#pragma once
// The simulator's own reading of a robot: URDF (urdfdom) + robot.yaml, flattened into a tree of
// links in parent-before-child order. Built once while configuring; never used in the step.
// The simulator builds its world from this, not from control/ (the world must not peek at the
// controller's model). The rules (joint types, base link, inertia floor, mimic joints, legs) are
// the same as control/'s model loader (docs/model.md, "Rules shared by model and simulator").

#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace comand::sim {

using Vec3 = std::array<double, 3>;
using Quat = std::array<double, 4>;  // x, y, z, w (unit)

// Rigid transform child-in-parent: p_parent = R(rotation) p_child + translation.
struct Pose {
  Vec3 translation{0.0, 0.0, 0.0};
  Quat rotation{0.0, 0.0, 0.0, 1.0};
};

// A collision shape in its link frame: a primitive, or a mesh used as its convex hull.
struct CollisionPrimitive {
  enum class Kind { box, cylinder, sphere, convex_hull };
  Kind kind{Kind::box};
  Vec3 box_size_m{0.0, 0.0, 0.0};  // full edge lengths (box)
  double radius_m{0.0};             // cylinder, sphere
  double length_m{0.0};             // cylinder, along its z axis
  std::vector<Vec3> points_m;       // convex_hull: mesh vertices (scaled), link frame after origin
  std::filesystem::path mesh_file;  // convex_hull: the resolved file it came from
  Pose origin;
};

enum class JointKind { root, revolute, continuous, prismatic, fixed };

[[nodiscard]] inline bool is_movable(JointKind k) noexcept {
  return k == JointKind::revolute || k == JointKind::continuous || k == JointKind::prismatic;
}

// One URDF link with the joint that attaches it to its parent (root: no joint).
struct LinkDescription {
  std::string name;
  int parent{-1};                    // index into RobotDescription::links, -1 for the root
  JointKind joint_kind{JointKind::root};
  std::string joint_name;
  Pose joint_origin;                 // joint frame in the parent link frame
  Vec3 axis{0.0, 0.0, 1.0};          // unit, in the joint (= child link) frame
  double lower_rad{0.0};             // rad (m for prismatic); -inf for continuous
  double upper_rad{0.0};             // rad (m for prismatic); +inf for continuous
  double effort_nm{0.0};             // N m (N for prismatic)
  double velocity_rad_s{0.0};
  double damping_nms_rad{0.0};       // viscous, N m s/rad
  double friction_nm{0.0};           // Coulomb, N m
  // URDF <mimic joint= multiplier= offset=> as written (empty: none); RobotDescription::mimics
  // holds the resolved relation.
  std::string mimic_joint;
  double mimic_multiplier{1.0};
  double mimic_offset{0.0};
  double mass_kg{0.0};
  Pose inertial_origin;              // CoM frame in the link frame
  std::array<double, 6> inertia_kgm2{0.0, 0.0, 0.0, 0.0, 0.0, 0.0};  // ixx ixy ixz iyy iyz izz, CoM frame
  std::vector<CollisionPrimitive> collisions;
  // Collision mesh file names (as written in the URDF) that were not found and left out.
  std::vector<std::string> missing_meshes;
};

// A mimic joint resolved onto its independent leader (chains composed):
// q[joint] = multiplier * q[leader] + offset. The simulator couples the two with a gear
// constraint; the mimic joint has no actuator (a bus plan cannot name it).
struct MimicJoint {
  int joint{-1};   // joint index (RobotDescription::joint_names)
  int leader{-1};  // joint index of the independent joint it follows
  double multiplier{1.0};
  double offset{0.0};
};

struct FootDescription {
  std::string link;
  std::string sole_frame;
};

// Contact rectangle in a sole frame, m.
struct SoleRectangle {
  double x_min_m{0.0}, x_max_m{0.0}, y_min_m{0.0}, y_max_m{0.0};
};

// How mesh collisions are found (robot.yaml `meshes`).
struct MeshOptions {
  // Folders searched for `package://PKG/rest`: DIR/PKG/rest, then DIR/rest. Relative mesh file
  // names are resolved against the URDF's folder first.
  std::vector<std::filesystem::path> search_paths;
  // A collision mesh file that cannot be found (robot.yaml `meshes.missing`): `warn` (the default)
  // leaves that collision out with a warning naming the link and the file; `error` refuses it.
  // On a foot (its link or a link fixed to it) a missing mesh is always an error
  // (load_robot_description), unless collision_boxes replaces that link's collision.
  enum class Missing { warn, error };
  Missing missing = Missing::warn;
};

struct RobotDescription {
  std::string name;
  std::filesystem::path urdf_path;
  std::vector<LinkDescription> links;  // parent before child; links[0] is the URDF root link
  int base_link{0};                    // floating-base link (the root or rigidly fixed to it)
  // Movable joints in URDF document order: index = joint index of the simulator API.
  std::vector<std::string> joint_names;
  std::vector<int> joint_link;         // link index whose parent joint is joint i
  std::vector<MimicJoint> mimics;      // the mimic joints, in joint order
  std::string imu_frame;
  FootDescription left_foot;
  FootDescription right_foot;
  std::array<SoleRectangle, 2> soles{};  // [0] left, [1] right, in their sole frames
  std::vector<double> nominal_posture_rad;  // per joint, 0 where robot.yaml lists none
  std::vector<std::string> warnings;   // non-fatal findings while loading (skipped meshes, inertia floor)

  [[nodiscard]] int link_index(const std::string& link_name) const noexcept;   // -1 if absent
  [[nodiscard]] int joint_index(const std::string& joint_name) const noexcept; // -1 if absent
  [[nodiscard]] double total_mass_kg() const noexcept;
  // Sets the mimic joints of a joint vector (size joint_names) from their leaders; rates: offset 0.
  void apply_mimic(std::vector<double>& q, bool rates = false) const noexcept;
  [[nodiscard]] const FootDescription& foot(int side) const noexcept { return side == 0 ? left_foot : right_foot; }
};

// Loads robot.yaml and the URDF it names (relative to the yaml file). Throws std::runtime_error
// naming the file, key and value on anything malformed or inconsistent (unknown names, a missing
// mesh on a foot or, with meshes.missing: error, anywhere, a mimic joint whose leader is missing or fixed or that is part of a mimic cycle, a
// floating/planar joint, a base link behind a movable joint).
[[nodiscard]] RobotDescription load_robot_description(const std::filesystem::path& robot_yaml);

// Loads only a URDF (no robot.yaml: feet/IMU/sole fields stay empty; no foot check for meshes).
[[nodiscard]] RobotDescription load_urdf_description(const std::filesystem::path& urdf,
                                                     const MeshOptions& meshes = {});

// Names of the movable (revolute, continuous, prismatic) joints in document order, from the
// <joint> elements directly under <robot> (urdfdom keeps joints in a name-sorted map; joints named
// inside <transmission>, <gazebo> or comments are not joints of the tree).
[[nodiscard]] std::vector<std::string> urdf_movable_joint_order(const std::filesystem::path& urdf);

// Lowest principal moment a movable body may have: that of a solid sphere of this radius with the
// body's mass (0.4 m r^2). Bodies below it are raised to it (warning); zero inertia makes Bullet
// diverge. control/ applies the same floor.
inline constexpr double kMinInertiaRadius_m = 0.005;

}  // namespace comand::sim
