// Fuzz target: a keypoint file (geometry/keypoint_grid.hpp), as `tessera
// run`'s adjust and rectify stages and `tessera keypoints --info` read it,
// then a query of its keypoints. The file ends with a checksum, which a
// mutated input almost never matches: inputs whose first byte is odd get
// the right checksum written over their last 8 bytes, so that the fuzzer
// also reaches the structural checks behind it.
#include <cstring>
#include <string>

#include "fuzz_input.hpp"
#include "tessera/core/file_digest.hpp"
#include "tessera/geometry/keypoint_grid.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  if (size > 8 && (data[0] & 1) != 0) {
    bytes[0] = 'T';
    const std::uint64_t hash = tessera::hash_bytes(bytes.data(), bytes.size() - 8);
    std::memcpy(bytes.data() + bytes.size() - 8, &hash, 8);
  }
  tessera::fuzz::expect_refusal_or_success([&] {
    const tessera::geometry::KeypointGrid g = tessera::geometry::parse_keypoint_grid(bytes, "fuzz.kp", data[0] % 7);
    g.inside(tessera::Rect{0, 0, g.width / 2 + 1, g.height / 2 + 1}, 50);
    for (std::size_t w = 0; w < g.windows.size(); ++w) g.window_keypoints(w, 3);
  });
  return 0;
}
