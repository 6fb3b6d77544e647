#include "tessera/geometry/bias_adjustment.hpp"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>

#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/local_frame.hpp"
#include "tessera/geometry/triangulation.hpp"

namespace tessera::geometry {

BiasGauge parse_bias_gauge(const std::string& name) {
  if (name == "reference") return BiasGauge::Reference;
  if (name == "zero-mean") return BiasGauge::ZeroMean;
  fail_input("unknown gauge '", name, "': expected reference or zero-mean");
}

const char* to_string(BiasGauge g) { return g == BiasGauge::Reference ? "reference" : "zero-mean"; }

void BiasAdjustmentOptions::validate(std::size_t images) const {
  const char* what = "bias adjustment option ";
  if (!(std::isfinite(height_min) && std::isfinite(height_max) && height_min < height_max))
    fail_input(what, "height range [", height_min, ", ", height_max, "]: needs min < max (metres above the ellipsoid)");
  if (!(loss_px > 0 && std::isfinite(loss_px))) fail_input(what, "loss_px = ", loss_px, ": must be > 0");
  if (!(outlier_px > 0 && std::isfinite(outlier_px))) fail_input(what, "outlier_px = ", outlier_px, ": must be > 0");
  if (!(outlier_sigmas >= 1 && std::isfinite(outlier_sigmas)))
    fail_input(what, "outlier_sigmas = ", outlier_sigmas, ": must be >= 1");
  if (max_iterations < 1) fail_input(what, "max_iterations = ", max_iterations, ": must be >= 1");
  if (memory_budget < 0) fail_input(what, "memory_budget = ", memory_budget, ": must be >= 0 (0: no limit)");
  if (images < 2) fail_input("bundle adjustment needs at least 2 images (got ", images, ")");
  if (gauge == BiasGauge::Reference && (reference < 0 || static_cast<std::size_t>(reference) >= images))
    fail_input(what, "reference = ", reference, ": must name one of the ", images, " images (0-based)");
}

nlohmann::json ResidualStats::to_json() const {
  return {{"observations", observations}, {"rms_px", rms_px},         {"median_px", median_px}, {"p90_px", p90_px},
          {"max_px", max_px},             {"mean_dx_px", mean_dx_px}, {"mean_dy_px", mean_dy_px}};
}

ResidualStats ResidualStats::of(const std::vector<Eigen::Vector2d>& residuals) {
  ResidualStats s;
  s.observations = static_cast<i64>(residuals.size());
  if (residuals.empty()) return s;
  std::vector<double> n;
  n.reserve(residuals.size());
  double sq = 0;
  for (const Eigen::Vector2d& r : residuals) {
    n.push_back(r.norm());
    sq += r.squaredNorm();
    s.mean_dx_px += r.x(), s.mean_dy_px += r.y();
  }
  const double count = double(residuals.size());
  s.mean_dx_px /= count, s.mean_dy_px /= count;
  s.rms_px = std::sqrt(sq / count);
  std::sort(n.begin(), n.end());
  auto at = [&](double q) { return n[static_cast<std::size_t>(std::min(count - 1, std::floor(q * (count - 1) + 0.5)))]; };
  s.median_px = at(0.5), s.p90_px = at(0.9), s.max_px = n.back();
  return s;
}

namespace {

constexpr int kClipRounds = 8;         // least-squares solves with outlier clipping, at most
constexpr double kClipSettled = 1e-3;  // a round that drops at most this fraction of observations ends them

// World points as metres east, north and up of a centre: well-scaled
// unknowns for the solver. The map to (lon, lat, h) is the local frame's
// linearization at the centre (exact enough over an AOI, and its own
// Jacobian, which keeps the solver's derivatives consistent).
struct PointFrame {
  Eigen::Vector3d origin;
  Eigen::Matrix3d per_metre;  // d(lon, lat, h) / d(E, N, U)
  PointFrame(double lon, double lat, double h)
      : origin(lon, lat, h), per_metre(geometry::LocalFrame(lon, lat, h).geodetic_per_enu_at_origin()) {}
  Eigen::Vector3d geodetic(const double* u) const { return origin + per_metre * Eigen::Vector3d(u[0], u[1], u[2]); }
  Eigen::Vector3d local(double lon, double lat, double h) const {
    return per_metre.inverse() * (Eigen::Vector3d(lon, lat, h) - origin);
  }
};

// RPC_i(X(u)) + b - p, with analytic Jacobians.
class Reprojection final : public ceres::SizedCostFunction<2, 2, 3> {
 public:
  Reprojection(const RpcModel* rpc, const PointFrame* frame, Eigen::Vector2d p) : rpc_(rpc), frame_(frame), p_(p) {}
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const Eigen::Vector3d g = frame_->geodetic(params[1]);
    Eigen::Matrix<double, 2, 3> j;
    const Eigen::Vector2d x = rpc_->project(g.x(), g.y(), g.z(), j);
    residuals[0] = x.x() + params[0][0] - p_.x();
    residuals[1] = x.y() + params[0][1] - p_.y();
    if (jacobians && jacobians[0]) {
      jacobians[0][0] = 1, jacobians[0][1] = 0, jacobians[0][2] = 0, jacobians[0][3] = 1;
    }
    if (jacobians && jacobians[1]) {
      const Eigen::Matrix<double, 2, 3> ju = j * frame_->per_metre;
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 3; ++c) jacobians[1][3 * r + c] = ju(r, c);
    }
    return std::isfinite(residuals[0]) && std::isfinite(residuals[1]);
  }

 private:
  const RpcModel* rpc_;
  const PointFrame* frame_;
  Eigen::Vector2d p_;
};

// w * sum_i G_i b_i: the biases held off the directions a world translation
// could explain (G_i = J_i^T, or d^T J_i^T for the one direction d left by a
// fixed reference image), firmly.
class GaugeConstraint final : public ceres::CostFunction {
 public:
  GaugeConstraint(std::vector<Eigen::MatrixXd> g, double w) : g_(std::move(g)), w_(w) {
    set_num_residuals(static_cast<int>(g_.front().rows()));
    for (std::size_t k = 0; k < g_.size(); ++k) mutable_parameter_block_sizes()->push_back(2);
  }
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const Eigen::Index m = g_.front().rows();
    Eigen::Map<Eigen::VectorXd> r(residuals, m);
    r.setZero();
    for (std::size_t k = 0; k < g_.size(); ++k) r += w_ * g_[k] * Eigen::Vector2d(params[k][0], params[k][1]);
    if (jacobians)
      for (std::size_t k = 0; k < g_.size(); ++k)
        if (jacobians[k])
          for (Eigen::Index i = 0; i < m; ++i) jacobians[k][2 * i] = w_ * g_[k](i, 0), jacobians[k][2 * i + 1] = w_ * g_[k](i, 1);
    return true;
  }

 private:
  std::vector<Eigen::MatrixXd> g_;
  double w_;
};

// The tracks a problem of at most max_observations keeps (options.memory_budget's
// comment): every image's first kMinTracksPerImage tracks by views, then the
// rest by views, most first. Stable: equal tracks keep their order.
std::vector<BiasTrack> tracks_within(std::vector<BiasTrack> tracks, i64 max_observations, std::size_t images) {
  std::vector<std::size_t> order(tracks.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return tracks[a].views.size() > tracks[b].views.size(); });
  std::vector<bool> keep(tracks.size(), false);
  std::vector<i64> per_image(images, 0);
  i64 used = 0;
  auto take = [&](std::size_t t) {
    keep[t] = true;
    used += static_cast<i64>(tracks[t].views.size());
    for (const TrackObservation& v : tracks[t].views) ++per_image[static_cast<std::size_t>(v.image)];
  };
  for (const std::size_t t : order) {
    const bool needed = std::any_of(tracks[t].views.begin(), tracks[t].views.end(), [&](const TrackObservation& v) {
      return per_image[static_cast<std::size_t>(v.image)] < kMinTracksPerImage;
    });
    if (needed) take(t);
  }
  for (const std::size_t t : order)
    if (!keep[t] && used + static_cast<i64>(tracks[t].views.size()) <= max_observations) take(t);
  std::vector<BiasTrack> out;
  for (std::size_t t = 0; t < tracks.size(); ++t)
    if (keep[t]) out.push_back(std::move(tracks[t]));
  return out;
}

}  // namespace

BiasAdjustment adjust_rpc_biases(const std::vector<RpcModel>& rpcs, std::vector<BiasTrack> tracks,
                                 const BiasAdjustmentOptions& o, const std::vector<std::string>& names) {
  o.validate(rpcs.size());
  const Stopwatch watch;
  const std::size_t n = rpcs.size();
  BiasAdjustment result;
  const RpcModel& r0 = rpcs.front();
  const double hm = 0.5 * (o.height_min + o.height_max);
  const geometry::Localization centre = geometry::localize(r0, r0.samp_off, r0.line_off, hm);
  if (!centre.ok()) fail_input(names.front(), ": its RPC cannot be localized at its centre at ", hm, " m");
  const PointFrame frame(centre.lon, centre.lat, hm);
  if (o.memory_budget > 0) {
    i64 observations = 0;
    for (const BiasTrack& t : tracks) observations += static_cast<i64>(t.views.size());
    if (observations * kSolverBytesPerObservation > o.memory_budget) {
      const std::size_t given = tracks.size();
      tracks = tracks_within(std::move(tracks), o.memory_budget / kSolverBytesPerObservation, n);
      result.tracks_over_budget = static_cast<i64>(given - tracks.size());
    }
  }
  std::vector<std::array<double, 2>> bias(n, {0.0, 0.0});
  std::vector<std::array<double, 3>> points;
  std::vector<BiasTrack> kept;
  for (BiasTrack& t : tracks) {
    const TrackObservation& v0 = t.views[0];
    const TrackObservation& v1 = t.views[1];
    const geometry::Triangulation x =
        geometry::triangulate(rpcs[static_cast<std::size_t>(v0.image)], rpcs[static_cast<std::size_t>(v1.image)], v0.p, v1.p);
    if (!x.ok() || !(x.h > o.height_min - 0.5 * (o.height_max - o.height_min)) ||
        !(x.h < o.height_max + 0.5 * (o.height_max - o.height_min)))
      continue;
    const Eigen::Vector3d u = frame.local(x.lon, x.lat, x.h);
    points.push_back({u.x(), u.y(), u.z()});
    kept.push_back(std::move(t));
  }
  tracks.swap(kept);

  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.enable_fast_removal = true;
  ceres::Problem problem(po);
  ceres::LossFunctionWrapper loss(nullptr, ceres::TAKE_OWNERSHIP);  // least squares until the final solve
  struct Block {
    ceres::ResidualBlockId id;
    std::size_t track;
    int image;
    Eigen::Vector2d p;
  };
  std::vector<Block> blocks;
  for (std::size_t t = 0; t < tracks.size(); ++t)
    for (const TrackObservation& v : tracks[t].views)
      blocks.push_back({problem.AddResidualBlock(new Reprojection(&rpcs[static_cast<std::size_t>(v.image)], &frame, v.p),
                                                 &loss, bias[static_cast<std::size_t>(v.image)].data(), points[t].data()),
                        t, v.image, v.p});
  std::vector<bool> seen(n, false);
  for (const Block& b : blocks) seen[static_cast<std::size_t>(b.image)] = true;
  for (std::size_t i = 0; i < n; ++i)
    if (!seen[i])
      fail_input(names[i], ": no tie point track reaches this image (its view overlaps no other image's, or nothing "
                 "in it matched): it cannot be adjusted");
  for (std::size_t i = 0; i < n; ++i) problem.SetParameterBlockConstant(bias[i].data());

  auto residual_of = [&](const Block& b) {
    const Eigen::Vector3d g = frame.geodetic(points[b.track].data());
    const auto& bi = bias[static_cast<std::size_t>(b.image)];
    return Eigen::Vector2d(rpcs[static_cast<std::size_t>(b.image)].project(g.x(), g.y(), g.z()) +
                           Eigen::Vector2d(bi[0], bi[1]) - b.p);
  };
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = 1;  // the same result whatever the machine's thread count
  so.logging_type = ceres::SILENT;
  so.function_tolerance = 1e-10;
  so.parameter_tolerance = 1e-10;
  // The problem is nearly linear (RPCs are smooth over an AOI): a wide first
  // trust region takes Gauss-Newton steps from the first iteration (Ceres's
  // default, 1e4, damps the first ten); a failed step still shrinks it.
  so.initial_trust_region_radius = 1e8;
  auto solve = [&] {
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    result.iterations += static_cast<int>(summary.iterations.size());
    if (summary.termination_type == ceres::FAILURE)
      fail_input("bundle adjustment: the solver failed: ", summary.message);
  };
  // Per image and per pair, the residuals of the observations still in.
  std::vector<bool> active(blocks.size(), true);
  auto stats = [&](std::vector<ResidualStats>& per_image, std::map<std::pair<int, int>, ResidualStats>& per_pair) {
    std::vector<std::vector<Eigen::Vector2d>> by_image(n);
    std::map<std::pair<int, int>, std::vector<Eigen::Vector2d>> by_pair;
    std::vector<Eigen::Vector2d> all;
    std::size_t k = 0;
    while (k < blocks.size()) {
      std::size_t e = k;
      while (e < blocks.size() && blocks[e].track == blocks[k].track) ++e;
      for (std::size_t i = k; i < e; ++i) {
        if (!active[i]) continue;
        const Eigen::Vector2d r = residual_of(blocks[i]);
        by_image[static_cast<std::size_t>(blocks[i].image)].push_back(r);
        all.push_back(r);
        for (std::size_t j = k; j < e; ++j)
          if (j != i && active[j])
            by_pair[{std::min(blocks[i].image, blocks[j].image), std::max(blocks[i].image, blocks[j].image)}].push_back(r);
      }
      k = e;
    }
    per_image.clear();
    for (const auto& v : by_image) per_image.push_back(ResidualStats::of(v));
    per_pair.clear();
    for (const auto& [key, v] : by_pair) per_pair[key] = ResidualStats::of(v);
    return ResidualStats::of(all);
  };

  // Before: the points alone by least squares, every bias at 0 (given the
  // biases the points are independent and nearly linear: a few iterations).
  solve();
  result.before = stats(result.image_before, result.pair_before);

  // The biases free, under the gauge (the header's comment): every image's
  // projection Jacobian at the frame's centre, per metre of E, N, U.
  std::vector<Eigen::Matrix<double, 2, 3>> jac(n);
  for (std::size_t i = 0; i < n; ++i) {
    Eigen::Matrix<double, 2, 3> j;
    rpcs[i].project(frame.origin.x(), frame.origin.y(), frame.origin.z(), j);
    jac[i] = j * frame.per_metre;
  }
  std::vector<Eigen::MatrixXd> g(n);
  if (o.gauge == BiasGauge::Reference) {
    const auto& jr = jac[static_cast<std::size_t>(o.reference)];
    const Eigen::Vector3d ray = Eigen::Vector3d(jr.row(0).transpose()).cross(Eigen::Vector3d(jr.row(1).transpose())).normalized();
    for (std::size_t i = 0; i < n; ++i) g[i] = (jac[i] * ray).transpose();
  } else {
    for (std::size_t i = 0; i < n; ++i) g[i] = jac[i].transpose();
  }
  std::vector<double*> all;
  for (std::size_t i = 0; i < n; ++i) {
    all.push_back(bias[i].data());
    if (o.gauge == BiasGauge::Reference && static_cast<int>(i) == o.reference) continue;
    problem.SetParameterBlockVariable(bias[i].data());
  }
  problem.AddResidualBlock(new GaugeConstraint(g, 1e4), nullptr, all);
  // Drops the active observations whose residual exceeds limit, with the
  // tracks they leave with one view (which say nothing about the biases);
  // returns how many observations it dropped.
  std::vector<bool> point_removed(points.size(), false);
  auto drop_beyond = [&](double limit) {
    std::size_t dropped = 0;
    for (std::size_t k = 0; k < blocks.size(); ++k)
      if (active[k] && residual_of(blocks[k]).norm() > limit) {
        problem.RemoveResidualBlock(blocks[k].id);
        active[k] = false;
        ++dropped;
      }
    for (std::size_t k = 0; k < blocks.size();) {
      std::size_t e = k, alive = 0;
      while (e < blocks.size() && blocks[e].track == blocks[k].track) alive += active[e], ++e;
      if (alive == 1)
        for (std::size_t i = k; i < e; ++i)
          if (active[i]) problem.RemoveResidualBlock(blocks[i].id), active[i] = false, ++dropped;
      if (alive <= 1 && !point_removed[blocks[k].track]) {
        problem.RemoveParameterBlock(points[blocks[k].track].data());
        point_removed[blocks[k].track] = true;
      }
      k = e;
    }
    result.outliers += static_cast<i64>(dropped);
    return dropped;
  };
  // The gross outliers first: least squares with the biases free, dropping
  // what lies beyond outlier_px, until a round drops (almost) nothing. Least
  // squares converges in a few iterations where a robust loss started among
  // many outliers crawls (the observations in its flat tail barely move).
  for (int round = 0; round < kClipRounds; ++round) {
    const std::size_t active_before = static_cast<std::size_t>(std::count(active.begin(), active.end(), true));
    solve();
    if (static_cast<double>(drop_beyond(o.outlier_px)) <= kClipSettled * static_cast<double>(active_before)) break;
  }
  // Then the observations beyond outlier_sigmas standard deviations of the
  // residuals left (from their median length: 1.1774 sigma for a 2-D
  // Gaussian), and the robust loss on the rest, converged tightly ("after").
  std::vector<double> lengths;
  for (std::size_t k = 0; k < blocks.size(); ++k)
    if (active[k]) lengths.push_back(residual_of(blocks[k]).norm());
  if (lengths.empty())
    fail_input("bundle adjustment: every tie point observation lies beyond outlier_px = ", o.outlier_px,
               " px of the least-squares fit (the RPCs may be far off: raise outlier_px)");
  std::nth_element(lengths.begin(), lengths.begin() + static_cast<std::ptrdiff_t>(lengths.size() / 2), lengths.end());
  drop_beyond(std::min(o.outlier_px, o.outlier_sigmas * lengths[lengths.size() / 2] / 1.1774));
  loss.Reset(new ceres::CauchyLoss(o.loss_px), ceres::TAKE_OWNERSHIP);
  solve();
  result.after = stats(result.image_after, result.pair_after);

  std::vector<i64>& image_tracks = result.image_tracks;
  image_tracks.assign(n, 0);
  for (std::size_t k = 0; k < blocks.size();) {
    std::size_t e = k;
    int views = 0;
    while (e < blocks.size() && blocks[e].track == blocks[k].track) {
      if (active[e]) ++views, ++image_tracks[static_cast<std::size_t>(blocks[e].image)], ++result.observations;
      ++e;
    }
    if (views >= 2) ++result.tracks, ++result.tracks_by_views[views];
    k = e;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (image_tracks[i] == 0)
      fail_input(names[i], ": every tie point of this image was an outlier (its RPC may be far off: raise the "
                 "matching's prior threshold or outlier_px)");
    result.bias.emplace_back(bias[i][0], bias[i][1]);
  }
  result.seconds = watch.seconds();
  return result;
}

}  // namespace tessera::geometry
