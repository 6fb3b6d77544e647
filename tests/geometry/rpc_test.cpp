// Tests of the RPC camera (rpc.hpp): the pixel convention against GDAL's RPC
// transformer on the real Pleiades pair, analytic Jacobians against finite
// differences, project/localize round trips, metadata/.RPB/.XML round trips,
// crop and bias, and the errors for malformed RPCs.
#include "tessera/geometry/rpc.hpp"

#include <cpl_string.h>
#include <gdal.h>
#include <gdal_alg.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

#include "tessera/core/error.hpp"
#include "temp_dir.hpp"
#include "test_data.hpp"
#include "gdal_rpc_transformer.hpp"
#include "input_error.hpp"

namespace tessera::geometry {
namespace {

using tessera::testing::GdalRpcTransformer;
using tessera::testing::input_error;

struct PairCase {
  int index;
  int width, height;
};
const PairCase kPair[] = {{1, 1024, 1024}, {2, 1031, 1102}};

TEST(Rpc, ReadsThePleiadesRpcThroughGdal) {
  const RpcModel r = read_rpc(testing::pleiades(1));
  EXPECT_DOUBLE_EQ(r.line_off, 19403.5);
  EXPECT_DOUBLE_EQ(r.samp_off, 19999.5);
  EXPECT_DOUBLE_EQ(r.line_scale, 512);
  EXPECT_DOUBLE_EQ(r.height_off, 1295);
  EXPECT_DOUBLE_EQ(r.lon_off, 55.7119698801);
  EXPECT_DOUBLE_EQ(r.line_num[0], -37.284870906);
  EXPECT_DOUBLE_EQ(r.samp_den[19], 5.17836239128e-09);
}

// The pixel convention: tessera (x, y) = GDAL (pixel, line) - 0.5, to 1e-6 px
// in projection and 1e-9 deg in localization, over the image and 2200-2400 m.
TEST(Rpc, AgreesWithGdalRpcTransformerOnRealPair) {
  for (const PairCase& c : kPair) {
    const auto path = testing::pleiades(c.index);
    const RpcModel r = read_rpc(path);
    GdalRpcTransformer gdal(path);
    double max_px = 0, max_deg = 0;
    int points = 0;
    for (double h = 2200; h <= 2400; h += 50) {
      for (int j = 0; j <= 10; ++j) {
        for (int i = 0; i <= 10; ++i) {
          const double x = (c.width - 1) * i / 10.0, y = (c.height - 1) * j / 10.0;
          // Localization: ours vs GDAL's at the same image point.
          const Localization ours = localize(r, x, y, h);
          ASSERT_TRUE(ours.ok()) << to_string(ours.status) << " at " << x << "," << y << "," << h;
          double glon, glat;
          ASSERT_TRUE(gdal.localize(x + 0.5, y + 0.5, h, glon, glat)) << x << "," << y << "," << h;
          max_deg = std::max({max_deg, std::abs(ours.lon - glon), std::abs(ours.lat - glat)});
          // Projection: ours vs GDAL's at the same ground point.
          double gx, gy;
          ASSERT_TRUE(gdal.project(ours.lon, ours.lat, h, gx, gy));
          const Eigen::Vector2d p = r.project(ours.lon, ours.lat, h);
          max_px = std::max({max_px, std::abs(p.x() - (gx - 0.5)), std::abs(p.y() - (gy - 0.5))});
          ++points;
        }
      }
    }
    EXPECT_EQ(points, 5 * 121);
    EXPECT_LT(max_px, 1e-6) << "image " << c.index;
    EXPECT_LT(max_deg, 1e-9) << "image " << c.index;
    std::printf("image %d: max |xy - gdal| = %.3g px, max |lonlat - gdal| = %.3g deg over %d points\n", c.index,
                max_px, max_deg, points);
    // Without the half-pixel conversion the two would disagree by 0.5 px:
    // the test can tell the conventions apart.
    double gx, gy;
    const Localization l = localize(r, 100, 200, 2300);
    ASSERT_TRUE(gdal.project(l.lon, l.lat, 2300, gx, gy));
    EXPECT_NEAR(gx, 100.5, 1e-6);
    EXPECT_NEAR(gy, 200.5, 1e-6);
  }
}

TEST(Rpc, AnalyticJacobianMatchesFiniteDifferences) {
  const RpcModel r = read_rpc(testing::pleiades(2));
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  double worst = 0;
  for (int k = 0; k < 200; ++k) {
    const double lon = r.lon_off + u(rng) * r.lon_scale, lat = r.lat_off + u(rng) * r.lat_scale;
    const double h = r.height_off + u(rng) * r.height_scale;
    Eigen::Matrix<double, 2, 3> J;
    const Eigen::Vector2d p = r.project(lon, lat, h, J);
    EXPECT_EQ(p, r.project(lon, lat, h));
    // Central differences with steps of about 1e-5 of the normalised range.
    const double steps[3] = {1e-5 * r.lon_scale, 1e-5 * r.lat_scale, 1e-5 * r.height_scale};
    for (int c = 0; c < 3; ++c) {
      double a[3] = {lon, lat, h}, b[3] = {lon, lat, h};
      a[c] += steps[c], b[c] -= steps[c];
      const Eigen::Vector2d fd = (r.project(a[0], a[1], a[2]) - r.project(b[0], b[1], b[2])) / (2 * steps[c]);
      const double scale = std::max(1.0, J.col(c).norm());
      worst = std::max(worst, (fd - J.col(c)).norm() / scale);
    }
  }
  EXPECT_LT(worst, 1e-6);
}

TEST(Rpc, ProjectManyEqualsScalarProjection) {
  const RpcModel r = read_rpc(testing::pleiades(1));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  const int n = 1001;
  std::vector<double> lon(n), lat(n), h(n), x(n), y(n);
  for (int i = 0; i < n; ++i) {
    lon[i] = r.lon_off + u(rng) * r.lon_scale;
    lat[i] = r.lat_off + u(rng) * r.lat_scale;
    h[i] = r.height_off + u(rng) * r.height_scale;
  }
  project_many(r, lon, lat, h, x, y);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d p = r.project(lon[i], lat[i], h[i]);
    ASSERT_EQ(x[i], p.x());
    ASSERT_EQ(y[i], p.y());
  }
  std::vector<double> short_y(n - 1);
  EXPECT_NE(input_error([&] { project_many(r, lon, lat, h, x, short_y); }).find("same size"), std::string::npos);
}

// Round trips over the whole normalised validity cube of both images.
TEST(Rpc, LocalizeInvertsProjectOverTheValidityDomain) {
  for (const PairCase& c : kPair) {
    const RpcModel r = read_rpc(testing::pleiades(c.index));
    std::vector<double> lon, lat, h, x, y;
    for (int a = 0; a <= 8; ++a)
      for (int b = 0; b <= 8; ++b)
        for (int k = 0; k <= 4; ++k) {
          lon.push_back(r.lon_off + (-1 + a / 4.0) * r.lon_scale);
          lat.push_back(r.lat_off + (-1 + b / 4.0) * r.lat_scale);
          h.push_back(r.height_off + (-1 + k / 2.0) * r.height_scale);
        }
    x.resize(lon.size()), y.resize(lon.size());
    project_many(r, lon, lat, h, x, y);
    std::vector<double> lon2(lon.size()), lat2(lon.size());
    std::vector<LocalizeStatus> status(lon.size());
    const LocalizeSummary s = localize_many(r, x, y, h, lon2, lat2, status);
    EXPECT_EQ(s.points, static_cast<i64>(lon.size()));
    EXPECT_EQ(s.converged, s.points);
    EXPECT_EQ(s.failed, 0);
    EXPECT_LE(s.max_residual_px, 1e-9);
    EXPECT_LE(s.max_iterations_used, 10);
    double worst = 0;
    for (std::size_t i = 0; i < lon.size(); ++i)
      worst = std::max({worst, std::abs(lon2[i] - lon[i]), std::abs(lat2[i] - lat[i])});
    EXPECT_LT(worst, 1e-10) << "image " << c.index;
  }
}

// The batch path on a realistic batch (a grid over the image at 2200..2400 m,
// as `tessera bench rpc-localize` uses): every point converges in the SIMD
// chord steps (none takes the careful path, at most one step), and agrees
// with the careful scalar localize().
TEST(Rpc, LocalizeManyConvergesInOneChordStepOnTheRealImage) {
  const RpcModel r = read_rpc(testing::pleiades(1));
  std::vector<double> x, y, h;
  for (int j = 0; j < 120; ++j)
    for (int i = 0; i < 120; ++i) x.push_back(1023.0 * i / 119), y.push_back(1023.0 * j / 119), h.push_back(2200 + 200.0 * ((i + j) % 7) / 6);
  std::vector<double> lon(x.size()), lat(x.size());
  const LocalizeSummary s = localize_many(r, x, y, h, lon, lat);
  EXPECT_EQ(s.converged, static_cast<i64>(x.size()));
  EXPECT_EQ(s.careful, 0);
  EXPECT_LE(s.max_iterations_used, 1);
  EXPECT_LE(s.max_residual_px, 1e-9);
  double worst_px = 0, worst_deg = 0;
  for (std::size_t k = 0; k < x.size(); k += 7) {
    const Eigen::Vector2d q = r.project(lon[k], lat[k], h[k]);
    worst_px = std::max(worst_px, std::hypot(q.x() - x[k], q.y() - y[k]));
    const Localization l = localize(r, x[k], y[k], h[k]);
    worst_deg = std::max({worst_deg, std::abs(l.lon - lon[k]), std::abs(l.lat - lat[k])});
  }
  // 1e-9 px plus the rounding of lon/lat in degrees (rpc.hpp).
  EXPECT_LT(worst_px, 3e-9);
  EXPECT_LT(worst_deg, 1e-13);
  // 0.1 px, GDAL's default: the seed alone is enough.
  LocalizeOptions o;
  o.tolerance_px = 0.1;
  const LocalizeSummary loose = localize_many(r, x, y, h, lon, lat, {}, o);
  EXPECT_EQ(loose.converged, static_cast<i64>(x.size()));
  EXPECT_EQ(loose.max_iterations_used, 0);
  EXPECT_LT(loose.max_residual_px, 1e-3);
}

TEST(Rpc, LocalizationReportsNonConvergence) {
  const RpcModel r = read_rpc(testing::pleiades(1));
  LocalizeOptions o;
  o.max_iterations = 1;
  o.tolerance_px = 1e-12;
  const Localization l = localize(r, 500, 500, 2300, o);
  EXPECT_EQ(l.status, LocalizeStatus::NotConverged);
  EXPECT_FALSE(l.ok());
  EXPECT_GT(l.residual_px, 1e-12);
  std::vector<double> x{500}, y{500}, h{2300}, lon(1), lat(1);
  std::vector<LocalizeStatus> st(1);
  const LocalizeSummary s = localize_many(r, x, y, h, lon, lat, st, o);
  EXPECT_EQ(s.failed, 1);
  EXPECT_TRUE(std::isnan(lon[0]));
  EXPECT_EQ(st[0], LocalizeStatus::NotConverged);
  o.max_iterations = 0;
  EXPECT_NE(input_error([&] { localize(r, 1, 1, 1, o); }).find("max_iterations"), std::string::npos);
}

TEST(Rpc, CropAndBiasShiftTheImageCoordinates) {
  const RpcModel r = read_rpc(testing::pleiades(1));
  const double lon = 55.65, lat = -21.23, h = 2300;
  const Eigen::Vector2d p = r.project(lon, lat, h);
  const Eigen::Vector2d pc = crop(r, 100, 250).project(lon, lat, h);
  EXPECT_NEAR(pc.x(), p.x() - 100, 1e-9);
  EXPECT_NEAR(pc.y(), p.y() - 250, 1e-9);
  const Eigen::Vector2d pb = apply_bias(r, 0.75, -1.25).project(lon, lat, h);
  EXPECT_NEAR(pb.x(), p.x() + 0.75, 1e-9);
  EXPECT_NEAR(pb.y(), p.y() - 1.25, 1e-9);
}

TEST(Rpc, MetadataRoundTripIsLossless) {
  const RpcModel r = read_rpc(testing::pleiades(2));
  const RpcModel back = rpc_from_metadata(rpc_to_metadata(r), "round trip");
  EXPECT_EQ(back.line_off, r.line_off);
  EXPECT_EQ(back.lon_scale, r.lon_scale);
  EXPECT_EQ(back.line_num, r.line_num);
  EXPECT_EQ(back.line_den, r.line_den);
  EXPECT_EQ(back.samp_num, r.samp_num);
  EXPECT_EQ(back.samp_den, r.samp_den);
  EXPECT_EQ(back.err_bias, r.err_bias);
}

TEST(Rpc, RpbSidecarIsReadBackByGdal) {
  const testing::TempDir dir("geometry-rpb");
  const RpcModel r = crop(read_rpc(testing::pleiades(1)), 10, 20);
  // A small GeoTIFF without RPC, plus our .RPB beside it.
  GDALAllRegister();
  const auto tif = dir / "chip.tif";
  GDALDatasetH ds = GDALCreate(GDALGetDriverByName("GTiff"), tif.c_str(), 8, 8, 1, GDT_Byte, nullptr);
  ASSERT_NE(ds, nullptr);
  GDALClose(ds);
  write_rpb(r, dir / "chip.RPB");
  EXPECT_FALSE(std::filesystem::exists(dir / ("chip.RPB.partial-" + std::to_string(::getpid()))));
  const RpcModel back = read_rpc(tif);
  EXPECT_NEAR(back.samp_off, r.samp_off, 1e-9);
  EXPECT_NEAR(back.line_off, r.line_off, 1e-9);
  EXPECT_NEAR(back.lat_off, r.lat_off, 1e-12);
  for (int i = 0; i < 20; ++i) {
    EXPECT_NEAR(back.line_num[i], r.line_num[i], 1e-12 * std::max(1.0, std::abs(r.line_num[i])));
    EXPECT_NEAR(back.samp_den[i], r.samp_den[i], 1e-12 * std::max(1.0, std::abs(r.samp_den[i])));
  }
  const Eigen::Vector2d a = r.project(55.65, -21.23, 2300), b = back.project(55.65, -21.23, 2300);
  EXPECT_LT((a - b).norm(), 1e-8);
}

TEST(Rpc, ReadsDigitalGlobeXml) {
  const testing::TempDir dir("geometry-dgxml");
  const RpcModel r = read_rpc(testing::pleiades(2));
  auto list = [](const std::array<double, 20>& c) {
    std::ostringstream s;
    s << std::setprecision(17);
    for (int i = 0; i < 20; ++i) s << (i ? " " : "") << c[i];
    return s.str();
  };
  const auto xml = dir / "image.XML";
  {
    std::ofstream out(xml);
    out << std::setprecision(17) << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<isd><RPB><SATID>WV03</SATID>"
        << "<IMAGE><ERRBIAS>3.5</ERRBIAS><ERRRAND>0.2</ERRRAND>"
        << "<LINEOFFSET>" << r.line_off << "</LINEOFFSET><SAMPOFFSET>" << r.samp_off << "</SAMPOFFSET>"
        << "<LATOFFSET>" << r.lat_off << "</LATOFFSET><LONGOFFSET>" << r.lon_off << "</LONGOFFSET>"
        << "<HEIGHTOFFSET>" << r.height_off << "</HEIGHTOFFSET><LINESCALE>" << r.line_scale << "</LINESCALE>"
        << "<SAMPSCALE>" << r.samp_scale << "</SAMPSCALE><LATSCALE>" << r.lat_scale << "</LATSCALE>"
        << "<LONGSCALE>" << r.lon_scale << "</LONGSCALE><HEIGHTSCALE>" << r.height_scale << "</HEIGHTSCALE>"
        << "<LINENUMCOEFList><LINENUMCOEF>" << list(r.line_num) << "</LINENUMCOEF></LINENUMCOEFList>"
        << "<LINEDENCOEFList><LINEDENCOEF>" << list(r.line_den) << "</LINEDENCOEF></LINEDENCOEFList>"
        << "<SAMPNUMCOEFList><SAMPNUMCOEF>" << list(r.samp_num) << "</SAMPNUMCOEF></SAMPNUMCOEFList>"
        << "<SAMPDENCOEFList><SAMPDENCOEF>" << list(r.samp_den) << "</SAMPDENCOEF></SAMPDENCOEFList>"
        << "</IMAGE></RPB></isd>\n";
  }
  const RpcModel back = read_rpc_digitalglobe_xml(xml);
  EXPECT_EQ(back.line_num, r.line_num);
  EXPECT_EQ(back.samp_den, r.samp_den);
  EXPECT_EQ(back.samp_off, r.samp_off);
  EXPECT_EQ(back.err_bias, 3.5);
  // An element missing: the message names the file and the element.
  {
    std::ofstream out(dir / "bad.XML");
    out << "<isd><RPB><IMAGE><LINEOFFSET>1</LINEOFFSET></IMAGE></RPB></isd>";
  }
  const std::string msg = input_error([&] { read_rpc_digitalglobe_xml(dir / "bad.XML"); });
  EXPECT_NE(msg.find("bad.XML"), std::string::npos) << msg;
  EXPECT_NE(msg.find("SAMPOFFSET"), std::string::npos) << msg;
}

// Malformed RPCs: every error names the source and the field.
TEST(Rpc, MalformedRpcMetadataGivesClearErrors) {
  const Metadata good = rpc_to_metadata(read_rpc(testing::pleiades(1)));
  auto with = [&](const std::string& key, const std::string& value) {
    Metadata md = good;
    for (auto& [k, v] : md)
      if (k == key) v = value;
    return md;
  };
  auto without = [&](const std::string& key) {
    Metadata md;
    for (const auto& kv : good)
      if (kv.first != key) md.push_back(kv);
    return md;
  };
  auto expect_error = [&](const Metadata& md, const std::string& field) {
    const std::string msg = input_error([&] { rpc_from_metadata(md, "some.tif"); });
    EXPECT_NE(msg.find("some.tif"), std::string::npos) << msg;
    EXPECT_NE(msg.find(field), std::string::npos) << "expected '" << field << "' in: " << msg;
  };
  expect_error(without("LAT_OFF"), "LAT_OFF");
  expect_error(with("LINE_SCALE", "0"), "LINE_SCALE");
  expect_error(with("HEIGHT_SCALE", "-3"), "HEIGHT_SCALE");
  expect_error(with("SAMP_OFF", "abc"), "SAMP_OFF");
  expect_error(with("LINE_OFF", "nan"), "LINE_OFF");
  expect_error(with("LINE_NUM_COEFF", "1 2 3"), "LINE_NUM_COEFF");
  std::string nan_coeffs = "1";
  for (int i = 1; i < 20; ++i) nan_coeffs += i == 7 ? " nan" : " 0";
  expect_error(with("SAMP_NUM_COEFF", nan_coeffs), "SAMP_NUM_COEFF");
  // A denominator 1 + 2 L vanishes at L = -1/2, inside the validity cube.
  std::string vanishing = "1 2";
  for (int i = 2; i < 20; ++i) vanishing += " 0";
  expect_error(with("LINE_DEN_COEFF", vanishing), "LINE_DEN_COEFF");
  // Units after a number are accepted, as GDAL passes them from _RPC.TXT.
  EXPECT_NO_THROW(rpc_from_metadata(with("LINE_OFF", "19403.5 pixels"), "units"));
  // Files: missing, and without RPC.
  EXPECT_NE(input_error([] { read_rpc("/nonexistent/x.tif"); }).find("/nonexistent/x.tif"), std::string::npos);
  const testing::TempDir dir("geometry-norpc");
  GDALAllRegister();
  const auto tif = dir / "plain.tif";
  GDALClose(GDALCreate(GDALGetDriverByName("GTiff"), tif.c_str(), 4, 4, 1, GDT_Byte, nullptr));
  EXPECT_NE(input_error([&] { read_rpc(tif); }).find("no RPC"), std::string::npos);
}

}  // namespace
}  // namespace tessera::geometry
