// RPC cameras: the RPC00B rational polynomial model of a satellite image.
//
// An RpcModel maps a ground point (lon, lat, h) to an image point (x, y):
//
//     L = (lon - lon_off) / lon_scale,  P = (lat - lat_off) / lat_scale,
//     H = (h - height_off) / height_scale,
//     x = samp_num(L, P, H) / samp_den(L, P, H) * samp_scale + samp_off,
//     y = line_num(L, P, H) / line_den(L, P, H) * line_scale + line_off,
//
// with 20-term cubic polynomials in the RPC00B term order (GDAL's, NITF's):
//     1, L, P, H, LP, LH, PH, L^2, P^2, H^2, PLH, L^3, LP^2, LH^2, L^2P, P^3,
//     PH^2, L^2H, P^2H, H^3.
//
// Conventions (DESIGN.md section 3):
//  * lon, lat in degrees (WGS84), h in metres above the WGS84 ellipsoid.
//  * (x, y) = (column, row) with the CENTRE of the top-left pixel at (0, 0).
//    This is exactly the RPC00B convention (SAMP_OFF/LINE_OFF = 0 is the
//    centre of the first pixel; see GDAL issue 3946), so x and y are the raw
//    polynomial values, with no shift.
//  * GDAL's RPC transformer (GDALCreateRPCTransformerV2 / GDALRPCTransform)
//    works in GDAL's pixel/line convention, where (0, 0) is the top-left
//    CORNER of the top-left pixel; it returns pixel = x + 0.5, line = y + 0.5.
//    Hence:   x_tessera = pixel_gdal - 0.5,   y_tessera = line_gdal - 0.5.
//    rpc_test.cpp checks this against GDAL on the real Pleiades pair
//    (agreement to 1e-6 px and 1e-9 deg over the image and height range).
//  * Jacobians are with respect to (lon [deg], lat [deg], h [m]).
//
// Failure modes:
//  * Reading: missing keys, unparsable numbers, non-finite coefficients, zero
//    or negative scales, or a denominator that vanishes (or changes sign) on
//    the model's validity domain throw tessera::InputError naming the source
//    (file) and the field.
//  * Localization never returns a silently wrong answer: it reports a status
//    (Converged, NotConverged, Singular) and the final image residual.
//
// Thread safety: all functions are pure; an RpcModel is a plain value.
#pragma once

#include <Eigen/Core>

#include <array>
#include <filesystem>
#include <span>
#include <string>

#include "tessera/core/chip_file.hpp"

namespace tessera::geometry {

struct RpcModel {
  // Normalisation: value = offset + scale * normalised value.
  double line_off = 0, samp_off = 0, lat_off = 0, lon_off = 0, height_off = 0;
  double line_scale = 1, samp_scale = 1, lat_scale = 1, lon_scale = 1, height_scale = 1;
  // Coefficients in the RPC00B term order (see above).
  std::array<double, 20> line_num{}, line_den{}, samp_num{}, samp_den{};
  // Error estimates in metres as shipped (ERR_BIAS, ERR_RAND); -1 = unknown.
  double err_bias = -1, err_rand = -1;

  // Ground point -> image point (x, y), pixel-centre convention.
  Eigen::Vector2d project(double lon, double lat, double h) const;
  // Same, plus d(x, y)/d(lon, lat, h) (analytic).
  Eigen::Vector2d project(double lon, double lat, double h, Eigen::Matrix<double, 2, 3>& jacobian) const;
};

// Free-function spelling of RpcModel::project.
inline Eigen::Vector2d project(const RpcModel& rpc, double lon, double lat, double h) {
  return rpc.project(lon, lat, h);
}

// Vectorized projection: x[i], y[i] for (lon[i], lat[i], h[i]). All spans
// must have the same size (InputError otherwise). Bit-identical to the scalar
// call; blocks of points are evaluated across SIMD lanes (AVX-512 / AVX2 /
// baseline clones picked at load time) and chunks run in parallel on TBB's
// threads (the results do not depend on the thread count).
void project_many(const RpcModel& rpc, std::span<const double> lon, std::span<const double> lat,
                  std::span<const double> h, std::span<double> x, std::span<double> y);

// ---------------------------------------------------------------- localization

struct LocalizeOptions {
  int max_iterations = 30;         // Newton iterations before NotConverged
  double tolerance_px = 1e-9;      // converged when the image residual is below this (pixels)
  // Throws InputError if max_iterations < 1 or tolerance_px is not finite and > 0.
  void validate() const;
};

enum class LocalizeStatus {
  Converged,     // |project(lon, lat, h) - (x, y)| <= tolerance_px
  NotConverged,  // iterations exhausted; lon/lat are the last iterate
  Singular,      // the 2x2 Jacobian was singular or the model was non-finite
};
const char* to_string(LocalizeStatus s);

struct Localization {
  double lon = 0, lat = 0;
  LocalizeStatus status = LocalizeStatus::NotConverged;
  int iterations = 0;
  double residual_px = 0;  // |project(lon, lat, h) - (x, y)| at the result
  bool ok() const { return status == LocalizeStatus::Converged; }
};

// Image point (x, y) at height h -> ground (lon, lat), by Newton iteration on
// the forward model started from an affine estimate at the model's centre.
Localization localize(const RpcModel& rpc, double x, double y, double h, const LocalizeOptions& options = {});

struct LocalizeSummary {
  i64 points = 0;
  i64 converged = 0;
  i64 failed = 0;                 // NotConverged or Singular
  double max_residual_px = 0;     // over converged points
  int max_iterations_used = 0;
  i64 careful = 0;                // points that took localize()'s careful path (no seed, or not converged in the batch steps)
};

// Vectorized localization. lon/lat of failed points are NaN and their status
// says why (status may be empty if the caller does not need it). For 400
// points or more, a cubic seed (L, P) = f(x, y, h) and a linear model of the
// inverse Jacobian d(L, P)/d(x, y) are fitted to 100 exact localizations on a
// grid over the inputs' bounding box; blocks of points then take chord steps
// from the seed with that inverse Jacobian across SIMD lanes (on the real
// Pleiades image at 1e-9 px: one step, i.e. two model evaluations per point),
// and any point not converged after 4 steps falls back to localize() (counted
// in LocalizeSummary::careful). Fewer points all take localize(). Same
// tolerance and guarantee as localize(): Converged means the exact model's
// residual at the solution is <= tolerance_px. (Both measure it in
// normalised ground coordinates; writing lon/lat in degrees rounds them by
// up to half an ulp, ~4e-15 deg, which is ~1e-9 px at 0.5 m per pixel: a
// tolerance far below 1e-9 px is not meaningful in degrees.) Chunks run in
// parallel; results do not depend on the thread count.
LocalizeSummary localize_many(const RpcModel& rpc, std::span<const double> x, std::span<const double> y,
                              std::span<const double> h, std::span<double> lon, std::span<double> lat,
                              std::span<LocalizeStatus> status = {}, const LocalizeOptions& options = {});

// ------------------------------------------------------------- I/O and edits

// Checks the model: finite offsets/scales/coefficients, non-zero scales
// (positive for the ground scales), and a denominator that stays away from
// zero without changing sign on the normalised validity cube [-1, 1]^3.
// Throws InputError naming source and the offending field.
void validate(const RpcModel& rpc, const std::string& source);

// From the keys of the "RPC" metadata domain (GDAL's names, as
// raster::read_metadata_domain gives them: LINE_OFF, SAMP_OFF, LAT_OFF,
// LONG_OFF, HEIGHT_OFF, LINE_SCALE, ..., LINE_NUM_COEFF, LINE_DEN_COEFF,
// SAMP_NUM_COEFF, SAMP_DEN_COEFF: 20 space-separated numbers each; optional
// ERR_BIAS, ERR_RAND). Values may carry a trailing unit word ("pixels").
// Validates the result; errors name source and the key.
RpcModel rpc_from_metadata(const Metadata& md, const std::string& source);
// The same keys, numbers written with 17 significant digits (lossless).
Metadata rpc_to_metadata(const RpcModel& rpc);

// Reads the RPC of an image (raster::read_metadata_domain(image, "RPC"):
// GeoTIFF RPC tags, a sidecar .RPB or _RPC.TXT, NITF RPC00B) and parses it
// with rpc_from_metadata. Throws InputError if the file is missing, cannot be
// opened, or has no (valid) RPC.
RpcModel read_rpc(const std::filesystem::path& image);

// Reads a DigitalGlobe/WorldView .XML (<RPB><IMAGE> with LINEOFFSET, ...,
// LINENUMCOEFList/LINENUMCOEF; the elements through
// raster::read_xml_elements). Throws InputError naming the file and element.
RpcModel read_rpc_digitalglobe_xml(const std::filesystem::path& xml);

// Writes a .RPB sidecar (the format GDAL reads next to an image):
// raster::write_rpb(rpc_to_metadata(rpc), rpb_path), so the numbers are
// lossless and the file is flushed to disk before it is renamed into place.
// Throws InputError naming the file on I/O failure.
void write_rpb(const RpcModel& rpc, const std::filesystem::path& rpb_path);

// The RPC of a chip cut out of the image at pixel (x0, y0): chip pixel (0, 0)
// is image pixel (x0, y0). Only the image offsets change.
RpcModel crop(const RpcModel& rpc, double x0, double y0);

// The RPC corrected by a constant image-space bias: the new model projects
// every ground point to old projection + (dx, dy). Folded into the offsets.
RpcModel apply_bias(const RpcModel& rpc, double dx, double dy);

}  // namespace tessera::geometry
