// Rendering a synthetic satellite image: every pixel of a PushbroomCamera is
// ray cast against the scene's DSM (first intersection along the viewing
// ray), shaded for the sun of the acquisition date and time with cast
// shadows, with seasonal vegetation, date-dependent cars in the parking lots
// and sensor noise, and quantized to 11-bit DN in UInt16 like WorldView-3.
//
// It runs as a tile kernel over the image grid, streamed by stream(): a
// tile's plan step gives its DSM input window, its ground footprint between
// the scene's lowest and highest surface heights, grown toward the sun by the
// longest possible shadow; so an image of any size renders in the memory
// budget, the DSM itself being any RasterSource (SceneRaster computes it on
// demand).
//
// Method, per pixel (each step a function of render_steps.hpp with its own
// test):
//  * the viewing ray is found exactly (PushbroomCamera::localize at the top
//    and bottom heights, converted to the scene's UTM grid) on a lattice of
//    every 8th pixel, and interpolated bilinearly in between (the pixel-to-ray
//    map is smooth: the interpolation error is below 1e-5 m);
//  * the ray is marched down through the bilinear DSM surface in half-cell
//    steps, skipping 8 x 8-cell blocks that lie wholly below it, and the first
//    crossing is refined by bisection;
//  * radiance = albedo x (direct sun x cos(incidence) x lit + sky x (1+n_z)/2),
//    with `lit` from a second march toward the sun; albedo from Scene::sample
//    averaged over the pixel's ground footprint (2 x 2 samples), trees and grass
//    modulated by the season (leaf-on in summer,
//    brighter leaf-off canopy and dry grass in winter), parked cars drawn per
//    stall from a hash of (stall, date);
//  * DN = gain x radiance + path radiance, plus Gaussian read and shot noise
//    (a counter-based draw per pixel, so tiles and threads do not change it),
//    rounded and clamped to [0, 2047].
//
// Optionally the renderer also records, per pixel, the surface point its ray
// hit (the point whose albedo and normal coloured the pixel): easting,
// northing on the scene's UTM grid and height above the ellipsoid, float64,
// NaN where the ray met no surface. That is the exact correspondence the
// ground truth from LiDAR is checked against (truth/points_<id>.tif).
//
// Conventions: image (x, y) = (column, row), centre of the top-left pixel at
// (0, 0); sun azimuth clockwise from north, elevation above the horizon.
// Results are bit-identical for any tile size and thread count.
//
// Failure modes: invalid options are InputError naming the option; a sun
// below 5 degrees of elevation is an InputError (no meaningful image).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "tessera/core/stream.hpp"
#include "tessera/geometry/synth/pushbroom_camera.hpp"
#include "tessera/geometry/synth/scene.hpp"

namespace tessera::geometry::synth {

// A UTC date and time.
struct DateTime {
  int year = 2015, month = 6, day = 15;
  double hour_utc = 16.0;  // decimal hours
  // Throws InputError naming the field and what is allowed: a year in
  // [1990, 2100], a day that exists in its month, an hour in [0, 24).
  void validate() const;
  // Days since 1970-01-01 00:00 UTC (fractional).
  double days_since_epoch() const;
  int day_of_year() const;  // 1..366
  std::string iso8601() const;  // "2015-06-15T16:00:00.000000Z"
};

struct SunPosition {
  double azimuth_deg = 0;    // clockwise from north
  double elevation_deg = 0;  // above the horizon
  double earth_sun_distance_au = 1;
};
// Solar position (NOAA's fractional-year formulas, ~0.1 degree). Throws
// InputError for an invalid date (DateTime::validate()).
SunPosition sun_position(const DateTime& when, double lon_deg, double lat_deg);

struct RenderOptions {
  DateTime when;                       // acquisition time (sun, season, cars)
  double sky_fraction = 0.2;           // diffuse sky irradiance / direct normal irradiance
  double dn_per_reflectance = 2200;    // DN of a unit-albedo flat surface facing the sun
  double path_radiance_dn = 45;        // atmospheric haze added to every pixel
  double read_noise_dn = 2.0;          // Gaussian read noise (DN)
  double electrons_per_dn = 8.0;       // shot noise: sigma^2 = DN / electrons_per_dn
  double car_occupancy = 0.6;          // share of parking stalls holding a car on a date
  std::uint64_t noise_seed = 1;        // of this image's sensor noise
  void validate() const;               // throws InputError naming the option (when's fields too)
};

struct RenderSummary {
  StreamSummary stream;
  SunPosition sun;
  double leaf_on = 0;                  // 0 (winter) .. 1 (summer)
  i64 pixels = 0, shadowed = 0, saturated = 0;
  std::string brief() const;
};

// The renderer of one camera's image: what every tile shares (sun, season,
// height bounds). `scene` and `camera` must outlive it.
class Renderer {
 public:
  // Throws InputError for invalid options or a sun too low.
  Renderer(const Scene& scene, const PushbroomCamera& camera, const RenderOptions& options);

  // The DSM cells a tile of image pixels needs (rays and shadows).
  Rect dsm_window(const Rect& image_rect) const;
  struct Counts {
    i64 shadowed = 0, saturated = 0;
    void operator+=(const Counts& o) { shadowed += o.shadowed, saturated += o.saturated; }
  };
  // Where each pixel's ray hit the surface: easting, northing (m, the scene's
  // UTM grid) and height (m above WGS84), over the image tile's rect.
  struct SurfacePoints {
    View<double> easting, northing, height;
  };
  // Renders image.rect() from the DSM cells in dsm (at least dsm_window(image.rect())):
  // per pixel its ray, the march down to the surface, the normal, the shadow
  // march, the albedo and the sensor (render_steps.hpp); and, when `points`
  // is given (views over the same rect), the surface point of every pixel.
  Counts render_tile(View<const float> dsm, View<std::uint16_t> image, const SurfacePoints* points = nullptr) const;

  const SunPosition& sun() const { return sun_; }
  double leaf_on() const { return leaf_on_; }

 private:
  // The exact viewing ray of image point (x, y) in DSM cells: (cx, cy) where
  // it crosses h_top_, then where it crosses h_bottom_.
  Eigen::Vector4d exact_ray(double x, double y) const;
  // The albedo seen by the detector whose ray hits cell position (cx, cy):
  // seasonal_albedo averaged over 2 x 2 samples of the pixel's ground
  // footprint (step_x, step_y: cells per pixel step), on day date_key.
  double footprint_albedo(double cx, double cy, const Eigen::Vector2d& step_x, const Eigen::Vector2d& step_y,
                          std::int64_t date_key) const;

  const Scene& scene_;
  const PushbroomCamera& camera_;
  RenderOptions options_;
  SunPosition sun_;
  double leaf_on_ = 0;
  double sun_e_ = 0, sun_n_ = 0, sun_u_ = 0;  // sun direction in the grid's east/north/up
  double h_top_ = 0, h_bottom_ = 0;
};

// Renders the camera's whole image into `out` (U16, camera width x height)
// and, when `points` is given, the surface points into it (F64, 3 bands:
// easting, northing, height; same size).
RenderSummary render_image(const Scene& scene, const RasterSource& dsm, const PushbroomCamera& camera,
                           const RenderOptions& options, RasterSink& out, const StreamOptions& stream_options,
                           RasterSink* points = nullptr);

}  // namespace tessera::geometry::synth
