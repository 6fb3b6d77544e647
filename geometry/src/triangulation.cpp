#include "tessera/geometry/triangulation.hpp"

#include <Eigen/Dense>

#include <cmath>
#include <numbers>
#include <limits>

#include "tessera/core/error.hpp"

namespace tessera::geometry {

void TriangulationOptions::validate() const {
  if (max_iterations < 1) fail_input("TriangulationOptions.max_iterations = ", max_iterations, ": must be >= 1");
  if (!(tolerance_m > 0 && std::isfinite(tolerance_m)))
    fail_input("TriangulationOptions.tolerance_m = ", tolerance_m, ": must be finite and > 0");
}

const char* to_string(TriangulationStatus s) {
  switch (s) {
    case TriangulationStatus::Converged: return "converged";
    case TriangulationStatus::NotConverged: return "not converged";
    case TriangulationStatus::Singular: return "singular";
  }
  return "unknown";
}

namespace {

Triangulation triangulate_checked(const RpcModel& r1, const RpcModel& r2, const Eigen::Vector2d& p1,
                                  const Eigen::Vector2d& p2, const TriangulationOptions& o) {
  Triangulation out;
  out.status = TriangulationStatus::Singular;
  // Initial height: where the ray of p1, seen in image 2, is closest to p2
  // (linear in h between two localizations).
  const double ha = r1.height_off - 0.5 * r1.height_scale, hb = r1.height_off + 0.5 * r1.height_scale;
  const Localization la = localize(r1, p1.x(), p1.y(), ha), lb = localize(r1, p1.x(), p1.y(), hb);
  if (!la.ok() || !lb.ok()) return out;
  const Eigen::Vector2d qa = r2.project(la.lon, la.lat, ha), qb = r2.project(lb.lon, lb.lat, hb);
  const Eigen::Vector2d dir = qb - qa;
  if (!(dir.squaredNorm() > 0)) return out;
  const double t = (p2 - qa).dot(dir) / dir.squaredNorm();
  const double h0 = ha + t * (hb - ha);
  const Localization l0 = localize(r1, p1.x(), p1.y(), h0);
  if (!l0.ok()) return out;
  // Gauss-Newton in normalised coordinates of camera 1 (well scaled).
  Eigen::Vector3d X((l0.lon - r1.lon_off) / r1.lon_scale, (l0.lat - r1.lat_off) / r1.lat_scale,
                    (h0 - r1.height_off) / r1.height_scale);
  const Eigen::Vector3d scale(r1.lon_scale, r1.lat_scale, r1.height_scale);
  const Eigen::Vector3d offset(r1.lon_off, r1.lat_off, r1.height_off);
  // Metres per normalised unit, for the stopping rule.
  const double cos_lat = std::cos(r1.lat_off * std::numbers::pi / 180.0);
  const Eigen::Vector3d metres(r1.lon_scale * 111320.0 * cos_lat, r1.lat_scale * 110574.0, r1.height_scale);
  out.status = TriangulationStatus::NotConverged;
  Eigen::Matrix<double, 4, 1> r;
  Eigen::Matrix<double, 4, 3> J;
  auto evaluate = [&](const Eigen::Vector3d& x) {
    const Eigen::Vector3d g = offset + scale.cwiseProduct(x);
    Eigen::Matrix<double, 2, 3> J1, J2;
    const Eigen::Vector2d a = r1.project(g[0], g[1], g[2], J1), b = r2.project(g[0], g[1], g[2], J2);
    r << a - p1, b - p2;
    J << J1, J2;
    J = J * scale.asDiagonal();
  };
  evaluate(X);
  for (int it = 1; it <= o.max_iterations; ++it) {
    const Eigen::ColPivHouseholderQR<Eigen::Matrix<double, 4, 3>> qr(J);
    if (qr.rank() < 3 || !J.allFinite()) {
      out.status = TriangulationStatus::Singular;
      break;
    }
    const Eigen::Vector3d step = qr.solve(-r);
    X += step;
    evaluate(X);
    out.iterations = it;
    if (!r.allFinite()) {
      out.status = TriangulationStatus::Singular;
      break;
    }
    if (step.cwiseProduct(metres).norm() < o.tolerance_m) {
      out.status = TriangulationStatus::Converged;
      break;
    }
  }
  const Eigen::Vector3d g = offset + scale.cwiseProduct(X);
  out.lon = g[0], out.lat = g[1], out.h = g[2];
  out.residual_px = std::sqrt(0.5 * r.squaredNorm());
  return out;
}

}  // namespace

Triangulation triangulate(const RpcModel& rpc1, const RpcModel& rpc2, const Eigen::Vector2d& p1,
                          const Eigen::Vector2d& p2, const TriangulationOptions& options) {
  options.validate();
  return triangulate_checked(rpc1, rpc2, p1, p2, options);
}

LocalTriangulator::LocalTriangulator(const RpcModel& rpc1, const RpcModel& rpc2, double lon, double lat, double h,
                                     const TriangulationOptions& options)
    : rpc1_(&rpc1), rpc2_(&rpc2), options_(options) {
  options.validate();
  scale_ = Eigen::Vector3d(rpc1.lon_scale, rpc1.lat_scale, rpc1.height_scale);
  offset_ = Eigen::Vector3d(rpc1.lon_off, rpc1.lat_off, rpc1.height_off);
  const double cos_lat = std::cos(rpc1.lat_off * std::numbers::pi / 180.0);
  metres_ = Eigen::Vector3d(rpc1.lon_scale * 111320.0 * cos_lat, rpc1.lat_scale * 110574.0, rpc1.height_scale);
  centre_ = (Eigen::Vector3d(lon, lat, h) - offset_).cwiseQuotient(scale_);
  Eigen::Matrix<double, 2, 3> J1, J2;
  const Eigen::Vector2d a = rpc1.project(lon, lat, h, J1), b = rpc2.project(lon, lat, h, J2);
  f_centre_ << a, b;
  Eigen::Matrix<double, 4, 3> J;
  J << J1, J2;
  J = J * scale_.asDiagonal();
  const Eigen::Matrix3d normal = J.transpose() * J;
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(normal);
  if (!J.allFinite() || lu.rank() < 3)
    fail_input("triangulation: the two cameras' rays are parallel (or an RPC is singular) at lon ", lon, ", lat ",
               lat, ", h ", h);
  pinv_ = lu.inverse() * J.transpose();
}

Triangulation LocalTriangulator::operator()(double x1, double y1, double x2, double y2) const {
  const Eigen::Vector4d p(x1, y1, x2, y2);
  Eigen::Vector3d X = centre_ + pinv_ * (p - f_centre_);
  Triangulation out;
  Eigen::Vector4d r;
  for (int it = 1; it <= kChordSteps; ++it) {
    const Eigen::Vector3d g = offset_ + scale_.cwiseProduct(X);
    const Eigen::Vector2d a = rpc1_->project(g[0], g[1], g[2]), b = rpc2_->project(g[0], g[1], g[2]);
    r << p[0] - a[0], p[1] - a[1], p[2] - b[0], p[3] - b[1];
    if (!r.allFinite()) break;
    const Eigen::Vector3d step = pinv_ * r;
    if (step.cwiseProduct(metres_).norm() < options_.tolerance_m) {
      // The step is below tolerance: the residual at X stands for the solution's.
      out.lon = g[0], out.lat = g[1], out.h = g[2];
      out.residual_px = std::sqrt(0.5 * r.squaredNorm());
      out.iterations = it;
      out.status = TriangulationStatus::Converged;
      return out;
    }
    X += step;
  }
  return triangulate_checked(*rpc1_, *rpc2_, {x1, y1}, {x2, y2}, options_);
}

TriangulationSummary triangulate_many(const RpcModel& rpc1, const RpcModel& rpc2, std::span<const double> x1,
                                      std::span<const double> y1, std::span<const double> x2,
                                      std::span<const double> y2, std::span<double> lon, std::span<double> lat,
                                      std::span<double> h, std::span<double> residual_px,
                                      const TriangulationOptions& options) {
  options.validate();
  const std::size_t n = x1.size();
  for (std::size_t s : {y1.size(), x2.size(), y2.size(), lon.size(), lat.size(), h.size(), residual_px.size()})
    if (s != n) fail_input("triangulate_many: all spans must have the same size (", n, " vs ", s, ")");
  TriangulationSummary sum;
  sum.points = static_cast<i64>(n);
  double total = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Triangulation t = triangulate_checked(rpc1, rpc2, {x1[i], y1[i]}, {x2[i], y2[i]}, options);
    if (t.ok()) {
      lon[i] = t.lon, lat[i] = t.lat, h[i] = t.h, residual_px[i] = t.residual_px;
      ++sum.converged;
      total += t.residual_px;
      sum.max_residual_px = std::max(sum.max_residual_px, t.residual_px);
    } else {
      lon[i] = lat[i] = h[i] = residual_px[i] = std::numeric_limits<double>::quiet_NaN();
      ++sum.failed;
    }
  }
  sum.mean_residual_px = sum.converged ? total / static_cast<double>(sum.converged) : 0.0;
  return sum;
}

}  // namespace tessera::geometry
