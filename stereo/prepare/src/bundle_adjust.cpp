#include "tessera/stereo/bundle_adjust.hpp"

#include <ceres/ceres.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/image.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/affine.hpp"
#include "tessera/geometry/local_frame.hpp"
#include "tessera/geometry/triangulation.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using geometry::KeypointSet;
using geometry::Match;
using geometry::RpcModel;

AdjustGauge parse_adjust_gauge(const std::string& name) {
  if (name == "reference") return AdjustGauge::Reference;
  if (name == "zero-mean") return AdjustGauge::ZeroMean;
  fail_input("unknown gauge '", name, "': expected reference or zero-mean");
}

const char* to_string(AdjustGauge g) { return g == AdjustGauge::Reference ? "reference" : "zero-mean"; }

void BundleAdjustOptions::validate(std::size_t images) const {
  const char* what = "bundle adjustment option ";
  if (!(std::isfinite(height_min) && std::isfinite(height_max) && height_min < height_max))
    fail_input(what, "height range [", height_min, ", ", height_max, "]: needs min < max (metres above the ellipsoid)");
  if (window < 64) fail_input(what, "window = ", window, ": must be >= 64 px");
  sift.validate();
  if (!(ratio > 0 && ratio <= 1)) fail_input(what, "ratio = ", ratio, ": must lie in (0, 1]");
  if (!(prior_threshold_px > 0 && std::isfinite(prior_threshold_px)))
    fail_input(what, "prior_threshold_px = ", prior_threshold_px, ": must be > 0");
  if (!(ransac_threshold_px > 0 && std::isfinite(ransac_threshold_px)))
    fail_input(what, "ransac_threshold_px = ", ransac_threshold_px, ": must be > 0");
  if (min_window_matches < 8) fail_input(what, "min_window_matches = ", min_window_matches, ": must be >= 8");
  if (!(loss_px > 0 && std::isfinite(loss_px))) fail_input(what, "loss_px = ", loss_px, ": must be > 0");
  if (!(outlier_px > 0 && std::isfinite(outlier_px))) fail_input(what, "outlier_px = ", outlier_px, ": must be > 0");
  if (!(outlier_sigmas >= 1 && std::isfinite(outlier_sigmas)))
    fail_input(what, "outlier_sigmas = ", outlier_sigmas, ": must be >= 1");
  if (max_iterations < 1) fail_input(what, "max_iterations = ", max_iterations, ": must be >= 1");
  if (threads < 0) fail_input(what, "threads = ", threads, ": must be >= 0");
  if (memory_budget < (16LL << 20)) fail_input(what, "memory budget ", memory_budget, " bytes: must be >= 16 MiB");
  if (images < 2) fail_input("bundle adjustment needs at least 2 images (got ", images, ")");
  if (gauge == AdjustGauge::Reference && (reference < 0 || static_cast<std::size_t>(reference) >= images))
    fail_input(what, "reference = ", reference, ": must name one of the ", images, " images (0-based)");
}

nlohmann::json BundleAdjustOptions::to_json() const {
  return {{"height_range_m", {height_min, height_max}},
          {"window_px", window},
          {"max_keypoints_per_window", sift.max_keypoints},
          {"contrast_threshold", sift.contrast_threshold},
          {"ratio", ratio},
          {"prior_threshold_px", prior_threshold_px},
          {"ransac_threshold_px", ransac_threshold_px},
          {"min_window_matches", min_window_matches},
          {"loss_px", loss_px},
          {"outlier_px", outlier_px},
          {"outlier_sigmas", outlier_sigmas},
          {"gauge", to_string(gauge)},
          {"reference", reference},
          {"max_iterations", max_iterations}};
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

nlohmann::json ResidualStats::to_json() const {
  return {{"observations", observations}, {"rms_px", rms_px},         {"median_px", median_px}, {"p90_px", p90_px},
          {"max_px", max_px},             {"mean_dx_px", mean_dx_px}, {"mean_dy_px", mean_dy_px}};
}

RpcModel BundleAdjustResult::corrected(std::size_t image, const RpcModel& rpc) const {
  TESSERA_ASSERT(image < images.size(), "image ", image, " of ", images.size());
  return geometry::apply_bias(rpc, images[image].dx, images[image].dy);
}

std::string BundleAdjustResult::brief() const {
  std::ostringstream s;
  s << images.size() << " images, " << pairs.size() << " pairs with tie points, " << tracks << " tracks, " << observations
    << " observations (" << outliers << " outliers dropped); residual RMS " << before.rms_px << " -> " << after.rms_px
    << " px, median " << before.median_px << " -> " << after.median_px << " px; biases (gauge " << gauge << "):";
  for (const ImageAdjustment& i : images) s << " " << i.id << " (" << i.dx << ", " << i.dy << ")";
  s << "; " << seconds << " s";
  return s.str();
}

nlohmann::json BundleAdjustResult::to_json() const {
  nlohmann::json imgs = nlohmann::json::array(), prs = nlohmann::json::array(), views = nlohmann::json::object();
  for (const ImageAdjustment& i : images)
    imgs.push_back({{"id", i.id},
                    {"bias_px", {{"dx", i.dx}, {"dy", i.dy}}},
                    {"keypoints", i.keypoints},
                    {"tracks", i.tracks},
                    {"before", i.before.to_json()},
                    {"after", i.after.to_json()}});
  for (const PairTies& p : pairs)
    prs.push_back({{"a", images[static_cast<std::size_t>(p.a)].id},
                   {"b", images[static_cast<std::size_t>(p.b)].id},
                   {"tie_points", p.tie_points},
                   {"before", p.before.to_json()},
                   {"after", p.after.to_json()}});
  for (const auto& [v, n] : tracks_by_views) views[std::to_string(v)] = n;
  return {{"images", imgs},
          {"pairs", prs},
          {"tracks", tracks},
          {"tracks_by_views", views},
          {"observations", observations},
          {"outliers", outliers},
          {"conflicting_tracks", conflicting_tracks},
          {"before", before.to_json()},
          {"after", after.to_json()},
          {"gauge", gauge},
          {"iterations", iterations},
          {"bias_convention", "corrected RPC(lon, lat, h) = RPC(lon, lat, h) + (dx, dy) pixels"},
          {"seconds", {{"detect", detect_seconds}, {"match", match_seconds}, {"solve", solve_seconds}, {"total", seconds}}}};
}

namespace {

// One image's keypoints, window by window: window k's are
// [first[k], first[k + 1]) of the set.
struct ImageKeypoints {
  KeypointSet set;
  std::vector<Rect> windows;
  std::vector<std::size_t> first;
};

std::vector<Rect> windows_of(const Rect& extent, i64 side) {
  std::vector<Rect> out;
  for (i64 y = 0; y < extent.height; y += side)
    for (i64 x = 0; x < extent.width; x += side) out.push_back(Rect{x, y, side, side}.intersect(extent));
  return out;
}

KeypointSet subset(const KeypointSet& k, std::size_t begin, std::size_t end) {
  KeypointSet out;
  out.keypoints.assign(k.keypoints.begin() + static_cast<std::ptrdiff_t>(begin), k.keypoints.begin() + static_cast<std::ptrdiff_t>(end));
  out.descriptors.assign(k.descriptors.begin() + static_cast<std::ptrdiff_t>(128 * begin),
                         k.descriptors.begin() + static_cast<std::ptrdiff_t>(128 * end));
  return out;
}

ImageKeypoints detect_keypoints(const AdjustImage& image, const BundleAdjustOptions& o, tbb::task_arena& arena) {
  const auto source = raster::GdalSource::open(image.image);
  ImageKeypoints k;
  k.windows = windows_of(source->info().extent(), o.window);
  std::vector<KeypointSet> per(k.windows.size());
  arena.execute([&] {
    tbb::parallel_for(std::size_t{0}, k.windows.size(), [&](std::size_t w) {
      Image<float> pixels(k.windows[w]);
      source->read_as(0, k.windows[w], AnyView::of(pixels.view()));
      try {
        per[w] = geometry::detect_sift(pixels.cview(), o.sift);
      } catch (const InputError&) {
        // A window without valid pixels has no keypoints.
      }
    });
  });
  for (const KeypointSet& s : per) {
    k.first.push_back(k.set.keypoints.size());
    k.set.keypoints.insert(k.set.keypoints.end(), s.keypoints.begin(), s.keypoints.end());
    k.set.descriptors.insert(k.set.descriptors.end(), s.descriptors.begin(), s.descriptors.end());
  }
  k.first.push_back(k.set.keypoints.size());
  return k;
}

// A tie point: keypoint ka of image a and kb of image b (indices into their sets).
struct Tie {
  int a = 0, b = 0;
  int ka = 0, kb = 0;
};

// The tie points of window w of image a with image b.
std::vector<Tie> window_ties(int a, int b, std::size_t w, const std::vector<AdjustImage>& images,
                             const std::vector<ImageKeypoints>& kps, const BundleAdjustOptions& o) {
  const RpcModel& ra = images[static_cast<std::size_t>(a)].rpc;
  const RpcModel& rb = images[static_cast<std::size_t>(b)].rpc;
  const ImageKeypoints& A = kps[static_cast<std::size_t>(a)];
  const ImageKeypoints& B = kps[static_cast<std::size_t>(b)];
  const std::size_t a0 = A.first[w], a1 = A.first[w + 1];
  if (a1 - a0 < static_cast<std::size_t>(o.min_window_matches)) return {};
  const Rect& win = A.windows[w];
  // Where the window lands in b over the heights: its corners and centre.
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  const double hm = 0.5 * (o.height_min + o.height_max);
  for (const double h : {o.height_min, hm, o.height_max})
    for (const double fy : {0.0, 0.5, 1.0})
      for (const double fx : {0.0, 0.5, 1.0}) {
        const double x = double(win.x) + fx * double(win.width - 1), y = double(win.y) + fy * double(win.height - 1);
        const geometry::Localization g = geometry::localize(ra, x, y, h);
        if (!g.ok()) return {};
        const Eigen::Vector2d q = rb.project(g.lon, g.lat, h);
        x0 = std::min(x0, q.x()), x1 = std::max(x1, q.x()), y0 = std::min(y0, q.y()), y1 = std::max(y1, q.y());
      }
  x0 -= o.prior_threshold_px, y0 -= o.prior_threshold_px, x1 += o.prior_threshold_px, y1 += o.prior_threshold_px;
  // b's keypoints there, from the windows of b the box meets.
  std::vector<int> picked;
  for (std::size_t v = 0; v < B.windows.size(); ++v) {
    const Rect& r = B.windows[v];
    if (double(r.right()) < x0 || double(r.x) > x1 || double(r.bottom()) < y0 || double(r.y) > y1) continue;
    for (std::size_t k = B.first[v]; k < B.first[v + 1]; ++k) {
      const Eigen::Vector2d& p = B.set.keypoints[k].p;
      if (p.x() >= x0 && p.x() <= x1 && p.y() >= y0 && p.y() <= y1) picked.push_back(static_cast<int>(k));
    }
  }
  if (picked.size() < static_cast<std::size_t>(o.min_window_matches)) return {};
  KeypointSet kb;
  for (const int k : picked) {
    kb.keypoints.push_back(B.set.keypoints[static_cast<std::size_t>(k)]);
    const float* d = B.set.descriptors.data() + 128 * static_cast<std::size_t>(k);
    kb.descriptors.insert(kb.descriptors.end(), d, d + 128);
  }
  const KeypointSet ka = subset(A.set, a0, a1);
  // The epipolar prior: both RPCs' affine approximations at the window's centre.
  const geometry::Localization c =
      geometry::localize(ra, double(win.x) + 0.5 * double(win.width - 1), double(win.y) + 0.5 * double(win.height - 1), hm);
  if (!c.ok()) return {};
  const geometry::LocalFrame frame(c.lon, c.lat, hm);
  geometry::SiftMatchOptions mo;
  mo.matcher = geometry::SiftMatcher::EpipolarBand;
  mo.ratio = o.ratio;
  mo.prior_F = geometry::affine_fundamental_matrix(geometry::affine_approximation(ra, c.lon, c.lat, hm, frame),
                                                   geometry::affine_approximation(rb, c.lon, c.lat, hm, frame));
  mo.prior_threshold_px = o.prior_threshold_px;
  const std::vector<geometry::KeypointMatch> m = geometry::match_keypoints(ka, kb, mo);
  if (m.size() < static_cast<std::size_t>(o.min_window_matches)) return {};
  std::vector<Match> positions;
  for (const auto& x : m)
    positions.push_back({ka.keypoints[static_cast<std::size_t>(x.i1)].p, kb.keypoints[static_cast<std::size_t>(x.i2)].p});
  geometry::AffineFundamentalSummary f;
  try {
    f = geometry::estimate_affine_fundamental(positions, {.inlier_threshold_px = o.ransac_threshold_px});
  } catch (const InputError&) {
    return {};  // no consistent epipolar model in this window
  }
  std::vector<Tie> out;
  for (std::size_t k = 0; k < m.size(); ++k)
    if (f.inliers[k]) out.push_back({a, b, static_cast<int>(a0) + m[k].i1, picked[static_cast<std::size_t>(m[k].i2)]});
  return out;
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[static_cast<std::size_t>(x)] != x) {
      parent[static_cast<std::size_t>(x)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
      x = parent[static_cast<std::size_t>(x)];
    }
    return x;
  }
  void join(int a, int b) {
    a = find(a), b = find(b);
    if (a != b) parent[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
  }
};

struct Observation {
  int image = 0;
  Eigen::Vector2d p;
};
struct Track {
  std::vector<Observation> views;  // by image, ascending
};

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

}  // namespace

BundleAdjustResult bundle_adjust(const std::vector<AdjustImage>& images, const BundleAdjustOptions& o) {
  o.validate(images.size());
  const Stopwatch total;
  const std::size_t n = images.size();
  BundleAdjustResult result;
  result.gauge = o.gauge == AdjustGauge::Reference ? "reference image " + images[static_cast<std::size_t>(o.reference)].id
                                                    : std::string("zero-mean biases");
  // 1. Keypoints, one image at a time, as many windows at once as the budget holds.
  const std::int64_t window_bytes = geometry::sift_detect_bytes(o.window, o.window, o.sift);
  const int threads = o.threads > 0 ? o.threads : tbb::this_task_arena::max_concurrency();
  const int concurrency = static_cast<int>(std::clamp<std::int64_t>(o.memory_budget / std::max<std::int64_t>(1, window_bytes), 1, threads));
  tbb::task_arena arena(concurrency);
  Stopwatch step;
  std::vector<ImageKeypoints> kps;
  for (const AdjustImage& image : images) kps.push_back(detect_keypoints(image, o, arena));
  result.detect_seconds = step.seconds();

  // 2. Tie points of every pair, window by window of its first image.
  step.restart();
  struct Job {
    int a, b;
    std::size_t window;
  };
  std::vector<Job> jobs;
  for (int a = 0; a < static_cast<int>(n); ++a)
    for (int b = a + 1; b < static_cast<int>(n); ++b)
      for (std::size_t w = 0; w < kps[static_cast<std::size_t>(a)].windows.size(); ++w) jobs.push_back({a, b, w});
  std::vector<std::vector<Tie>> found(jobs.size());
  tbb::task_arena match_arena(threads);
  match_arena.execute([&] {
    tbb::parallel_for(std::size_t{0}, jobs.size(), [&](std::size_t j) {
      found[j] = window_ties(jobs[j].a, jobs[j].b, jobs[j].window, images, kps, o);
    });
  });
  result.match_seconds = step.seconds();

  // 3. Tracks.
  std::vector<int> offset(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) offset[i + 1] = offset[i] + static_cast<int>(kps[i].set.keypoints.size());
  UnionFind uf(static_cast<std::size_t>(offset[n]));
  std::map<std::pair<int, int>, i64> ties_per_pair;
  for (const auto& list : found)
    for (const Tie& t : list) {
      uf.join(offset[static_cast<std::size_t>(t.a)] + t.ka, offset[static_cast<std::size_t>(t.b)] + t.kb);
      ++ties_per_pair[{t.a, t.b}];
    }
  if (ties_per_pair.empty()) fail_input("bundle adjustment: no tie points between any two of the ", n, " images");
  std::map<int, std::vector<int>> members;  // root -> global keypoint ids, ascending
  for (const auto& list : found)
    for (const Tie& t : list)
      for (const int g : {offset[static_cast<std::size_t>(t.a)] + t.ka, offset[static_cast<std::size_t>(t.b)] + t.kb})
        members[uf.find(g)].push_back(g);
  std::vector<Track> tracks;
  for (auto& [root, ids] : members) {
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    Track t;
    bool conflict = false;
    for (const int g : ids) {
      const int image = static_cast<int>(std::upper_bound(offset.begin(), offset.end(), g) - offset.begin()) - 1;
      if (!t.views.empty() && t.views.back().image == image) conflict = true;
      t.views.push_back({image, kps[static_cast<std::size_t>(image)].set.keypoints[static_cast<std::size_t>(g - offset[static_cast<std::size_t>(image)])].p});
    }
    if (conflict) {
      ++result.conflicting_tracks;
      continue;
    }
    tracks.push_back(std::move(t));
  }
  kps.clear();  // the descriptors are no longer needed

  // 4. World points, started at the triangulation of each track's first two views.
  step.restart();
  const RpcModel& r0 = images.front().rpc;
  const double hm = 0.5 * (o.height_min + o.height_max);
  const geometry::Localization centre = geometry::localize(r0, r0.samp_off, r0.line_off, hm);
  if (!centre.ok()) fail_input(images.front().image.string(), ": its RPC cannot be localized at its centre at ", hm, " m");
  const PointFrame frame(centre.lon, centre.lat, hm);
  std::vector<std::array<double, 2>> bias(n, {0.0, 0.0});
  std::vector<std::array<double, 3>> points;
  std::vector<Track> kept;
  for (Track& t : tracks) {
    const Observation& v0 = t.views[0];
    const Observation& v1 = t.views[1];
    const geometry::Triangulation x =
        geometry::triangulate(images[static_cast<std::size_t>(v0.image)].rpc, images[static_cast<std::size_t>(v1.image)].rpc, v0.p, v1.p);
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
  ceres::Problem problem(po);
  ceres::CauchyLoss loss(o.loss_px);
  struct Block {
    ceres::ResidualBlockId id;
    std::size_t track;
    int image;
    Eigen::Vector2d p;
  };
  std::vector<Block> blocks;
  for (std::size_t t = 0; t < tracks.size(); ++t)
    for (const Observation& v : tracks[t].views)
      blocks.push_back({problem.AddResidualBlock(new Reprojection(&images[static_cast<std::size_t>(v.image)].rpc, &frame, v.p),
                                                 &loss, bias[static_cast<std::size_t>(v.image)].data(), points[t].data()),
                        t, v.image, v.p});
  std::vector<bool> seen(n, false);
  for (const Block& b : blocks) seen[static_cast<std::size_t>(b.image)] = true;
  for (std::size_t i = 0; i < n; ++i)
    if (!seen[i])
      fail_input(images[i].image.string(), ": no tie point track reaches image '", images[i].id,
                 "' (its view overlaps no other image's, or nothing in it matched): it cannot be adjusted");
  for (std::size_t i = 0; i < n; ++i) problem.SetParameterBlockConstant(bias[i].data());

  auto residual_of = [&](const Block& b) {
    const Eigen::Vector3d g = frame.geodetic(points[b.track].data());
    const auto& bi = bias[static_cast<std::size_t>(b.image)];
    return Eigen::Vector2d(images[static_cast<std::size_t>(b.image)].rpc.project(g.x(), g.y(), g.z()) +
                           Eigen::Vector2d(bi[0], bi[1]) - b.p);
  };
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = 1;  // the same result whatever the machine's thread count
  so.logging_type = ceres::SILENT;
  so.function_tolerance = 1e-10;
  so.parameter_tolerance = 1e-10;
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

  // Before: the points alone, every bias at 0.
  solve();
  std::vector<ResidualStats> image_before, image_after;
  std::map<std::pair<int, int>, ResidualStats> pair_before, pair_after;
  result.before = stats(image_before, pair_before);

  // The biases free, under the gauge (the header's comment): every image's
  // projection Jacobian at the frame's centre, per metre of E, N, U.
  std::vector<Eigen::Matrix<double, 2, 3>> jac(n);
  for (std::size_t i = 0; i < n; ++i) {
    Eigen::Matrix<double, 2, 3> j;
    images[i].rpc.project(frame.origin.x(), frame.origin.y(), frame.origin.z(), j);
    jac[i] = j * frame.per_metre;
  }
  std::vector<Eigen::MatrixXd> g(n);
  if (o.gauge == AdjustGauge::Reference) {
    const auto& jr = jac[static_cast<std::size_t>(o.reference)];
    const Eigen::Vector3d ray = Eigen::Vector3d(jr.row(0).transpose()).cross(Eigen::Vector3d(jr.row(1).transpose())).normalized();
    for (std::size_t i = 0; i < n; ++i) g[i] = (jac[i] * ray).transpose();
  } else {
    for (std::size_t i = 0; i < n; ++i) g[i] = jac[i].transpose();
  }
  std::vector<double*> all;
  for (std::size_t i = 0; i < n; ++i) {
    all.push_back(bias[i].data());
    if (o.gauge == AdjustGauge::Reference && static_cast<int>(i) == o.reference) continue;
    problem.SetParameterBlockVariable(bias[i].data());
  }
  problem.AddResidualBlock(new GaugeConstraint(g, 1e4), nullptr, all);
  solve();
  // Outliers out, then the final solve: beyond outlier_px, or beyond
  // outlier_sigmas standard deviations of the residuals (from their median
  // length: 1.1774 sigma for a 2-D Gaussian), whichever is smaller.
  std::vector<double> lengths;
  for (std::size_t k = 0; k < blocks.size(); ++k) lengths.push_back(residual_of(blocks[k]).norm());
  std::vector<double> sorted = lengths;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
  const double sigma = sorted[sorted.size() / 2] / 1.1774;
  const double limit = std::min(o.outlier_px, o.outlier_sigmas * sigma);
  for (std::size_t k = 0; k < blocks.size(); ++k)
    if (lengths[k] > limit) {
      problem.RemoveResidualBlock(blocks[k].id);
      active[k] = false;
      ++result.outliers;
    }
  // A track left with fewer than two observations says nothing about the biases.
  for (std::size_t k = 0; k < blocks.size();) {
    std::size_t e = k, alive = 0;
    while (e < blocks.size() && blocks[e].track == blocks[k].track) alive += active[e], ++e;
    if (alive == 1)
      for (std::size_t i = k; i < e; ++i)
        if (active[i]) problem.RemoveResidualBlock(blocks[i].id), active[i] = false, ++result.outliers;
    if (alive <= 1) problem.RemoveParameterBlock(points[blocks[k].track].data());
    k = e;
  }
  solve();
  result.after = stats(image_after, pair_after);
  result.solve_seconds = step.seconds();

  std::vector<i64> image_tracks(n, 0);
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
      fail_input(images[i].image.string(), ": every tie point of image '", images[i].id,
                 "' was an outlier (its RPC may be far off: raise prior_threshold_px or outlier_px)");
    result.images.push_back({images[i].id, bias[i][0], bias[i][1], static_cast<i64>(offset[i + 1] - offset[i]),
                             image_tracks[i], image_before[i], image_after[i]});
  }
  for (const auto& [key, count] : ties_per_pair) {
    PairTies p{key.first, key.second, count, {}, {}};
    if (auto it = pair_before.find(key); it != pair_before.end()) p.before = it->second;
    if (auto it = pair_after.find(key); it != pair_after.end()) p.after = it->second;
    result.pairs.push_back(p);
  }
  result.seconds = total.seconds();
  return result;
}

void write_adjustment(const fs::path& dir, const std::vector<AdjustImage>& images, const BundleAdjustOptions& options,
                      const BundleAdjustResult& result) {
  fs::create_directories(dir);
  nlohmann::json rpcs = nlohmann::json::object();
  for (std::size_t i = 0; i < images.size(); ++i) {
    const RpcModel corrected = result.corrected(i, images[i].rpc);
    nlohmann::json keys = nlohmann::json::object();
    for (const auto& [k, v] : geometry::rpc_to_metadata(corrected)) keys[k] = v;
    rpcs[images[i].id] = keys;
    geometry::write_rpb(corrected, dir / (images[i].id + ".RPB"));
  }
  nlohmann::json j = result.to_json();
  j["options"] = options.to_json();
  write_file_atomically(dir / "rpcs.json", nlohmann::json{{"corrected_rpcs", rpcs}}.dump(2) + "\n");
  write_file_atomically(dir / "adjust.json", j.dump(2) + "\n");
}

std::map<std::string, RpcModel> read_adjusted_rpcs(const fs::path& rpcs_json) {
  nlohmann::json j;
  try {
    std::ifstream in(rpcs_json);
    if (!in) fail_input(rpcs_json.string(), ": cannot be read");
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    fail_input(rpcs_json.string(), ": not valid JSON (", e.what(), ")");
  }
  if (!j.contains("corrected_rpcs") || !j["corrected_rpcs"].is_object())
    fail_input(rpcs_json.string(), ": no \"corrected_rpcs\" object (not the rpcs.json of tessera adjust)");
  std::map<std::string, RpcModel> out;
  for (const auto& [id, keys] : j["corrected_rpcs"].items()) {
    Metadata md;
    if (!keys.is_object()) fail_input(rpcs_json.string(), ": corrected_rpcs.", id, " is not an object");
    for (const auto& [k, v] : keys.items()) {
      if (!v.is_string()) fail_input(rpcs_json.string(), ": corrected_rpcs.", id, ".", k, " is not a string");
      md.emplace_back(k, v.get<std::string>());
    }
    out[id] = geometry::rpc_from_metadata(md, rpcs_json.string() + " (corrected_rpcs." + id + ")");
  }
  return out;
}

}  // namespace tessera::stereo
