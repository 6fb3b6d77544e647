#include "tessera/geometry/affine.hpp"

#include <Eigen/Dense>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "tessera/core/error.hpp"

namespace tessera::geometry {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// d(ECEF)/d(lon [deg], lat [deg], h [m]) at a geodetic point.
Eigen::Matrix3d ecef_per_geodetic(double lon, double lat, double h) {
  constexpr double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
  const double l = lon * kDeg, p = lat * kDeg;
  const double sl = std::sin(l), cl = std::cos(l), sp = std::sin(p), cp = std::cos(p);
  const double w = std::sqrt(1.0 - e2 * sp * sp);
  const double n = a / w;
  const double m = a * (1.0 - e2) / (w * w * w);  // dN/dlat folded: d((n+h)cos p)/dp = -(m+h) sin p
  Eigen::Matrix3d J;
  J.col(0) = Eigen::Vector3d(-(n + h) * cp * sl, (n + h) * cp * cl, 0) * kDeg;
  J.col(1) = Eigen::Vector3d(-(m + h) * sp * cl, -(m + h) * sp * sl, (m + h) * cp) * kDeg;
  J.col(2) = Eigen::Vector3d(cp * cl, cp * sl, sp);
  return J;
}

double median_of(std::vector<double> v) {
  TESSERA_ASSERT(!v.empty());
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
  return m;
}

// Total least squares fit of a x2 + b y2 + c x1 + d y1 + e = 0 over the
// selected matches; returns F in affine form (unit (a, b, c, d)).
Eigen::Matrix3d fit_affine_fundamental(std::span<const Match> matches, const std::vector<int>& selected) {
  Eigen::Vector4d mean = Eigen::Vector4d::Zero();
  for (int i : selected) mean += Eigen::Vector4d(matches[i].p2.x(), matches[i].p2.y(), matches[i].p1.x(), matches[i].p1.y());
  mean /= static_cast<double>(selected.size());
  Eigen::MatrixXd M(static_cast<Eigen::Index>(std::max<std::size_t>(selected.size(), 4)), 4);
  M.setZero();
  for (std::size_t k = 0; k < selected.size(); ++k) {
    const Match& m = matches[selected[k]];
    M.row(static_cast<Eigen::Index>(k)) = Eigen::Vector4d(m.p2.x(), m.p2.y(), m.p1.x(), m.p1.y()) - mean;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(M, Eigen::ComputeFullV);
  const Eigen::Vector4d n = svd.matrixV().col(3);
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
  F(0, 2) = n[0];
  F(1, 2) = n[1];
  F(2, 0) = n[2];
  F(2, 1) = n[3];
  F(2, 2) = -n.dot(mean);
  return F;
}

}  // namespace

AffineCamera affine_approximation(const RpcModel& rpc, double lon, double lat, double h) {
  return affine_approximation(rpc, lon, lat, h, LocalFrame(lon, lat, h));
}

AffineCamera affine_approximation(const RpcModel& rpc, double lon, double lat, double h, const LocalFrame& frame) {
  for (double v : {lon, lat, h})
    if (!std::isfinite(v)) fail_input("affine_approximation: the expansion point (", lon, ", ", lat, ", ", h, ") is not finite");
  Eigen::Matrix<double, 2, 3> J;
  const Eigen::Vector2d x0 = rpc.project(lon, lat, h, J);
  // d(ENU)/d(geodetic) at the point, inverted: the chain rule to ENU metres.
  const Eigen::Matrix3d enu_per_geo = frame.ecef_to_enu_rotation() * ecef_per_geodetic(lon, lat, h);
  const Eigen::Matrix<double, 2, 3> A = J * enu_per_geo.inverse();
  const Eigen::Vector3d e0 = frame.to_enu(lon, lat, h);
  AffineCamera cam;
  cam.frame = frame;
  cam.P.topLeftCorner<2, 3>() = A;
  cam.P.topRightCorner<2, 1>() = x0 - A * e0;
  cam.P(2, 3) = 1.0;
  return cam;
}

void AffineErrorOptions::validate() const {
  if (grid < 2) fail_input("AffineErrorOptions.grid = ", grid, ": must be >= 2");
  if (height_samples < 1) fail_input("AffineErrorOptions.height_samples = ", height_samples, ": must be >= 1");
}

AffineApproximationError affine_approximation_error(const RpcModel& rpc, const AffineCamera& camera,
                                                    const Rect& window, double h_min, double h_max,
                                                    const AffineErrorOptions& options) {
  options.validate();
  if (window.empty()) fail_input("affine_approximation_error: the window ", window, " is empty");
  if (!(h_min <= h_max)) fail_input("affine_approximation_error: h_min ", h_min, " > h_max ", h_max);
  AffineApproximationError out;
  double sum = 0;
  for (int k = 0; k < options.height_samples; ++k) {
    const double h = options.height_samples == 1 ? 0.5 * (h_min + h_max)
                                                 : h_min + (h_max - h_min) * k / (options.height_samples - 1);
    for (int j = 0; j < options.grid; ++j)
      for (int i = 0; i < options.grid; ++i) {
        const double x = window.x + static_cast<double>(window.width - 1) * i / (options.grid - 1);
        const double y = window.y + static_cast<double>(window.height - 1) * j / (options.grid - 1);
        const Localization l = localize(rpc, x, y, h);
        if (!l.ok()) fail_input("affine_approximation_error: RPC localization failed at (", x, ", ", y, ", ", h, "): ", to_string(l.status));
        const double e = (camera.project(l.lon, l.lat, h) - Eigen::Vector2d(x, y)).norm();
        out.max_px = std::max(out.max_px, e);
        sum += e;
        ++out.samples;
      }
  }
  out.mean_px = sum / static_cast<double>(out.samples);
  return out;
}

Eigen::Matrix3d affine_fundamental_matrix(const AffineCamera& c1, const AffineCamera& c2) {
  // Hartley & Zisserman (17.3): F_ji = (-1)^(i+j) det [P1 without row i; P2 without row j].
  Eigen::Matrix3d F;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      Eigen::Matrix4d M;
      int r = 0;
      for (int k = 0; k < 3; ++k)
        if (k != i) M.row(r++) = c1.P.row(k);
      for (int k = 0; k < 3; ++k)
        if (k != j) M.row(r++) = c2.P.row(k);
      F(j, i) = ((i + j) % 2 ? -1.0 : 1.0) * M.determinant();
    }
  const double norm = F.norm();
  if (!(norm > 0) || !std::isfinite(norm))
    fail_input("affine_fundamental_matrix: degenerate camera pair (parallel viewing directions or singular cameras)");
  F /= norm;
  // Affine structure: the upper-left block vanishes exactly in theory.
  F.topLeftCorner<2, 2>().setZero();
  return F;
}

void AffineFundamentalOptions::validate() const {
  if (!(inlier_threshold_px > 0 && std::isfinite(inlier_threshold_px)))
    fail_input("AffineFundamentalOptions.inlier_threshold_px = ", inlier_threshold_px, ": must be finite and > 0");
  if (iterations < 1) fail_input("AffineFundamentalOptions.iterations = ", iterations, ": must be >= 1");
}

double epipolar_distance(const Eigen::Matrix3d& F, const Match& m) {
  const Eigen::Vector3d x1(m.p1.x(), m.p1.y(), 1.0), x2(m.p2.x(), m.p2.y(), 1.0);
  const Eigen::Vector3d l2 = F * x1;               // line in image 2
  const Eigen::Vector3d l1 = F.transpose() * x2;   // line in image 1
  const double r = x2.dot(l2);
  const double d2 = std::abs(r) / std::hypot(l2[0], l2[1]);
  const double d1 = std::abs(r) / std::hypot(l1[0], l1[1]);
  return 0.5 * (d1 + d2);
}

AffineFundamentalSummary estimate_affine_fundamental(std::span<const Match> matches,
                                                     const AffineFundamentalOptions& options) {
  options.validate();
  const int n = static_cast<int>(matches.size());
  if (n < 4) fail_input("estimate_affine_fundamental: ", n, " matches given, at least 4 are needed");
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  auto count_inliers = [&](const Eigen::Matrix3d& F, std::vector<int>* idx) {
    int count = 0;
    for (int i = 0; i < n; ++i)
      if (epipolar_distance(F, matches[i]) <= options.inlier_threshold_px) {
        ++count;
        if (idx) idx->push_back(i);
      }
    return count;
  };
  Eigen::Matrix3d best = Eigen::Matrix3d::Zero();
  int best_count = -1;
  for (int it = 0; it < options.iterations; ++it) {
    std::vector<int> sample;
    while (sample.size() < 4) {
      const int k = pick(rng);
      if (std::find(sample.begin(), sample.end(), k) == sample.end()) sample.push_back(k);
    }
    const Eigen::Matrix3d F = fit_affine_fundamental(matches, sample);
    if (!F.allFinite() || std::hypot(F(2, 0), F(2, 1)) < 1e-12 || std::hypot(F(0, 2), F(1, 2)) < 1e-12) continue;
    const int c = count_inliers(F, nullptr);
    if (c > best_count) best_count = c, best = F;
    if (best_count == n) break;
  }
  if (best_count < 4) fail_input("estimate_affine_fundamental: no consistent affine epipolar model among ", n, " matches");
  // Refit on inliers twice (inliers may grow with the better model).
  AffineFundamentalSummary s;
  for (int round = 0; round < 2; ++round) {
    std::vector<int> idx;
    count_inliers(best, &idx);
    if (idx.size() < 4) break;
    best = fit_affine_fundamental(matches, idx);
  }
  s.F = best / best.norm();
  s.inliers.assign(static_cast<std::size_t>(n), false);
  double sq = 0;
  for (int i = 0; i < n; ++i) {
    const double d = epipolar_distance(s.F, matches[i]);
    if (d <= options.inlier_threshold_px) {
      s.inliers[static_cast<std::size_t>(i)] = true;
      ++s.inlier_count;
      sq += d * d;
    }
  }
  s.rms_epipolar_px = s.inlier_count ? std::sqrt(sq / static_cast<double>(s.inlier_count)) : 0.0;
  return s;
}

RectifyingSimilarities rectifying_similarities(const Eigen::Matrix3d& F) {
  const double scale = F.norm();
  if (!(scale > 0) || !F.allFinite()) fail_input("rectifying_similarities: F is zero or not finite");
  if (F.topLeftCorner<2, 2>().norm() > 1e-9 * scale)
    fail_input("rectifying_similarities: F is not an affine fundamental matrix (upper-left 2x2 block must vanish)");
  const double a = F(0, 2) / scale, b = F(1, 2) / scale, c = F(2, 0) / scale, d = F(2, 1) / scale,
               e = F(2, 2) / scale;
  const double r1 = std::hypot(c, d), r2 = std::hypot(a, b);
  if (r1 < 1e-12 || r2 < 1e-12) fail_input("rectifying_similarities: F has no epipolar direction in one image (degenerate)");
  // Epipolar constraint: c x1 + d y1 + a x2 + b y2 + e = 0. Rectified rows:
  // Y1 = sigma (c x1 + d y1) / r1 and Y2 = -sigma (a x2 + b y2 + e) / r1,
  // equal on every corresponding pair; sigma keeps the x axis unmirrored.
  double sigma = 1.0;
  if (d < 0 || (d == 0 && c > 0)) sigma = -1.0;
  const Eigen::Vector2d n1 = sigma * Eigen::Vector2d(c, d) / r1;
  const Eigen::Vector2d n2 = -sigma * Eigen::Vector2d(a, b) / r2;
  const double s2 = r2 / r1;
  RectifyingSimilarities out;
  out.S1 << n1.y(), -n1.x(), 0,  //
      n1.x(), n1.y(), 0,         //
      0, 0, 1;
  out.S2 << s2 * n2.y(), -s2 * n2.x(), 0,  //
      s2 * n2.x(), s2 * n2.y(), -sigma * e / r1,  //
      0, 0, 1;
  return out;
}

Eigen::Vector2d apply_homography(const Eigen::Matrix3d& H, const Eigen::Vector2d& p) {
  const Eigen::Vector3d q = H * Eigen::Vector3d(p.x(), p.y(), 1.0);
  return q.head<2>() / q.z();
}

void VerticalAlignmentOptions::validate() const {
  if (!(outlier_sigmas > 0)) fail_input("VerticalAlignmentOptions.outlier_sigmas = ", outlier_sigmas, ": must be > 0");
  if (!(min_sigma_px > 0)) fail_input("VerticalAlignmentOptions.min_sigma_px = ", min_sigma_px, ": must be > 0");
  if (rounds < 1) fail_input("VerticalAlignmentOptions.rounds = ", rounds, ": must be >= 1");
  if (!(span_px >= 0)) fail_input("VerticalAlignmentOptions.span_px = ", span_px, ": must be >= 0");
  if (!(max_shear_error_px > 0))
    fail_input("VerticalAlignmentOptions.max_shear_error_px = ", max_shear_error_px, ": must be > 0");
}

VerticalAlignmentSummary refine_vertical_alignment(std::span<const Match> m, const VerticalAlignmentOptions& options) {
  options.validate();
  const std::size_t n = m.size();
  if (n < 2) fail_input("refine_vertical_alignment: ", n, " matches given, at least 2 are needed");
  std::vector<bool> inlier(n, true);
  VerticalAlignmentSummary s;
  for (int round = 0; round <= options.rounds; ++round) {
    // Least squares of y1 - y2 = s x2 + t over the current inliers.
    Eigen::Matrix2d N = Eigen::Matrix2d::Zero();
    Eigen::Vector2d r = Eigen::Vector2d::Zero();
    i64 count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (!inlier[i]) continue;
      const Eigen::Vector2d a(m[i].p2.x(), 1.0);
      N += a * a.transpose();
      r += a * (m[i].p1.y() - m[i].p2.y());
      ++count;
    }
    if (count < 1) break;
    const double det = N.determinant();
    // Matches on one column cannot fix a shear: fit the translation alone.
    if (count >= 2 && std::abs(det) > 1e-9 * N(0, 0) * N(1, 1)) {
      const Eigen::Vector2d st = N.ldlt().solve(r);
      s.shear = st[0], s.translation = st[1];
    } else {
      s.shear = 0, s.translation = r[1] / N(1, 1);
    }
    s.inliers = count;
    if (round == options.rounds) break;
    std::vector<double> res(n);
    std::vector<double> in_res;
    for (std::size_t i = 0; i < n; ++i) {
      res[i] = m[i].p1.y() - m[i].p2.y() - (s.shear * m[i].p2.x() + s.translation);
      if (inlier[i]) in_res.push_back(res[i]);
    }
    const double med = median_of(in_res);
    std::vector<double> dev;
    for (double v : in_res) dev.push_back(std::abs(v - med));
    const double sigma = std::max(1.4826 * median_of(dev), options.min_sigma_px);
    for (std::size_t i = 0; i < n; ++i) inlier[i] = std::abs(res[i] - med) <= options.outlier_sigmas * sigma;
  }
  if (options.span_px > 0 && s.shear != 0) {
    // The shear's standard error: the residual sigma over the spread of the
    // inliers' columns (ordinary least squares).
    double mean_x = 0, mean_dy = 0, k = 0;
    for (std::size_t i = 0; i < n; ++i)
      if (inlier[i]) mean_x += m[i].p2.x(), mean_dy += m[i].p1.y() - m[i].p2.y(), k += 1;
    mean_x /= k, mean_dy /= k;
    double sxx = 0, sse = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (!inlier[i]) continue;
      const double e = m[i].p1.y() - m[i].p2.y() - (s.shear * m[i].p2.x() + s.translation);
      sxx += (m[i].p2.x() - mean_x) * (m[i].p2.x() - mean_x), sse += e * e;
    }
    const double sigma = k > 2 ? std::max(std::sqrt(sse / (k - 2)), options.min_sigma_px) : HUGE_VAL;
    const double shear_error = sxx > 0 ? sigma / std::sqrt(sxx) : HUGE_VAL;
    if (!(shear_error * 0.5 * options.span_px <= options.max_shear_error_px)) {
      s.shear = 0, s.translation = mean_dy;
      s.shear_dropped = true;
    }
  }
  double before = 0, after = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!inlier[i]) continue;
    const double e0 = m[i].p1.y() - m[i].p2.y();
    const double e1 = e0 - (s.shear * m[i].p2.x() + s.translation);
    before += e0 * e0, after += e1 * e1;
  }
  const double k = static_cast<double>(std::max<i64>(s.inliers, 1));
  s.rms_before_px = std::sqrt(before / k);
  s.rms_after_px = std::sqrt(after / k);
  return s;
}

Eigen::Matrix3d vertical_correction(const VerticalAlignmentSummary& s) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  H(1, 0) = s.shear;
  H(1, 2) = s.translation;
  return H;
}

void DisparityRangeOptions::validate() const {
  if (!(outlier_sigmas > 0)) fail_input("DisparityRangeOptions.outlier_sigmas = ", outlier_sigmas, ": must be > 0");
  if (!(min_sigma_px > 0)) fail_input("DisparityRangeOptions.min_sigma_px = ", min_sigma_px, ": must be > 0");
  if (!(margin_px >= 0)) fail_input("DisparityRangeOptions.margin_px = ", margin_px, ": must be >= 0");
  if (!(margin_fraction >= 0)) fail_input("DisparityRangeOptions.margin_fraction = ", margin_fraction, ": must be >= 0");
}

DisparityRangeSummary disparity_range(std::span<const Match> m, const DisparityRangeOptions& options) {
  options.validate();
  if (m.empty()) fail_input("disparity_range: no matches given, at least 1 is needed");
  std::vector<double> d;
  for (const Match& k : m) d.push_back(k.p2.x() - k.p1.x());
  const double med = median_of(d);
  std::vector<double> dev;
  for (double v : d) dev.push_back(std::abs(v - med));
  const double sigma = std::max(1.4826 * median_of(dev), options.min_sigma_px);
  DisparityRangeSummary r;
  double lo = med, hi = med;
  for (double v : d) {
    if (std::abs(v - med) <= options.outlier_sigmas * sigma) {
      lo = std::min(lo, v), hi = std::max(hi, v);
      ++r.inliers;
    } else {
      ++r.outliers;
    }
  }
  const double pad = options.margin_px + options.margin_fraction * (hi - lo);
  r.min = lo - pad;
  r.max = hi + pad;
  return r;
}

}  // namespace tessera::geometry
