// fit_rpc(): third-order RPCs fitted to the synthetic pushbroom camera and to
// a known rational camera, with residuals on held-out points.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc_fit.hpp"
#include "tessera/geometry/synth/pushbroom_camera.hpp"
#include "tessera/geometry/synth/random.hpp"
#include "input_error.hpp"

namespace tessera::geometry {
namespace {

using synth::PushbroomCamera;
using synth::PushbroomOptions;

PushbroomCamera jittered_camera(double off_nadir, double azimuth, std::uint64_t seed) {
  PushbroomOptions o;
  o.target = synth::Geodetic{-58.38, -34.60, 25.0};
  o.off_nadir_deg = off_nadir;
  o.satellite_azimuth_deg = azimuth;
  o.width = 5000;
  o.height = 5000;
  o.jitter = synth::default_jitter(seed);
  return PushbroomCamera(o);
}


TEST(RpcFit, JitteredPushbroomOverAFiveThousandPixelChip) {
  double worst_rms = 0, worst_max = 0;
  for (const auto& [off_nadir, azimuth, seed] : {std::tuple{5.0, 100.0, 1u}, std::tuple{22.0, 12.0, 2u},
                                                 std::tuple{35.0, 250.0, 3u}}) {
    const PushbroomCamera cam = jittered_camera(off_nadir, azimuth, seed);
    const RpcFit fit = synth::fit_camera_rpc(cam, -50.0, 350.0);
    std::printf("off-nadir %.0f: %s\n", off_nadir, fit.summary.brief().c_str());
    worst_rms = std::max(worst_rms, fit.summary.check_rms_px);
    worst_max = std::max(worst_max, fit.summary.check_max_px);
    EXPECT_GT(fit.summary.check_points, 1000);

    // Independent check through RpcModel::project on scattered image points
    // localized by the physical camera.
    synth::Rng rng(seed);
    double max_err = 0;
    for (int i = 0; i < 300; ++i) {
      const double x = rng.uniform(0, 4999), y = rng.uniform(0, 4999), h = rng.uniform(-50, 350);
      const synth::Geodetic g = cam.localize(x, y, h);
      const Eigen::Vector2d q = fit.rpc.project(g.lon_deg, g.lat_deg, g.height);
      max_err = std::max(max_err, std::hypot(q.x() - x, q.y() - y));
    }
    EXPECT_LT(max_err, 0.05);
  }
  EXPECT_LT(worst_rms, 0.01);
  EXPECT_LT(worst_max, 0.05);
}

TEST(RpcFit, RecoversARationalCameraExactly) {
  // A camera that is itself a third-order rational function.
  RpcModel truth;
  truth.lon_off = 2.35, truth.lon_scale = 0.01, truth.lat_off = 48.85, truth.lat_scale = 0.008;
  truth.height_off = 100, truth.height_scale = 200;
  truth.samp_off = 1000, truth.samp_scale = 1000, truth.line_off = 900, truth.line_scale = 950;
  truth.samp_num[1] = 1.0, truth.samp_num[2] = 0.05, truth.samp_num[3] = 0.02, truth.samp_num[7] = 0.003;
  truth.samp_den[0] = 1.0, truth.samp_den[1] = 0.01, truth.samp_den[3] = -0.004;
  truth.line_num[2] = -1.0, truth.line_num[1] = 0.03, truth.line_num[3] = 0.1, truth.line_num[8] = 0.002;
  truth.line_den[0] = 1.0, truth.line_den[2] = 0.006;
  const GroundBox box{2.34, 2.36, 48.842, 48.858, -100, 300};
  const RpcFit fit = fit_rpc([&](double lon, double lat, double h) { return truth.project(lon, lat, h); }, box);
  std::printf("rational camera: %s\n", fit.summary.brief().c_str());
  EXPECT_LT(fit.summary.check_max_px, 1e-4);
}

using testing::input_error;

TEST(RpcFit, BadInputIsAnInputError) {
  const auto cam = [](double lon, double lat, double h) { return Eigen::Vector2d(lon, lat); };
  EXPECT_EQ(input_error([&] { fit_rpc(cam, GroundBox{1, 1, 0, 1, 0, 10}); }),
            "RPC fit: ground box lon_min, lon_max = [1, 1] deg: must be finite with lon_min < lon_max");
  EXPECT_EQ(input_error([&] { fit_rpc(cam, GroundBox{0, 1, 0, 1, 5, 5}); }),
            "RPC fit: ground box h_min, h_max = [5, 5] m: must be finite with h_min < h_max");
  EXPECT_EQ(input_error([] { GroundBox{0, 1, 80, 91, 0, 10}.validate(); }),
            "ground box lat_min, lat_max = [80, 91] deg: must be finite with -90 <= lat_min < lat_max <= 90");
  RpcFitOptions o;
  o.grid_height = 3;
  EXPECT_EQ(input_error([&] { fit_rpc(cam, GroundBox{0, 1, 0, 1, 0, 10}, o); }),
            "RPC fit option grid_height = 3: must lie in [4, 1000] nodes");
  o = RpcFitOptions{};
  o.regularization = -1;
  EXPECT_EQ(input_error([&] { o.validate(); }), "RPC fit option regularization = -1: must lie in [0, 1)");
  const auto nan_cam = [](double, double, double) { return Eigen::Vector2d(std::nan(""), 0); };
  EXPECT_THROW(fit_rpc(nan_cam, GroundBox{0, 1, 0, 1, 0, 10}), InputError);
}

}  // namespace
}  // namespace tessera::geometry
