#pragma once
// robot.yaml: what the controller needs beyond the URDF (config/robots/<robot>/robot.yaml, schema
// in docs/model.md). Loading checks keys and types; resolving against the Model checks every name
// (joints, links, frames), the leg chains and the posture limits. Errors are std::runtime_error
// naming the file, line, key, offending value and what was expected. Configuration time only.

#include "control/model.hpp"

#include <Eigen/Core>

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "control/side.hpp"

namespace comand::control {

// A leg is a chain of this many movable joints from the base link to the foot.
inline constexpr int kMinLegJoints = 5;
inline constexpr int kMaxLegJoints = 7;

struct FootDescription {
  std::string link;        // URDF link of the foot (moved by the last leg joint)
  std::string sole_frame;  // frame on the sole: x forward, y left, z up, origin on the contact plane
  // When set, sole_frame is a new frame at this pose in the foot link (not a URDF link).
  std::optional<Se3> sole_offset;
};

// Contact rectangle in the sole frame, m.
struct SoleRectangle {
  double x_min_m = 0.0;
  double x_max_m = 0.0;
  double y_min_m = 0.0;
  double y_max_m = 0.0;
};

// robot.yaml as plain data.
struct RobotDescription {
  std::filesystem::path source;  // the YAML file
  std::string name;
  std::filesystem::path urdf;    // resolved against the YAML file's folder
  std::string base_link;
  std::string imu_frame;
  // [kLeft], [kRight]: the leg's joints in chain order from the base link (5 to 7).
  std::array<std::vector<std::string>, 2> legs;
  std::vector<std::string> upper_body;  // held fixed while walking
  // False when robot.yaml has no `upper_body:` key: then every movable joint outside the legs is
  // the upper body, in URDF joint order (a robot without arms needs no key at all).
  bool upper_body_listed = true;
  std::array<FootDescription, 2> feet;
  std::array<SoleRectangle, 2> soles;   // [kLeft], [kRight], each in its sole frame
  // The rectangle the controller's contact constraints use for both feet: the one given for both,
  // or the intersection of the two when robot.yaml gives one per foot.
  SoleRectangle sole;
  std::vector<std::pair<std::string, double>> nominal_posture;  // joint -> rad, file order
  // `controller:` the robot's own controller parameter file (docs/parameters.md), resolved against
  // the YAML file's folder; empty: the built-in defaults. A daemon configuration's
  // controller_params or coman-scenario --params replace it.
  std::filesystem::path controller_params;
};

// The description resolved against a Model: indices for the real-time code.
struct RobotIndices {
  std::array<std::vector<int>, 2> leg_joints;  // model joint indices, chain order from the base
  std::vector<int> upper_body_joints;
  std::array<int, 2> foot_frames{};
  std::array<int, 2> sole_frames{};
  int imu_frame = -1;
  // Nominal standing configuration (nq): posture from the file (unlisted joints 0), base
  // orientation identity, base height such that the lower sole frame is at z = 0.
  Eigen::VectorXd nominal_q;
  // Base-frame axes in the base link's axes (ModelOptions::base_rotation the model was built with).
  Matrix3 base_rotation = Matrix3::Identity();
};

struct Robot {
  RobotDescription description;
  Model model;
  RobotIndices indices;
};

// Reads and type-checks robot.yaml (no URDF needed).
[[nodiscard]] RobotDescription load_robot_description(const std::filesystem::path& yaml_path);
[[nodiscard]] RobotDescription parse_robot_description(const std::string& yaml_text, const std::filesystem::path& source);

// Checks every name of the description against the model and computes the indices.
[[nodiscard]] RobotIndices resolve_robot(const RobotDescription& description, const Model& model);

// The model options robot.yaml implies: base link, sole frames given as offsets.
[[nodiscard]] ModelOptions model_options(const RobotDescription& description);

// Rotation of the base frame (in base-link axes) that aligns it with the mean sole orientation at
// the nominal posture of `indices`; identity when they already agree to 1e-9 rad.
[[nodiscard]] Matrix3 sole_aligned_base_rotation(const Model& model, const RobotIndices& indices);

// load_robot_description + Model::from_urdf_file(urdf, model_options) + resolve_robot; when the
// base link's axes differ from the soles' at the nominal posture (a pelvis frame pointing
// backward), the model is rebuilt with the base frame turned onto the soles
// (ModelOptions::base_rotation, docs/model.md). urdf_override replaces the `urdf:` file.
[[nodiscard]] Robot load_robot(const std::filesystem::path& yaml_path,
                               const std::optional<std::filesystem::path>& urdf_override = std::nullopt);

}  // namespace comand::control
