#pragma once
/// @file Rle.h
/// A check of RLE Lossless pixel data (PS3.5 Annex G) before GDCM decodes it. GDCM's RLE
/// codec trusts the frame header: a segment count of 0 divides by zero, one above 15 reads
/// past its 15-entry offset table, and a segment that ends early leaves stale bytes in the
/// image. The check walks every frame as the decoder would, counting the bytes each run
/// produces without writing them, so that only frames that decode exactly reach GDCM.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

namespace volcast::dicomdetail {

/// What an RLE frame must decode to: @p segments byte segments (one per byte of a sample) of
/// @p segmentBytes bytes each (one per pixel).
struct RleLayout {
    uint32_t segments = 1;
    uint64_t segmentBytes = 0;
};

/// Why the RLE frame @p data (one fragment: the 64-byte header, then the segments) does not
/// decode to @p layout; nothing when it does. Never reads outside [data, data + size).
std::optional<std::string> rleFrameProblem(const uint8_t* data, size_t size,
                                           const RleLayout& layout);

/// Why the encapsulated RLE pixel data of @p path, whose value (the fragment items) starts at
/// byte @p pos of its @p fileSize bytes, is not @p frames frames of @p layout, one fragment
/// each after the offset table (PS3.5 A.4.2); nothing when it is.
std::optional<std::string> rlePixelDataProblem(const std::string& path, uint64_t pos,
                                               uint64_t fileSize, int64_t frames,
                                               const RleLayout& layout);

}  // namespace volcast::dicomdetail
