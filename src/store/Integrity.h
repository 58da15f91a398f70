#pragma once
/// @file Integrity.h
/// Sizes and checksums of a store's files. The writer records one FileDigest per file in the
/// manifest; every reader checks a file's size before it allocates for it and its checksum
/// before a byte of it is parsed, so a damaged file is a clear error naming it, never a hang,
/// a huge allocation from a damaged length, or an image made of damaged values.

#include "core/Buffer.h"

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace volcast::store {

/// Size and XXH3-64 checksum of one file.
struct FileDigest {
    int64_t bytes = 0;
    uint64_t xxh3 = 0;
    friend bool operator==(const FileDigest&, const FileDigest&) = default;
};

/// XXH3-64 of @p n bytes (seed 0): about 20 GB/s, far below decompression's cost.
uint64_t checksum(const void* data, size_t n);
/// The digest of @p n bytes.
FileDigest digestOf(const void* data, size_t n);
/// 16 lower-case hex digits, and back (none for anything else).
std::string checksumHex(uint64_t v);
std::optional<uint64_t> parseChecksumHex(const std::string& s);

/// Reads @p path whole. With @p expected, its size is compared before anything is allocated
/// and its checksum before the bytes are returned; without it (stores that predate checksums),
/// only the file's own size bounds the read. Throws Error(Format) naming the file and what
/// differs, Error(Io) when the file cannot be opened or read.
ByteBuffer readFileChecked(const std::filesystem::path& path, const FileDigest* expected);

}  // namespace volcast::store
