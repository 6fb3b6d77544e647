// The bias solver (bias_adjustment.hpp) on tracks made from known geometry:
// world points projected by the real Pleiades RPCs with known biases added,
// so the truth is exact. Four images: the pair, and each of its RPCs shifted
// by a constant (two more views of the same geometry, so tracks of 2, 3 and 4
// views exist; every track holds images 0 and 1, whose rays intersect well).
// What is checked: the biases found (up to the gauge: one world shift), and
// the memory budget:
// a problem beyond it keeps the tracks with the most views, stays within it,
// and finds the same biases to 0.02 px.
#include "tessera/geometry/bias_adjustment.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include <Eigen/Dense>

#include "tessera/core/error.hpp"
#include "rpc_jacobian.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

struct KnownTracks {
  std::vector<RpcModel> rpcs;  // the RPCs the solver is given (without the biases)
  std::vector<Eigen::Vector2d> injected;
  std::vector<BiasTrack> tracks;
  BiasAdjustmentOptions options;
};

// 3000 tracks over the pair's common view at heights 2150-2450 m: a third of
// them with 2 views, a third 3, a third 4; noise of at most 0.05 px.
KnownTracks known_tracks() {
  KnownTracks k;
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  k.rpcs = {r1, r2, apply_bias(r1, 40.0, -25.0), apply_bias(r2, -15.0, 30.0)};
  k.injected = {{0.0, 0.0}, {0.8, -0.6}, {-0.4, 0.3}, {0.5, 0.9}};
  std::uint32_t state = 12345;
  auto uniform = [&] {  // deterministic, in [0, 1)
    state = state * 1664525u + 1013904223u;
    return double(state >> 8) / double(1u << 24);
  };
  for (int t = 0; t < 3000; ++t) {
    const double h = 2150 + 300 * uniform();
    const Localization l = localize(r1, 100 + 800 * uniform(), 100 + 800 * uniform(), h);
    if (!l.ok()) continue;
    BiasTrack track;
    const int views = 2 + t % 3;
    for (int i = 0; i < 4; ++i) {
      if ((views == 2 && i >= 2) || (views == 3 && i == 2 + t % 2)) continue;
      const Eigen::Vector2d noise(0.1 * uniform() - 0.05, 0.1 * uniform() - 0.05);
      track.views.push_back({i, k.rpcs[static_cast<std::size_t>(i)].project(l.lon, l.lat, h) +
                                    k.injected[static_cast<std::size_t>(i)] + noise});
    }
    k.tracks.push_back(track);
  }
  k.options.height_min = 2100, k.options.height_max = 2500;
  return k;
}

const std::vector<std::string> kNames = {"pleiades 1", "pleiades 2", "pleiades 1 shifted", "pleiades 2 shifted"};

// The largest |found_i - injected_i - J_i t| over the images, t the world
// shift fitted by least squares: tie points cannot see a common shift of
// the world (the header's gauge), so the biases are true up to one.
double largest_error(const BiasAdjustment& a, const KnownTracks& k) {
  const RpcModel& r = k.rpcs[0];
  const auto n = static_cast<Eigen::Index>(k.rpcs.size());
  Eigen::MatrixXd jac(2 * n, 3);
  Eigen::VectorXd c(2 * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    jac.block<2, 3>(2 * i, 0) = testing::rpc_jacobian_enu(k.rpcs[static_cast<std::size_t>(i)], r.lon_off, r.lat_off, r.height_off);
    c.segment<2>(2 * i) = a.bias[static_cast<std::size_t>(i)] - k.injected[static_cast<std::size_t>(i)];
  }
  const Eigen::Vector3d t = jac.colPivHouseholderQr().solve(c);
  return (jac * t - c).cwiseAbs().maxCoeff();
}

TEST(BiasAdjustment, FindsTheInjectedBiases) {
  const KnownTracks k = known_tracks();
  const BiasAdjustment a = adjust_rpc_biases(k.rpcs, k.tracks, k.options, kNames);
  const double error = largest_error(a, k);
  std::printf("%lld tracks, %lld observations, %lld outliers: largest bias error %.4f px, after RMS %.4f px\n",
              static_cast<long long>(a.tracks), static_cast<long long>(a.observations),
              static_cast<long long>(a.outliers), error, a.after.rms_px);
  EXPECT_EQ(a.tracks_over_budget, 0);
  EXPECT_EQ(a.bias[0], Eigen::Vector2d(0, 0));
  // The noise is uniform in +-0.05 px, over 3000 tracks.
  EXPECT_LT(error, 0.02);
  EXPECT_LT(a.after.rms_px, 0.06);
}

TEST(BiasAdjustment, AProblemBeyondTheBudgetKeepsTheLongestTracksAndTheBiases) {
  KnownTracks k = known_tracks();
  const BiasAdjustment full = adjust_rpc_biases(k.rpcs, k.tracks, k.options, kNames);
  i64 observations = 0;
  for (const BiasTrack& t : k.tracks) observations += static_cast<i64>(t.views.size());
  k.options.memory_budget = observations / 2 * kSolverBytesPerObservation;
  const BiasAdjustment half = adjust_rpc_biases(k.rpcs, k.tracks, k.options, kNames);
  std::printf("budget for %lld of %lld observations: %lld tracks left out, %lld kept (%lld of 4 views)\n",
              static_cast<long long>(observations / 2), static_cast<long long>(observations),
              static_cast<long long>(half.tracks_over_budget), static_cast<long long>(half.tracks),
              static_cast<long long>(half.tracks_by_views.count(4) ? half.tracks_by_views.at(4) : 0));
  EXPECT_GT(half.tracks_over_budget, 0);
  EXPECT_LE((half.observations + half.outliers) * kSolverBytesPerObservation, k.options.memory_budget);
  // The 4-view tracks all stay (they hold a third of the tracks and 4/9 of
  // the observations, within half), but for the few the 3-sigma cut shortens
  // (it takes 2-4 % of the full problem's); the 2-view ones go first.
  i64 given_4_views = 0;
  for (const BiasTrack& t : k.tracks) given_4_views += t.views.size() == 4;
  EXPECT_GT(half.tracks_by_views.at(4), given_4_views * 95 / 100);
  EXPECT_LT(half.tracks_by_views.count(2) ? half.tracks_by_views.at(2) : 0, full.tracks_by_views.at(2));
  for (std::size_t i = 0; i < k.rpcs.size(); ++i) EXPECT_LT((half.bias[i] - full.bias[i]).norm(), 0.02) << kNames[i];
  EXPECT_LT(largest_error(half, k), 0.02);
}

TEST(BiasAdjustment, RefusesANegativeBudget) {
  KnownTracks k = known_tracks();
  k.options.memory_budget = -1;
  EXPECT_THROW(adjust_rpc_biases(k.rpcs, k.tracks, k.options, kNames), InputError);
}

}  // namespace
}  // namespace tessera::geometry
