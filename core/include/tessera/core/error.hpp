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
// Where in a streamed job: when an Error leaves a tile kernel (or its plan
// step), the engine attaches the site (kernel name, tile id, tile core) and
// rethrows the same object, so the caller still catches it by its own type
// (an InputError raised inside a kernel arrives as an InputError). what() then
// reads "kernel 'remap' failed on tile 5 [x=.. y=.. w=.. h=..]: <message>";
// message() is the message alone. Exceptions that are not tessera::Error
// (std::bad_alloc, a library's own exception) arrive as KernelError, an
// InternalError with the site and the original text (stream.hpp).
//
// The command line maps the tiers to exit codes: InputError and Error 1,
// InternalError (and anything else) 2.
#pragma once

#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

#include "tessera/core/rect.hpp"

namespace tessera {

// The tile of a streamed job where an error arose.
struct TileSite {
  std::string kernel;
  i64 tile_id = -1;
  Rect rect;           // the tile's core
  std::string stage;   // "planning" for the plan step, else empty
};

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message);

  // The message, prefixed by the site when one is attached.
  const char* what() const noexcept override;
  // The message without the site.
  const std::string& message() const noexcept;
  const std::optional<TileSite>& site() const noexcept;
  // Attaches the site (the engine does, once; a later call keeps the first).
  void set_site(const TileSite& site);

 private:
  struct Text {
    std::string message;
    std::string full;
    std::optional<TileSite> site;
  };
  std::shared_ptr<Text> text_;  // shared: copies of an exception stay nothrow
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

// A value taken from an input file, fit to quote in a message: bytes outside
// printable ASCII as \xNN, and at most `max_chars` of it (then "...").
// Corrupt files must not write raw bytes or whole lines to a terminal.
std::string printable(std::string_view text, std::size_t max_chars = 48);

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

// TESSERA_ASSERT in debug builds only (NDEBUG undefined), for checks inside
// per-pixel accessors that release builds cannot afford.
#ifdef NDEBUG
#define TESSERA_DEBUG_ASSERT(cond, ...) \
  do {                                  \
  } while (0)
#else
#define TESSERA_DEBUG_ASSERT(cond, ...) TESSERA_ASSERT(cond __VA_OPT__(, ) __VA_ARGS__)
#endif
