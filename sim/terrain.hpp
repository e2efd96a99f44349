#pragma once
// Ground geometry: flat plane, inclined plane, or a seeded rough heightfield (Gaussian random
// field). height_m() is the exact surface the physics collides with (the heightfield's own
// triangulation), so tests and initial placement agree with contact geometry.

#include <cstdint>
#include <vector>

#include "sim/scenario.hpp"

namespace comand::sim {

class Terrain {
 public:
  // Builds the geometry (rough: generates the grid). Throws on invalid settings.
  Terrain(const TerrainSettings& settings, std::uint64_t scenario_seed);

  [[nodiscard]] TerrainSettings::Kind kind() const noexcept { return settings_.kind; }
  [[nodiscard]] const TerrainSettings& settings() const noexcept { return settings_; }

  // Surface height at (x, y), world frame. Outside a rough patch: the safety floor. Real-time safe.
  [[nodiscard]] double height_m(double x_m, double y_m) const noexcept;

  // Plane terrains: unit normal (flat: +z).
  [[nodiscard]] std::array<double, 3> plane_normal() const noexcept;

  // Unit normal of the surface height_m() describes at (x, y): the normal of the heightfield
  // triangle under the point (rough), the plane's (flat, slope; a slope's kink belongs to the
  // incline). Real-time safe.
  [[nodiscard]] std::array<double, 3> surface_normal(double x_m, double y_m) const noexcept;

  // Rough terrain grid: cells_x() * cells_y() samples, sample (i, j) at
  // x = (i - (nx - 1) / 2) * resolution, y = (j - (ny - 1) / 2) * resolution, stored at j * nx + i.
  [[nodiscard]] int samples_x() const noexcept { return nx_; }
  [[nodiscard]] int samples_y() const noexcept { return ny_; }
  [[nodiscard]] double resolution_m() const noexcept { return settings_.rough_resolution_m; }
  [[nodiscard]] const std::vector<double>& heights() const noexcept { return heights_; }
  [[nodiscard]] double min_height_m() const noexcept { return min_h_; }
  [[nodiscard]] double max_height_m() const noexcept { return max_h_; }
  // Rough terrain: a plane 1 mm below the lowest sample catches anything leaving the patch.
  [[nodiscard]] double floor_height_m() const noexcept { return min_h_ - 1e-3; }

 private:
  void generate_rough(std::uint64_t seed);

  TerrainSettings settings_;
  int nx_{0};
  int ny_{0};
  std::vector<double> heights_;
  double min_h_{0.0};
  double max_h_{0.0};
};

}  // namespace comand::sim
