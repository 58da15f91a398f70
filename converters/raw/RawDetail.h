#pragma once
/// @file RawDetail.h
/// Helpers shared by the raw-family parsers (defined in RawDetail.cpp). Private to
/// converters/raw.

#include <cstdint>
#include <string>

namespace volcast::rawdetail {

/// True when @p pattern holds one printf integer conversion (%d, %03d, %i, %u).
bool hasIntegerConversion(const std::string& pattern);
/// @p pattern with its integer conversion replaced by @p index; errors name @p what.
std::string formatSliceName(const std::string& pattern, int64_t index, const std::string& what);
/// @p name (a data file named by the header @p header) relative to the header's folder unless
/// absolute.
std::string resolveDataFile(const std::string& header, const std::string& name);
/// The same, failing at once with Error(Input) when that file does not exist: headers that
/// name one file per slice check each as they go, so a header claiming a million slices fails
/// at the first missing one instead of building a million-entry layout first.
std::string existingDataFile(const std::string& header, const std::string& name);
/// True when the file starts with the gzip magic bytes 1f 8b.
bool startsWithGzipMagic(const std::string& path);

}  // namespace volcast::rawdetail
