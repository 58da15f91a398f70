#pragma once
/// @file RawDetail.h
/// Helpers shared by the raw-family parsers (RawReader.cpp defines them). Private to
/// converters/raw.

#include <cstdint>
#include <string>

namespace volcast::rawdetail {

/// True when @p pattern holds one printf integer conversion (%d, %03d, %i, %u).
bool hasIntegerConversion(const std::string& pattern);
/// @p pattern with its integer conversion replaced by @p index; errors name @p what.
std::string formatSliceName(const std::string& pattern, int64_t index, const std::string& what);
/// True when the file starts with the gzip magic bytes 1f 8b.
bool startsWithGzipMagic(const std::string& path);

}  // namespace volcast::rawdetail
