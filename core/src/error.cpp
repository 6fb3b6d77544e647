#include "tessera/core/error.hpp"

namespace tessera {

Error::Error(const std::string& message)
    : std::runtime_error(message), text_(std::make_shared<Text>(Text{message, message, std::nullopt})) {}

const char* Error::what() const noexcept { return text_->full.c_str(); }

const std::string& Error::message() const noexcept { return text_->message; }

const std::optional<TileSite>& Error::site() const noexcept { return text_->site; }

void Error::set_site(const TileSite& site) {
  if (text_->site) return;
  std::ostringstream out;
  out << "kernel '" << site.kernel << "' failed on tile " << site.tile_id << " " << site.rect;
  if (!site.stage.empty()) out << " (" << site.stage << ")";
  out << ": " << text_->message;
  text_->full = out.str();
  text_->site = site;
}

namespace detail {

void assertion_failed(const char* expr, const char* file, int line, const std::string& message) {
  std::ostringstream out;
  out << "internal error: assertion '" << expr << "' failed at " << file << ":" << line;
  if (!message.empty()) out << ": " << message;
  throw InternalError(out.str());
}

}  // namespace detail
}  // namespace tessera
