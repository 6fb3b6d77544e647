// Fuzz target: a tile store file (core/tile_store.hpp: the index at its end,
// each tile's compressed blob and checksum): opened, every tile read.
#include "fuzz_input.hpp"
#include "tessera/core/tile_store.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = tessera::fuzz::scratch_file("tiles.store", data, size);
  tessera::fuzz::expect_refusal_or_success([&] {
    const tessera::TileStoreReader reader(path);
    for (const std::int64_t id : reader.ids()) (void)reader.get(id);
  });
  return 0;
}
