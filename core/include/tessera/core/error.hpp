// Errors in Tessera come in two tiers (DESIGN.md section 3):
//
//  * tessera::Error (and its subclass InputError) reports a problem caused by
//    the caller's input: a file that is missing, truncated or malformed, an
//    option out of range, degenerate geometry. The message says what was
//    asked and what is allowed, and names the file when there is one. The
//    library never aborts and never logs-and-continues on such input.
//  * TESSERA_ASSERT(cond, msg) checks an internal invariant. A failure is a
//    bug in Tessera: it throws tessera::InternalError with file and line, so
//    that a running tile graph is cancelled cleanly instead of aborting.
//
// KernelError wraps any exception that escapes a tile kernel with the kernel
// name, tile id and tile rectangle (see stream.hpp).
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace tessera {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bad input from the caller: files, options, sizes, geometry.
class InputError : public Error {
 public:
  using Error::Error;
};

// A broken internal invariant (a bug), raised by TESSERA_ASSERT.
class InternalError : public Error {
 public:
  using Error::Error;
};

namespace detail {
[[noreturn]] void assertion_failed(const char* expr, const char* file, int line,
                                   const std::string& message);

// Builds a message from stream-able parts: format_message("tile ", id, " bad").
template <class... Parts>
std::string format_message(const Parts&... parts) {
  std::ostringstream out;
  (out << ... << parts);
  return out.str();
}
}  // namespace detail

// Throws InputError with a message built from the parts.
template <class... Parts>
[[noreturn]] void fail_input(const Parts&... parts) {
  throw InputError(detail::format_message(parts...));
}

}  // namespace tessera

// Checks an internal invariant; on failure throws tessera::InternalError
// naming the expression, file and line. Active in every build type: the
// checks guard memory safety in the engine and are cheap next to a tile.
#define TESSERA_ASSERT(cond, ...)                                                  \
  do {                                                                             \
    if (!(cond)) [[unlikely]]                                                      \
      ::tessera::detail::assertion_failed(#cond, __FILE__, __LINE__,               \
                                          ::tessera::detail::format_message("" __VA_OPT__(, ) __VA_ARGS__)); \
  } while (0)
