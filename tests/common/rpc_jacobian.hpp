// The Jacobian of an RPC's projection per metre east, north and up at a
// ground point, by central differences of 1 m in a local frame there: what
// the bias tests use to fit the gauge (the one world shift tie points cannot
// see) between found and injected biases.
#pragma once

#include <Eigen/Core>

#include "tessera/geometry/local_frame.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::testing {

inline Eigen::Matrix<double, 2, 3> rpc_jacobian_enu(const geometry::RpcModel& rpc, double lon, double lat, double h) {
  const geometry::LocalFrame frame(lon, lat, h);
  Eigen::Matrix<double, 2, 3> j;
  for (int c = 0; c < 3; ++c) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[c] = 1.0;
    const Eigen::Vector3d plus = frame.to_geodetic(e), minus = frame.to_geodetic(-e);
    j.col(c) = 0.5 * (rpc.project(plus.x(), plus.y(), plus.z()) - rpc.project(minus.x(), minus.y(), minus.z()));
  }
  return j;
}

}  // namespace tessera::testing
