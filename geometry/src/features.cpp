#include "tessera/geometry/features.hpp"

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"

namespace tessera::geometry {

void SiftOptions::validate() const {
  if (max_keypoints < 1) fail_input("SiftOptions.max_keypoints = ", max_keypoints, ": must be >= 1");
  if (octave_layers < 1) fail_input("SiftOptions.octave_layers = ", octave_layers, ": must be >= 1");
  if (!(contrast_threshold > 0)) fail_input("SiftOptions.contrast_threshold = ", contrast_threshold, ": must be > 0");
  if (!(edge_threshold > 0)) fail_input("SiftOptions.edge_threshold = ", edge_threshold, ": must be > 0");
  if (!(sigma > 0)) fail_input("SiftOptions.sigma = ", sigma, ": must be > 0");
  if (!(stretch_low_percentile >= 0 && stretch_low_percentile < stretch_high_percentile &&
        stretch_high_percentile <= 100))
    fail_input("SiftOptions stretch percentiles ", stretch_low_percentile, ", ", stretch_high_percentile,
               ": need 0 <= low < high <= 100");
}

void SiftMatchOptions::validate() const {
  sift.validate();
  if (!(ratio > 0 && ratio <= 1)) fail_input("SiftMatchOptions.ratio = ", ratio, ": must be in (0, 1]");
  if (!(prior_threshold_px > 0)) fail_input("SiftMatchOptions.prior_threshold_px = ", prior_threshold_px, ": must be > 0");
  if (prior_F && !prior_F->allFinite()) fail_input("SiftMatchOptions.prior_F is not finite");
  ransac_options.validate();
}

namespace {

// 8-bit image of the window, stretched between two percentiles of the valid
// pixels, and the mask of valid pixels.
void to_8bit(View<const float> w, const SiftOptions& o, cv::Mat& image, cv::Mat& mask) {
  const int width = static_cast<int>(w.width()), height = static_cast<int>(w.height());
  std::vector<float> valid;
  valid.reserve(static_cast<std::size_t>(w.rect().area()));
  for (i64 y = w.y0(); y < w.rect().bottom(); ++y) {
    const float* row = w.row(y);
    for (int x = 0; x < width; ++x)
      if (std::isfinite(row[x])) valid.push_back(row[x]);
  }
  image = cv::Mat::zeros(height, width, CV_8U);
  mask = cv::Mat::zeros(height, width, CV_8U);
  if (valid.empty()) return;
  auto percentile = [&](double q) {
    const std::size_t k = std::min(valid.size() - 1, static_cast<std::size_t>(q / 100.0 * static_cast<double>(valid.size() - 1) + 0.5));
    std::nth_element(valid.begin(), valid.begin() + static_cast<std::ptrdiff_t>(k), valid.end());
    return static_cast<double>(valid[k]);
  };
  const double lo = percentile(o.stretch_low_percentile), hi = percentile(o.stretch_high_percentile);
  const double scale = hi > lo ? 255.0 / (hi - lo) : 0.0;
  for (int y = 0; y < height; ++y) {
    const float* row = w.row(w.y0() + y);
    auto* out = image.ptr<std::uint8_t>(y);
    auto* m = mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < width; ++x) {
      if (!std::isfinite(row[x])) continue;
      out[x] = static_cast<std::uint8_t>(std::lround(std::clamp((row[x] - lo) * scale, 0.0, 255.0)));
      m[x] = 255;
    }
  }
}

}  // namespace

KeypointSet detect_sift(View<const float> window, const SiftOptions& options) {
  options.validate();
  if (window.empty()) fail_input("detect_sift: the window ", window.rect(), " is empty");
  cv::Mat image, mask;
  to_8bit(window, options, image, mask);
  auto sift = cv::SIFT::create(0, options.octave_layers, options.contrast_threshold, options.edge_threshold, options.sigma);
  std::vector<cv::KeyPoint> kps;
  sift->detect(image, kps, mask);
  // A total order: the cap keeps the same keypoints whatever the detection order.
  std::sort(kps.begin(), kps.end(), [](const cv::KeyPoint& a, const cv::KeyPoint& b) {
    return std::make_tuple(-a.response, a.pt.y, a.pt.x, a.size, a.angle, a.octave) <
           std::make_tuple(-b.response, b.pt.y, b.pt.x, b.size, b.angle, b.octave);
  });
  if (static_cast<int>(kps.size()) > options.max_keypoints) kps.resize(static_cast<std::size_t>(options.max_keypoints));
  cv::Mat desc;
  if (!kps.empty()) sift->compute(image, kps, desc);
  KeypointSet out;
  out.keypoints.reserve(kps.size());
  out.descriptors.resize(kps.size() * 128);
  TESSERA_ASSERT(kps.empty() || (desc.rows == static_cast<int>(kps.size()) && desc.cols == 128 && desc.type() == CV_32F),
                 "unexpected SIFT descriptor matrix ", desc.rows, "x", desc.cols);
  for (std::size_t i = 0; i < kps.size(); ++i) {
    const cv::KeyPoint& k = kps[i];
    out.keypoints.push_back({Eigen::Vector2d(k.pt.x + static_cast<double>(window.x0()), k.pt.y + static_cast<double>(window.y0())),
                             k.size, k.angle, k.response, k.octave});
    const float* d = desc.ptr<float>(static_cast<int>(i));
    for (int c = 0; c < 128; ++c) {
      TESSERA_ASSERT(d[c] >= 0 && d[c] <= 255 && d[c] == std::nearbyint(d[c]), "SIFT descriptor value ", d[c],
                     " is not an integer in [0, 255]");
      out.descriptors[i * 128 + static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(d[c]);
    }
  }
  return out;
}

std::int64_t sift_detect_bytes(i64 width, i64 height, const SiftOptions& options) {
  const double pixels = double(std::max<i64>(width, 0)) * double(std::max<i64>(height, 0));
  const double pyramid = double(2 * options.octave_layers + 5) * 4.0 * 4.0 / 3.0 * sizeof(float);
  const double doubling = (1.0 + 4.0 + 4.0) * sizeof(float);  // float copy, upscaled, blurred base
  const double ours = 2.0;                                     // 8-bit image and mask
  const double raw_keypoints = double(sizeof(cv::KeyPoint)) * 2.0 / 16.0;  // vector growth x2
  // OpenCV's float descriptors while they are copied, ours (bytes), the keypoints.
  const double kept = double(options.max_keypoints) * (128 * sizeof(float) + 128 + sizeof(Keypoint) + sizeof(cv::KeyPoint));
  return static_cast<std::int64_t>(pixels * (pyramid + doubling + ours + raw_keypoints) + kept);
}

namespace {
// A detected set of max_keypoints: descriptors and positions.
std::int64_t kept_set_bytes(const SiftMatchOptions& options) { return std::int64_t{options.sift.max_keypoints} * (128 + 64); }
}  // namespace

std::int64_t keypoint_match_bytes(const SiftMatchOptions& options) {
  // Both sets, a nearest-pair record per keypoint each way and the candidate matches.
  const std::int64_t matching = std::int64_t{options.sift.max_keypoints} * (2 * 32 + sizeof(Match));
  return 2 * kept_set_bytes(options) + matching;
}

std::int64_t sift_match_bytes(const Rect& window1, const Rect& window2, const SiftMatchOptions& options) {
  const std::int64_t one = sift_detect_bytes(window1.width, window1.height, options.sift);
  const std::int64_t two = sift_detect_bytes(window2.width, window2.height, options.sift);
  // The first set is kept while the second is detected, then the matching.
  return std::max({one, two + kept_set_bytes(options), keypoint_match_bytes(options)});
}

namespace {

// The reference: OpenCV's brute-force matcher both ways (two full passes).
std::vector<KeypointMatch> opencv_ratio_matches(const KeypointSet& k1, const KeypointSet& k2, const SiftMatchOptions& options) {
  std::vector<KeypointMatch> candidates;
  cv::Mat d1, d2;
  cv::Mat(static_cast<int>(k1.keypoints.size()), 128, CV_8U, const_cast<std::uint8_t*>(k1.descriptors.data())).convertTo(d1, CV_32F);
  cv::Mat(static_cast<int>(k2.keypoints.size()), 128, CV_8U, const_cast<std::uint8_t*>(k2.descriptors.data())).convertTo(d2, CV_32F);
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> forward, backward;
  matcher.knnMatch(d1, d2, forward, 2);
  if (options.cross_check) matcher.knnMatch(d2, d1, backward, 1);
  for (const auto& f : forward) {
    if (f.size() < 2 || !(f[0].distance < options.ratio * f[1].distance)) continue;
    if (options.cross_check && (backward[static_cast<std::size_t>(f[0].trainIdx)].empty() ||
                                backward[static_cast<std::size_t>(f[0].trainIdx)][0].trainIdx != f[0].queryIdx))
      continue;
    candidates.push_back({f[0].queryIdx, f[0].trainIdx});
  }
  return candidates;
}

}  // namespace

namespace {

// Squared L2 distance of two descriptors, exact in integers (at most
// 128 x 255^2 < 2^24: exact as a float too, the value a float sum gives).
inline float descriptor_distance2(const std::uint8_t* a, const std::uint8_t* b) {
  std::int32_t acc = 0;
  for (int k = 0; k < 128; ++k) {
    const std::int32_t d = std::int32_t{a[k]} - std::int32_t{b[k]};
    acc += d * d;
  }
  return static_cast<float>(acc);
}

// Best and second best (squared) distances of one keypoint; index -1 = none.
struct Nearest {
  float d1 = std::numeric_limits<float>::infinity(), d2 = std::numeric_limits<float>::infinity();
  int i1 = -1;
  void offer(float d, int i) {
    // Strict comparisons in index order: the lowest index wins a tie.
    if (d < d1) {
      d2 = d1, d1 = d, i1 = i;
    } else if (d < d2) {
      d2 = d;
    }
  }
};

// Ratio test (and cross check) over candidate pairs. SiftMatcher::OnePass:
// every pair is a candidate (brute force, one pass serving both directions).
// SiftMatcher::EpipolarBand with a prior F: only pairs within
// prior_threshold_px of its epipolar lines (epipolar_distance(), the filter
// the prior applies anyway) are compared, so nearest and second nearest are
// taken inside the band.
std::vector<KeypointMatch> ratio_matches(const KeypointSet& k1, const KeypointSet& k2, const SiftMatchOptions& o) {
  const int n1 = static_cast<int>(k1.keypoints.size()), n2 = static_cast<int>(k2.keypoints.size());
  std::vector<Nearest> forward(static_cast<std::size_t>(n1)), backward(static_cast<std::size_t>(n2));
  // With a prior: the epipolar distance of (p1, p2) is 0.5 |x2^T F x1| (1/|l2| + 1/|l1|),
  // l2 = F x1 and l1 = F^T x2; their parts are computed once per keypoint.
  std::vector<double> la(static_cast<std::size_t>(n1)), lb(la.size()), lc(la.size()), inv1(la.size()), inv2(static_cast<std::size_t>(n2));
  const bool banded = o.prior_F && o.matcher == SiftMatcher::EpipolarBand;
  if (banded) {
    const Eigen::Matrix3d& F = *o.prior_F;
    for (int i = 0; i < n1; ++i) {
      const Eigen::Vector2d& p = k1.keypoints[static_cast<std::size_t>(i)].p;
      const Eigen::Vector3d l = F * Eigen::Vector3d(p.x(), p.y(), 1.0);
      la[i] = l[0], lb[i] = l[1], lc[i] = l[2], inv1[i] = 1.0 / std::hypot(l[0], l[1]);
    }
    for (int j = 0; j < n2; ++j) {
      const Eigen::Vector2d& p = k2.keypoints[static_cast<std::size_t>(j)].p;
      const Eigen::Vector3d l = F.transpose() * Eigen::Vector3d(p.x(), p.y(), 1.0);
      inv2[j] = 1.0 / std::hypot(l[0], l[1]);
    }
  }
  // An affine F (upper-left block zero, as affine_fundamental_matrix makes
  // it) has parallel epipolar lines: l2 = (F02, F12, .) for every keypoint,
  // so the band of keypoint i is a range of s_j = F02 x2 + F12 y2 and the
  // keypoints of image 2 sorted by s are searched, not scanned. The range
  // is widened a little and every keypoint in it passes the same test as in
  // a scan, by index ascending: the same band, the same matches.
  const bool affine = banded && o.prior_F->topLeftCorner<2, 2>().isZero(0.0);
  std::vector<std::pair<double, int>> by_s;
  double min_inv2 = std::numeric_limits<double>::infinity();
  if (affine) {
    const Eigen::Matrix3d& F = *o.prior_F;
    for (int j = 0; j < n2; ++j) {
      const Eigen::Vector2d& p = k2.keypoints[static_cast<std::size_t>(j)].p;
      by_s.emplace_back(F(0, 2) * p.x() + F(1, 2) * p.y(), j);
      min_inv2 = std::min(min_inv2, inv2[j]);
    }
    std::sort(by_s.begin(), by_s.end());
  }
  std::vector<int> band;
  band.reserve(static_cast<std::size_t>(n2));
  auto in_band = [&](int i, int j) {
    const Eigen::Vector2d& p = k2.keypoints[static_cast<std::size_t>(j)].p;
    const double r = la[i] * p.x() + lb[i] * p.y() + lc[i];
    return 0.5 * std::abs(r) * (inv1[i] + inv2[j]) <= o.prior_threshold_px;
  };
  for (int i = 0; i < n1; ++i) {
    const std::uint8_t* d1 = k1.descriptors.data() + static_cast<std::size_t>(i) * 128;
    Nearest& f = forward[static_cast<std::size_t>(i)];
    band.clear();
    if (affine) {
      const double half = 2.0 * o.prior_threshold_px / (inv1[i] + min_inv2) * (1 + 1e-9) + 1e-9;
      auto j = std::lower_bound(by_s.begin(), by_s.end(), std::pair{-lc[i] - half, -1});
      for (; j != by_s.end() && j->first <= -lc[i] + half; ++j)
        if (in_band(i, j->second)) band.push_back(j->second);
      std::sort(band.begin(), band.end());
    } else if (banded) {
      for (int j = 0; j < n2; ++j)
        if (in_band(i, j)) band.push_back(j);
    }
    const int m = banded ? static_cast<int>(band.size()) : n2;
    for (int k = 0; k < m; ++k) {
      const int j = banded ? band[static_cast<std::size_t>(k)] : k;
      const float d = descriptor_distance2(d1, k2.descriptors.data() + static_cast<std::size_t>(j) * 128);
      f.offer(d, j);
      backward[static_cast<std::size_t>(j)].offer(d, i);
    }
  }
  std::vector<KeypointMatch> out;
  const float ratio = static_cast<float>(o.ratio);
  for (int i = 0; i < n1; ++i) {
    const Nearest& f = forward[static_cast<std::size_t>(i)];
    // Lowe's test on distances (not squared), as OpenCV's matchers report them.
    if (f.i1 < 0 || !std::isfinite(f.d2) || !(std::sqrt(f.d1) < ratio * std::sqrt(f.d2))) continue;
    if (o.cross_check && backward[static_cast<std::size_t>(f.i1)].i1 != i) continue;
    out.push_back({i, f.i1});
  }
  return out;
}

}  // namespace

std::vector<KeypointMatch> match_keypoints(const KeypointSet& k1, const KeypointSet& k2, const SiftMatchOptions& options) {
  options.validate();
  if (k1.keypoints.size() < 2 || k2.keypoints.size() < 2) return {};
  return options.matcher == SiftMatcher::OpenCvBruteForce ? opencv_ratio_matches(k1, k2, options)
                                                          : ratio_matches(k1, k2, options);
}

SiftMatchSummary match_sift(View<const float> window1, View<const float> window2, const SiftMatchOptions& options) {
  options.validate();
  const Stopwatch total;
  const KeypointSet k1 = detect_sift(window1, options.sift), k2 = detect_sift(window2, options.sift);
  const double detect_seconds = total.seconds();
  SiftMatchSummary s = match_keypoint_sets(k1, k2, options);
  s.detect_seconds = detect_seconds;
  s.seconds = total.seconds();
  return s;
}

SiftMatchSummary match_keypoint_sets(const KeypointSet& k1, const KeypointSet& k2, const SiftMatchOptions& options) {
  options.validate();
  const Stopwatch total;
  SiftMatchSummary s;
  s.keypoints1 = static_cast<i64>(k1.keypoints.size());
  s.keypoints2 = static_cast<i64>(k2.keypoints.size());
  std::vector<Match> candidates;
  for (const KeypointMatch& m : match_keypoints(k1, k2, options))
    candidates.push_back({k1.keypoints[static_cast<std::size_t>(m.i1)].p, k2.keypoints[static_cast<std::size_t>(m.i2)].p});
  s.match_seconds = total.seconds();
  s.ratio_matches = static_cast<i64>(candidates.size());
  if (options.prior_F) {
    std::vector<Match> kept;
    for (const Match& m : candidates)
      if (epipolar_distance(*options.prior_F, m) <= options.prior_threshold_px) kept.push_back(m);
    candidates.swap(kept);
  }
  s.prior_matches = static_cast<i64>(candidates.size());
  if (options.ransac && candidates.size() >= 8) {
    try {
      const AffineFundamentalSummary f = estimate_affine_fundamental(candidates, options.ransac_options);
      s.ransac_ran = true;
      s.F = f.F;
      s.rms_epipolar_px = f.rms_epipolar_px;
      for (std::size_t i = 0; i < candidates.size(); ++i)
        if (f.inliers[i]) s.matches.push_back(candidates[i]);
    } catch (const InputError&) {
      // No consistent epipolar model: report no matches rather than guesses.
      s.matches.clear();
    }
  } else if (!options.ransac) {
    s.matches = std::move(candidates);
  }
  s.seconds = total.seconds();
  return s;
}

}  // namespace tessera::geometry
