#include "tessera/core/file_digest.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <bit>
#include <cerrno>
#include <cstring>
#include <vector>

#include "tessera/core/error.hpp"

namespace tessera {

namespace {

constexpr std::uint64_t kPrime1 = 0x9E3779B185EBCA87ULL;
constexpr std::uint64_t kPrime2 = 0xC2B2AE3D27D4EB4FULL;
constexpr std::uint64_t kPrime3 = 0x165667B19E3779F9ULL;

std::uint64_t load64(const unsigned char* p) {
  std::uint64_t v;
  std::memcpy(&v, p, 8);
  if constexpr (std::endian::native == std::endian::big) v = __builtin_bswap64(v);
  return v;
}

std::uint64_t mix_lane(std::uint64_t lane, std::uint64_t word) {
  return std::rotl(lane + word * kPrime2, 31) * kPrime1;
}

// The hash state fed in pieces of any size: 32-byte blocks go to the lanes,
// the rest waits in `pending` for the next piece or the end.
class Hasher {
 public:
  void update(const unsigned char* p, std::size_t n) {
    total_ += n;
    if (pending_size_ > 0) {
      const std::size_t take = std::min(n, pending_.size() - pending_size_);
      std::memcpy(pending_.data() + pending_size_, p, take);
      pending_size_ += take, p += take, n -= take;
      if (pending_size_ < pending_.size()) return;
      block(pending_.data());
      pending_size_ = 0;
    }
    for (; n >= 32; p += 32, n -= 32) block(p);
    std::memcpy(pending_.data(), p, n);
    pending_size_ = n;
  }
  std::uint64_t finish() const {
    std::uint64_t h = std::rotl(lanes_[0], 1) + std::rotl(lanes_[1], 7) + std::rotl(lanes_[2], 12) +
                      std::rotl(lanes_[3], 18);
    h ^= total_ * kPrime3;
    std::size_t i = 0;
    for (; i + 8 <= pending_size_; i += 8) h = std::rotl(h ^ mix_lane(0, load64(pending_.data() + i)), 27) * kPrime1;
    for (; i < pending_size_; ++i) h = std::rotl(h ^ (pending_[i] * kPrime3), 11) * kPrime1;
    h ^= h >> 33;
    h *= kPrime2;
    h ^= h >> 29;
    h *= kPrime3;
    h ^= h >> 32;
    return h;
  }

 private:
  void block(const unsigned char* p) {
    for (int k = 0; k < 4; ++k) lanes_[k] = mix_lane(lanes_[k], load64(p + 8 * k));
  }
  std::array<std::uint64_t, 4> lanes_{kPrime1 + kPrime2, kPrime2, 0, 0 - kPrime1};
  std::array<unsigned char, 32> pending_{};
  std::size_t pending_size_ = 0;
  std::uint64_t total_ = 0;
};

}  // namespace

std::uint64_t hash_bytes(const void* data, std::size_t size) {
  Hasher h;
  h.update(static_cast<const unsigned char*>(data), size);
  return h.finish();
}

std::string digest_hex(std::uint64_t hash) {
  static const char* kHex = "0123456789abcdef";
  std::string s(16, '0');
  for (int i = 15; i >= 0; --i, hash >>= 4) s[static_cast<std::size_t>(i)] = kHex[hash & 15];
  return s;
}

std::string file_digest(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail_input(path.string(), ": cannot open to compute its digest (", std::strerror(errno), ")");
  std::vector<unsigned char> buffer(1 << 20);
  Hasher h;
  for (;;) {
    const ssize_t n = ::read(fd, buffer.data(), buffer.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      fail_input(path.string(), ": read error while computing its digest (", std::strerror(err), ")");
    }
    if (n == 0) break;
    h.update(buffer.data(), static_cast<std::size_t>(n));
  }
  ::close(fd);
  return digest_hex(h.finish());
}

std::string text_digest(std::string_view text) { return digest_hex(hash_bytes(text.data(), text.size())); }

}  // namespace tessera
