// PushbroomCamera: a physical linear-array (pushbroom) satellite camera, the
// "true" camera of each image of a synthetic AOI (DESIGN.md section 6).
//
// Model:
//  * Orbit: circular, Earth-fixed (Earth rotation is folded into the ground
//    track heading), radius = |target| + altitude, angular rate set so that
//    the sub-satellite point moves at ground_speed over the target's radius.
//    Time t = 0 is when the camera looks straight at the target.
//  * Position at t = 0: the satellite sits where the target is seen at the
//    requested satellite azimuth (clockwise from north, seen from the target)
//    and off-nadir angle (at the satellite, between nadir and the line of
//    sight). The orbit's velocity at t = 0 follows heading_deg (ground track,
//    clockwise from north).
//  * Attitude: fixed in the orbital frame (radial, along-track, cross-track),
//    so the line of sight turns with the orbit, times a slowly varying jitter
//    R_j(t) = R_y(roll) R_x(pitch) R_z(yaw) about the camera's own axes, each
//    angle a sum of sinusoids (JitterTerm). Camera axes: z = line of sight,
//    y = along track (the normal of the sensor plane), x = y cross z (the
//    array direction; it gives a non-mirrored image: east to the right when
//    flying south).
//  * Sensor: one line of `width` detectors, focal length f = altitude / gsd
//    pixels, so that a detector sees gsd metres at nadir; detector column x
//    looks along (x - (width - 1) / 2, 0, f) in camera axes. Line y is read at
//    t(y) = (y - (height - 1) / 2) * line_period; the line period is chosen so
//    that pixels are square on the ground at the target (along-track step =
//    across-track step at the target height).
//
// Conventions: image (x, y) = (column, row), centre of the top-left pixel at
// (0, 0); the target is imaged at ((width-1)/2, (height-1)/2) up to jitter.
// Heights are metres above the WGS84 ellipsoid. Projection and localization
// are defined for any (x, y), also outside [0, width) x [0, height).
//
// Accuracy: project() solves n(t) . (P - S(t)) = 0 (the point crosses the
// sensor plane) by Newton iteration, stopped once a step is below 1e-7 line
// periods (the error left is then far below that: convergence is quadratic);
// localize() intersects the viewing ray with the surface of constant
// ellipsoidal height h by Newton iteration on the geodetic height to 1e-9 m.
// synth_pushbroom_camera_test checks round trips to < 1e-6 px and < 1e-6 m.
//
// Failure modes: invalid options (validate()) are InputError naming the
// option and what is allowed; a point behind the camera, or one the
// iteration cannot place on a line (the sensor plane never sweeps over it),
// is an InputError.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "tessera/core/rect.hpp"
#include "tessera/geometry/rpc_fit.hpp"
#include "tessera/geometry/synth/wgs84.hpp"

namespace tessera::geometry::synth {

enum class JitterAxis { Roll, Pitch, Yaw };

// One sinusoid of the attitude jitter: angle(t) = amplitude * sin(2 pi f t + phase).
struct JitterTerm {
  JitterAxis axis = JitterAxis::Roll;
  double amplitude_urad = 0;
  double frequency_hz = 0;
  double phase_rad = 0;
};

// A jitter typical of a stabilized agile platform, deterministic for a seed:
// per axis two sinusoids of 0.4-1 Hz and 1-2.5 urad (a few pixels at 617 km),
// slow enough over the ~0.2 s of a 5000-line chip for a third-order RPC to
// follow (RMS < 0.01 px) yet bending the epipolar curves by about a pixel.
std::vector<JitterTerm> default_jitter(std::uint64_t seed);

struct PushbroomOptions {
  Geodetic target;                  // the AOI centre (imaged at the image centre)
  double altitude_m = 617000;       // WorldView-3
  double ground_speed_mps = 7000;   // of the sub-satellite point
  double heading_deg = 192;         // ground track, clockwise from north (descending sun-synchronous)
  double off_nadir_deg = 15;        // 0 .. 45
  double satellite_azimuth_deg = 90;  // seen from the target, clockwise from north
  double gsd_m = 0.3;               // across-track ground sample at nadir
  i64 width = 5000;                 // detectors per line
  i64 height = 5000;                // lines
  std::vector<JitterTerm> jitter;   // empty: no jitter

  // Throws InputError naming the option (target.lat_deg, jitter[2].frequency_hz,
  // ...) and what is allowed.
  void validate() const;
};

class PushbroomCamera {
 public:
  // Throws InputError when options.validate() fails.
  explicit PushbroomCamera(const PushbroomOptions& options);

  const PushbroomOptions& options() const { return options_; }
  i64 width() const { return options_.width; }
  i64 height() const { return options_.height; }
  double focal_px() const { return focal_px_; }
  double line_period_s() const { return line_period_; }

  // Time (s) at which line y is read, and its inverse.
  double line_time(double y) const { return (y - centre_y_) * line_period_; }
  double line_of_time(double t) const { return t / line_period_ + centre_y_; }

  // Satellite position (ECEF, m) and camera axes (columns x, y, z in ECEF) at time t.
  Eigen::Vector3d position(double t) const;
  Eigen::Matrix3d attitude(double t) const;

  // Unit viewing direction (ECEF) of image point (x, y), from position(line_time(y)).
  Eigen::Vector3d ray_direction(double x, double y) const;

  // World point (ECEF) -> image (x, y).
  Eigen::Vector2d project_ecef(const Eigen::Vector3d& p) const;
  Eigen::Vector2d project(const Geodetic& g) const { return project_ecef(geodetic_to_ecef(g)); }
  Eigen::Vector2d project(double lon_deg, double lat_deg, double h) const {
    return project(Geodetic{lon_deg, lat_deg, h});
  }

  // Image (x, y) at ellipsoidal height h -> ECEF point / geodetic coordinates.
  Eigen::Vector3d localize_ecef(double x, double y, double h) const;
  Geodetic localize(double x, double y, double h) const { return ecef_to_geodetic(localize_ecef(x, y, h)); }

  // Viewing geometry at a ground point (degrees): the satellite's azimuth
  // (clockwise from north) and elevation seen from the point at the time the
  // point is imaged, and the off-nadir angle at the satellite.
  struct ViewAngles {
    double satellite_azimuth_deg = 0;
    double satellite_elevation_deg = 0;
    double off_nadir_deg = 0;
  };
  ViewAngles view_angles(const Geodetic& g) const;

 private:
  Eigen::Vector3d localize_at_time(double t, double x, double h) const;
  Eigen::Matrix3d jitter_rotation(double t) const;
  double sensor_plane_distance(const Eigen::Vector3d& p, double t) const;

  PushbroomOptions options_;
  Eigen::Vector3d orbit_r0_, orbit_v0_;  // orbit plane basis (unit), r0 at t = 0
  double orbit_radius_ = 0, orbit_rate_ = 0;  // m, rad/s
  Eigen::Matrix3d camera_in_orbit_;  // camera axes in the orbital frame at t = 0
  double focal_px_ = 0, centre_x_ = 0, centre_y_ = 0, line_period_ = 0;
};

// The RPC fitted to the camera (geometry/rpc_fit.hpp) over the ground box its
// image covers between heights h_min and h_max, with the fit's residuals.
RpcFit fit_camera_rpc(const PushbroomCamera& camera, double h_min, double h_max);

}  // namespace tessera::geometry::synth
