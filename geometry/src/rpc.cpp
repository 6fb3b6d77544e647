#include "tessera/geometry/rpc.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iomanip>
#include <limits>
#include <optional>
#include <sstream>

#include <oneapi/tbb/parallel_for.h>

#include "tessera/core/error.hpp"
#include "tessera/core/simd.hpp"
#include "tessera/raster/metadata.hpp"

namespace tessera::geometry {

namespace {

// The 20 RPC00B terms of (L, P, H) in the standard order.
inline void rpc_terms(double L, double P, double H, double t[20]) {
  t[0] = 1.0;
  t[1] = L;
  t[2] = P;
  t[3] = H;
  t[4] = L * P;
  t[5] = L * H;
  t[6] = P * H;
  t[7] = L * L;
  t[8] = P * P;
  t[9] = H * H;
  t[10] = P * L * H;
  t[11] = L * L * L;
  t[12] = L * P * P;
  t[13] = L * H * H;
  t[14] = L * L * P;
  t[15] = P * P * P;
  t[16] = P * H * H;
  t[17] = L * L * H;
  t[18] = P * P * H;
  t[19] = H * H * H;
}

// Derivatives of the terms with respect to L, P and H.
inline void rpc_term_derivatives(double L, double P, double H, double dl[20], double dp[20], double dh[20]) {
  for (int i = 0; i < 20; ++i) dl[i] = dp[i] = dh[i] = 0.0;
  dl[1] = 1;
  dp[2] = 1;
  dh[3] = 1;
  dl[4] = P, dp[4] = L;
  dl[5] = H, dh[5] = L;
  dp[6] = H, dh[6] = P;
  dl[7] = 2 * L;
  dp[8] = 2 * P;
  dh[9] = 2 * H;
  dl[10] = P * H, dp[10] = L * H, dh[10] = L * P;
  dl[11] = 3 * L * L;
  dl[12] = P * P, dp[12] = 2 * L * P;
  dl[13] = H * H, dh[13] = 2 * L * H;
  dl[14] = 2 * L * P, dp[14] = L * L;
  dp[15] = 3 * P * P;
  dp[16] = H * H, dh[16] = 2 * P * H;
  dl[17] = 2 * L * H, dh[17] = L * L;
  dp[18] = 2 * P * H, dh[18] = P * P;
  dh[19] = 3 * H * H;
}

inline double dot20(const std::array<double, 20>& c, const double t[20]) {
  double s = 0.0;
  for (int i = 0; i < 20; ++i) s += c[i] * t[i];
  return s;
}

// Image point from normalised ground coordinates.
inline void project_normalised(const RpcModel& r, double L, double P, double H, double& x, double& y) {
  double t[20];
  rpc_terms(L, P, H, t);
  x = dot20(r.samp_num, t) / dot20(r.samp_den, t) * r.samp_scale + r.samp_off;
  y = dot20(r.line_num, t) / dot20(r.line_den, t) * r.line_scale + r.line_off;
}

// Image point and its Jacobian d(x, y)/d(L, P, H) in normalised ground units.
inline void project_normalised_jacobian(const RpcModel& r, double L, double P, double H, double& x, double& y,
                                        Eigen::Matrix<double, 2, 3>& J) {
  double t[20], dl[20], dp[20], dh[20];
  rpc_terms(L, P, H, t);
  rpc_term_derivatives(L, P, H, dl, dp, dh);
  const double sn = dot20(r.samp_num, t), sd = dot20(r.samp_den, t);
  const double ln = dot20(r.line_num, t), ld = dot20(r.line_den, t);
  x = sn / sd * r.samp_scale + r.samp_off;
  y = ln / ld * r.line_scale + r.line_off;
  const double* d[3] = {dl, dp, dh};
  for (int k = 0; k < 3; ++k) {
    // Quotient rule: (n/d)' = (n' d - n d') / d^2.
    const double dsn = dot20(r.samp_num, d[k]), dsd = dot20(r.samp_den, d[k]);
    const double dln = dot20(r.line_num, d[k]), dld = dot20(r.line_den, d[k]);
    J(0, k) = (dsn * sd - sn * dsd) / (sd * sd) * r.samp_scale;
    J(1, k) = (dln * ld - ln * dld) / (ld * ld) * r.line_scale;
  }
}

// ------------------------------------------------------------ batch kernels
//
// Points are processed in blocks of kBlock, structure-of-arrays, so that the
// compiler vectorizes across points (lanes). The sums run over the terms in
// the same order as dot20(), so block results equal the scalar ones bit for
// bit. Compiled for AVX-512, AVX2 and baseline (picked at load time), with
// -ffp-contract=off (geometry/CMakeLists.txt): no fused multiply-adds, so all
// clones give the same bits.
constexpr int kBlock = 8;

// x, y of a block of normalised ground points; with kJacobian also
// d(x, y)/d(L, P) (pixels per normalised unit). Each lane is straight-line
// code that consumes every term as soon as it is formed (few live registers),
// and the lane loop is vectorized across points. The products are formed as
// in rpc_terms() and summed in term order, so x and y equal the scalar ones.
template <bool kJacobian>
__attribute__((always_inline)) inline void eval_block(const RpcModel& r, const double* L, const double* P,
                                                      const double* H, double* x, double* y, double* xl, double* xp,
                                                      double* yl, double* yp) {
  const double* a = r.samp_num.data();
  const double* b = r.samp_den.data();
  const double* c = r.line_num.data();
  const double* d = r.line_den.data();
  for (int i = 0; i < kBlock; ++i) {
    const double l = L[i], p = P[i], h = H[i];
    // 0 + c0 * 1 == c0 exactly, as in dot20().
    double sn = a[0], sd = b[0], ln = c[0], ld = d[0];
    double snl = 0, snp = 0, sdl = 0, sdp = 0, lnl = 0, lnp = 0, ldl = 0, ldp = 0;
    // Macros rather than lambdas: they must inline for the lane loop to vectorize.
#define TESSERA_TERM(k, v) \
  do { const double tv_ = (v); sn += a[k] * tv_, sd += b[k] * tv_, ln += c[k] * tv_, ld += d[k] * tv_; } while (0)
#define TESSERA_DL(k, v) \
  do { if constexpr (kJacobian) { const double tv_ = (v); snl += a[k] * tv_, sdl += b[k] * tv_, lnl += c[k] * tv_, ldl += d[k] * tv_; } } while (0)
#define TESSERA_DP(k, v) \
  do { if constexpr (kJacobian) { const double tv_ = (v); snp += a[k] * tv_, sdp += b[k] * tv_, lnp += c[k] * tv_, ldp += d[k] * tv_; } } while (0)
    const double lp = l * p, lh = l * h, ph = p * h, ll = l * l, pp = p * p, hh = h * h;
    TESSERA_TERM(1, l); TESSERA_DL(1, 1.0);
    TESSERA_TERM(2, p); TESSERA_DP(2, 1.0);
    TESSERA_TERM(3, h);
    TESSERA_TERM(4, lp); TESSERA_DL(4, p); TESSERA_DP(4, l);
    TESSERA_TERM(5, lh); TESSERA_DL(5, h);
    TESSERA_TERM(6, ph); TESSERA_DP(6, h);
    TESSERA_TERM(7, ll); TESSERA_DL(7, 2 * l);
    TESSERA_TERM(8, pp); TESSERA_DP(8, 2 * p);
    TESSERA_TERM(9, hh);
    TESSERA_TERM(10, lp * h); TESSERA_DL(10, ph); TESSERA_DP(10, lh);
    TESSERA_TERM(11, ll * l); TESSERA_DL(11, 3 * ll);
    TESSERA_TERM(12, lp * p); TESSERA_DL(12, pp); TESSERA_DP(12, 2 * lp);
    TESSERA_TERM(13, lh * h); TESSERA_DL(13, hh);
    TESSERA_TERM(14, ll * p); TESSERA_DL(14, 2 * lp); TESSERA_DP(14, ll);
    TESSERA_TERM(15, pp * p); TESSERA_DP(15, 3 * pp);
    TESSERA_TERM(16, ph * h); TESSERA_DP(16, hh);
    TESSERA_TERM(17, ll * h); TESSERA_DL(17, 2 * lh);
    TESSERA_TERM(18, pp * h); TESSERA_DP(18, 2 * ph);
    TESSERA_TERM(19, hh * h);
#undef TESSERA_TERM
#undef TESSERA_DL
#undef TESSERA_DP
    (void)snl, (void)snp, (void)sdl, (void)sdp, (void)lnl, (void)lnp, (void)ldl, (void)ldp;
    x[i] = sn / sd * r.samp_scale + r.samp_off;
    y[i] = ln / ld * r.line_scale + r.line_off;
    if constexpr (kJacobian) {
      const double qs = r.samp_scale / (sd * sd), ql = r.line_scale / (ld * ld);
      xl[i] = (snl * sd - sn * sdl) * qs;
      xp[i] = (snp * sd - sn * sdp) * qs;
      yl[i] = (lnl * ld - ln * ldl) * ql;
      yp[i] = (lnp * ld - ln * ldp) * ql;
    }
  }
}

TESSERA_SIMD_CLONES_AVX512
void project_batch(const RpcModel& r, const double* lon, const double* lat, const double* h, double* x, double* y,
                   std::size_t n) {
  const double ilon = 1.0 / r.lon_scale, ilat = 1.0 / r.lat_scale, ih = 1.0 / r.height_scale;
  double L[kBlock], P[kBlock], H[kBlock], bx[kBlock], by[kBlock];
  for (std::size_t start = 0; start < n; start += kBlock) {
    const std::size_t m = std::min<std::size_t>(kBlock, n - start);
    for (std::size_t i = 0; i < kBlock; ++i) {
      const std::size_t k = start + std::min(i, m - 1);  // the tail repeats its last point
      L[i] = (lon[k] - r.lon_off) * ilon;
      P[i] = (lat[k] - r.lat_off) * ilat;
      H[i] = (h[k] - r.height_off) * ih;
    }
    eval_block<false>(r, L, P, H, bx, by, nullptr, nullptr, nullptr, nullptr);
    for (std::size_t i = 0; i < m; ++i) x[start + i] = bx[i], y[start + i] = by[i];
  }
}

// ------------------------------------------------------------ metadata parsing

std::string format_number(double v) {
  std::ostringstream out;
  out << std::setprecision(17) << v;
  return out.str();
}

const std::string* lookup(const Metadata& md, const std::string& key) {
  for (const auto& [k, v] : md)
    if (k == key) return &v;
  return nullptr;
}

// Parses a number at the start of text, allowing a trailing unit word
// ("19403.5 pixels"); throws InputError naming source and key.
double parse_number(const std::string& text, const std::string& source, const std::string& key) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &end);
  if (end == begin || errno == ERANGE)
    fail_input(source, ": RPC field ", key, " = '", printable(text), "' is not a number");
  for (const char* p = end; *p; ++p) {
    if (std::isdigit(static_cast<unsigned char>(*p)))
      fail_input(source, ": RPC field ", key, " = '", text, "' holds more than one number");
  }
  return v;
}

double required_number(const Metadata& md, const std::string& key, const std::string& source) {
  const std::string* v = lookup(md, key);
  if (!v) fail_input(source, ": RPC field ", key, " is missing");
  return parse_number(*v, source, key);
}

std::array<double, 20> parse_coefficients(const std::string& text, const std::string& source, const std::string& key) {
  std::array<double, 20> c{};
  std::istringstream in(text);
  std::string token;
  int n = 0;
  while (in >> token) {
    if (n == 20) fail_input(source, ": RPC field ", key, " has more than 20 coefficients");
    const char* begin = token.c_str();
    char* end = nullptr;
    errno = 0;
    c[n] = std::strtod(begin, &end);
    if (end == begin || *end != '\0' || errno == ERANGE)
      fail_input(source, ": RPC field ", key, " coefficient ", n + 1, " = '", printable(token), "' is not a number");
    ++n;
  }
  if (n != 20) fail_input(source, ": RPC field ", key, " has ", n, " coefficients, 20 are required");
  return c;
}

std::array<double, 20> required_coefficients(const Metadata& md, const std::string& key, const std::string& source) {
  const std::string* v = lookup(md, key);
  if (!v) fail_input(source, ": RPC field ", key, " is missing");
  return parse_coefficients(*v, source, key);
}

std::string join_coefficients(const std::array<double, 20>& c) {
  std::ostringstream out;
  out << std::setprecision(17);
  for (int i = 0; i < 20; ++i) out << (i ? " " : "") << c[i];
  return out.str();
}

}  // namespace

// ------------------------------------------------------------------ projection

Eigen::Vector2d RpcModel::project(double lon, double lat, double h) const {
  double x, y;
  // Multiplying by the inverse scales, as the batch kernel does: same bits.
  project_normalised(*this, (lon - lon_off) * (1.0 / lon_scale), (lat - lat_off) * (1.0 / lat_scale),
                     (h - height_off) * (1.0 / height_scale), x, y);
  return {x, y};
}

Eigen::Vector2d RpcModel::project(double lon, double lat, double h, Eigen::Matrix<double, 2, 3>& jacobian) const {
  double x, y;
  project_normalised_jacobian(*this, (lon - lon_off) * (1.0 / lon_scale), (lat - lat_off) * (1.0 / lat_scale),
                              (h - height_off) * (1.0 / height_scale), x, y, jacobian);
  jacobian.col(0) /= lon_scale;
  jacobian.col(1) /= lat_scale;
  jacobian.col(2) /= height_scale;
  return {x, y};
}

void project_many(const RpcModel& rpc, std::span<const double> lon, std::span<const double> lat,
                  std::span<const double> h, std::span<double> x, std::span<double> y) {
  const std::size_t n = lon.size();
  if (lat.size() != n || h.size() != n || x.size() != n || y.size() != n)
    fail_input("project_many: lon, lat, h, x, y must have the same size (got ", lon.size(), ", ", lat.size(), ", ",
               h.size(), ", ", x.size(), ", ", y.size(), ")");
  // Chunks in parallel: each point's result is independent of the split.
  constexpr std::size_t kChunk = 8192;
  tbb::parallel_for(std::size_t{0}, (n + kChunk - 1) / kChunk, [&](std::size_t c) {
    const std::size_t b = c * kChunk, m = std::min(kChunk, n - b);
    project_batch(rpc, lon.data() + b, lat.data() + b, h.data() + b, x.data() + b, y.data() + b, m);
  });
}

// ---------------------------------------------------------------- localization

void LocalizeOptions::validate() const {
  if (max_iterations < 1) fail_input("LocalizeOptions.max_iterations = ", max_iterations, ": must be >= 1");
  if (!(std::isfinite(tolerance_px) && tolerance_px > 0))
    fail_input("LocalizeOptions.tolerance_px = ", tolerance_px, ": must be finite and > 0");
}

const char* to_string(LocalizeStatus s) {
  switch (s) {
    case LocalizeStatus::Converged: return "converged";
    case LocalizeStatus::NotConverged: return "not converged";
    case LocalizeStatus::Singular: return "singular";
  }
  return "unknown";
}

namespace {

Localization localize_checked(const RpcModel& rpc, double x, double y, double h, const LocalizeOptions& options) {
  Localization out;
  const double H = (h - rpc.height_off) / rpc.height_scale;
  const Eigen::Vector2d target(x, y);
  // Newton in normalised ground coordinates (L, P), where the model is well
  // conditioned; the start is the model centre, whose first step is the
  // affine estimate.
  Eigen::Vector2d lp(0.0, 0.0);
  Eigen::Matrix<double, 2, 3> J;
  double px, py;
  project_normalised_jacobian(rpc, lp[0], lp[1], H, px, py, J);
  Eigen::Vector2d r = Eigen::Vector2d(px, py) - target;
  double residual = r.norm();
  int it = 0;
  out.status = LocalizeStatus::NotConverged;
  while (true) {
    if (!std::isfinite(residual)) {
      out.status = LocalizeStatus::Singular;
      break;
    }
    if (residual <= options.tolerance_px) {
      out.status = LocalizeStatus::Converged;
      break;
    }
    if (it >= options.max_iterations) break;
    ++it;
    const Eigen::Matrix2d A = J.leftCols<2>();
    const double det = A.determinant();
    if (!std::isfinite(det) || std::abs(det) < 1e-300) {
      out.status = LocalizeStatus::Singular;
      break;
    }
    const Eigen::Vector2d step = A.inverse() * r;
    // Damped step: halve it while the residual grows (far from the solution
    // the cubic terms can make a full step overshoot).
    double scale = 1.0;
    Eigen::Vector2d next;
    Eigen::Matrix<double, 2, 3> Jn;
    double next_residual = 0;
    for (int halving = 0; halving < 30; ++halving) {
      next = lp - scale * step;
      project_normalised_jacobian(rpc, next[0], next[1], H, px, py, Jn);
      next_residual = (Eigen::Vector2d(px, py) - target).norm();
      if (std::isfinite(next_residual) && next_residual < residual) break;
      scale *= 0.5;
    }
    if (!(std::isfinite(next_residual) && next_residual < residual)) {
      // No step improves: we are at the floating-point floor (or stuck).
      break;
    }
    lp = next;
    J = Jn;
    r = Eigen::Vector2d(px, py) - target;
    residual = next_residual;
  }
  out.lon = lp[0] * rpc.lon_scale + rpc.lon_off;
  out.lat = lp[1] * rpc.lat_scale + rpc.lat_off;
  out.iterations = it;
  out.residual_px = residual;
  return out;
}

}  // namespace

Localization localize(const RpcModel& rpc, double x, double y, double h, const LocalizeOptions& options) {
  options.validate();
  return localize_checked(rpc, x, y, h, options);
}

namespace {

// A cubic guess of the normalised ground point (L, P) = f(u, v, w), with
// (u, v, w) the inputs (x, y, h) mapped to [-1, 1] over their bounding box,
// fitted to exact localizations on a Chebyshev-Lobatto grid over the box
// (the cubic uses the 20 RPC00B terms of (u, v, w)); and a quadratic model in
// (u, v, w) of the inverse Jacobian G = d(L, P)/d(x, y) at fixed h. The batch
// iterations then take chord steps (L, P) -= G * residual: no Jacobian of the
// RPC is evaluated, and since both the seed error and |I - G J| are tiny, one
// step usually lands below the tolerance.
struct LocalizationSeed {
  bool valid = false;
  double cx = 0, cy = 0, ch = 0, sx = 1, sy = 1, sh = 1;
  std::array<double, 20> cl{}, cp{};  // L and P in the RPC00B terms of (u, v, w)
  double g[4][10] = {};               // G entries (Lx, Ly, Px, Py), quadratics in (u, v, w)
};

// Points of the seed grid: 5 x 5 in the image, 4 heights.
constexpr int kSeedGrid = 5, kSeedHeights = 4;

LocalizationSeed fit_seed(const RpcModel& r, std::span<const double> x, std::span<const double> y,
                          std::span<const double> h, const LocalizeOptions& o) {
  LocalizationSeed seed;
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double v[3] = {x[i], y[i], h[i]};
    if (!(std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]))) continue;
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], v[k]), hi[k] = std::max(hi[k], v[k]);
  }
  if (!(lo[0] <= hi[0])) return seed;
  // The fit costs kSeedGrid^2 * kSeedHeights careful localizations: for a
  // few points the careful path itself is cheaper.
  if (x.size() < 4 * kSeedGrid * kSeedGrid * kSeedHeights) return seed;
  seed.cx = 0.5 * (lo[0] + hi[0]), seed.cy = 0.5 * (lo[1] + hi[1]), seed.ch = 0.5 * (lo[2] + hi[2]);
  // A degenerate extent gets a unit one (1 px, 1 m): the grid stays regular.
  seed.sx = hi[0] > lo[0] ? 2.0 / (hi[0] - lo[0]) : 2.0;
  seed.sy = hi[1] > lo[1] ? 2.0 / (hi[1] - lo[1]) : 2.0;
  seed.sh = hi[2] > lo[2] ? 2.0 / (hi[2] - lo[2]) : 2.0;
  constexpr int kRows = kSeedGrid * kSeedGrid * kSeedHeights;
  Eigen::Matrix<double, kRows, 20> A;
  Eigen::Matrix<double, kRows, 10> A1;
  Eigen::Matrix<double, kRows, 2> b;
  Eigen::Matrix<double, kRows, 4> bg;
  int row = 0;
  for (int k = 0; k < kSeedHeights; ++k)
    for (int j = 0; j < kSeedGrid; ++j)
      for (int i = 0; i < kSeedGrid; ++i, ++row) {
        // Chebyshev-Lobatto nodes: the box's edges and corners are samples.
        const double u = std::cos(M_PI * i / (kSeedGrid - 1)), v = std::cos(M_PI * j / (kSeedGrid - 1)),
                     w = std::cos(M_PI * k / (kSeedHeights - 1));
        const double px = seed.cx + u / seed.sx, py = seed.cy + v / seed.sy, ph = seed.ch + w / seed.sh;
        const Localization l = localize_checked(r, px, py, ph, o);
        if (!l.ok()) return seed;  // no seed: every point takes the careful scalar path
        double t[20];
        rpc_terms(u, v, w, t);
        for (int c = 0; c < 20; ++c) A(row, c) = t[c];
        for (int c = 0; c < 10; ++c) A1(row, c) = t[c];  // the quadratic terms come first
        const double L = (l.lon - r.lon_off) / r.lon_scale, P = (l.lat - r.lat_off) / r.lat_scale;
        b(row, 0) = L, b(row, 1) = P;
        double qx, qy;
        Eigen::Matrix<double, 2, 3> J;
        project_normalised_jacobian(r, L, P, (ph - r.height_off) / r.height_scale, qx, qy, J);
        const Eigen::Matrix2d G = J.leftCols<2>().inverse();
        bg(row, 0) = G(0, 0), bg(row, 1) = G(0, 1), bg(row, 2) = G(1, 0), bg(row, 3) = G(1, 1);
      }
  const Eigen::Matrix<double, 20, 2> c = A.colPivHouseholderQr().solve(b);
  const Eigen::Matrix<double, 10, 4> cg = A1.colPivHouseholderQr().solve(bg);
  for (int k = 0; k < 20; ++k) seed.cl[k] = c(k, 0), seed.cp[k] = c(k, 1);
  for (int e = 0; e < 4; ++e)
    for (int k = 0; k < 10; ++k) seed.g[e][k] = cg(k, e);
  seed.valid = c.allFinite() && cg.allFinite();
  return seed;
}

// Localizes points [begin, end): blocks of kBlock points start at the seed
// and take chord steps with the seed's inverse Jacobian across SIMD lanes (a
// few at most, no damping); points that do not converge there take the
// careful scalar path. Same guarantee: a point is Converged only if its
// residual at the returned position, evaluated with the exact model, is <=
// tolerance.
TESSERA_SIMD_CLONES_AVX512
void localize_range(const RpcModel& r, const LocalizationSeed& seed, const double* x, const double* y,
                    const double* h, double* lon, double* lat, LocalizeStatus* status, std::size_t begin,
                    std::size_t end, const LocalizeOptions& o, LocalizeSummary& s) {
  const int vector_iterations = std::min(o.max_iterations, 4);
  const double ih = 1.0 / r.height_scale;
  const double tol2 = o.tolerance_px * o.tolerance_px;
  auto careful = [&](std::size_t k) {
    const Localization l = localize_checked(r, x[k], y[k], h[k], o);
    ++s.careful;
    if (status) status[k] = l.status;
    s.max_iterations_used = std::max(s.max_iterations_used, l.iterations);
    ++s.points;
    if (l.ok()) {
      lon[k] = l.lon, lat[k] = l.lat;
      ++s.converged;
      s.max_residual_px = std::max(s.max_residual_px, l.residual_px);
    } else {
      lon[k] = lat[k] = std::numeric_limits<double>::quiet_NaN();
      ++s.failed;
    }
  };
  alignas(64) double L[kBlock], P[kBlock], H[kBlock], X[kBlock], Y[kBlock], px[kBlock], py[kBlock], res2[kBlock];
  alignas(64) double gxl[kBlock], gyl[kBlock], gxp[kBlock], gyp[kBlock], W[kBlock];
  const double* cl = seed.cl.data();
  const double* cp = seed.cp.data();
  const double* g0 = seed.g[0];
  const double* g1 = seed.g[1];
  const double* g2 = seed.g[2];
  const double* g3 = seed.g[3];
  double max_res2 = 0;
  int max_it = 0;
  for (std::size_t start = begin; start < end; start += kBlock) {
    const std::size_t m = std::min<std::size_t>(kBlock, end - start);
    if (!seed.valid) {
      for (std::size_t i = 0; i < m; ++i) careful(start + i);
      continue;
    }
    if (m == kBlock) {  // contiguous loads
      for (int i = 0; i < kBlock; ++i) X[i] = x[start + i], Y[i] = y[start + i], W[i] = h[start + i];
    } else {            // the tail repeats its last point
      for (std::size_t i = 0; i < kBlock; ++i) {
        const std::size_t k = start + std::min(i, m - 1);
        X[i] = x[k], Y[i] = y[k], W[i] = h[k];
      }
    }
    for (int i = 0; i < kBlock; ++i) {  // the seed, vectorized across lanes
      const double u = (X[i] - seed.cx) * seed.sx, v = (Y[i] - seed.cy) * seed.sy, w = (W[i] - seed.ch) * seed.sh;
      H[i] = (W[i] - r.height_off) * ih;
      const double uv = u * v, uw = u * w, vw = v * w, uu = u * u, vv = v * v, ww = w * w;
      double l = cl[0], p = cp[0];
#define TESSERA_SEED_TERM(k, t) do { const double tv_ = (t); l += cl[k] * tv_, p += cp[k] * tv_; } while (0)
      TESSERA_SEED_TERM(1, u); TESSERA_SEED_TERM(2, v); TESSERA_SEED_TERM(3, w); TESSERA_SEED_TERM(4, uv);
      TESSERA_SEED_TERM(5, uw); TESSERA_SEED_TERM(6, vw); TESSERA_SEED_TERM(7, uu); TESSERA_SEED_TERM(8, vv);
      TESSERA_SEED_TERM(9, ww); TESSERA_SEED_TERM(10, uv * w); TESSERA_SEED_TERM(11, uu * u);
      TESSERA_SEED_TERM(12, uv * v); TESSERA_SEED_TERM(13, uw * w); TESSERA_SEED_TERM(14, uu * v);
      TESSERA_SEED_TERM(15, vv * v); TESSERA_SEED_TERM(16, vw * w); TESSERA_SEED_TERM(17, uu * w);
      TESSERA_SEED_TERM(18, vv * w); TESSERA_SEED_TERM(19, ww * w);
#undef TESSERA_SEED_TERM
      L[i] = l, P[i] = p;
      // The inverse Jacobian's quadratics, terms in the same order as the seed's.
#define TESSERA_G(g) (g[0] + g[1] * u + g[2] * v + g[3] * w + g[4] * uv + g[5] * uw + g[6] * vw + g[7] * uu + g[8] * vv + g[9] * ww)
      gxl[i] = TESSERA_G(g0);
      gyl[i] = TESSERA_G(g1);
      gxp[i] = TESSERA_G(g2);
      gyp[i] = TESSERA_G(g3);
#undef TESSERA_G
    }
    // Evaluate, then step the lanes still above the tolerance. A lane that
    // has converged is not moved, so evaluating it again gives the same
    // residual: no per-lane state beyond (L, P) is needed, and the loop has
    // no branches across lanes.
    int it = 0;
    for (;; ++it) {
      eval_block<false>(r, L, P, H, px, py, nullptr, nullptr, nullptr, nullptr);
      int above = 0;
      for (int i = 0; i < kBlock; ++i) {
        const double rx = px[i] - X[i], ry = py[i] - Y[i];
        const double e2 = rx * rx + ry * ry;
        res2[i] = e2;
        // !(e2 <= tol2) also steps a NaN lane, which then stays NaN and goes careful.
        const double keep = e2 <= tol2 ? 0.0 : 1.0;
        above += e2 <= tol2 ? 0 : 1;
        // Chord step with the seed's inverse Jacobian.
        L[i] -= keep * (gxl[i] * rx + gyl[i] * ry);
        P[i] -= keep * (gxp[i] * rx + gyp[i] * ry);
      }
      if (above == 0 || it == vector_iterations) break;
    }
    // The lanes' (L, P) were not moved after their last evaluation when they
    // converged (keep = 0), so res2 is the residual at the returned point.
    for (std::size_t i = 0; i < m; ++i) {
      const std::size_t k = start + i;
      if (res2[i] <= tol2) {
        lon[k] = L[i] * r.lon_scale + r.lon_off;
        lat[k] = P[i] * r.lat_scale + r.lat_off;
        if (status) status[k] = LocalizeStatus::Converged;
        ++s.points, ++s.converged;
        max_res2 = std::max(max_res2, res2[i]);
      } else {
        careful(k);
      }
    }
    max_it = std::max(max_it, it);
  }
  s.max_residual_px = std::max(s.max_residual_px, std::sqrt(max_res2));
  s.max_iterations_used = std::max(s.max_iterations_used, max_it);
}

}  // namespace

LocalizeSummary localize_many(const RpcModel& rpc, std::span<const double> x, std::span<const double> y,
                              std::span<const double> h, std::span<double> lon, std::span<double> lat,
                              std::span<LocalizeStatus> status, const LocalizeOptions& options) {
  options.validate();
  const std::size_t n = x.size();
  if (y.size() != n || h.size() != n || lon.size() != n || lat.size() != n || (!status.empty() && status.size() != n))
    fail_input("localize_many: x, y, h, lon, lat (and status if given) must have the same size");
  const LocalizationSeed seed = fit_seed(rpc, x, y, h, options);
  // Chunks run in parallel; each chunk's result depends on its points only,
  // so the output does not depend on the number of threads.
  constexpr std::size_t kChunk = 4096;
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  std::vector<LocalizeSummary> partial(chunks);
  LocalizeStatus* st = status.empty() ? nullptr : status.data();
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    localize_range(rpc, seed, x.data(), y.data(), h.data(), lon.data(), lat.data(), st, c * kChunk,
                   std::min(n, (c + 1) * kChunk), options, partial[c]);
  });
  LocalizeSummary s;
  for (const LocalizeSummary& p : partial) {
    s.points += p.points, s.converged += p.converged, s.failed += p.failed;
    s.max_residual_px = std::max(s.max_residual_px, p.max_residual_px);
    s.max_iterations_used = std::max(s.max_iterations_used, p.max_iterations_used);
    s.careful += p.careful;
  }
  return s;
}

// ------------------------------------------------------------- validation, I/O

void validate(const RpcModel& rpc, const std::string& source) {
  const std::pair<const char*, double> scalars[] = {
      {"LINE_OFF", rpc.line_off},     {"SAMP_OFF", rpc.samp_off},       {"LAT_OFF", rpc.lat_off},
      {"LONG_OFF", rpc.lon_off},      {"HEIGHT_OFF", rpc.height_off},   {"LINE_SCALE", rpc.line_scale},
      {"SAMP_SCALE", rpc.samp_scale}, {"LAT_SCALE", rpc.lat_scale},     {"LONG_SCALE", rpc.lon_scale},
      {"HEIGHT_SCALE", rpc.height_scale}};
  for (const auto& [name, v] : scalars)
    if (!std::isfinite(v)) fail_input(source, ": RPC field ", name, " is not finite (", v, ")");
  if (rpc.line_scale == 0) fail_input(source, ": RPC field LINE_SCALE is zero; a non-zero scale is required");
  if (rpc.samp_scale == 0) fail_input(source, ": RPC field SAMP_SCALE is zero; a non-zero scale is required");
  if (!(rpc.lat_scale > 0)) fail_input(source, ": RPC field LAT_SCALE = ", rpc.lat_scale, ": must be > 0");
  if (!(rpc.lon_scale > 0)) fail_input(source, ": RPC field LONG_SCALE = ", rpc.lon_scale, ": must be > 0");
  if (!(rpc.height_scale > 0)) fail_input(source, ": RPC field HEIGHT_SCALE = ", rpc.height_scale, ": must be > 0");
  const std::pair<const char*, const std::array<double, 20>*> polys[] = {{"LINE_NUM_COEFF", &rpc.line_num},
                                                                        {"LINE_DEN_COEFF", &rpc.line_den},
                                                                        {"SAMP_NUM_COEFF", &rpc.samp_num},
                                                                        {"SAMP_DEN_COEFF", &rpc.samp_den}};
  for (const auto& [name, c] : polys)
    for (int i = 0; i < 20; ++i)
      if (!std::isfinite((*c)[i])) fail_input(source, ": RPC field ", name, " coefficient ", i + 1, " is not finite");
  // The denominators must keep one sign and stay away from zero on the
  // normalised validity cube; sampled on an 11^3 grid including the corners.
  for (const auto& [name, c] : {polys[1], polys[3]}) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo, min_abs = lo, max_abs = 0;
    for (int a = 0; a <= 10; ++a)
      for (int b = 0; b <= 10; ++b)
        for (int k = 0; k <= 10; ++k) {
          double t[20];
          rpc_terms(-1 + 0.2 * a, -1 + 0.2 * b, -1 + 0.2 * k, t);
          const double d = dot20(*c, t);
          lo = std::min(lo, d), hi = std::max(hi, d);
          min_abs = std::min(min_abs, std::abs(d)), max_abs = std::max(max_abs, std::abs(d));
        }
    if (max_abs == 0) fail_input(source, ": RPC field ", name, " is identically zero");
    if (lo <= 0 && hi >= 0)
      fail_input(source, ": RPC field ", name, " vanishes inside the validity domain (it ranges over [", lo, ", ", hi,
                 "] on the normalised cube [-1, 1]^3)");
    if (min_abs < 1e-6 * max_abs)
      fail_input(source, ": RPC field ", name, " nearly vanishes inside the validity domain (min |den| ", min_abs,
                 " vs max ", max_abs, ")");
  }
}

RpcModel rpc_from_metadata(const Metadata& md, const std::string& source) {
  RpcModel r;
  r.line_off = required_number(md, "LINE_OFF", source);
  r.samp_off = required_number(md, "SAMP_OFF", source);
  r.lat_off = required_number(md, "LAT_OFF", source);
  r.lon_off = required_number(md, "LONG_OFF", source);
  r.height_off = required_number(md, "HEIGHT_OFF", source);
  r.line_scale = required_number(md, "LINE_SCALE", source);
  r.samp_scale = required_number(md, "SAMP_SCALE", source);
  r.lat_scale = required_number(md, "LAT_SCALE", source);
  r.lon_scale = required_number(md, "LONG_SCALE", source);
  r.height_scale = required_number(md, "HEIGHT_SCALE", source);
  r.line_num = required_coefficients(md, "LINE_NUM_COEFF", source);
  r.line_den = required_coefficients(md, "LINE_DEN_COEFF", source);
  r.samp_num = required_coefficients(md, "SAMP_NUM_COEFF", source);
  r.samp_den = required_coefficients(md, "SAMP_DEN_COEFF", source);
  if (const std::string* v = lookup(md, "ERR_BIAS")) r.err_bias = parse_number(*v, source, "ERR_BIAS");
  if (const std::string* v = lookup(md, "ERR_RAND")) r.err_rand = parse_number(*v, source, "ERR_RAND");
  validate(r, source);
  return r;
}

Metadata rpc_to_metadata(const RpcModel& r) {
  return {{"ERR_BIAS", format_number(r.err_bias)},
          {"ERR_RAND", format_number(r.err_rand)},
          {"LINE_OFF", format_number(r.line_off)},
          {"SAMP_OFF", format_number(r.samp_off)},
          {"LAT_OFF", format_number(r.lat_off)},
          {"LONG_OFF", format_number(r.lon_off)},
          {"HEIGHT_OFF", format_number(r.height_off)},
          {"LINE_SCALE", format_number(r.line_scale)},
          {"SAMP_SCALE", format_number(r.samp_scale)},
          {"LAT_SCALE", format_number(r.lat_scale)},
          {"LONG_SCALE", format_number(r.lon_scale)},
          {"HEIGHT_SCALE", format_number(r.height_scale)},
          {"LINE_NUM_COEFF", join_coefficients(r.line_num)},
          {"LINE_DEN_COEFF", join_coefficients(r.line_den)},
          {"SAMP_NUM_COEFF", join_coefficients(r.samp_num)},
          {"SAMP_DEN_COEFF", join_coefficients(r.samp_den)}};
}

namespace {

// The RPC sidecar GDAL would read beside `image` (IMAGE.RPB, IMAGE_RPC.TXT,
// either case), if there is one: named in messages, since GDAL silently
// skips a sidecar it cannot parse.
std::optional<std::filesystem::path> rpc_sidecar(const std::filesystem::path& image) {
  const std::filesystem::path stem = image.parent_path() / image.stem();
  for (const char* suffix : {".RPB", ".rpb", "_RPC.TXT", "_rpc.txt"}) {
    std::filesystem::path candidate = stem;
    candidate += suffix;
    if (std::filesystem::is_regular_file(candidate)) return candidate;
  }
  return std::nullopt;
}

}  // namespace

RpcModel read_rpc(const std::filesystem::path& image) {
  if (!std::filesystem::exists(image)) fail_input(image.string(), ": no such file (reading its RPC)");
  const Metadata md = raster::read_metadata_domain(image, "RPC");
  const std::optional<std::filesystem::path> sidecar = rpc_sidecar(image);
  if (md.empty() && sidecar)
    fail_input(image.string(), ": no RPC metadata: GDAL read no RPC from the sidecar '", sidecar->string(),
               "' beside it (empty, truncated or not an RPC file?)");
  if (md.empty())
    fail_input(image.string(), ": no RPC metadata (GeoTIFF RPC tags, .RPB, _RPC.TXT or NITF RPC00B expected)");
  return rpc_from_metadata(md, sidecar ? image.string() + " (or its sidecar " + sidecar->string() + ")" : image.string());
}

RpcModel read_rpc_digitalglobe_xml(const std::filesystem::path& xml) {
  const std::string source = xml.string();
  if (!std::filesystem::exists(xml)) fail_input(source, ": no such file (reading a DigitalGlobe RPC .XML)");
  const std::optional<Metadata> rpb = raster::read_xml_elements(xml, "RPB");
  const bool has_image = rpb && std::any_of(rpb->begin(), rpb->end(), [](const auto& kv) {
                           return kv.first.rfind("IMAGE.", 0) == 0;
                         });
  if (!has_image) fail_input(source, ": no <RPB><IMAGE> element (DigitalGlobe RPC expected)");
  auto value = [&](const std::string& path) -> const std::string& {
    const std::string* v = lookup(*rpb, "IMAGE." + path);
    if (!v) {
      std::string shown = path;
      std::replace(shown.begin(), shown.end(), '.', '/');
      fail_input(source, ": element RPB/IMAGE/", shown, " is missing");
    }
    return *v;
  };
  auto number = [&](const char* element) {
    return parse_number(value(element), source, std::string("RPB/IMAGE/") + element);
  };
  auto coefficients = [&](const char* list, const char* item) {
    return parse_coefficients(value(std::string(list) + "." + item), source,
                              std::string("RPB/IMAGE/") + list + "/" + item);
  };
  RpcModel r;
  r.line_off = number("LINEOFFSET");
  r.samp_off = number("SAMPOFFSET");
  r.lat_off = number("LATOFFSET");
  r.lon_off = number("LONGOFFSET");
  r.height_off = number("HEIGHTOFFSET");
  r.line_scale = number("LINESCALE");
  r.samp_scale = number("SAMPSCALE");
  r.lat_scale = number("LATSCALE");
  r.lon_scale = number("LONGSCALE");
  r.height_scale = number("HEIGHTSCALE");
  r.line_num = coefficients("LINENUMCOEFList", "LINENUMCOEF");
  r.line_den = coefficients("LINEDENCOEFList", "LINEDENCOEF");
  r.samp_num = coefficients("SAMPNUMCOEFList", "SAMPNUMCOEF");
  r.samp_den = coefficients("SAMPDENCOEFList", "SAMPDENCOEF");
  if (const std::string* v = lookup(*rpb, "IMAGE.ERRBIAS")) r.err_bias = parse_number(*v, source, "ERRBIAS");
  if (const std::string* v = lookup(*rpb, "IMAGE.ERRRAND")) r.err_rand = parse_number(*v, source, "ERRRAND");
  validate(r, source);
  return r;
}

void write_rpb(const RpcModel& r, const std::filesystem::path& rpb_path) {
  raster::write_rpb(rpc_to_metadata(r), rpb_path);
}

RpcModel crop(const RpcModel& rpc, double x0, double y0) {
  RpcModel out = rpc;
  out.samp_off -= x0;
  out.line_off -= y0;
  return out;
}

RpcModel apply_bias(const RpcModel& rpc, double dx, double dy) {
  RpcModel out = rpc;
  out.samp_off += dx;
  out.line_off += dy;
  return out;
}

}  // namespace tessera::geometry
