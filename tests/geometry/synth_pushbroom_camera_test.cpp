// The physical pushbroom camera of the synthetic AOI generator: viewing
// geometry as requested, exact projection/localization round trips, ground
// sample distance, and jitter that bends the epipolar curves.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/geometry/synth/pushbroom_camera.hpp"
#include "input_error.hpp"

namespace tessera::geometry::synth {
namespace {

const Geodetic kTarget{-58.38, -34.60, 25.0};  // an AOI centre (southern hemisphere, west)

PushbroomOptions camera_options(double off_nadir, double azimuth, bool jitter) {
  PushbroomOptions o;
  o.target = kTarget;
  o.off_nadir_deg = off_nadir;
  o.satellite_azimuth_deg = azimuth;
  o.width = 5000;
  o.height = 5000;
  if (jitter) o.jitter = default_jitter(7);
  return o;
}

TEST(SynthPushbroomCamera, ViewingGeometryIsTheRequestedOne) {
  const PushbroomCamera cam(camera_options(27.0, 200.0, false));
  const auto a = cam.view_angles(kTarget);
  EXPECT_NEAR(a.off_nadir_deg, 27.0, 1e-6);
  EXPECT_NEAR(a.satellite_azimuth_deg, 200.0, 1e-6);
  EXPECT_GT(a.satellite_elevation_deg, 55.0);
  EXPECT_LT(a.satellite_elevation_deg, 62.0);
  const Eigen::Vector2d c = cam.project(kTarget);
  EXPECT_NEAR(c.x(), 2499.5, 1e-6);
  EXPECT_NEAR(c.y(), 2499.5, 1e-6);
  // The orbit altitude and speed are the requested ones.
  const double altitude = ecef_to_geodetic(cam.position(0)).height;
  EXPECT_NEAR(altitude, 617000.0, 2000.0);
  const double orbital_speed = (cam.position(0.5) - cam.position(-0.5)).norm();
  EXPECT_NEAR(orbital_speed * geodetic_to_ecef(kTarget).norm() / cam.position(0).norm(), 7000.0, 1.0);
}

TEST(SynthPushbroomCamera, GroundSampleIsAboutPointThreeMetresAtNadirAndSquare) {
  const PushbroomCamera cam(camera_options(0.0, 90.0, false));
  const double across = (cam.localize_ecef(2500, 2500, kTarget.height) -
                         cam.localize_ecef(2499, 2500, kTarget.height)).norm();
  const double along = (cam.localize_ecef(2500, 2500, kTarget.height) -
                        cam.localize_ecef(2500, 2499, kTarget.height)).norm();
  EXPECT_NEAR(across, 0.3, 0.3 * 0.001);
  EXPECT_NEAR(along, across, across * 1e-3);
  // The line period is that of a 0.3 m step at ~7 km/s.
  EXPECT_NEAR(cam.line_period_s(), 0.3 / 7000.0, 0.3 / 7000.0 * 0.02);
}

TEST(SynthPushbroomCamera, ProjectionAndLocalizationAreExactInverses) {
  const PushbroomCamera cam(camera_options(31.0, 115.0, true));
  double worst_px = 0, worst_m = 0;
  for (double y = -200; y <= 5200; y += 675)
    for (double x = -200; x <= 5200; x += 675)
      for (double h : {-60.0, 25.0, 400.0}) {
        const Eigen::Vector3d p = cam.localize_ecef(x, y, h);
        EXPECT_NEAR(ecef_to_geodetic(p).height, h, 1e-8);
        const Eigen::Vector2d q = cam.project_ecef(p);
        worst_px = std::max(worst_px, std::hypot(q.x() - x, q.y() - y));
        const Eigen::Vector3d p2 = cam.localize_ecef(q.x(), q.y(), h);
        worst_m = std::max(worst_m, (p2 - p).norm());
      }
  EXPECT_LT(worst_px, 1e-6);
  EXPECT_LT(worst_m, 1e-6);
  // Ground -> image -> ground.
  const Geodetic g{kTarget.lon_deg + 0.004, kTarget.lat_deg - 0.003, 80.0};
  const Eigen::Vector2d q = cam.project(g);
  const Eigen::Vector3d back = cam.localize_ecef(q.x(), q.y(), g.height);
  EXPECT_LT((back - geodetic_to_ecef(g)).norm(), 1e-6);
}

// Largest distance of the points from their total-least-squares line.
double deviation_from_line(const std::vector<Eigen::Vector2d>& pts) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
  const Eigen::Vector2d normal = es.eigenvectors().col(0);  // smallest eigenvalue
  double worst = 0;
  for (const auto& p : pts) worst = std::max(worst, std::abs(normal.dot(p - mean)));
  return worst;
}

// The epipolar curve in the second image of the first image's centre pixel,
// traced over the height range that makes it span `lines` lines.
std::vector<Eigen::Vector2d> epipolar_curve(const PushbroomCamera& a, const PushbroomCamera& b, double lines) {
  const double x = 2499.5, y = 2499.5;
  const auto at = [&](double h) { return b.project_ecef(a.localize_ecef(x, y, h)); };
  const double lines_per_metre = std::abs(at(100.0).y() - at(0.0).y()) / 100.0;
  const double half = 0.5 * lines / lines_per_metre;
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i <= 200; ++i) pts.push_back(at(kTarget.height - half + 2 * half * i / 200.0));
  return pts;
}

TEST(SynthPushbroomCamera, JitterBendsTheEpipolarCurves) {
  // An along-track pair: one view forward, one backward along the ground track.
  const PushbroomCamera fwd_smooth(camera_options(25.0, 12.0, false)), back_smooth(camera_options(25.0, 192.0, false));
  const PushbroomCamera fwd(camera_options(25.0, 12.0, true)), back(camera_options(25.0, 192.0, true));
  const auto smooth = epipolar_curve(fwd_smooth, back_smooth, 5000);
  const auto jittered = epipolar_curve(fwd, back, 5000);
  const double span = (smooth.back() - smooth.front()).norm();
  const double dev_smooth = deviation_from_line(smooth), dev_jitter = deviation_from_line(jittered);
  std::printf("epipolar curve over %.0f px: deviation from a line %.4f px without jitter, %.4f px with\n", span,
              dev_smooth, dev_jitter);
  // Measured: 0.017 px without jitter, 0.80 px with default_jitter(7).
  EXPECT_GT(span, 4900);
  EXPECT_LT(dev_smooth, 0.05);
  EXPECT_GT(dev_jitter, 0.5);
  EXPECT_LT(dev_jitter, 2.0);
}

using testing::input_error;

TEST(SynthPushbroomCamera, BadOptionsAreInputErrors) {
  PushbroomOptions o = camera_options(10, 0, false);
  o.off_nadir_deg = 60;
  EXPECT_THROW(PushbroomCamera{o}, InputError);
  o = camera_options(10, 0, false);
  o.gsd_m = 0;
  EXPECT_THROW(PushbroomCamera{o}, InputError);
  o = camera_options(10, 0, false);
  o.width = 0;
  EXPECT_EQ(input_error([&] { o.validate(); }), "pushbroom camera option width = 0: must lie in [1, 1000000] pixels");
  o = camera_options(10, 0, true);
  ASSERT_GT(o.jitter.size(), 1u);
  o.jitter[1].frequency_hz = -1;
  EXPECT_EQ(input_error([&] { o.validate(); }),
            "pushbroom camera option jitter[1].frequency_hz = -1: must lie in [0, 1000] Hz");
  o = camera_options(10, 0, false);
  o.target.lat_deg = 86;
  EXPECT_EQ(input_error([&] { PushbroomCamera{o}; }), "pushbroom camera option target.lat_deg = 86: must lie in (-85, 85) deg");
}

}  // namespace
}  // namespace tessera::geometry::synth
