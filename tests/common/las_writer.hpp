// A LAS writer for tests, by the specification's byte offsets (ASPRS LAS
// 1.2 and 1.4), independent of the reader in stereo/dsm/las.hpp: 1.2 point
// format 1 with a GeoKeyDirectory record (an EPSG code), or 1.4 point format
// 6 with an OGC WKT record; scale 0.001 m, offsets (500000, 3300000, 0).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace tessera::testing {

struct TestPoint {
  double e, n, z;
  int cls = 2;
  bool withheld = false;
};

template <class T>
inline void put(std::vector<unsigned char>& b, std::size_t at, T v) {
  if (b.size() < at + sizeof v) b.resize(at + sizeof v, 0);
  std::memcpy(b.data() + at, &v, sizeof v);
}

// A LAS file by the specification's byte offsets: 1.2 format 1 with a
// GeoKeyDirectory (EPSG code), or 1.4 format 6 with an OGC WKT record.
inline void write_las(const std::filesystem::path& path, const std::vector<TestPoint>& points, bool v14, int epsg, const std::string& wkt,
               int format_byte_flags = 0, bool with_crs = true) {
  const std::uint16_t header_size = v14 ? 375 : 227;
  const int format = v14 ? 6 : 1;
  const std::uint16_t record = v14 ? 30 : 28;
  std::vector<unsigned char> vlr;
  if (with_crs) {
    std::vector<unsigned char> data;
    std::uint16_t id = 0;
    if (v14) {
      data.assign(wkt.begin(), wkt.end());
      data.push_back(0);
      id = 2112;
    } else {
      for (const std::uint16_t k : {1, 1, 0, 1, 3072, 0, 1, static_cast<int>(epsg)}) put(data, data.size(), k);
      id = 34735;
    }
    vlr.assign(54, 0);
    std::memcpy(vlr.data() + 2, "LASF_Projection", 15);
    put<std::uint16_t>(vlr, 18, id);
    put<std::uint16_t>(vlr, 20, static_cast<std::uint16_t>(data.size()));
    vlr.insert(vlr.end(), data.begin(), data.end());
  }
  std::vector<unsigned char> h(header_size, 0);
  std::memcpy(h.data(), "LASF", 4);
  h[24] = 1;
  h[25] = v14 ? 4 : 2;
  put<std::uint16_t>(h, 94, header_size);
  put<std::uint32_t>(h, 96, static_cast<std::uint32_t>(header_size + vlr.size()));
  put<std::uint32_t>(h, 100, with_crs ? 1 : 0);
  h[104] = static_cast<unsigned char>(format | format_byte_flags);
  put<std::uint16_t>(h, 105, record);
  put<std::uint32_t>(h, 107, v14 ? 0 : static_cast<std::uint32_t>(points.size()));
  const double scale = 0.001, oe = 500000, on = 3300000, oz = 0;
  for (int k = 0; k < 3; ++k) put<double>(h, 131 + 8 * k, scale);
  put<double>(h, 155, oe);
  put<double>(h, 163, on);
  put<double>(h, 171, oz);
  if (v14) put<std::uint64_t>(h, 247, points.size());
  std::vector<unsigned char> body;
  for (const TestPoint& p : points) {
    std::vector<unsigned char> r(record, 0);
    put<std::int32_t>(r, 0, static_cast<std::int32_t>(std::lround((p.e - oe) / scale)));
    put<std::int32_t>(r, 4, static_cast<std::int32_t>(std::lround((p.n - on) / scale)));
    put<std::int32_t>(r, 8, static_cast<std::int32_t>(std::lround((p.z - oz) / scale)));
    if (v14) {
      r[14] = 0x11;  // return 1 of 1
      r[15] = p.withheld ? 0x04 : 0;
      r[16] = static_cast<unsigned char>(p.cls);
    } else {
      r[14] = 0x09;
      r[15] = static_cast<unsigned char>((p.cls & 0x1F) | (p.withheld ? 0x80 : 0));
    }
    body.insert(body.end(), r.begin(), r.end());
  }
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(h.data()), static_cast<std::streamsize>(h.size()));
  out.write(reinterpret_cast<const char*>(vlr.data()), static_cast<std::streamsize>(vlr.size()));
  out.write(reinterpret_cast<const char*>(body.data()), static_cast<std::streamsize>(body.size()));
}

}  // namespace tessera::testing
