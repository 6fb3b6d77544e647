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

namespace {
class FunctionKernel final : public TileKernel {
 public:
  FunctionKernel(KernelSpec spec, KernelFunction fn) : spec_(std::move(spec)), fn_(std::move(fn)) {}
  const KernelSpec& spec() const override { return spec_; }
  void run(const TileContext& ctx, const TileInputs& in, const TileOutputs& out,
           std::span<std::byte> scratch) const override {
    fn_(ctx, in, out, scratch);
  }

 private:
  KernelSpec spec_;
  KernelFunction fn_;
};
}  // namespace

std::unique_ptr<TileKernel> make_kernel(KernelSpec spec, KernelFunction run) {
  TESSERA_ASSERT(static_cast<bool>(run), "make_kernel: empty function for kernel '", spec.name, "'");
  return std::make_unique<FunctionKernel>(std::move(spec), std::move(run));
}

}  // namespace tessera
