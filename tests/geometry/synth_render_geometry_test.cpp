// The renderer and the cameras agree: a rendered image shows the scene's
// texture where its camera (and the RPC fitted to it) puts it. For flat,
// textured ground patches of noise-free images seen from three directions,
// the image is compared with the scene's own albedo at the ground points that
// the camera localizes for each pixel (the exact camera, not the renderer's
// ray lattice and march); a least-squares fit of
//   image(p) = a + b * albedo(p + delta)
// (linearized in delta, with the albedo's own derivatives) gives the shift
// delta between what the renderer drew and where the camera says it is.
// Target (the ground-truth issue's): within 0.05 px; measured below 0.001 px.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "tessera/geometry/synth/render.hpp"
#include "tessera/geometry/synth/render_steps.hpp"

namespace tessera::geometry::synth {
namespace {

TEST(SynthRenderGeometry, ImagesShowTheTextureWhereTheCameraPutsIt) {
  SceneOptions scene_opts;
  scene_opts.seed = 3;
  scene_opts.size_m = 300;
  const Scene scene(scene_opts);
  Image<float> heights(scene.width(), scene.height());
  scene.evaluate_tile(heights.view(), {}, {});
  std::vector<Image<float>> bands;
  bands.push_back(std::move(heights));
  const ImageRaster<float> dsm(std::move(bands));
  constexpr i64 kSize = 500;
  for (const double azimuth : {100.0, 280.0, 10.0}) {
    PushbroomOptions po;
    po.target = Geodetic{scene_opts.centre_lon_deg, scene_opts.centre_lat_deg, scene_opts.base_height_m};
    po.off_nadir_deg = 20;
    po.satellite_azimuth_deg = azimuth;
    po.width = po.height = kSize;
    po.jitter = default_jitter(1);
    const PushbroomCamera camera(po);
    RenderOptions ro;
    ro.when = DateTime{2015, 5, 2, 16.0};
    ro.read_noise_dn = 0;
    ro.electrons_per_dn = 1e12;  // no shot noise
    StreamOptions so;
    so.tile_width = so.tile_height = 200;
    so.threads = 2;
    ImageRaster<std::uint16_t> image(kSize, kSize, 1);
    render_image(scene, dsm, camera, ro, image, so);
    const Renderer renderer(scene, camera, ro);
    const std::int64_t date_key = static_cast<std::int64_t>(std::floor(ro.when.days_since_epoch()));

    // The albedo at the ground point of image point (x, y): the camera's ray
    // meets the scene's surface where localize at the surface's height lands
    // (a fixed point, converged on flat ground). `flat`: bare, unchanging
    // ground (no vegetation, cars or water).
    auto albedo_at = [&](double x, double y, bool& flat) {
      double h = scene_opts.base_height_m;
      Eigen::Vector2d en;
      for (int it = 0; it < 6; ++it) {
        const Geodetic g = camera.localize(x, y, h);
        en = scene.projection().to_grid(g.lon_deg, g.lat_deg);
        h = scene.sample(en.x(), en.y(), false).height;
      }
      const SurfaceSample s = scene.sample(en.x(), en.y());
      flat = s.vegetation == 0 && s.parking_stall < 0 && s.label != Label::Water && s.label != Label::Tree;
      return render_steps::seasonal_albedo(s, renderer.leaf_on(), date_key, ro.car_occupancy);
    };
    std::vector<double> dxs, dys;
    constexpr int kHalf = 6, kCount = (2 * kHalf + 1) * (2 * kHalf + 1);
    for (int py = 30; py < kSize - 30; py += 24)
      for (int px = 30; px < kSize - 30; px += 24) {
        Eigen::MatrixXd a(kCount, 4);
        Eigen::VectorXd b(kCount);
        bool usable = true;
        double lo = 1, hi = 0;
        int k = 0;
        for (int v = -kHalf; v <= kHalf && usable; ++v)
          for (int u = -kHalf; u <= kHalf && usable; ++u, ++k) {
            const double x = px + u, y = py + v;
            bool f[5] = {true, true, true, true, true};
            // The detector's footprint, as the renderer integrates it: 2 x 2 samples at +-1/4 px.
            double albedo = 0;
            for (int s = 0; s < 4; ++s) albedo += 0.25 * albedo_at(x + (s & 1 ? 0.25 : -0.25), y + (s & 2 ? 0.25 : -0.25), f[0]);
            const double gx = albedo_at(x + 0.5, y, f[1]) - albedo_at(x - 0.5, y, f[2]);
            const double gy = albedo_at(x, y + 0.5, f[3]) - albedo_at(x, y - 0.5, f[4]);
            bool centre_flat = true;
            albedo_at(x, y, centre_flat);
            usable = centre_flat && f[1] && f[2] && f[3] && f[4];
            a.row(k) << 1, albedo, gx, gy;
            b(k) = image.band(0)(px + u, py + v);
            lo = std::min(lo, albedo), hi = std::max(hi, albedo);
          }
        // Texture, not paint: markings alias differently; uniform patches carry no shift.
        if (!usable || hi - lo < 0.05 || hi - lo > 0.2) continue;
        const Eigen::Vector4d c = a.colPivHouseholderQr().solve(b);
        const double rms = (a * c - b).norm() / std::sqrt(double(kCount));
        if (c(1) < 500 || rms > 10) continue;  // shadowed or not the affine model
        dxs.push_back(c(2) / c(1)), dys.push_back(c(3) / c(1));
      }
    auto median = [](std::vector<double> v) {
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      return v[v.size() / 2];
    };
    ASSERT_GE(dxs.size(), 15u) << "azimuth " << azimuth;
    std::printf("azimuth %.0f: %zu patches, median shift (%.4f, %.4f) px\n", azimuth, dxs.size(), median(dxs), median(dys));
    EXPECT_LT(std::abs(median(dxs)), 0.05) << "azimuth " << azimuth;
    EXPECT_LT(std::abs(median(dys)), 0.05) << "azimuth " << azimuth;
  }
}

}  // namespace
}  // namespace tessera::geometry::synth
