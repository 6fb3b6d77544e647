#include "tessera/stereo/hillshade.hpp"

#include <cmath>
#include <limits>
#include <numbers>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/raster/quicklook.hpp"
#include "tessera/stereo/dsm_files.hpp"

namespace tessera::stereo {

StreamSummary hillshade(const RasterSource& heights, double dx, double dy, RasterSink& out,
                        const StreamOptions& stream_options) {
  if (!(dx > 0) || !(std::abs(dy) > 0)) fail_input("hillshade: the cell size ", dx, " x ", dy, " must be non-zero");
  constexpr double kAzimuth = 315 * std::numbers::pi / 180, kElevation = 45 * std::numbers::pi / 180;
  // The sun's direction (east, north, up).
  const double se = std::sin(kAzimuth) * std::cos(kElevation), sn = std::cos(kAzimuth) * std::cos(kElevation),
               su = std::sin(kElevation);
  const double cell_x = dx, cell_y = std::abs(dy);
  Kernel<> kernel{
      .spec = {.name = "hillshade", .halo = 1, .inputs = {{.name = "heights", .edge = EdgePolicy::Nodata}},
               .outputs = {{.name = "shade"}}},
      .run = [=](const auto& ctx, const TileInputs& in, const TileOutputs& o) {
        const View<const float> h = in.get<float>(0);
        const View<float> dst = o.get<float>(0);
        const Rect& core = ctx.tile.core;
        for (i64 y = core.y; y < core.bottom(); ++y)
          for (i64 x = core.x; x < core.right(); ++x) {
            // Rows go south: north is y - 1.
            const double ge = (double(h(x + 1, y)) - double(h(x - 1, y))) / (2 * cell_x);
            const double gn = (double(h(x, y - 1)) - double(h(x, y + 1))) / (2 * cell_y);
            const double len = std::sqrt(ge * ge + gn * gn + 1);
            const double shade = (-ge * se - gn * sn + su) / len;
            dst(x, y) = std::isfinite(shade) && std::isfinite(h(x, y)) ? static_cast<float>(std::max(0.0, shade))
                                                                        : std::numeric_limits<float>::quiet_NaN();
          }
      }};
  return stream(kernel, {&heights}, {&out}, stream_options);
}

void write_hillshade_png(const RasterSource& heights, double dx, double dy, const std::filesystem::path& png,
                         const StreamOptions& stream_options) {
  const RasterInfo info = heights.info();
  auto chip = dsm_files::scratch_chip(png, "shade", info.width, info.height, PixelType::F32);
  StreamOptions so = stream_options;
  so.extent = Rect{0, 0, info.width, info.height};
  hillshade(heights, dx, dy, *chip, so);
  raster::QuicklookOptions q;
  q.low_value = 0;
  q.high_value = 1;
  q.source_name = "hillshade of " + heights.describe();
  raster::write_quicklook(*chip, png, q);
}

}  // namespace tessera::stereo
