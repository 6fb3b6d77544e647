#include "tessera/geometry/keypoint_grid.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <tuple>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/file_digest.hpp"
#include "tessera/core/kernel.hpp"

namespace tessera::geometry {

namespace {

constexpr char kMagic[8] = {'T', 'E', 'S', 'S', 'K', 'P', 'G', 'R'};
constexpr std::uint32_t kVersion = 1;
// magic, version + reserved, 4 extents, 2 ints, 5 doubles, 2 counts.
constexpr std::size_t kHeaderBytes = 8 + 8 + 4 * 8 + 2 * 4 + 5 * 8 + 2 * 8;
constexpr std::size_t kWindowRecordBytes = 5 * 8;
constexpr std::size_t kKeypointRecordBytes = 2 * 8 + 4 * 4;

// The order detect_sift keeps keypoints in: strongest first, then position,
// size, angle, octave (a total order: the same set always comes out the same).
bool stronger(const Keypoint& a, const Keypoint& b) {
  return std::make_tuple(-a.response, a.p.y(), a.p.x(), a.size, a.angle, a.octave) <
         std::make_tuple(-b.response, b.p.y(), b.p.x(), b.size, b.angle, b.octave);
}

// The pixel a keypoint lies on (pixel centres at integer coordinates).
bool pixel_inside(const Eigen::Vector2d& p, const Rect& r) {
  const double x = std::floor(p.x() + 0.5), y = std::floor(p.y() + 0.5);
  return x >= double(r.x) && x < double(r.right()) && y >= double(r.y) && y < double(r.bottom());
}

void append(KeypointSet& out, const KeypointSet& from, std::size_t k) {
  out.keypoints.push_back(from.keypoints[k]);
  const std::uint8_t* d = from.descriptors.data() + 128 * k;
  out.descriptors.insert(out.descriptors.end(), d, d + 128);
}

// One tile's keypoints, in tile order (the engine adds summaries in tile-id order).
struct GridPart {
  std::vector<Rect> windows;
  std::vector<KeypointSet> sets;
  void operator+=(const GridPart& o) {
    windows.insert(windows.end(), o.windows.begin(), o.windows.end());
    sets.insert(sets.end(), o.sets.begin(), o.sets.end());
  }
};

class Writer {
 public:
  template <class T>
  void put(T v) {
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    bytes.append(b, sizeof(T));
  }
  std::string bytes;
};

class Reader {
 public:
  explicit Reader(const std::string& bytes) : bytes_(bytes) {}
  template <class T>
  T get() {
    TESSERA_ASSERT(at_ + sizeof(T) <= bytes_.size(), "keypoint file reader past the end");
    T v;
    std::memcpy(&v, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return v;
  }
  std::size_t at() const { return at_; }

 private:
  const std::string& bytes_;
  std::size_t at_ = 0;
};

}  // namespace

void KeypointGridOptions::validate() const {
  if (window < 64) fail_input("keypoint grid window = ", window, ": must be >= 64 px");
  if (margin < 0) fail_input("keypoint grid margin = ", margin, ": must be >= 0 px");
  sift.validate();
}

KeypointSet KeypointGrid::window_keypoints(std::size_t w, int max_keypoints) const {
  TESSERA_ASSERT(w + 1 < first.size(), "window ", w, " of a grid of ", windows.size());
  std::size_t end = first[w + 1];
  if (max_keypoints > 0) end = std::min(end, first[w] + static_cast<std::size_t>(max_keypoints));
  KeypointSet out;
  out.keypoints.reserve(end - first[w]);
  out.descriptors.reserve(128 * (end - first[w]));
  for (std::size_t k = first[w]; k < end; ++k) append(out, set, k);
  return out;
}

KeypointSet KeypointGrid::inside(const Rect& r, int max_keypoints) const {
  std::vector<std::size_t> picked;
  for (std::size_t w = 0; w < windows.size(); ++w) {
    if (windows[w].intersect(r).empty()) continue;
    for (std::size_t k = first[w]; k < first[w + 1]; ++k)
      if (pixel_inside(set.keypoints[k].p, r)) picked.push_back(k);
  }
  std::sort(picked.begin(), picked.end(),
            [&](std::size_t a, std::size_t b) { return stronger(set.keypoints[a], set.keypoints[b]); });
  if (max_keypoints > 0 && picked.size() > static_cast<std::size_t>(max_keypoints))
    picked.resize(static_cast<std::size_t>(max_keypoints));
  KeypointSet out;
  out.keypoints.reserve(picked.size());
  out.descriptors.reserve(128 * picked.size());
  for (const std::size_t k : picked) append(out, set, k);
  return out;
}

void KeypointGrid::keep_strongest(int per_window) {
  if (per_window <= 0) return;
  KeypointSet kept;
  std::vector<std::size_t> kept_first{0};
  for (std::size_t w = 0; w < windows.size(); ++w) {
    const std::size_t end = std::min(first[w + 1], first[w] + static_cast<std::size_t>(per_window));
    for (std::size_t k = first[w]; k < end; ++k) append(kept, set, k);
    kept_first.push_back(kept.keypoints.size());
  }
  set = std::move(kept);
  first = std::move(kept_first);
  options.sift.max_keypoints = std::min(options.sift.max_keypoints, per_window);
}

std::int64_t KeypointGrid::bytes() const {
  return static_cast<std::int64_t>(set.keypoints.size()) * kGridKeypointBytes +
         static_cast<std::int64_t>(windows.size()) * static_cast<std::int64_t>(sizeof(Rect) + sizeof(std::size_t));
}

void KeypointGrid::check_image(const RasterInfo& image, const std::string& grid_file, const std::string& image_file) const {
  if (width != image.width || height != image.height)
    fail_input(grid_file, ": keypoints of a ", width, " x ", height, " image, but ", image_file, " is ", image.width, " x ",
               image.height, " (detect them again)");
}

KeypointGrid detect_keypoint_grid(const RasterSource& image, const KeypointGridOptions& options, StreamOptions stream) {
  options.validate();
  const SiftOptions sift = options.sift;
  const Kernel<GridPart> kernel{
      // Smaller windows give the same kind of keypoints (each window keeps
      // its own strongest), so the engine may shrink them to fit the budget.
      .spec = {.name = "keypoint_grid",
               .halo = options.margin,
               .inputs = {{.name = "image", .edge = EdgePolicy::Nodata}},
               .min_tile = 64},
      .plan =
          [sift](const PlanContext& p) {
            TilePlan plan;
            plan.tile_bytes = sift_detect_bytes(p.tile.read.width, p.tile.read.height, sift);
            return plan;
          },
      .run =
          [sift](const auto& ctx, const TileInputs& in, const TileOutputs&) {
            GridPart part;
            part.windows.push_back(ctx.tile.core);
            KeypointSet all;
            try {
              all = detect_sift(in.get<float>(0), sift);
            } catch (const InputError&) {
              // A window without valid pixels has no keypoints.
            }
            KeypointSet core;
            for (std::size_t k = 0; k < all.keypoints.size(); ++k)
              if (pixel_inside(all.keypoints[k].p, ctx.tile.core)) append(core, all, k);
            part.sets.push_back(std::move(core));
            return part;
          }};
  stream.tile_width = stream.tile_height = options.window;
  stream.extent = image.info().extent();
  auto result = tessera::stream(kernel, {&image}, {}, stream);
  KeypointGrid grid;
  grid.width = image.info().width;
  grid.height = image.info().height;
  grid.options = options;
  grid.options.window = result.stream.tile_width;
  grid.windows = std::move(result.summary.windows);
  grid.first.push_back(0);
  for (const KeypointSet& s : result.summary.sets) {
    grid.set.keypoints.insert(grid.set.keypoints.end(), s.keypoints.begin(), s.keypoints.end());
    grid.set.descriptors.insert(grid.set.descriptors.end(), s.descriptors.begin(), s.descriptors.end());
    grid.first.push_back(grid.set.keypoints.size());
  }
  return grid;
}

void write_keypoint_grid(const KeypointGrid& grid, const std::filesystem::path& path) {
  Writer w;
  w.bytes.append(kMagic, sizeof(kMagic));
  w.put<std::uint32_t>(kVersion);
  w.put<std::uint32_t>(0);
  w.put<std::int64_t>(grid.width);
  w.put<std::int64_t>(grid.height);
  w.put<std::int64_t>(grid.options.window);
  w.put<std::int64_t>(grid.options.margin);
  w.put<std::int32_t>(grid.options.sift.max_keypoints);
  w.put<std::int32_t>(grid.options.sift.octave_layers);
  w.put<double>(grid.options.sift.contrast_threshold);
  w.put<double>(grid.options.sift.edge_threshold);
  w.put<double>(grid.options.sift.sigma);
  w.put<double>(grid.options.sift.stretch_low_percentile);
  w.put<double>(grid.options.sift.stretch_high_percentile);
  w.put<std::uint64_t>(grid.windows.size());
  w.put<std::uint64_t>(grid.set.keypoints.size());
  for (std::size_t i = 0; i < grid.windows.size(); ++i) {
    const Rect& r = grid.windows[i];
    w.put<std::int64_t>(r.x), w.put<std::int64_t>(r.y), w.put<std::int64_t>(r.width), w.put<std::int64_t>(r.height);
    w.put<std::uint64_t>(grid.first[i]);
  }
  for (const Keypoint& k : grid.set.keypoints) {
    w.put<double>(k.p.x()), w.put<double>(k.p.y());
    w.put<float>(k.size), w.put<float>(k.angle), w.put<float>(k.response);
    w.put<std::int32_t>(k.octave);
  }
  w.bytes.append(reinterpret_cast<const char*>(grid.set.descriptors.data()), grid.set.descriptors.size());
  w.put<std::uint64_t>(hash_bytes(w.bytes.data(), w.bytes.size()));
  write_file_atomically(path, w.bytes);
}

KeypointGrid parse_keypoint_grid(const std::string& bytes, const std::string& name, int max_per_window) {
  if (bytes.size() < kHeaderBytes + 8)
    fail_input(name, ": too short for a keypoint file (", bytes.size(), " bytes; the header alone is ", kHeaderBytes + 8, ")");
  if (std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    fail_input(name, ": not a keypoint file (it does not start with 'TESSKPGR'; 'tessera keypoints' writes them)");
  Reader r(bytes);
  r.get<std::uint64_t>();
  const auto version = r.get<std::uint32_t>();
  r.get<std::uint32_t>();
  if (version != kVersion) fail_input(name, ": keypoint file version ", version, " (this tool reads version ", kVersion, ")");
  KeypointGrid g;
  g.width = r.get<std::int64_t>();
  g.height = r.get<std::int64_t>();
  g.options.window = r.get<std::int64_t>();
  g.options.margin = r.get<std::int64_t>();
  g.options.sift.max_keypoints = r.get<std::int32_t>();
  g.options.sift.octave_layers = r.get<std::int32_t>();
  g.options.sift.contrast_threshold = r.get<double>();
  g.options.sift.edge_threshold = r.get<double>();
  g.options.sift.sigma = r.get<double>();
  g.options.sift.stretch_low_percentile = r.get<double>();
  g.options.sift.stretch_high_percentile = r.get<double>();
  const auto windows = r.get<std::uint64_t>();
  const auto keypoints = r.get<std::uint64_t>();
  const std::size_t rest = bytes.size() - kHeaderBytes - 8;
  if (windows > rest / kWindowRecordBytes || keypoints > rest / (kKeypointRecordBytes + 128) ||
      windows * kWindowRecordBytes + keypoints * (kKeypointRecordBytes + 128) != rest)
    fail_input(name, ": ", bytes.size(), " bytes, but its header promises ", windows, " windows and ", keypoints,
               " keypoints (truncated or not a keypoint file)");
  std::uint64_t stored_hash;
  std::memcpy(&stored_hash, bytes.data() + bytes.size() - 8, 8);
  if (hash_bytes(bytes.data(), bytes.size() - 8) != stored_hash) fail_input(name, ": corrupt (its checksum does not match)");
  if (g.width < 1 || g.height < 1) fail_input(name, ": image size ", g.width, " x ", g.height, " is not positive");
  try {
    g.options.validate();
  } catch (const InputError& e) {
    fail_input(name, ": ", e.what());
  }
  const Rect extent{0, 0, g.width, g.height};
  g.windows.reserve(windows);
  g.first.reserve(windows + 1);
  for (std::uint64_t i = 0; i < windows; ++i) {
    Rect w;
    w.x = r.get<std::int64_t>(), w.y = r.get<std::int64_t>(), w.width = r.get<std::int64_t>(), w.height = r.get<std::int64_t>();
    const auto first = r.get<std::uint64_t>();
    if (w.empty() || !extent.contains(w))
      fail_input(name, ": window ", i, " (", w, ") is not inside the image (", g.width, " x ", g.height, ")");
    if (first > keypoints || (!g.first.empty() && first < g.first.back()) || (i == 0 && first != 0))
      fail_input(name, ": window ", i, " starts at keypoint ", first, ", out of order");
    g.windows.push_back(w);
    g.first.push_back(first);
  }
  g.first.push_back(keypoints);
  g.set.keypoints.resize(keypoints);
  std::size_t w = 0;
  for (std::uint64_t k = 0; k < keypoints; ++k) {
    Keypoint& p = g.set.keypoints[k];
    const double x = r.get<double>(), y = r.get<double>();
    p.p = Eigen::Vector2d(x, y);
    p.size = r.get<float>(), p.angle = r.get<float>(), p.response = r.get<float>();
    p.octave = r.get<std::int32_t>();
    while (w + 1 < g.first.size() && k >= g.first[w + 1]) ++w;
    if (!p.p.allFinite() || !std::isfinite(p.size) || !std::isfinite(p.angle) || !std::isfinite(p.response) ||
        w >= g.windows.size() || !pixel_inside(p.p, g.windows[w]))
      fail_input(name, ": keypoint ", k, " is not a finite point of its window");
  }
  g.set.descriptors.assign(bytes.begin() + static_cast<std::ptrdiff_t>(r.at()),
                           bytes.begin() + static_cast<std::ptrdiff_t>(r.at() + 128 * keypoints));
  g.keep_strongest(max_per_window);
  return g;
}

KeypointGrid read_keypoint_grid(const std::filesystem::path& path, int max_per_window) {
  if (std::filesystem::is_directory(path)) fail_input(path.string(), ": is a folder, not a keypoint file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail_input(path.string(), ": cannot open the keypoint file");
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) fail_input(path.string(), ": cannot read the keypoint file");
  return parse_keypoint_grid(bytes, path.string(), max_per_window);
}

}  // namespace tessera::geometry
