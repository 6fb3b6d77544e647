#include "tessera/core/rect.hpp"

#include <sstream>

namespace tessera {

std::string to_string(const Rect& r) {
  std::ostringstream out;
  out << r;
  return out.str();
}

std::ostream& operator<<(std::ostream& out, const Rect& r) {
  return out << "[x=" << r.x << " y=" << r.y << " w=" << r.width << " h=" << r.height << "]";
}

}  // namespace tessera
