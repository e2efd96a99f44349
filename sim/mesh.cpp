#include "sim/mesh.hpp"

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <stdexcept>

namespace comand::sim {

std::optional<std::filesystem::path> resolve_mesh_path(const std::string& filename,
                                                       const std::filesystem::path& urdf_dir,
                                                       const std::vector<std::filesystem::path>& search_paths) {
  namespace fs = std::filesystem;
  auto existing = [](const fs::path& p) -> std::optional<fs::path> {
    std::error_code ec;
    if (fs::is_regular_file(p, ec)) return p.lexically_normal();
    return std::nullopt;
  };
  const std::string package = "package://";
  const std::string file = "file://";
  if (filename.rfind(package, 0) == 0) {
    const std::string rest = filename.substr(package.size());
    const std::size_t slash = rest.find('/');
    const std::string pkg = rest.substr(0, slash);
    const std::string inner = slash == std::string::npos ? std::string() : rest.substr(slash + 1);
    for (const fs::path& dir : search_paths) {
      if (auto p = existing(dir / pkg / inner)) return p;
      if (auto p = existing(dir / inner)) return p;
    }
    return std::nullopt;
  }
  if (filename.rfind(file, 0) == 0) return existing(fs::path(filename.substr(file.size())));
  const fs::path p(filename);
  if (p.is_absolute()) return existing(p);
  if (auto q = existing(urdf_dir / p)) return q;
  for (const fs::path& dir : search_paths)
    if (auto q = existing(dir / p)) return q;
  return std::nullopt;
}

namespace {

void collect(const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent, const Vec3& scale,
             std::vector<Vec3>& out) {
  const aiMatrix4x4 t = parent * node.mTransformation;
  for (unsigned i = 0; i < node.mNumMeshes; ++i) {
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[i]];
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D p = t * mesh.mVertices[v];
      out.push_back({scale[0] * p.x, scale[1] * p.y, scale[2] * p.z});
    }
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) collect(scene, *node.mChildren[c], t, scale, out);
}

}  // namespace

std::vector<Vec3> load_mesh_vertices(const std::filesystem::path& file, const Vec3& scale) {
  Assimp::Importer importer;
  // Collada files carry a unit; assimp applies it in the root transform (metres out).
  const aiScene* scene = importer.ReadFile(file.string(), aiProcess_JoinIdenticalVertices);
  if (scene == nullptr || scene->mRootNode == nullptr)
    throw std::runtime_error(file.string() + ": cannot read mesh: " + importer.GetErrorString());
  std::vector<Vec3> out;
  collect(*scene, *scene->mRootNode, aiMatrix4x4(), scale, out);
  if (out.empty()) throw std::runtime_error(file.string() + ": mesh has no vertices");
  return out;
}

}  // namespace comand::sim
