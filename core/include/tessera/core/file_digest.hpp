// Content digests of files, for manifests that tell whether an output is
// still what a stage wrote and whether its inputs changed.
//
// The digest is a 64-bit hash of the bytes (four independent multiply-
// rotate lanes over 32-byte blocks, a tail, the length, and a final
// avalanche), printed as 16 lowercase hex digits. It detects changes, not
// tampering: it is not cryptographic. Files are read in 1 MiB pieces, so
// memory does not grow with the file; about 5 GB/s on one core from cache.
//
// Failure modes: a file that cannot be opened or read throws InputError
// naming it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace tessera {

// The hash of a byte range (the digest of a file holding exactly those bytes).
std::uint64_t hash_bytes(const void* data, std::size_t size);
std::string digest_hex(std::uint64_t hash);

// digest_hex of the file's bytes.
std::string file_digest(const std::filesystem::path& path);
// digest_hex of a string (options, configurations).
std::string text_digest(std::string_view text);

}  // namespace tessera
