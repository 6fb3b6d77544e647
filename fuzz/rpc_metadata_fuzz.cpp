// Fuzz target: RPC coefficients from metadata (geometry/rpc.hpp
// rpc_from_metadata: the numbers GDAL hands over from RPC tags, .RPB and
// _RPC.TXT). The input is "KEY: value" lines, as an _RPC.TXT holds them; a
// model that passes is then projected and localized once.
#include <sstream>
#include <string>

#include "fuzz_input.hpp"
#include "tessera/geometry/rpc.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  tessera::Metadata md;
  std::istringstream in{std::string(tessera::fuzz::text_of(data, size))};
  std::string line;
  while (std::getline(in, line)) {
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string value = line.substr(colon + 1);
    value.erase(0, value.find_first_not_of(' '));
    md.emplace_back(line.substr(0, colon), value);
  }
  tessera::fuzz::expect_refusal_or_success([&] {
    const tessera::geometry::RpcModel rpc = tessera::geometry::rpc_from_metadata(md, "fuzz_RPC.TXT");
    const Eigen::Vector2d p = rpc.project(rpc.lon_off, rpc.lat_off, rpc.height_off);
    (void)tessera::geometry::localize(rpc, p.x(), p.y(), rpc.height_off);
  });
  return 0;
}
