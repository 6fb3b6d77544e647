// Middlebury pairs in this project's conventions (see middlebury.hpp).
#include "tessera/stereo/middlebury.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

#include "tessera/core/error.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;

namespace {

cv::Mat read_file(const fs::path& file, int flags) {
  if (!fs::is_regular_file(file)) fail_input("Middlebury pair: missing file ", file.string());
  cv::Mat m = cv::imread(file.string(), flags);
  if (m.empty()) fail_input("Middlebury pair: cannot read ", file.string());
  return m;
}

Image<std::uint8_t> grey_image(const fs::path& file) {
  cv::Mat m = read_file(file, cv::IMREAD_UNCHANGED);
  if (m.depth() != CV_8U) fail_input("Middlebury pair: ", file.string(), " is not an 8-bit image");
  if (m.channels() == 3) cv::cvtColor(m, m, cv::COLOR_BGR2GRAY);
  else if (m.channels() == 4) cv::cvtColor(m, m, cv::COLOR_BGRA2GRAY);
  else if (m.channels() != 1) fail_input("Middlebury pair: ", file.string(), " has ", m.channels(), " channels");
  Image<std::uint8_t> img(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y) std::copy_n(m.ptr<std::uint8_t>(y), m.cols, img.view().row(y));
  return img;
}

void check_size(const cv::Mat& m, const Image<std::uint8_t>& left, const fs::path& file) {
  if (m.cols != left.width() || m.rows != left.height())
    fail_input("Middlebury pair: ", file.string(), " is ", m.cols, " x ", m.rows, " but the left image is ",
               left.width(), " x ", left.height());
}

// d (Middlebury's, >= 0) by pixel, 0 = unknown, and whether the pixel is
// visible in the right image (by the mask, or by its match lying inside).
template <class DisparityAt, class VisibleAt>
Image<float> truth_image(i64 width, i64 height, DisparityAt d_at, VisibleAt visible_at, float* largest) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  Image<float> truth(width, height, nan);
  *largest = 0;
  for (i64 y = 0; y < height; ++y)
    for (i64 x = 0; x < width; ++x) {
      const float d = d_at(x, y);
      if (!(d > 0)) continue;
      *largest = std::max(*largest, d);
      const double q = double(x) - double(d);
      // The match's nearest pixel must exist in the right image.
      if (!visible_at(x, y) || q < -0.5 || q >= double(width) - 0.5) continue;
      truth.view()(x, y) = -d;
    }
  return truth;
}

int range_for(float largest_d) { return std::max(64, static_cast<int>(std::ceil(largest_d / 64.0f)) * 64); }

}  // namespace

Image<std::uint8_t> visible_in_right(View<const float> truth, double tolerance) {
  Image<std::uint8_t> visible(truth.rect(), std::uint8_t{1});
  for (i64 y = truth.y0(); y < truth.rect().bottom(); ++y) {
    double least = std::numeric_limits<double>::infinity();  // min of x'_r over the known x' > x
    for (i64 x = truth.rect().right() - 1; x >= truth.x0(); --x) {
      const double d = truth(x, y);
      if (!std::isfinite(d)) continue;
      const double xr = double(x) + d;
      if (least < xr - tolerance) visible.view()(x, y) = 0;
      least = std::min(least, xr);
    }
  }
  return visible;
}

i64 MiddleburyPair::evaluated() const {
  i64 n = 0;
  for (i64 y = 0; y < truth.height(); ++y)
    for (i64 x = 0; x < truth.width(); ++x) n += std::isfinite(truth.view()(x, y));
  return n;
}

MiddleburyPair read_middlebury_pair(const fs::path& dir) {
  MiddleburyPair p;
  p.name = dir.filename().empty() ? dir.parent_path().filename().string() : dir.filename().string();
  float largest = 0;
  if (fs::exists(dir / "disp_left.tif")) {
    p.layout = "2003";
    p.left = grey_image(dir / "left.png");
    p.right = grey_image(dir / "right.png");
    const cv::Mat d = read_file(dir / "disp_left.tif", cv::IMREAD_UNCHANGED);
    const cv::Mat vis = read_file(dir / "occlusion.png", cv::IMREAD_GRAYSCALE);
    if (d.type() != CV_32FC1) fail_input("Middlebury pair: ", (dir / "disp_left.tif").string(), " is not float32");
    check_size(d, p.left, dir / "disp_left.tif");
    check_size(vis, p.left, dir / "occlusion.png");
    p.truth = truth_image(
        p.left.width(), p.left.height(), [&](i64 x, i64 y) { return d.at<float>(int(y), int(x)); },
        [&](i64 x, i64 y) { return vis.at<std::uint8_t>(int(y), int(x)) != 0; }, &largest);
  } else if (fs::exists(dir / "disp1.png")) {
    p.layout = "2006";
    p.left = grey_image(dir / "view1.png");
    p.right = grey_image(dir / "view5.png");
    const cv::Mat d = read_file(dir / "disp1.png", cv::IMREAD_GRAYSCALE);
    check_size(d, p.left, dir / "disp1.png");
    const auto d_at = [&](i64 x, i64 y) { return 0.5f * float(d.at<std::uint8_t>(int(y), int(x))); };
    Image<float> known(p.left.width(), p.left.height());
    for (i64 y = 0; y < known.height(); ++y)
      for (i64 x = 0; x < known.width(); ++x) known.view()(x, y) = d_at(x, y) > 0 ? -d_at(x, y) : NAN;
    const Image<std::uint8_t> visible = visible_in_right(known.cview());
    p.truth = truth_image(
        p.left.width(), p.left.height(), d_at, [&](i64 x, i64 y) { return visible.cview()(x, y) != 0; }, &largest);
  } else {
    fail_input("Middlebury pair: ", dir.string(),
               " holds neither layout (2003: left.png, right.png, disp_left.tif, occlusion.png; 2006: view1.png, "
               "view5.png, disp1.png)");
  }
  if (p.right.width() != p.left.width() || p.right.height() != p.left.height())
    fail_input("Middlebury pair: the images of ", dir.string(), " differ in size");
  p.dmin = -range_for(largest);
  p.dmax = 0;
  return p;
}

CommonSubpixelErrors common_subpixel_errors(std::span<const View<const float>> maps, View<const float> truth,
                                            double within) {
  for (const auto& m : maps)
    if (m.rect() != truth.rect())
      fail_input("common_subpixel_errors: a map of ", m.rect(), " against a truth of ", truth.rect());
  std::vector<std::vector<double>> errors(maps.size());
  for (i64 y = truth.y0(); y < truth.rect().bottom(); ++y)
    for (i64 x = truth.x0(); x < truth.rect().right(); ++x) {
      const double t = truth(x, y);
      if (!std::isfinite(t)) continue;
      bool all = true;
      for (const auto& m : maps) all = all && std::abs(double(m(x, y)) - t) <= within;  // NaN: false
      if (!all) continue;
      for (std::size_t k = 0; k < maps.size(); ++k) errors[k].push_back(std::abs(double(maps[k](x, y)) - t));
    }
  CommonSubpixelErrors r;
  r.pixels = maps.empty() ? 0 : static_cast<i64>(errors[0].size());
  for (auto& e : errors) {
    double median = std::numeric_limits<double>::quiet_NaN();
    if (!e.empty()) {
      const auto mid = e.begin() + static_cast<std::ptrdiff_t>(e.size() / 2);
      std::nth_element(e.begin(), mid, e.end());
      median = *mid;
      if (e.size() % 2 == 0) median = 0.5 * (median + *std::max_element(e.begin(), mid));
    }
    r.median_abs.push_back(median);
  }
  return r;
}

}  // namespace tessera::stereo
