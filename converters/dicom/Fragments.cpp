#include "converters/dicom/Fragments.h"

#include "core/Error.h"

#include <algorithm>
#include <fstream>

namespace volcast::dicomdetail {

std::optional<std::string> visitFragments(const std::string& path, uint64_t pos, uint64_t fileSize,
                                          int64_t maxItems, size_t prefix,
                                          const FragmentVisitor& visit, int64_t& items) {
    std::ifstream in(path, std::ios::binary);
    ByteBuffer bytes;
    for (items = 0; items < maxItems; ++items) {
        uint8_t head[8];
        in.seekg(std::streamoff(pos));
        if (!in.read(reinterpret_cast<char*>(head), sizeof head)) return std::nullopt;
        const uint32_t tag = uint32_t(head[0]) | uint32_t(head[1]) << 8 | uint32_t(head[2]) << 16 |
                             uint32_t(head[3]) << 24;
        const uint32_t length = uint32_t(head[4]) | uint32_t(head[5]) << 8 |
                                uint32_t(head[6]) << 16 | uint32_t(head[7]) << 24;
        if (tag == 0xE0DDFFFE) return std::nullopt;  // (FFFE,E0DD): the end of the fragments
        if (tag != 0xE000FFFE) return str("pixel data item ", items, " is not an item");
        pos += 8;
        if (length > fileSize - pos)
            return str("pixel data fragment ", items, " runs past the end of the file");
        bytes.resize(prefix == 0 ? length : std::min<size_t>(length, prefix));
        if (!in.read(bytes.data(), std::streamsize(bytes.size())))
            return str("cannot read pixel data fragment ", items);
        if (auto p = visit(items, bytes)) return p;
        pos += length;
    }
    return std::nullopt;
}

}  // namespace volcast::dicomdetail
