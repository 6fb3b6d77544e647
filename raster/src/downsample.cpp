#include "tessera/raster/downsample.hpp"

#include <cmath>
#include <limits>
#include <vector>

#include "tessera/core/error.hpp"

namespace tessera::raster {

namespace {

void check_factor(i64 factor) {
  if (factor < 1 || factor > 64) fail_input("box downsampling: factor ", factor, " must lie in 1..64");
}

}  // namespace

Rect downsampled_size(i64 width, i64 height, i64 factor) {
  check_factor(factor);
  return Rect{0, 0, (width + factor - 1) / factor, (height + factor - 1) / factor};
}

Kernel<> box_downsample_kernel(i64 factor, std::optional<double> nodata) {
  check_factor(factor);
  const bool has_nodata = nodata.has_value();
  const float skip = has_nodata ? static_cast<float>(*nodata) : 0.0f;
  return Kernel<>{
      .spec = {.name = "box_downsample",
               .inputs = {{.name = "fine", .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .outputs = {{.name = "coarse"}}},
      .plan =
          [factor](const PlanContext& p) {
            const Rect& c = p.tile.core;
            TilePlan plan;
            plan.windows = {Rect{c.x * factor, c.y * factor, c.width * factor, c.height * factor}};
            return plan;
          },
      .run =
          [factor, has_nodata, skip](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
            const View<const float> fine = in.get<float>(0);
            const View<float> coarse = out.get<float>(0);
            const Rect& c = ctx.tile.core;
            std::vector<double> sum(static_cast<std::size_t>(c.width));
            std::vector<i64> count(static_cast<std::size_t>(c.width));
            for (i64 j = c.y; j < c.bottom(); ++j) {
              std::fill(sum.begin(), sum.end(), 0.0);
              std::fill(count.begin(), count.end(), 0);
              for (i64 y = j * factor; y < (j + 1) * factor; ++y) {
                const float* row = &fine(c.x * factor, y);
                for (i64 k = 0; k < c.width * factor; ++k) {
                  const float v = row[k];
                  if (!std::isfinite(v) || (has_nodata && v == skip)) continue;
                  sum[static_cast<std::size_t>(k / factor)] += v;
                  ++count[static_cast<std::size_t>(k / factor)];
                }
              }
              for (i64 i = 0; i < c.width; ++i) {
                const auto n = count[static_cast<std::size_t>(i)];
                coarse(c.x + i, j) = n ? static_cast<float>(sum[static_cast<std::size_t>(i)] / double(n))
                                       : std::numeric_limits<float>::quiet_NaN();
              }
            }
          }};
}

StreamSummary box_downsample(const RasterSource& src, int band, RasterSink& dst, i64 factor,
                             const StreamOptions& options) {
  const RasterInfo si = src.info(), di = dst.info();
  if (band < 0 || band >= si.bands)
    fail_input("box downsampling of ", src.describe(), ": band ", band, " out of range (", si.bands,
               " bands, 0-based)");
  const Rect size = downsampled_size(si.width, si.height, factor);
  if (di.width != size.width || di.height != size.height || di.type != PixelType::F32 || di.bands != 1)
    fail_input("box downsampling of ", src.describe(), " by ", factor, ": the output ", dst.describe(),
               " must be one f32 band of ", size.width, " x ", size.height);
  Kernel<> k = box_downsample_kernel(factor, is_floating(si.type) ? std::nullopt : si.nodata);
  k.spec.inputs[0].first_band = band;
  StreamOptions so = options;
  so.extent = size;
  return stream(k, {&src}, {&dst}, so);
}

}  // namespace tessera::raster
