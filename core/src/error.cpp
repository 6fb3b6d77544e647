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

std::string printable(std::string_view text, std::size_t max_chars) {
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (i == max_chars) return out + "...";
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      out += "\\x";
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

}  // namespace tessera
