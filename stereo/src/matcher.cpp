// SGM and OpenCV StereoSGBM as tile kernels streamed over raster pairs.
#include "tessera/stereo/matcher.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/core/units.hpp"

namespace tessera::stereo {

std::string matcher_algo_name(MatcherAlgo a) { return a == MatcherAlgo::Sgm ? "sgm" : "opencv-sgbm"; }

MatcherAlgo parse_matcher_algo(const std::string& name) {
  if (name == "sgm") return MatcherAlgo::Sgm;
  if (name == "opencv-sgbm") return MatcherAlgo::OpenCvSgbm;
  fail_input("unknown matcher '", name, "': allowed are sgm, opencv-sgbm");
}

SgmOptions MatcherOptions::sgm_options() const {
  SgmOptions o = sgm;
  o.dmin = dmin;
  o.dmax = dmax;
  return o;
}

OpenCvSgbmOptions MatcherOptions::opencv_options() const {
  OpenCvSgbmOptions o = opencv;
  o.dmin = dmin;
  o.dmax = dmax;
  return o;
}

std::string MatcherOptions::validate() const {
  if (path_margin < 0 || path_margin > 4096)
    return "matcher option path_margin = " + std::to_string(path_margin) + " must lie in 0..4096";
  if (right_disparity && algo != MatcherAlgo::Sgm)
    return "the right-view disparity is available with --algo sgm only";
  return algo == MatcherAlgo::Sgm ? sgm_options().validate() : opencv_options().validate();
}

void MatcherOptions::check() const {
  const std::string e = validate();
  if (!e.empty()) throw InputError(e);
}

double MatchSummary::mde_per_s() const {
  return seconds > 0 ? double(width) * double(height) * disparities / seconds / 1e6 : 0.0;
}

std::string MatchSummary::brief() const {
  std::ostringstream o;
  o << matcher_algo_name(algo) << " " << width << "x" << height << " D=" << disparities << ": valid " << valid << " ("
    << (width * height > 0 ? 100.0 * valid / double(width * height) : 0.0) << " %), " << seconds << " s, "
    << mde_per_s() << " MDE/s; " << stream.brief();
  return o.str();
}

namespace {

class MatcherKernel final : public TileKernel {
 public:
  MatcherKernel(const MatcherOptions& options, i64 tile_width, i64 tile_height) : options_(options) {
    options_.check();
    const bool sgm = options.algo == MatcherAlgo::Sgm;
    const double lo = sgm ? options.sgm.intensity_min : options.opencv.intensity_min;
    if (std::isnan(lo))
      fail_input("matcher tile kernel: the intensity range must be set (the same for every tile); "
                 "match_rasters() computes it from the left raster");
    if (tile_width <= 0 || tile_height <= 0)
      fail_input("matcher tile kernel: tile size ", tile_width, " x ", tile_height, " must be positive");
    const int dmin = options.dmin, dmax = options.dmax;
    halo_ = options.path_margin +
            (options.right_disparity ? std::max(std::abs(dmin), std::abs(dmax)) : 0);
    spec_.name = sgm ? "sgm" : "opencv-sgbm";
    spec_.halo = halo_;
    InputPort left{"left", PixelType::F32, 1, -1, EdgePolicy::Replicate, 0, {}};
    InputPort right{"right", PixelType::F32, 1, -1, EdgePolicy::Nodata, 0, {}};
    const i64 halo = halo_;
    right.window = [halo, dmin, dmax](const Tile& t) { return right_window(t.core.expanded(halo), dmin, dmax); };
    spec_.inputs = {left, right};
    spec_.outputs.push_back(OutputPort{"disparity", PixelType::F32, 1, false});
    if (options.right_disparity) spec_.outputs.push_back(OutputPort{"right_disparity", PixelType::F32, 1, false});
    const Rect padded = Rect{0, 0, tile_width, tile_height}.expanded(halo_);
    const Rect rwin = right_window(padded, dmin, dmax);
    if (sgm) {
      spec_.scratch_bytes = sgm_scratch_bytes(padded.width, padded.height, rwin.width, rwin.height,
                                              options.sgm_options());
    } else {
      spec_.extra_tile_bytes = opencv_sgbm_bytes(padded.width, padded.height, options.opencv_options());
    }
  }

  const KernelSpec& spec() const override { return spec_; }

  void run(const TileContext& ctx, const TileInputs& in, const TileOutputs& out,
           std::span<std::byte> scratch) const override {
    const View<const float> left = in.get<float>(0);
    const View<const float> right = in.get<float>(1);
    const View<float> disp = out.get<float>(0);
    i64 valid = 0;
    if (options_.algo == MatcherAlgo::Sgm) {
      const View<float> rdisp = options_.right_disparity ? out.get<float>(1) : View<float>{};
      valid = sgm_match<float>(left, right, disp, options_.sgm_options(), rdisp, scratch).valid;
    } else {
      valid = opencv_sgbm_match<float>(left, right, disp, options_.opencv_options()).valid;
    }
    valid_ += valid;
  }

  i64 valid() const { return valid_.load(); }

  // The right input: the left window widened by the disparity range (and
  // never narrower than the left window, so the right core is inside).
  static Rect right_window(const Rect& left, int dmin, int dmax) {
    const i64 x0 = std::min(left.x, left.x + dmin), x1 = std::max(left.right(), left.right() + dmax);
    return Rect{x0, left.y, x1 - x0, left.height};
  }

 private:
  MatcherOptions options_;
  KernelSpec spec_;
  i64 halo_ = 0;
  mutable std::atomic<i64> valid_{0};
};

}  // namespace

std::unique_ptr<TileKernel> make_matcher_kernel(const MatcherOptions& options, i64 tile_width, i64 tile_height) {
  return std::make_unique<MatcherKernel>(options, tile_width, tile_height);
}

std::pair<double, double> raster_intensity_range(const RasterSource& source) {
  const RasterInfo info = source.info();
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  const i64 strip = std::max<i64>(1, (4 * MiB) / std::max<i64>(1, info.width * 8));
  visit_pixel_type(info.type, [&](auto zero) {
    using T = decltype(zero);
    for (i64 y = 0; y < info.height; y += strip) {
      const Rect window{0, y, info.width, std::min(strip, info.height - y)};
      Image<T> buf(window);
      source.read(0, window, AnyView::of(buf.view()));
      for (i64 yy = window.y; yy < window.bottom(); ++yy)
        for (i64 x = 0; x < info.width; ++x) {
          const double v = static_cast<double>(buf(x, yy));
          if (std::isnan(v) || (info.nodata && v == *info.nodata)) continue;
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
    }
  });
  if (!(hi > lo)) {
    lo = std::isfinite(lo) ? lo : 0.0;
    hi = lo + 1.0;
  }
  return {lo, hi};
}

MatchSummary match_rasters(const RasterSource& left, const RasterSource& right, RasterSink& disparity,
                           RasterSink* right_disparity, MatcherOptions options, const StreamOptions& stream_options) {
  const auto t0 = std::chrono::steady_clock::now();
  options.right_disparity = right_disparity != nullptr;
  options.check();
  const RasterInfo li = left.info(), ri = right.info(), di = disparity.info();
  if (li.height != ri.height)
    fail_input("match: the left (", left.describe(), ", ", li.width, " x ", li.height, ") and right (",
               right.describe(), ", ", ri.width, " x ", ri.height, ") rasters must have the same number of rows");
  if (di.width != li.width || di.height != li.height || di.type != PixelType::F32)
    fail_input("match: the disparity raster ", disparity.describe(), " must be f32 of ", li.width, " x ", li.height,
               " (the left raster's size)");
  if (right_disparity) {
    const RasterInfo rdi = right_disparity->info();
    if (ri.width != li.width)
      fail_input("match: a right-view disparity needs rasters of the same width (left ", li.width, ", right ",
                 ri.width, ")");
    if (rdi.width != ri.width || rdi.height != ri.height || rdi.type != PixelType::F32)
      fail_input("match: the right disparity raster ", right_disparity->describe(), " must be f32 of ", ri.width,
                 " x ", ri.height, " (the right raster's size)");
  }
  double& lo = options.algo == MatcherAlgo::Sgm ? options.sgm.intensity_min : options.opencv.intensity_min;
  double& hi = options.algo == MatcherAlgo::Sgm ? options.sgm.intensity_max : options.opencv.intensity_max;
  if (std::isnan(lo)) std::tie(lo, hi) = raster_intensity_range(left);

  MatchSummary summary;
  summary.algo = options.algo;
  summary.width = li.width;
  summary.height = li.height;
  summary.disparities = options.dmax - options.dmin + 1;
  summary.intensity_min = lo;
  summary.intensity_max = hi;
  StreamOptions so = stream_options;
  so.extent = li.extent();
  auto kernel = make_matcher_kernel(options, std::min(so.tile_width, li.width), std::min(so.tile_height, li.height));
  std::vector<RasterSink*> outs{&disparity};
  if (right_disparity) outs.push_back(right_disparity);
  summary.stream = stream(*kernel, {&left, &right}, outs, so);
  summary.valid = static_cast<const MatcherKernel&>(*kernel).valid();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace tessera::stereo
