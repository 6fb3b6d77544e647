#include "tessera/geometry/fundamental.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <Eigen/Eigenvalues>

#include <cmath>

#include "tessera/core/error.hpp"

namespace tessera::geometry {

void FundamentalOptions::validate() const {
  if (!(inlier_threshold_px > 0 && std::isfinite(inlier_threshold_px)))
    fail_input("FundamentalOptions.inlier_threshold_px = ", inlier_threshold_px, ": must be finite and > 0");
  if (!(confidence > 0 && confidence < 1))
    fail_input("FundamentalOptions.confidence = ", confidence, ": must be in (0, 1)");
  if (max_iterations < 1) fail_input("FundamentalOptions.max_iterations = ", max_iterations, ": must be >= 1");
}

namespace {

// One representative per projective model: unit norm, largest entry positive.
Eigen::Matrix3d normalised(Eigen::Matrix3d F) {
  F /= F.norm();
  Eigen::Index r = 0, c = 0;
  F.cwiseAbs().maxCoeff(&r, &c);
  if (F(r, c) < 0) F = -F;
  return F;
}

// Inliers of F under epipolar_distance(); fills the summary.
FundamentalSummary score(const Eigen::Matrix3d& F, std::span<const Match> matches, double threshold) {
  FundamentalSummary s;
  s.F = F;
  s.inliers.assign(matches.size(), false);
  double sum2 = 0;
  for (std::size_t i = 0; i < matches.size(); ++i) {
    const double d = epipolar_distance(F, matches[i]);
    if (d <= threshold) {  // NaN (a point at an epipole) is never an inlier
      s.inliers[i] = true;
      ++s.inlier_count;
      sum2 += d * d;
      s.max_epipolar_px = std::max(s.max_epipolar_px, d);
    }
  }
  s.rms_epipolar_px = s.inlier_count ? std::sqrt(sum2 / static_cast<double>(s.inlier_count)) : 0.0;
  return s;
}

Eigen::Matrix3d to_eigen(const cv::Mat& m) {
  Eigen::Matrix3d F;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) F(r, c) = m.at<double>(r, c);
  return F;
}

// True if the points of one image, weighted by the mask, lie on a line (or a
// point): then F is not fixed by them.
bool collinear(std::span<const Match> matches, const std::vector<bool>& mask, bool first) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  double n = 0;
  for (std::size_t i = 0; i < matches.size(); ++i)
    if (mask[i]) mean += first ? matches[i].p1 : matches[i].p2, n += 1;
  if (n < 3) return true;
  mean /= n;
  Eigen::Matrix2d C = Eigen::Matrix2d::Zero();
  for (std::size_t i = 0; i < matches.size(); ++i)
    if (mask[i]) {
      const Eigen::Vector2d d = (first ? matches[i].p1 : matches[i].p2) - mean;
      C += d * d.transpose();
    }
  const Eigen::Vector2d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(C).eigenvalues();
  // Spread across the line below a thousandth of the spread along it.
  return !(ev[0] > 1e-6 * ev[1]);
}

}  // namespace

FundamentalSummary estimate_fundamental(std::span<const Match> matches, const FundamentalOptions& options) {
  options.validate();
  const int n = static_cast<int>(matches.size());
  if (n < 8) fail_input("estimate_fundamental: ", n, " matches given, at least 8 are needed");
  // Centred coordinates: chip coordinates can be large, and OpenCV's own
  // normalisation happens after its samples are drawn.
  Eigen::Vector2d c1 = Eigen::Vector2d::Zero(), c2 = Eigen::Vector2d::Zero();
  for (const Match& m : matches) {
    if (!m.p1.allFinite() || !m.p2.allFinite()) fail_input("estimate_fundamental: a match has non-finite coordinates");
    c1 += m.p1, c2 += m.p2;
  }
  c1 /= n, c2 /= n;
  cv::Mat p1(n, 2, CV_64F), p2(n, 2, CV_64F);
  for (int i = 0; i < n; ++i) {
    const Match& m = matches[static_cast<std::size_t>(i)];
    p1.at<double>(i, 0) = m.p1.x() - c1.x(), p1.at<double>(i, 1) = m.p1.y() - c1.y();
    p2.at<double>(i, 0) = m.p2.x() - c2.x(), p2.at<double>(i, 1) = m.p2.y() - c2.y();
  }
  cv::UsacParams params;  // MSAC score, uniform sampler, inner local optimisation
  params.confidence = options.confidence;
  params.maxIterations = options.max_iterations;
  params.threshold = options.inlier_threshold_px;
  params.randomGeneratorState = options.seed;
  params.isParallel = false;  // parallel sampling would make the result depend on scheduling
  cv::Mat mask;
  cv::Mat Fc;
  try {
    Fc = cv::findFundamentalMat(p1, p2, mask, params);
  } catch (const cv::Exception& e) {
    fail_input("estimate_fundamental: OpenCV found no model (", e.what(), ")");
  }
  if (Fc.rows != 3 || Fc.cols != 3 || Fc.type() != CV_64F)
    fail_input("estimate_fundamental: no fundamental matrix is consistent with the ", n,
               " matches (degenerate configuration or too many outliers)");
  // Back to the callers' coordinates: x_c = T x, so F = T2^T Fc T1.
  Eigen::Matrix3d T1 = Eigen::Matrix3d::Identity(), T2 = Eigen::Matrix3d::Identity();
  T1.topRightCorner<2, 1>() = -c1;
  T2.topRightCorner<2, 1>() = -c2;
  FundamentalSummary best = score(normalised(T2.transpose() * to_eigen(Fc) * T1), matches, options.inlier_threshold_px);
  // Polish: a normalised 8-point fit on the inliers of our own metric,
  // kept only if it does not lose inliers and lowers the residual.
  if (best.inlier_count >= 8) {
    cv::Mat q1(static_cast<int>(best.inlier_count), 2, CV_64F), q2(q1.rows, 2, CV_64F);
    int k = 0;
    for (int i = 0; i < n; ++i)
      if (best.inliers[static_cast<std::size_t>(i)]) {
        p1.row(i).copyTo(q1.row(k));
        p2.row(i).copyTo(q2.row(k));
        ++k;
      }
    const cv::Mat Fl = cv::findFundamentalMat(q1, q2, cv::FM_8POINT);
    if (Fl.rows == 3 && Fl.cols == 3) {
      const FundamentalSummary polished =
          score(normalised(T2.transpose() * to_eigen(Fl) * T1), matches, options.inlier_threshold_px);
      if (polished.inlier_count >= best.inlier_count && polished.rms_epipolar_px < best.rms_epipolar_px)
        best = polished;
    }
  }
  if (best.inlier_count >= 8 && (collinear(matches, best.inliers, true) || collinear(matches, best.inliers, false)))
    fail_input("estimate_fundamental: the inlier points lie on a line in one image; F is not determined by them");
  if (best.inlier_count < 8 || !best.F.allFinite())
    fail_input("estimate_fundamental: no fundamental matrix has 8 inliers within ", options.inlier_threshold_px,
               " px among the ", n, " matches");
  return best;
}

}  // namespace tessera::geometry
