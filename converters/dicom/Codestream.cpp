#include "converters/dicom/Codestream.h"

#include "core/Error.h"

#include <cstring>

namespace volcast::dicomdetail {
namespace {

uint32_t be16(const uint8_t* p) {
    return uint32_t(p[0]) << 8 | uint32_t(p[1]);
}
uint32_t be32(const uint8_t* p) {
    return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | uint32_t(p[3]);
}

int uidSuffix(const std::string& uid) {
    static const std::string PREFIX = "1.2.840.10008.1.2.4.";
    if (uid.compare(0, PREFIX.size(), PREFIX) != 0) return -1;
    try {
        return std::stoi(uid.substr(PREFIX.size()));
    } catch (const std::exception&) {
        return -1;
    }
}

/// What a codestream declares.
struct Declared {
    int64_t columns = 0, rows = 0;
    int components = 0;
    int bits = 0;
};

std::optional<std::string> compare(const Declared& d, const FrameShape& s, const char* codec) {
    if (d.columns != s.columns || d.rows != s.rows)
        return str("the ", codec, " stream is ", d.columns, " x ", d.rows, ", the header says ",
                   s.columns, " x ", s.rows);
    if (d.components != s.components)
        return str("the ", codec, " stream has ", d.components, " components, the header ",
                   s.components);
    if (d.bits < 1 || d.bits > s.bitsAllocated)
        return str("the ", codec, " stream has ", d.bits, "-bit samples, more than BitsAllocated ",
                   s.bitsAllocated);
    return std::nullopt;
}

/// JPEG (ITU T.81) and JPEG-LS (T.87): the frame header (SOFn, or SOF55 for JPEG-LS) after SOI.
std::optional<std::string> jpegProblem(const uint8_t* b, size_t size, const FrameShape& shape,
                                       bool ls) {
    const char* codec = ls ? "JPEG-LS" : "JPEG";
    if (size < 2 || b[0] != 0xFF || b[1] != 0xD8) return std::nullopt;  // not a stream start
    size_t i = 2;
    while (i + 4 <= size) {
        if (b[i] != 0xFF) return str("the ", codec, " stream has no marker at byte ", i);
        const uint8_t m = b[i + 1];
        if (m == 0xFF) {  // fill byte
            ++i;
            continue;
        }
        if (m == 0x01 || (m >= 0xD0 && m <= 0xD7)) {  // markers without a length
            i += 2;
            continue;
        }
        if (m == 0xD9 || m == 0xDA)
            return str("the ", codec, " stream has no frame header before its scan");
        const size_t length = be16(b + i + 2);
        const bool sof =
            ls ? m == 0xF7 : (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC);
        if (sof) {
            if (length < 8 || i + 2 + length > size)
                return str("the ", codec, " frame header is cut short");
            const uint8_t* f = b + i + 4;
            return compare({be16(f + 3), be16(f + 1), f[5], f[0]}, shape, codec);
        }
        i += 2 + length;
    }
    return str("the ", codec, " stream ends before its frame header");
}

/// JPEG 2000 (T.800): the SIZ marker after SOC, in a bare codestream or a JP2 file.
std::optional<std::string> j2kProblem(const uint8_t* b, size_t size, const FrameShape& shape) {
    static const uint8_t JP2[8] = {0x00, 0x00, 0x00, 0x0C, 0x6A, 0x50, 0x20, 0x20};
    const bool bare = size >= 2 && b[0] == 0xFF && b[1] == 0x4F;
    const bool jp2 = size >= 8 && std::memcmp(b, JP2, 8) == 0;
    if (!bare && !jp2) return std::nullopt;  // not a stream start
    size_t j = 0;
    while (j + 4 <= size &&
           !(b[j] == 0xFF && b[j + 1] == 0x4F && b[j + 2] == 0xFF && b[j + 3] == 0x51))
        ++j;
    // SOC, SIZ: Lsiz Rsiz (2 each), Xsiz Ysiz XOsiz YOsiz XTsiz YTsiz XTOsiz YTOsiz (4 each),
    // Csiz (2), then Ssiz XRsiz YRsiz (1 each) per component.
    if (j + 44 > size) return str("the JPEG 2000 stream has no SIZ marker where it starts");
    const uint8_t* s = b + j + 4;
    const uint32_t x = be32(s + 4), y = be32(s + 8), x0 = be32(s + 12), y0 = be32(s + 16);
    const int components = int(be16(s + 36));
    if (x <= x0 || y <= y0) return str("the JPEG 2000 stream has an empty image area");
    if (j + 44 + 3 * size_t(components) > size) return str("the JPEG 2000 SIZ marker is cut short");
    int bits = 0;
    for (int c = 0; c < components; ++c) {
        const uint8_t* comp = s + 38 + 3 * c;
        if (comp[1] != 1 || comp[2] != 1)
            return str("the JPEG 2000 stream subsamples component ", c, " (", int(comp[1]), " x ",
                       int(comp[2]), ")");
        bits = std::max(bits, (comp[0] & 0x7F) + 1);
    }
    return compare({int64_t(x - x0), int64_t(y - y0), components, bits}, shape, "JPEG 2000");
}

}  // namespace

bool isJpegFamily(const std::string& transferSyntaxUid) {
    const int n = uidSuffix(transferSyntaxUid);
    return (n >= 50 && n <= 70) || n == 80 || n == 81 || (n >= 90 && n <= 93);
}

std::optional<std::string> codestreamProblem(const uint8_t* data, size_t size,
                                             const std::string& transferSyntaxUid,
                                             const FrameShape& shape) {
    const int n = uidSuffix(transferSyntaxUid);
    if (n >= 90 && n <= 93) return j2kProblem(data, size, shape);
    if (n == 80 || n == 81) return jpegProblem(data, size, shape, true);
    if (n >= 50 && n <= 70) return jpegProblem(data, size, shape, false);
    return std::nullopt;
}

}  // namespace volcast::dicomdetail
