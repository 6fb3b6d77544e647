#include "tessera/core/error.hpp"

namespace tessera::detail {

void assertion_failed(const char* expr, const char* file, int line, const std::string& message) {
  std::ostringstream out;
  out << "internal error: assertion '" << expr << "' failed at " << file << ":" << line;
  if (!message.empty()) out << ": " << message;
  throw InternalError(out.str());
}

}  // namespace tessera::detail
