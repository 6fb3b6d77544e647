#include "tessera/stereo/dataset.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/viewing.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/png.hpp"
#include "tessera/stereo/imd.hpp"
#include "tessera/stereo/pair_selection.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;


void require_file(const fs::path& path, const char* made_by) {
  if (!fs::is_regular_file(path))
    fail_input("dataset export: '", path.string(), "' is missing (", made_by, " writes it)");
}

// A float32 rectified chip read as UInt16: rounded and clamped to the 16-bit
// range, NaN (nothing maps) as 0.
class AsUInt16 final : public RasterSource {
 public:
  explicit AsUInt16(const RasterSource& src) : src_(src) {}
  RasterInfo info() const override {
    RasterInfo i = src_.info();
    i.type = PixelType::U16;
    i.nodata = 0;
    return i;
  }
  void read(int band, const Rect& window, const AnyView& dst) const override {
    Image<float> f(window);
    src_.read(band, window, AnyView::of(f.view()));
    const View<std::uint16_t> out = dst.as<std::uint16_t>();
    for (i64 y = window.y; y < window.bottom(); ++y)
      for (i64 x = window.x; x < window.right(); ++x) {
        const float v = f(x, y);
        out(x, y) = std::isnan(v) ? 0 : static_cast<std::uint16_t>(std::clamp(std::lround(v), 0L, 65535L));
      }
  }
  std::string describe() const override { return src_.describe() + " as UInt16"; }

 private:
  const RasterSource& src_;
};

// PFM ("Pf", one band, scale -1: little endian), rows bottom to top, read in strips.
void write_pfm(const RasterSource& src, const fs::path& path) {
  const RasterInfo info = src.info();
  AtomicFile out(path);
  {
    std::ofstream f(out.temporary(), std::ios::binary);
    f << "Pf\n" << info.width << " " << info.height << "\n-1.0\n";
    const i64 strip = 256;
    for (i64 bottom = info.height; bottom > 0; bottom -= strip) {
      const i64 top = std::max<i64>(0, bottom - strip);
      const Rect w{0, top, info.width, bottom - top};
      Image<float> rows(w);
      src.read(0, w, AnyView::of(rows.view()));
      for (i64 y = bottom - 1; y >= top; --y)
        f.write(reinterpret_cast<const char*>(&rows(0, y)), static_cast<std::streamsize>(sizeof(float) * info.width));
    }
    if (!f) fail_input("dataset export: cannot write '", path.string(), "'");
  }
  out.publish();
}

// The KITTI-style PNG: 256 (D - offset), rounded, 0 invalid; offset so that
// every valid value is at least 1.
double write_kitti_png(const fs::path& disparity, const fs::path& path, double dmin, double dmax) {
  const double offset = std::floor(dmin) - 1.0;
  if ((dmax - offset) * 256.0 > 65535.0)
    fail_input("dataset export: '", disparity.string(), "' spans [", dmin, ", ", dmax,
               "] px, wider than a 16-bit PNG at 1/256 px holds (255 px)");
  const Image<float> d = raster::read_image<float>(disparity);
  Image<std::uint16_t> png(d.rect());
  for (i64 y = 0; y < d.height(); ++y)
    for (i64 x = 0; x < d.width(); ++x)
      png(x, y) = std::isfinite(d(x, y)) ? static_cast<std::uint16_t>(std::max(1L, std::lround(256.0 * (d(x, y) - offset)))) : 0;
  raster::write_png(png.cview(), path);
  return offset;
}

void write_mask_png(const fs::path& mask_tif, const fs::path& path) {
  const Image<std::uint8_t> m = raster::read_image<std::uint8_t>(mask_tif);
  raster::write_png(m.cview(), path);
}

// One image's acquisition (pair_selection.hpp) with its size. The .IMD
// beside the image: pair.json's path as recorded, or (a relative one from
// where rectify ran) beside the rectified folder.
json image_meta(const PairImage& image, const std::string& id, double lon, double lat, double h,
               const fs::path& rect_dir) {
  fs::path imd = image.image;
  imd.replace_extension(".IMD");
  if (imd.is_relative() && !fs::exists(imd)) imd = rect_dir.parent_path() / imd;
  json j = describe_acquisition(id, image.image, image.rpc, {lon, lat, h}, fs::exists(imd) ? imd : fs::path{}).to_json();
  j["width"] = image.width;
  j["height"] = image.height;
  return j;
}

std::string csv_value(const json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) return v.get<std::string>();
  std::ostringstream o;
  o.precision(10);
  if (v.is_number_integer()) o << v.get<long long>();
  else o << v.get<double>();
  return o.str();
}

const char* kReadme = R"(# Stereo benchmark dataset (written by tessera export)

Per pair, in the folder named by its id (`<reference>_<secondary>`):

| file | content |
|---|---|
| `ref.tif`, `sec.tif` | the stereo-rectified chips: UInt16 (the images' DN), 0 where nothing maps; or float32 (reflectance: meta.json's pixels), NaN there |
| `disp_ref.tif` | ground-truth disparity D_b at every reference pixel, float32, NaN where there is none |
| `disp_sec.tif` | ground-truth disparity D_m at every secondary pixel, float32, NaN where there is none |
| `disp_ref.pfm`, `disp_sec.pfm` | the same as PFM (scale -1: little endian; rows stored bottom to top, as PFM does; NaN invalid) |
| `disp_ref_kitti.png`, `disp_sec_kitti.png` | (when exported) 16-bit PNG: D = value / 256 + kitti_offset_px (meta.json), 0 = invalid |
| `mask_ref.png`, `mask_sec.png` | building masks in the rectified views, 255 building, 0 not |
| `ref_map.tif`, `sec_map.tif` | x/y maps: rectified pixel -> unrectified image position (2 bands, float32, NaN where nothing maps) |
| `ref_invmap.tif`, `sec_invmap.tif` | inverse maps: unrectified image pixel -> rectified position |
| `meta.json` | both images' acquisition times, satellite and sun angles, the time difference, the intersection angle, the disparity range, the rectification error, the ground truth's figures |

`pairs.json` holds every pair's meta.json; `pairs.csv` the same as a table.

Conventions:
- Pixel centres at integer coordinates; the top-left pixel's centre is (0, 0); x = column, y = row.
- D = x_sec - x_ref, in the rectified frame, in BOTH disparity maps: the reference pixel (x, y) matches
  the secondary pixel (x + D_b(x, y), y), and the secondary pixel (x, y) matches the reference pixel
  (x - D_m(x, y), y). (Middlebury and KITTI store x_left - x_right: negate.)
- The ground truth is the aligned LiDAR's surface along each pixel's viewing ray (the highest
  intersection), kept only where both directions agree within 1 px (the LRRL check): what one view
  sees and the other does not has no truth.
- Heights and the LiDAR are in metres above the WGS84 ellipsoid; angles in degrees, azimuths clockwise
  from north; times in UTC.
- Scores as the field computes them: on the pixels with ground truth, a missing disparity counts as an
  error (bad-1, bad-2), and density is reported beside.
)";

}  // namespace

DatasetSummary export_dataset(const std::vector<DatasetPair>& pairs, const fs::path& out_dir,
                              const DatasetOptions& options) {
  const Stopwatch timer;
  if (out_dir.empty()) fail_input("dataset export: the output folder is empty: name one");
  if (pairs.empty()) fail_input("dataset export: no pair given");
  DatasetSummary summary;
  std::set<std::string> seen;
  for (const DatasetPair& p : pairs) {
    const RectifiedPair pair = read_rectified_pair(p.rect_dir);
    for (const char* f : {"truth.json", "disp_ref.tif", "disp_sec.tif"}) require_file(p.truth_dir / f, "tessera truth");
    require_file(p.rect_dir / "rect_eval.json", "tessera rectify");
    const std::string ref_id = pair.reference.image.stem().string(), sec_id = pair.secondary.image.stem().string();
    const std::string id = ref_id + "_" + sec_id;
    if (!seen.insert(id).second) fail_input("dataset export: two pairs have the id '", id, "'");
    const fs::path dir = out_dir / id;
    fs::create_directories(dir);

    // The scene centre: the reference image's centre at the middle height.
    const double h = 0.5 * (pair.height_min + pair.height_max);
    const geometry::Localization c = geometry::localize(pair.reference.rpc, 0.5 * static_cast<double>(pair.reference.width - 1),
                                                        0.5 * static_cast<double>(pair.reference.height - 1), h);
    if (!c.ok()) fail_input("dataset export: the reference RPC of '", p.rect_dir.string(), "' cannot localize its centre");
    json ref = image_meta(pair.reference, ref_id, c.lon, c.lat, h, p.rect_dir);
    json sec = image_meta(pair.secondary, sec_id, c.lon, c.lat, h, p.rect_dir);
    json days = nullptr;
    if (ref["acquisition_time"].is_string() && sec["acquisition_time"].is_string())
      days = std::abs(iso8601_days(sec["acquisition_time"], sec["imd"]) - iso8601_days(ref["acquisition_time"], ref["imd"]));

    const json truth = read_json_file(p.truth_dir / "truth.json", " (tessera truth writes it)");
    const json rect_eval = read_json_file(p.rect_dir / "rect_eval.json", " (tessera rectify writes it)");
    const auto& rerr = rect_eval["rectification_error_px"];
    json files = {{"ref", "ref.tif"}, {"sec", "sec.tif"}, {"disp_ref", "disp_ref.tif"}, {"disp_sec", "disp_sec.tif"},
                  {"disp_ref_pfm", "disp_ref.pfm"}, {"disp_sec_pfm", "disp_sec.pfm"}};

    // The rasters.
    {
      const auto a = raster::GdalSource::open(pair.ref_rect()), b = raster::GdalSource::open(pair.sec_rect());
      raster::GeoTiffOptions tiff;
      tiff.threads = std::max(1, options.threads);
      if (options.float_pixels) {
        raster::export_geotiff(*a, dir / "ref.tif", tiff);
        raster::export_geotiff(*b, dir / "sec.tif", tiff);
      } else {
        raster::export_geotiff(AsUInt16(*a), dir / "ref.tif", tiff);
        raster::export_geotiff(AsUInt16(*b), dir / "sec.tif", tiff);
      }
    }
    copy_file_atomically(p.truth_dir / "disp_ref.tif", dir / "disp_ref.tif");
    copy_file_atomically(p.truth_dir / "disp_sec.tif", dir / "disp_sec.tif");
    for (const char* which : {"ref", "sec"}) {
      const auto d = raster::GdalSource::open(p.truth_dir / (std::string("disp_") + which + ".tif"));
      write_pfm(*d, dir / (std::string("disp_") + which + ".pfm"));
    }
    for (const char* m : {"ref_map.tif", "sec_map.tif", "ref_invmap.tif", "sec_invmap.tif"}) {
      copy_file_atomically(p.rect_dir / m, dir / m);
      files[fs::path(m).stem().string()] = m;
    }
    json masks = nullptr;
    if (fs::exists(p.truth_dir / "masks.json")) {
      for (const char* which : {"ref", "sec"}) {
        const std::string name = std::string("mask_") + which;
        write_mask_png(p.truth_dir / (name + ".tif"), dir / (name + ".png"));
        files[name] = name + ".png";
      }
      const json mj = read_json_file(p.truth_dir / "masks.json", " (tessera masks writes it)");
      masks = {{"source", mj["source"]},
               {"ref_building_fraction", mj["ref_rect"]["building_fraction"]},
               {"sec_building_fraction", mj["sec_rect"]["building_fraction"]}};
    }
    const auto& tr = truth["reference"];
    const double dmin = tr["disparity_range"][0], dmax = tr["disparity_range"][1];
    json kitti = nullptr;
    if (options.kitti_png) {
      const auto& ts = truth["secondary"];
      const double lo = std::min(dmin, ts["disparity_range"][0].get<double>());
      const double hi = std::max(dmax, ts["disparity_range"][1].get<double>());
      const double offset = write_kitti_png(p.truth_dir / "disp_ref.tif", dir / "disp_ref_kitti.png", lo, hi);
      write_kitti_png(p.truth_dir / "disp_sec.tif", dir / "disp_sec_kitti.png", lo, hi);
      kitti = offset;
      files["disp_ref_kitti"] = "disp_ref_kitti.png";
      files["disp_sec_kitti"] = "disp_sec_kitti.png";
    }
    auto direction = [](const json& d) {
      return json{{"pixels", d["pixels"]},
                  {"truths", d["truths"]},
                  {"kept", d["lrrl"]["kept"]},
                  {"lrrl_removed_fraction", d["lrrl"]["removed_fraction"]},
                  {"mean_abs_dy_px", d["mean_abs_dy_px"]}};
    };
    const json meta = {
        {"id", id},
        {"reference", ref},
        {"secondary", sec},
        {"time_difference_days", days},
        {"intersection_angle_deg", geometry::intersection_angle(pair.reference.rpc, pair.secondary.rpc, c.lon, c.lat, h)},
        {"scene_centre", {{"lon", c.lon}, {"lat", c.lat}, {"h", h}}},
        {"rectified_size", {pair.width, pair.height}},
        {"disparity_range_px", {dmin, dmax}},
        {"rectification_error_px", {{"mean", rerr["mean"]}, {"median", rerr["median"]}, {"max", rerr["max"]}}},
        {"ground_truth", {{"reference", direction(tr)}, {"secondary", direction(truth["secondary"])}}},
        {"building_masks", masks},
        {"kitti_offset_px", kitti},
        {"files", files},
        {"pixels", options.float_pixels ? "float32 reflectance, NaN where nothing maps" : "UInt16 DN, 0 where nothing maps"},
        {"convention", "D = x_sec - x_ref in both disparity maps; pixel centres at integers; NaN invalid"}};
    write_file_atomically(dir / "meta.json", meta.dump(2) + "\n");
    summary.pairs.push_back(meta);
    summary.pair_ids.push_back(id);
  }

  write_file_atomically(out_dir / "pairs.json", summary.pairs.dump(2) + "\n");
  std::ostringstream csv;
  csv << "id,reference,secondary,reference_time,secondary_time,time_difference_days,intersection_angle_deg,"
         "reference_satellite_azimuth_deg,reference_satellite_elevation_deg,secondary_satellite_azimuth_deg,"
         "secondary_satellite_elevation_deg,reference_sun_azimuth_deg,reference_sun_elevation_deg,"
         "secondary_sun_azimuth_deg,secondary_sun_elevation_deg,disparity_min_px,disparity_max_px,"
         "rectification_error_mean_px,truth_pixels_ref,lrrl_removed_fraction_ref\n";
  for (const json& m : summary.pairs) {
    const json& r = m["reference"];
    const json& s = m["secondary"];
    csv << csv_value(m["id"]) << "," << csv_value(r["id"]) << "," << csv_value(s["id"]) << ","
        << csv_value(r["acquisition_time"]) << "," << csv_value(s["acquisition_time"]) << ","
        << csv_value(m["time_difference_days"]) << "," << csv_value(m["intersection_angle_deg"]) << ","
        << csv_value(r["satellite_azimuth_deg"]) << "," << csv_value(r["satellite_elevation_deg"]) << ","
        << csv_value(s["satellite_azimuth_deg"]) << "," << csv_value(s["satellite_elevation_deg"]) << ","
        << csv_value(r["sun_azimuth_deg"]) << "," << csv_value(r["sun_elevation_deg"]) << ","
        << csv_value(s["sun_azimuth_deg"]) << "," << csv_value(s["sun_elevation_deg"]) << ","
        << csv_value(m["disparity_range_px"][0]) << "," << csv_value(m["disparity_range_px"][1]) << ","
        << csv_value(m["rectification_error_px"]["mean"]) << ","
        << csv_value(m["ground_truth"]["reference"]["kept"]) << ","
        << csv_value(m["ground_truth"]["reference"]["lrrl_removed_fraction"]) << "\n";
  }
  write_file_atomically(out_dir / "pairs.csv", csv.str());
  write_file_atomically(out_dir / "README.md", kReadme);
  summary.seconds = timer.seconds();
  return summary;
}

}  // namespace tessera::stereo
