#include "tessera/raster/quicklook.hpp"

#include "tessera/core/atomic_file.hpp"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <system_error>
#include <vector>

#include "tessera/core/error.hpp"

namespace tessera::raster {

namespace fs = std::filesystem;

Colormap parse_colormap(const std::string& name) {
  std::string n = name;
  std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::tolower(c); });
  if (n == "gray" || n == "grey") return Colormap::Gray;
  if (n == "viridis") return Colormap::Viridis;
  if (n == "turbo") return Colormap::Turbo;
  if (n == "jet") return Colormap::Jet;
  if (n == "magma") return Colormap::Magma;
  if (n == "inferno") return Colormap::Inferno;
  if (n == "plasma") return Colormap::Plasma;
  fail_input("unknown colormap '", name, "': expected gray, viridis, turbo, jet, magma, inferno or plasma");
}

const char* colormap_name(Colormap c) {
  switch (c) {
    case Colormap::Gray: return "gray";
    case Colormap::Viridis: return "viridis";
    case Colormap::Turbo: return "turbo";
    case Colormap::Jet: return "jet";
    case Colormap::Magma: return "magma";
    case Colormap::Inferno: return "inferno";
    case Colormap::Plasma: return "plasma";
  }
  return "gray";
}

void QuicklookOptions::validate() const {
  if (band < 0) fail_input("quicklook option band = ", band, ": must be >= 0");
  if (!(low_percentile >= 0 && low_percentile < high_percentile && high_percentile <= 100))
    fail_input("quicklook options low_percentile, high_percentile = ", low_percentile, ", ", high_percentile,
               ": need 0 <= low < high <= 100");
  if (low_value.has_value() != high_value.has_value())
    fail_input("quicklook options low_value, high_value: a fixed range needs both (", low_value ? "low" : "high",
               "_value alone is set)");
  if (low_value && !(std::isfinite(*low_value) && std::isfinite(*high_value) && *low_value < *high_value))
    fail_input("quicklook options low_value, high_value = ", *low_value, ", ", *high_value,
               ": need finite low < high");
  if (max_size < 16 || max_size > 65536) fail_input("quicklook option max_size = ", max_size, ": must be in 16 .. 65536");
}

std::string QuicklookSummary::brief() const {
  std::ostringstream out;
  out << "quicklook " << png.string() << ": " << width << " x " << height << " (1/" << factor << "), range ["
      << low << ", " << high << "], " << valid_pixels << " valid, " << invalid_pixels << " invalid pixels";
  return out.str();
}

Image<float> overview(const RasterSource& src, int band, i64 max_size, i64* factor_out) {
  const RasterInfo info = src.info();
  if (band < 0 || band >= info.bands)
    fail_input("quicklook of '", src.describe(), "': band ", band, " out of range (", info.bands,
               " bands, 0-based)");
  if (info.width <= 0 || info.height <= 0) fail_input("quicklook of '", src.describe(), "': the raster is empty");
  const i64 f = std::max<i64>(1, (std::max(info.width, info.height) + max_size - 1) / max_size);
  if (factor_out) *factor_out = f;
  const i64 ow = (info.width + f - 1) / f, oh = (info.height + f - 1) / f;
  Image<float> out(ow, oh);
  const bool integer_nodata = info.nodata && !is_floating(info.type);
  const float nodata = integer_nodata ? static_cast<float>(*info.nodata) : 0.0f;
  std::vector<double> sum(static_cast<std::size_t>(ow));
  std::vector<i64> count(static_cast<std::size_t>(ow));
  visit_pixel_type(info.type, [&](auto zero) {
    using T = decltype(zero);
    Image<T> strip(Rect{0, 0, info.width, std::min(f, info.height)});
    for (i64 j = 0; j < oh; ++j) {
      const Rect window = Rect{0, j * f, info.width, f}.intersect(info.extent());
      const View<T> view(strip.data(), window, window.width);
      src.read(band, window, AnyView::of(view));
      std::fill(sum.begin(), sum.end(), 0.0);
      std::fill(count.begin(), count.end(), 0);
      for (i64 y = window.y; y < window.bottom(); ++y) {
        const T* row = view.row(y);
        for (i64 x = 0; x < info.width; ++x) {
          const float v = static_cast<float>(row[x]);
          if (std::isnan(v) || (integer_nodata && v == nodata)) continue;
          sum[static_cast<std::size_t>(x / f)] += v;
          ++count[static_cast<std::size_t>(x / f)];
        }
      }
      for (i64 i = 0; i < ow; ++i)
        out(i, j) = count[static_cast<std::size_t>(i)] ? static_cast<float>(sum[static_cast<std::size_t>(i)] /
                                                                             double(count[static_cast<std::size_t>(i)]))
                                                       : std::numeric_limits<float>::quiet_NaN();
    }
  });
  return out;
}

namespace {

int opencv_colormap(Colormap c) {
  switch (c) {
    case Colormap::Viridis: return cv::COLORMAP_VIRIDIS;
    case Colormap::Turbo: return cv::COLORMAP_TURBO;
    case Colormap::Jet: return cv::COLORMAP_JET;
    case Colormap::Magma: return cv::COLORMAP_MAGMA;
    case Colormap::Inferno: return cv::COLORMAP_INFERNO;
    case Colormap::Plasma: return cv::COLORMAP_PLASMA;
    case Colormap::Gray: break;
  }
  return -1;
}

// Writes bytes to path atomically (temporary name, rename).
void publish(const fs::path& path, const void* data, std::size_t size) {
  write_file_atomically(path, std::string_view(static_cast<const char*>(data), size));
}

}  // namespace

QuicklookSummary write_quicklook(const RasterSource& src, const fs::path& png_path, const QuicklookOptions& options) {
  options.validate();
  QuicklookSummary summary;
  Image<float> ov = overview(src, options.band, options.max_size, &summary.factor);
  summary.width = ov.width();
  summary.height = ov.height();

  std::vector<float> valid;
  valid.reserve(static_cast<std::size_t>(ov.rect().area()));
  for (i64 y = 0; y < ov.height(); ++y)
    for (i64 x = 0; x < ov.width(); ++x)
      if (!std::isnan(ov(x, y))) valid.push_back(ov(x, y));
  summary.valid_pixels = static_cast<i64>(valid.size());
  summary.invalid_pixels = ov.rect().area() - summary.valid_pixels;

  if (options.low_value) {
    summary.low = *options.low_value, summary.high = *options.high_value;
  } else if (!valid.empty()) {
    auto percentile = [&](double p) {
      const auto k = static_cast<std::size_t>(std::llround(p / 100.0 * double(valid.size() - 1)));
      std::nth_element(valid.begin(), valid.begin() + static_cast<std::ptrdiff_t>(k), valid.end());
      return static_cast<double>(valid[k]);
    };
    summary.low = percentile(options.low_percentile);
    summary.high = percentile(options.high_percentile);
  }
  const double span = summary.high > summary.low ? summary.high - summary.low : 1.0;

  const bool gray = options.colormap == Colormap::Gray;
  // Levels: gray 1..255 (0 = invalid); colour maps index 0..255.
  cv::Mat levels(static_cast<int>(ov.height()), static_cast<int>(ov.width()), CV_8UC1);
  cv::Mat invalid(levels.size(), CV_8UC1, cv::Scalar(0));
  for (i64 y = 0; y < ov.height(); ++y) {
    auto* row = levels.ptr<std::uint8_t>(static_cast<int>(y));
    auto* bad = invalid.ptr<std::uint8_t>(static_cast<int>(y));
    for (i64 x = 0; x < ov.width(); ++x) {
      const float v = ov(x, y);
      if (std::isnan(v)) {
        row[x] = 0, bad[x] = 255;
        continue;
      }
      const double t = std::clamp((v - summary.low) / span, 0.0, 1.0);
      row[x] = gray ? static_cast<std::uint8_t>(1 + std::lround(254 * t)) : static_cast<std::uint8_t>(std::lround(255 * t));
    }
  }
  cv::Mat image;
  if (gray) {
    image = levels;
  } else {
    cv::applyColorMap(levels, image, opencv_colormap(options.colormap));  // BGR
    const auto& c = options.nan_color;
    image.setTo(cv::Scalar(c[2], c[1], c[0]), invalid);
  }
  std::vector<std::uint8_t> png;
  if (!cv::imencode(".png", image, png)) fail_input("cannot encode PNG for '", png_path.string(), "'");
  publish(png_path, png.data(), png.size());
  summary.png = png_path;

  if (options.write_legend) {
    nlohmann::json legend = {
        {"source", options.source_name.empty() ? src.describe() : options.source_name},
        {"band", options.band},
        {"colormap", colormap_name(options.colormap)},
        {"low", summary.low},
        {"high", summary.high},
        {"stretch", options.low_value ? "fixed range" : "percentiles of the overview"},
        {"low_percentile", options.low_percentile},
        {"high_percentile", options.high_percentile},
        {"downsample_factor", summary.factor},
        {"width", summary.width},
        {"height", summary.height},
        {"valid_pixels", summary.valid_pixels},
        {"invalid_pixels", summary.invalid_pixels},
        {"levels", gray ? "grey 1..255 linear from low to high, 0 = invalid (NaN or nodata)"
                        : "colormap index 0..255 linear from low to high, clamped; invalid pixels in nan_color"},
    };
    if (!gray) legend["nan_color"] = {options.nan_color[0], options.nan_color[1], options.nan_color[2]};
    const std::string text = legend.dump(2) + "\n";
    summary.legend = png_path.string() + ".json";
    publish(summary.legend, text.data(), text.size());
  }
  return summary;
}

}  // namespace tessera::raster
