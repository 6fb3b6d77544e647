// Triangulation from two RPC cameras: the ground point (lon, lat, h) whose
// projections best match an image correspondence p1 <-> p2.
//
// Method: an initial height from the disparity along the ray of p1 (two
// localizations of p1 projected into image 2), then Gauss-Newton on the four
// reprojection residuals (project_1(X) - p1, project_2(X) - p2) with the
// analytic RPC Jacobians, in normalised ground coordinates of camera 1.
//
// LocalTriangulator (below) does the same for the many points of a tile,
// linearized once per tile.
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

// Many correspondences of one small region (a DSM tile's pixels), fast.
// Both RPCs are linearized once, at a ground point of the region: J0, the
// 4 x 3 Jacobian of (x1, y1, x2, y2) in camera 1's normalised ground
// coordinates. Each correspondence starts from the linear least-squares
// solution of that model and takes chord steps X += J0^+ (p - f(X)) on the
// exact RPCs (two projections per step, no Jacobian) until the step is below
// options.tolerance_m; one that has not converged after kChordSteps steps
// (a region too large for one linearization) takes triangulate()'s
// Gauss-Newton instead. The chord's fixed point solves J0^T r = 0 where
// Gauss-Newton solves J^T r = 0; across a tile J differs from J0 by ~1e-4
// relative, so for residuals under a pixel the two points differ by
// micrometres (triangulation_test.cpp: within 1 mm of triangulate() and the
// same residual to 1e-6 px, over a 1000-pixel region and 100 m of heights).
// Throws InputError when the cameras' rays are parallel at the point.
// Thread safety: const calls may run concurrently.
class LocalTriangulator {
 public:
  static constexpr int kChordSteps = 6;
  LocalTriangulator(const RpcModel& rpc1, const RpcModel& rpc2, double lon, double lat, double h,
                    const TriangulationOptions& options = {});
  Triangulation operator()(double x1, double y1, double x2, double y2) const;

 private:
  const RpcModel* rpc1_;
  const RpcModel* rpc2_;
  TriangulationOptions options_;
  Eigen::Vector3d centre_;                 // normalised ground point of the linearization
  Eigen::Vector4d f_centre_;               // (x1, y1, x2, y2) there
  Eigen::Matrix<double, 3, 4> pinv_;       // J0^+
  Eigen::Vector3d scale_, offset_, metres_;
};

// Vectorized: outputs of failed points are NaN. All spans the same size.
TriangulationSummary triangulate_many(const RpcModel& rpc1, const RpcModel& rpc2, std::span<const double> x1,
                                      std::span<const double> y1, std::span<const double> x2,
                                      std::span<const double> y2, std::span<double> lon, std::span<double> lat,
                                      std::span<double> h, std::span<double> residual_px,
                                      const TriangulationOptions& options = {});

}  // namespace tessera::geometry
