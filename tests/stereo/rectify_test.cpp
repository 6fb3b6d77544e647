// Tile-to-chip rectification (stereo/rectify.hpp):
//  * a synthetic pair: two jittered pushbroom cameras (geometry/synth) with
//    RPCs fitted to them, imaging a flat textured ground; the RPC-based row
//    error of the paper must be sub-tenth-pixel, the maps continuous across
//    seams, the inverse maps consistent with the forward maps, the result
//    nearly independent of the tile size, and untextured tiles flagged as
//    RPC-only fallbacks;
//  * the real Pleiades pair (tests/data/pleiades-reunion-pair): the rows
//    of SIFT matches between the rectified chips agree to sub-pixel.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include <ogr_spatialref.h>

#include "temp_dir.hpp"
#include "test_data.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/geometry/rpc_fit.hpp"
#include "tessera/geometry/synth/pushbroom_camera.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/xy_map.hpp"
#include "tessera/stereo/rectify.hpp"
#include "tessera/stereo/rectified_pair.hpp"
#include "../../stereo/rectify/src/vertical_consistency.hpp"

namespace tessera::stereo {
namespace {

namespace synth = geometry::synth;
using Eigen::Vector2d;

constexpr double kGround = 50;  // flat ground height (m)
const synth::Geodetic kTarget{55.5, -21.1, kGround};

// Smooth multi-scale texture on the ground, a function of metres east/north.
double hash01(std::int64_t i, std::int64_t j, std::uint64_t salt) {
  std::uint64_t h = static_cast<std::uint64_t>(i) * 0x9E3779B97F4A7C15ULL ^ (static_cast<std::uint64_t>(j) + salt) * 0xC2B2AE3D27D4EB4FULL;
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ULL;
  h ^= h >> 29;
  return double(h >> 11) / double(1ULL << 53);
}
double value_noise(double x, double y, double scale, std::uint64_t salt) {
  const double u = x / scale, v = y / scale;
  const double fu = std::floor(u), fv = std::floor(v);
  const double a = u - fu, b = v - fv;
  const auto i = static_cast<std::int64_t>(fu), j = static_cast<std::int64_t>(fv);
  const double s = a * a * (3 - 2 * a), t = b * b * (3 - 2 * b);
  return (1 - s) * (1 - t) * hash01(i, j, salt) + s * (1 - t) * hash01(i + 1, j, salt) +
         (1 - s) * t * hash01(i, j + 1, salt) + s * t * hash01(i + 1, j + 1, salt);
}
double ground_texture(double east, double north, bool blank) {
  if (blank) return 400.0;  // an untextured scene: no SIFT anywhere
  return 200 + 300 * value_noise(east, north, 0.9, 1) + 250 * value_noise(east, north, 2.5, 2) +
         200 * value_noise(east, north, 7, 3);
}

struct SyntheticView {
  std::unique_ptr<synth::PushbroomCamera> camera;
  geometry::RpcModel rpc;
  double fit_check_rms = 0;
  std::unique_ptr<ImageRaster<float>> pixels;
};

SyntheticView make_view(double off_nadir, double azimuth, i64 size, std::uint64_t jitter_seed, bool blank) {
  SyntheticView v;
  synth::PushbroomOptions o;
  o.target = kTarget;
  o.off_nadir_deg = off_nadir;
  o.satellite_azimuth_deg = azimuth;
  o.width = o.height = size;
  o.jitter = synth::default_jitter(jitter_seed);
  v.camera = std::make_unique<synth::PushbroomCamera>(o);
  const auto& cam = *v.camera;
  const auto fit = synth::fit_camera_rpc(cam, kGround - 60, kGround + 60);
  v.rpc = fit.rpc;
  v.fit_check_rms = fit.summary.check_rms_px;
  // Render the flat ground: each pixel's ray meets it at kGround. The ground
  // position is exact on a grid every 8 pixels and bilinear in between (the
  // camera is smooth at that scale: the error is far below a millimetre).
  const geometry::LocalFrame frame(kTarget.lon_deg, kTarget.lat_deg, kGround);
  constexpr i64 step = 8;
  const i64 nodes = size / step + 2;
  std::vector<Eigen::Vector2d> grid(static_cast<std::size_t>(nodes * nodes));
  for (i64 j = 0; j < nodes; ++j)
    for (i64 i = 0; i < nodes; ++i) {
      const synth::Geodetic g = cam.localize(double(i * step), double(j * step), kGround);
      grid[static_cast<std::size_t>(j * nodes + i)] = frame.to_enu(g.lon_deg, g.lat_deg, kGround).head<2>();
    }
  v.pixels = std::make_unique<ImageRaster<float>>(size, size, 1);
  auto& img = v.pixels->band(0);
  for (i64 y = 0; y < size; ++y)
    for (i64 x = 0; x < size; ++x) {
      const i64 i = x / step, j = y / step;
      const double a = double(x - i * step) / step, b = double(y - j * step) / step;
      auto at = [&](i64 ii, i64 jj) { return grid[static_cast<std::size_t>(jj * nodes + ii)]; };
      const Eigen::Vector2d en = (1 - a) * (1 - b) * at(i, j) + a * (1 - b) * at(i + 1, j) +
                                 (1 - a) * b * at(i, j + 1) + a * b * at(i + 1, j + 1);
      img(x, y) = static_cast<float>(ground_texture(en.x(), en.y(), blank));
    }
  return v;
}

struct SyntheticPair {
  SyntheticView ref, sec;
};

const SyntheticPair& synthetic_pair() {
  static const SyntheticPair pair = [] {
    SyntheticPair p;
    p.ref = make_view(12, 100, 1200, 7, false);
    p.sec = make_view(22, 250, 1200, 8, false);
    return p;
  }();
  return pair;
}

RectifyOptions synthetic_options(i64 tile) {
  RectifyOptions o;
  o.tile = tile;
  o.overlap = 40;
  o.height_min = kGround - 50;
  o.height_max = kGround + 50;
  o.stream.memory_budget = 256LL << 20;
  o.stream.tile_width = o.stream.tile_height = 256;
  o.sift.sift.max_keypoints = 1500;
  return o;
}

nlohmann::json read_json(const std::filesystem::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

// The synthetic pair's figures, with exact RPCs: no bias hides in them.
void expect_synthetic_pair_rectified(const RectifySummary& s) {
  // The paper's rectification error.
  EXPECT_GT(s.evaluation.points, 3000);
  EXPECT_LT(s.evaluation.mean_dy, 0.1);
  EXPECT_LT(s.evaluation.p95_dy, 0.3);
  // SIFT rows of the rectified chips agree too (measured: 0.11 px mean for
  // the raw keypoints, 0.04 px after NCC refinement).
  EXPECT_GT(s.evaluation.sift_matches, 100);
  EXPECT_LT(s.evaluation.sift_median_dy, 0.3);
  EXPECT_GT(s.evaluation.refined_matches, 100);
  EXPECT_LT(s.evaluation.refined_mean_dy, 0.1);
  // Seams: the stitched maps are smooth (a second difference of a smooth map
  // is ~0; a seam would show the tiles' disagreement), and the tiles agree.
  EXPECT_LT(s.evaluation.max_seam_jump_px, 0.05);
}

TEST(Rectify, SyntheticPushbroomPairIsRectifiedToSubTenthPixel) {
  const SyntheticPair& pair = synthetic_pair();
  ASSERT_LT(pair.ref.fit_check_rms, 0.01);
  ASSERT_LT(pair.sec.fit_check_rms, 0.01);
  testing::TempDir dir("rectify");
  const StereoImage ref{pair.ref.pixels.get(), pair.ref.rpc, "synthetic ref"};
  const StereoImage sec{pair.sec.pixels.get(), pair.sec.rpc, "synthetic sec"};
  const RectifySummary s = rectify_pair(ref, sec, synthetic_options(300), dir.path());
  std::cout << s.brief() << "\n";

  expect_synthetic_pair_rectified(s);
  EXPECT_LT(s.evaluation.max_tile_disagreement_px, 1.0);
  EXPECT_EQ(s.plan.fallback_tiles, 0);
  // Files.
  for (const char* f : {"ref_rect.tif", "sec_rect.tif", "ref_map.tif", "sec_map.tif", "ref_invmap.tif",
                        "sec_invmap.tif", "tiles.json", "rect_eval.json", "pair.json"})
    EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;
  EXPECT_FALSE(std::filesystem::exists(dir / "work"));
  const auto eval = read_json(dir / "rect_eval.json");

  // pair.json records what was rectified: the RPCs in full (the same
  // projections), sizes and heights; the tiles' H1 agree with the maps.
  const RectifiedPair recorded = read_rectified_pair(dir.path());
  EXPECT_EQ(recorded.reference.image, "synthetic ref");
  EXPECT_EQ(recorded.reference.width, pair.ref.pixels->info().width);
  EXPECT_EQ(recorded.secondary.height, pair.sec.pixels->info().height);
  EXPECT_EQ(recorded.width, s.plan.width);
  EXPECT_EQ(recorded.height_min, synthetic_options(300).height_min);
  EXPECT_EQ(recorded.tiles.size(), s.plan.tiles.size());
  for (const double h : {recorded.height_min, recorded.height_max}) {
    const double lon = pair.sec.rpc.lon_off, lat = pair.sec.rpc.lat_off;
    EXPECT_EQ(recorded.secondary.rpc.project(lon, lat, h), pair.sec.rpc.project(lon, lat, h));
    EXPECT_EQ(recorded.reference.rpc.project(lon, lat, h), pair.ref.rpc.project(lon, lat, h));
  }
  {
    const Image<float> mx = raster::read_image<float>(dir / "ref_map.tif", 0);
    const Image<float> my = raster::read_image<float>(dir / "ref_map.tif", 1);
    double worst_h1 = 0;
    for (i64 y = 30; y < mx.height() - 30; y += 53)
      for (i64 x = 30; x < mx.width() - 30; x += 53) {
        if (!std::isfinite(mx(x, y))) continue;
        const Eigen::Vector2d r = recorded.reference_to_rectified(mx(x, y), my(x, y));
        worst_h1 = std::max(worst_h1, std::hypot(r.x() - double(x), r.y() - double(y)));
      }
    EXPECT_LT(worst_h1, 1.0);  // the maps average the tiles; H1 is one tile's
  }
  EXPECT_NEAR(eval["rectification_error_px"]["mean"].get<double>(), s.evaluation.mean_dy, 1e-12);

  // inverse(forward(p)) = p: sample the forward map at rectified pixels, then
  // the inverse map at the unrectified position.
  const auto fwd = raster::GdalSource::open(dir / "ref_map.tif");
  const auto inv = raster::GdalSource::open(dir / "ref_invmap.tif");
  const Image<float> fx = raster::read_image<float>(dir / "ref_map.tif", 0);
  const Image<float> fy = raster::read_image<float>(dir / "ref_map.tif", 1);
  const Image<float> gx = raster::read_image<float>(dir / "ref_invmap.tif", 0);
  const Image<float> gy = raster::read_image<float>(dir / "ref_invmap.tif", 1);
  double worst = 0;
  i64 checked = 0;
  for (i64 y = 20; y < fx.height() - 20; y += 37)
    for (i64 x = 20; x < fx.width() - 20; x += 37) {
      const double ux = fx(x, y), uy = fy(x, y);
      if (!std::isfinite(ux) || ux < 1 || uy < 1 || ux > 1197 || uy > 1197) continue;
      const auto back = raster::sample_map_bilinear(gx.cview(), gy.cview(), ux, uy);
      if (!std::isfinite(back[0])) continue;
      worst = std::max(worst, std::hypot(back[0] - double(x), back[1] - double(y)));
      ++checked;
    }
  EXPECT_GT(checked, 500);
  EXPECT_LT(worst, 0.05);
}

TEST(Rectify, UntexturedTilesFallBackToTheRpcsAndAreFlagged) {
  // No texture: no SIFT match anywhere, every tile is rectified from the
  // RPCs alone; with exact RPCs that is still accurate.
  const SyntheticView ref_view = make_view(12, 100, 600, 7, true);
  const SyntheticView sec_view = make_view(22, 250, 600, 8, true);
  const StereoImage ref{ref_view.pixels.get(), ref_view.rpc, "blank ref"};
  const StereoImage sec{sec_view.pixels.get(), sec_view.rpc, "blank sec"};
  testing::TempDir dir("rectify-blank");
  const RectifySummary s = rectify_pair(ref, sec, synthetic_options(300), dir.path());
  EXPECT_EQ(s.plan.fallback_tiles, static_cast<i64>(s.plan.tiles.size()));
  const auto tiles = read_json(dir / "tiles.json");
  for (const auto& t : tiles["tiles"]) {
    EXPECT_TRUE(t["fallback"].get<bool>());
    EXPECT_NE(t["fallback_reason"].get<std::string>().find("too few SIFT matches"), std::string::npos);
  }
  EXPECT_LT(s.evaluation.mean_dy, 0.1);
  EXPECT_LT(s.evaluation.p95_dy, 0.3);
}

// Keypoints detected once per image (keypoint_grid.hpp), as `tessera run`
// shares them between pairs, rectify as well as SIFT detected per tile, and
// every tile's matches come from them.
TEST(Rectify, SharedKeypointGridsRectifyAsWellAsPerTileDetection) {
  const SyntheticPair& pair = synthetic_pair();
  geometry::KeypointGridOptions ko;
  ko.sift.max_keypoints = 1500;
  const geometry::KeypointGrid ref_kp = geometry::detect_keypoint_grid(*pair.ref.pixels, ko);
  const geometry::KeypointGrid sec_kp = geometry::detect_keypoint_grid(*pair.sec.pixels, ko);
  const StereoImage ref{pair.ref.pixels.get(), pair.ref.rpc, "synthetic ref", &ref_kp};
  const StereoImage sec{pair.sec.pixels.get(), pair.sec.rpc, "synthetic sec", &sec_kp};
  testing::TempDir dir("rectify-shared");
  const RectifySummary s = rectify_pair(ref, sec, synthetic_options(300), dir.path());
  std::cout << "shared keypoints: " << s.brief() << "\n";
  EXPECT_EQ(s.plan.fallback_tiles, 0);
  for (const TileRectification& t : s.plan.tiles) EXPECT_GE(t.matches, 20) << "tile " << t.id;
  expect_synthetic_pair_rectified(s);
}

TEST(Rectify, NearlyIndependentOfTheTileSize) {
  const SyntheticPair& pair = synthetic_pair();
  const StereoImage ref{pair.ref.pixels.get(), pair.ref.rpc, "synthetic ref"};
  const StereoImage sec{pair.sec.pixels.get(), pair.sec.rpc, "synthetic sec"};
  testing::TempDir a("rectify-a"), b("rectify-b");
  const RectifySummary sa = rectify_pair(ref, sec, synthetic_options(300), a.path());
  const RectifySummary sb = rectify_pair(ref, sec, synthetic_options(600), b.path());
  // Both frames come from the same chip-centre rectification: same size within
  // a pixel, and the same rectified positions within a small tolerance.
  ASSERT_LE(std::abs(sa.plan.width - sb.plan.width), 1);
  ASSERT_LE(std::abs(sa.plan.height - sb.plan.height), 1);
  const Image<float> ma = raster::read_image<float>(a / "sec_map.tif", 1);
  const Image<float> mb = raster::read_image<float>(b / "sec_map.tif", 1);
  double worst = 0;
  for (i64 y = 50; y < std::min(ma.height(), mb.height()) - 50; y += 13)
    for (i64 x = 50; x < std::min(ma.width(), mb.width()) - 50; x += 13) {
      const double d = std::abs(double(ma(x, y)) - double(mb(x, y)));
      if (std::isfinite(d)) worst = std::max(worst, d);
    }
  EXPECT_LT(worst, 0.5) << "secondary y maps of 300- and 600-pixel tiles differ";
  EXPECT_LT(sb.evaluation.mean_dy, 0.15);
}

TEST(Rectify, PerTileHeightsFromADem) {
  // A DEM on a lon/lat grid: flat at the ground's height. Every tile then
  // plans for [ground - margin, ground + margin] instead of the whole range.
  const SyntheticPair& pair = synthetic_pair();
  testing::TempDir dir("rectify-dem");
  const geometry::ImageToGround i2g = [&](double x, double y, double h) {
    const synth::Geodetic g = pair.ref.camera->localize(x, y, h);
    return Vector2d(g.lon_deg, g.lat_deg);
  };
  const auto box = geometry::ground_box_of_image(i2g, 1200, 1200, kGround - 1, kGround + 1);
  const i64 n = 200;
  const double pad = 0.2 * (box.lon_max - box.lon_min);
  const double lon0 = box.lon_min - pad, lat0 = box.lat_max + pad;
  const double dlon = (box.lon_max - box.lon_min + 2 * pad) / double(n), dlat = (box.lat_max - box.lat_min + 2 * pad) / double(n);
  Image<float> dem(n, n, float(kGround));
  OGRSpatialReference wgs84;
  wgs84.SetWellKnownGeogCS("WGS84");
  char* wkt = nullptr;
  wgs84.exportToWkt(&wkt);
  raster::GeoTiffOptions gto;
  gto.metadata = {{"geotransform", raster::format_geotransform({lon0, dlon, 0, lat0, 0, -dlat})}, {"srs_wkt", wkt}};
  CPLFree(wkt);
  raster::export_geotiff(dem, dir / "dem.tif", gto);

  const auto [lo, hi] = dem_height_range(dir / "dem.tif");
  EXPECT_DOUBLE_EQ(lo, kGround);
  EXPECT_DOUBLE_EQ(hi, kGround);
  RectifyOptions o = synthetic_options(300);
  o.dem = dir / "dem.tif";
  o.dem_margin_m = 5;
  const StereoImage ref{pair.ref.pixels.get(), pair.ref.rpc, "synthetic ref"};
  const StereoImage sec{pair.sec.pixels.get(), pair.sec.rpc, "synthetic sec"};
  const RectifySummary s = rectify_pair(ref, sec, o, dir / "out");
  for (const auto& t : s.plan.tiles) {
    EXPECT_DOUBLE_EQ(t.height_min, kGround - 5);
    EXPECT_DOUBLE_EQ(t.height_max, kGround + 5);
  }
  EXPECT_EQ(s.plan.fallback_tiles, 0);
  EXPECT_LT(s.evaluation.mean_dy, 0.1);
  // A flat world at one height: the disparity range shrinks to the margins.
  EXPECT_LT(s.plan.disparity_max - s.plan.disparity_min, 60);
  o.dem = dir / "missing.tif";
  EXPECT_THROW(plan_rectification(ref, sec, o), InputError);
}

TEST(Rectify, RejectsBadOptions) {
  const SyntheticPair& pair = synthetic_pair();
  const StereoImage ref{pair.ref.pixels.get(), pair.ref.rpc, "ref"};
  const StereoImage sec{pair.sec.pixels.get(), pair.sec.rpc, "sec"};
  RectifyOptions o = synthetic_options(300);
  o.height_min = o.height_max;
  try {
    plan_rectification(ref, sec, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("height range"), std::string::npos) << e.what();
  }
  o = synthetic_options(300);
  o.overlap = 300;
  EXPECT_THROW(plan_rectification(ref, sec, o), InputError);
  o = synthetic_options(300);
  o.max_v_departure_px = 0;
  try {
    plan_rectification(ref, sec, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("max_v_departure_px = 0"), std::string::npos) << e.what();
  }
}

TEST(Rectify, AFolderWithoutItsManifestIsAnInputErrorThatSaysSo) {
  testing::TempDir dir("rectify-no-manifest");
  try {
    read_rectified_pair(dir.path());
    FAIL();
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("pair.json: missing or unreadable"), std::string::npos) << m;
    EXPECT_NE(m.find("rerun tessera rectify"), std::string::npos) << m;
  }
  write_file_atomically(dir / "pair.json", "{\"format\": \"tessera-rectified-pair\", \"reference\": {}}");
  try {
    read_rectified_pair(dir.path());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("pair.json: missing \"image\""), std::string::npos) << e.what();
  }
}

TEST(Rectify, RealPleiadesPair) {
  const std::filesystem::path img1 = testing::pleiades(1), img2 = testing::pleiades(2);
  auto p1 = raster::GdalSource::open(img1);
  auto p2 = raster::GdalSource::open(img2);
  const StereoImage ref{p1.get(), geometry::read_rpc(img1), "img_01.tif"};
  const StereoImage sec{p2.get(), geometry::read_rpc(img2), "img_02.tif"};
  RectifyOptions o;
  o.tile = 256;
  o.overlap = 32;
  o.height_min = 2100;
  o.height_max = 2500;
  testing::TempDir dir("rectify-real");
  const RectifySummary s = rectify_pair(ref, sec, o, dir.path());
  std::cout << s.brief() << "\n";
  EXPECT_EQ(s.plan.fallback_tiles, 0);
  // Measured: raw SIFT rows 0.36 px mean (0.22 median), NCC-refined 0.12 px
  // mean over about 1100 matches, signed mean 0.0: no residual bias.
  EXPECT_GT(s.evaluation.sift_matches, 500);
  EXPECT_LT(s.evaluation.sift_median_dy, 0.3);
  EXPECT_GT(s.evaluation.refined_matches, 500);
  EXPECT_GT(s.evaluation.refined_mean_dy, 0.03);
  EXPECT_LT(s.evaluation.refined_mean_dy, 0.3);
  EXPECT_LT(std::abs(s.evaluation.refined_mean_signed_dy), 0.1);
  // The RPC-based figure also holds the relative bias of the two RPCs
  // (measured here: about 0.7 px); it must be sub-pixel and nearly constant.
  EXPECT_GT(s.evaluation.mean_dy, 0.4);
  EXPECT_LT(s.evaluation.mean_dy, 1.0);
  EXPECT_LT(s.evaluation.p95_dy - s.evaluation.median_dy, 0.3);
}

// The pair-level check of the tiles' vertical corrections
// (stereo/rectify/src/vertical_consistency.hpp), on hand-made tiles of 500
// px whose secondary pixels are the tiles' own (probes at the corners).
detail::TileRowCorrection tile_correction(i64 col, i64 row, double shear, double translation,
                                          const Eigen::Matrix3d& S2 = Eigen::Matrix3d::Identity()) {
  detail::TileRowCorrection t;
  t.col = col;
  t.row = row;
  t.fitted = true;
  t.S2 = S2;
  t.V = Eigen::Matrix3d::Identity();
  t.V(1, 0) = shear;
  t.V(1, 2) = translation;
  const double x0 = 500.0 * double(col), y0 = 500.0 * double(row);
  t.probes = {{x0, y0}, {x0 + 499, y0}, {x0, y0 + 499}, {x0 + 499, y0 + 499}};
  return t;
}

TEST(VerticalConsistency, ATileFittedToConsistentlyWrongMatchesTakesItsNeighboursShift) {
  // As seen on a synthetic AOI with exact RPCs: three tiles' V near
  // identity, one fitted to 26 matches a pattern's period off (shear -0.0114,
  // translation 4.36), in a rotated tile frame.
  Eigen::Matrix3d S2 = Eigen::Matrix3d::Identity();
  const double a = 0.3;
  S2 << std::cos(a), -std::sin(a), 40, std::sin(a), std::cos(a), -25, 0, 0, 1;
  std::vector<detail::TileRowCorrection> tiles = {tile_correction(0, 0, 0, 0.01, S2), tile_correction(1, 0, -0.0114, 4.36, S2),
                                                  tile_correction(0, 1, 0, 0.02, S2), tile_correction(1, 1, 0, 0.015, S2)};
  const auto d = detail::find_vertical_departures(tiles, 0.5);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].tile, 1u);
  EXPECT_NEAR(d[0].translation_px, 0.015, 1e-12);  // the median of 0.01, 0.02, 0.015
  double expected = 0;
  for (const auto& q : tiles[1].probes) expected = std::max(expected, std::abs(detail::row_shift(tiles[1], q) - 0.015));
  EXPECT_NEAR(d[0].departure_px, expected, 1e-9);
  EXPECT_GT(d[0].departure_px, 2.0);
}

TEST(VerticalConsistency, ASmoothBiasAcrossTheChipIsNotADeparture) {
  // A relative bias that grows by 0.3 px per tile eastwards and 0.2 px per
  // tile southwards, each tile's V the bias's own linear fit over it: no
  // tile departs (neighbours' shifts extrapolated one tile stay within
  // 0.5 px of each other), even 6 px from the chip's first tile.
  std::vector<detail::TileRowCorrection> tiles;
  for (i64 r = 0; r < 4; ++r)
    for (i64 c = 0; c < 4; ++c) {
      // bias(x, y) = 0.3 x / 500 + 0.2 y / 500 + 1.5, fitted over the tile: V's shear is d bias / dx (the y term
      // is constant over a tile's rows to within 0.2 px: the translation takes the tile's mean)
      const double y_mid = 500.0 * double(r) + 249.5;
      tiles.push_back(tile_correction(c, r, 0.3 / 500, 0.2 * y_mid / 500 + 1.5));
    }
  EXPECT_TRUE(detail::find_vertical_departures(tiles, 0.5).empty());
}

TEST(VerticalConsistency, TilesWithoutThreeFittedNeighboursAreNotJudged) {
  // A row of three tiles (at most two neighbours each), then a 2 x 2 grid
  // with one RPC-only tile: the odd one stays. With all four fitted, only it
  // departs (each other tile's three neighbours hold it once).
  std::vector<detail::TileRowCorrection> row = {tile_correction(0, 0, 0, 0), tile_correction(1, 0, 0, 3),
                                                tile_correction(2, 0, 0, 0)};
  EXPECT_TRUE(detail::find_vertical_departures(row, 0.5).empty());
  std::vector<detail::TileRowCorrection> grid = {tile_correction(0, 0, 0, 0), tile_correction(1, 0, 0, 3),
                                                 tile_correction(0, 1, 0, 0), tile_correction(1, 1, 0, 0)};
  grid[2].fitted = false;
  EXPECT_TRUE(detail::find_vertical_departures(grid, 0.5).empty());
  grid[2].fitted = true;
  const auto d = detail::find_vertical_departures(grid, 0.5);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].tile, 1u);
  EXPECT_NEAR(d[0].departure_px, 3.0, 1e-12);
  EXPECT_NEAR(d[0].translation_px, 0.0, 1e-12);
}

}  // namespace
}  // namespace tessera::stereo
