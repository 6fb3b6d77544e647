// Fuzz target: the DigitalGlobe RPC .XML reader (geometry/rpc.hpp
// read_rpc_digitalglobe_xml, over raster/metadata.hpp read_xml_elements).
#include "fuzz_input.hpp"
#include "tessera/geometry/rpc.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = tessera::fuzz::scratch_file("rpc.XML", data, size);
  tessera::fuzz::expect_refusal_or_success([&] { (void)tessera::geometry::read_rpc_digitalglobe_xml(path); });
  return 0;
}
