// Whether this test binary runs under a sanitizer (the asan and tsan
// presets, scripts/sanitize.sh). Their shadow memory, quarantine and
// allocator metadata are resident memory the tool does not own, so a test
// that bounds the process's peak RSS by what the tool declares skips that
// check here: the release build runs it.
#pragma once

namespace tessera::testing {

constexpr bool under_sanitizer() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  return true;
#else
  return false;
#endif
}

}  // namespace tessera::testing
