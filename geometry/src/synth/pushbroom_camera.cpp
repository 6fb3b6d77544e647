#include "tessera/geometry/synth/pushbroom_camera.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "tessera/core/error.hpp"
#include "tessera/geometry/synth/random.hpp"

namespace tessera::geometry::synth {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

bool finite(double v) { return std::isfinite(v); }

// Angle (rad) between the line of sight from s to p and the geodetic nadir at s.
double off_nadir_angle(const Eigen::Vector3d& s, const Eigen::Vector3d& p) {
  const Geodetic sub = ecef_to_geodetic(s);
  const Eigen::Vector3d nadir = -ellipsoid_normal(sub.lon_deg, sub.lat_deg);
  const double c = nadir.dot((p - s).normalized());
  return std::acos(std::clamp(c, -1.0, 1.0));
}

// Nearest positive s with s.t. |o + s d| on the ellipsoid of semi-axes
// (a + h, a + h, b + h); NaN when the ray misses it.
double ellipsoid_hit(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double h) {
  const double ra = wgs84::semi_major + h, rb = wgs84::semi_minor + h;
  const Eigen::Vector3d w(1.0 / (ra * ra), 1.0 / (ra * ra), 1.0 / (rb * rb));
  const double qa = (d.array() * d.array() * w.array()).sum();
  const double qb = 2.0 * (o.array() * d.array() * w.array()).sum();
  const double qc = (o.array() * o.array() * w.array()).sum() - 1.0;
  const double disc = qb * qb - 4.0 * qa * qc;
  if (disc < 0) return std::numeric_limits<double>::quiet_NaN();
  const double sq = std::sqrt(disc);
  // Numerically stable roots.
  const double q = -0.5 * (qb + std::copysign(sq, qb));
  double s0 = q / qa, s1 = qc / q;
  if (s0 > s1) std::swap(s0, s1);
  if (s0 > 0) return s0;
  if (s1 > 0) return s1;
  return std::numeric_limits<double>::quiet_NaN();
}
}  // namespace

std::vector<JitterTerm> default_jitter(std::uint64_t seed) {
  Rng rng(hash_coords(seed, 0x6a17));
  std::vector<JitterTerm> terms;
  for (JitterAxis axis : {JitterAxis::Roll, JitterAxis::Pitch, JitterAxis::Yaw}) {
    for (int k = 0; k < 2; ++k) {
      JitterTerm t;
      t.axis = axis;
      t.amplitude_urad = rng.uniform(1.0, 2.5);
      t.frequency_hz = rng.uniform(0.4, 1.0);
      t.phase_rad = rng.uniform(0.0, 2.0 * std::numbers::pi);
      terms.push_back(t);
    }
  }
  return terms;
}

void PushbroomOptions::validate() const {
  const char* what = "pushbroom camera option ";
  if (!finite(target.lon_deg)) fail_input(what, "target.lon_deg = ", target.lon_deg, ": must be finite");
  if (!(target.lat_deg > -85.0 && target.lat_deg < 85.0))
    fail_input(what, "target.lat_deg = ", target.lat_deg, ": must lie in (-85, 85) deg");
  if (!(target.height >= -500.0 && target.height <= 9000.0))
    fail_input(what, "target.height = ", target.height, ": must lie in [-500, 9000] m");
  if (!(altitude_m >= 200e3 && altitude_m <= 2000e3))
    fail_input(what, "altitude_m = ", altitude_m, ": must lie in [200000, 2000000] m");
  if (!(ground_speed_mps > 100.0 && ground_speed_mps <= 10000.0))
    fail_input(what, "ground_speed_mps = ", ground_speed_mps, ": must lie in (100, 10000] m/s");
  if (!finite(heading_deg)) fail_input(what, "heading_deg = ", heading_deg, ": must be finite");
  if (!(off_nadir_deg >= 0.0 && off_nadir_deg <= 45.0))
    fail_input(what, "off_nadir_deg = ", off_nadir_deg, ": must lie in [0, 45] deg");
  if (!finite(satellite_azimuth_deg))
    fail_input(what, "satellite_azimuth_deg = ", satellite_azimuth_deg, ": must be finite");
  if (!(gsd_m >= 0.05 && gsd_m <= 10.0)) fail_input(what, "gsd_m = ", gsd_m, ": must lie in [0.05, 10] m");
  if (width < 1 || width > 1000000) fail_input(what, "width = ", width, ": must lie in [1, 1000000] pixels");
  if (height < 1 || height > 1000000) fail_input(what, "height = ", height, ": must lie in [1, 1000000] lines");
  for (std::size_t i = 0; i < jitter.size(); ++i) {
    const JitterTerm& t = jitter[i];
    if (!(t.amplitude_urad >= 0 && t.amplitude_urad <= 1000))
      fail_input(what, "jitter[", i, "].amplitude_urad = ", t.amplitude_urad, ": must lie in [0, 1000] urad");
    if (!(t.frequency_hz >= 0 && t.frequency_hz <= 1000))
      fail_input(what, "jitter[", i, "].frequency_hz = ", t.frequency_hz, ": must lie in [0, 1000] Hz");
    if (!finite(t.phase_rad)) fail_input(what, "jitter[", i, "].phase_rad = ", t.phase_rad, ": must be finite");
  }
}

PushbroomCamera::PushbroomCamera(const PushbroomOptions& options) : options_(options) {
  options.validate();
  const Eigen::Vector3d target = geodetic_to_ecef(options.target);
  const Eigen::Matrix3d enu = enu_basis(options.target.lon_deg, options.target.lat_deg);
  orbit_radius_ = target.norm() + options.altitude_m;
  orbit_rate_ = options.ground_speed_mps / target.norm();

  // Satellite at t = 0: along the requested azimuth, at the elevation whose
  // off-nadir angle is the requested one (found by bisection: the off-nadir
  // angle falls monotonically as the elevation rises).
  const double az = options.satellite_azimuth_deg * kDeg;
  auto satellite_at = [&](double elevation) {
    const Eigen::Vector3d d =
        (enu * Eigen::Vector3d(std::sin(az) * std::cos(elevation), std::cos(az) * std::cos(elevation),
                               std::sin(elevation)))
            .normalized();
    const double b = target.dot(d), c = target.squaredNorm() - orbit_radius_ * orbit_radius_;
    const double range = -b + std::sqrt(b * b - c);
    return Eigen::Vector3d(target + range * d);
  };
  double lo = 5.0 * kDeg, hi = 90.0 * kDeg;
  const double wanted = options.off_nadir_deg * kDeg;
  for (int i = 0; i < 80; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (off_nadir_angle(satellite_at(mid), target) > wanted) lo = mid; else hi = mid;
  }
  const Eigen::Vector3d s0 = satellite_at(0.5 * (lo + hi));

  // Orbit plane: through s0 with the ground track heading of the sub-satellite point.
  orbit_r0_ = s0.normalized();
  const Geodetic sub = ecef_to_geodetic(s0);
  const Eigen::Matrix3d sub_enu = enu_basis(sub.lon_deg, sub.lat_deg);
  const double heading = options.heading_deg * kDeg;
  Eigen::Vector3d v = std::sin(heading) * sub_enu.col(0) + std::cos(heading) * sub_enu.col(1);
  orbit_v0_ = (v - v.dot(orbit_r0_) * orbit_r0_).normalized();

  // Camera axes at t = 0, stored in the orbital frame so they turn with the orbit.
  const Eigen::Vector3d z = (target - s0).normalized();
  const Eigen::Vector3d y = (orbit_v0_ - orbit_v0_.dot(z) * z).normalized();
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d camera;
  camera << x, y, z;
  Eigen::Matrix3d orbit0;
  orbit0 << orbit_r0_, orbit_v0_, orbit_r0_.cross(orbit_v0_);
  camera_in_orbit_ = orbit0.transpose() * camera;

  focal_px_ = options.altitude_m / options.gsd_m;
  centre_x_ = 0.5 * static_cast<double>(options.width - 1);
  centre_y_ = 0.5 * static_cast<double>(options.height - 1);

  // Square ground pixels at the target: across-track step of one detector
  // against the speed at which the line sweeps the ground.
  const double h0 = options.target.height;
  const double across = (localize_at_time(0, centre_x_ + 0.5, h0) - localize_at_time(0, centre_x_ - 0.5, h0)).norm();
  const double dt = 1e-3;
  const double speed = (localize_at_time(dt, centre_x_, h0) - localize_at_time(-dt, centre_x_, h0)).norm() / (2 * dt);
  line_period_ = across / speed;
}

Eigen::Vector3d PushbroomCamera::position(double t) const {
  const double a = orbit_rate_ * t;
  return orbit_radius_ * (std::cos(a) * orbit_r0_ + std::sin(a) * orbit_v0_);
}

Eigen::Matrix3d PushbroomCamera::jitter_rotation(double t) const {
  double roll = 0, pitch = 0, yaw = 0;
  for (const JitterTerm& j : options_.jitter) {
    const double angle = 1e-6 * j.amplitude_urad * std::sin(2.0 * std::numbers::pi * j.frequency_hz * t + j.phase_rad);
    (j.axis == JitterAxis::Roll ? roll : j.axis == JitterAxis::Pitch ? pitch : yaw) += angle;
  }
  // Roll turns about the along-track axis (moves the footprint across track),
  // pitch about the array axis (moves it along track), yaw about the line of sight.
  return (Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

Eigen::Matrix3d PushbroomCamera::attitude(double t) const {
  const double a = orbit_rate_ * t;
  const Eigen::Vector3d r = std::cos(a) * orbit_r0_ + std::sin(a) * orbit_v0_;
  const Eigen::Vector3d v = -std::sin(a) * orbit_r0_ + std::cos(a) * orbit_v0_;
  Eigen::Matrix3d orbit;
  orbit << r, v, orbit_r0_.cross(orbit_v0_);
  if (options_.jitter.empty()) return orbit * camera_in_orbit_;
  return orbit * camera_in_orbit_ * jitter_rotation(t);
}

Eigen::Vector3d PushbroomCamera::ray_direction(double x, double y) const {
  return (attitude(line_time(y)) * Eigen::Vector3d(x - centre_x_, 0.0, focal_px_)).normalized();
}

double PushbroomCamera::sensor_plane_distance(const Eigen::Vector3d& p, double t) const {
  return attitude(t).col(1).dot(p - position(t));
}

Eigen::Vector2d PushbroomCamera::project_ecef(const Eigen::Vector3d& p) const {
  // Newton on f(t) = n(t) . (p - S(t)), with a finite-difference slope; f is
  // nearly linear (the sensor plane sweeps the ground at a steady speed), so
  // it converges in 3-4 steps from t = 0. The step is capped at one second of
  // flight so a bad slope cannot throw the iteration off the orbit.
  double t = 0;
  // Newton converges quadratically: once a step is below 1e-7 lines the error
  // left is far below 1e-9 lines (and near the rounding noise of f).
  const double tolerance = 1e-7 * line_period_;
  const double dt = 10 * line_period_;
  bool converged = false;
  for (int i = 0; i < 60; ++i) {
    const double f = sensor_plane_distance(p, t);
    const double slope = (sensor_plane_distance(p, t + dt) - sensor_plane_distance(p, t - dt)) / (2 * dt);
    if (!(slope != 0.0) || !std::isfinite(slope)) break;
    const double step = std::clamp(-f / slope, -1.0, 1.0);
    t += step;
    if (std::abs(step) < tolerance) {
      converged = true;
      break;
    }
  }
  if (!converged)
    fail_input("pushbroom projection: the sensor plane never crosses the point (", p.x(), ", ", p.y(), ", ", p.z(),
               ") ECEF");
  const Eigen::Vector3d d = attitude(t).transpose() * (p - position(t));
  if (d.z() <= 0) fail_input("pushbroom projection: the point is behind the camera");
  return {centre_x_ + focal_px_ * d.x() / d.z(), line_of_time(t)};
}

Eigen::Vector3d PushbroomCamera::localize_at_time(double t, double x, double h) const {
  const Eigen::Vector3d o = position(t);
  const Eigen::Vector3d d = (attitude(t) * Eigen::Vector3d(x - centre_x_, 0.0, focal_px_)).normalized();
  // Start on the ellipsoid inflated by h (within ~h * e2 of the height-h
  // surface), then Newton on the geodetic height: its gradient is the normal.
  double s = ellipsoid_hit(o, d, h);
  if (!std::isfinite(s)) fail_input("pushbroom localization: the ray of column ", x, " misses the height ", h, " m");
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d p = o + s * d;
    const Geodetic g = ecef_to_geodetic(p);
    const double err = g.height - h;
    const double slope = d.dot(ellipsoid_normal(g.lon_deg, g.lat_deg));
    s -= err / slope;
    if (std::abs(err) < 1e-10) break;
  }
  return o + s * d;
}

Eigen::Vector3d PushbroomCamera::localize_ecef(double x, double y, double h) const {
  return localize_at_time(line_time(y), x, h);
}

PushbroomCamera::ViewAngles PushbroomCamera::view_angles(const Geodetic& g) const {
  const Eigen::Vector3d p = geodetic_to_ecef(g);
  const Eigen::Vector3d s = position(line_time(project_ecef(p).y()));
  const Eigen::Vector3d local = enu_basis(g.lon_deg, g.lat_deg).transpose() * (s - p).normalized();
  ViewAngles a;
  a.satellite_azimuth_deg = std::atan2(local.x(), local.y()) / kDeg;
  if (a.satellite_azimuth_deg < 0) a.satellite_azimuth_deg += 360.0;
  a.satellite_elevation_deg = std::asin(std::clamp(local.z(), -1.0, 1.0)) / kDeg;
  a.off_nadir_deg = off_nadir_angle(s, p) / kDeg;
  return a;
}

RpcFit fit_camera_rpc(const PushbroomCamera& camera, double h_min, double h_max) {
  const GroundBox box = ground_box_of_image(
      [&](double x, double y, double h) {
        const Geodetic g = camera.localize(x, y, h);
        return Eigen::Vector2d(g.lon_deg, g.lat_deg);
      },
      camera.width(), camera.height(), h_min, h_max);
  return fit_rpc([&](double lon, double lat, double h) { return camera.project(lon, lat, h); }, box);
}

}  // namespace tessera::geometry::synth
