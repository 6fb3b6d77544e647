// Fuzz target: the AOI polygon reader (raster/aoi_polygon.hpp, through OGR)
// on GeoJSON; the KML seeds go through the same code after OGR.
#include "fuzz_input.hpp"
#include "tessera/raster/aoi_polygon.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const bool kml = size > 0 && tessera::fuzz::text_of(data, size).find("<kml") != std::string_view::npos;
  const auto path = tessera::fuzz::scratch_file(kml ? "aoi.kml" : "aoi.geojson", data, size);
  tessera::fuzz::expect_refusal_or_success([&] { (void)tessera::raster::read_aoi_polygon(path); });
  return 0;
}
