#include "tessera/stereo/truth_masks.hpp"

#include <cstdio>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/dsm_grid.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/dsm_files.hpp"
#include "tessera/stereo/ground_truth.hpp"
#include "truth_files.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

// The identity x/y map of an image: band 0 holds x, band 1 y (so the truth
// kernel, given it as the forward map, casts the rays of the unrectified
// image's own pixels).
class PixelCoordinates final : public RasterSource {
 public:
  PixelCoordinates(i64 width, i64 height) : width_(width), height_(height) {}
  RasterInfo info() const override { return RasterInfo{width_, height_, 2, PixelType::F32, {}}; }
  void read(int band, const Rect& window, const AnyView& dst) const override {
    const View<float> v = dst.as<float>();
    for (i64 y = window.y; y < window.bottom(); ++y)
      for (i64 x = window.x; x < window.right(); ++x) v(x, y) = static_cast<float>(band == 0 ? x : y);
  }
  std::string describe() const override { return "pixel coordinates"; }

 private:
  i64 width_, height_;
};

}  // namespace

void MaskOptions::validate() const {
  gaps.validate();
  if (!(height_margin_m >= 0 && height_margin_m <= 1000))
    fail_input("mask option height_margin_m = ", height_margin_m, ": must lie in [0, 1000] m");
  stream.validate();
}

nlohmann::json MaskSummary::to_json() const {
  auto view = [](i64 pixels, i64 buildings) {
    return nlohmann::json{{"pixels", pixels}, {"buildings", buildings},
                          {"building_fraction", pixels ? static_cast<double>(buildings) / static_cast<double>(pixels) : 0.0}};
  };
  return {{"format", "tessera-building-masks"},
          {"version", 1},
          {"source", user_mask ? "user mask" : "classified LiDAR"},
          {"lidar", view(lidar_cells, lidar_buildings)},
          {"ref_rect", view(ref_pixels, ref_buildings)},
          {"sec_rect", view(sec_pixels, sec_buildings)},
          {"ref_image", view(ref_image_pixels, ref_image_buildings)},
          {"sec_image", view(sec_image_pixels, sec_image_buildings)},
          {"seconds", seconds},
          {"convention", "255 building, 0 not (or no LiDAR surface on the ray) in the views; 1/0 on the LiDAR grid"}};
}

std::string MaskSummary::brief() const {
  char buf[300];
  auto pct = [](i64 a, i64 b) { return b ? 100.0 * static_cast<double>(a) / static_cast<double>(b) : 0.0; };
  std::snprintf(buf, sizeof buf,
                "building masks (%s): LiDAR %.1f%% of %lld cells; rectified reference %.1f%%, secondary %.1f%%; "
                "%.1f s",
                user_mask ? "user mask" : "classified", pct(lidar_buildings, lidar_cells),
                static_cast<long long>(lidar_cells), pct(ref_buildings, ref_pixels), pct(sec_buildings, sec_pixels),
                seconds);
  return buf;
}

MaskSummary write_masks(const RectifiedPair& pair, const fs::path& lidar, const fs::path& out_dir,
                        const MaskOptions& options) {
  const Stopwatch timer;
  options.validate();
  if (out_dir.empty()) fail_input("building masks: the output folder is empty: name one");
  options.buildings.validate(geometry::read_dsm_grid(lidar).dx);
  const truth_files::PairMaps maps = truth_files::open_maps(pair);
  const auto& ref_map = maps.ref_map;
  const auto& sec_map = maps.sec_map;
  const auto& ref_inv = maps.ref_inv;
  const auto& sec_inv = maps.sec_inv;
  fs::create_directories(out_dir);

  MaskSummary s;
  const truth_files::BridgedLidar bridged =
      truth_files::bridge_lidar(lidar, out_dir, "masks", options.gaps, options.height_margin_m, options.stream, "building masks");
  const geometry::DsmGrid& grid = bridged.grid;
  const auto& filled = bridged.filled;
  const double h_top = bridged.h_top, h_bottom = bridged.h_bottom;

  // The buildings on the LiDAR's grid: the user's, or classified from the bridged LiDAR.
  const auto classified = dsm_files::scratch_chip(out_dir / "masks", "buildings", grid, PixelType::U8);
  std::unique_ptr<RasterSource> user;
  const RasterSource* buildings = classified.get();
  if (!options.user_mask.empty()) {
    const geometry::DsmGrid user_grid = geometry::read_dsm_grid(options.user_mask);
    if (!user_grid.same_as(grid))
      fail_input("building masks: the user mask '", options.user_mask.string(), "' is not on the LiDAR's grid (",
                 grid.width, " x ", grid.height, " cells of ", grid.dx, " m): resample it onto '", lidar.string(), "'");
    user = raster::GdalSource::open(options.user_mask);
    buildings = user.get();
    s.user_mask = true;
  } else {
    write_building_mask(*filled, grid.dx, *classified, options.buildings, options.stream);
  }
  // Counted on the grid (and, for a user mask, binarized for the export).
  {
    const auto binary = dsm_files::scratch_chip(out_dir / "masks", "binary", grid, PixelType::U8);
    struct Counts {
      i64 cells = 0, buildings = 0;
      void operator+=(const Counts& o) { cells += o.cells, buildings += o.buildings; }
    };
    const Kernel<Counts> count{
        .spec = {.name = "mask_count", .inputs = {{.name = "buildings", .type = PixelType::U8}},
                 .outputs = {{.name = "binary", .type = PixelType::U8}}},
        .run = [](const auto&, const TileInputs& in, const TileOutputs& out) {
          const View<const std::uint8_t> b = in.get<std::uint8_t>(0);
          const View<std::uint8_t> o = out.get<std::uint8_t>(0);
          Counts t;
          for (i64 y = o.y0(); y < o.rect().bottom(); ++y)
            for (i64 x = o.x0(); x < o.rect().right(); ++x) {
              o(x, y) = b(x, y) != 0 ? 1 : 0;
              ++t.cells;
              t.buildings += o(x, y);
            }
          return t;
        }};
    const auto r = stream(count, {buildings}, {binary.get()}, options.stream);
    s.lidar_cells = r.summary.cells;
    s.lidar_buildings = r.summary.buildings;
    dsm_files::export_on_grid(*binary, grid, out_dir / "building_mask.tif",
                              {{"convention", "1 building, 0 not"}}, std::nullopt, options.stream.resolved_threads());
  }

  // The four views, along the ground truth's rays.
  struct View4 {
    const RasterSource* map;
    const PairImage& from;
    const PairImage& to;
    const RasterSource* to_inv;
    bool reference;
    i64 width, height;
    const char* file;
    i64 *pixels, *building_pixels;
  };
  const PixelCoordinates ref_pixels(pair.reference.width, pair.reference.height);
  const PixelCoordinates sec_pixels(pair.secondary.width, pair.secondary.height);
  const View4 views[] = {
      {ref_map.get(), pair.reference, pair.secondary, sec_inv.get(), true, pair.width, pair.height, "mask_ref.tif",
       &s.ref_pixels, &s.ref_buildings},
      {sec_map.get(), pair.secondary, pair.reference, ref_inv.get(), false, pair.width, pair.height, "mask_sec.tif",
       &s.sec_pixels, &s.sec_buildings},
      {&ref_pixels, pair.reference, pair.secondary, sec_inv.get(), true, pair.reference.width, pair.reference.height,
       "mask_ref_image.tif", &s.ref_image_pixels, &s.ref_image_buildings},
      {&sec_pixels, pair.secondary, pair.reference, ref_inv.get(), false, pair.secondary.width, pair.secondary.height,
       "mask_sec_image.tif", &s.sec_image_pixels, &s.sec_image_buildings},
  };
  for (const View4& v : views) {
    const auto disparity = truth_files::scratch(out_dir, "disparity", v.width, v.height, PixelType::F32);
    const auto dy = truth_files::scratch(out_dir, "dy", v.width, v.height, PixelType::F32);
    const auto mask = truth_files::scratch(out_dir, "mask", v.width, v.height, PixelType::U8);
    const TruthDirectionSummary t =
        truth_disparity(*v.map, v.from.rpc, v.from.width, v.from.height, *filled, grid, v.to.rpc, *v.to_inv, v.reference,
                        h_bottom, h_top, *disparity, *dy, options.stream, buildings, mask.get());
    *v.pixels = t.pixels - t.gaps - t.misses - t.localization_failed;
    *v.building_pixels = t.building_pixels;
    truth_files::export_frame(*mask, out_dir / v.file, "255 building, 0 not", false, options.stream.resolved_threads());
  }
  s.seconds = timer.seconds();
  write_file_atomically(out_dir / "masks.json", s.to_json().dump(2) + "\n");
  return s;
}

}  // namespace tessera::stereo
