// OpenCV StereoSGBM in this project's conventions (see matcher_opencv.hpp).
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/stereo/matcher_opencv.hpp"

namespace tessera::stereo {

std::string opencv_sgbm_mode_name(OpenCvSgbmMode m) {
  switch (m) {
    case OpenCvSgbmMode::HH: return "hh";
    case OpenCvSgbmMode::SGBM: return "sgbm";
    case OpenCvSgbmMode::ThreeWay: return "3way";
    case OpenCvSgbmMode::HH4: return "hh4";
  }
  return "?";
}

OpenCvSgbmMode parse_opencv_sgbm_mode(const std::string& name) {
  for (auto m : {OpenCvSgbmMode::HH, OpenCvSgbmMode::SGBM, OpenCvSgbmMode::ThreeWay, OpenCvSgbmMode::HH4})
    if (opencv_sgbm_mode_name(m) == name) return m;
  fail_input("unknown OpenCV SGBM mode '", name, "': allowed are hh, sgbm, 3way, hh4");
}

void OpenCvSgbmOptions::validate() const {
  if (dmin > dmax) fail_input("opencv-sgbm option dmin = ", dmin, ": must be <= dmax = ", dmax);
  if (dmin < -2000) fail_input("opencv-sgbm option dmin = ", dmin, ": must be >= -2000");
  if (dmax > 2000) fail_input("opencv-sgbm option dmax = ", dmax, ": must be <= 2000");
  if (block_size < 1 || block_size > 11 || block_size % 2 == 0)
    fail_input("opencv-sgbm option block_size = ", block_size, ": must be odd, 1..11");
  if (p1 < 0) fail_input("opencv-sgbm option p1 = ", p1, ": must be >= 0 (0 = 8 * block_size^2)");
  if (p2 < 0 || (p2 != 0 && p2 <= p1))
    fail_input("opencv-sgbm option p2 = ", p2, ": must be 0 (= 32 * block_size^2) or > p1 = ", p1);
  if (pre_filter_cap < 1 || pre_filter_cap > 63)
    fail_input("opencv-sgbm option pre_filter_cap = ", pre_filter_cap, ": must lie in 1..63");
  if (uniqueness_ratio < 0 || uniqueness_ratio > 100)
    fail_input("opencv-sgbm option uniqueness_ratio = ", uniqueness_ratio, ": must lie in 0..100 (percent)");
  if (speckle_window < 0)
    fail_input("opencv-sgbm option speckle_window = ", speckle_window, ": must be >= 0 (0 disables)");
  if (speckle_range < 0) fail_input("opencv-sgbm option speckle_range = ", speckle_range, ": must be >= 0");
  if (std::isnan(intensity_min) != std::isnan(intensity_max) ||
      (!std::isnan(intensity_min) &&
       !(std::isfinite(intensity_min) && std::isfinite(intensity_max) && intensity_max > intensity_min)))
    fail_input("opencv-sgbm options intensity_min, intensity_max = [", intensity_min, ", ", intensity_max,
               "]: must be both unset (NaN) or finite with max > min");
}

std::string OpenCvSgbmSummary::brief() const {
  std::ostringstream o;
  o << "OpenCV StereoSGBM " << width << "x" << height << " numDisparities=" << num_disparities << " margin=" << margin
    << ": valid " << valid << "; " << seconds << " s";
  return o.str();
}

namespace {

int num_disparities(const OpenCvSgbmOptions& o) { return (o.dmax - o.dmin + 1 + 15) / 16 * 16; }

// StereoSGBM computes left pixels x >= minDisparity + numDisparities - 1 only.
i64 left_margin(const OpenCvSgbmOptions& o) { return std::max<i64>(0, -o.dmax + num_disparities(o)); }

int cv_mode(OpenCvSgbmMode m) {
  switch (m) {
    case OpenCvSgbmMode::HH: return cv::StereoSGBM::MODE_HH;
    case OpenCvSgbmMode::SGBM: return cv::StereoSGBM::MODE_SGBM;
    case OpenCvSgbmMode::ThreeWay: return cv::StereoSGBM::MODE_SGBM_3WAY;
    case OpenCvSgbmMode::HH4: return cv::StereoSGBM::MODE_HH4;
  }
  return cv::StereoSGBM::MODE_HH;
}

// Columns [x0 - margin, x0 + width) of rows [y0, y0 + height) of a view as 8
// bits, replicating the view's edges.
template <class T>
cv::Mat to_8bit(View<const T> v, i64 x0, i64 y0, i64 width, i64 height, double lo, double hi) {
  cv::Mat out(static_cast<int>(height), static_cast<int>(width), CV_8UC1);
  const double scale = 255.0 / (hi - lo);
  for (i64 y = 0; y < height; ++y) {
    const T* row = v.row(std::clamp(y0 + y, v.y0(), v.rect().bottom() - 1));
    auto* dst = out.ptr<std::uint8_t>(static_cast<int>(y));
    for (i64 x = 0; x < width; ++x) {
      const double s = static_cast<double>(row[std::clamp(x0 + x, v.x0(), v.rect().right() - 1) - v.x0()]);
      dst[x] = std::isnan(s) ? 0 : static_cast<std::uint8_t>(std::clamp(std::lround((s - lo) * scale), 0L, 255L));
    }
  }
  return out;
}

}  // namespace

std::int64_t opencv_sgbm_bytes(i64 width, i64 height, const OpenCvSgbmOptions& options) {
  options.validate();
  const i64 w = width + left_margin(options), d = num_disparities(options);
  // Cost and aggregated-cost buffers: full image in MODE_HH, a few rows otherwise.
  const i64 volume = options.mode == OpenCvSgbmMode::HH ? 2 * 2 * w * height * d : 2 * 2 * 8 * w * d;
  return volume + 8 * w * d * 2 + w * height * (2 + 2 + 2 + 4);
}

template <class T>
OpenCvSgbmSummary opencv_sgbm_match(View<const T> left, View<const T> right, View<float> disparity,
                                    const OpenCvSgbmOptions& options) {
  const Stopwatch timer;
  options.validate();
  if (left.empty() || right.empty())
    fail_input("opencv_sgbm_match: empty view (left ", left.rect(), ", right ", right.rect(), ")");
  if (!left.rect().contains(disparity.rect()))
    fail_input("opencv_sgbm_match: disparity rect ", disparity.rect(), " must lie inside the left view ", left.rect());
  double lo = options.intensity_min, hi = options.intensity_max;
  if (std::isnan(lo)) {
    lo = std::numeric_limits<double>::infinity();
    hi = -lo;
    for (i64 y = left.y0(); y < left.rect().bottom(); ++y)
      for (i64 x = left.x0(); x < left.rect().right(); ++x) {
        const double v = static_cast<double>(left(x, y));
        if (!std::isnan(v)) {
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
      }
    if (!(hi > lo)) {
      lo = std::isfinite(lo) ? lo : 0.0;
      hi = lo + 1.0;
    }
  }
  const i64 margin = left_margin(options);
  const int nd = num_disparities(options);
  const i64 x0 = left.x0() - margin, width = left.width() + margin;
  const cv::Mat l8 = to_8bit(left, x0, left.y0(), width, left.height(), lo, hi);
  const cv::Mat r8 = to_8bit(right, x0, left.y0(), width, left.height(), lo, hi);

  const int bs = options.block_size;
  const int p1 = options.p1 > 0 ? options.p1 : 8 * bs * bs;
  const int p2 = options.p2 > 0 ? options.p2 : 32 * bs * bs;
  cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
      -options.dmax, nd, bs, p1, p2, options.lr_max_diff, options.pre_filter_cap, options.uniqueness_ratio,
      options.speckle_window, options.speckle_range, cv_mode(options.mode));
  cv::Mat disp16;
  sgbm->compute(l8, r8, disp16);
  TESSERA_ASSERT(disp16.type() == CV_16SC1 && disp16.cols == width && disp16.rows == left.height(),
                 "unexpected StereoSGBM output");

  OpenCvSgbmSummary s;
  s.width = left.width();
  s.height = left.height();
  s.num_disparities = nd;
  s.margin = margin;
  const short invalid = static_cast<short>((-options.dmax - 1) * 16);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (i64 y = disparity.y0(); y < disparity.rect().bottom(); ++y) {
    const short* src = disp16.ptr<short>(static_cast<int>(y - left.y0()));
    const bool row_in_right = y >= right.y0() && y < right.rect().bottom();
    float* dst = disparity.row(y);
    for (i64 x = disparity.x0(); x < disparity.rect().right(); ++x) {
      const short v = src[x - x0];
      float d = nan;
      if (v != invalid && row_in_right) {
        d = -static_cast<float>(v) / 16.0f;  // OpenCV: x_left - x_right
        const i64 q = std::lround(x + d);
        if (q < right.x0() || q >= right.rect().right() || d < options.dmin - 1 || d > options.dmax + 1) d = nan;
      }
      dst[x - disparity.x0()] = d;
      s.valid += !std::isnan(d);
    }
  }
  s.seconds = timer.seconds();
  return s;
}

template OpenCvSgbmSummary opencv_sgbm_match<std::uint8_t>(View<const std::uint8_t>, View<const std::uint8_t>,
                                                           View<float>, const OpenCvSgbmOptions&);
template OpenCvSgbmSummary opencv_sgbm_match<std::uint16_t>(View<const std::uint16_t>, View<const std::uint16_t>,
                                                            View<float>, const OpenCvSgbmOptions&);
template OpenCvSgbmSummary opencv_sgbm_match<float>(View<const float>, View<const float>, View<float>,
                                                    const OpenCvSgbmOptions&);

}  // namespace tessera::stereo
