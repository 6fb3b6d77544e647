// Fuzz target: the `tessera run` configuration (stereo/pipeline
// pipeline_config.hpp) from JSON text: parsed, resolved, and the resolved
// form parsed back (it must give the same configuration).
#include <cstdlib>

#include <nlohmann/json.hpp>

#include "fuzz_input.hpp"
#include "tessera/stereo/pipeline_config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const nlohmann::json j = nlohmann::json::parse(tessera::fuzz::text_of(data, size), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return 0;  // not JSON: read_pipeline_config refuses it before the parser sees it
  tessera::fuzz::expect_refusal_or_success([&] {
    const tessera::stereo::PipelineConfig c = tessera::stereo::parse_pipeline_config(j, "/fuzz", "run.json");
    const nlohmann::json resolved = c.to_json();
    if (tessera::stereo::parse_pipeline_config(resolved, "/elsewhere", "resolved.json").to_json() != resolved) std::abort();
  });
  return 0;
}
