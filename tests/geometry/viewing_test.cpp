// Tests of viewing geometry (viewing.hpp): a synthetic RPC with a known
// viewing direction, and the real pair's angles.
#include "tessera/geometry/viewing.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "tessera/core/error.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

// An RPC whose rays lean east by atan(k_east) and north by atan(k_north)
// (horizontal metres per metre of height), built in normalised coordinates.
RpcModel leaning_rpc(double k_east, double k_north) {
  RpcModel r;
  r.lon_off = 55.65, r.lat_off = -21.23, r.height_off = 1000;
  r.lon_scale = 0.01, r.lat_scale = 0.01, r.height_scale = 500;
  r.samp_off = 1000, r.line_off = 1000, r.samp_scale = 1000, r.line_scale = 1000;
  // Metres per normalised unit.
  const double mx = 0.01 * M_PI / 180 * 6378137.0 * std::cos(-21.23 * M_PI / 180);
  const double w2 = 1 - 0.00669437999 * std::pow(std::sin(21.23 * M_PI / 180), 2);
  const double mx_exact = mx / std::sqrt(w2);
  const double my = 0.01 * M_PI / 180 * 6378137.0 * (1 - 0.00669437999) / std::pow(w2, 1.5);
  // For a fixed image point, going up dh moves the ground trace k_east * dh
  // east and k_north * dh north: x = L - k_east H 500 / mx, y = -P + k_north H 500 / my.
  r.samp_num[1] = 1, r.samp_num[3] = -k_east * 500 / mx_exact;
  r.line_num[2] = -1, r.line_num[3] = k_north * 500 / my;
  r.samp_den[0] = 1, r.line_den[0] = 1;
  return r;
}

TEST(Viewing, KnownDirectionOfASyntheticCamera) {
  // k = tan(30 deg) toward the east: the satellite is to the east at 60 deg elevation.
  const RpcModel r = leaning_rpc(std::tan(30 * M_PI / 180), 0);
  const ViewDirection v = satellite_direction(r, 55.65, -21.23, 1000);
  std::printf("synthetic camera: azimuth %.4f deg, elevation %.4f deg, off-nadir %.4f deg\n", v.azimuth_deg,
              v.elevation_deg, v.off_nadir_deg);
  EXPECT_NEAR(v.azimuth_deg, 90.0, 0.05);
  EXPECT_NEAR(v.elevation_deg, 60.0, 0.05);
  EXPECT_NEAR(v.zenith_deg, 30.0, 0.05);
  EXPECT_LT(v.off_nadir_deg, v.zenith_deg);  // the Earth's curvature
  EXPECT_GT(v.off_nadir_deg, 26.0);
  const RpcModel south = leaning_rpc(0, -std::tan(20 * M_PI / 180));
  const ViewDirection s = satellite_direction(south, 55.65, -21.23, 1000);
  EXPECT_NEAR(s.azimuth_deg, 180.0, 0.05);
  EXPECT_NEAR(s.elevation_deg, 70.0, 0.05);
  // Two views 30 deg east and 20 deg south of zenith.
  const double expected = std::acos(v.enu.dot(s.enu)) * 180 / M_PI;
  EXPECT_NEAR(intersection_angle(r, south, 55.65, -21.23, 1000), expected, 1e-9);
  EXPECT_NEAR(expected, std::acos(std::cos(30 * M_PI / 180) * std::cos(20 * M_PI / 180)) * 180 / M_PI, 0.05);
  ViewingOptions bad;
  bad.lift_m = 0;
  EXPECT_THROW(satellite_direction(r, 55.65, -21.23, 1000, bad), InputError);
}

TEST(Viewing, RealPairAngles) {
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  const Localization c = localize(r1, 512, 512, 2300);
  ASSERT_TRUE(c.ok());
  const ViewDirection a = satellite_direction(r1, c.lon, c.lat, 2300);
  const ViewDirection b = satellite_direction(r2, c.lon, c.lat, 2300);
  const double angle = intersection_angle(r1, r2, c.lon, c.lat, 2300);
  std::printf("real pair: img_01 az %.2f el %.2f, img_02 az %.2f el %.2f, intersection %.2f deg\n", a.azimuth_deg,
              a.elevation_deg, b.azimuth_deg, b.elevation_deg, angle);
  // A stereo pair: both views well above the horizon and a clear convergence.
  EXPECT_GT(a.elevation_deg, 45);
  EXPECT_GT(b.elevation_deg, 45);
  EXPECT_GT(angle, 3);
  EXPECT_LT(angle, 60);
  // The angle does not depend on the lift used to sample the ray (to 0.01 deg).
  ViewingOptions o;
  o.lift_m = 100;
  EXPECT_NEAR(intersection_angle(r1, r2, c.lon, c.lat, 2300, o), angle, 0.01);
}

}  // namespace
}  // namespace tessera::geometry
