#include "daemon/web/mesh_files.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <stdexcept>

#include "sim/mesh.hpp"

namespace comand::daemon::web {

namespace fs = std::filesystem;

namespace {

std::optional<std::string> percent_decode(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '%') {
      out.push_back(s[i]);
      continue;
    }
    if (i + 2 >= s.size()) return std::nullopt;
    auto hex = [](char c) -> int {
      if (c >= '0' && c <= '9') return c - '0';
      if (c >= 'a' && c <= 'f') return c - 'a' + 10;
      if (c >= 'A' && c <= 'F') return c - 'A' + 10;
      return -1;
    };
    const int hi = hex(s[i + 1]), lo = hex(s[i + 2]);
    if (hi < 0 || lo < 0) return std::nullopt;
    out.push_back(static_cast<char>(hi * 16 + lo));
    i += 2;
  }
  return out;
}

// True when `file` (resolved) lies inside `dir` (resolved).
bool inside(const fs::path& file, const fs::path& dir) {
  std::error_code ec;
  const fs::path f = fs::canonical(file, ec);
  if (ec) return false;
  const fs::path d = fs::canonical(dir, ec);
  if (ec) return false;
  auto fi = f.begin();
  for (auto di = d.begin(); di != d.end(); ++di, ++fi) {
    if (fi == f.end() || *fi != *di) return false;
  }
  return fi != f.end();
}

}  // namespace

MeshRoots mesh_roots(const control::RobotDescription& description) {
  MeshRoots r;
  r.urdf_dir = description.urdf.parent_path();
  if (description.source.empty()) return r;
  const YAML::Node root = YAML::LoadFile(description.source.string());
  const YAML::Node meshes = root["meshes"];
  if (!meshes || !meshes.IsMap()) return r;  // the simulator names a malformed `meshes` itself
  const YAML::Node paths = meshes["paths"];
  if (!paths) return r;
  if (!paths.IsSequence()) {
    throw std::runtime_error("'" + description.source.string() + "': meshes.paths: expected a list of folders");
  }
  for (std::size_t i = 0; i < paths.size(); ++i) {
    if (!paths[i].IsScalar()) {
      throw std::runtime_error("'" + description.source.string() + "': meshes.paths[" + std::to_string(i) +
                               "]: expected a folder name");
    }
    const fs::path p = paths[i].as<std::string>();
    r.search_paths.push_back(p.is_absolute() ? p : description.source.parent_path() / p);
  }
  return r;
}

MeshFile resolve_mesh_request(std::string_view target, const MeshRoots& roots) {
  auto bad = [](std::string why) { return MeshFile{MeshLookup::kBadPath, {}, std::move(why)}; };
  constexpr std::string_view kPackage = "/mesh/package/", kUrdf = "/mesh/urdf/";
  const bool package = target.substr(0, kPackage.size()) == kPackage;
  const bool relative = target.substr(0, kUrdf.size()) == kUrdf;
  if (!package && !relative) return bad("expected /mesh/package/PKG/FILE or /mesh/urdf/FILE");
  const std::optional<std::string> rest = percent_decode(target.substr(package ? kPackage.size() : kUrdf.size()));
  if (!rest) return bad("malformed %-escape");
  std::size_t segments = 0;
  for (std::size_t pos = 0; pos <= rest->size();) {
    std::size_t end = rest->find('/', pos);
    if (end == std::string::npos) end = rest->size();
    const std::string_view seg = std::string_view(*rest).substr(pos, end - pos);
    if (seg.empty() || seg == "." || seg == ".." || seg.find_first_of(std::string_view("\\\0", 2)) != std::string_view::npos)
      return bad("path segments must be plain names");
    ++segments;
    pos = end + 1;
  }
  if (package && segments < 2) return bad("expected /mesh/package/PKG/FILE");
  std::string ext = fs::path(*rest).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const std::vector<std::string> kServed = {".stl", ".dae", ".obj", ".png", ".jpg", ".jpeg"};
  if (std::find(kServed.begin(), kServed.end(), ext) == kServed.end()) return bad("not a mesh or texture file");
  const std::optional<fs::path> found =
      sim::resolve_mesh_path(package ? "package://" + *rest : *rest, roots.urdf_dir, roots.search_paths);
  if (!found) return MeshFile{MeshLookup::kNotFound, {}, "no mesh folder holds it"};
  bool allowed = inside(*found, roots.urdf_dir) && !package;
  for (const fs::path& dir : roots.search_paths) allowed = allowed || inside(*found, dir);
  if (!allowed) return MeshFile{MeshLookup::kNotFound, {}, "outside the mesh folders"};
  return MeshFile{MeshLookup::kOk, *found, {}};
}

}  // namespace comand::daemon::web
