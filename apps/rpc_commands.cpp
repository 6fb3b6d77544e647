// `tessera rpc ...`: RPC camera tools over stdin/stdout (geometry module).
//
//   tessera rpc project IMAGE       stdin "lon lat h"        -> stdout "x y"
//   tessera rpc localize IMAGE      stdin "x y h"            -> stdout "lon lat"
//   tessera rpc triangulate I1 I2   stdin "x1 y1 x2 y2"      -> stdout "lon lat h residual_px"
//   tessera rpc angles I1 [I2] [--at LON LAT H]              -> JSON on stdout
//
// IMAGE is anything GDAL reads with an RPC (GeoTIFF tags, .RPB, _RPC.TXT,
// NITF) or a DigitalGlobe .XML. Image coordinates use the project's
// convention: the centre of the top-left pixel is (0, 0) (GDAL's RPC
// transformer reports them 0.5 larger). Blank lines and lines starting with
// '#' are skipped. A malformed line is an error naming its line number; points
// that fail (no convergence) print "nan" and make the command exit non-zero
// after all lines are processed.
#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "commands.hpp"
#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/geometry/triangulation.hpp"
#include "tessera/geometry/viewing.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::app {

namespace {

using geometry::RpcModel;

RpcModel load_rpc(const std::string& path) {
  std::string lower = path;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower.size() > 4 && lower.substr(lower.size() - 4) == ".xml") return geometry::read_rpc_digitalglobe_xml(path);
  return geometry::read_rpc(path);
}

// Reads whitespace-separated lines of `count` numbers from stdin and calls
// f(values) for each; `what` names the expected fields for errors.
template <class F>
void for_each_line(int count, const char* what, F&& f) {
  std::string line;
  long number = 0;
  while (std::getline(std::cin, line)) {
    ++number;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream in(line);
    std::vector<double> v;
    std::string token;
    while (in >> token) {
      char* end = nullptr;
      const double d = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0')
        fail_input("stdin line ", number, ": '", printable(token), "' is not a number (expected '", what, "')");
      v.push_back(d);
    }
    if (static_cast<int>(v.size()) != count)
      fail_input("stdin line ", number, ": ", v.size(), " numbers, expected ", count, " ('", what, "')");
    f(v);
  }
}

void report_failures(long failed, long total, const char* what) {
  if (failed > 0) fail_input(failed, " of ", total, " points could not be ", what, " (printed as nan)");
}

void register_project(CLI::App& rpc) {
  auto* cmd = rpc.add_subcommand("project", "Project 'lon lat h' lines (stdin) to 'x y' pixels (stdout)");
  auto image = std::make_shared<std::string>();
  cmd->add_option("image", *image, "Image with an RPC (GeoTIFF, .RPB, _RPC.TXT, NITF) or a DigitalGlobe .XML")
      ->required();
  cmd->callback([image] {
    const RpcModel r = load_rpc(*image);
    long line = 0;
    for_each_line(3, "lon lat h", [&](const std::vector<double>& v) {
      ++line;
      if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]))
        fail_input("point ", line, " (", v[0], ", ", v[1], ", ", v[2], "): lon, lat and h must be finite numbers");
      if (std::abs(v[1]) > 90 || std::abs(v[0]) > 360)
        fail_input("point ", line, " (", v[0], ", ", v[1], ", ", v[2], "): latitude must lie in [-90, 90] and "
                   "longitude in [-360, 360] degrees");
      const Eigen::Vector2d p = r.project(v[0], v[1], v[2]);
      std::printf("%.9f %.9f\n", p.x(), p.y());
    });
  });
}

void register_localize(CLI::App& rpc) {
  auto* cmd = rpc.add_subcommand("localize", "Localize 'x y h' lines (stdin) to 'lon lat' (stdout)");
  auto image = std::make_shared<std::string>();
  cmd->add_option("image", *image, "Image with an RPC or a DigitalGlobe .XML")->required();
  cmd->callback([image] {
    const RpcModel r = load_rpc(*image);
    long failed = 0, total = 0;
    for_each_line(3, "x y h", [&](const std::vector<double>& v) {
      ++total;
      const geometry::Localization l = geometry::localize(r, v[0], v[1], v[2]);
      if (l.ok()) {
        std::printf("%.14f %.14f\n", l.lon, l.lat);
      } else {
        ++failed;
        std::printf("nan nan\n");
        std::fprintf(stderr, "tessera rpc localize: point %ld (%g, %g, %g): %s, residual %g px\n", total, v[0], v[1],
                     v[2], geometry::to_string(l.status), l.residual_px);
      }
    });
    report_failures(failed, total, "localized");
  });
}

void register_triangulate(CLI::App& rpc) {
  auto* cmd = rpc.add_subcommand("triangulate",
                                 "Triangulate 'x1 y1 x2 y2' lines (stdin) to 'lon lat h residual_px' (stdout)");
  auto images = std::make_shared<std::vector<std::string>>();
  cmd->add_option("images", *images, "The two images (with RPCs)")->required()->expected(2);
  cmd->callback([images] {
    const RpcModel r1 = load_rpc((*images)[0]), r2 = load_rpc((*images)[1]);
    long failed = 0, total = 0;
    for_each_line(4, "x1 y1 x2 y2", [&](const std::vector<double>& v) {
      ++total;
      const geometry::Triangulation t = geometry::triangulate(r1, r2, {v[0], v[1]}, {v[2], v[3]});
      if (t.ok()) {
        std::printf("%.14f %.14f %.9f %.3e\n", t.lon, t.lat, t.h, t.residual_px);
      } else {
        ++failed;
        std::printf("nan nan nan nan\n");
        std::fprintf(stderr, "tessera rpc triangulate: point %ld: %s\n", total, geometry::to_string(t.status));
      }
    });
    report_failures(failed, total, "triangulated");
  });
}

void register_angles(CLI::App& rpc) {
  auto* cmd = rpc.add_subcommand("angles",
                                 "Satellite azimuth/elevation of one or two images at a ground point, and their "
                                 "intersection angle (JSON)");
  struct Args {
    std::vector<std::string> images;
    std::vector<double> at;
    double orbit_km = 694;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("images", a->images, "One or two images (with RPCs)")->required()->expected(1, 2);
  cmd->add_option("--at", a->at, "Ground point LON LAT H (default: the first image's centre pixel at its RPC "
                                 "HEIGHT_OFF)")
      ->expected(3);
  cmd->add_option("--orbit-km", a->orbit_km, "Nominal orbit altitude for the off-nadir estimate (km)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->callback([a] {
    std::vector<RpcModel> rpcs;
    for (const auto& p : a->images) rpcs.push_back(load_rpc(p));
    double lon, lat, h;
    if (!a->at.empty()) {
      lon = a->at[0], lat = a->at[1], h = a->at[2];
    } else {
      RasterInfo info;
      try {
        info = raster::GdalSource::open(a->images[0])->info();
      } catch (const InputError& e) {
        fail_input(e.what(), " (to find the centre pixel of ", a->images[0], "; or give --at LON LAT H)");
      }
      const double cx = 0.5 * static_cast<double>(info.width - 1), cy = 0.5 * static_cast<double>(info.height - 1);
      h = rpcs[0].height_off;
      const geometry::Localization l = geometry::localize(rpcs[0], cx, cy, h);
      if (!l.ok()) fail_input(a->images[0], ": cannot localize the centre pixel (", geometry::to_string(l.status), ")");
      lon = l.lon, lat = l.lat;
    }
    geometry::ViewingOptions o;
    o.orbit_altitude_m = a->orbit_km * 1000.0;
    nlohmann::json out;
    out["point"] = {{"lon", lon}, {"lat", lat}, {"h", h}};
    out["images"] = nlohmann::json::array();
    for (std::size_t i = 0; i < rpcs.size(); ++i) {
      const geometry::ViewDirection v = geometry::satellite_direction(rpcs[i], lon, lat, h, o);
      out["images"].push_back({{"image", a->images[i]},
                               {"azimuth_deg", v.azimuth_deg},
                               {"elevation_deg", v.elevation_deg},
                               {"zenith_deg", v.zenith_deg},
                               {"off_nadir_deg", v.off_nadir_deg}});
    }
    if (rpcs.size() == 2) out["intersection_angle_deg"] = geometry::intersection_angle(rpcs[0], rpcs[1], lon, lat, h, o);
    std::cout << out.dump(2) << std::endl;
  });
}

}  // namespace

void register_rpc_commands(CLI::App& app) {
  auto* rpc = app.add_subcommand("rpc", "RPC camera tools: project, localize, triangulate, angles");
  rpc->require_subcommand(1);
  register_project(*rpc);
  register_localize(*rpc);
  register_triangulate(*rpc);
  register_angles(*rpc);
}

}  // namespace tessera::app
