#include "tessera/geometry/synth/scene.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>

#include "tessera/core/error.hpp"
#include "tessera/geometry/synth/random.hpp"

namespace tessera::geometry::synth {
namespace {
constexpr double kPi = std::numbers::pi;

double fade(double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }

// Stream ids so that independent noise fields never share lattice values.
enum NoiseStream : std::uint64_t {
  kTerrain = 11, kGrass, kAsphalt, kConcrete, kSoil, kWater, kRoof, kTree, kHvac
};

double positive_fmod(double a, double m) {
  const double r = std::fmod(a, m);
  return r < 0 ? r + m : r;
}
}  // namespace

double value_noise(std::uint64_t seed, double x, double y) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy);
  const double tx = fade(x - fx), ty = fade(y - fy);
  // One mix per lattice node (this is the renderer's hottest function).
  auto v = [&](std::int64_t a, std::int64_t b) {
    const std::uint64_t h = mix64(seed + static_cast<std::uint64_t>(a) * 0x9e3779b97f4a7c15ULL +
                                  static_cast<std::uint64_t>(b) * 0xc2b2ae3d27d4eb4fULL);
    return 2.0 * to_unit(h) - 1.0;
  };
  const double top = v(ix, iy) + tx * (v(ix + 1, iy) - v(ix, iy));
  const double bottom = v(ix, iy + 1) + tx * (v(ix + 1, iy + 1) - v(ix, iy + 1));
  return top + ty * (bottom - top);
}

void SceneOptions::validate() const {
  const char* what = "synthetic scene option ";
  if (!std::isfinite(centre_lon_deg)) fail_input(what, "centre_lon_deg = ", centre_lon_deg, ": must be finite");
  if (!(centre_lat_deg > -80 && centre_lat_deg < 84))
    fail_input(what, "centre_lat_deg = ", centre_lat_deg, ": must lie in (-80, 84) deg (UTM)");
  if (!(base_height_m >= -500 && base_height_m <= 8000))
    fail_input(what, "base_height_m = ", base_height_m, ": must lie in [-500, 8000] m");
  if (!(gsd_m >= 0.05 && gsd_m <= 10)) fail_input(what, "gsd_m = ", gsd_m, ": must lie in [0.05, 10] m");
  if (!(size_m >= 20 && size_m <= 50000)) fail_input(what, "size_m = ", size_m, ": must lie in [20, 50000] m");
  if (size_m / gsd_m > 200000)
    fail_input("synthetic scene options size_m / gsd_m = ", size_m, " / ", gsd_m, " = ", size_m / gsd_m,
               " cells: must be at most 200000 cells per side");
  if (!(terrain_relief_m >= 0 && terrain_relief_m <= 200))
    fail_input(what, "terrain_relief_m = ", terrain_relief_m, ": must lie in [0, 200] m");
  if (!(block_min_m >= 40 && block_max_m >= block_min_m && block_max_m <= 500))
    fail_input("synthetic scene options block_min_m, block_max_m = ", block_min_m, ", ", block_max_m,
               ": must satisfy 40 <= block_min_m <= block_max_m <= 500 m");
  if (!(max_building_height_m >= 10 && max_building_height_m <= 300))
    fail_input(what, "max_building_height_m = ", max_building_height_m, ": must lie in [10, 300] m");
}

std::string SceneSummary::brief() const {
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "scene %lld x %lld cells: %lld blocks, %lld buildings (%lld gable), %lld trees, %lld parking lots, "
                "heights %.1f .. %.1f m",
                static_cast<long long>(width), static_cast<long long>(height), static_cast<long long>(blocks),
                static_cast<long long>(buildings), static_cast<long long>(gable_roofs), static_cast<long long>(trees),
                static_cast<long long>(parking_lots), ground_min_m, surface_max_m);
  return buf;
}

namespace {
// The projection of the scene's grid, once the options are known to be valid.
UtmProjection grid_projection(const SceneOptions& options) {
  options.validate();
  return UtmProjection(utm_zone_for(options.centre_lon_deg, options.centre_lat_deg));
}
}  // namespace

Scene::Scene(const SceneOptions& options) : options_(options), projection_(grid_projection(options)) { build(); }

double Scene::terrain(double e, double n) const {
  const std::uint64_t s = hash_coords(options_.seed, kTerrain);
  const double x = e - centre_e_, y = n - centre_n_;
  const double noise = 0.5 * value_noise(s, x / 450.0, y / 450.0) + 0.3 * value_noise(s + 1, x / 170.0, y / 170.0) +
                       0.2 * value_noise(s + 2, x / 60.0, y / 60.0);
  return options_.base_height_m + 0.5 * options_.terrain_relief_m * noise;
}

double Scene::lake_signed_distance(double e, double n) const {
  if (!options_.lake) return std::numeric_limits<double>::infinity();
  const double x = e - lake_centre_.x(), y = n - lake_centre_.y();
  // The shore lies within 1.26 radii of the centre, and beyond lake_reach_
  // the banks rise above any terrain: there a lower bound of the distance
  // gives the same surface and skips the trigonometry.
  const double r2 = x * x + y * y;
  if (r2 > lake_reach_ * lake_reach_) return std::sqrt(r2) - 1.26 * lake_radius_;
  const double phi = std::atan2(y, x);
  const double radius =
      lake_radius_ * (1.0 + 0.18 * std::sin(2 * phi + lake_phase_[0]) + 0.08 * std::sin(3 * phi + lake_phase_[1]));
  return std::hypot(x, y) - radius;
}

double Scene::ground_height(double e, double n) const { return ground_height(e, n, lake_signed_distance(e, n)); }

double Scene::ground_height(double e, double n, double d) const {
  const double t = terrain(e, n);
  if (d < 0) return water_level_ - 1.0;  // the lake bed, under the water surface
  // Banks rising gently from just above the water.
  return std::min(t, water_level_ + 0.4 + 0.06 * d);
}

Eigen::Vector2d Scene::to_street_frame(double e, double n) const {
  const double x = e - centre_e_, y = n - centre_n_;
  return {cos_a_ * x + sin_a_ * y, -sin_a_ * x + cos_a_ * y};
}

const Scene::Block* Scene::block_at(double u, double v, double& du, double& dv, bool& on_road, double& road_offset,
                                    bool& road_along_u) const {
  const auto iu = std::upper_bound(roads_u_.begin(), roads_u_.end(), u) - roads_u_.begin() - 1;
  const auto iv = std::upper_bound(roads_v_.begin(), roads_v_.end(), v) - roads_v_.begin() - 1;
  on_road = false;
  if (iu < 0 || iv < 0 || iu + 1 >= static_cast<std::ptrdiff_t>(roads_u_.size()) ||
      iv + 1 >= static_cast<std::ptrdiff_t>(roads_v_.size()))
    return nullptr;
  const double u0 = roads_u_[static_cast<std::size_t>(iu)], u1 = roads_u_[static_cast<std::size_t>(iu) + 1];
  const double v0 = roads_v_[static_cast<std::size_t>(iv)], v1 = roads_v_[static_cast<std::size_t>(iv) + 1];
  du = u - u0;
  dv = v - v0;
  const double off_u = (u - u0 < u1 - u) ? u - u0 : u - u1;  // signed offset from the nearest u-road
  const double off_v = (v - v0 < v1 - v) ? v - v0 : v - v1;
  const bool on_u = std::abs(off_u) < road_half_width_, on_v = std::abs(off_v) < road_half_width_;
  on_road = on_u || on_v;
  // Markings only away from intersections.
  road_along_u = on_v && !on_u;
  road_offset = on_u && on_v ? std::numeric_limits<double>::infinity() : (on_u ? off_u : off_v);
  const std::size_t cols = roads_v_.size() - 1;
  return &blocks_[static_cast<std::size_t>(iu) * cols + static_cast<std::size_t>(iv)];
}

void Scene::build() {
  Rng rng(hash_coords(options_.seed, 0x5ce7e));
  const double gsd = options_.gsd_m;
  const Eigen::Vector2d centre = projection_.to_grid(options_.centre_lon_deg, options_.centre_lat_deg);
  centre_e_ = centre.x();
  centre_n_ = centre.y();
  const i64 cells = std::max<i64>(1, static_cast<i64>(std::llround(options_.size_m / gsd)));
  summary_.width = summary_.height = cells;
  // Cell centres on multiples of the gsd (tidy georeferencing).
  origin_e_ = std::round((centre_e_ - 0.5 * static_cast<double>(cells - 1) * gsd) / gsd) * gsd;
  origin_n_ = std::round((centre_n_ + 0.5 * static_cast<double>(cells - 1) * gsd) / gsd) * gsd;

  street_angle_ = rng.uniform(-20.0, 20.0) * kPi / 180.0;
  cos_a_ = std::cos(street_angle_);
  sin_a_ = std::sin(street_angle_);
  road_half_width_ = rng.uniform(4.0, 6.0);
  // Street centre lines covering the rotated AOI (half diagonal + margin).
  const double reach = 0.75 * options_.size_m + options_.block_max_m;
  for (std::vector<double>* roads : {&roads_u_, &roads_v_}) {
    double p = -reach + rng.uniform(0.0, options_.block_max_m);
    while (p < reach) {
      roads->push_back(p);
      p += rng.uniform(options_.block_min_m, options_.block_max_m);
    }
    roads->push_back(p);
  }

  if (options_.lake) {
    lake_centre_ = Eigen::Vector2d(centre_e_ + rng.uniform(-0.3, 0.3) * options_.size_m,
                                   centre_n_ + rng.uniform(-0.3, 0.3) * options_.size_m);
    lake_radius_ = rng.uniform(0.07, 0.11) * options_.size_m;
    lake_phase_[0] = rng.uniform(0, 2 * kPi);
    lake_phase_[1] = rng.uniform(0, 2 * kPi);
    water_level_ = terrain(lake_centre_.x(), lake_centre_.y()) - 1.5;
    const double highest_terrain = options_.base_height_m + 0.5 * options_.terrain_relief_m;
    lake_reach_ = 1.26 * lake_radius_ + (highest_terrain - water_level_) / 0.06 + 1.0;
    summary_.water_level_m = water_level_;
  } else {
    water_level_ = options_.base_height_m - options_.terrain_relief_m - 10.0;  // below everything: no effect
    summary_.water_level_m = std::numeric_limits<double>::quiet_NaN();
  }

  const double c = std::cos(street_angle_), s = std::sin(street_angle_);
  auto street_to_grid = [&](double u, double v) {
    return Eigen::Vector2d(centre_e_ + c * u - s * v, centre_n_ + s * u + c * v);
  };
  const double half_extent = 0.5 * options_.size_m + 80.0;
  auto in_aoi = [&](const Eigen::Vector2d& p) {
    return std::abs(p.x() - centre_e_) < half_extent && std::abs(p.y() - centre_n_) < half_extent;
  };
  auto add_tree = [&](const Eigen::Vector2d& p, double radius) {
    if (!in_aoi(p) || lake_signed_distance(p.x(), p.y()) < radius + 1.0) return;
    Tree t;
    t.centre = p;
    t.radius = radius;
    const double base = ground_height(p.x(), p.y());
    t.top = base + rng.uniform(6.0, 16.0);
    t.crown_base = base + 0.35 * (t.top - base);
    t.albedo = static_cast<float>(rng.uniform(0.05, 0.1));
    trees_.push_back(t);
  };

  const std::size_t nu = roads_u_.size() - 1, nv = roads_v_.size() - 1;
  const double rw = road_half_width_;
  for (std::size_t i = 0; i < nu; ++i)
    for (std::size_t j = 0; j < nv; ++j) {
      const double r = rng.uniform();
      Block b{r < 0.6 ? BlockKind::Urban : r < 0.72 ? BlockKind::Parking : r < 0.87 ? BlockKind::Park : BlockKind::Field,
              hash_coords(options_.seed, 0xb10c, static_cast<std::int64_t>(i), static_cast<std::int64_t>(j))};
      blocks_.push_back(b);
      // Block interior (inside the streets and a 2 m sidewalk).
      const double u0 = roads_u_[i] + rw + 2, u1 = roads_u_[i + 1] - rw - 2;
      const double v0 = roads_v_[j] + rw + 2, v1 = roads_v_[j + 1] - rw - 2;
      if (!in_aoi(street_to_grid(0.5 * (u0 + u1), 0.5 * (v0 + v1)))) continue;
      ++summary_.blocks;
      if (b.kind == BlockKind::Parking) ++summary_.parking_lots;
      if (b.kind == BlockKind::Park) {
        const int count = static_cast<int>((u1 - u0) * (v1 - v0) / rng.uniform(90.0, 250.0));
        for (int k = 0; k < count; ++k)
          add_tree(street_to_grid(rng.uniform(u0 + 3, u1 - 3), rng.uniform(v0 + 3, v1 - 3)), rng.uniform(2.0, 5.0));
      }
      if (b.kind != BlockKind::Urban) continue;
      if (rng.chance(0.5))  // street trees along the block's u-sides
        for (double v = v0 + 4; v < v1 - 4; v += rng.uniform(10.0, 16.0)) {
          add_tree(street_to_grid(u0 - 0.5, v), rng.uniform(2.0, 3.5));
          add_tree(street_to_grid(u1 + 0.5, v), rng.uniform(2.0, 3.5));
        }
      const int lots_u = static_cast<int>(rng.integer(2, 4)), lots_v = static_cast<int>(rng.integer(2, 4));
      const double lu = (u1 - u0) / lots_u, lv = (v1 - v0) / lots_v;
      for (int a = 0; a < lots_u; ++a)
        for (int bb = 0; bb < lots_v; ++bb) {
          const double cu = u0 + (a + 0.5) * lu, cv = v0 + (bb + 0.5) * lv;
          const Eigen::Vector2d p = street_to_grid(cu, cv);
          if (!rng.chance(0.9)) {  // a yard with trees
            for (int k = 0; k < 3; ++k)
              add_tree(street_to_grid(cu + rng.uniform(-0.35, 0.35) * lu, cv + rng.uniform(-0.35, 0.35) * lv),
                       rng.uniform(2.0, 4.5));
            continue;
          }
          Building bd;
          bd.centre = p;
          const double kind = rng.uniform();
          const double setback = kind < 0.7 ? rng.uniform(2.0, 5.0) : rng.uniform(1.0, 3.0);
          bd.half_u = std::max(4.0, 0.5 * lu - setback);
          bd.half_v = std::max(4.0, 0.5 * lv - setback);
          if (lake_signed_distance(p.x(), p.y()) < std::hypot(bd.half_u, bd.half_v) + 5.0) continue;
          bd.base = ground_height(p.x(), p.y());
          bd.gable_along_u = bd.half_u > bd.half_v;
          bd.id = hash_coords(b.id, a, bb);
          if (kind < 0.7) {  // houses: small, often gable roofs
            bd.half_u = std::min(bd.half_u, rng.uniform(7.0, 16.0));
            bd.half_v = std::min(bd.half_v, rng.uniform(7.0, 14.0));
            bd.gable_along_u = bd.half_u > bd.half_v;
            bd.eave = bd.base + rng.uniform(3.0, 9.0);
            bd.ridge = rng.chance(0.7) ? bd.eave + rng.uniform(1.5, 4.0) : bd.eave;
          } else if (kind < 0.92) {
            bd.eave = bd.ridge = bd.base + rng.uniform(10.0, 25.0);
          } else {
            bd.eave = bd.ridge = bd.base + rng.uniform(25.0, options_.max_building_height_m - 2.0);
          }
          bd.roof_albedo = static_cast<float>(rng.uniform(0.15, 0.55));
          // A fifth of the roofs are nearly uniform (weak texture).
          bd.roof_texture = static_cast<float>(rng.chance(0.2) ? rng.uniform(0.003, 0.01) : rng.uniform(0.03, 0.09));
          if (bd.ridge > bd.eave) ++summary_.gable_roofs;
          buildings_.push_back(bd);
        }
    }
  summary_.buildings = static_cast<i64>(buildings_.size());
  summary_.trees = static_cast<i64>(trees_.size());

  // Height bounds: the terrain noise is bounded by +-relief/2 by construction;
  // roofs carry at most a 0.8 m parapet or a 1.2 m rooftop unit above the eave.
  double top = options_.base_height_m + 0.5 * options_.terrain_relief_m;
  for (const Building& b : buildings_) top = std::max(top, b.ridge + 1.2);
  for (const Tree& t : trees_) top = std::max(top, t.top);
  summary_.surface_max_m = top;
  summary_.ground_min_m = std::min(options_.base_height_m - 0.5 * options_.terrain_relief_m,
                                   options_.lake ? water_level_ : std::numeric_limits<double>::infinity());

  // Spatial index over the grid's extent.
  bucket_e0_ = origin_e_ - 100.0;
  bucket_n0_ = origin_n_ + 100.0;
  buckets_x_ = static_cast<i64>(std::ceil((options_.size_m + 200.0) / bucket_m_)) + 1;
  buckets_y_ = buckets_x_;
  bucket_buildings_.assign(static_cast<std::size_t>(buckets_x_ * buckets_y_), {});
  bucket_trees_.assign(static_cast<std::size_t>(buckets_x_ * buckets_y_), {});
  auto insert = [&](std::vector<std::vector<std::uint32_t>>& buckets, const Eigen::Vector2d& p, double radius,
                    std::uint32_t index) {
    const i64 x0 = std::max<i64>(0, static_cast<i64>(std::floor((p.x() - radius - bucket_e0_) / bucket_m_)));
    const i64 x1 = std::min<i64>(buckets_x_ - 1, static_cast<i64>(std::floor((p.x() + radius - bucket_e0_) / bucket_m_)));
    const i64 y0 = std::max<i64>(0, static_cast<i64>(std::floor((bucket_n0_ - p.y() - radius) / bucket_m_)));
    const i64 y1 = std::min<i64>(buckets_y_ - 1, static_cast<i64>(std::floor((bucket_n0_ - p.y() + radius) / bucket_m_)));
    for (i64 y = y0; y <= y1; ++y)
      for (i64 x = x0; x <= x1; ++x) buckets[static_cast<std::size_t>(y * buckets_x_ + x)].push_back(index);
  };
  for (std::uint32_t i = 0; i < buildings_.size(); ++i)
    insert(bucket_buildings_, buildings_[i].centre, std::hypot(buildings_[i].half_u, buildings_[i].half_v), i);
  for (std::uint32_t i = 0; i < trees_.size(); ++i) insert(bucket_trees_, trees_[i].centre, trees_[i].radius, i);
}

SurfaceSample Scene::sample(double e, double n, bool with_albedo) const {
  const std::uint64_t seed = options_.seed;
  auto noise = [&](NoiseStream stream, double wavelength) {
    if (!with_albedo) return 0.0f;
    return static_cast<float>(value_noise(hash_coords(seed, stream), (e - centre_e_) / wavelength,
                                          (n - centre_n_) / wavelength));
  };
  SurfaceSample out;
  const double lake_distance = lake_signed_distance(e, n);
  if (lake_distance < 0) {
    out.height = static_cast<float>(water_level_);
    out.label = Label::Water;
    out.albedo = 0.045f + 0.006f * noise(kWater, 6.0);
    return out;
  }
  const double ground = ground_height(e, n, lake_distance);
  out.height = static_cast<float>(ground);
  const Eigen::Vector2d uv = to_street_frame(e, n);
  double du = 0, dv = 0, road_offset = 0;
  bool on_road = false, along_u = false;
  const Block* block = block_at(uv.x(), uv.y(), du, dv, on_road, road_offset, along_u);
  auto asphalt = [&] { return 0.09f + 0.03f * noise(kAsphalt, 1.2) + 0.015f * noise(kAsphalt, 4.0); };
  auto grass = [&] {
    return 0.16f + 0.04f * noise(kGrass, 2.0) + 0.05f * noise(kGrass, 1.2) + 0.03f * noise(kGrass, 12.0);
  };
  if (block == nullptr || on_road) {
    out.label = Label::Road;
    out.albedo = asphalt();
    if (std::isfinite(road_offset)) {
      const double along = along_u ? uv.x() : uv.y();
      if (std::abs(road_offset) < 0.12 && positive_fmod(along, 9.0) < 3.0) out.albedo = 0.55f;  // centre line
      if (std::abs(std::abs(road_offset) - (road_half_width_ - 0.5)) < 0.1) out.albedo = 0.5f;   // edge lines
    }
  } else {
    const double rw = road_half_width_;
    // Distance from the block's inner edge (the sidewalk is the first 2 m).
    const auto iu = std::upper_bound(roads_u_.begin(), roads_u_.end(), uv.x()) - roads_u_.begin() - 1;
    const auto iv = std::upper_bound(roads_v_.begin(), roads_v_.end(), uv.y()) - roads_v_.begin() - 1;
    const double width_u = roads_u_[static_cast<std::size_t>(iu) + 1] - roads_u_[static_cast<std::size_t>(iu)];
    const double width_v = roads_v_[static_cast<std::size_t>(iv) + 1] - roads_v_[static_cast<std::size_t>(iv)];
    const double edge = std::min({du - rw, width_u - du - rw, dv - rw, width_v - dv - rw});
    if (edge < 2.0) {  // sidewalk: concrete slabs
      out.label = Label::Road;
      const bool joint = positive_fmod(along_u ? uv.x() : uv.y(), 1.5) < 0.08 ||
                         positive_fmod(along_u ? uv.y() : uv.x(), 1.5) < 0.08;
      out.albedo = (joint ? 0.25f : 0.32f) + 0.02f * noise(kConcrete, 1.0);
    } else {
      switch (block->kind) {
        case BlockKind::Urban:
        case BlockKind::Park:
          out.albedo = grass();
          out.vegetation = 1.0f;
          break;
        case BlockKind::Field:
          out.albedo = 0.30f + 0.012f * noise(kSoil, 7.0) + 0.004f * noise(kSoil, 1.0);
          out.vegetation = 0.2f;
          break;
        case BlockKind::Parking: {
          out.label = Label::Road;
          out.albedo = asphalt();
          // Double rows of 5.5 m stalls around 7 m aisles, 2.6 m wide stalls.
          const double a = dv - rw - 2.0, b = du - rw - 2.0;
          const double in_period = positive_fmod(a, 18.0);
          const bool in_stall_row = in_period < 5.5 || in_period >= 12.5;
          if (in_stall_row) {
            if (positive_fmod(b, 2.6) < 0.12) out.albedo = 0.5f;
            const auto row = static_cast<std::int64_t>(std::floor(a / 18.0) * 2 + (in_period < 5.5 ? 0 : 1));
            out.parking_stall = static_cast<std::int64_t>(
                hash_coords(block->id, row, static_cast<std::int64_t>(std::floor(b / 2.6))) >> 1);
            out.stall_u = static_cast<float>(positive_fmod(b, 2.6));
            out.stall_v = static_cast<float>(in_period < 5.5 ? in_period : in_period - 12.5);
          }
          break;
        }
      }
    }
  }

  // Buildings.
  const i64 bx = static_cast<i64>(std::floor((e - bucket_e0_) / bucket_m_));
  const i64 by = static_cast<i64>(std::floor((bucket_n0_ - n) / bucket_m_));
  if (bx < 0 || by < 0 || bx >= buckets_x_ || by >= buckets_y_) return out;
  const std::size_t bucket = static_cast<std::size_t>(by * buckets_x_ + bx);
  const double c = cos_a_, s = sin_a_;
  for (std::uint32_t index : bucket_buildings_[bucket]) {
    const Building& b = buildings_[index];
    const double x = e - b.centre.x(), y = n - b.centre.y();
    const double lu = c * x + s * y, lv = -s * x + c * y;
    if (std::abs(lu) >= b.half_u || std::abs(lv) >= b.half_v) continue;
    out.label = Label::Building;
    out.vegetation = 0;
    out.parking_stall = -1;
    const float tex = b.roof_texture;
    const std::uint64_t rs = hash_coords(seed, kRoof, static_cast<std::int64_t>(b.id & 0xffffffff));
    if (b.ridge > b.eave) {
      const double across = b.gable_along_u ? lv : lu, half = b.gable_along_u ? b.half_v : b.half_u;
      const double along = b.gable_along_u ? lu : lv;
      out.height = static_cast<float>(b.ridge - (b.ridge - b.eave) * std::abs(across) / half);
      // Tile courses along the slope and a per-facet tone.
      out.albedo = b.roof_albedo + (across > 0 ? 0.03f : -0.03f) +
                   tex * static_cast<float>(0.5 * std::sin(2 * kPi * std::abs(across) / 1.6) +
                                            0.5 * (with_albedo ? value_noise(rs, along / 1.2, across / 1.2) : 0.0));
    } else {
      out.height = static_cast<float>(b.eave);
      if (with_albedo)
        out.albedo = b.roof_albedo + tex * static_cast<float>(0.6 * value_noise(rs, lu / 1.0, lv / 1.0) +
                                                              0.4 * value_noise(rs + 1, lu / 1.2, lv / 1.2));
      if (std::min(b.half_u - std::abs(lu), b.half_v - std::abs(lv)) < 0.6) {  // parapet
        out.height += 0.8f;
        out.albedo += 0.08f;
      } else {
        // Rooftop units on a 7 m lattice of the roof.
        const double cu = std::floor(lu / 7.0), cv = std::floor(lv / 7.0);
        const std::uint64_t h = hash_coords(rs, kHvac, static_cast<std::int64_t>(cu), static_cast<std::int64_t>(cv));
        if (to_unit(h) < 0.35) {
          const double ou = 1.0 + 3.0 * to_unit(mix64(h)), ov = 1.0 + 4.0 * to_unit(mix64(h + 1));
          const double pu = lu - cu * 7.0, pv = lv - cv * 7.0;
          if (pu > ou && pu < ou + 2.0 && pv > ov && pv < ov + 1.4 &&
              std::min(b.half_u - std::abs(lu), b.half_v - std::abs(lv)) > 1.0) {
            out.height += 1.2f;
            out.albedo += 0.18f;
          }
        }
      }
    }
    break;  // lots do not overlap
  }
  // Trees (crowns are paraboloids).
  for (std::uint32_t index : bucket_trees_[bucket]) {
    const Tree& t = trees_[index];
    const double dx = e - t.centre.x(), dy = n - t.centre.y();
    if (dx * dx + dy * dy >= t.radius * t.radius) continue;
    const double r = std::sqrt(dx * dx + dy * dy);
    const double h = t.top - (t.top - t.crown_base) * (r / t.radius) * (r / t.radius);
    if (h <= out.height) continue;
    out.height = static_cast<float>(h);
    out.label = Label::Tree;
    out.vegetation = 1.0f;
    out.parking_stall = -1;
    out.albedo = t.albedo + 0.04f * noise(kTree, 1.2) + 0.02f * noise(kTree, 2.5);
  }
  out.albedo = std::clamp(out.albedo, 0.01f, 1.0f);
  return out;
}

void Scene::evaluate_tile(View<float> dsm, View<std::uint8_t> labels, View<float> albedo) const {
  const Rect r = !dsm.empty() ? dsm.rect() : !labels.empty() ? labels.rect() : albedo.rect();
  TESSERA_ASSERT((dsm.empty() || dsm.rect() == r) && (labels.empty() || labels.rect() == r) &&
                     (albedo.empty() || albedo.rect() == r),
                 "scene tile views must share one rect");
  for (i64 y = r.y; y < r.bottom(); ++y)
    for (i64 x = r.x; x < r.right(); ++x) {
      const Eigen::Vector2d p = cell_to_grid(static_cast<double>(x), static_cast<double>(y));
      const SurfaceSample s = sample(p.x(), p.y(), !albedo.empty());
      if (!dsm.empty()) dsm(x, y) = s.height;
      if (!labels.empty()) labels(x, y) = static_cast<std::uint8_t>(s.label);
      if (!albedo.empty()) albedo(x, y) = s.albedo;
    }
}

RasterInfo SceneRaster::info() const {
  RasterInfo i;
  i.width = scene_.width();
  i.height = scene_.height();
  i.bands = 1;
  i.type = band_ == SceneBand::Labels ? PixelType::U8 : PixelType::F32;
  return i;
}

void SceneRaster::read(int band, const Rect& window, const AnyView& dst) const {
  TESSERA_ASSERT(band == 0, "scene raster has one band, asked for ", band);
  TESSERA_ASSERT(dst.rect == window && info().extent().contains(window), "scene read of ", window);
  switch (band_) {
    case SceneBand::Dsm: scene_.evaluate_tile(dst.as<float>(), {}, {}); break;
    case SceneBand::Labels: scene_.evaluate_tile({}, dst.as<std::uint8_t>(), {}); break;
    case SceneBand::Albedo: scene_.evaluate_tile({}, {}, dst.as<float>()); break;
  }
}

std::string SceneRaster::describe() const {
  return std::string("synthetic scene (seed ") + std::to_string(scene_.options().seed) + ", " +
         (band_ == SceneBand::Dsm ? "dsm" : band_ == SceneBand::Labels ? "labels" : "albedo") + ")";
}

}  // namespace tessera::geometry::synth
