// Tests of SIFT matching (features.hpp): exact offsets on a translated copy,
// determinism, the keypoint cap, NaN masking, and matches on the real
// Pleiades pair that agree with the epipolar geometry of the RPCs; the
// epipolar-band search against OpenCV's brute force on the real pair.
#include "tessera/geometry/features.hpp"

#include <gdal.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "tessera/core/error.hpp"
#include "sanitizers.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

// Reads a window of band 1 of an image as float (through GDAL, in the test).
Image<float> read_window(const std::filesystem::path& path, const Rect& window) {
  GDALAllRegister();
  GDALDatasetH ds = GDALOpen(path.c_str(), GA_ReadOnly);
  if (!ds) throw std::runtime_error("cannot open " + path.string());
  Image<float> img(window);
  const CPLErr err = GDALRasterIO(GDALGetRasterBand(ds, 1), GF_Read, static_cast<int>(window.x),
                                  static_cast<int>(window.y), static_cast<int>(window.width),
                                  static_cast<int>(window.height), img.data(), static_cast<int>(window.width),
                                  static_cast<int>(window.height), GDT_Float32, 0, 0);
  GDALClose(ds);
  if (err != CE_None) throw std::runtime_error("cannot read " + path.string());
  return img;
}

TEST(Features, TranslatedCopyMatchesAtTheExactOffset) {
  const Image<float> a = read_window(testing::pleiades(1), Rect{300, 300, 300, 300});
  // The same pixels placed 7 columns right and 3 rows down in global coordinates.
  Image<float> b(Rect{307, 303, 300, 300});
  for (i64 y = 0; y < 300; ++y)
    for (i64 x = 0; x < 300; ++x) b(307 + x, 303 + y) = a(300 + x, 300 + y);
  SiftMatchOptions o;
  const SiftMatchSummary s = match_sift(a.cview(), b.cview(), o);
  std::printf("translated copy: %lld keypoints, %lld ratio matches, %zu final\n",
              static_cast<long long>(s.keypoints1), static_cast<long long>(s.ratio_matches), s.matches.size());
  ASSERT_GT(s.matches.size(), 100u);
  EXPECT_EQ(s.keypoints1, s.keypoints2);
  double worst = 0;
  for (const Match& m : s.matches) worst = std::max(worst, (m.p2 - m.p1 - Eigen::Vector2d(7, 3)).norm());
  EXPECT_LT(worst, 1e-3);
  // Deterministic.
  const SiftMatchSummary again = match_sift(a.cview(), b.cview(), o);
  ASSERT_EQ(again.matches.size(), s.matches.size());
  for (std::size_t i = 0; i < s.matches.size(); ++i) EXPECT_EQ(again.matches[i].p1, s.matches[i].p1);
  // The cap.
  o.sift.max_keypoints = 50;
  EXPECT_EQ(detect_sift(a.cview(), o.sift).keypoints.size(), 50u);
  o.sift.max_keypoints = 0;
  EXPECT_THROW(match_sift(a.cview(), b.cview(), o), InputError);
}

TEST(Features, NanPixelsAreMaskedOut) {
  Image<float> a = read_window(testing::pleiades(1), Rect{300, 300, 200, 200});
  for (i64 y = 300; y < 500; ++y)
    for (i64 x = 300; x < 400; ++x) a(x, y) = std::numeric_limits<float>::quiet_NaN();
  const KeypointSet k = detect_sift(a.cview());
  ASSERT_FALSE(k.keypoints.empty());
  for (const Keypoint& p : k.keypoints) EXPECT_GE(p.p.x(), 399.0);
}

// Windows of the real pair, 2 * half px wide, centred on the reference's pixel
// (512, 512) and on its image in the secondary at 2300 m; the options carry
// the RPCs' affine fundamental matrix there as the prior.
struct RealWindowPair {
  Image<float> a, b;
  SiftMatchOptions options;
};

RealWindowPair real_window_pair(i64 half) {
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  const Localization c = localize(r1, 512, 512, 2300);
  TESSERA_ASSERT(c.ok(), "the centre of the real reference does not localize");
  const Eigen::Vector2d c2 = r2.project(c.lon, c.lat, 2300);
  const Rect w1{512 - half, 512 - half, 2 * half, 2 * half};
  const Rect w2{static_cast<i64>(c2.x()) - half, static_cast<i64>(c2.y()) - half, 2 * half, 2 * half};
  const LocalFrame frame(c.lon, c.lat, 2300);
  RealWindowPair pair{read_window(testing::pleiades(1), w1), read_window(testing::pleiades(2), w2), {}};
  pair.options.prior_F = affine_fundamental_matrix(affine_approximation(r1, c.lon, c.lat, 2300, frame),
                                                   affine_approximation(r2, c.lon, c.lat, 2300, frame));
  return pair;
}

TEST(Features, RealPairMatchesFollowTheRpcEpipolarGeometry) {
  const RealWindowPair pair = real_window_pair(200);
  const Image<float>& a = pair.a;
  const Image<float>& b = pair.b;
  SiftMatchOptions o = pair.options;
  const SiftMatchSummary s = match_sift(a.cview(), b.cview(), o);
  std::vector<double> d;
  for (const Match& m : s.matches) d.push_back(epipolar_distance(*o.prior_F, m));
  std::sort(d.begin(), d.end());
  const double median = d.empty() ? -1 : d[d.size() / 2];
  std::printf("real pair 400x400: keypoints %lld/%lld, ratio %lld, prior %lld, final %zu, RANSAC rms %.3f px, "
              "median distance to the RPC epipolar lines %.3f px, %.2f s\n",
              static_cast<long long>(s.keypoints1), static_cast<long long>(s.keypoints2),
              static_cast<long long>(s.ratio_matches), static_cast<long long>(s.prior_matches), s.matches.size(),
              s.rms_epipolar_px, median, s.seconds);
  EXPECT_TRUE(s.ransac_ran);
  // Measured: 741 matches, RANSAC rms 0.369 px, median RPC epipolar distance 0.711 px.
  EXPECT_GT(s.matches.size(), 500u);
  EXPECT_LT(s.matches.size(), 900u);
  EXPECT_GT(s.rms_epipolar_px, 0.2);
  EXPECT_LT(s.rms_epipolar_px, 0.5);
  // The RPCs of the pair agree with the image content to about a pixel (bias).
  EXPECT_GT(median, 0.3);
  EXPECT_LT(median, 1.5);
}

// The epipolar-band search against the reference brute force (OpenCV's
// BFMatcher both ways, then the prior filter), on a 2000-keypoint window pair
// of the real images, with and without a prior.
TEST(Features, BandSearchAgreesWithBruteForceOnTheRealPair) {
  const RealWindowPair pair = real_window_pair(300);
  const Image<float>& a = pair.a;
  const Image<float>& b = pair.b;
  SiftMatchOptions o = pair.options;
  o.sift.max_keypoints = 2000;  // as tile rectification uses it
  o.prior_threshold_px = 30;
  SiftMatchOptions reference = o, one_pass = o;
  reference.matcher = SiftMatcher::OpenCvBruteForce;
  o.matcher = SiftMatcher::EpipolarBand;
  const SiftMatchSummary band = match_sift(a.cview(), b.cview(), o);
  const SiftMatchSummary brute = match_sift(a.cview(), b.cview(), reference);
  const SiftMatchSummary again = match_sift(a.cview(), b.cview(), o);
  ASSERT_EQ(band.matches.size(), again.matches.size());  // deterministic
  for (std::size_t k = 0; k < band.matches.size(); ++k) EXPECT_EQ(band.matches[k].p2, again.matches[k].p2);
  // The affine prior's search over keypoints sorted along its parallel
  // epipolar lines returns exactly what a scan of every keypoint against the
  // band returns: an upper-left block of 1e-300 moves no line (it is below
  // an ulp of the other terms) but takes the scanning path.
  SiftMatchOptions scan = o;
  Eigen::Matrix3d tilted = *o.prior_F;
  tilted.topLeftCorner<2, 2>().setConstant(1e-300);
  scan.prior_F = tilted;
  const SiftMatchSummary scanned = match_sift(a.cview(), b.cview(), scan);
  EXPECT_GT(band.matches.size(), 100u);
  ASSERT_EQ(band.matches.size(), scanned.matches.size());
  for (std::size_t k = 0; k < band.matches.size(); ++k) {
    EXPECT_EQ(band.matches[k].p1, scanned.matches[k].p1);
    EXPECT_EQ(band.matches[k].p2, scanned.matches[k].p2);
  }
  std::printf("band search %.3f s, band scan %.3f s (the same %zu matches)\n", band.match_seconds,
              scanned.match_seconds, scanned.matches.size());
  // Matches of the brute force that the band search also returns.
  std::size_t shared = 0;
  for (const Match& m : brute.matches)
    for (const Match& n : band.matches)
      if (m.p1 == n.p1 && m.p2 == n.p2) {
        ++shared;
        break;
      }
  std::printf("600x600 windows, %lld/%lld keypoints: band %zu matches (rms %.3f px), matching %.3f s; brute force "
              "%zu matches (rms %.3f px), matching %.3f s; %zu shared; detection %.3f s\n",
              static_cast<long long>(band.keypoints1), static_cast<long long>(band.keypoints2), band.matches.size(),
              band.rms_epipolar_px, band.match_seconds, brute.matches.size(), brute.rms_epipolar_px,
              brute.match_seconds, shared, band.detect_seconds);
  EXPECT_EQ(band.ratio_matches, band.prior_matches);  // the band search only pairs points inside the band
  EXPECT_GE(shared, brute.matches.size() * 95 / 100);  // it finds (nearly) every brute-force match
  EXPECT_GE(band.matches.size(), brute.matches.size());
  EXPECT_LE(band.matches.size(), brute.matches.size() * 13 / 10);
  EXPECT_LT(band.rms_epipolar_px, brute.rms_epipolar_px + 0.05);
  // The default one-pass matcher with the prior gives the reference's matches.
  const SiftMatchSummary one = match_sift(a.cview(), b.cview(), one_pass);
  std::printf("with the prior: one-pass %zu matches, matching %.3f s\n", one.matches.size(), one.match_seconds);
  EXPECT_NEAR(static_cast<double>(one.prior_matches), static_cast<double>(brute.prior_matches),
              0.01 * static_cast<double>(brute.prior_matches) + 1);
  EXPECT_NEAR(static_cast<double>(one.matches.size()), static_cast<double>(brute.matches.size()),
              0.01 * static_cast<double>(brute.matches.size()) + 1);
  // Without a prior, the one-pass brute force gives OpenCV's matches exactly
  // (same distances up to float rounding; the ratio test rarely sits on a tie).
  o.prior_F.reset();
  reference.prior_F.reset();
  const SiftMatchSummary all = match_sift(a.cview(), b.cview(), o);
  const SiftMatchSummary all_cv = match_sift(a.cview(), b.cview(), reference);
  std::printf("no prior: one-pass %lld ratio matches in %.3f s, OpenCV %lld in %.3f s\n",
              static_cast<long long>(all.ratio_matches), all.match_seconds, static_cast<long long>(all_cv.ratio_matches),
              all_cv.match_seconds);
  EXPECT_NEAR(static_cast<double>(all.ratio_matches), static_cast<double>(all_cv.ratio_matches),
              0.01 * static_cast<double>(all_cv.ratio_matches) + 1);
  EXPECT_NEAR(static_cast<double>(all.matches.size()), static_cast<double>(all_cv.matches.size()),
              0.01 * static_cast<double>(all_cv.matches.size()) + 1);
}

}  // namespace
}  // namespace tessera::geometry

namespace tessera::geometry {
namespace {

// Resident-set figures of this process from /proc/self/status (KiB).
long status_kib(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string k;
  long v = -1;
  while (in >> k) {
    if (k == key) {
      in >> v;
      return v;
    }
    std::getline(in, k);
  }
  return -1;
}

// The declared SIFT memory bounds what detection really holds: measured in a
// forked child (its peak resident set reset first, through clear_refs) on a
// real textured window, two-sided so that a gross overestimate fails too.
TEST(Features, DeclaredSiftMemoryBoundsTheMeasuredPeak) {
  const Image<float> win = read_window(tessera::testing::pleiades(1), Rect{0, 0, 1000, 1000});
  SiftOptions o;
  o.max_keypoints = 2000;
  const std::int64_t declared = sift_detect_bytes(1000, 1000, o);
  if (testing::under_sanitizer()) GTEST_SKIP() << "a sanitizer's own memory is in the peak RSS";
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    { std::ofstream("/proc/self/clear_refs") << "5"; }
    const long before = status_kib("VmRSS:");
    const KeypointSet k = detect_sift(win.cview(), o);
    const long grown = status_kib("VmHWM:") - before;
    const long out[2] = {grown, static_cast<long>(k.keypoints.size())};
    if (write(fds[1], out, sizeof out) != sizeof out) _exit(2);
    _exit(0);
  }
  long got[2] = {0, 0};
  ASSERT_EQ(read(fds[0], got, sizeof got), static_cast<ssize_t>(sizeof got));
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  const double measured = double(got[0]) * 1024.0;
  std::printf("SIFT on 1000 x 1000: %ld keypoints, peak growth %.1f MiB, declared %.1f MiB\n", got[1],
              measured / double(1 << 20), double(declared) / double(1 << 20));
  EXPECT_GT(got[1], 100);
  EXPECT_LE(measured, double(declared));
  EXPECT_GE(measured, 0.4 * double(declared)) << "the declaration is far above what SIFT holds";
}

}  // namespace
}  // namespace tessera::geometry
