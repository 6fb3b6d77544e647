// The message of the tessera::InputError that f throws, "" when it throws
// none (another exception escapes to the test).
#pragma once

#include <string>

#include "tessera/core/error.hpp"

namespace tessera::testing {

template <class F>
std::string input_error(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.message();
  }
  return "";
}

}  // namespace tessera::testing
