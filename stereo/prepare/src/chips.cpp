#include "tessera/stereo/chips.hpp"

#include <algorithm>
#include <cmath>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/metadata.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;

PartialCover parse_partial_cover(const std::string& name) {
  if (name == "clip") return PartialCover::Clip;
  if (name == "skip") return PartialCover::Skip;
  fail_input("unknown partial cover '", name, "': expected clip or skip");
}

void ChipOptions::validate() const {
  if (!(std::isfinite(height_min) && std::isfinite(height_max) && height_min <= height_max))
    fail_input("chip option height range [", height_min, ", ", height_max, "]: needs min <= max (metres)");
  if (margin_px < 0) fail_input("chip option margin_px = ", margin_px, ": must be >= 0");
  stream.validate();
}

nlohmann::json ChipResult::to_json() const {
  nlohmann::json j = {{"id", id}, {"image", image.string()}};
  if (!skipped.empty()) {
    j["skipped"] = skipped;
  } else {
    j["chip"] = chip.string();
    j["window"] = {{"x", window.x}, {"y", window.y}, {"width", window.width}, {"height", window.height}};
    j["clipped"] = clipped;
  }
  return j;
}

ChipWindow aoi_window(const geometry::RpcModel& rpc, const Rect& image,
                      const std::vector<std::array<double, 2>>& polygon, const ChipOptions& o) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  constexpr int kPerEdge = 8;
  for (std::size_t k = 0; k < polygon.size(); ++k) {
    const auto& a = polygon[k];
    const auto& b = polygon[(k + 1) % polygon.size()];
    for (int s = 0; s < kPerEdge; ++s) {
      const double t = double(s) / kPerEdge;
      const double lon = a[0] + t * (b[0] - a[0]), lat = a[1] + t * (b[1] - a[1]);
      for (const double h : {o.height_min, o.height_max}) {
        const Eigen::Vector2d p = rpc.project(lon, lat, h);
        if (!p.allFinite()) fail_input("the AOI vertex (", lon, ", ", lat, ") at ", h, " m does not project into the image");
        x0 = std::min(x0, p.x()), x1 = std::max(x1, p.x()), y0 = std::min(y0, p.y()), y1 = std::max(y1, p.y());
      }
    }
  }
  const double m = double(o.margin_px);
  const i64 left = static_cast<i64>(std::floor(x0 - m)), top = static_cast<i64>(std::floor(y0 - m));
  const i64 right = static_cast<i64>(std::ceil(x1 + m)), bottom = static_cast<i64>(std::ceil(y1 + m));
  const Rect wanted{left, top, right - left + 1, bottom - top + 1};
  ChipWindow w;
  w.window = wanted.intersect(image);
  w.clipped = !w.window.empty() && !(w.window == wanted);
  return w;
}

namespace {

// The window of a source, as a source of its own (pixel (0, 0) is the
// window's top-left pixel): what the export streams from.
class WindowSource final : public RasterSource {
 public:
  WindowSource(const RasterSource& scene, const Rect& window) : scene_(scene), window_(window) {}
  RasterInfo info() const override {
    RasterInfo i = scene_.info();
    i.width = window_.width, i.height = window_.height;
    return i;
  }
  void read(int band, const Rect& w, const AnyView& dst) const override {
    scene_.read(band, Rect{w.x + window_.x, w.y + window_.y, w.width, w.height}, dst);
  }
  bool concurrent_reads() const override { return scene_.concurrent_reads(); }
  std::string describe() const override { return scene_.describe(); }

 private:
  const RasterSource& scene_;
  Rect window_;
};

}  // namespace

std::vector<ChipResult> cut_chips(const std::vector<AoiImage>& images, const std::vector<std::array<double, 2>>& polygon,
                                  const fs::path& out_dir, const ChipOptions& o) {
  o.validate();
  if (polygon.size() < 3) fail_input("chips: the AOI polygon has ", polygon.size(), " vertices (at least 3)");
  fs::create_directories(out_dir);
  std::vector<ChipResult> results;
  for (const AoiImage& image : images) {
    ChipResult r;
    r.id = image.id.empty() ? image.image.stem().string() : image.id;
    r.image = image.image;
    const geometry::RpcModel rpc = geometry::read_rpc(image.image);
    const auto scene = raster::GdalSource::open(image.image);
    ChipWindow w;
    try {
      w = aoi_window(rpc, scene->info().extent(), polygon, o);
    } catch (const InputError& e) {
      fail_input(image.image.string(), ": ", e.message());
    }
    r.window = w.window, r.clipped = w.clipped;
    if (w.window.empty()) {
      r.skipped = "does not cover the AOI";
    } else if (w.clipped && o.partial == PartialCover::Skip) {
      r.skipped = "covers the AOI only in part (partial cover: skip)";
    }
    if (!r.skipped.empty()) {
      results.push_back(r);
      continue;
    }
    // The chip's metadata: the scene's, with the RPC cropped and the
    // geotransform moved to the window.
    const geometry::RpcModel cropped = geometry::crop(rpc, double(w.window.x), double(w.window.y));
    raster::GeoTiffOptions go;
    for (const auto& [key, value] : raster::metadata_of(*scene)) {
      if (key.rfind("rpc.", 0) == 0) continue;
      if (key == raster::kGeoTransformKey) {
        raster::GeoTransform gt = raster::parse_geotransform(value);
        gt[0] += double(w.window.x) * gt[1] + double(w.window.y) * gt[2];
        gt[3] += double(w.window.x) * gt[4] + double(w.window.y) * gt[5];
        go.metadata.emplace_back(key, raster::format_geotransform(gt));
      } else {
        go.metadata.emplace_back(key, value);
      }
    }
    const Metadata rpc_keys = geometry::rpc_to_metadata(cropped);
    for (const auto& [key, value] : rpc_keys) go.metadata.emplace_back("rpc." + key, value);
    go.threads = o.stream.resolved_threads();
    const i64 rows = std::max<i64>(1, o.stream.memory_budget / 4 /
                                          std::max<i64>(1, w.window.width * scene->info().bands *
                                                               i64(pixel_size(scene->info().type))));
    go.rows_per_write = std::min<i64>(rows, w.window.height);
    r.chip = out_dir / (r.id + ".tif");
    raster::export_geotiff(WindowSource(*scene, w.window), r.chip, go);
    raster::write_rpc_txt(rpc_keys, out_dir / (r.id + "_RPC.TXT"));
    fs::path imd = image.imd;
    if (imd.empty() && fs::exists(fs::path(image.image).replace_extension(".IMD")))
      imd = fs::path(image.image).replace_extension(".IMD");
    if (!imd.empty()) copy_file_atomically(imd, out_dir / (r.id + ".IMD"));
    results.push_back(r);
  }
  nlohmann::json j = nlohmann::json::array();
  for (const ChipResult& r : results) j.push_back(r.to_json());
  write_file_atomically(out_dir / "chips.json", nlohmann::json{{"chips", j}}.dump(2) + "\n");
  return results;
}

}  // namespace tessera::stereo
