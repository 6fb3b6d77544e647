// Internal: registers GDAL's drivers once per process (thread-safe), before
// the geometry module opens a dataset or creates an OGR transformation.
#pragma once

namespace tessera::geometry::detail {
void ensure_gdal_registered();
}  // namespace tessera::geometry::detail

namespace tessera::geometry {
using detail::ensure_gdal_registered;
}  // namespace tessera::geometry
