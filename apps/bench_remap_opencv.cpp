// `tessera bench remap --impl opencv`: cv::remap (INTER_LINEAR, float maps,
// constant NaN border) on the benchmark scene (bench_remap_scene.hpp), in
// memory. Built into libtessera-opencv.so (plugins.hpp), so that the
// executable itself loads no OpenCV. "seconds" is the best of 3 warm runs,
// first_call_seconds the first (which also touches fresh output memory).
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <limits>

#include "bench_remap_scene.hpp"
#include "plugins.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"

tessera::app::BenchResult tessera_opencv_bench_remap(const tessera::app::BenchArgs& args) {
  using namespace tessera::app::bench_remap;
  const tessera::i64 n = args.size;
  if (n >= 32767) tessera::fail_input("bench remap --impl opencv: --size ", n, " is too large: cv::remap takes sides < 32767");
  tessera::app::BenchResult r;
  r.megapixels = double(n) * double(n) / 1e6;
  r.extra["map"] = "rotation 20 deg + shear 0.15, bilinear";
  const RotationShear f(n);
  cv::setNumThreads(args.threads);
  cv::Mat src(static_cast<int>(n), static_cast<int>(n), CV_32FC1), mx(src.size(), CV_32FC1), my(src.size(), CV_32FC1);
  for (int y = 0; y < src.rows; ++y)
    for (int x = 0; x < src.cols; ++x) {
      src.at<float>(y, x) = texture_value(x, y);
      f(x, y, mx.at<float>(y, x), my.at<float>(y, x));
    }
  cv::Mat dst;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  tessera::Stopwatch timer;
  cv::remap(src, dst, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(nan));
  r.extra["first_call_seconds"] = timer.seconds();
  double best = 1e30;
  for (int k = 0; k < 3; ++k) {
    timer.restart();
    cv::remap(src, dst, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(nan));
    best = std::min(best, timer.seconds());
  }
  r.seconds = best;
  return r;
}
