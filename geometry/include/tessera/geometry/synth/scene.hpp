// Scene: the synthetic world of a synthetic AOI, a deterministic procedural
// city on a UTM grid: gentle terrain, a street grid, building blocks with flat
// and gable-roofed buildings (3 to 60 m), parking lots, parks and street
// trees, bare fields, and a lake; with semantic labels and an albedo with
// multi-scale texture (roof, road and parking patterns) and the weak-texture
// areas real scenes have (bare fields, uniform roofs, water).
//
// The scene is a pure function of (options, seed): objects (streets, lots,
// buildings, trees, the lake) are drawn once at construction with Rng; every
// surface value is then a function of the ground position, evaluated anywhere
// and in any order (sample()), or per tile of the DSM grid (evaluate_tile(),
// a tile kernel's body: large scenes never need to be in memory whole).
// SceneRaster exposes the grid as a RasterSource for core's stream().
//
// Conventions:
//  * The grid is north-up on the UTM zone of the centre (utm_zone_for(), so
//    with the Norway and Svalbard exceptions): cell (x, y) has its
//    centre at easting origin_e + x * gsd, northing origin_n - y * gsd (the
//    centre of the top-left cell is (0, 0), x = column, y = row).
//  * Heights are metres above the WGS84 ellipsoid. The surface is the top of
//    everything (roofs, tree crowns, water surface), like a LiDAR first-return
//    DSM; there are no overhangs, so a height field describes it exactly.
//  * Labels use the LAS classification codes: 2 ground, 5 tree (high
//    vegetation), 6 building, 9 water, 11 road (streets and parking lots).
//  * Albedo is a reflectance in [0, 1]. `vegetation` (0..1) says how much of
//    the albedo is leaves/grass, which the renderer changes with the season;
//    `parking_stall` identifies a parking space (or -1) where the renderer
//    places date-dependent cars.
//
// Failure modes: invalid options are InputError naming the option and what
// is allowed (SceneOptions::validate()).
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/geometry/dsm_grid.hpp"
#include "tessera/geometry/synth/wgs84.hpp"

namespace tessera::geometry::synth {

enum class Label : std::uint8_t { Ground = 2, Tree = 5, Building = 6, Water = 9, Road = 11 };

struct SceneOptions {
  std::uint64_t seed = 1;
  double centre_lon_deg = -81.66;  // AOI centre (default: Jacksonville, Florida)
  double centre_lat_deg = 30.32;
  double base_height_m = -25.0;    // mean ground height above the ellipsoid
  double size_m = 1500.0;          // side of the square AOI (5000 cells at 0.3 m)
  double gsd_m = 0.3;              // DSM cell size
  double terrain_relief_m = 8.0;   // peak-to-peak amplitude of the gentle terrain, roughly
  double block_min_m = 70.0;       // street spacing range
  double block_max_m = 130.0;
  double max_building_height_m = 60.0;
  bool lake = true;                // a water body

  void validate() const;           // throws InputError naming the option and what is allowed
};

// What the surface is at one ground point.
struct SurfaceSample {
  float height = 0;           // m above WGS84
  float albedo = 0;           // [0, 1]
  float vegetation = 0;       // [0, 1]
  Label label = Label::Ground;
  std::int64_t parking_stall = -1;
  float stall_u = 0, stall_v = 0;  // position inside the stall (m, across and along its depth)
};

struct SceneSummary {
  i64 width = 0, height = 0;  // grid cells
  i64 buildings = 0, gable_roofs = 0, trees = 0, parking_lots = 0, blocks = 0;
  double ground_min_m = 0, surface_max_m = 0;  // height range of the surface
  double water_level_m = 0;                    // NaN without a lake
  std::string brief() const;
};

class Scene {
 public:
  explicit Scene(const SceneOptions& options);  // InputError on invalid options

  const SceneOptions& options() const { return options_; }
  const SceneSummary& summary() const { return summary_; }
  i64 width() const { return summary_.width; }
  i64 height() const { return summary_.height; }
  const UtmProjection& projection() const { return projection_; }
  // Centre of cell (0, 0) in UTM metres.
  double origin_easting() const { return origin_e_; }
  double origin_northing() const { return origin_n_; }
  double gsd() const { return options_.gsd_m; }
  // The grid of cells above as a DSM grid (its truth rasters' georeferencing).
  DsmGrid grid() const {
    DsmGrid g;
    g.zone = projection_.zone();
    g.e0 = origin_e_, g.n0 = origin_n_;
    g.dx = gsd(), g.dy = -gsd();
    g.width = width(), g.height = height();
    return g;
  }

  Eigen::Vector2d cell_to_grid(double x, double y) const { return {origin_e_ + x * gsd(), origin_n_ - y * gsd()}; }
  Eigen::Vector2d grid_to_cell(double e, double n) const { return {(e - origin_e_) / gsd(), (origin_n_ - n) / gsd()}; }

  // The surface at UTM (easting, northing). with_albedo = false leaves the
  // albedo unset (faster: heights and labels only).
  SurfaceSample sample(double easting, double northing, bool with_albedo = true) const;

  // Fills the cells of `dsm`'s rect (any view may be empty to skip it; the
  // non-empty ones must share the rect).
  void evaluate_tile(View<float> dsm, View<std::uint8_t> labels, View<float> albedo) const;

  // Implementation objects, public for the renderer and tests.
  struct Building {
    Eigen::Vector2d centre;   // UTM
    double half_u, half_v;    // half sizes along the street axes u, v
    double base, eave;        // ground and wall-top heights (m above WGS84)
    double ridge;             // ridge height (== eave for flat roofs)
    bool gable_along_u;       // ridge direction
    float roof_albedo, roof_texture;
    std::uint64_t id;
  };
  struct Tree {
    Eigen::Vector2d centre;
    double radius, crown_base, top;
    float albedo;
  };
  const std::vector<Building>& buildings() const { return buildings_; }
  const std::vector<Tree>& trees() const { return trees_; }
  // Ground height (terrain and lake banks, without objects) at a UTM point.
  double ground_height(double easting, double northing) const;

 private:
  enum class BlockKind : std::uint8_t { Urban, Parking, Park, Field };
  struct Block {
    BlockKind kind;
    std::uint64_t id;
  };
  double terrain(double e, double n) const;
  double ground_height(double e, double n, double lake_distance) const;
  Eigen::Vector2d to_street_frame(double e, double n) const;  // (u, v) metres
  double lake_signed_distance(double e, double n) const;      // < 0 inside
  const Block* block_at(double u, double v, double& du, double& dv, bool& on_road, double& road_offset,
                        bool& road_along_u) const;
  void build();

  SceneOptions options_;
  SceneSummary summary_;
  UtmProjection projection_;
  double origin_e_ = 0, origin_n_ = 0, centre_e_ = 0, centre_n_ = 0;
  double street_angle_ = 0, cos_a_ = 1, sin_a_ = 0, road_half_width_ = 0;
  std::vector<double> roads_u_, roads_v_;  // street centre lines (street frame)
  std::vector<Block> blocks_;              // (roads_u_.size() - 1) x (roads_v_.size() - 1)
  Eigen::Vector2d lake_centre_{0, 0};
  double lake_radius_ = 0, lake_reach_ = 0, lake_phase_[2] = {0, 0};
  double water_level_ = 0;
  std::vector<Building> buildings_;
  std::vector<Tree> trees_;
  // Spatial index: buckets of bucket_m metres over the grid, object indices.
  double bucket_m_ = 32.0;
  i64 buckets_x_ = 0, buckets_y_ = 0;
  double bucket_e0_ = 0, bucket_n0_ = 0;
  std::vector<std::vector<std::uint32_t>> bucket_buildings_, bucket_trees_;
};

enum class SceneBand { Dsm, Labels, Albedo };

// The scene's grid as a read-only raster: the DSM (F32), the labels (U8) or
// the albedo (F32), computed on demand for each window read.
class SceneRaster final : public RasterSource {
 public:
  SceneRaster(const Scene& scene, SceneBand band) : scene_(scene), band_(band) {}
  RasterInfo info() const override;
  void read(int band, const Rect& window, const AnyView& dst) const override;
  std::string describe() const override;

 private:
  const Scene& scene_;
  SceneBand band_;
};

// Smooth value noise in [-1, 1] with unit wavelength (lattice spacing 1),
// quintic interpolation between hashed lattice values; deterministic for a seed.
double value_noise(std::uint64_t seed, double x, double y);

}  // namespace tessera::geometry::synth
