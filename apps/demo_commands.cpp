// tessera demo: the main job on the embedded default input, the longest
// chain of the pipeline that stands today:
//
//   synthetic scene (geometry/synth) -> two jittered pushbroom images with
//   RPCs fitted to their cameras -> tile-to-chip rectification with the
//   paper's accuracy evaluation -> SGM disparity (per-tile disparity ranges
//   from the rectification plan, --ranges) -> the pair's DSM on the scene's
//   grid, against the scene's true DSM -> quicklooks -> summary
//
// Everything streams through the engine under --memory. Output folder:
//   images/ref.tif, images/sec.tif     rendered 11-bit images with RPC tags
//   rectified/...                      see stereo/rectify.hpp
//   disparity.tif                      float32, NaN invalid, D = x_sec - x_ref
//   dsm.tif, dsm.json                  the pairwise DSM (stereo/dsm/pairwise_dsm.hpp)
//   quicklooks/*.png (+ .json legends)
//   summary.json                       figures, timings, peak memory
#include <sys/resource.h>
#include <unistd.h>

#include <malloc.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>

#include "commands.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/core/units.hpp"
#include "tessera/geometry/rpc_fit.hpp"
#include "tessera/geometry/synth/pushbroom_camera.hpp"
#include "tessera/geometry/synth/render.hpp"
#include "tessera/geometry/synth/scene.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/quicklook.hpp"
#include "tessera/stereo/matcher.hpp"
#include "tessera/stereo/hillshade.hpp"
#include "tessera/stereo/pairwise_dsm.hpp"
#include "tessera/stereo/rectify.hpp"

namespace tessera::app {
namespace {

namespace fs = std::filesystem;
namespace synth = geometry::synth;


struct DemoArgs {
  std::string out = "tessera-demo";
  i64 size = 1500;
  std::uint64_t seed = 1;
  // Per-tile disparity ranges from the plan's RPC bounds (rpc), its SIFT
  // matches (matches), or one chip-wide range from the matches (chip).
  std::string ranges = "rpc";
  EngineFlags engine;
};

// One rendered view: its camera, the RPC fitted to it, its image file.
struct DemoView {
  std::unique_ptr<synth::PushbroomCamera> camera;
  geometry::RpcFit fit;
  fs::path image;
};

// What each step of the demo took: seconds, and per step the process's peak
// resident set so far (the step that raises it set it) and what the step
// leaves resident (MiB).
class StepLog {
 public:
  void done(const char* step, const Stopwatch& watch) {
    seconds_[step] = watch.seconds();
    memory_[step] = {{"peak_so_far_mb", peak_rss_mib()}, {"rss_after_mb", current_rss_mib()}};
  }
  double seconds(const char* step) const { return seconds_.at(step).get<double>(); }
  nlohmann::json& timings() { return seconds_; }
  const nlohmann::json& memory() const { return memory_; }

 private:
  nlohmann::json seconds_ = nlohmann::json::object();
  nlohmann::json memory_ = nlohmann::json::object();
};

// What a streamed step may use: the budget less what is resident when it
// starts (the scene, the earlier steps' results), so that the process, not
// only the step, stays near --memory.
std::int64_t step_budget(const StreamOptions& so) {
  malloc_trim(0);  // glibc keeps freed heap pages resident; hand them back first
  const auto resident = static_cast<std::int64_t>(current_rss_mib() * double(MiB));
  return std::max<std::int64_t>(so.memory_budget - resident, 64 * MiB);
}

// Two views of the scene: jittered pushbroom cameras, RPCs fitted to them,
// rendered 11-bit images with the RPCs in their tags.
std::vector<DemoView> render_views(const synth::Scene& scene, const synth::SceneRaster& dsm, const DemoArgs& a,
                                   double h_min, double h_max, const fs::path& out, const StreamOptions& so) {
  struct Geometry {
    double off_nadir, azimuth;
    synth::DateTime when;
  };
  const Geometry geometries[2] = {{14, 110, synth::DateTime{2015, 6, 10, 16.0}},
                                  {24, 255, synth::DateTime{2015, 6, 28, 16.1}}};
  const synth::SceneOptions& sco = scene.options();
  const synth::Geodetic centre{sco.centre_lon_deg, sco.centre_lat_deg, sco.base_height_m};
  const char* names[2] = {"ref", "sec"};
  std::vector<DemoView> views(2);
  for (int i = 0; i < 2; ++i) {
    synth::PushbroomOptions po;
    po.target = centre;
    po.off_nadir_deg = geometries[i].off_nadir;
    po.satellite_azimuth_deg = geometries[i].azimuth;
    po.width = po.height = a.size;
    po.jitter = synth::default_jitter(a.seed * 10 + static_cast<std::uint64_t>(i));
    views[i].camera = std::make_unique<synth::PushbroomCamera>(po);
    const synth::PushbroomCamera& cam = *views[i].camera;
    const geometry::GroundToImage g2i = [&cam](double lon, double lat, double h) { return cam.project(lon, lat, h); };
    const geometry::ImageToGround i2g = [&cam](double x, double y, double h) {
      const synth::Geodetic g = cam.localize(x, y, h);
      return Eigen::Vector2d(g.lon_deg, g.lat_deg);
    };
    views[i].fit = geometry::fit_rpc(g2i, geometry::ground_box_of_image(i2g, a.size, a.size, h_min, h_max));

    ChipInfo ci;
    ci.width = ci.height = a.size;
    ci.type = PixelType::U16;
    for (const auto& [key, value] : geometry::rpc_to_metadata(views[i].fit.rpc))
      ci.metadata.emplace_back(raster::kRpcPrefix + key, value);
    auto chip = ChipFile::create(out / "images" / (std::string(names[i]) + ".chip"), ci);
    synth::RenderOptions ro;
    ro.when = geometries[i].when;
    ro.noise_seed = a.seed * 100 + static_cast<std::uint64_t>(i);
    const auto rs = synth::render_image(scene, dsm, cam, ro, *chip, so);
    views[i].image = out / "images" / (std::string(names[i]) + ".tif");
    raster::GeoTiffOptions gto;
    gto.metadata = ci.metadata;
    raster::export_geotiff(*chip, views[i].image, gto);
    std::cout << names[i] << ": " << rs.brief() << "; RPC fit " << views[i].fit.summary.brief() << "\n";
  }
  return views;
}

stereo::RectifySummary rectify_views(const std::vector<DemoView>& views, double h_min, double h_max,
                                     const fs::path& out, const StreamOptions& so) {
  // The unrectified images are closed when the step ends (their GDAL
  // blocks with them).
  auto ref_pixels = raster::GdalSource::open(views[0].image);
  auto sec_pixels = raster::GdalSource::open(views[1].image);
  const stereo::StereoImage ref{ref_pixels.get(), geometry::read_rpc(views[0].image), views[0].image.string()};
  const stereo::StereoImage sec{sec_pixels.get(), geometry::read_rpc(views[1].image), views[1].image.string()};
  stereo::RectifyOptions rop;
  rop.height_min = h_min;
  rop.height_max = h_max;
  rop.stream = so;
  rop.stream.memory_budget = step_budget(so);
  return stereo::rectify_pair(ref, sec, rop, out / "rectified");
}

// SGM on the rectified pair, each tile over its own disparity range from the
// plan (--ranges). The matches' ranges miss the roofs of the tallest
// buildings, where SIFT finds few matches; the RPC bounds cover every height
// of the scene but are about eight times wider (without a DEM every tile
// spans the scene's whole height range, so the RPC bound is nearly the same
// for every tile). The engine fits workers and tiles to what the budget
// leaves beside what is resident now.
stereo::MatchSummary match_rectified(const stereo::RectificationPlan& plan, const std::string& ranges,
                                     const fs::path& out, const StreamOptions& so) {
  auto left = raster::GdalSource::open(out / "rectified" / "ref_rect.tif");
  auto right = raster::GdalSource::open(out / "rectified" / "sec_rect.tif");
  ChipInfo di;
  di.width = left->info().width;
  di.height = left->info().height;
  di.type = PixelType::F32;
  auto disparity = ChipFile::create(out / "disparity.chip", di);
  stereo::MatcherOptions mo;
  // The chip-wide range of the matches: the whole range with --ranges chip,
  // else the range of tiles the plan says nothing about (none, since the
  // grid's empty cells take their nearest neighbour's range).
  mo.dmin = static_cast<int>(std::floor(plan.disparity_min));
  mo.dmax = static_cast<int>(std::ceil(plan.disparity_max));
  if (ranges != "chip") {
    stereo::PlanRangeOptions pro;
    pro.source = stereo::parse_range_source(ranges);
    mo.ranges = stereo::plan_disparity_ranges(plan, pro);
  }
  StreamOptions mso = so;
  mso.memory_budget = step_budget(so);
  const stereo::MatchSummary ms = stereo::match_rasters(*left, *right, *disparity, nullptr, mo, mso);
  // The chip is a scratch file: never committed, removed when it closes.
  raster::export_geotiff(*disparity, out / "disparity.tif");
  return ms;
}

// The fraction of the rectified reference's image pixels that have a
// disparity: the rectified frame is rotated, and its corners hold no pixels
// of the reference at all.
// The pairwise DSM of the rectified pair on the scene's grid (small holes
// filled), and its height errors against the scene's true DSM: the median
// and 90th percentile of |dh| over the cells it has (a streamed histogram,
// 1 cm bins to 20 m).
struct DemoDsm {
  stereo::PairwiseDsmSummary summary;
  double median_abs_dh = 0, p90_abs_dh = 0;
};

DemoDsm dsm_against_truth(const synth::Scene& scene, const synth::SceneRaster& truth, const fs::path& out,
                          const StreamOptions& so) {
  stereo::PairwiseDsmOptions o;
  const geometry::DsmGrid grid = scene.grid();
  o.grid = grid;
  o.fill_holes_cells = 64;
  o.stream = so;
  o.stream.memory_budget = step_budget(so);
  DemoDsm d;
  d.summary = stereo::write_pairwise_dsm(stereo::read_rectified_pair(out / "rectified"), out / "disparity.tif",
                                         out / "dsm.tif", {}, o);
  constexpr int kBins = 2000;
  constexpr double kBin = 0.01;
  struct Errors {
    std::vector<i64> bins = std::vector<i64>(kBins + 1, 0);
    void operator+=(const Errors& e) {
      for (std::size_t k = 0; k < bins.size(); ++k) bins[k] += e.bins[k];
    }
  };
  Kernel<Errors> compare{
      .spec = {.name = "demo_dsm_errors", .inputs = {{.name = "dsm"}, {.name = "truth"}}},
      .run = [](const auto& ctx, const TileInputs& in, const TileOutputs&) {
        Errors e;
        const View<const float> dsm = in.get<float>(0), t = in.get<float>(1);
        for (i64 y = ctx.tile.core.y; y < ctx.tile.core.bottom(); ++y)
          for (i64 x = ctx.tile.core.x; x < ctx.tile.core.right(); ++x)
            if (std::isfinite(dsm(x, y)) && std::isfinite(t(x, y)))
              ++e.bins[static_cast<std::size_t>(std::min(double(kBins), std::floor(std::abs(dsm(x, y) - t(x, y)) / kBin)))];
        return e;
      }};
  const auto heights = raster::GdalSource::open(out / "dsm.tif");
  StreamOptions cso = so;
  cso.extent = grid.extent();
  const Errors e = stream(compare, {heights.get(), &truth}, {}, cso).summary;
  i64 total = 0, seen = 0;
  for (const i64 c : e.bins) total += c;
  for (std::size_t k = 0; k < e.bins.size() && total > 0; ++k) {
    seen += e.bins[k];
    if (d.median_abs_dh == 0 && 2 * seen >= total) d.median_abs_dh = (double(k) + 0.5) * kBin;
    if (10 * seen >= 9 * total) {
      d.p90_abs_dh = (double(k) + 0.5) * kBin;
      break;
    }
  }
  stereo::write_hillshade_png(*heights, grid.dx, grid.dy, out / "quicklooks" / "dsm_hillshade.png", so);
  return d;
}

double density_in_image(const RasterSource& left, const RasterSource& disparity, const StreamOptions& so) {
  struct Density {
    i64 image = 0, matched = 0;
    void operator+=(const Density& o) { image += o.image, matched += o.matched; }
  };
  const Kernel<Density> kernel{.spec = {.name = "density", .inputs = {{.name = "left"}, {.name = "disparity"}}},
                               .run = [](const auto& ctx, const TileInputs& in, const TileOutputs&) {
                                 const View<const float> l = in.get<float>(0), d = in.get<float>(1);
                                 Density n;
                                 for (i64 y = ctx.tile.core.y; y < ctx.tile.core.bottom(); ++y)
                                   for (i64 x = ctx.tile.core.x; x < ctx.tile.core.right(); ++x)
                                     if (std::isfinite(l(x, y))) {
                                       ++n.image;
                                       n.matched += std::isfinite(d(x, y));
                                     }
                                 return n;
                               }};
  const Density n = stream(kernel, {&left, &disparity}, {}, so).summary;
  return n.image ? double(n.matched) / double(n.image) : 0.0;
}

void run_demo(const DemoArgs& a) {
  if (a.size < 400 || a.size > 20000) fail_input("demo: --size must be in 400..20000 pixels, got ", a.size);
  const Stopwatch total;
  const fs::path out = a.out;
  if (out.empty()) fail_input("demo: --out must name a folder");
  fs::create_directories(out / "images");
  fs::create_directories(out / "quicklooks");
  apply_gdal_process_settings(a.engine);
  const StreamOptions so = a.engine.stream(/*uses_gdal=*/true);
  StepLog log;

  // 1. The scene, a little larger than the images' footprint.
  Stopwatch step;
  synth::SceneOptions sco;
  sco.seed = a.seed;
  sco.size_m = double(a.size) * 0.3 * 1.6;
  const synth::Scene scene(sco);
  const synth::SceneRaster dsm(scene, synth::SceneBand::Dsm);
  const auto& sum = scene.summary();
  const double h_min = sum.ground_min_m - 5, h_max = sum.surface_max_m + 5;
  log.done("scene", step);
  std::cout << "scene: " << sum.brief() << "\n";

  // 2. Two views, their fitted RPCs and their rendered images.
  step.restart();
  const std::vector<DemoView> views = render_views(scene, dsm, a, h_min, h_max, out, so);
  log.done("render", step);

  // 3. Rectification.
  step.restart();
  const stereo::RectifySummary rect = rectify_views(views, h_min, h_max, out, so);
  log.done("rectify", step);
  std::cout << "rectify: " << rect.brief() << "\n";

  // 4. Matching.
  step.restart();
  const stereo::MatchSummary ms = match_rectified(rect.plan, a.ranges, out, so);
  log.done("match", step);
  std::cout << "match: " << ms.brief() << "\n";

  auto left = raster::GdalSource::open(out / "rectified" / "ref_rect.tif");
  auto right = raster::GdalSource::open(out / "rectified" / "sec_rect.tif");
  auto disparity = raster::GdalSource::open(out / "disparity.tif");
  const double density = density_in_image(*left, *disparity, so);

  // 5. The pair's DSM against the scene's.
  step.restart();
  const DemoDsm dsm_result = dsm_against_truth(scene, dsm, out, so);
  log.done("dsm", step);
  std::cout << "dsm: " << dsm_result.summary.brief() << "\n";

  // 6. Quicklooks.
  step.restart();
  raster::QuicklookOptions gray;
  raster::write_quicklook(*left, out / "quicklooks" / "ref_rect.png", gray);
  raster::write_quicklook(*right, out / "quicklooks" / "sec_rect.png", gray);
  raster::QuicklookOptions colour;
  colour.colormap = raster::Colormap::Turbo;
  raster::write_quicklook(*disparity, out / "quicklooks" / "disparity.png", colour);
  log.done("quicklooks", step);
  fs::remove(out / "images" / "ref.chip");
  fs::remove(out / "images" / "sec.chip");

  // 7. Summary.
  log.timings()["total"] = total.seconds();
  const double valid = double(ms.valid) / double(ms.width * ms.height);
  nlohmann::json summary = {
      {"size", a.size},
      {"seed", a.seed},
      {"memory_budget_mb", double(a.engine.memory_bytes()) / double(MiB)},
      {"gdal_cache_mb", double(a.engine.gdal_cache_bytes()) / double(MiB)},
      {"height_range_m", {h_min, h_max}},
      {"rpc_fit_check_rms_px", {views[0].fit.summary.check_rms_px, views[1].fit.summary.check_rms_px}},
      {"rectified", {rect.plan.width, rect.plan.height}},
      {"tiles", rect.plan.tiles.size()},
      {"fallback_tiles", rect.plan.fallback_tiles},
      {"rectification_error_px",
       {{"mean", rect.evaluation.mean_dy}, {"p95", rect.evaluation.p95_dy}, {"max", rect.evaluation.max_dy}}},
      {"sift_rows_px", {{"raw_mean", rect.evaluation.sift_mean_dy}, {"ncc_refined_mean", rect.evaluation.refined_mean_dy}}},
      {"disparity_range", {ms.ranges.envelope.min, ms.ranges.envelope.max}},
      {"disparity_ranges",
       {{"source", a.ranges == "chip" ? std::string("chip-wide matches") : a.ranges},
        {"grid_cell_px", a.ranges == "chip" ? 0 : stereo::PlanRangeOptions{}.cell},
        {"matcher_tiles", ms.ranges.tiles},
        {"tiles_on_chip_wide_range", ms.ranges.fallback_tiles},
        {"widest_tile", ms.ranges.widest},
        {"narrowest_tile", ms.ranges.narrowest},
        {"mean_tile", ms.ranges.mean},
        {"chip_wide_matches", {rect.plan.disparity_min, rect.plan.disparity_max}},
        {"chip_wide_rpc", {rect.plan.rpc_disparity_min, rect.plan.rpc_disparity_max}},
        {"match_tile_px", ms.stream.tile_width},
        {"match_workers", ms.stream.threads},
        {"match_fit", ms.stream.fit},
        {"match_budget_mb", double(ms.stream.budget) / double(MiB)},
        {"sgm_workspace_mb_per_worker", double(ms.stream.worker_bytes) / double(MiB)},
        {"accounted_peak_mb", double(ms.stream.accounted_peak) / double(MiB)}}},
      {"disparity_valid_fraction", valid},
      {"disparity_density_in_image", density},
      {"sgm_mde_per_s", ms.mde_per_s()},
      {"dsm", {{"cells", dsm_result.summary.cells}, {"completeness", dsm_result.summary.completeness},
               {"points", dsm_result.summary.points}, {"median_abs_dh_m", dsm_result.median_abs_dh},
               {"p90_abs_dh_m", dsm_result.p90_abs_dh}, {"residual_median_px", dsm_result.summary.residual_median_px}}},
      {"seconds", log.timings()},
      {"memory_by_step", log.memory()},
      {"peak_rss_mb", peak_rss_mib()}};
  write_file_atomically(out / "summary.json", summary.dump(2) + "\n");

  std::cout << std::fixed << std::setprecision(3) << "\n"
            << "  images              2 x " << a.size << " x " << a.size << " (jittered pushbroom, fitted RPCs)\n"
            << "  rectified frame     " << rect.plan.width << " x " << rect.plan.height << ", "
            << rect.plan.tiles.size() << " tiles, " << rect.plan.fallback_tiles << " RPC-only\n"
            << "  rectification err   mean " << rect.evaluation.mean_dy << " px, p95 " << rect.evaluation.p95_dy
            << " px (" << rect.evaluation.points << " world points)\n"
            << "  SIFT rows           " << rect.evaluation.refined_mean_dy << " px (NCC-refined)\n"
            << "  disparity range     [" << ms.ranges.envelope.min << ", " << ms.ranges.envelope.max << "] ("
            << (a.ranges == "chip" ? std::string("chip-wide, matches") : "per tile from " + a.ranges + ": " +
                    std::to_string(ms.ranges.narrowest) + ".." + std::to_string(ms.ranges.widest) + " disparities")
            << "), " << 100 * density << "% of the image matched\n"
            << "  DSM vs true DSM     median |dh| " << dsm_result.median_abs_dh << " m, p90 " << dsm_result.p90_abs_dh
            << " m, " << 100 * dsm_result.summary.completeness << "% of the scene's cells\n"
            << "  time                " << total.seconds() << " s (render " << log.seconds("render") << ", rectify "
            << log.seconds("rectify") << ", match " << log.seconds("match") << ", dsm " << log.seconds("dsm") << ")\n"
            << "  peak memory         " << peak_rss_mib() << " MiB (--memory " << a.engine.memory_bytes() / MiB
            << " MiB)\n"
            << "  outputs             " << fs::absolute(out).string() << "\n";
}

}  // namespace

void register_demo_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "The main job on a synthetic AOI: render, rectify, match, DSM, report");
  auto a = std::make_shared<DemoArgs>();
  cmd->add_option("--out", a->out, "Output folder")->capture_default_str();
  cmd->add_option("--size", a->size, "Image side in pixels")->capture_default_str();
  cmd->add_option("--seed", a->seed, "Scene seed")->capture_default_str();
  cmd->add_option("--ranges", a->ranges,
                  "Disparity ranges: per tile from the plan's RPC bounds (rpc) or SIFT matches (matches), "
                  "or one chip-wide range from the matches (chip)")
      ->check(CLI::IsMember({"rpc", "matches", "chip"}))
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a]() { run_demo(*a); });
}

}  // namespace tessera::app
