#include "converters/dicom/Rle.h"

#include "converters/dicom/Fragments.h"
#include "core/Buffer.h"
#include "core/Error.h"

#include <algorithm>

namespace volcast::dicomdetail {
namespace {

constexpr size_t HEADER_BYTES = 64;  // segment count and 15 offsets (PS3.5 G.5)
constexpr uint32_t MAX_SEGMENTS = 15;

uint32_t u32(const uint8_t* p) {
    return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}

/// Why the segment starting at @p pos does not decode to exactly @p wanted bytes from the
/// bytes before @p end, read as GDCM reads them (PS3.5 G.3.2); nothing when it does.
std::optional<std::string> segmentProblem(const uint8_t* data, size_t pos, size_t end,
                                          uint64_t wanted) {
    uint64_t produced = 0;
    while (produced < wanted) {
        if (pos >= end) return str("ends after ", produced, " of ", wanted, " bytes");
        const auto control = int8_t(data[pos++]);
        if (control == -128) continue;  // no operation
        const size_t run = control >= 0 ? size_t(control) + 1 : size_t(1 - control);
        const size_t consumed = control >= 0 ? run : 1;
        if (consumed > end - pos)
            return str("has a run past the end of its fragment at ", produced, " of ", wanted,
                       " bytes");
        pos += consumed;
        produced += run;
    }
    if (produced > wanted) return str("decodes to ", produced, " bytes, not ", wanted);
    return std::nullopt;
}

}  // namespace

std::optional<std::string> rleFrameProblem(const uint8_t* data, size_t size,
                                           const RleLayout& layout) {
    if (size < HEADER_BYTES) return str("RLE frame of ", size, " bytes has no 64-byte header");
    const uint32_t segments = u32(data);
    if (segments != layout.segments)
        return str("RLE frame has ", segments, " segments, ", layout.segments,
                   " expected (one per byte of a pixel)");
    if (segments > MAX_SEGMENTS) return str("RLE frame has ", segments, " segments (at most 15)");
    for (uint32_t i = 0; i < segments; ++i) {
        const uint32_t offset = u32(data + 4 + 4 * i);
        if (i == 0 ? offset != HEADER_BYTES : offset < HEADER_BYTES || offset >= size)
            return str("RLE segment ", i + 1, " starts at byte ", offset, " of a ", size,
                       "-byte frame");
        if (auto p = segmentProblem(data, offset, size, layout.segmentBytes))
            return str("RLE segment ", i + 1, " ", *p);
    }
    return std::nullopt;
}

std::optional<std::string> rlePixelDataProblem(const std::string& path, uint64_t pos,
                                               uint64_t fileSize, int64_t frames,
                                               const RleLayout& layout) {
    // Item 0 is the offset table; items 1 to frames hold one frame each.
    int64_t items = 0;
    auto frame = [&](int64_t item, const ByteBuffer& bytes) -> std::optional<std::string> {
        if (item == 0) return std::nullopt;
        auto p =
            rleFrameProblem(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), layout);
        if (p) p = frames > 1 ? str("frame ", item, ": ", *p) : str(*p);
        return p;
    };
    if (auto p = visitFragments(path, pos, fileSize, frames + 1, 0, frame, items)) return p;
    if (items < frames + 1)
        return str("RLE pixel data holds ", std::max<int64_t>(items - 1, 0), " frames, not ",
                   frames);
    return std::nullopt;
}

}  // namespace volcast::dicomdetail
