// Dataset metadata as key/value pairs, for the modules that interpret it
// (geometry parses RPC cameras from it) without talking to GDAL themselves:
//
//  * read_metadata_domain(): one metadata domain of any raster GDAL opens.
//    The domains that matter here: "RPC" (GeoTIFF RPC tags, a .RPB or
//    _RPC.TXT sidecar, NITF RPC00B: keys LINE_OFF, SAMP_OFF, LAT_OFF,
//    LONG_OFF, HEIGHT_OFF, *_SCALE, LINE_NUM_COEFF, ..., ERR_BIAS,
//    ERR_RAND), "IMD" (a DigitalGlobe .IMD sidecar, keys such as
//    "IMAGE_1.satId"), "" (the default domain).
//  * read_xml_elements(): the leaf elements of one element of an XML file,
//    flattened to dotted paths (a DigitalGlobe .XML's <RPB>, say).
//  * write_rpb(), write_rpc_txt(): the "RPC" domain's keys written as a .RPB
//    or _RPC.TXT sidecar, the text formats GDAL reads next to an image.
//
// Conventions: values are handed on verbatim, as strings: no number is
// parsed here, and no pixel convention is applied (the RPC domain's
// LINE_OFF/SAMP_OFF are in the RPC00B convention, where 0 is the centre of
// the first pixel; geometry/rpc.hpp says how that relates to GDAL's RPC
// transformer). Keys keep GDAL's spelling and order.
//
// Failure modes: a missing file, a file GDAL cannot open, XML that is not
// well formed, a malformed or missing RPC key for write_rpb, and I/O
// failures throw tessera::InputError naming the file (and the key). A domain
// or element that is absent is not an error: the result is empty (or
// nullopt), and the caller says what it expected.
//
// Thread safety: every function opens its own GDAL handle; all may be called
// from several threads at once. Tested by tests/raster/metadata_test.cpp.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "tessera/core/chip_file.hpp"

namespace tessera::raster {

// The items of metadata domain `domain` of the raster at `path`, "KEY=VALUE"
// split at the first '=' (GDAL's CPLParseNameValue), in GDAL's order; empty
// when the dataset has no such domain.
Metadata read_metadata_domain(const std::filesystem::path& path, const std::string& domain);

// The first element named `element` in the XML file (depth first, document
// order), flattened: every descendant element with text gives one pair
// (dotted path below `element`, its text), e.g. for
//   <RPB><IMAGE><LINEOFFSET>12</LINEOFFSET><LINENUMCOEFList><LINENUMCOEF>..
// read_xml_elements(xml, "RPB") holds ("IMAGE.LINEOFFSET", "12") and
// ("IMAGE.LINENUMCOEFList.LINENUMCOEF", ".."). Repeated elements give repeated
// keys, in document order; attributes are ignored. nullopt when the file has
// no such element.
std::optional<Metadata> read_xml_elements(const std::filesystem::path& xml, const std::string& element);

// Writes the RPC in `rpc` (keys of the "RPC" domain above: the ten offsets
// and scales, each one number, and the four *_COEFF keys, 20 numbers each,
// space-separated; ERR_BIAS and ERR_RAND optional, written as -1, "unknown",
// when absent) to `rpb_path` as a .RPB file, values verbatim. Published with
// write_file_atomically (flushed to disk, then renamed): a failed write
// leaves no file under rpb_path. GDAL picks the file up as the RPC of the
// image of the same base name (chip.tif + chip.RPB).
void write_rpb(const Metadata& rpc, const std::filesystem::path& rpb_path);
// The same keys as an _RPC.TXT sidecar ("KEY: value" lines, the 20-term
// lists as KEY_1 .. KEY_20), the other text form GDAL reads beside an image
// (chip.tif + chip_RPC.TXT). Same checks and publishing as write_rpb.
void write_rpc_txt(const Metadata& rpc, const std::filesystem::path& txt_path);

}  // namespace tessera::raster
