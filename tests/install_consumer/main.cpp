// A custom kernel (a 3x3 maximum) streamed over a chip file by an outside
// project. Exits 0 only when every pixel is right.
#include <tessera/core/chip_file.hpp>
#include <tessera/core/stream.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>

int main(int argc, char** argv) {
  using namespace tessera;
  const std::filesystem::path dir = argc > 1 ? argv[1] : ".";
  ChipInfo info;
  info.width = 777;
  info.height = 555;
  info.type = PixelType::U16;
  auto in = ChipFile::create(dir / "in.chip", info);
  Image<std::uint16_t> pixels(777, 555);
  for (i64 y = 0; y < 555; ++y)
    for (i64 x = 0; x < 777; ++x) pixels(x, y) = static_cast<std::uint16_t>((x * 7919 + y * 104729) % 1000);
  in->write<std::uint16_t>(0, pixels.cview());
  in->commit();

  const Kernel<> kernel{
      .spec = {.name = "max3x3",
               .halo = 1,
               .inputs = {{.name = "in", .type = PixelType::U16}},
               .outputs = {{.name = "out", .type = PixelType::U16}}},
      .run = [](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
        const auto src = in.get<std::uint16_t>(0);
        const auto dst = out.get<std::uint16_t>(0);
        for (i64 y = ctx.tile.core.y; y < ctx.tile.core.bottom(); ++y)
          for (i64 x = ctx.tile.core.x; x < ctx.tile.core.right(); ++x) {
            std::uint16_t m = 0;
            for (i64 dy = -1; dy <= 1; ++dy)
              for (i64 dx = -1; dx <= 1; ++dx) m = std::max(m, src(x + dx, y + dy));
            dst(x, y) = m;
          }
      }};
  auto source = ChipFile::open(dir / "in.chip");
  auto out = ChipFile::create(dir / "out.chip", info);
  StreamOptions opt;
  opt.tile_width = opt.tile_height = 128;
  opt.memory_budget = 8 << 20;
  const StreamSummary s = stream(kernel, {source.get()}, {out.get()}, opt);
  out->commit();
  const Image<std::uint16_t> got = ChipFile::open(dir / "out.chip")->read_image<std::uint16_t>(0, info.extent());
  for (i64 y = 0; y < 555; ++y)
    for (i64 x = 0; x < 777; ++x) {
      std::uint16_t m = 0;
      for (i64 dy = -1; dy <= 1; ++dy)
        for (i64 dx = -1; dx <= 1; ++dx)
          m = std::max(m, pixels(std::clamp<i64>(x + dx, 0, 776), std::clamp<i64>(y + dy, 0, 554)));
      if (got(x, y) != m) {
        std::fprintf(stderr, "wrong pixel at %lld,%lld\n", static_cast<long long>(x), static_cast<long long>(y));
        return 1;
      }
    }
  std::printf("%s\n", s.brief().c_str());
  return 0;
}
