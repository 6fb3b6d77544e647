#include "tessera/core/kernel.hpp"

namespace tessera {

const AnyView& TileInputs::view(int port, int band) const {
  TESSERA_ASSERT(port >= 0 && port < ports(), "input port ", port, " of ", ports());
  const auto& bands = ports_[static_cast<std::size_t>(port)];
  TESSERA_ASSERT(band >= 0 && band < static_cast<int>(bands.size()), "band ", band, " of input port ", port);
  return bands[static_cast<std::size_t>(band)];
}

const AnyView& TileOutputs::view(int port, int band) const {
  TESSERA_ASSERT(port >= 0 && port < ports(), "output port ", port, " of ", ports());
  const auto& bands = ports_[static_cast<std::size_t>(port)];
  TESSERA_ASSERT(band >= 0 && band < static_cast<int>(bands.size()), "band ", band, " of output port ", port);
  return bands[static_cast<std::size_t>(band)];
}

}  // namespace tessera
