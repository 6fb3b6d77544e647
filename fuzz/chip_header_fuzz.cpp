// Fuzz target: opening a chip file (core/chip_file.hpp: the header, its
// checksum, the layout it claims against the file's size) and reading its
// first block, as every reader of a chip does.
#include <algorithm>

#include "fuzz_input.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/image.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = tessera::fuzz::scratch_file("header.chip", data, size);
  tessera::fuzz::expect_refusal_or_success([&] {
    const auto chip = tessera::ChipFile::open(path);
    const tessera::ChipInfo& info = chip->chip_info();
    const tessera::Rect first{0, 0, std::min<tessera::i64>(info.width, 64), std::min<tessera::i64>(info.height, 64)};
    tessera::visit_pixel_type(info.type, [&](auto zero) {
      using T = decltype(zero);
      tessera::Image<T> pixels(first);
      for (int b = 0; b < info.bands; ++b) chip->read(b, first, tessera::AnyView::of(pixels.view()));
    });
  });
  return 0;
}
