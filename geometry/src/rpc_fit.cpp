#include "tessera/geometry/rpc_fit.hpp"

#include <Eigen/QR>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"

namespace tessera::geometry {
namespace {

// The RPC00B monomials (rpc.hpp's term order).
std::array<double, 20> terms(double L, double P, double H) {
  return {1.0,       L,         P,         H,         L * P,     L * H,     P * H,
          L * L,     P * P,     H * H,     P * L * H, L * L * L, L * P * P, L * H * H,
          L * L * P, P * P * P, P * H * H, L * L * H, P * P * H, H * H * H};
}

double dot(const std::array<double, 20>& c, const std::array<double, 20>& t) {
  double s = 0;
  for (int i = 0; i < 20; ++i) s += c[static_cast<std::size_t>(i)] * t[static_cast<std::size_t>(i)];
  return s;
}

struct Sample {
  std::array<double, 20> t;  // monomials of the normalised ground point
  double x = 0, y = 0;       // image point, pixels
};

// Nodes of a grid over [lo, hi]: n nodes, or with `staggered` the n-1 midpoints.
std::vector<double> axis(double lo, double hi, int n, bool staggered) {
  std::vector<double> v;
  const double step = (hi - lo) / (n - 1);
  for (int i = 0; i < (staggered ? n - 1 : n); ++i) v.push_back(lo + step * (i + (staggered ? 0.5 : 0.0)));
  return v;
}

struct Normalisation {
  double lon_off, lon_scale, lat_off, lat_scale, h_off, h_scale;
};

std::vector<Sample> sample(const GroundToImage& camera, const GroundBox& box, const RpcFitOptions& o,
                           const Normalisation& n, bool staggered) {
  std::vector<Sample> out;
  for (double h : axis(box.h_min, box.h_max, o.grid_height, staggered))
    for (double lat : axis(box.lat_min, box.lat_max, o.grid_lat, staggered))
      for (double lon : axis(box.lon_min, box.lon_max, o.grid_lon, staggered)) {
        const Eigen::Vector2d p = camera(lon, lat, h);
        if (!std::isfinite(p.x()) || !std::isfinite(p.y()))
          fail_input("RPC fit: the camera returned a non-finite image point for (lon ", lon, ", lat ", lat, ", h ",
                     h, ")");
        out.push_back(Sample{terms((lon - n.lon_off) / n.lon_scale, (lat - n.lat_off) / n.lat_scale,
                                   (h - n.h_off) / n.h_scale),
                             p.x(), p.y()});
      }
  return out;
}

// One rational function r = num / den fitted to normalised targets r_i, with
// rows weighted by 1 / den_previous; returns (num, den) with den[0] = 1.
void fit_rational(const std::vector<Sample>& samples, const std::vector<double>& r, const std::vector<double>& weight,
                  double regularization, std::array<double, 20>& num, std::array<double, 20>& den) {
  const Eigen::Index rows = static_cast<Eigen::Index>(samples.size());
  Eigen::MatrixXd a(rows + 39, 39);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(rows + 39);
  // Rows scaled by 1/sqrt(N) so the ridge weight is relative to the mean row.
  const double row_scale = 1.0 / std::sqrt(static_cast<double>(rows));
  for (Eigen::Index i = 0; i < rows; ++i) {
    const auto& t = samples[static_cast<std::size_t>(i)].t;
    const double ri = r[static_cast<std::size_t>(i)];
    const double w = weight[static_cast<std::size_t>(i)] * row_scale;
    for (int j = 0; j < 20; ++j) a(i, j) = w * t[static_cast<std::size_t>(j)];
    for (int j = 1; j < 20; ++j) a(i, 19 + j) = -w * ri * t[static_cast<std::size_t>(j)];
    b(i) = w * ri;
  }
  a.bottomRows(39) = std::sqrt(regularization) * Eigen::MatrixXd::Identity(39, 39);
  const Eigen::VectorXd c = a.colPivHouseholderQr().solve(b);
  den[0] = 1.0;
  for (int j = 0; j < 20; ++j) num[static_cast<std::size_t>(j)] = c(j);
  for (int j = 1; j < 20; ++j) den[static_cast<std::size_t>(j)] = c(19 + j);
}

struct Residuals {
  double rms = 0, max = 0;
};

Residuals residuals(const RpcModel& m, const std::vector<Sample>& samples) {
  double sum = 0, worst = 0;
  for (const Sample& s : samples) {
    const double x = dot(m.samp_num, s.t) / dot(m.samp_den, s.t) * m.samp_scale + m.samp_off;
    const double y = dot(m.line_num, s.t) / dot(m.line_den, s.t) * m.line_scale + m.line_off;
    const double e2 = (x - s.x) * (x - s.x) + (y - s.y) * (y - s.y);
    sum += e2;
    worst = std::max(worst, e2);
  }
  return {std::sqrt(sum / static_cast<double>(samples.size())), std::sqrt(worst)};
}

}  // namespace

void GroundBox::validate() const {
  const auto interval = [](double lo, double hi) { return std::isfinite(lo) && std::isfinite(hi) && lo < hi; };
  if (!interval(lon_min, lon_max))
    fail_input("ground box lon_min, lon_max = [", lon_min, ", ", lon_max, "] deg: must be finite with lon_min < lon_max");
  if (!interval(lat_min, lat_max) || lat_min < -90 || lat_max > 90)
    fail_input("ground box lat_min, lat_max = [", lat_min, ", ", lat_max,
               "] deg: must be finite with -90 <= lat_min < lat_max <= 90");
  if (!interval(h_min, h_max))
    fail_input("ground box h_min, h_max = [", h_min, ", ", h_max, "] m: must be finite with h_min < h_max");
}

void RpcFitOptions::validate() const {
  for (const auto& [name, nodes] : {std::pair{"grid_lon", grid_lon}, {"grid_lat", grid_lat}, {"grid_height", grid_height}})
    if (nodes < 4 || nodes > 1000) fail_input("RPC fit option ", name, " = ", nodes, ": must lie in [4, 1000] nodes");
  if (!(regularization >= 0 && regularization < 1))
    fail_input("RPC fit option regularization = ", regularization, ": must lie in [0, 1)");
  if (max_iterations < 1 || max_iterations > 1000)
    fail_input("RPC fit option max_iterations = ", max_iterations, ": must lie in [1, 1000]");
}

std::string RpcFitSummary::brief() const {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "RPC fit: %lld points, %d iterations, fit RMS %.2e px (max %.2e), held-out %lld points RMS %.2e px "
                "(max %.2e), %.3f s",
                static_cast<long long>(fit_points), iterations, fit_rms_px, fit_max_px,
                static_cast<long long>(check_points), check_rms_px, check_max_px, seconds);
  return buf;
}

GroundBox ground_box_of_image(const ImageToGround& localize, i64 width, i64 height, double h_min, double h_max) {
  if (width < 1 || height < 1) fail_input("ground box of image: size ", width, " x ", height, " must be positive");
  GroundBox box{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(), h_min, h_max};
  const double w = static_cast<double>(width - 1), hgt = static_cast<double>(height - 1);
  for (double h : {h_min, h_max})
    for (int i = 0; i <= 16; ++i) {
      const double f = i / 16.0;
      for (const auto& [x, y] : {std::pair{f * w, 0.0}, std::pair{f * w, hgt}, std::pair{0.0, f * hgt},
                                 std::pair{w, f * hgt}}) {
        const Eigen::Vector2d g = localize(x, y, h);
        box.lon_min = std::min(box.lon_min, g.x());
        box.lon_max = std::max(box.lon_max, g.x());
        box.lat_min = std::min(box.lat_min, g.y());
        box.lat_max = std::max(box.lat_max, g.y());
      }
    }
  try {
    box.validate();
  } catch (const InputError& e) {
    fail_input("ground box of image (", width, " x ", height, " px): the localized border gives ", e.message());
  }
  return box;
}

RpcFit fit_rpc(const GroundToImage& camera, const GroundBox& box, const RpcFitOptions& options) {
  const Stopwatch timer;
  options.validate();
  try {
    box.validate();
  } catch (const InputError& e) {
    fail_input("RPC fit: ", e.message());
  }

  const Normalisation n{0.5 * (box.lon_min + box.lon_max), 0.5 * (box.lon_max - box.lon_min),
                        0.5 * (box.lat_min + box.lat_max), 0.5 * (box.lat_max - box.lat_min),
                        0.5 * (box.h_min + box.h_max),     0.5 * (box.h_max - box.h_min)};
  const std::vector<Sample> fit = sample(camera, box, options, n, false);
  const std::vector<Sample> check = sample(camera, box, options, n, true);

  RpcModel m;
  m.lon_off = n.lon_off;
  m.lon_scale = n.lon_scale;
  m.lat_off = n.lat_off;
  m.lat_scale = n.lat_scale;
  m.height_off = n.h_off;
  m.height_scale = n.h_scale;
  double x_lo = fit[0].x, x_hi = fit[0].x, y_lo = fit[0].y, y_hi = fit[0].y;
  for (const Sample& s : fit) {
    x_lo = std::min(x_lo, s.x), x_hi = std::max(x_hi, s.x);
    y_lo = std::min(y_lo, s.y), y_hi = std::max(y_hi, s.y);
  }
  m.samp_off = 0.5 * (x_lo + x_hi);
  m.samp_scale = std::max(0.5 * (x_hi - x_lo), 1.0);
  m.line_off = 0.5 * (y_lo + y_hi);
  m.line_scale = std::max(0.5 * (y_hi - y_lo), 1.0);

  std::vector<double> rx, ry;
  for (const Sample& s : fit) {
    rx.push_back((s.x - m.samp_off) / m.samp_scale);
    ry.push_back((s.y - m.line_off) / m.line_scale);
  }
  std::vector<double> wx(fit.size(), 1.0), wy(fit.size(), 1.0);
  RpcModel best = m;
  double best_rms = std::numeric_limits<double>::infinity();
  int iterations = 0;
  for (int it = 0; it < options.max_iterations; ++it) {
    fit_rational(fit, rx, wx, options.regularization, m.samp_num, m.samp_den);
    fit_rational(fit, ry, wy, options.regularization, m.line_num, m.line_den);
    ++iterations;
    const double rms = residuals(m, fit).rms;
    const bool improved = rms < best_rms * (1 - 1e-3);
    if (rms < best_rms) best_rms = rms, best = m;
    if (!improved && it > 0) break;
    for (std::size_t i = 0; i < fit.size(); ++i) {
      const double dx = dot(m.samp_den, fit[i].t), dy = dot(m.line_den, fit[i].t);
      if (!(std::abs(dx) > 1e-3) || !(std::abs(dy) > 1e-3))
        fail_input("RPC fit: the denominator vanishes on the ground box; the camera cannot be fitted there");
      wx[i] = 1.0 / dx;
      wy[i] = 1.0 / dy;
    }
  }
  validate(best, "fitted RPC");

  RpcFit result;
  result.rpc = best;
  const Residuals on_fit = residuals(best, fit), on_check = residuals(best, check);
  result.summary.fit_points = static_cast<i64>(fit.size());
  result.summary.check_points = static_cast<i64>(check.size());
  result.summary.iterations = iterations;
  result.summary.fit_rms_px = on_fit.rms;
  result.summary.fit_max_px = on_fit.max;
  result.summary.check_rms_px = on_check.rms;
  result.summary.check_max_px = on_check.max;
  result.summary.seconds = timer.seconds();
  return result;
}

}  // namespace tessera::geometry
