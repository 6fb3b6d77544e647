// fit_rpc(): a third-order RPC (RpcModel, RPC00B term order) fitted to any
// camera given as a ground-to-image function (lon, lat, h) -> (x, y); the way
// the synthetic AOI generator turns its physical pushbroom cameras into the
// RPCs it ships, and a tool to approximate any other sensor model.
//
// Method (terrain-dependent fitting, Tao and Hu 2001): the camera is sampled
// on a regular 3-D grid over the ground box (lon x lat x height). With the
// ground and image coordinates normalised to [-1, 1], each image coordinate
// r = N(X) / D(X) (D's constant term fixed to 1) is linearised as
//     N(X) - r D'(X) = r       (D' = D without its constant term),
// a linear least-squares problem in the 39 unknown coefficients. It is solved
// with Tikhonov regularisation (ridge weight `regularization` on every
// coefficient, which keeps the nearly-free denominator of a pushbroom camera
// small and the system well posed) and re-solved with rows weighted by
// 1 / D_previous(X), which turns the linearised residual back into the true
// image residual; iterations stop when the fit residual stops improving.
//
// Residuals are reported on the fit grid and on HELD-OUT points: the grid
// staggered by half a step in every dimension (the centres of the fit grid's
// cells), which the fit never saw.
//
// Conventions: lon, lat in degrees, h in metres above WGS84; (x, y) =
// (column, row) with the centre of the top-left pixel at (0, 0), the same as
// RpcModel (rpc.hpp). Residuals in pixels: RMS of the 2-D error and its max.
//
// Failure modes: invalid options or an empty/non-finite ground box are
// InputError naming the option; a camera that returns non-finite values on
// the grid, or a fit whose denominator comes near zero on the box, is an
// InputError (the camera cannot be represented on this box).
#pragma once

#include <Eigen/Core>

#include <functional>
#include <string>

#include "tessera/core/rect.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::geometry {

// The ground volume a fit covers.
struct GroundBox {
  double lon_min = 0, lon_max = 0;  // degrees
  double lat_min = 0, lat_max = 0;  // degrees
  double h_min = 0, h_max = 0;      // metres above WGS84
  // Throws InputError naming the bounds and what is allowed: each interval
  // finite and non-empty, latitudes inside [-90, 90].
  void validate() const;
};

using GroundToImage = std::function<Eigen::Vector2d(double lon_deg, double lat_deg, double h)>;
// (x, y, h) -> (lon, lat) in degrees.
using ImageToGround = std::function<Eigen::Vector2d(double x, double y, double h)>;

// The lon/lat box seen by an image of width x height pixels between heights
// h_min and h_max: its border sampled every ~1/16 of a side at both heights.
GroundBox ground_box_of_image(const ImageToGround& localize, i64 width, i64 height, double h_min, double h_max);

struct RpcFitOptions {
  int grid_lon = 15;              // fit grid nodes per ground axis (4 .. 1000)
  int grid_lat = 15;
  int grid_height = 7;            // (4 .. 1000: a cubic needs four levels)
  double regularization = 1e-9;   // ridge weight per coefficient, relative to the mean row, in [0, 1)
  int max_iterations = 15;        // reweighting passes (1 .. 1000)
  void validate() const;          // throws InputError naming the option and what is allowed
};

struct RpcFitSummary {
  i64 fit_points = 0;
  i64 check_points = 0;
  int iterations = 0;
  double fit_rms_px = 0, fit_max_px = 0;      // on the fit grid
  double check_rms_px = 0, check_max_px = 0;  // on the held-out grid
  double seconds = 0;
  std::string brief() const;  // one line
};

struct RpcFit {
  RpcModel rpc;
  RpcFitSummary summary;
};

RpcFit fit_rpc(const GroundToImage& camera, const GroundBox& box, const RpcFitOptions& options = {});

}  // namespace tessera::geometry
