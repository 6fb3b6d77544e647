#include "tessera/stereo/truth_masks.hpp"

#include <cstdio>
#include <initializer_list>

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

namespace {

// The buildings on the LiDAR's grid: the user's mask, or classified from the
// bridged LiDAR (a scratch chip in out_dir/masks); counted into `s`, and
// written binarized as building_mask.tif.
struct LidarBuildings {
  std::unique_ptr<ChipFile> classified;
  std::unique_ptr<RasterSource> user;
  const RasterSource* source = nullptr;
};
LidarBuildings lidar_buildings(const truth_files::BridgedLidar& bridged, const fs::path& lidar, const fs::path& out_dir,
                               const MaskOptions& options, MaskSummary& s) {
  const geometry::DsmGrid& grid = bridged.grid;
  LidarBuildings b;
  b.classified = dsm_files::scratch_chip(out_dir / "masks", "buildings", grid, PixelType::U8);
  b.source = b.classified.get();
  if (!options.user_mask.empty()) {
    const geometry::DsmGrid user_grid = geometry::read_dsm_grid(options.user_mask);
    if (!user_grid.same_as(grid))
      fail_input("building masks: the user mask '", options.user_mask.string(), "' is not on the LiDAR's grid (",
                 grid.width, " x ", grid.height, " cells of ", grid.dx, " m): resample it onto '", lidar.string(), "'");
    b.user = raster::GdalSource::open(options.user_mask);
    b.source = b.user.get();
    s.user_mask = true;
  } else {
    write_building_mask(*bridged.filled, grid.dx, *b.classified, options.buildings, options.stream);
  }
  // Counted on the grid (and, for a user mask, binarized for the export).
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
  const auto r = stream(count, {b.source}, {binary.get()}, options.stream);
  s.lidar_cells = r.summary.cells;
  s.lidar_buildings = r.summary.buildings;
  dsm_files::export_on_grid(*binary, grid, out_dir / "building_mask.tif", {{"convention", "1 building, 0 not"}},
                            std::nullopt, options.stream.resolved_threads());
  return b;
}

// The pixels of a view whose ray met the LiDAR (the masks' count).
i64 met_pixels(const TruthDirectionSummary& t) { return t.pixels - t.gaps - t.misses - t.localization_failed; }

void export_mask(const ChipFile& mask, const fs::path& path, const MaskOptions& options) {
  truth_files::export_frame(mask, path, "255 building, 0 not", false, options.stream.resolved_threads());
}

// The masks of the views named in `which` (0 rectified reference, 1
// rectified secondary, 2 reference image, 3 secondary image), each by its
// own pass of rays.
void mask_views(const RectifiedPair& pair, const truth_files::PairMaps& maps, const truth_files::BridgedLidar& bridged,
                const RasterSource& buildings, const fs::path& out_dir, const MaskOptions& options,
                std::initializer_list<int> which, MaskSummary& s) {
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
      {maps.ref_map.get(), pair.reference, pair.secondary, maps.sec_inv.get(), true, pair.width, pair.height,
       "mask_ref.tif", &s.ref_pixels, &s.ref_buildings},
      {maps.sec_map.get(), pair.secondary, pair.reference, maps.ref_inv.get(), false, pair.width, pair.height,
       "mask_sec.tif", &s.sec_pixels, &s.sec_buildings},
      {&ref_pixels, pair.reference, pair.secondary, maps.sec_inv.get(), true, pair.reference.width,
       pair.reference.height, "mask_ref_image.tif", &s.ref_image_pixels, &s.ref_image_buildings},
      {&sec_pixels, pair.secondary, pair.reference, maps.ref_inv.get(), false, pair.secondary.width,
       pair.secondary.height, "mask_sec_image.tif", &s.sec_image_pixels, &s.sec_image_buildings},
  };
  for (const int k : which) {
    const View4& v = views[k];
    const auto disparity = truth_files::scratch(out_dir, "disparity", v.width, v.height, PixelType::F32);
    const auto dy = truth_files::scratch(out_dir, "dy", v.width, v.height, PixelType::F32);
    const auto mask = truth_files::scratch(out_dir, "mask", v.width, v.height, PixelType::U8);
    const TruthDirectionSummary t =
        truth_disparity(*v.map, v.from.rpc, v.from.width, v.from.height, *bridged.filled, bridged.grid, v.to.rpc,
                        *v.to_inv, v.reference, bridged.h_bottom, bridged.h_top, *disparity, *dy, options.stream,
                        &buildings, mask.get());
    *v.pixels = met_pixels(t);
    *v.building_pixels = t.building_pixels;
    export_mask(*mask, out_dir / v.file, options);
  }
}

}  // namespace

MaskSummary write_masks(const RectifiedPair& pair, const fs::path& lidar, const fs::path& out_dir,
                        const MaskOptions& options) {
  const Stopwatch timer;
  options.validate();
  if (out_dir.empty()) fail_input("building masks: the output folder is empty: name one");
  options.buildings.validate(geometry::read_dsm_grid(lidar).dx);
  const truth_files::PairMaps maps = truth_files::open_maps(pair);
  fs::create_directories(out_dir);
  MaskSummary s;
  const truth_files::BridgedLidar bridged =
      truth_files::bridge_lidar(lidar, out_dir, "masks", options.gaps, options.height_margin_m, options.stream, "building masks");
  const LidarBuildings buildings = lidar_buildings(bridged, lidar, out_dir, options, s);
  mask_views(pair, maps, bridged, *buildings.source, out_dir, options, {0, 1, 2, 3}, s);
  s.seconds = timer.seconds();
  write_file_atomically(out_dir / "masks.json", s.to_json().dump(2) + "\n");
  return s;
}

TruthAndMasks write_truth_and_masks(const RectifiedPair& pair, const fs::path& lidar, const fs::path& out_dir,
                                    const GroundTruthOptions& truth_options, const MaskOptions& mask_options) {
  const Stopwatch timer;
  truth_options.validate();
  mask_options.validate();
  if (out_dir.empty()) fail_input("ground truth and masks: the output folder is empty: name one");
  if (!(truth_options.gaps.max_gap_cells == mask_options.gaps.max_gap_cells) ||
      truth_options.height_margin_m != mask_options.height_margin_m)
    fail_input("ground truth and masks: the two must bridge the LiDAR alike (gaps.max_gap_cells ",
               truth_options.gaps.max_gap_cells, " and ", mask_options.gaps.max_gap_cells, ", height_margin_m ",
               truth_options.height_margin_m, " and ", mask_options.height_margin_m, ")");
  mask_options.buildings.validate(geometry::read_dsm_grid(lidar).dx);
  const truth_files::PairMaps maps = truth_files::open_maps(pair);
  fs::create_directories(out_dir);
  TruthAndMasks r;
  const Stopwatch gaps_time;
  const truth_files::BridgedLidar bridged = truth_files::bridge_lidar(
      lidar, out_dir, "truth", truth_options.gaps, truth_options.height_margin_m, truth_options.stream, "ground truth");
  const double gaps_seconds = gaps_time.seconds();
  const LidarBuildings buildings = lidar_buildings(bridged, lidar, out_dir, mask_options, r.masks);
  // The rectified views' masks from the ground truth's rays.
  const auto mask_ref = truth_files::frame_chip(out_dir, "mask_ref", pair, PixelType::U8);
  const auto mask_sec = truth_files::frame_chip(out_dir, "mask_sec", pair, PixelType::U8);
  const truth_files::RectViewMasks rect{buildings.source, mask_ref.get(), mask_sec.get()};
  r.truth = truth_files::ground_truth_on(pair, maps, bridged, out_dir, truth_options, &rect);
  r.masks.ref_pixels = met_pixels(r.truth.ref), r.masks.ref_buildings = r.truth.ref.building_pixels;
  r.masks.sec_pixels = met_pixels(r.truth.sec), r.masks.sec_buildings = r.truth.sec.building_pixels;
  export_mask(*mask_ref, out_dir / "mask_ref.tif", mask_options);
  export_mask(*mask_sec, out_dir / "mask_sec.tif", mask_options);
  mask_views(pair, maps, bridged, *buildings.source, out_dir, mask_options, {2, 3}, r.masks);
  r.truth.gaps_seconds = gaps_seconds;
  r.truth.seconds = r.masks.seconds = timer.seconds();
  write_file_atomically(out_dir / "truth.json", r.truth.to_json().dump(2) + "\n");
  write_file_atomically(out_dir / "masks.json", r.masks.to_json().dump(2) + "\n");
  return r;
}

}  // namespace tessera::stereo
