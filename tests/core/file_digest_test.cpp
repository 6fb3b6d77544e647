// file_digest() against hash_bytes() of the same bytes at sizes around the
// 32-byte block and the 1 MiB read piece; every single-bit change of a
// small buffer changes the hash; known values pin the digest (a manifest
// written by one build must verify in the next); a missing file names itself.
#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <set>
#include <vector>

#include "input_error.hpp"
#include "temp_dir.hpp"
#include "tessera/core/file_digest.hpp"

namespace tessera {
namespace {

TEST(FileDigest, FilesHashAsTheirBytesAtEverySize) {
  testing::TempDir dir("digest");
  std::mt19937_64 rng(5);
  std::vector<unsigned char> bytes((1 << 20) * 2 + 77);
  for (auto& b : bytes) b = static_cast<unsigned char>(rng());
  for (std::size_t n : {0ul, 1ul, 7ul, 8ul, 31ul, 32ul, 33ul, 64ul, 1000ul, (1ul << 20) - 1, 1ul << 20,
                        (1ul << 20) + 33, bytes.size()}) {
    const auto path = dir / "f.bin";
    std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(n));
    EXPECT_EQ(file_digest(path), digest_hex(hash_bytes(bytes.data(), n))) << n;
  }
}

TEST(FileDigest, EveryBitFlipChangesTheHash) {
  std::vector<unsigned char> bytes(40);
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<unsigned char>(i * 37);
  std::set<std::uint64_t> seen{hash_bytes(bytes.data(), bytes.size())};
  for (std::size_t i = 0; i < bytes.size(); ++i)
    for (int bit = 0; bit < 8; ++bit) {
      bytes[i] ^= static_cast<unsigned char>(1 << bit);
      seen.insert(hash_bytes(bytes.data(), bytes.size()));
      bytes[i] ^= static_cast<unsigned char>(1 << bit);
    }
  EXPECT_EQ(seen.size(), 1 + 40 * 8u);
  // Lengths matter: trailing zeros are not free.
  const std::vector<unsigned char> zeros(16, 0);
  EXPECT_NE(hash_bytes(zeros.data(), 8), hash_bytes(zeros.data(), 16));
}

TEST(FileDigest, KnownValuesAndErrors) {
  EXPECT_EQ(text_digest("tessera"), "69544e61c8168404");
  EXPECT_EQ(text_digest(""), "9090306c6e91ed59");
  EXPECT_EQ(text_digest("tessera"), text_digest("tessera"));
  EXPECT_NE(text_digest("tessera"), text_digest("Tessera"));
  EXPECT_EQ(digest_hex(0x0123456789abcdefULL), "0123456789abcdef");
  const std::string message = testing::input_error([] { file_digest("/nonexistent/x.tif"); });
  EXPECT_NE(message.find("/nonexistent/x.tif"), std::string::npos) << message;
}

}  // namespace
}  // namespace tessera
