#include "tessera/stereo/bundle_adjust.hpp"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numeric>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/image.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/affine.hpp"
#include "tessera/geometry/keypoint_grid.hpp"
#include "tessera/geometry/local_frame.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using geometry::KeypointSet;
using geometry::Match;
using geometry::RpcModel;

geometry::BiasAdjustmentOptions BundleAdjustOptions::solver_options() const {
  geometry::BiasAdjustmentOptions o;
  o.height_min = height_min, o.height_max = height_max;
  o.loss_px = loss_px, o.outlier_px = outlier_px, o.outlier_sigmas = outlier_sigmas;
  o.gauge = gauge, o.reference = reference, o.max_iterations = max_iterations;
  o.memory_budget = memory_budget;  // the keypoints are freed before the solve: it gets the whole budget
  return o;
}

void BundleAdjustOptions::validate(std::size_t images) const {
  const char* what = "bundle adjustment option ";
  if (!(std::isfinite(height_min) && std::isfinite(height_max) && height_min < height_max))
    fail_input(what, "height range [", height_min, ", ", height_max, "]: needs min < max (metres above the ellipsoid)");
  keypoints.validate();
  if (!(ratio > 0 && ratio <= 1)) fail_input(what, "ratio = ", ratio, ": must lie in (0, 1]");
  if (!(prior_threshold_px > 0 && std::isfinite(prior_threshold_px)))
    fail_input(what, "prior_threshold_px = ", prior_threshold_px, ": must be > 0");
  if (!(ransac_threshold_px > 0 && std::isfinite(ransac_threshold_px)))
    fail_input(what, "ransac_threshold_px = ", ransac_threshold_px, ": must be > 0");
  if (min_window_matches < 8) fail_input(what, "min_window_matches = ", min_window_matches, ": must be >= 8");
  solver_options().validate(images);
  if (threads < 0) fail_input(what, "threads = ", threads, ": must be >= 0");
  if (memory_budget < (16LL << 20)) fail_input(what, "memory budget ", memory_budget, " bytes: must be >= 16 MiB");
}

nlohmann::json BundleAdjustOptions::to_json() const {
  return {{"height_range_m", {height_min, height_max}},
          {"window_px", keypoints.window},
          {"margin_px", keypoints.margin},
          {"max_keypoints_per_window", keypoints.sift.max_keypoints},
          {"contrast_threshold", keypoints.sift.contrast_threshold},
          {"ratio", ratio},
          {"prior_threshold_px", prior_threshold_px},
          {"ransac_threshold_px", ransac_threshold_px},
          {"min_window_matches", min_window_matches},
          {"loss_px", loss_px},
          {"outlier_px", outlier_px},
          {"outlier_sigmas", outlier_sigmas},
          {"gauge", geometry::to_string(gauge)},
          {"reference", reference},
          {"max_iterations", max_iterations}};
}

RpcModel BundleAdjustResult::corrected(std::size_t image, const RpcModel& rpc) const {
  TESSERA_ASSERT(image < images.size(), "image ", image, " of ", images.size());
  return geometry::apply_bias(rpc, images[image].dx, images[image].dy);
}

std::string BundleAdjustResult::brief() const {
  std::ostringstream s;
  s << images.size() << " images, " << pairs.size() << " pairs with tie points, " << tracks << " tracks, " << observations
    << " observations (" << outliers << " outliers dropped";
  if (tracks_over_budget > 0) s << ", " << tracks_over_budget << " tracks left out to fit the memory budget";
  s << "); residual RMS " << before.rms_px << " -> " << after.rms_px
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
          {"tracks_over_budget", tracks_over_budget},
          {"keypoints_per_window", keypoints_per_window},
          {"before", before.to_json()},
          {"after", after.to_json()},
          {"gauge", gauge},
          {"iterations", iterations},
          {"bias_convention", "corrected RPC(lon, lat, h) = RPC(lon, lat, h) + (dx, dy) pixels"},
          {"seconds", {{"detect", detect_seconds}, {"match", match_seconds}, {"solve", solve_seconds}, {"total", seconds}}}};
}

namespace {

// Every image's keypoints are held until the tracks are made.
using geometry::kGridKeypointBytes;
using ImageKeypoints = geometry::KeypointGrid;
// Windows matched per batch before their tie points join the tracks: enough
// to keep every thread busy, few enough that the batch's tie points are small.
constexpr std::size_t kJobsPerBatch = 1024;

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
    const std::uint8_t* d = B.set.descriptors.data() + 128 * static_cast<std::size_t>(k);
    kb.descriptors.insert(kb.descriptors.end(), d, d + 128);
  }
  const KeypointSet ka = A.window_keypoints(w);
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

}  // namespace

BundleAdjustResult bundle_adjust(const std::vector<AdjustImage>& images, const BundleAdjustOptions& o) {
  o.validate(images.size());
  const Stopwatch total;
  const std::size_t n = images.size();
  BundleAdjustResult result;
  result.gauge = o.gauge == AdjustGauge::Reference ? "reference image " + images[static_cast<std::size_t>(o.reference)].id
                                                    : std::string("zero-mean biases");
  // 1. Keypoints, one image at a time (or read from the images' keypoint
  // files). Half the budget holds the keypoints of every image (fewer per
  // window on large AOIs), the other half the windows being detected.
  std::int64_t windows = 0;
  std::vector<RasterInfo> infos;
  for (const AdjustImage& image : images) {
    infos.push_back(raster::GdalSource::open(image.image)->info());
    const i64 side = o.keypoints.window;
    windows += ((infos.back().width + side - 1) / side) * ((infos.back().height + side - 1) / side);
  }
  geometry::KeypointGridOptions detect = o.keypoints;
  detect.sift.max_keypoints = static_cast<int>(
      std::clamp<std::int64_t>(o.memory_budget / 2 / (windows * kGridKeypointBytes), 1, o.keypoints.sift.max_keypoints));
  result.keypoints_per_window = detect.sift.max_keypoints;
  StreamOptions stream;
  stream.threads = o.threads;
  stream.memory_budget = o.memory_budget / 2;
  Stopwatch step;
  std::vector<ImageKeypoints> kps;
  for (std::size_t i = 0; i < n; ++i) {
    const AdjustImage& image = images[i];
    if (image.keypoints.empty()) {
      kps.push_back(geometry::detect_keypoint_grid(*raster::GdalSource::open(image.image), detect, stream));
    } else {
      kps.push_back(geometry::read_keypoint_grid(image.keypoints, detect.sift.max_keypoints));
      kps.back().check_image(infos[i], image.keypoints.string(), image.image.string());
    }
  }
  result.detect_seconds = step.seconds();

  // 2. Tie points of every pair, window by window of its first image, joined
  // into tracks (3.) batch by batch as they are found: a pair's tie points
  // are not held (an AOI of 50 images has millions). The components do not
  // depend on the order of the joins (a component's root is its smallest id).
  step.restart();
  struct Job {
    int a, b;
    std::size_t window;
  };
  std::vector<Job> jobs;
  for (int a = 0; a < static_cast<int>(n); ++a)
    for (int b = a + 1; b < static_cast<int>(n); ++b)
      for (std::size_t w = 0; w < kps[static_cast<std::size_t>(a)].windows.size(); ++w) jobs.push_back({a, b, w});
  std::vector<int> offset(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) offset[i + 1] = offset[i] + static_cast<int>(kps[i].set.keypoints.size());
  UnionFind uf(static_cast<std::size_t>(offset[n]));
  std::vector<bool> tied(static_cast<std::size_t>(offset[n]), false);
  std::map<std::pair<int, int>, i64> ties_per_pair;
  const int threads = o.threads > 0 ? o.threads : tbb::this_task_arena::max_concurrency();
  tbb::task_arena match_arena(threads);
  std::vector<std::vector<Tie>> found(std::min<std::size_t>(jobs.size(), kJobsPerBatch));
  for (std::size_t first = 0; first < jobs.size(); first += kJobsPerBatch) {
    const std::size_t count = std::min(kJobsPerBatch, jobs.size() - first);
    match_arena.execute([&] {
      tbb::parallel_for(std::size_t{0}, count, [&](std::size_t j) {
        const Job& job = jobs[first + j];
        found[j] = window_ties(job.a, job.b, job.window, images, kps, o);
      });
    });
    for (std::size_t j = 0; j < count; ++j) {
      for (const Tie& t : found[j]) {
        const int ga = offset[static_cast<std::size_t>(t.a)] + t.ka, gb = offset[static_cast<std::size_t>(t.b)] + t.kb;
        uf.join(ga, gb);
        tied[static_cast<std::size_t>(ga)] = tied[static_cast<std::size_t>(gb)] = true;
        ++ties_per_pair[{t.a, t.b}];
      }
      found[j] = {};
    }
  }
  result.match_seconds = step.seconds();

  // 3. Tracks.
  if (ties_per_pair.empty()) fail_input("bundle adjustment: no tie points between any two of the ", n, " images");
  std::map<int, std::vector<int>> members;  // root -> global keypoint ids, ascending
  for (int g = 0; g < offset[n]; ++g)
    if (tied[static_cast<std::size_t>(g)]) members[uf.find(g)].push_back(g);
  std::vector<geometry::BiasTrack> tracks;
  for (const auto& [root, ids] : members) {
    geometry::BiasTrack t;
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
  // The keypoints are no longer needed: the solver gets the whole budget.
  kps.clear();
  members.clear();
  uf = UnionFind(0);
  tied = {};
  release_freed_memory();

  // 4. The biases.
  step.restart();
  std::vector<RpcModel> rpcs;
  std::vector<std::string> names;
  for (const AdjustImage& image : images) rpcs.push_back(image.rpc), names.push_back(image.image.string() + " (image '" + image.id + "')");
  const geometry::BiasAdjustment a = geometry::adjust_rpc_biases(rpcs, std::move(tracks), o.solver_options(), names);
  result.solve_seconds = step.seconds();
  result.before = a.before, result.after = a.after;
  result.tracks = a.tracks, result.observations = a.observations, result.outliers = a.outliers;
  result.tracks_over_budget = a.tracks_over_budget;
  result.tracks_by_views = a.tracks_by_views;
  result.iterations = a.iterations;
  for (std::size_t i = 0; i < n; ++i)
    result.images.push_back({images[i].id, a.bias[i].x(), a.bias[i].y(), static_cast<i64>(offset[i + 1] - offset[i]),
                             a.image_tracks[i], a.image_before[i], a.image_after[i]});
  for (const auto& [key, count] : ties_per_pair) {
    PairTies p{key.first, key.second, count, {}, {}};
    if (auto it = a.pair_before.find(key); it != a.pair_before.end()) p.before = it->second;
    if (auto it = a.pair_after.find(key); it != a.pair_after.end()) p.after = it->second;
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
    rpcs[images[i].id] = rpc_to_json(corrected);
    geometry::write_rpb(corrected, dir / (images[i].id + ".RPB"));
  }
  nlohmann::json j = result.to_json();
  j["options"] = options.to_json();
  write_file_atomically(dir / "rpcs.json", nlohmann::json{{"corrected_rpcs", rpcs}}.dump(2) + "\n");
  write_file_atomically(dir / "adjust.json", j.dump(2) + "\n");
}

std::map<std::string, RpcModel> read_adjusted_rpcs(const fs::path& rpcs_json) {
  const nlohmann::json j = read_json_file(rpcs_json, " (tessera adjust writes it)");
  if (!j.contains("corrected_rpcs") || !j["corrected_rpcs"].is_object())
    fail_input(rpcs_json.string(), ": no \"corrected_rpcs\" object (not the rpcs.json of tessera adjust)");
  std::map<std::string, RpcModel> out;
  for (const auto& [id, keys] : j["corrected_rpcs"].items())
    out[id] = rpc_from_json(keys, rpcs_json.string() + " (corrected_rpcs." + id + ")");
  return out;
}

}  // namespace tessera::stereo
