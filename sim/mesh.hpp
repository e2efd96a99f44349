#pragma once
// Mesh files for collision (STL, OBJ, DAE, anything Debian's assimp reads) and the URDF
// `package://` resolution. Configuration time only.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "sim/robot_description.hpp"

namespace comand::sim {

// Resolves a URDF mesh filename: `package://PKG/rest` is looked up as DIR/PKG/rest, then
// DIR/rest, for each search path; `file://ABS` is ABS; a relative name is taken relative to the
// URDF's folder, then to each search path. nullopt when no existing file matches.
[[nodiscard]] std::optional<std::filesystem::path> resolve_mesh_path(
    const std::string& filename, const std::filesystem::path& urdf_dir,
    const std::vector<std::filesystem::path>& search_paths);

// Every vertex of every mesh in the file, node transforms applied, multiplied by `scale` per axis
// (metres in the link's collision frame). Throws std::runtime_error naming the file when assimp
// cannot read it or it has no vertices.
[[nodiscard]] std::vector<Vec3> load_mesh_vertices(const std::filesystem::path& file, const Vec3& scale);

}  // namespace comand::sim
