// sgm_golden: a fingerprint of sgm_match()'s outputs, for checking that a
// change to the SGM code (a refactor, a new SIMD kernel, a faster loop) leaves
// every result bit-identical. Not a test: it states no expected values, it
// prints what this build computes, and two builds are compared with diff:
//
//   old/build/benchmarks/sgm_golden > old.txt
//   new/build/benchmarks/sgm_golden > new.txt
//   diff old.txt new.txt          # no output: bit-identical on every case
//
// One line per case: "<case> <hash of the disparity> <hash of the right-view
// disparity, or - when the case asks for none>", each hash FNV-1a (64 bits)
// over the raw float bits of the whole output image in row order (NaN
// payloads and any pixel written outside the requested rect count). A SIMD
// path the CPU lacks prints "<case> unsupported -"; a case whose sgm_match
// throws prints "<case> error -" (the message goes to stderr). The CPU and
// the best SIMD path go to stderr, so that stdout holds only the cases.
//
// Cases: every scenario below runs on the portable, AVX2 and AVX-512 paths.
// Scenarios: the Middlebury Cones pair (u8, 4 / 8 / 16 paths, census and
// AD+gradient, three option sets; MGM's aggregation on the three ranges);
// deterministic synthetic pairs (seeded integer generator, no libm) as
// float with NaNs, as u16, in views offset in global coordinates with the
// right view clipped, with the outputs written into sub-rects of larger
// images, with +-inf values with and without an explicit intensity range,
// and views 1 to 5 pixels wide.
//
// Usage: sgm_golden [--cones DIR] [--counts] [--only SUBSTRING]
//   --cones DIR  the folder with the Cones left.png and right.png (else
//                $TESSERA_CONES_DIR, else the repository's tests/data/middlebury-cones)
//   --counts     append the summary's valid / rejection counts to each line
//   --only S     run only the cases whose name contains S
#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "tessera/stereo/sgm.hpp"

#ifndef TESSERA_SGM_GOLDEN_CONES_DIR
#define TESSERA_SGM_GOLDEN_CONES_DIR "tests/data/middlebury-cones"
#endif

namespace {

using namespace tessera;
using namespace tessera::stereo;
using u8 = std::uint8_t;
using u16 = std::uint16_t;

// FNV-1a over the bytes of every pixel of an image, row by row.
std::uint64_t fnv1a(const Image<float>& img) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  const auto* p = reinterpret_cast<const unsigned char*>(img.data());
  const std::size_t n = static_cast<std::size_t>(img.rect().area()) * sizeof(float);
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 0x100000001b3ull;
  }
  return h;
}

// A small deterministic generator (splitmix64): the same numbers on every
// compiler and standard library.
struct Rng {
  std::uint64_t s;
  explicit Rng(std::uint64_t seed) : s(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  int below(int n) { return static_cast<int>(next() % static_cast<std::uint64_t>(n)); }
};

// A textured scene in chip coordinates over `rect`: left and right (u8), the
// right one showing a background at disparity bg and a raised square (the
// middle third of the rect) at disparity fg; right(x, y) = left's texture at
// x - D. The texture is random values smoothed by a 3x3 box (integers).
struct Scene {
  Image<u8> left, right;
};

Scene make_scene(Rect rect, int bg, int fg, std::uint64_t seed) {
  const i64 margin = 64;  // texture beyond the rect, for the shifted reads
  const i64 tw = rect.width + 2 * margin, th = rect.height + 2;
  Rng rng(seed);
  std::vector<int> raw(static_cast<std::size_t>(tw * th)), fore(raw.size());
  for (auto& v : raw) v = rng.below(256);
  for (auto& v : fore) v = rng.below(256);
  auto smooth = [&](const std::vector<int>& t, i64 x, i64 y) {  // x, y inside the margins
    int s = 0;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) s += t[static_cast<std::size_t>((y + dy) * tw + x + dx)];
    return static_cast<u8>(s / 9);
  };
  const i64 fx0 = rect.width / 3, fx1 = 2 * rect.width / 3, fy0 = rect.height / 3, fy1 = 2 * rect.height / 3;
  auto in_square = [&](i64 x, i64 y) { return x >= fx0 && x < fx1 && y >= fy0 && y < fy1; };
  Scene s{Image<u8>(rect), Image<u8>(rect)};
  for (i64 y = 0; y < rect.height; ++y)
    for (i64 x = 0; x < rect.width; ++x) {
      const i64 ty = y + 1;
      s.left(rect.x + x, rect.y + y) = in_square(x, y) ? smooth(fore, x + margin, ty) : smooth(raw, x + margin, ty);
      // The right pixel q shows the left point q - D: the square where it lands, else the background.
      const bool fg_here = in_square(x - fg, y);
      s.right(rect.x + x, rect.y + y) = fg_here ? smooth(fore, x - fg + margin, ty) : smooth(raw, x - bg + margin, ty);
    }
  return s;
}

Image<float> to_float(const Image<u8>& img, int quarter_seed) {
  Image<float> out(img.rect());
  Rng rng(static_cast<std::uint64_t>(quarter_seed));
  for (i64 i = 0; i < img.rect().area(); ++i) out.data()[i] = float(img.data()[i]) + 0.25f * float(rng.below(4));
  return out;
}

// Sets a fraction 1/every of the pixels, and a small block, to v.
void sprinkle(Image<float>& img, float v, int every, std::uint64_t seed) {
  Rng rng(seed);
  for (i64 i = 0; i < img.rect().area(); ++i)
    if (rng.below(every) == 0) img.data()[i] = v;
  const i64 bx = img.width() / 5 + static_cast<i64>(seed % 7), by = img.height() / 4;
  for (i64 y = by; y < by + 3 && y < img.height(); ++y)
    for (i64 x = bx; x < bx + 4 && x < img.width(); ++x) img.data()[y * img.width() + x] = v;
}

Image<u16> to_u16(const Image<u8>& img, std::uint64_t seed) {
  Image<u16> out(img.rect());
  Rng rng(seed);
  for (i64 i = 0; i < img.rect().area(); ++i)
    out.data()[i] = static_cast<u16>(img.data()[i] * 16 + rng.below(16));  // 12-bit values
  return out;
}

// The three option sets (the disparity range is the scenario's).
SgmOptions option_set(char set, int dmin, int dmax, SgmCost cost, int paths) {
  SgmOptions o;  // 'a': the library's defaults
  o.dmin = dmin;
  o.dmax = dmax;
  o.cost = cost;
  o.paths = paths;
  if (set == 'b') {
    o.census_width = 5;
    o.census_height = 5;
    o.p1 = 10;
    o.p2 = 150;
    o.p2_gradient_scale = 0;
    o.subpixel_fit = SubpixelFit::Equiangular;
    o.uniqueness_ratio = 0.1;
    o.lr_max_diff = 2.0;
    o.speckle_max_size = 50;
    o.speckle_max_diff = 2.0;
  } else if (set == 'c') {
    o.census_width = 7;
    o.census_height = 5;
    o.p1 = 3;
    o.p2 = 40;
    o.p2_gradient_scale = 64;
    o.subpixel = false;
    o.uniqueness_ratio = 0;
    o.lr_max_diff = -1;
    o.speckle_max_size = 0;
  }
  return o;
}

std::string cost_tag(SgmCost c) { return c == SgmCost::Census ? "census" : "adgrad"; }

struct Outcome {
  std::string disparity = "-", right = "-";  // hashes, "unsupported", "error" or "-"
  SgmSummary summary;
  bool ran = false;
};

std::string hex(std::uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

// Runs one sgm_match on views of `left` and `right`, writing the disparity
// into `disp_rect` of an image over disp_image_rect (filled with a sentinel
// elsewhere) and, when right_rect is not empty, the right disparity likewise.
template <class T>
Outcome run(View<const T> left, View<const T> right, const SgmOptions& o, Rect disp_image_rect, Rect disp_rect,
            Rect right_image_rect, Rect right_rect) {
  Outcome out;
  if (!simd_path_supported(o.simd)) {
    out.disparity = "unsupported";
    return out;
  }
  const float sentinel = -1234.5f;
  Image<float> disp(disp_image_rect, sentinel);
  Image<float> rdisp(right_image_rect, sentinel);
  try {
    out.summary = sgm_match<T>(left, right, disp.view().sub(disp_rect), o,
                               right_rect.empty() ? View<float>{} : rdisp.view().sub(right_rect));
    out.ran = true;
    out.disparity = hex(fnv1a(disp));
    if (!right_rect.empty()) out.right = hex(fnv1a(rdisp));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    out.disparity = "error";
    out.right = "-";
  }
  return out;
}

struct Case {
  std::string name;
  std::function<Outcome(SimdPath)> run;
};

}  // namespace

int main(int argc, char** argv) {
  std::string cones_dir;
  if (const char* env = std::getenv("TESSERA_CONES_DIR")) cones_dir = env;
  bool counts = false;
  std::string only;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--cones" && i + 1 < argc) cones_dir = argv[++i];
    else if (a == "--counts") counts = true;
    else if (a == "--only" && i + 1 < argc) only = argv[++i];
    else {
      std::fprintf(stderr, "usage: %s [--cones DIR] [--counts] [--only SUBSTRING]\n", argv[0]);
      return 2;
    }
  }
  if (cones_dir.empty()) cones_dir = TESSERA_SGM_GOLDEN_CONES_DIR;

  const cv::Mat cl = cv::imread(cones_dir + "/left.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat cr = cv::imread(cones_dir + "/right.png", cv::IMREAD_GRAYSCALE);
  if (cl.empty() || cr.empty() || cl.size() != cr.size()) {
    std::fprintf(stderr, "sgm_golden: cannot read the Cones pair (left.png, right.png) in %s\n", cones_dir.c_str());
    return 1;
  }
  const View<const u8> cones_l(cl.ptr<u8>(), Rect{0, 0, cl.cols, cl.rows}, static_cast<i64>(cl.step));
  const View<const u8> cones_r(cr.ptr<u8>(), Rect{0, 0, cr.cols, cr.rows}, static_cast<i64>(cr.step));
  const Rect cones_rect = cones_l.rect();

  std::vector<Case> cases;

  // Cones (u8, D up to 60, Middlebury d >= 0 means D = -d): every path set and
  // cost with option set a; the other sets on 8 and 16 paths. The ranges give
  // padded widths of 64 (a), 96 (b) and 160 (c) lanes.
  struct ConesCase {
    char set;
    SgmCost cost;
    int paths;
    bool right;
  };
  const ConesCase cones_cases[] = {
      {'a', SgmCost::Census, 4, true},     {'a', SgmCost::Census, 8, true},     {'a', SgmCost::Census, 16, true},
      {'a', SgmCost::AdGradient, 4, true}, {'a', SgmCost::AdGradient, 8, true}, {'a', SgmCost::AdGradient, 16, true},
      {'b', SgmCost::Census, 8, true},     {'b', SgmCost::AdGradient, 8, true}, {'c', SgmCost::Census, 8, true},
      {'c', SgmCost::AdGradient, 8, true}, {'b', SgmCost::Census, 16, false},
  };
  for (const ConesCase& c : cones_cases) {
    const int dmin = c.set == 'a' ? -63 : c.set == 'b' ? -70 : -130;
    const int dmax = c.set == 'a' ? 0 : c.set == 'b' ? 5 : 3;
    const std::string name = std::string("cones/") + cost_tag(c.cost) + "/p" + std::to_string(c.paths) + "/" +
                             c.set + (c.right ? "/lr" : "/left");
    cases.push_back({name, [=](SimdPath simd) {
                       SgmOptions o = option_set(c.set, dmin, dmax, c.cost, c.paths);
                       o.simd = simd;
                       return run<u8>(cones_l, cones_r, o, cones_rect, cones_rect, cones_rect,
                                      c.right ? cones_rect : Rect{});
                     }});
  }

  // Cones with MGM's aggregation (8 paths), both costs, the three ranges.
  for (const char set : {'a', 'b', 'c'})
    for (const SgmCost cost : {SgmCost::Census, SgmCost::AdGradient}) {
      const int dmin = set == 'a' ? -63 : set == 'b' ? -70 : -130;
      const int dmax = set == 'a' ? 0 : set == 'b' ? 5 : 3;
      cases.push_back({std::string("cones-mgm/") + cost_tag(cost) + "/p8/" + set + "/lr", [=](SimdPath simd) {
                         SgmOptions o = option_set(set, dmin, dmax, cost, 8);
                         o.aggregation = SgmAggregation::Mgm;
                         o.simd = simd;
                         return run<u8>(cones_l, cones_r, o, cones_rect, cones_rect, cones_rect, cones_rect);
                       }});
    }

  // Float with NaNs (both views; the range left unset: NaN is excluded by
  // every version of the code).
  {
    const Rect r{0, 0, 173, 91};
    const Scene s = make_scene(r, -5, -17, 101);
    auto fl = std::make_shared<Image<float>>(to_float(s.left, 1));
    auto fr = std::make_shared<Image<float>>(to_float(s.right, 2));
    sprinkle(*fl, std::numeric_limits<float>::quiet_NaN(), 40, 3);
    sprinkle(*fr, std::numeric_limits<float>::quiet_NaN(), 30, 4);
    cases.push_back({"float-nan/census/p8/a/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('a', -24, 2, SgmCost::Census, 8);
                       o.simd = simd;
                       return run<float>(fl->cview(), fr->cview(), o, r, r, r, r);
                     }});
    cases.push_back({"float-nan/adgrad/p16/b/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('b', -24, 2, SgmCost::AdGradient, 16);
                       o.simd = simd;
                       return run<float>(fl->cview(), fr->cview(), o, r, r, r, r);
                     }});
  }

  // u16 (12-bit values): larger than 65536 pixels (the table path of the
  // normalization) with the range unset, and smaller with a set range.
  {
    const Rect big{0, 0, 300, 240}, small{0, 0, 120, 70};
    const Scene sb = make_scene(big, -8, -20, 201), ss = make_scene(small, 3, -6, 202);
    auto bl = std::make_shared<Image<u16>>(to_u16(sb.left, 5)), br = std::make_shared<Image<u16>>(to_u16(sb.right, 6));
    auto sl = std::make_shared<Image<u16>>(to_u16(ss.left, 7)), sr = std::make_shared<Image<u16>>(to_u16(ss.right, 8));
    cases.push_back({"u16-big/census/p8/a/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('a', -31, 0, SgmCost::Census, 8);
                       o.simd = simd;
                       return run<u16>(bl->cview(), br->cview(), o, big, big, big, big);
                     }});
    cases.push_back({"u16-small/adgrad/p4/c/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('c', -10, 8, SgmCost::AdGradient, 4);
                       o.intensity_min = 100;
                       o.intensity_max = 3900;
                       o.simd = simd;
                       return run<u16>(sl->cview(), sr->cview(), o, small, small, small, small);
                     }});
  }

  // Views offset in global coordinates: the left view at (1000, 2000), the
  // right one a window of the right chip that starts 9 columns later and 6
  // rows lower and ends 5 columns and 4 rows early (matches that fall off
  // its left edge, rows with no right pixel at all).
  {
    const Rect chip{1000, 2000, 140, 84};
    auto sp = std::make_shared<Scene>(make_scene(chip, -6, -14, 301));
    const Rect lrect = chip, rrect{chip.x + 9, chip.y + 6, chip.width - 14, chip.height - 10};
    cases.push_back({"offset/census/p8/a/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('a', -20, 3, SgmCost::Census, 8);
                       o.simd = simd;
                       return run<u8>(sp->left.cview(), sp->right.cview().sub(rrect), o, lrect, lrect, rrect, rrect);
                     }});
    cases.push_back({"offset/adgrad/p16/b/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('b', -20, 3, SgmCost::AdGradient, 16);
                       o.simd = simd;
                       return run<u8>(sp->left.cview(), sp->right.cview().sub(rrect), o, lrect, lrect, rrect, rrect);
                     }});
  }

  // Sub-rects of the outputs: the disparities written into part of images
  // over the views' rects (the rest keeps its sentinel), through strides.
  {
    const Rect chip{40, 10, 150, 80};
    auto sp = std::make_shared<Scene>(make_scene(chip, -4, -12, 401));
    const Rect dsub{chip.x + 7, chip.y + 5, 101, 60}, rsub{chip.x + 20, chip.y + 3, 90, 70};
    cases.push_back({"subrect/census/p8/a/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('a', -18, 2, SgmCost::Census, 8);
                       o.simd = simd;
                       return run<u8>(sp->left.cview(), sp->right.cview(), o, chip, dsub, chip, rsub);
                     }});
    cases.push_back({"subrect/adgrad/p4/c/lr", [=](SimdPath simd) {
                       SgmOptions o = option_set('c', -18, 2, SgmCost::AdGradient, 4);
                       o.simd = simd;
                       return run<u8>(sp->left.cview(), sp->right.cview(), o, chip, dsub, chip, rsub);
                     }});
  }

  // +-inf in both views (and NaN in the left), with an explicit intensity
  // range and with the range left unset.
  {
    const Rect r{0, 0, 160, 72};
    const Scene s = make_scene(r, -7, -15, 501);
    auto fl = std::make_shared<Image<float>>(to_float(s.left, 9));
    auto fr = std::make_shared<Image<float>>(to_float(s.right, 10));
    const float inf = std::numeric_limits<float>::infinity();
    sprinkle(*fl, inf, 50, 11);
    sprinkle(*fl, -inf, 50, 12);
    sprinkle(*fl, std::numeric_limits<float>::quiet_NaN(), 80, 13);
    sprinkle(*fr, inf, 45, 14);
    sprinkle(*fr, -inf, 45, 15);
    for (bool ranged : {true, false})
      for (SgmCost cost : {SgmCost::Census, SgmCost::AdGradient}) {
        const std::string name = std::string(ranged ? "inf-range/" : "inf-norange/") + cost_tag(cost) +
                                 (cost == SgmCost::Census ? "/p8/a/lr" : "/p16/b/lr");
        cases.push_back({name, [=](SimdPath simd) {
                           SgmOptions o = option_set(cost == SgmCost::Census ? 'a' : 'b', -22, 1, cost,
                                                     cost == SgmCost::Census ? 8 : 16);
                           if (ranged) {
                             o.intensity_min = 0;
                             o.intensity_max = 256;
                           }
                           o.simd = simd;
                           return run<float>(fl->cview(), fr->cview(), o, r, r, r, r);
                         }});
      }
  }

  // Views 1 to 5 pixels wide (wider disparity ranges than the views), 4, 8
  // and 16 paths, both costs, with the right disparity but for width 4.
  for (int w = 1; w <= 5; ++w) {
    const Rect r{300, 50, w, 23};
    auto sp = std::make_shared<Scene>(make_scene(r, -1, -1, 600 + static_cast<std::uint64_t>(w)));
    const SgmCost cost = w % 2 ? SgmCost::Census : SgmCost::AdGradient;
    const int paths = w <= 2 ? 8 : w == 3 ? 4 : 16;
    const bool with_right = w != 4;
    const std::string name = "narrow-w" + std::to_string(w) + "/" + cost_tag(cost) + "/p" + std::to_string(paths) +
                             (w % 2 ? "/a" : "/b") + (with_right ? "/lr" : "/left");
    cases.push_back({name, [=](SimdPath simd) {
                       SgmOptions o = option_set(w % 2 ? 'a' : 'b', -6, 4, cost, paths);
                       if (w % 2) o.speckle_max_size = 0;  // it would remove every region of these views
                       o.simd = simd;
                       return run<u8>(sp->left.cview(), sp->right.cview(), o, r, r, r, with_right ? r : Rect{});
                     }});
  }

  std::fprintf(stderr, "sgm_golden: %zu scenarios x 3 SIMD paths; best path on this CPU: %s; Cones from %s\n",
               cases.size(), simd_path_name(best_simd_path()).c_str(), cones_dir.c_str());
  int errors = 0;
  for (const Case& c : cases)
    for (SimdPath simd : {SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx512}) {
      const std::string name = c.name + "/" + simd_path_name(simd);
      if (!only.empty() && name.find(only) == std::string::npos) continue;
      const Outcome out = c.run(simd);
      errors += out.disparity == "error";
      std::printf("%s %s %s", name.c_str(), out.disparity.c_str(), out.right.c_str());
      if (counts && out.ran) {
        const SgmSummary& s = out.summary;
        std::printf(" valid=%lld input=%lld border=%lld uniqueness=%lld lr=%lld speckle=%lld",
                    static_cast<long long>(s.valid), static_cast<long long>(s.rejected_input),
                    static_cast<long long>(s.rejected_border), static_cast<long long>(s.rejected_uniqueness),
                    static_cast<long long>(s.rejected_lr), static_cast<long long>(s.rejected_speckle));
      }
      std::printf("\n");
      std::fflush(stdout);
    }
  return errors > 0 ? 1 : 0;
}
