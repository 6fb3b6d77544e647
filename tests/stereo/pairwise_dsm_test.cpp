// Pairwise DSMs (pairwise_dsm.hpp) on a synthetic AOI with exact truth:
// synth (true RPCs) -> rectify -> SGM -> DSM on the truth's grid, against
// truth/dsm.tif over roofs and open ground, completeness over the cells both
// images see; bit-identical for every tile size and thread count, no seams;
// the steps (cell statistic, windows) and bad input.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include "cached_dir.hpp"
#include "input_error.hpp"
#include "temp_dir.hpp"
#include "test_data.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <fstream>
#include <nlohmann/json.hpp>
#include <tuple>

#include "tessera/core/error.hpp"
#include "tessera/geometry/raycast.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/xy_map.hpp"
#include "tessera/stereo/align.hpp"
#include "tessera/stereo/dsm_steps.hpp"
#include "tessera/stereo/fuse.hpp"
#include "tessera/stereo/hillshade.hpp"
#include "tessera/stereo/matcher.hpp"
#include "tessera/stereo/pairwise_dsm.hpp"
#include "tessera/stereo/rectify.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

constexpr int kLabelGround = 2, kLabelBuilding = 6, kLabelWater = 9, kLabelRoad = 11;

// One synthetic AOI for the tests of this binary: two images with their true
// RPCs, rectified and matched. ctest runs each test in a process of its own,
// so the AOI is made once per build of this binary and kept in the build
// tree (test_output/pairwise_dsm), under a lock for tests run in parallel;
// a marker holding the binary's size and time says it is complete and current.
struct MatchedAoi {
  fs::path dir, aoi, rect, disparity;
  RectifiedPair pair;
};


// Rectifies images a and b of the AOI in aoi_dir into rect and matches them
// (SGM over the RPC bounds of each tile: the SIFT matches' ranges miss tall
// roofs, measured here: 5806 roof cells against 10215) into disparity.
void rectify_and_match(const fs::path& aoi_dir, const std::string& a, const std::string& b, const fs::path& rect,
                       const fs::path& disparity_path) {
  std::ifstream in(aoi_dir / "aoi.json");
  const nlohmann::json aoi = nlohmann::json::parse(in);
  const fs::path pa = aoi_dir / "images" / (a + ".tif"), pb = aoi_dir / "images" / (b + ".tif");
  auto ref_pixels = raster::GdalSource::open(pa);
  auto sec_pixels = raster::GdalSource::open(pb);
  const StereoImage ref{ref_pixels.get(), geometry::read_rpc(pa), a};
  const StereoImage sec{sec_pixels.get(), geometry::read_rpc(pb), b};
  RectifyOptions ro;
  ro.height_min = aoi["height_range_m"][0];
  ro.height_max = aoi["height_range_m"][1];
  ro.stream.threads = 2;
  const RectifySummary rs = rectify_pair(ref, sec, ro, rect);
  auto left = raster::GdalSource::open(rect / "ref_rect.tif");
  auto right = raster::GdalSource::open(rect / "sec_rect.tif");
  ChipInfo di;
  di.width = left->info().width;
  di.height = left->info().height;
  di.type = PixelType::F32;
  fs::path chip_path = disparity_path;
  auto disparity = ChipFile::create(chip_path.replace_extension(".chip"), di);
  MatcherOptions mo;
  mo.dmin = static_cast<int>(std::floor(rs.plan.disparity_min));
  mo.dmax = static_cast<int>(std::ceil(rs.plan.disparity_max));
  PlanRangeOptions pro;
  pro.source = RangeSource::Rpc;
  mo.ranges = plan_disparity_ranges(rs.plan, pro);
  StreamOptions mso;
  mso.threads = 2;
  match_rasters(*left, *right, *disparity, nullptr, mo, mso);
  raster::export_geotiff(*disparity, disparity_path);
}

SyntheticAoiOptions aoi_options(const fs::path& dir, int images) {
  SyntheticAoiOptions so;
  so.out_dir = dir;
  so.size = 700;
  so.images = images;
  so.seed = 3;
  so.inject_bias = false;
  so.stream.threads = 2;
  return so;
}


const MatchedAoi& matched_aoi() {
  static const MatchedAoi* made = [] {
    auto* m = new MatchedAoi;
    m->dir = fs::path(TESSERA_BINARY_DIR) / "test_output" / "pairwise_dsm";
    m->aoi = m->dir / "aoi";
    m->rect = m->dir / "rect";
    m->disparity = m->dir / "disparity.tif";
    testing::cached_dir(m->dir, [m] {
      write_synthetic_aoi(aoi_options(m->aoi, 2));
      rectify_and_match(m->aoi, "synth_01", "synth_02", m->rect, m->disparity);
    });
    m->pair = read_rectified_pair(m->rect);
    return m;
  }();
  return *made;
}

// Whether both images see the truth's surface point at (easting, northing):
// the point, projected into each image, is what that pixel's ray meets first
// (within 0.3 m plus a cell and a half, the DSM's own resolution).
std::vector<bool> seen_by_both(const MatchedAoi& m, const geometry::Dsm& truth, const std::vector<Eigen::Vector3d>& points) {
  const geometry::UtmProjection utm(truth.zone);
  std::vector<double> xs[2], ys[2];
  std::vector<std::size_t> inside;
  for (std::size_t c = 0; c < points.size(); ++c) {
    const Eigen::Vector2d ll = utm.to_geodetic(points[c].x(), points[c].y());
    Eigen::Vector2d p[2];
    bool in = true;
    for (int k = 0; k < 2; ++k) {
      const PairImage& img = k == 0 ? m.pair.reference : m.pair.secondary;
      p[k] = img.rpc.project(ll.x(), ll.y(), points[c].z());
      in = in && p[k].x() >= 0 && p[k].y() >= 0 && p[k].x() <= double(img.width - 1) && p[k].y() <= double(img.height - 1);
    }
    if (!in) continue;
    for (int k = 0; k < 2; ++k) xs[k].push_back(p[k].x()), ys[k].push_back(p[k].y());
    inside.push_back(c);
  }
  std::vector<geometry::RayHit> hits[2];
  for (int k = 0; k < 2; ++k) {
    hits[k].resize(inside.size());
    geometry::raycast_many(k == 0 ? m.pair.reference.rpc : m.pair.secondary.rpc, truth, xs[k], ys[k], hits[k]);
  }
  std::vector<bool> seen(points.size(), false);
  for (std::size_t n = 0; n < inside.size(); ++n) {
    const Eigen::Vector3d& pt = points[inside[n]];
    bool both = true;
    for (int k = 0; k < 2; ++k)
      both = both && hits[k][n].ok() &&
             std::hypot(hits[k][n].easting - pt.x(), hits[k][n].northing - pt.y(), hits[k][n].h - pt.z()) <
                 0.3 + 1.5 * truth.dx;
    seen[inside[n]] = both;
  }
  return seen;
}

TEST(PairwiseDsm, MatchesTheTruthOverRoofsAndGround) {
  // The DSM as a user gets it: on the pair's own grid (the reference's ground
  // sample), water masked by the truth's labels, holes under 64 cells filled.
  const MatchedAoi& m = matched_aoi();
  PairwiseDsmOptions o;
  o.stream.threads = 2;
  auto labels_source = raster::GdalSource::open(m.aoi / "truth" / "labels.tif");
  o.mask = labels_source.get();
  o.mask_grid = geometry::read_dsm_grid(m.aoi / "truth" / "labels.tif");
  o.mask_values = {kLabelWater};
  o.fill_holes_cells = 64;
  const fs::path out = m.dir / "dsm.tif", counts = m.dir / "counts.tif";
  const PairwiseDsmSummary s = write_pairwise_dsm(m.pair, m.disparity, out, counts, o);
  std::printf("%s\n", s.brief().c_str());
  ASSERT_TRUE(fs::exists(out) && fs::exists(counts) && fs::exists(m.dir / "dsm.json"));
  const geometry::DsmGrid grid = geometry::read_dsm_grid(out);
  EXPECT_TRUE(grid.same_as(default_pair_grid(m.pair, 0)));
  EXPECT_EQ(grid.dx, reference_gsd(m.pair));
  EXPECT_LT(std::abs(std::remainder(grid.e0 - 0.5 * grid.dx, grid.dx)), 1e-6);  // cell edges on multiples of the cell

  const geometry::Dsm truth = geometry::read_dsm(m.aoi / "truth" / "dsm.tif");
  const geometry::DsmGrid truth_grid = geometry::read_dsm_grid(m.aoi / "truth" / "dsm.tif");
  const Image<std::uint8_t> labels = raster::read_image<std::uint8_t>(m.aoi / "truth" / "labels.tif");
  const Image<float> dsm = raster::read_image<float>(out);
  const Image<std::uint16_t> count = raster::read_image<std::uint16_t>(counts);
  i64 counted = 0, water_points = 0;
  // Every other cell, against the truth cell under its centre.
  std::vector<Eigen::Vector3d> points;
  std::vector<std::pair<i64, i64>> cells, truth_cells;
  for (i64 j = 0; j < dsm.height(); ++j)
    for (i64 i = 0; i < dsm.width(); ++i) {
      if (count(i, j) > 0) {
        EXPECT_TRUE(std::isfinite(dsm(i, j)));
      }
      counted += count(i, j);
      const Eigen::Vector2d t = truth_grid.cell_of(grid.easting(double(i)), grid.northing(double(j)));
      const i64 ti = std::lround(t.x()), tj = std::lround(t.y());
      if (!truth_grid.extent().contains(ti, tj)) continue;
      if (labels(ti, tj) == kLabelWater) {
        water_points += count(i, j);
        continue;
      }
      if (i % 2 || j % 2) continue;
      points.emplace_back(grid.easting(double(i)), grid.northing(double(j)), truth.heights(ti, tj));
      cells.emplace_back(i, j);
      truth_cells.emplace_back(ti, tj);
    }
  EXPECT_EQ(counted, s.points);
  EXPECT_LT(water_points, s.dropped_mask / 20);  // the mask's cells are not the DSM's: a few points at the shore
  const std::vector<bool> seen = seen_by_both(m, truth, points);
  std::vector<double> roof, ground;
  i64 seen_cells = 0, seen_valid = 0;
  for (std::size_t c = 0; c < cells.size(); ++c) {
    if (!seen[c]) continue;
    ++seen_cells;
    const float h = dsm(cells[c].first, cells[c].second);
    if (!std::isfinite(h)) continue;
    ++seen_valid;
    const double dh = std::abs(double(h) - points[c].z());
    const int label = labels(truth_cells[c].first, truth_cells[c].second);
    if (label == kLabelBuilding) roof.push_back(dh);
    if (label == kLabelGround || label == kLabelRoad) ground.push_back(dh);
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  ASSERT_GT(roof.size(), 500u);
  ASSERT_GT(ground.size(), 2000u);
  const double completeness = double(seen_valid) / double(seen_cells);
  std::printf("against truth: roofs median |dh| %.3f m over %zu cells, ground %.3f m over %zu cells; completeness "
              "%.1f %% of %lld cells both images see\n",
              median(roof), roof.size(), median(ground), ground.size(), 100 * completeness,
              static_cast<long long>(seen_cells));
  EXPECT_LE(median(roof), 0.5);
  EXPECT_LE(median(ground), 0.5);
  EXPECT_GE(completeness, 0.85);
  // The summary adds up and says why points went.
  EXPECT_EQ(s.points + s.dropped_residual + s.dropped_height + s.dropped_mask + s.outside_or_failed, s.disparities);
  EXPECT_GT(s.dropped_mask, 0);
  EXPECT_GT(s.filled_cells, 0);
  EXPECT_NEAR(s.residual_threshold_px, std::max(0.1, s.residual_median_px + 5 * s.residual_nmad_px), 1e-12);
}


// The DSM of a tile size and thread count, as a float image.
Image<float> dsm_with(const MatchedAoi& m, i64 tile, int threads, i64 fill, PairwiseDsmSummary* summary = nullptr) {
  PairwiseDsmOptions o;
  o.stream.tile_width = o.stream.tile_height = tile;
  o.stream.threads = threads;
  o.fill_holes_cells = fill;
  const fs::path out = m.dir / ("dsm-" + std::to_string(tile) + "-" + std::to_string(threads) + ".tif");
  const PairwiseDsmSummary s = write_pairwise_dsm(m.pair, m.disparity, out, {}, o);
  if (summary) *summary = s;
  return raster::read_image<float>(out);
}

bool same_bits(const Image<float>& a, const Image<float>& b) {
  return a.width() == b.width() && a.height() == b.height() &&
         std::memcmp(a.data(), b.data(), static_cast<std::size_t>(a.rect().area()) * sizeof(float)) == 0;
}

TEST(PairwiseDsm, TheSameForEveryTileSizeAndThreadCount) {
  const MatchedAoi& m = matched_aoi();
  PairwiseDsmSummary big, small;
  const Image<float> a = dsm_with(m, 500, 2, 0, &big);
  const Image<float> b = dsm_with(m, 96, 1, 0, &small);
  const Image<float> c = dsm_with(m, 173, 2, 0);
  EXPECT_TRUE(same_bits(a, b));
  EXPECT_TRUE(same_bits(a, c));
  EXPECT_EQ(big.points, small.points);
  EXPECT_EQ(big.dropped_height, small.dropped_height);
  EXPECT_GT(small.dsm_stream.tiles, big.dsm_stream.tiles);
  // Hole filling too (its tiles read a halo of max_cells + 1 cells).
  EXPECT_TRUE(same_bits(dsm_with(m, 500, 2, 40), dsm_with(m, 64, 1, 40)));
}

TEST(PairwiseDsm, NoSeamsAtTileBorders) {
  // Height steps between horizontal and vertical neighbours across the
  // borders of 64-cell tiles, against the steps inside the tiles: the same
  // distribution (medians and 90th percentiles within 15 %).
  const MatchedAoi& m = matched_aoi();
  const i64 tile = 64;
  const Image<float> d = dsm_with(m, tile, 2, 0);
  std::vector<double> across, within;
  for (i64 j = 0; j + 1 < d.height(); ++j)
    for (i64 i = 0; i + 1 < d.width(); ++i) {
      const float h = d(i, j);
      for (const auto& [ni, nj, border] : {std::tuple{i + 1, j, (i + 1) % tile == 0}, std::tuple{i, j + 1, (j + 1) % tile == 0}}) {
        const float g = d(ni, nj);
        if (!std::isfinite(h) || !std::isfinite(g)) continue;
        (border ? across : within).push_back(std::abs(double(g) - double(h)));
      }
    }
  auto quantile = [](std::vector<double> v, double q) {
    const auto k = static_cast<std::ptrdiff_t>(q * double(v.size() - 1));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return v[static_cast<std::size_t>(k)];
  };
  ASSERT_GT(across.size(), 5000u);
  const double ma = quantile(across, 0.5), mw = quantile(within, 0.5), pa = quantile(across, 0.9), pw = quantile(within, 0.9);
  std::printf("height steps: across tile borders median %.3f m, p90 %.3f m (%zu); within median %.3f m, p90 %.3f m\n", ma,
              pa, across.size(), mw, pw);
  EXPECT_NEAR(ma / mw, 1.0, 0.15);
  EXPECT_NEAR(pa / pw, 1.0, 0.15);
}

// Four images, four pairs (two close in time, two across seasons), each
// pair's DSM on the truth's grid with water masked, fused by the median:
// made once per build (cached), for the tests below.
const std::vector<std::pair<std::string, std::string>> kFusionPairs{
    {"synth_01", "synth_02"}, {"synth_03", "synth_04"}, {"synth_01", "synth_03"}, {"synth_02", "synth_04"}};

const fs::path& fused_aoi() {
  static const fs::path dir = [] {
    const fs::path d = fs::path(TESSERA_BINARY_DIR) / "test_output" / "pairwise_dsm_fusion";
    testing::cached_dir(d, [&d] {
      write_synthetic_aoi(aoi_options(d / "aoi", 4));
      auto labels_source = raster::GdalSource::open(d / "aoi" / "truth" / "labels.tif");
      PairwiseDsmOptions o;
      o.grid = geometry::read_dsm_grid(d / "aoi" / "truth" / "dsm.tif");
      o.mask = labels_source.get();
      o.mask_grid = o.grid;
      o.mask_values = {kLabelWater};
      o.stream.threads = 2;
      std::vector<fs::path> dsms;
      for (std::size_t k = 0; k < kFusionPairs.size(); ++k) {
        const std::string n = std::to_string(k);
        rectify_and_match(d / "aoi", kFusionPairs[k].first, kFusionPairs[k].second, d / ("rect" + n), d / ("disparity" + n + ".tif"));
        dsms.push_back(d / ("dsm" + n + ".tif"));
        write_pairwise_dsm(read_rectified_pair(d / ("rect" + n)), d / ("disparity" + n + ".tif"), dsms.back(), {}, o);
      }
      FuseOptions fo;
      fo.stream.threads = 2;
      const FuseSummary f = write_fused_dsm(dsms, d / "fused.tif", {}, {}, fo);
      std::printf("%s\n", f.brief().c_str());
    });
    return d;
  }();
  return dir;
}

TEST(PairwiseDsm, FusionOfFourImagesBeatsTheBestPair) {
  const fs::path& dir = fused_aoi();
  const auto& pairs = kFusionPairs;
  const fs::path truth_path = dir / "aoi" / "truth" / "dsm.tif", labels_path = dir / "aoi" / "truth" / "labels.tif";
  std::vector<fs::path> dsms;
  for (std::size_t k = 0; k < pairs.size(); ++k) dsms.push_back(dir / ("dsm" + std::to_string(k) + ".tif"));
  EXPECT_TRUE(geometry::read_dsm_grid(dir / "fused.tif").same_as(geometry::read_dsm_grid(truth_path)));
  const Image<float> truth = raster::read_image<float>(truth_path);
  const Image<std::uint8_t> labels = raster::read_image<std::uint8_t>(labels_path);
  // The AOI: the middle of the scene's grid (the scene is 1.3 times the AOI).
  const i64 w = truth.width(), h = truth.height();
  const Image<float> fused = raster::read_image<float>(dir / "fused.tif");
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  // Over the AOI (the middle of the scene's grid: the scene is 1.3 times the
  // AOI) less water: completeness, and |dh| where the DSM has a height.
  auto completeness = [&](const Image<float>& d) {
    i64 cells = 0, valid = 0;
    for (i64 j = h * 3 / 20; j < h * 17 / 20; ++j)
      for (i64 i = w * 3 / 20; i < w * 17 / 20; ++i)
        if (labels(i, j) != kLabelWater) ++cells, valid += std::isfinite(d(i, j));
    return double(valid) / double(cells);
  };
  const double fused_completeness = completeness(fused);
  double best_completeness = 0;
  for (std::size_t k = 0; k < dsms.size(); ++k) {
    const Image<float> d = raster::read_image<float>(dsms[k]);
    // Accuracy on the cells both DSMs have: the fused heights are the
    // better ones there, for every pair.
    std::vector<double> pair_err, fused_err;
    for (i64 j = h * 3 / 20; j < h * 17 / 20; ++j)
      for (i64 i = w * 3 / 20; i < w * 17 / 20; ++i)
        if (labels(i, j) != kLabelWater && std::isfinite(d(i, j)) && std::isfinite(fused(i, j))) {
          pair_err.push_back(std::abs(double(d(i, j)) - truth(i, j)));
          fused_err.push_back(std::abs(double(fused(i, j)) - truth(i, j)));
        }
    const double c = completeness(d);
    std::printf("pair %s-%s: completeness %.1f %%; on its %zu cells median |dh| %.3f m, fused %.3f m\n",
                pairs[k].first.c_str(), pairs[k].second.c_str(), 100 * c, pair_err.size(), median(pair_err),
                median(fused_err));
    EXPECT_LT(median(fused_err), median(pair_err)) << pairs[k].first << "-" << pairs[k].second;
    best_completeness = std::max(best_completeness, c);
  }
  std::printf("fused: completeness %.1f %%\n", 100 * fused_completeness);
  EXPECT_GT(fused_completeness, best_completeness + 0.1);
}

TEST(PairwiseDsm, LidarShiftRecoveredByAlignment) {
  // The generator's LiDAR is the true DSM shifted by truth.json's
  // lidar_shift_m, with noise and gaps. Against the true DSM the search must
  // find that shift to a centimetre; against the fused stereo DSM to 0.1 m in
  // x and y and 0.05 m in z (the targets). The fused DSM errs next to
  // buildings and trees (shadows, occlusions): over all cells those errors
  // pull the shift 0.12 m east, which the refinement on the LiDAR's roofs
  // removes (align.hpp); it must have decided here.
  const fs::path& dir = fused_aoi();
  std::ifstream in(dir / "aoi" / "truth" / "truth.json");
  const nlohmann::json truth = nlohmann::json::parse(in);
  const double dx = truth["lidar_shift_m"]["dx"], dy = truth["lidar_shift_m"]["dy"], dz = truth["lidar_shift_m"]["dz"];
  AlignOptions o;
  o.stream.threads = 2;
  const AlignSummary exact = write_aligned_lidar(dir / "aoi" / "lidar.tif", dir / "aoi" / "truth" / "dsm.tif", dir / "aligned_truth.tif", o);
  std::printf("against the true DSM: %s\n", exact.brief().c_str());
  EXPECT_NEAR(exact.dx, dx, 0.01);
  EXPECT_NEAR(exact.dy, dy, 0.01);
  EXPECT_NEAR(exact.dz, dz, 0.01);
  EXPECT_LT(exact.after.median_abs_m, 0.05);  // the LiDAR's noise (0.05 m sigma)
  const AlignSummary fused = write_aligned_lidar(dir / "aoi" / "lidar.tif", dir / "fused.tif", dir / "aligned.tif", o);
  std::printf("against the fused DSM: %s\n", fused.brief().c_str());
  EXPECT_EQ(fused.cells, "buildings");
  EXPECT_GT(fused.building_samples, 10000);
  EXPECT_NEAR(fused.dx, dx, 0.1);
  EXPECT_NEAR(fused.dy, dy, 0.1);
  EXPECT_NEAR(fused.dz, dz, 0.05);
  EXPECT_LT(fused.after.median_abs_m, fused.before.median_abs_m / 4);
  EXPECT_GT(fused.after.within_1m, 0.9);
  // The aligned LiDAR on the fused grid is the true DSM again (where the
  // LiDAR has data and the truth is smooth: median over all cells).
  const Image<float> aligned = raster::read_image<float>(dir / "aligned_truth.tif");
  const Image<float> true_dsm = raster::read_image<float>(dir / "aoi" / "truth" / "dsm.tif");
  std::vector<double> err;
  for (i64 k = 0; k < aligned.rect().area(); ++k)
    if (std::isfinite(aligned.data()[k])) err.push_back(std::abs(double(aligned.data()[k]) - true_dsm.data()[k]));
  std::nth_element(err.begin(), err.begin() + static_cast<std::ptrdiff_t>(err.size() / 2), err.end());
  EXPECT_LT(err[err.size() / 2], 0.06);
  EXPECT_TRUE(fs::exists(dir / "aligned.json"));
}

TEST(PairwiseDsm, RealPleiadesPairGivesASeamlessDsm) {
  // The real pair (no truth): rectified over 2100-2500 m, matched, its DSM on
  // the pair's own grid in tiles of 128 cells and in one tile: the same bits
  // (no seams by construction), height steps across tile borders like those
  // within tiles, most of the overlap covered, and a hillshade quicklook.
  testing::TempDir dir("dsm-pleiades");
  auto a = raster::GdalSource::open(testing::pleiades(1));
  auto b = raster::GdalSource::open(testing::pleiades(2));
  RectifyOptions ro;
  ro.height_min = 2100;
  ro.height_max = 2500;
  ro.stream.threads = 2;
  const RectifySummary rs = rectify_pair({a.get(), geometry::read_rpc(testing::pleiades(1)), "img_01"},
                                         {b.get(), geometry::read_rpc(testing::pleiades(2)), "img_02"}, ro, dir / "rect");
  auto left = raster::GdalSource::open(dir / "rect" / "ref_rect.tif");
  auto right = raster::GdalSource::open(dir / "rect" / "sec_rect.tif");
  ChipInfo di;
  di.width = left->info().width;
  di.height = left->info().height;
  di.type = PixelType::F32;
  auto disparity = ChipFile::create(dir / "disparity.chip", di);
  MatcherOptions mo;
  mo.dmin = static_cast<int>(std::floor(rs.plan.disparity_min));
  mo.dmax = static_cast<int>(std::ceil(rs.plan.disparity_max));
  mo.ranges = plan_disparity_ranges(rs.plan, PlanRangeOptions{});
  StreamOptions mso;
  mso.threads = 2;
  match_rasters(*left, *right, *disparity, nullptr, mo, mso);
  raster::export_geotiff(*disparity, dir / "disparity.tif");
  const RectifiedPair pair = read_rectified_pair(dir / "rect");

  PairwiseDsmOptions o;
  o.stream.threads = 2;
  o.stream.tile_width = o.stream.tile_height = 128;
  const PairwiseDsmSummary s = write_pairwise_dsm(pair, dir / "disparity.tif", dir / "dsm.tif", {}, o);
  std::printf("%s\n", s.brief().c_str());
  std::printf("residuals: median %.3f px, NMAD %.4f px, p95 %.3f px (the pair's RPCs disagree by %.2f px in rows)\n",
              s.residual_median_px, s.residual_nmad_px, s.residual_p95_px, rs.evaluation.mean_dy);
  o.stream.tile_width = o.stream.tile_height = 4096;
  write_pairwise_dsm(pair, dir / "disparity.tif", dir / "dsm_one_tile.tif", {}, o);
  const Image<float> d = raster::read_image<float>(dir / "dsm.tif"), whole = raster::read_image<float>(dir / "dsm_one_tile.tif");
  ASSERT_EQ(d.width(), whole.width());
  EXPECT_EQ(std::memcmp(d.data(), whole.data(), sizeof(float) * static_cast<std::size_t>(d.rect().area())), 0);
  // Heights on the volcano's road: inside the rectification's range.
  EXPECT_GT(s.height_min, 2100);
  EXPECT_LT(s.height_max, 2500);
  EXPECT_GT(s.points, s.disparities * 99 / 100);
  // Coverage of the overlap: the cells inside the hull of the valid cells'
  // rows (first to last valid cell of each row).
  i64 inside = 0, valid = 0;
  for (i64 y = 0; y < d.height(); ++y) {
    i64 first = -1, last = -1;
    for (i64 x = 0; x < d.width(); ++x)
      if (std::isfinite(d(x, y))) last = x, first = first < 0 ? x : first;
    if (first < 0) continue;
    inside += last - first + 1;
    for (i64 x = first; x <= last; ++x) valid += std::isfinite(d(x, y));
  }
  const double coverage = double(valid) / double(inside);
  std::printf("coverage of the overlap: %.1f %%\n", 100 * coverage);
  EXPECT_GT(coverage, 0.78);  // measured 80.9 % (SGM's holes; no filling here)
  // Seams: steps across the 128-cell tile borders against steps within.
  std::vector<double> across, within;
  for (i64 y = 0; y + 1 < d.height(); ++y)
    for (i64 x = 0; x + 1 < d.width(); ++x)
      if (std::isfinite(d(x, y)) && std::isfinite(d(x + 1, y)))
        ((x + 1) % 128 == 0 ? across : within).push_back(std::abs(double(d(x + 1, y)) - d(x, y)));
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  EXPECT_NEAR(median(across) / median(within), 1.0, 0.15);
  auto shaded = raster::GdalSource::open(dir / "dsm.tif");
  write_hillshade_png(*shaded, s.grid.dx, s.grid.dy, dir / "hillshade.png", o.stream);
  EXPECT_GT(fs::file_size(dir / "hillshade.png"), 10000u);
}

// The vertices of a binary PLY written by write_pairwise_dsm (read here from
// the header's own description), sorted.
std::vector<dsm_steps::ExportedPoint> read_ply(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::size_t count = 0;
  std::getline(in, line);
  EXPECT_EQ(line, "ply");
  while (std::getline(in, line) && line != "end_header")
    if (line.rfind("element vertex ", 0) == 0) count = std::stoull(line.substr(15));
  std::vector<dsm_steps::ExportedPoint> v(count);
  in.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(count * sizeof(dsm_steps::ExportedPoint)));
  EXPECT_EQ(static_cast<std::size_t>(in.gcount()), count * sizeof(dsm_steps::ExportedPoint));
  EXPECT_EQ(in.peek(), std::ifstream::traits_type::eof());
  std::sort(v.begin(), v.end(), [](const auto& a, const auto& b) {
    return std::tie(a.easting, a.northing, a.h) < std::tie(b.easting, b.northing, b.h);
  });
  return v;
}

TEST(PairwiseDsm, ExportsTheKeptPointsAsPly) {
  const MatchedAoi& m = matched_aoi();
  PairwiseDsmOptions o;
  o.stream.threads = 2;
  o.points_ply = m.dir / "points500.ply";
  const PairwiseDsmSummary s = write_pairwise_dsm(m.pair, m.disparity, m.dir / "dsm-ply500.tif", {}, o);
  o.stream.tile_width = o.stream.tile_height = 96;
  o.points_ply = m.dir / "points96.ply";
  write_pairwise_dsm(m.pair, m.disparity, m.dir / "dsm-ply96.tif", {}, o);
  const auto a = read_ply(m.dir / "points500.ply"), b = read_ply(m.dir / "points96.ply");
  ASSERT_EQ(a.size(), static_cast<std::size_t>(s.points));
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(a[0])), 0);  // the same points, whatever the tiles
  // Every point lies in the DSM's grid at an allowed height.
  for (const auto& p : a) {
    const Eigen::Vector2d c = s.grid.cell_of(p.easting, p.northing);
    ASSERT_TRUE(s.grid.extent().contains(std::lround(c.x()), std::lround(c.y())));
    ASSERT_GE(p.h, m.pair.height_min);
    ASSERT_LE(p.h, m.pair.height_max);
    ASSERT_LE(p.residual_px, s.residual_threshold_px);
  }
  for (const auto& e : fs::directory_iterator(m.dir)) EXPECT_EQ(e.path().filename().string().find(".points-"), std::string::npos);
}

TEST(PairwiseDsm, ExactCorrespondencesTriangulateOntoTheTrueSurface) {
  // The chain without the matcher: for rectified reference pixels, the
  // truth's own correspondence (the ray through the reference map onto the
  // true DSM, projected into the secondary, through its inverse map) gives
  // an exact disparity; dsm_steps::triangulate_pixel must put that pixel's
  // point back on the ray's hit. Also measured: SGM's disparities against
  // the exact ones (the matcher's bias, reported).
  const MatchedAoi& m = matched_aoi();
  const geometry::Dsm truth = geometry::read_dsm(m.aoi / "truth" / "dsm.tif");
  const Image<float> rmx = raster::read_image<float>(m.pair.ref_map(), 0), rmy = raster::read_image<float>(m.pair.ref_map(), 1);
  const Image<float> smx = raster::read_image<float>(m.pair.sec_map(), 0), smy = raster::read_image<float>(m.pair.sec_map(), 1);
  const Image<float> six = raster::read_image<float>(m.pair.sec_invmap(), 0), siy = raster::read_image<float>(m.pair.sec_invmap(), 1);
  const Image<float> sgm = raster::read_image<float>(m.disparity);
  std::vector<double> xs, ys;
  std::vector<std::pair<i64, i64>> pixels;
  for (i64 y = 8; y < rmx.height() - 8; y += 7)
    for (i64 x = 8; x < rmx.width() - 8; x += 7)
      if (std::isfinite(rmx(x, y))) xs.push_back(rmx(x, y)), ys.push_back(rmy(x, y)), pixels.emplace_back(x, y);
  std::vector<geometry::RayHit> hits(xs.size());
  geometry::raycast_many(m.pair.reference.rpc, truth, xs, ys, hits);
  PairwiseDsmOptions o;
  const dsm_steps::PairGeometry geo =
      dsm_steps::pair_geometry(m.pair, geometry::read_dsm_grid(m.aoi / "truth" / "dsm.tif"), ValueRange{}, o);
  std::vector<double> err3d, dy, sgm_minus_exact_e, sgm_minus_exact;
  for (std::size_t k = 0; k < hits.size(); ++k) {
    if (!hits[k].ok()) continue;
    const auto [x, y] = pixels[k];
    const Eigen::Vector2d q = m.pair.secondary.rpc.project(hits[k].lon, hits[k].lat, hits[k].h);
    const auto r = raster::sample_map_bilinear(six.cview(), siy.cview(), q.x(), q.y());
    if (!std::isfinite(r[0])) continue;
    const double d_exact = r[0] - double(x);
    dy.push_back(r[1] - double(y));
    dsm_steps::GroundPoint pt;
    if (!dsm_steps::triangulate_pixel(geo, x, y, static_cast<float>(d_exact), rmx.cview(), rmy.cview(), smx.cview(),
                                      smy.cview(), pt))
      continue;
    err3d.push_back(std::hypot(pt.easting - hits[k].easting, pt.northing - hits[k].northing, pt.h - hits[k].h));
    if (std::isfinite(sgm(x, y))) sgm_minus_exact.push_back(double(sgm(x, y)) - d_exact);
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  std::vector<double> abs_dy;
  for (const double v : dy) abs_dy.push_back(std::abs(v));
  ASSERT_GT(err3d.size(), 5000u);
  std::printf("exact correspondences: %zu pixels, median 3D error %.4f m; rectified rows |q_y - p_y| median %.4f px; "
              "SGM - exact disparity: median %.3f px over %zu pixels\n",
              err3d.size(), median(err3d), median(abs_dy), median(sgm_minus_exact), sgm_minus_exact.size());
  EXPECT_LT(median(err3d), 0.02);
  EXPECT_LT(median(abs_dy), 0.05);
}

TEST(PairwiseDsm, CellStatistics) {
  std::vector<float> odd{3, 1, 2}, even{4, 1, 3, 2}, none;
  EXPECT_EQ(dsm_steps::cell_value(odd, CellStatistic::Median), 2.0f);
  EXPECT_EQ(dsm_steps::cell_value(even, CellStatistic::Median), 2.5f);
  EXPECT_EQ(dsm_steps::cell_value(even, CellStatistic::Max), 4.0f);
  EXPECT_TRUE(std::isnan(dsm_steps::cell_value(none, CellStatistic::Median)));
  EXPECT_EQ(parse_cell_statistic("max"), CellStatistic::Max);
  EXPECT_THROW(parse_cell_statistic("mean"), InputError);
}

using testing::input_error;

TEST(PairwiseDsm, BadInputIsAnInputErrorNamingIt) {
  const MatchedAoi& m = matched_aoi();
  // A disparity of another frame.
  const fs::path wrong = m.dir / "wrong.tif";
  Image<float> small(100, 80);
  std::fill_n(small.data(), small.rect().area(), 1.0f);
  raster::export_geotiff(small, wrong);
  const std::string e = input_error([&] { write_pairwise_dsm(m.pair, wrong, m.dir / "x.tif", {}, PairwiseDsmOptions{}); });
  EXPECT_NE(e.find("wrong.tif: the disparity is 100 x 80 pixels but the rectified frame"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(m.dir / "x.tif"));
  PairwiseDsmOptions o;
  o.height_margin_m = -1;
  EXPECT_NE(input_error([&] { o.validate(); }).find("height_margin_m = -1"), std::string::npos);
  o = {};
  o.fill_holes_cells = -3;
  EXPECT_NE(input_error([&] { o.validate(); }).find("fill_holes_cells = -3"), std::string::npos);
  o = {};
  auto labels = raster::GdalSource::open(m.aoi / "truth" / "labels.tif");
  o.mask = labels.get();
  EXPECT_NE(input_error([&] { o.validate(); }).find("needs mask_grid"), std::string::npos);
  o.mask_grid = geometry::read_dsm_grid(m.aoi / "truth" / "labels.tif");
  o.mask_grid->zone.number += 1;
  EXPECT_NE(input_error([&] { write_pairwise_dsm(m.pair, m.disparity, m.dir / "y.tif", {}, o); }).find("UTM zone"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(m.dir / "y.tif"));
}

}  // namespace
}  // namespace tessera::stereo
