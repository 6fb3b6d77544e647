// What every fuzz target shares (fuzz/README.md says how they run).
//
// A target is LLVMFuzzerTestOneInput(data, size) over one of our parsers:
// any input must either parse or be refused with tessera::InputError; any
// other exception, a crash, a hang or (under the sanitizers) a memory error
// is a finding. expect_refusal_or_success() runs the parser and lets only
// InputError pass (TESSERA_FUZZ_VERBOSE=1: says which). Parsers that read files get the input through
// scratch_file(): one file per process and target, rewritten per input.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "tessera/core/error.hpp"

namespace tessera::fuzz {

inline std::string_view text_of(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// The input as the file <TMPDIR>/tessera-fuzz-<pid>-<name> (the extension in
// `name` is what some readers go by); the same path every call.
inline std::filesystem::path scratch_file(const std::string& name, const std::uint8_t* data, std::size_t size) {
  static const std::filesystem::path dir = [] {
    const char* t = std::getenv("TMPDIR");
    return std::filesystem::path(t && *t ? t : "/tmp");
  }();
  const std::filesystem::path path = dir / ("tessera-fuzz-" + std::to_string(::getpid()) + "-" + name);
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data),
                                                                static_cast<std::streamsize>(size));
  return path;
}

template <class F>
void expect_refusal_or_success(F&& parse) {
  // TESSERA_FUZZ_VERBOSE=1 says which inputs parse (to check the seeds).
  static const bool verbose = std::getenv("TESSERA_FUZZ_VERBOSE") != nullptr;
  try {
    parse();
  } catch (const InputError& e) {  // a clear refusal: what bad input must get
    if (verbose) std::fprintf(stderr, "refused: %s\n", e.what());
    return;
  }
  if (verbose) std::fprintf(stderr, "parsed\n");
}

}  // namespace tessera::fuzz
