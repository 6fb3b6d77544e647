// The geometry component from an outside project: the analytic UTM, and an
// RPC read that goes through tessera::raster (and GDAL) underneath. Exits 0
// only when both behave.
#include <tessera/core/error.hpp>
#include <tessera/geometry/crs.hpp>
#include <tessera/geometry/rpc.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>

int main(int argc, char** argv) {
  using namespace tessera;
  const std::filesystem::path dir = argc > 1 ? argv[1] : ".";
  const geometry::UtmZone zone = geometry::utm_zone_for(5.0, 60.0);
  if (zone.number != 32) {
    std::fprintf(stderr, "(5 E, 60 N) is in 32V, got zone %d\n", zone.number);
    return 1;
  }
  const geometry::UtmProjection utm(zone);
  const Eigen::Vector2d en = utm.to_grid(5.0, 60.0);
  const Eigen::Vector2d back = utm.to_geodetic(en.x(), en.y());
  if (std::abs(back.x() - 5.0) > 1e-9 || std::abs(back.y() - 60.0) > 1e-9) {
    std::fprintf(stderr, "UTM round trip failed\n");
    return 1;
  }
  // Not an image: GDAL, reached through raster, must refuse it by name.
  const std::filesystem::path text = dir / "not_an_image.tif";
  std::FILE* f = std::fopen(text.c_str(), "w");
  if (!f) return 1;
  std::fputs("text\n", f);
  std::fclose(f);
  try {
    geometry::read_rpc(text);
  } catch (const InputError& e) {
    std::printf("UTM %s ok; read_rpc refused a text file: %s\n", zone.name().c_str(), e.what());
    return 0;
  }
  std::fprintf(stderr, "read_rpc accepted a text file\n");
  return 1;
}
