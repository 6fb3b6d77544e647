// TileStore: round trip, concurrent writers, random access, and detection of
// corruption and truncation.
#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <thread>

#include "temp_dir.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/tile_store.hpp"

namespace tessera {
namespace {

std::vector<std::byte> tile_bytes(std::int64_t id) {
  std::mt19937_64 rng(static_cast<std::uint64_t>(id));
  std::vector<std::byte> data(static_cast<std::size_t>(1000 + id * 37));
  // Half compressible, half random.
  for (std::size_t i = 0; i < data.size(); ++i)
    data[i] = static_cast<std::byte>(i < data.size() / 2 ? (i / 16) & 0xff : rng() & 0xff);
  return data;
}

}  // namespace

TEST(TileStore, ConcurrentWritersRoundTrip) {
  testing::TempDir dir("store");
  const auto path = dir / "tiles.tst";
  {
    TileStoreWriter w(path);
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t)
      threads.emplace_back([&, t] {
        for (std::int64_t id = t; id < 200; id += 4) w.put(id, tile_bytes(id));
      });
    for (auto& th : threads) th.join();
    EXPECT_FALSE(std::filesystem::exists(path));
    w.finish();
  }
  TileStoreReader r(path);
  EXPECT_EQ(r.ids().size(), 200u);
  for (std::int64_t id : {199, 0, 57, 3}) EXPECT_EQ(r.get(id), tile_bytes(id));
  EXPECT_FALSE(r.contains(200));
  EXPECT_THROW(r.get(200), InputError);
}

TEST(TileStore, DuplicateIdIsAnError) {
  testing::TempDir dir("store");
  TileStoreWriter w(dir / "t.tst");
  w.put(1, tile_bytes(1));
  EXPECT_THROW(w.put(1, tile_bytes(1)), InputError);
}

TEST(TileStore, UnfinishedStoreLeavesNothing) {
  testing::TempDir dir("store");
  { TileStoreWriter w(dir / "t.tst"); w.put(1, tile_bytes(1)); }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

TEST(TileStore, DetectsCorruption) {
  testing::TempDir dir("store");
  const auto path = dir / "t.tst";
  {
    TileStoreWriter w(path);
    for (std::int64_t id = 0; id < 5; ++id) w.put(id, tile_bytes(id));
    w.finish();
  }
  // Flip one byte inside the compressed data of the first record.
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(32 + 32 + 40);
    char c;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x5a);
    f.seekp(32 + 32 + 40);
    f.write(&c, 1);
  }
  TileStoreReader r(path);
  int corrupt = 0;
  for (std::int64_t id = 0; id < 5; ++id) {
    try {
      EXPECT_EQ(r.get(id), tile_bytes(id));
    } catch (const InputError& e) {
      ++corrupt;
      EXPECT_NE(std::string(e.what()).find("tile " + std::to_string(id)), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(corrupt, 1);
  // Truncation removes the footer.
  std::filesystem::resize_file(path, std::filesystem::file_size(path) - 3);
  EXPECT_THROW(TileStoreReader{path}, InputError);
}

// Found by fuzz/tile_store_fuzz.cpp: each refused file left its descriptor
// open (the reader's destructor never runs when its constructor throws),
// until the process ran out of descriptors.
TEST(TileStore, ARefusedFileLeavesNoDescriptorOpen) {
  testing::TempDir dir("store");
  const auto path = dir / "bad.tst";
  std::ofstream(path, std::ios::binary) << std::string(200, 'x');
  auto open_descriptors = [] {
    return std::distance(std::filesystem::directory_iterator("/proc/self/fd"), std::filesystem::directory_iterator{});
  };
  const auto before = open_descriptors();
  for (int i = 0; i < 100; ++i) EXPECT_THROW(TileStoreReader{path}, InputError);
  EXPECT_EQ(open_descriptors(), before);
}

}  // namespace tessera
