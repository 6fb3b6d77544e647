// Fuzz target: the DigitalGlobe .IMD parser (stereo/prepare imd.hpp), and
// the acquisition time it yields as days.
#include "fuzz_input.hpp"
#include "tessera/stereo/imd.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  tessera::fuzz::expect_refusal_or_success([&] {
    const tessera::stereo::ImdMetadata imd = tessera::stereo::parse_imd(tessera::fuzz::text_of(data, size), "fuzz.IMD");
    (void)imd;
  });
  return 0;
}
