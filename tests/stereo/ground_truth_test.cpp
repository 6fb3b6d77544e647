// write_ground_truth() on a synthetic AOI (two images, true RPCs), checked
// against the exact correspondence the renderer recorded (truth/points_<id>.tif)
// and against exact per-pixel ray casting (geometry::raycast, Exact method):
// from the true DSM, from the noisy, shifted LiDAR once aligned; the same
// bits for every tile size; bad inputs named.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <vector>

#include "cached_dir.hpp"
#include "input_error.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/geometry/raycast.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/xy_map.hpp"
#include "tessera/stereo/align.hpp"
#include "tessera/stereo/dataset.hpp"
#include "tessera/stereo/dataset_eval.hpp"
#include "tessera/stereo/disparity_scores.hpp"
#include "tessera/stereo/exact_truth.hpp"
#include "tessera/stereo/ground_truth.hpp"
#include "tessera/stereo/matcher.hpp"
#include "tessera/stereo/rectify.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"
#include "tessera/stereo/tie_points.hpp"
#include "tessera/stereo/truth_masks.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

constexpr int kLabelBuilding = 6;



// The AOI of this binary: two images with their true RPCs, rectified; the
// LiDAR aligned to the true DSM (the alignment's own path: tessera align).
struct TruthAoi {
  fs::path dir, aoi, rect, aligned;
  nlohmann::json truth;
};

const TruthAoi& truth_aoi() {
  static const TruthAoi* made = [] {
    auto* t = new TruthAoi;
    t->dir = fs::path(TESSERA_BINARY_DIR) / "test_output" / "ground_truth";
    t->aoi = t->dir / "aoi";
    t->rect = t->dir / "rect";
    t->aligned = t->dir / "aligned_lidar.tif";
    testing::cached_dir(t->dir, [t] {
      SyntheticAoiOptions so;
      so.out_dir = t->aoi;
      so.size = 600;
      so.images = 2;
      so.seed = 5;
      so.inject_bias = false;
      so.stream.threads = 2;
      write_synthetic_aoi(so);
      std::ifstream in(t->aoi / "aoi.json");
      const nlohmann::json aoi = nlohmann::json::parse(in);
      const fs::path pa = t->aoi / "images" / "synth_01.tif", pb = t->aoi / "images" / "synth_02.tif";
      auto a = raster::GdalSource::open(pa);
      auto b = raster::GdalSource::open(pb);
      RectifyOptions ro;
      ro.height_min = aoi["height_range_m"][0];
      ro.height_max = aoi["height_range_m"][1];
      ro.stream.threads = 2;
      rectify_pair({a.get(), geometry::read_rpc(pa), pa.string()}, {b.get(), geometry::read_rpc(pb), pb.string()}, ro,
                   t->rect);
      AlignOptions ao;
      ao.stream.threads = 2;
      write_aligned_lidar(t->aoi / "lidar.tif", t->aoi / "truth" / "dsm.tif", t->aligned, ao);
    });
    std::ifstream in(t->aoi / "truth" / "truth.json");
    t->truth = nlohmann::json::parse(in);
    return t;
  }();
  return *made;
}

geometry::RpcModel true_rpc(const nlohmann::json& truth, int image) {
  Metadata md;
  for (const auto& [k, v] : truth["images"][image]["true_rpc"].items()) md.emplace_back(k, v.get<std::string>());
  return geometry::rpc_from_metadata(md, "truth.json");
}

// A 3-band points raster (E, N, h) in memory.
struct Points {
  Image<double> e, n, h;
  explicit Points(const fs::path& path)
      : e(raster::read_image<double>(path, 0)), n(raster::read_image<double>(path, 1)), h(raster::read_image<double>(path, 2)) {}
  // Bilinear at (x, y) where the four pixels lie on one smooth surface (their
  // heights within 0.1 m of each other); false elsewhere (edges, walls).
  bool at(double x, double y, Eigen::Vector3d& p) const {
    const double fx = std::floor(x), fy = std::floor(y);
    const auto ix = static_cast<i64>(fx), iy = static_cast<i64>(fy);
    if (ix < 0 || iy < 0 || ix + 1 >= e.width() || iy + 1 >= e.height()) return false;
    double lo = 1e30, hi = -1e30;
    p.setZero();
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) {
        const double w = (i ? x - fx : 1 - (x - fx)) * (j ? y - fy : 1 - (y - fy));
        const double z = h(ix + i, iy + j);
        if (std::isnan(z)) return false;
        lo = std::min(lo, z), hi = std::max(hi, z);
        p += w * Eigen::Vector3d(e(ix + i, iy + j), n(ix + i, iy + j), z);
      }
    return hi - lo < 0.1;
  }
};

// |D_b - D_exact| against the renderer's exact correspondences
// (exact_truth.hpp), with the roofs from the truth labels.
ExactTruthComparison compare_with_exact(const TruthAoi& t, const fs::path& disp_ref_path) {
  ExactTruthOptions o;
  o.labels = t.aoi / "truth" / "labels.tif";
  return compare_with_exact_truth(read_rectified_pair(t.rect), disp_ref_path, t.aoi / "truth" / "points_synth_01.tif",
                                  t.aoi / "truth" / "points_synth_02.tif", true_rpc(t.truth, 1),
                                  t.truth["utm_epsg"].get<int>(), o);
}

GroundTruthOptions options(i64 tile) {
  GroundTruthOptions o;
  o.stream.threads = 2;
  o.stream.tile_width = o.stream.tile_height = tile;
  return o;
}

void print(const char* what, const GroundTruthSummary& s, const ExactTruthComparison& c) {
  std::printf("%s: %s\n", what, s.brief().c_str());
  std::printf("  vs exact: %lld exact non-occluded pixels, %lld with D_b; median |err| %.4f px, p95 %.4f, "
              "roofs mean %.4f (%zu px), within 1 px %.2f%% (holes as errors), chord error %.1e m\n",
              static_cast<long long>(c.exact), static_cast<long long>(c.with_truth), c.median_abs_px, c.p95_abs_px,
              c.roofs_mean_abs_px, static_cast<std::size_t>(c.roofs), 100.0 * c.share_within_one(),
              std::max(s.ref.max_chord_error_m, s.sec.max_chord_error_m));
}

TEST(GroundTruth, FromTheTrueDsmItIsTheExactCorrespondence) {
  const TruthAoi& t = truth_aoi();
  const fs::path out = t.dir / "from_true_dsm";
  const GroundTruthSummary s = write_ground_truth(read_rectified_pair(t.rect), t.aoi / "truth" / "dsm.tif", out, options(500));
  const ExactTruthComparison c = compare_with_exact(t, out / "disp_ref.tif");
  print("true DSM", s, c);
  // Where the exact correspondence is seen by both images the truth is it
  // (to the RPC fit and the bisection); holes only at surface edges.
  EXPECT_LT(c.median_abs_px, 0.001);
  EXPECT_LT(c.p95_abs_px, 0.01);
  EXPECT_GT(c.share_within_one(), 0.995);
  EXPECT_LT(std::max(s.ref.max_chord_error_m, s.sec.max_chord_error_m), 0.001);
  // The LRRL check removes what one view sees and the other does not: this
  // pair's parallax (about 2.4 px per metre of height) hides a lot behind 30 m buildings.
  EXPECT_GT(s.lrrl_ref.removed_fraction(), 0.05);
  EXPECT_LT(s.lrrl_ref.removed_fraction(), 0.3);
}

// The targets: from the noisy (5 cm), shifted LiDAR with water gaps,
// once aligned (to the true DSM here; tessera align's own path), against the
// exact correspondence.
TEST(GroundTruth, FromTheAlignedLidarItMeetsTheTargets) {
  const TruthAoi& t = truth_aoi();
  const fs::path out = t.dir / "from_lidar";
  const GroundTruthSummary s = write_ground_truth(read_rectified_pair(t.rect), t.aligned, out, options(500));
  const ExactTruthComparison c = compare_with_exact(t, out / "disp_ref.tif");
  print("aligned LiDAR", s, c);
  EXPECT_LT(c.median_abs_px, 0.1);
  EXPECT_LT(c.roofs_mean_abs_px, 0.2);
  EXPECT_GT(c.roofs, 10000);
  EXPECT_GT(c.share_within_one(), 0.95);
  EXPECT_GT(s.lidar_cells_filled, 0);  // the water gaps

  // The same truth in tiles of 128: the same bits in every raster.
  const fs::path small = t.dir / "from_lidar_128";
  write_ground_truth(read_rectified_pair(t.rect), t.aligned, small, options(128));
  for (const char* f : {"disp_ref.tif", "disp_sec.tif", "dy_ref.tif", "dy_sec.tif", "lrrl_ref.tif", "lrrl_sec.tif"}) {
    const Image<float> a = raster::read_image<float>(out / f), b = raster::read_image<float>(small / f);
    ASSERT_EQ(a.width(), b.width());
    i64 differ = 0;
    for (i64 y = 0; y < a.height(); ++y)
      for (i64 x = 0; x < a.width(); ++x)
        if (!(a(x, y) == b(x, y) || (std::isnan(a(x, y)) && std::isnan(b(x, y))))) ++differ;
    EXPECT_EQ(differ, 0) << f;
  }

  // The built-in exact check (tessera truth --check-exact) on the same LiDAR.
  GroundTruthOptions checked = options(500);
  checked.exact_check_rays = 5000;
  const GroundTruthSummary e = write_ground_truth(read_rectified_pair(t.rect), t.aligned, t.dir / "checked", checked);
  std::printf("exact check: %lld rays, %lld both, max |dD| %.2e px, mean %.2e, %lld only fast, %lld only exact; "
              "exact %.0f rays/s against fast %.0f\n",
              static_cast<long long>(e.exact_check.rays), static_cast<long long>(e.exact_check.both),
              e.exact_check.max_abs_difference_px, e.exact_check.mean_abs_difference_px,
              static_cast<long long>(e.exact_check.only_fast), static_cast<long long>(e.exact_check.only_exact),
              e.exact_check.exact_rays_per_second, e.rays_per_second());
  EXPECT_GT(e.exact_check.rays, 3000);  // the block's pixels that map onto the image
  EXPECT_GT(e.exact_check.both, 3000);
  EXPECT_LT(e.exact_check.max_abs_difference_px, 0.01);
  EXPECT_LE(e.exact_check.only_fast + e.exact_check.only_exact, 5);

  // The summary on disk says what the call returned.
  std::ifstream in(out / "truth.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["reference"]["lrrl"]["kept"].get<i64>(), s.lrrl_ref.kept);
  EXPECT_EQ(j["lrrl_codes"]["kept"].get<int>(), 2);
}

// The fast method (one direction, before the LRRL check) against exact
// per-pixel ray casting (geometry::raycast, Exact: the RPC localized every few
// metres of height on every ray) on the same gap-filled LiDAR: every 5th
// pixel of every 5th row.
TEST(GroundTruth, AgreesWithExactRayCasting) {
  const TruthAoi& t = truth_aoi();
  const RectifiedPair pair = read_rectified_pair(t.rect);
  geometry::Dsm lidar = geometry::read_dsm(t.aligned);
  geometry::fill_gaps(lidar, GroundTruthOptions{}.gaps);
  const auto [h_min, h_max] = lidar.height_range();
  const geometry::DsmGrid grid = geometry::read_dsm_grid(t.aligned);
  const geometry::UtmProjection utm(lidar.zone);
  const auto ref_map = raster::GdalSource::open(pair.ref_map()), sec_inv = raster::GdalSource::open(pair.sec_invmap());
  std::vector<Image<float>> filled_band;
  filled_band.push_back(lidar.heights.clone());
  ImageRaster<float> filled(std::move(filled_band));
  ImageRaster<float> raw(pair.width, pair.height, 1), dy(pair.width, pair.height, 1);
  const Stopwatch fast_time;
  const TruthDirectionSummary s = truth_disparity(*ref_map, pair.reference.rpc, pair.reference.width, pair.reference.height,
                                                  filled, grid, pair.secondary.rpc, *sec_inv, true, h_min - 1, h_max + 1,
                                                  raw, dy, options(500).stream);
  const double fast_seconds = fast_time.seconds();
  const Image<float>& d = raw.band(0);
  const Image<float> mx = raster::read_image<float>(pair.ref_map(), 0), my = raster::read_image<float>(pair.ref_map(), 1);
  const Image<float> ix = raster::read_image<float>(pair.sec_invmap(), 0), iy = raster::read_image<float>(pair.sec_invmap(), 1);
  std::vector<double> px, py;
  std::vector<i64> rx, ry;
  for (i64 y = 0; y < d.height(); y += 5)
    for (i64 x = 0; x < d.width(); x += 5)
      if (std::isfinite(mx(x, y)) && mx(x, y) >= 0 && my(x, y) >= 0 && mx(x, y) <= 599 && my(x, y) <= 599) {
        px.push_back(mx(x, y)), py.push_back(my(x, y)), rx.push_back(x), ry.push_back(y);
      }
  std::vector<geometry::RayHit> hits(px.size());
  geometry::RaycastOptions ro;
  ro.method = geometry::RaycastMethod::Exact;
  const Stopwatch exact_time;
  geometry::raycast_many(pair.reference.rpc, lidar, px, py, hits, ro);
  const double exact_seconds = exact_time.seconds();
  double worst = 0;
  i64 both = 0, only_fast = 0, only_exact = 0;
  for (std::size_t k = 0; k < hits.size(); ++k) {
    const double fast = d(rx[k], ry[k]);
    double exact = NAN;
    if (hits[k].ok()) {
      const Eigen::Vector2d q_image = pair.secondary.rpc.project(hits[k].lon, hits[k].lat, hits[k].h);
      const auto q = raster::sample_map_bilinear(ix.cview(), iy.cview(), q_image.x(), q_image.y());
      exact = q[0] - static_cast<double>(rx[k]);
    }
    if (std::getenv("DBG") && (std::isfinite(fast) != std::isfinite(exact) || std::abs(fast - exact) > 0.01))
      std::printf("DBG p (%lld, %lld) map (%.2f, %.2f) fast %.3f exact %.3f status %s h %.3f\n", (long long)rx[k], (long long)ry[k], px[k], py[k], fast, exact, to_string(hits[k].status), hits[k].h);
    if (std::isfinite(fast) && std::isfinite(exact)) {
      ++both;
      worst = std::max(worst, std::abs(fast - exact));
    } else if (std::isfinite(fast)) {
      ++only_fast;
    } else if (std::isfinite(exact)) {
      ++only_exact;
    }
  }
  std::printf("fast: %lld rays in %.2f s (%.0f rays/s, 2 threads); exact ray casting: %zu rays in %.2f s (%.0f rays/s); "
              "%lld both, worst |dD| %.2e px; %lld only fast, %lld only exact\n",
              static_cast<long long>(s.pixels), fast_seconds, static_cast<double>(s.pixels) / fast_seconds, hits.size(),
              exact_seconds, static_cast<double>(hits.size()) / exact_seconds, static_cast<long long>(both), worst,
              static_cast<long long>(only_fast), static_cast<long long>(only_exact));
  EXPECT_GT(both, 10000);
  EXPECT_LT(worst, 0.01);
  // They differ only where a ray grazes an edge within the methods' tolerances (a few per thousand).
  EXPECT_LT(static_cast<double>(only_fast + only_exact), 0.005 * static_cast<double>(both));
}

// Intersection over union of "building" in a view: the mask against the
// truth labels at the exact surface point each pixel saw (the renderer's
// points at the pixel's unrectified position, nearest pixel).
struct Iou {
  i64 both = 0, either = 0;
  double value() const { return either ? static_cast<double>(both) / static_cast<double>(either) : 0.0; }
};

Iou view_iou(const TruthAoi& t, const fs::path& mask_path, const fs::path& points_path, const Image<float>* mx,
             const Image<float>* my) {
  const Image<float> mask = raster::read_image<float>(mask_path);
  const Points points(points_path);
  const geometry::DsmGrid grid = geometry::read_dsm_grid(t.aoi / "truth" / "labels.tif");
  const Image<float> labels = raster::read_image<float>(t.aoi / "truth" / "labels.tif");
  Iou iou;
  for (i64 y = 0; y < mask.height(); ++y)
    for (i64 x = 0; x < mask.width(); ++x) {
      const double u = mx ? (*mx)(x, y) : static_cast<double>(x), v = my ? (*my)(x, y) : static_cast<double>(y);
      const i64 pu = std::lround(u), pv = std::lround(v);
      if (!(u >= 0 && v >= 0) || !points.e.rect().contains(pu, pv) || std::isnan(points.e(pu, pv))) continue;
      const Eigen::Vector2d cell = grid.cell_of(points.e(pu, pv), points.n(pu, pv));
      const i64 ci = std::lround(cell.x()), cj = std::lround(cell.y());
      if (!labels.rect().contains(ci, cj)) continue;
      const bool truth = labels(ci, cj) == kLabelBuilding, said = mask(x, y) == 255;
      iou.both += truth && said;
      iou.either += truth || said;
    }
  return iou;
}

TEST(GroundTruth, BuildingMasksInEveryViewMatchTheLabels) {
  const TruthAoi& t = truth_aoi();
  const RectifiedPair pair = read_rectified_pair(t.rect);
  const Image<float> mx = raster::read_image<float>(pair.ref_map(), 0), my = raster::read_image<float>(pair.ref_map(), 1);
  MaskOptions o;
  o.stream = options(500).stream;
  const fs::path out = t.dir / "masks";
  const MaskSummary s = write_masks(pair, t.aligned, out, o);
  std::printf("%s\n", s.brief().c_str());
  const Iou rect = view_iou(t, out / "mask_ref.tif", t.aoi / "truth" / "points_synth_01.tif", &mx, &my);
  const Iou image = view_iou(t, out / "mask_ref_image.tif", t.aoi / "truth" / "points_synth_01.tif", nullptr, nullptr);
  const Iou sec_image = view_iou(t, out / "mask_sec_image.tif", t.aoi / "truth" / "points_synth_02.tif", nullptr, nullptr);
  std::printf("building IoU against the labels: rectified reference %.3f, reference image %.3f, secondary image %.3f\n",
              rect.value(), image.value(), sec_image.value());
  // The target in the rectified reference; the unrectified views
  // alike within a point. (The labels themselves, given as the user mask,
  // reach 0.93: what remains is the half-pixel jitter of both discretizations
  // along the footprints' edges.)
  EXPECT_GE(rect.value(), 0.9);
  EXPECT_GE(image.value(), 0.89);
  EXPECT_GE(sec_image.value(), 0.88);
  EXPECT_GT(s.ref_buildings, 20000);

  // A user mask replaces the classification: the labels' buildings on the LiDAR's grid.
  const geometry::DsmGrid grid = geometry::read_dsm_grid(t.aligned);
  const Image<float> labels = raster::read_image<float>(t.aoi / "truth" / "labels.tif");
  Image<std::uint8_t> user(grid.width, grid.height);
  for (i64 y = 0; y < grid.height; ++y)
    for (i64 x = 0; x < grid.width; ++x) user(x, y) = labels(x, y) == kLabelBuilding ? 1 : 0;
  raster::GeoTiffOptions tiff;
  tiff.metadata = grid.metadata();
  raster::export_geotiff(user.cview(), t.dir / "user_mask.tif", tiff);
  o.user_mask = t.dir / "user_mask.tif";
  const MaskSummary u = write_masks(pair, t.aligned, t.dir / "masks_user", o);
  const Iou user_rect = view_iou(t, t.dir / "masks_user" / "mask_ref.tif", t.aoi / "truth" / "points_synth_01.tif", &mx, &my);
  std::printf("with the labels as the user mask: rectified reference IoU %.3f\n", user_rect.value());
  EXPECT_TRUE(u.user_mask);
  EXPECT_GT(user_rect.value(), rect.value());
  EXPECT_GE(user_rect.value(), 0.92);

  // A user mask on another grid is refused, naming it.
  o.user_mask = t.aoi / "truth" / "points_synth_01.tif";
  EXPECT_THROW(write_masks(pair, t.aligned, t.dir / "masks_bad", o), InputError);
}

// The truth stage's one pass (write_truth_and_masks: the rectified views'
// masks from the ground truth's own rays, in tiles of 128) writes the files of
// write_ground_truth and write_masks (tiles of 500), bit for bit, and the
// same counts; options that bridge the LiDAR differently are refused.
TEST(GroundTruth, TruthAndMasksInOnePassAreTheSeparateOnes) {
  const TruthAoi& t = truth_aoi();
  const RectifiedPair pair = read_rectified_pair(t.rect);
  const fs::path apart = t.dir / "apart", together = t.dir / "together";
  MaskOptions mo;
  mo.stream = options(500).stream;
  const GroundTruthSummary truth = write_ground_truth(pair, t.aligned, apart, options(500));
  const MaskSummary masks = write_masks(pair, t.aligned, apart, mo);
  mo.stream = options(128).stream;
  const TruthAndMasks both = write_truth_and_masks(pair, t.aligned, together, options(128), mo);
  for (const char* f : {"disp_ref.tif", "disp_sec.tif", "dy_ref.tif", "dy_sec.tif", "lrrl_ref.tif", "lrrl_sec.tif",
                        "mask_ref.tif", "mask_sec.tif", "mask_ref_image.tif", "mask_sec_image.tif", "building_mask.tif"}) {
    const Image<float> a = raster::read_image<float>(apart / f), b = raster::read_image<float>(together / f);
    ASSERT_EQ(a.width(), b.width()) << f;
    ASSERT_EQ(a.height(), b.height()) << f;
    i64 differ = 0;
    for (i64 y = 0; y < a.height(); ++y)
      for (i64 x = 0; x < a.width(); ++x)
        if (!(a(x, y) == b(x, y) || (std::isnan(a(x, y)) && std::isnan(b(x, y))))) ++differ;
    EXPECT_EQ(differ, 0) << f;
  }
  EXPECT_EQ(both.truth.lrrl_ref.kept, truth.lrrl_ref.kept);
  EXPECT_EQ(both.truth.sec.truths, truth.sec.truths);
  for (const auto& [a, b] : {std::pair{both.masks.ref_pixels, masks.ref_pixels}, {both.masks.ref_buildings, masks.ref_buildings},
                             {both.masks.sec_pixels, masks.sec_pixels}, {both.masks.sec_buildings, masks.sec_buildings},
                             {both.masks.ref_image_buildings, masks.ref_image_buildings},
                             {both.masks.sec_image_buildings, masks.sec_image_buildings},
                             {both.masks.lidar_buildings, masks.lidar_buildings}})
    EXPECT_EQ(a, b);
  EXPECT_GT(masks.ref_buildings, 20000);
  mo.height_margin_m = 3;
  EXPECT_NE(testing::input_error([&] { write_truth_and_masks(pair, t.aligned, t.dir / "unlike", options(500), mo); })
                .find("bridge the LiDAR alike"),
            std::string::npos);
}

// The benchmark's purpose, on one pair: our SGM and OpenCV's StereoSGBM
// scored against the ground truth (holes as errors), overall and on the
// buildings the masks mark.
TEST(GroundTruth, MatchersScoredAgainstTheTruth) {
  const TruthAoi& t = truth_aoi();
  const fs::path gt = t.dir / "scored_truth";
  write_ground_truth(read_rectified_pair(t.rect), t.aligned, gt, options(500));
  MaskOptions mo;
  mo.stream = options(500).stream;
  write_masks(read_rectified_pair(t.rect), t.aligned, gt, mo);
  auto left = raster::GdalSource::open(t.rect / "ref_rect.tif");
  auto right = raster::GdalSource::open(t.rect / "sec_rect.tif");
  auto truth = raster::GdalSource::open(gt / "disp_ref.tif");
  auto mask = raster::GdalSource::open(gt / "mask_ref.tif");
  PlanRangeOptions pro;
  pro.source = RangeSource::Rpc;  // the SIFT ranges miss this pair's tall roofs
  const DisparityRangeGrid ranges = read_plan_disparity_ranges(t.rect / "tiles.json", pro);
  DisparityEvaluation scores[2];
  for (const MatcherAlgo algo : {MatcherAlgo::Sgm, MatcherAlgo::OpenCvSgbm}) {
    ImageRaster<float> disparity(left->info().width, left->info().height, 1);
    MatcherOptions m;
    m.algo = algo;
    m.dmin = -80, m.dmax = 80;
    m.ranges = ranges;
    StreamOptions so;
    so.threads = 2;
    match_rasters(*left, *right, disparity, nullptr, m, so);
    DisparityEvalOptions eo;
    eo.stream.threads = 2;
    const DisparityEvaluation e = evaluate_disparity(disparity, *truth, mask.get(), eo);
    scores[algo == MatcherAlgo::Sgm ? 0 : 1] = e;
    std::printf("%-12s all: bad-1 %.3f bad-2 %.3f density %.3f MAE %.3f px over %lld px; buildings: bad-1 %.3f "
                "bad-2 %.3f density %.3f MAE %.3f over %lld px\n",
                matcher_algo_name(algo).c_str(), e.all.bad(1), e.all.bad(2), e.all.density(), e.all.mae(),
                static_cast<long long>(e.all.evaluated), e.buildings.bad(1), e.buildings.bad(2),
                e.buildings.density(), e.buildings.mae(), static_cast<long long>(e.buildings.evaluated));
  }
  const DisparityEvaluation& sgm = scores[0];
  EXPECT_GT(sgm.all.evaluated, 200000);
  EXPECT_GT(sgm.buildings.evaluated, 20000);
  // This pair's parallax is wide (2.4 px per metre of height, disparities
  // over 140 px): today our SGM keeps 76% of the truth's pixels (holes count
  // as errors; 60% before the left-right check on integers and the median),
  // with a mean error of 0.73 px where it answers; OpenCV's
  // StereoSGBM keeps fewer and errs more. The bounds hold today's figures
  // with a margin; a matcher that loses its way fails them.
  EXPECT_LT(sgm.all.bad(2), 0.5);
  EXPECT_GT(sgm.all.density(), 0.5);
  EXPECT_LT(sgm.all.mae(), 0.8);
  EXPECT_LT(sgm.all.bad(2), scores[1].all.bad(2));
}

// A PFM read by hand: "Pf", width height, scale (negative: little endian),
// rows bottom to top.
Image<float> read_pfm(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string magic;
  i64 w = 0, h = 0;
  double scale = 0;
  in >> magic >> w >> h >> scale;
  in.get();  // the single whitespace after the scale
  EXPECT_EQ(magic, "Pf");
  EXPECT_LT(scale, 0);
  Image<float> img(w, h);
  for (i64 y = h - 1; y >= 0; --y) in.read(reinterpret_cast<char*>(&img(0, y)), static_cast<std::streamsize>(4 * w));
  EXPECT_TRUE(in.good());
  return img;
}

// tessera export's layout, read back as a user would: PFMs and PNGs parsed
// by other code than the writer's, the conventions checked against the
// files they describe.
TEST(GroundTruth, DatasetExportHoldsWhatItsReadmeSays) {
  const TruthAoi& t = truth_aoi();
  const RectifiedPair pair = read_rectified_pair(t.rect);
  const fs::path gt = t.dir / "dataset_truth";
  write_ground_truth(pair, t.aligned, gt, options(500));
  MaskOptions mo;
  mo.stream = options(500).stream;
  write_masks(pair, t.aligned, gt, mo);
  const fs::path out = t.dir / "dataset";
  DatasetOptions o;
  o.kitti_png = true;
  const DatasetSummary s = export_dataset({{t.rect, gt}}, out, o);
  ASSERT_EQ(s.pair_ids.size(), 1u);
  const std::string id = s.pair_ids[0];
  EXPECT_EQ(id, "synth_01_synth_02");
  const fs::path dir = out / id;

  // The disparities: GeoTIFF, PFM and KITTI PNG hold the same values.
  const Image<float> tif = raster::read_image<float>(dir / "disp_ref.tif");
  const Image<float> pfm = read_pfm(dir / "disp_ref.pfm");
  std::ifstream meta_in(dir / "meta.json");
  const nlohmann::json meta = nlohmann::json::parse(meta_in);
  const double offset = meta["kitti_offset_px"];
  const cv::Mat kitti = cv::imread((dir / "disp_ref_kitti.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(kitti.type(), CV_16UC1);
  ASSERT_EQ(pfm.width(), tif.width());
  i64 valid = 0;
  for (i64 y = 0; y < tif.height(); ++y)
    for (i64 x = 0; x < tif.width(); ++x) {
      const float a = tif(x, y), b = pfm(x, y);
      ASSERT_TRUE((std::isnan(a) && std::isnan(b)) || a == b) << x << ", " << y;
      const std::uint16_t k = kitti.at<std::uint16_t>(static_cast<int>(y), static_cast<int>(x));
      ASSERT_EQ(k == 0, std::isnan(a)) << x << ", " << y;
      if (k) {
        ASSERT_NEAR(k / 256.0 + offset, a, 0.5 / 256 + 1e-6);
        ++valid;
      }
    }
  EXPECT_GT(valid, 200000);

  // The convention on the files: reference pixel (x, y) matches secondary
  // pixel (x + D_b, y), whose own D_m agrees (the LRRL check kept both).
  const Image<float> dm = raster::read_image<float>(dir / "disp_sec.tif");
  i64 agree = 0, checked = 0;
  for (i64 y = 0; y < tif.height(); y += 3)
    for (i64 x = 0; x < tif.width(); x += 3) {
      if (!std::isfinite(tif(x, y))) continue;
      const i64 sx = std::lround(static_cast<double>(x) + tif(x, y));
      if (sx < 0 || sx >= dm.width()) continue;
      ++checked;
      agree += std::isfinite(dm(sx, y)) && std::abs(dm(sx, y) - tif(x, y)) <= 1.0;
    }
  EXPECT_GT(checked, 10000);
  // Each direction was checked against the other's raw values, so a kept
  // D_m whose own counterpart failed is gone: a few in ten thousand.
  EXPECT_GT(static_cast<double>(agree), 0.998 * static_cast<double>(checked));

  // Masks: PNG, 0 or 255, the same as the truth folder's.
  const cv::Mat mask = cv::imread((dir / "mask_ref.png").string(), cv::IMREAD_UNCHANGED);
  const Image<float> mask_tif = raster::read_image<float>(gt / "mask_ref.tif");
  ASSERT_EQ(mask.type(), CV_8UC1);
  for (i64 y = 0; y < mask_tif.height(); ++y)
    for (i64 x = 0; x < mask_tif.width(); ++x)
      ASSERT_EQ(mask.at<std::uint8_t>(static_cast<int>(y), static_cast<int>(x)), mask_tif(x, y));

  // Chips at the images' bit depth; maps copied.
  const auto chip = raster::GdalSource::open(dir / "ref.tif");
  EXPECT_EQ(chip->info().type, PixelType::U16);
  EXPECT_TRUE(fs::exists(dir / "sec_invmap.tif"));

  // meta.json against the AOI's truth: the dates' difference, the sun.
  const double days = meta["time_difference_days"];
  const double truth_days = std::abs(t.truth["images"][1]["day"].get<double>() - t.truth["images"][0]["day"].get<double>());
  EXPECT_NEAR(days, truth_days, 0.01);  // the IMD's first line time against the schedule's centre time
  EXPECT_NEAR(meta["reference"]["sun_elevation_deg"].get<double>(), t.truth["images"][0]["sun_elevation_deg"].get<double>(), 1e-6);
  EXPECT_EQ(meta["reference"]["angles_from"], "imd");
  EXPECT_GT(meta["intersection_angle_deg"].get<double>(), 5.0);
  EXPECT_EQ(meta["files"]["mask_ref"], "mask_ref.png");

  // The tables: one row per pair, the same numbers.
  std::ifstream csv(out / "pairs.csv");
  std::string header, row, extra;
  std::getline(csv, header);
  std::getline(csv, row);
  EXPECT_FALSE(std::getline(csv, extra));
  EXPECT_EQ(header.rfind("id,reference,secondary,", 0), 0u);
  EXPECT_EQ(row.rfind(id + ",synth_01,synth_02,", 0), 0u);
  std::ifstream pairs_in(out / "pairs.json");
  EXPECT_EQ(nlohmann::json::parse(pairs_in).size(), 1u);
  std::ifstream readme(out / "README.md");
  std::stringstream text;
  text << readme.rdbuf();
  EXPECT_NE(text.str().find("D = x_sec - x_ref"), std::string::npos);

  // tessera eval on it: our SGM, and a submission that is the truth itself
  // stored in Middlebury's sign (x_ref - x_sec) as PFM.
  const fs::path submission = t.dir / "submission_truth";
  fs::create_directories(submission);
  {
    std::ofstream f(submission / (id + ".pfm"), std::ios::binary);
    f << "Pf\n" << tif.width() << " " << tif.height() << "\n-1.0\n";
    for (i64 y = tif.height() - 1; y >= 0; --y)
      for (i64 x = 0; x < tif.width(); ++x) {
        const float v = -tif(x, y);
        f.write(reinterpret_cast<const char*>(&v), 4);
      }
  }
  DatasetEvalOptions eo;
  eo.matchers = {"sgm"};
  eo.submissions = {{"truth", submission, -1.0}};
  eo.stream.threads = 2;
  const DatasetEvalSummary e = evaluate_dataset(out, t.dir / "eval", eo);
  const nlohmann::json& rows = e.report["per_pair"];
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0]["matcher"], "sgm");
  EXPECT_EQ(rows[1]["matcher"], "truth");
  EXPECT_EQ(rows[1]["all"]["bad1"].get<double>(), 0.0);
  EXPECT_EQ(rows[1]["all"]["density"].get<double>(), 1.0);
  EXPECT_LT(rows[0]["rectification_error_px"]["mean"].get<double>(), 0.1);  // the rectification's, beside
  const std::string bin = rows[0]["bin"];
  EXPECT_EQ(bin, "<25");  // synth_01 and synth_02 are a close pair
  const double sgm_bad1 = rows[0]["all"]["bad1"];
  EXPECT_GT(sgm_bad1, 0.0);
  EXPECT_LT(sgm_bad1, 0.6);
  EXPECT_EQ(e.report["by_time_difference"]["sgm"][bin]["pairs"].get<int>(), 1);
  EXPECT_NEAR(e.report["by_time_difference"]["sgm"][bin]["all"]["bad1"].get<double>(), sgm_bad1, 1e-12);
  std::ifstream svg(t.dir / "eval" / "figure10.svg");
  std::stringstream svg_text;
  svg_text << svg.rdbuf();
  EXPECT_NE(svg_text.str().find("<rect"), std::string::npos);
  EXPECT_TRUE(fs::exists(t.dir / "eval" / "eval.csv"));
}

// Tie points from the renderer's exact correspondences (what a perfect
// annotator would click: unrectified reference pixels seen by both images
// and their exact positions in the secondary), written as a CSV and read back:
// the truth from the aligned LiDAR agrees with them as with the exact truth.
TEST(GroundTruth, AgreesWithTiePoints) {
  const TruthAoi& t = truth_aoi();
  const RectifiedPair pair = read_rectified_pair(t.rect);
  const fs::path gt = t.dir / "tie_truth";
  write_ground_truth(pair, t.aligned, gt, options(500));
  const Points ref_points(t.aoi / "truth" / "points_synth_01.tif"), sec_points(t.aoi / "truth" / "points_synth_02.tif");
  const geometry::RpcModel sec_rpc = true_rpc(t.truth, 1);
  const geometry::UtmProjection utm(geometry::read_dsm_grid(t.aligned).zone);
  const fs::path csv = t.dir / "tie_points.csv";
  {
    std::ofstream f(csv);
    f << "x_ref,y_ref,x_sec,y_sec\n# exact correspondences\n";
    f.precision(10);
    for (i64 y = 20; y < 580; y += 23)
      for (i64 x = 20; x < 580; x += 23) {
        Eigen::Vector3d p, seen;
        if (!ref_points.at(static_cast<double>(x), static_cast<double>(y), p)) continue;
        const Eigen::Vector2d ll = utm.to_geodetic(p.x(), p.y());
        const Eigen::Vector2d q = sec_rpc.project(ll.x(), ll.y(), p.z());
        if (!sec_points.at(q.x(), q.y(), seen) || (seen - p).norm() > 0.1) continue;  // occluded in the secondary
        f << x << "," << y << "," << q.x() << "," << q.y() << "\n";
      }
  }
  const std::vector<TiePoint> points = read_tie_points(csv);
  const TiePointCheck c = check_tie_points(pair, gt / "disp_ref.tif", points);
  std::printf("tie points: %lld read, %zu compared (%lld without truth, %lld outside): mean %.3f px, median %.3f, "
              "p90 %.3f, max %.3f; mean |dy| %.3f px\n",
              static_cast<long long>(c.points), c.errors.size(), static_cast<long long>(c.without_truth),
              static_cast<long long>(c.outside), c.mean, c.median, c.p90, c.max, c.mean_abs_dy);
  EXPECT_GT(points.size(), 300u);
  EXPECT_GT(c.errors.size(), 0.9 * static_cast<double>(points.size()));
  EXPECT_LT(c.median, 0.1);
  EXPECT_LT(c.mean, 0.2);
  EXPECT_LT(c.mean_abs_dy, 0.05);
  i64 counted = 0;
  for (const i64 h : c.histogram) counted += h;
  EXPECT_EQ(counted, static_cast<i64>(c.errors.size()));

  // Malformed files are named with the line.
  std::ofstream(t.dir / "bad_points.csv") << "x_ref,y_ref,x_sec,y_sec\n1,2,3,4\n1,2,3\n";
  EXPECT_NE(testing::input_error([&] { read_tie_points(t.dir / "bad_points.csv"); }).find("line 3"), std::string::npos);
  std::ofstream(t.dir / "empty_points.csv") << "# nothing\n";
  EXPECT_NE(testing::input_error([&] { read_tie_points(t.dir / "empty_points.csv"); }).find("holds no point"),
            std::string::npos);
}

TEST(GroundTruth, BadInputsAreNamed) {
  const TruthAoi& t = truth_aoi();
  const RectifiedPair pair = read_rectified_pair(t.rect);
  // An image is not a DSM on a UTM grid.
  const fs::path image = t.aoi / "images" / "synth_01.tif";
  const std::string e = testing::input_error([&] { write_ground_truth(pair, image, t.dir / "bad", options(500)); });
  EXPECT_NE(e.find(image.string()), std::string::npos) << e;
  // A LiDAR without any valid cell.
  const fs::path empty = t.dir / "empty_lidar.tif";
  {
    const geometry::DsmGrid grid = geometry::read_dsm_grid(t.aligned);
    Image<float> nan_heights(grid.width, grid.height, std::numeric_limits<float>::quiet_NaN());
    raster::GeoTiffOptions tiff;
    tiff.metadata = grid.metadata();
    raster::export_geotiff(nan_heights.cview(), empty, tiff);
  }
  EXPECT_NE(testing::input_error([&] { write_ground_truth(pair, empty, t.dir / "bad", options(500)); })
                .find("has no valid cell"),
            std::string::npos);
  GroundTruthOptions o = options(500);
  o.lrrl_threshold_px = 0;
  EXPECT_EQ(testing::input_error([&] { o.validate(); }),
            "ground truth option lrrl_threshold_px = 0: must lie in (0, 100] px");
}

}  // namespace
}  // namespace tessera::stereo
