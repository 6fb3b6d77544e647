#include "tessera/raster/metadata.hpp"

#include <cpl_conv.h>
#include <cpl_minixml.h>
#include <cpl_string.h>
#include <gdal.h>

#include <memory>
#include <sstream>
#include <vector>

#include "gdal_common.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::raster {

namespace fs = std::filesystem;
using detail::GdalErrorScope;

Metadata read_metadata_domain(const fs::path& path, const std::string& domain) {
  ensure_gdal_registered();
  GDALDatasetH ds = detail::open_dataset(path);
  std::unique_ptr<void, void (*)(void*)> close(ds, [](void* h) { GDALClose(static_cast<GDALDatasetH>(h)); });
  Metadata out;
  // GDALGetMetadata returns GDAL's own list: read, never freed here.
  char** items = GDALGetMetadata(ds, domain.empty() ? nullptr : domain.c_str());
  for (char** item = items; item && *item; ++item) {
    char* key = nullptr;
    const char* value = CPLParseNameValue(*item, &key);
    if (key && value) out.emplace_back(key, value);
    CPLFree(key);
  }
  return out;
}

namespace {

// The text of an element: its first text child (CPLGetXMLValue's rule).
const char* text_of(const CPLXMLNode* element) {
  for (const CPLXMLNode* c = element->psChild; c; c = c->psNext)
    if (c->eType == CXT_Text) return c->pszValue;
  return nullptr;
}

void flatten(const CPLXMLNode* element, const std::string& prefix, Metadata& out) {
  for (const CPLXMLNode* c = element->psChild; c; c = c->psNext) {
    if (c->eType != CXT_Element) continue;
    const std::string path = prefix.empty() ? std::string(c->pszValue) : prefix + "." + c->pszValue;
    if (const char* text = text_of(c)) out.emplace_back(path, text);
    flatten(c, path, out);
  }
}

}  // namespace

std::optional<Metadata> read_xml_elements(const fs::path& xml, const std::string& element) {
  std::error_code ec;
  if (!fs::exists(xml, ec)) fail_input(xml.string(), ": no such file (reading its <", element, "> element)");
  CPLXMLNode* root = nullptr;
  {
    GdalErrorScope errors;
    root = CPLParseXMLFile(xml.c_str());
    if (!root) fail_input(xml.string(), ": not a well-formed XML file", GdalErrorScope::last());
  }
  std::unique_ptr<CPLXMLNode, void (*)(CPLXMLNode*)> guard(root, CPLDestroyXMLNode);
  // "=NAME" searches the whole tree, siblings of the root included.
  const CPLXMLNode* found = CPLSearchXMLNode(root, ("=" + element).c_str());
  if (!found) return std::nullopt;
  Metadata out;
  flatten(found, "", out);
  return out;
}

namespace {

const std::string* find_key(const Metadata& md, const std::string& key) {
  for (const auto& [k, v] : md)
    if (k == key) return &v;
  return nullptr;
}

std::vector<std::string> tokens_of(const std::string& text) {
  std::istringstream in(text);
  std::vector<std::string> out;
  for (std::string t; in >> t;) out.push_back(t);
  return out;
}

}  // namespace

namespace {

// The RPC keys a sidecar holds, checked before the first byte is written:
// the scalars (ERR_* optional, "-1" when absent) and the four 20-term lists.
struct SidecarRpc {
  std::vector<std::pair<std::string, std::string>> scalars;               // key, value
  std::vector<std::pair<std::string, std::vector<std::string>>> polynomials;  // key, 20 values
};

SidecarRpc sidecar_rpc(const Metadata& rpc, const std::string& file, const char* format) {
  auto scalar = [&](const char* key, bool required) -> std::string {
    const std::string* v = find_key(rpc, key);
    if (!v) {
      if (required) fail_input(file, ": cannot write the ", format, ": RPC key ", key, " is missing");
      return "-1";
    }
    const std::vector<std::string> t = tokens_of(*v);
    if (t.size() != 1)
      fail_input(file, ": cannot write the ", format, ": RPC key ", key, " = '", *v, "' must be exactly one number");
    return t[0];
  };
  SidecarRpc out;
  for (const char* key : {"ERR_BIAS", "ERR_RAND", "LINE_OFF", "SAMP_OFF", "LAT_OFF", "LONG_OFF", "HEIGHT_OFF",
                          "LINE_SCALE", "SAMP_SCALE", "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE"})
    out.scalars.emplace_back(key, scalar(key, std::string(key).rfind("ERR_", 0) != 0));
  for (const char* key : {"LINE_NUM_COEFF", "LINE_DEN_COEFF", "SAMP_NUM_COEFF", "SAMP_DEN_COEFF"}) {
    const std::string* v = find_key(rpc, key);
    if (!v) fail_input(file, ": cannot write the ", format, ": RPC key ", key, " is missing");
    std::vector<std::string> t = tokens_of(*v);
    if (t.size() != 20)
      fail_input(file, ": cannot write the ", format, ": RPC key ", key, " has ", t.size(), " values, 20 are required");
    out.polynomials.emplace_back(key, std::move(t));
  }
  return out;
}

}  // namespace

void write_rpb(const Metadata& rpc, const fs::path& rpb_path) {
  const SidecarRpc r = sidecar_rpc(rpc, rpb_path.string(), ".RPB");
  // The .RPB's names for the RPC domain's keys, in the same order.
  const char* scalar_names[] = {"errBias",      "errRand",   "lineOffset", "sampOffset", "latOffset",  "longOffset",
                                "heightOffset", "lineScale", "sampScale",  "latScale",   "longScale",  "heightScale"};
  const char* poly_names[] = {"lineNumCoef", "lineDenCoef", "sampNumCoef", "sampDenCoef"};
  std::ostringstream out;
  out << "satId = \"UNKNOWN\";\nbandId = \"P\";\nSpecId = \"RPC00B\";\nBEGIN_GROUP = IMAGE\n";
  for (std::size_t k = 0; k < r.scalars.size(); ++k) out << "\t" << scalar_names[k] << " = " << r.scalars[k].second << ";\n";
  for (std::size_t k = 0; k < r.polynomials.size(); ++k) {
    out << "\t" << poly_names[k] << " = (\n";
    const auto& c = r.polynomials[k].second;
    for (int i = 0; i < 20; ++i) out << "\t\t\t" << c[static_cast<std::size_t>(i)] << (i < 19 ? ",\n" : ");\n");
  }
  out << "END_GROUP = IMAGE\nEND;\n";
  write_file_atomically(rpb_path, out.str());
}

void write_rpc_txt(const Metadata& rpc, const fs::path& txt_path) {
  const SidecarRpc r = sidecar_rpc(rpc, txt_path.string(), "_RPC.TXT");
  std::ostringstream out;
  for (const auto& [key, value] : r.scalars) out << key << ": " << value << "\n";
  for (const auto& [key, values] : r.polynomials)
    for (int i = 0; i < 20; ++i) out << key << "_" << (i + 1) << ": " << values[static_cast<std::size_t>(i)] << "\n";
  write_file_atomically(txt_path, out.str());
}

}  // namespace tessera::raster
