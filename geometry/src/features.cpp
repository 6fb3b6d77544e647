#include "tessera/geometry/features.hpp"

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <tuple>

#include "tessera/core/error.hpp"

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
    std::copy_n(desc.ptr<float>(static_cast<int>(i)), 128, out.descriptors.begin() + static_cast<std::ptrdiff_t>(i * 128));
  }
  return out;
}

SiftMatchSummary match_sift(View<const float> window1, View<const float> window2, const SiftMatchOptions& options) {
  options.validate();
  const auto start = std::chrono::steady_clock::now();
  const KeypointSet k1 = detect_sift(window1, options.sift), k2 = detect_sift(window2, options.sift);
  SiftMatchSummary s;
  s.keypoints1 = static_cast<i64>(k1.keypoints.size());
  s.keypoints2 = static_cast<i64>(k2.keypoints.size());
  std::vector<Match> candidates;
  if (k1.keypoints.size() >= 2 && k2.keypoints.size() >= 2) {
    const cv::Mat d1(static_cast<int>(k1.keypoints.size()), 128, CV_32F, const_cast<float*>(k1.descriptors.data()));
    const cv::Mat d2(static_cast<int>(k2.keypoints.size()), 128, CV_32F, const_cast<float*>(k2.descriptors.data()));
    cv::BFMatcher matcher(cv::NORM_L2);
    std::vector<std::vector<cv::DMatch>> forward, backward;
    matcher.knnMatch(d1, d2, forward, 2);
    if (options.cross_check) matcher.knnMatch(d2, d1, backward, 1);
    for (const auto& f : forward) {
      if (f.size() < 2 || !(f[0].distance < options.ratio * f[1].distance)) continue;
      if (options.cross_check && (backward[static_cast<std::size_t>(f[0].trainIdx)].empty() ||
                                  backward[static_cast<std::size_t>(f[0].trainIdx)][0].trainIdx != f[0].queryIdx))
        continue;
      candidates.push_back({k1.keypoints[static_cast<std::size_t>(f[0].queryIdx)].p,
                            k2.keypoints[static_cast<std::size_t>(f[0].trainIdx)].p});
    }
  }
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
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return s;
}

}  // namespace tessera::geometry
