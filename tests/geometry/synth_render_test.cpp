// Rendering synthetic images: the same unchanged ground texture is seen
// alike in two images located through their fitted RPCs (NCC), results do
// not depend on tiles or threads, and the sun/shadow figures are plausible.
// The steps of a tile (render_steps.hpp) one by one (the ray lattice and the
// march are ray_march_test.cpp's): the shadow march on hand-made DSMs (and its
// independence of the DSM window), the normal, the albedo with season and
// cars, the radiance and the sensor's noise, quantization and clamping.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc_fit.hpp"
#include "tessera/geometry/synth/render.hpp"
#include "tessera/geometry/synth/render_steps.hpp"
#include "hand_made_dsm.hpp"
#include "input_error.hpp"

namespace tessera::geometry::synth {
namespace {

SceneOptions scene_options() {
  SceneOptions o;
  o.seed = 3;
  o.size_m = 300;  // 1000 x 1000 cells
  return o;
}

PushbroomOptions camera_options(const Scene& scene, double off_nadir, double azimuth, i64 size, std::uint64_t seed) {
  PushbroomOptions o;
  o.target = Geodetic{scene.options().centre_lon_deg, scene.options().centre_lat_deg, scene.options().base_height_m};
  o.off_nadir_deg = off_nadir;
  o.satellite_azimuth_deg = azimuth;
  o.width = o.height = size;
  o.jitter = default_jitter(seed);
  return o;
}

ImageRaster<float> scene_dsm(const Scene& scene) {
  Image<float> dsm(scene.width(), scene.height());
  scene.evaluate_tile(dsm.view(), {}, {});
  std::vector<Image<float>> bands;
  bands.push_back(std::move(dsm));
  return ImageRaster<float>(std::move(bands));
}

double bilinear(const Image<std::uint16_t>& img, double x, double y) {
  const i64 x0 = static_cast<i64>(std::floor(x)), y0 = static_cast<i64>(std::floor(y));
  const double fx = x - static_cast<double>(x0), fy = y - static_cast<double>(y0);
  auto at = [&](i64 u, i64 v) { return static_cast<double>(img(u, v)); };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) + fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

TEST(SynthRender, UnchangedGroundMatchesAcrossImagesThroughTheFittedRpcs) {
  const Scene scene(scene_options());
  ImageRaster<float> dsm = scene_dsm(scene);
  const PushbroomCamera cam_a(camera_options(scene, 12.0, 100.0, 700, 1));
  const PushbroomCamera cam_b(camera_options(scene, 24.0, 230.0, 700, 2));
  RenderOptions ra, rb;
  ra.when = DateTime{2015, 5, 2, 16.0};
  rb.when = DateTime{2015, 5, 14, 15.7};
  ra.noise_seed = 11;
  rb.noise_seed = 12;
  StreamOptions so;
  so.tile_width = so.tile_height = 256;
  so.threads = 2;
  ImageRaster<std::uint16_t> img_a(700, 700, 1), img_b(700, 700, 1);
  const RenderSummary sa = render_image(scene, dsm, cam_a, ra, img_a, so);
  const RenderSummary sb = render_image(scene, dsm, cam_b, rb, img_b, so);
  std::printf("A: %s\nB: %s\n", sa.brief().c_str(), sb.brief().c_str());

  const double h_min = scene.summary().ground_min_m, h_max = scene.summary().surface_max_m;
  const RpcModel rpc_a = fit_camera_rpc(cam_a, h_min, h_max).rpc, rpc_b = fit_camera_rpc(cam_b, h_min, h_max).rpc;

  // Flat, textured, unchanging patches (roofs, roads, bare ground; no cars, no
  // vegetation) of 9 x 9 ground points 0.3 m apart on a 3.6 m lattice.
  std::vector<double> nccs;
  for (double gy = 60; gy < 940; gy += 12)
    for (double gx = 60; gx < 940; gx += 12) {
      std::vector<double> albedo, hs;
      bool usable = true;
      for (int v = -4; v <= 4 && usable; ++v)
        for (int u = -4; u <= 4 && usable; ++u) {
          const Eigen::Vector2d en = scene.cell_to_grid(gx + u, gy + v);
          const SurfaceSample s = scene.sample(en.x(), en.y());
          usable = s.vegetation == 0 && s.parking_stall < 0 && s.label != Label::Water && s.label != Label::Tree;
          albedo.push_back(s.albedo);
          hs.push_back(s.height);
        }
      if (!usable) continue;
      const auto [hmin, hmax] = std::minmax_element(hs.begin(), hs.end());
      double mean = 0, var = 0;
      for (double a : albedo) mean += a;
      mean /= static_cast<double>(albedo.size());
      for (double a : albedo) var += (a - mean) * (a - mean);
      // Texture, not paint: sub-pixel markings (lane, stall and sidewalk lines)
      // alias differently in every image, so patches holding them are left out.
      const auto [amin, amax] = std::minmax_element(albedo.begin(), albedo.end());
      if (*hmax - *hmin > 0.05 || std::sqrt(var / static_cast<double>(albedo.size())) < 0.02 || *amax - *amin > 0.2)
        continue;
      // Ground points -> lon/lat (the UTM inverse at the centre, its Jacobian
      // for the 1.2 m offsets: 1e-9 deg) -> both images through the RPCs.
      const Eigen::Vector2d centre = scene.cell_to_grid(gx, gy);
      const Eigen::Vector2d ll0 = scene.projection().to_geodetic(centre.x(), centre.y());
      const Eigen::Matrix2d inv = scene.projection().jacobian(ll0.x(), ll0.y()).inverse();
      std::vector<double> va, vb;
      std::size_t k = 0;
      for (int v = -4; v <= 4 && usable; ++v)
        for (int u = -4; u <= 4 && usable; ++u, ++k) {
          const Eigen::Vector2d ll = ll0 + inv * (scene.cell_to_grid(gx + u, gy + v) - centre);
          const Eigen::Vector2d pa = rpc_a.project(ll.x(), ll.y(), hs[k]);
          const Eigen::Vector2d pb = rpc_b.project(ll.x(), ll.y(), hs[k]);
          usable = pa.minCoeff() > 1 && pa.maxCoeff() < 698 && pb.minCoeff() > 1 && pb.maxCoeff() < 698;
          if (!usable) break;
          va.push_back(bilinear(img_a.band(0), pa.x(), pa.y()));
          vb.push_back(bilinear(img_b.band(0), pb.x(), pb.y()));
        }
      if (!usable) continue;
      double ma = 0, mb = 0;
      for (std::size_t q = 0; q < va.size(); ++q) ma += va[q], mb += vb[q];
      ma /= static_cast<double>(va.size()), mb /= static_cast<double>(vb.size());
      double sab = 0, saa = 0, sbb = 0;
      for (std::size_t q = 0; q < va.size(); ++q)
        sab += (va[q] - ma) * (vb[q] - mb), saa += (va[q] - ma) * (va[q] - ma), sbb += (vb[q] - mb) * (vb[q] - mb);
      nccs.push_back(sab / std::sqrt(saa * sbb + 1e-12));
    }
  std::sort(nccs.begin(), nccs.end());
  ASSERT_GT(nccs.size(), 40u);
  const double median = nccs[nccs.size() / 2];
  const double above = static_cast<double>(std::count_if(nccs.begin(), nccs.end(), [](double c) { return c > 0.9; })) /
                       static_cast<double>(nccs.size());
  std::printf("%zu patches: median NCC %.3f, %.1f%% above 0.9, lowest %.3f\n", nccs.size(), median, 100 * above,
              nccs.front());
  EXPECT_GT(median, 0.95);
  EXPECT_GT(above, 0.85);  // measured 89.3% (median 0.972) for seed 3
}

TEST(SynthRender, IndependentOfTilesAndThreads) {
  const Scene scene(scene_options());
  const SceneRaster dsm(scene, SceneBand::Dsm);  // computed on demand, per window
  const PushbroomCamera cam(camera_options(scene, 20.0, 60.0, 300, 4));
  RenderOptions ro;
  ro.when = DateTime{2015, 12, 20, 16.2};
  StreamOptions one, two;
  one.tile_width = one.tile_height = 300;
  one.threads = 1;
  two.tile_width = 97;
  two.tile_height = 61;
  two.threads = 2;
  ImageRaster<std::uint16_t> a(300, 300, 1), b(300, 300, 1);
  const RenderSummary sa = render_image(scene, dsm, cam, ro, a, one);
  const RenderSummary sb = render_image(scene, dsm, cam, ro, b, two);
  std::printf("%s\n", sb.brief().c_str());
  EXPECT_EQ(std::memcmp(a.band(0).data(), b.band(0).data(), 300 * 300 * sizeof(std::uint16_t)), 0);
  EXPECT_EQ(sa.shadowed, sb.shadowed);
  // A December morning in Florida: a low sun, long shadows, leaf-off.
  EXPECT_GT(sa.sun.elevation_deg, 25.0);
  EXPECT_LT(sa.sun.elevation_deg, 40.0);
  EXPECT_LT(sa.leaf_on, 0.1);
  const double shadow_share = static_cast<double>(sa.shadowed) / static_cast<double>(sa.pixels);
  EXPECT_GT(shadow_share, 0.05);
  EXPECT_LT(shadow_share, 0.5);
}

using testing::input_error;

TEST(SynthRender, SunPositionAndBadOptions) {
  // Jacksonville, summer solstice, solar noon (~17:27 UTC): elevation 90 - (30.3 - 23.4).
  const SunPosition noon = sun_position(DateTime{2015, 6, 21, 17.45}, -81.66, 30.32);
  EXPECT_NEAR(noon.elevation_deg, 83.1, 0.5);
  const SunPosition morning = sun_position(DateTime{2015, 6, 21, 14.0}, -81.66, 30.32);
  EXPECT_GT(morning.azimuth_deg, 60.0);
  EXPECT_LT(morning.azimuth_deg, 100.0);
  EXPECT_NEAR(sun_position(DateTime{2015, 1, 3, 12}, 0, 0).earth_sun_distance_au, 0.9833, 0.001);
  EXPECT_NEAR(sun_position(DateTime{2015, 7, 4, 12}, 0, 0).earth_sun_distance_au, 1.0167, 0.001);
  EXPECT_EQ(DateTime({2016, 3, 1, 0}).day_of_year(), 61);
  EXPECT_EQ(input_error([] { DateTime({2015, 2, 29, 0}).validate(); }), "date option day = 29: must lie in [1, 28] in 2015-02");
  EXPECT_EQ(input_error([] { DateTime({2016, 2, 29, 0}).validate(); }), "");
  EXPECT_EQ(input_error([] { sun_position(DateTime{2015, 6, 1, 24.0}, 0, 0); }),
            "date option hour_utc = 24: must lie in [0, 24) h");
  RenderOptions o;
  o.car_occupancy = 2;
  EXPECT_EQ(input_error([&] { o.validate(); }), "render option car_occupancy = 2: must lie in [0, 1]");
  o = RenderOptions{};
  o.when.month = 13;  // the nested date is validated too
  EXPECT_EQ(input_error([&] { o.validate(); }), "date option month = 13: must lie in [1, 12]");
  const Scene scene(scene_options());
  const PushbroomCamera cam(camera_options(scene, 5, 0, 50, 1));
  RenderOptions night;
  night.when = DateTime{2015, 6, 21, 4.0};
  EXPECT_THROW(Renderer(scene, cam, night), InputError);
}


// ---- The steps of a tile, one by one ------------------------------------

using namespace render_steps;

using testing::hand_made_dsm;

TEST(SynthRenderSteps, NormalOfATiltedPlane) {
  // h = 0.2 x - 0.1 y metres on 0.5 m cells (y runs south): dz/dE = 0.4, dz/dN = 0.2.
  const Image<float> dsm = hand_made_dsm(Rect{0, 0, 20, 20}, [](i64 x, i64 y) { return 0.2 * x - 0.1 * y; });
  const Eigen::Vector3d n = surface_normal(DsmSurface{dsm.view()}, 9.3, 7.6, 0.5);
  EXPECT_LT((n - Eigen::Vector3d(-0.4, -0.2, 1.0).normalized()).norm(), 1e-6);
}

TEST(SynthRenderSteps, SunMarchCastsTheShadowOfAWall) {
  // Ground at 0 m, a 10 m wall over cells x in [50, 52], 1 m cells.
  const auto heights = [](i64 x, i64) { return x >= 50 && x <= 52 ? 10.0 : 0.0; };
  const Image<float> dsm = hand_made_dsm(Rect{0, 0, 80, 40}, heights);
  const Image<float> shifted = hand_made_dsm(Rect{-7, -2, 90, 45}, heights);
  const DsmSurface surface{dsm.view()}, shifted_surface{shifted.view()};
  const BlockMax blocks(dsm.view()), shifted_blocks(shifted.view());
  const double el = 45 * std::numbers::pi / 180, h_top = 10.5;
  // Sun in the east at 45 deg: the wall's shadow reaches about 10 m west of it.
  const SunStep east = sun_step(std::cos(el), 0.0, std::sin(el), 1.0);
  EXPECT_NEAR(east.dx, 1.0, 1e-12);
  EXPECT_NEAR(east.dy, 0.0, 1e-12);
  EXPECT_NEAR(east.rise, 1.0, 1e-12);
  for (const double x : {42.0, 45.0, 48.5}) {
    EXPECT_FALSE(sunlit(surface, blocks, x, 20, 0.0, east, h_top)) << x;
    EXPECT_FALSE(sunlit(shifted_surface, shifted_blocks, x, 20, 0.0, east, h_top)) << x;
  }
  for (const double x : {10.0, 30.0, 38.0, 55.0, 70.0}) {
    EXPECT_TRUE(sunlit(surface, blocks, x, 20, 0.0, east, h_top)) << x;
    EXPECT_TRUE(sunlit(shifted_surface, shifted_blocks, x, 20, 0.0, east, h_top)) << x;
  }
  EXPECT_TRUE(sunlit(surface, blocks, 51, 20, 10.0, east, h_top));  // the wall's top
  // Sun in the west: the shadow falls east of the wall.
  const SunStep west = sun_step(-std::cos(el), 0.0, std::sin(el), 1.0);
  EXPECT_TRUE(sunlit(surface, blocks, 45, 20, 0.0, west, h_top));
  EXPECT_FALSE(sunlit(surface, blocks, 55, 20, 0.0, west, h_top));
  // Sun in the north (cell y runs south): the shadow falls south, at larger y,
  // of a wall along x.
  const Image<float> ew = hand_made_dsm(Rect{0, 0, 40, 80}, [](i64, i64 y) { return y >= 30 && y <= 31 ? 10.0 : 0.0; });
  const SunStep north = sun_step(0.0, std::cos(el), std::sin(el), 1.0);
  EXPECT_FALSE(sunlit(DsmSurface{ew.view()}, BlockMax(ew.view()), 20, 35, 0.0, north, h_top));
  EXPECT_TRUE(sunlit(DsmSurface{ew.view()}, BlockMax(ew.view()), 20, 25, 0.0, north, h_top));
}

TEST(SynthRenderSteps, SeasonalAlbedoAndCars) {
  SurfaceSample grass;
  grass.albedo = 0.1f;
  grass.vegetation = 1.0f;
  EXPECT_NEAR(seasonal_albedo(grass, 1.0, 0, 0.6), 0.1, 1e-7);   // leaf-on
  EXPECT_NEAR(seasonal_albedo(grass, 0.0, 0, 0.6), 0.16, 1e-7);  // leaf-off: 60% brighter
  SurfaceSample road;
  road.albedo = 0.12f;
  EXPECT_NEAR(seasonal_albedo(road, 0.0, 0, 0.6), 0.12, 1e-7);  // no vegetation, no season

  // Stalls: occupancy 0 keeps the asphalt, occupancy 1 parks a car in every
  // stall, of a car tone inside the painted lines, dark at the windscreen.
  SurfaceSample stall = road;
  stall.stall_u = 1.0f;
  stall.stall_v = 3.0f;
  int cars = 0, changed = 0;
  for (std::int64_t id = 0; id < 2000; ++id) {
    stall.parking_stall = id;
    EXPECT_NEAR(seasonal_albedo(stall, 0.5, 16600, 0.0), 0.12, 1e-7);
    const double a = seasonal_albedo(stall, 0.5, 16600, 1.0);
    EXPECT_NE(std::find(std::begin(kCarAlbedo), std::end(kCarAlbedo), static_cast<float>(a)), std::end(kCarAlbedo));
    const double on_date = seasonal_albedo(stall, 0.5, 16600, 0.6), next_date = seasonal_albedo(stall, 0.5, 16601, 0.6);
    cars += on_date != 0.12f ? 1 : 0;
    changed += (on_date != 0.12f) != (next_date != 0.12f) ? 1 : 0;
  }
  EXPECT_NEAR(cars / 2000.0, 0.6, 0.05);
  EXPECT_NEAR(changed / 2000.0, 2 * 0.6 * 0.4, 0.05);  // cars come and go between dates
  stall.parking_stall = 7;
  stall.stall_v = 2.0f;
  EXPECT_EQ(seasonal_albedo(stall, 0.5, 16600, 1.0), 0.05);  // windscreen
  stall.stall_u = 0.2f;  // on the painted line
  EXPECT_NEAR(seasonal_albedo(stall, 0.5, 16600, 1.0), 0.12, 1e-7);
}

TEST(SynthRenderSteps, SensorQuantizesClampsAndAddsNoise) {
  // Radiance: a unit albedo facing the sun gives 1; in shadow only the sky.
  EXPECT_NEAR(sensor_radiance(1.0, 1.0, true, 1.0, 0.2), 1.0, 1e-15);
  EXPECT_NEAR(sensor_radiance(0.5, 1.0, false, 1.0, 0.2), 0.5 * 0.2 / 1.2, 1e-15);
  EXPECT_NEAR(sensor_radiance(1.0, 0.6, true, 0.0, 0.2), (0.6 + 0.1) / 1.2, 1e-15);

  // Without noise: DN = gain x radiance + path radiance, rounded, clamped to [0, 2047].
  RenderOptions quiet;
  quiet.read_noise_dn = 0;
  quiet.electrons_per_dn = 1e30;
  EXPECT_EQ(sense(0.5, quiet, 3, 4).dn, 1145);  // 2200 x 0.5 + 45
  EXPECT_FALSE(sense(0.5, quiet, 3, 4).saturated);
  EXPECT_EQ(sense((1000.4 - 45) / 2200, quiet, 0, 0).dn, 1000);
  EXPECT_EQ(sense((1000.6 - 45) / 2200, quiet, 0, 0).dn, 1001);
  EXPECT_EQ(sense((2046.4 - 45) / 2200, quiet, 0, 0).dn, 2046);
  EXPECT_FALSE(sense((2046.4 - 45) / 2200, quiet, 0, 0).saturated);
  EXPECT_EQ(sense((2046.6 - 45) / 2200, quiet, 0, 0).dn, 2047);  // rounds to 2047: saturated
  EXPECT_TRUE(sense((2046.6 - 45) / 2200, quiet, 0, 0).saturated);
  EXPECT_EQ(sense(3.0, quiet, 0, 0).dn, 2047);
  EXPECT_TRUE(sense(3.0, quiet, 0, 0).saturated);
  quiet.path_radiance_dn = 0;
  EXPECT_EQ(sense(-0.01, quiet, 0, 0).dn, 0);  // clamped at 0
  EXPECT_FALSE(sense(-0.01, quiet, 0, 0).saturated);

  // With noise: per pixel a fixed draw of the seed; mean DN and variance read^2 + DN / e-.
  const RenderOptions noisy;
  EXPECT_EQ(sense(0.3, noisy, 10, 20).dn, sense(0.3, noisy, 10, 20).dn);
  double sum = 0, sum2 = 0;
  int differ = 0;
  RenderOptions other = noisy;
  other.noise_seed = noisy.noise_seed + 1;
  const int n = 40000;
  for (int i = 0; i < n; ++i) {
    const double dn = sense(0.3, noisy, i % 200, i / 200).dn;
    sum += dn, sum2 += dn * dn;
    differ += sense(0.3, other, i % 200, i / 200).dn != dn ? 1 : 0;
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  const double expected_dn = 2200 * 0.3 + 45, expected_sd = std::sqrt(2.0 * 2.0 + expected_dn / 8.0);
  EXPECT_NEAR(mean, expected_dn, 0.3);
  EXPECT_NEAR(sd, std::sqrt(expected_sd * expected_sd + 1.0 / 12), 0.03 * expected_sd);  // + rounding
  EXPECT_GT(differ, n / 2);  // another seed, other noise
}

}  // namespace
}  // namespace tessera::geometry::synth
