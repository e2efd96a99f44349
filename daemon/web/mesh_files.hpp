#pragma once
// Mesh files of the robot's URDF for the live view's page (docs/viewer.md "Meshes"): the page asks
// for `package://PKG/rest` as /mesh/package/PKG/rest and for a name relative to the URDF as
// /mesh/urdf/rest; the server resolves them the way the simulator does (sim/mesh.hpp:
// robot.yaml `meshes.paths`, the URDF's folder) and serves only mesh and texture files that lie
// inside those folders (after resolving symbolic links). Not real-time code.

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "control/robot_description.hpp"

namespace comand::daemon::web {

// The folders meshes may come from.
struct MeshRoots {
  std::filesystem::path urdf_dir;                    // relative mesh names
  std::vector<std::filesystem::path> search_paths;   // robot.yaml meshes.paths (absolute)
};

// The URDF's folder and robot.yaml's `meshes.paths` (relative to robot.yaml). Throws
// std::runtime_error naming the file and key when `meshes.paths` is malformed.
[[nodiscard]] MeshRoots mesh_roots(const control::RobotDescription& description);

enum class MeshLookup { kOk, kBadPath, kNotFound };

struct MeshFile {
  MeshLookup result = MeshLookup::kNotFound;
  std::filesystem::path file;  // kOk: the file to serve
  std::string reason;          // otherwise: why (for the reply)
};

// An HTTP target below /mesh/ (percent-encoded, without the query): kBadPath for anything but
// /mesh/package/PKG/rest or /mesh/urdf/rest with plain segments (no "..", ".", empty segments,
// backslashes, NUL or malformed %-escapes) and a mesh or texture extension (.stl .dae .obj .png
// .jpg .jpeg); kNotFound when no folder holds it or the file found lies outside every folder.
[[nodiscard]] MeshFile resolve_mesh_request(std::string_view target, const MeshRoots& roots);

}  // namespace comand::daemon::web
