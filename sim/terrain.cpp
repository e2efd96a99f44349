#include "sim/terrain.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "sim/rng.hpp"

namespace comand::sim {

Terrain::Terrain(const TerrainSettings& settings, std::uint64_t scenario_seed) : settings_(settings) {
  if (!(settings_.friction >= 0.0))
    throw std::runtime_error("terrain: friction must be >= 0, got " + std::to_string(settings_.friction));
  if (settings_.kind == TerrainSettings::Kind::slope && !(std::abs(settings_.slope_angle_deg) < 60.0))
    throw std::runtime_error("terrain.slope.angle_deg: expected |angle| < 60, got " +
                             std::to_string(settings_.slope_angle_deg));
  if (settings_.kind == TerrainSettings::Kind::rough) {
    const std::uint64_t seed =
        settings_.rough_seed != 0 ? settings_.rough_seed : (scenario_seed * 0x9E3779B97F4A7C15ULL + 17U);
    generate_rough(seed);
  }
}

void Terrain::generate_rough(std::uint64_t seed) {
  const double dx = settings_.rough_resolution_m;
  if (!(dx > 0.0) || !(settings_.rough_size_m > 2.0 * dx))
    throw std::runtime_error("terrain.rough: size_m must exceed two cells of resolution_m");
  const int n = static_cast<int>(std::lround(settings_.rough_size_m / dx)) + 1;
  nx_ = ny_ = n;
  // White noise on a padded grid, then a separable Gaussian filter of std s = l / sqrt(2) so the
  // field's autocorrelation is exp(-d^2 / (2 l^2)).
  const double s_cells = settings_.rough_correlation_length_m / std::numbers::sqrt2 / dx;
  const int r = std::max(1, static_cast<int>(std::ceil(3.0 * s_cells)));
  const int np = n + 2 * r;
  std::vector<double> noise(static_cast<std::size_t>(np) * static_cast<std::size_t>(np));
  Rng rng(seed);
  for (double& v : noise) v = rng.gaussian();
  std::vector<double> kernel(static_cast<std::size_t>(2 * r + 1));
  for (int k = -r; k <= r; ++k)
    kernel[static_cast<std::size_t>(k + r)] = std::exp(-0.5 * (k * k) / std::max(s_cells * s_cells, 1e-12));
  auto at = [](std::vector<double>& a, int w, int i, int j) -> double& {
    return a[static_cast<std::size_t>(j) * static_cast<std::size_t>(w) + static_cast<std::size_t>(i)];
  };
  std::vector<double> tmp(static_cast<std::size_t>(n) * static_cast<std::size_t>(np));  // n wide, np tall
  for (int j = 0; j < np; ++j)
    for (int i = 0; i < n; ++i) {
      double acc = 0.0;
      for (int k = -r; k <= r; ++k) acc += kernel[static_cast<std::size_t>(k + r)] * at(noise, np, i + r + k, j);
      at(tmp, n, i, j) = acc;
    }
  heights_.assign(static_cast<std::size_t>(n) * static_cast<std::size_t>(n), 0.0);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      double acc = 0.0;
      for (int k = -r; k <= r; ++k) acc += kernel[static_cast<std::size_t>(k + r)] * at(tmp, n, i, j + r + k);
      at(heights_, n, i, j) = acc;
    }
  // Normalise: zero mean, RMS = amplitude over the patch.
  double mean = 0.0;
  for (double h : heights_) mean += h;
  mean /= static_cast<double>(heights_.size());
  double var = 0.0;
  for (double h : heights_) var += (h - mean) * (h - mean);
  const double rms = std::sqrt(var / static_cast<double>(heights_.size()));
  const double scale = rms > 0.0 ? settings_.rough_amplitude_m / rms : 0.0;
  const double half = 0.5 * (n - 1) * dx;
  const double blend_w = std::max(settings_.rough_correlation_length_m, 2.0 * dx);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      double& h = at(heights_, n, i, j);
      h = (h - mean) * scale;
      if (settings_.rough_flat_radius_m > 0.0) {
        const double x = i * dx - half, y = j * dx - half;
        const double u = std::clamp((std::hypot(x, y) - settings_.rough_flat_radius_m) / blend_w, 0.0, 1.0);
        h *= u * u * (3.0 - 2.0 * u);  // smoothstep from flat start area to full roughness
      }
    }
  // The patch edge ramps to 0 over one correlation length so the outside (height 0) joins smoothly.
  const int edge = std::max(1, static_cast<int>(std::ceil(blend_w / dx)));
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int d = std::min({i, j, n - 1 - i, n - 1 - j});
      if (d < edge) {
        const double u = static_cast<double>(d) / edge;
        at(heights_, n, i, j) *= u * u * (3.0 - 2.0 * u);
      }
    }
  const auto [lo, hi] = std::minmax_element(heights_.begin(), heights_.end());
  min_h_ = std::min(*lo, 0.0);
  max_h_ = std::max(*hi, 0.0);
}

double Terrain::height_m(double x, double y) const noexcept {
  switch (settings_.kind) {
    case TerrainSettings::Kind::flat:
      return 0.0;
    case TerrainSettings::Kind::slope: {
      const double a = settings_.slope_angle_deg * std::numbers::pi / 180.0;
      const double d = settings_.slope_direction_deg * std::numbers::pi / 180.0;
      const double along = x * std::cos(d) + y * std::sin(d);
      if (!settings_.slope_has_start) return std::tan(a) * along;
      return along < settings_.slope_start_m ? 0.0 : std::tan(a) * (along - settings_.slope_start_m);
    }
    case TerrainSettings::Kind::rough: {
      const double dx = settings_.rough_resolution_m;
      const double half = 0.5 * (nx_ - 1) * dx;
      const double fx = (x + half) / dx, fy = (y + half) / dx;
      if (fx < 0.0 || fy < 0.0 || fx > nx_ - 1 || fy > ny_ - 1) return floor_height_m();
      int i = static_cast<int>(fx), j = static_cast<int>(fy);
      i = std::min(i, nx_ - 2);
      j = std::min(j, ny_ - 2);
      const double u = fx - i, v = fy - j;
      auto h = [&](int a, int b) {
        return heights_[static_cast<std::size_t>(b) * static_cast<std::size_t>(nx_) + static_cast<std::size_t>(a)];
      };
      // Bullet's default split of a quad: triangles (i,j)-(i,j+1)-(i+1,j) and (i+1,j)-(i,j+1)-(i+1,j+1).
      if (u + v <= 1.0) return h(i, j) + u * (h(i + 1, j) - h(i, j)) + v * (h(i, j + 1) - h(i, j));
      return h(i + 1, j + 1) + (1.0 - u) * (h(i, j + 1) - h(i + 1, j + 1)) +
             (1.0 - v) * (h(i + 1, j) - h(i + 1, j + 1));
    }
  }
  return 0.0;
}

std::array<double, 3> Terrain::surface_normal(double x, double y) const noexcept {
  if (settings_.kind != TerrainSettings::Kind::rough) {
    if (settings_.kind == TerrainSettings::Kind::slope && settings_.slope_has_start) {
      const double d = settings_.slope_direction_deg * std::numbers::pi / 180.0;
      if (x * std::cos(d) + y * std::sin(d) < settings_.slope_start_m) return {0.0, 0.0, 1.0};
    }
    return plane_normal();
  }
  const double dx = settings_.rough_resolution_m;
  const double half = 0.5 * (nx_ - 1) * dx;
  const double fx = (x + half) / dx, fy = (y + half) / dx;
  if (fx < 0.0 || fy < 0.0 || fx > nx_ - 1 || fy > ny_ - 1) return {0.0, 0.0, 1.0};
  const int i = std::min(static_cast<int>(fx), nx_ - 2), j = std::min(static_cast<int>(fy), ny_ - 2);
  const double u = fx - i, v = fy - j;
  auto h = [&](int a, int b) {
    return heights_[static_cast<std::size_t>(b) * static_cast<std::size_t>(nx_) + static_cast<std::size_t>(a)];
  };
  // The gradient of height_m() on the triangle (same split as there).
  double gx = 0.0, gy = 0.0;
  if (u + v <= 1.0) {
    gx = (h(i + 1, j) - h(i, j)) / dx;
    gy = (h(i, j + 1) - h(i, j)) / dx;
  } else {
    gx = (h(i + 1, j + 1) - h(i, j + 1)) / dx;
    gy = (h(i + 1, j + 1) - h(i + 1, j)) / dx;
  }
  const double n = std::sqrt(1.0 + gx * gx + gy * gy);
  return {-gx / n, -gy / n, 1.0 / n};
}

std::array<double, 3> Terrain::plane_normal() const noexcept {
  if (settings_.kind != TerrainSettings::Kind::slope) return {0.0, 0.0, 1.0};
  const double a = settings_.slope_angle_deg * std::numbers::pi / 180.0;
  const double d = settings_.slope_direction_deg * std::numbers::pi / 180.0;
  const double t = std::tan(a);
  const double n = std::sqrt(1.0 + t * t);
  return {-t * std::cos(d) / n, -t * std::sin(d) / n, 1.0 / n};
}

}  // namespace comand::sim
