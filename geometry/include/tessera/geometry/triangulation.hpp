// Triangulation from two RPC cameras: the ground point (lon, lat, h) whose
// projections best match an image correspondence p1 <-> p2.
//
// Method: an initial height from the disparity along the ray of p1 (two
// localizations of p1 projected into image 2), then Gauss-Newton on the four
// reprojection residuals (project_1(X) - p1, project_2(X) - p2) with the
// analytic RPC Jacobians, in normalised ground coordinates of camera 1.
//
// residual_px is the root-mean-square reprojection distance over the two
// images: sqrt((|r1|^2 + |r2|^2) / 2). A perfect correspondence gives ~1e-9.
//
// Conventions: image points in the pixel-centre convention of rpc.hpp,
// lon/lat in degrees, h in metres above the WGS84 ellipsoid.
// Failure modes: a status, never a silent wrong answer (NotConverged when the
// iteration budget runs out, Singular when the two rays are parallel or a
// localization fails). Invalid options throw InputError.
#pragma once

#include <Eigen/Core>

#include <span>

#include "tessera/geometry/rpc.hpp"

namespace tessera::geometry {

struct TriangulationOptions {
  int max_iterations = 20;      // Gauss-Newton iterations
  double tolerance_m = 1e-7;    // converged when the step is below this (metres)
  void validate() const;
};

enum class TriangulationStatus { Converged, NotConverged, Singular };
const char* to_string(TriangulationStatus s);

struct Triangulation {
  double lon = 0, lat = 0, h = 0;
  double residual_px = 0;
  int iterations = 0;
  TriangulationStatus status = TriangulationStatus::NotConverged;
  bool ok() const { return status == TriangulationStatus::Converged; }
};

Triangulation triangulate(const RpcModel& rpc1, const RpcModel& rpc2, const Eigen::Vector2d& p1,
                          const Eigen::Vector2d& p2, const TriangulationOptions& options = {});

struct TriangulationSummary {
  i64 points = 0, converged = 0, failed = 0;
  double mean_residual_px = 0, max_residual_px = 0;  // over converged points
};

// Vectorized: outputs of failed points are NaN. All spans the same size.
TriangulationSummary triangulate_many(const RpcModel& rpc1, const RpcModel& rpc2, std::span<const double> x1,
                                      std::span<const double> y1, std::span<const double> x2,
                                      std::span<const double> y2, std::span<double> lon, std::span<double> lat,
                                      std::span<double> h, std::span<double> residual_px,
                                      const TriangulationOptions& options = {});

}  // namespace tessera::geometry
