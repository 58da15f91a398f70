#include "converters/dicom/Csa.h"

#include <cstdint>
#include <cstring>

namespace volcast::dicomdetail {
namespace {

/// Little-endian reads that fail, instead of reading past the end, once the bytes run out.
class Cursor {
public:
    Cursor(const char* data, size_t size) : mData(data), mSize(size) {}

    bool skip(size_t n) {
        if (n > mSize - mPos) return false;
        mPos += n;
        return true;
    }
    bool int32(int32_t& out) {
        uint32_t u = 0;
        if (!bytes(&u, 4)) return false;
        out = int32_t(u);  // little-endian hosts only, as the rest of volcast
        return true;
    }
    bool text(size_t n, std::string& out) {
        if (n > mSize - mPos) return false;
        out.assign(mData + mPos, strnlen(mData + mPos, n));
        mPos += n;
        return true;
    }
    size_t remaining() const { return mSize - mPos; }
    bool startsWith(const char* s) const { return mSize >= 4 && std::memcmp(mData, s, 4) == 0; }

private:
    bool bytes(void* out, size_t n) {
        if (n > mSize - mPos) return false;
        std::memcpy(out, mData + mPos, n);
        mPos += n;
        return true;
    }

    const char* mData;
    size_t mSize;
    size_t mPos = 0;
};

// nibabel's limit on elements and items per element: real headers hold about 100 elements.
constexpr int32_t MAX_COUNT = 1000;

std::string trimmed(std::string s) {
    while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
    return s;
}

/// One element's items; false when they run past the end.
bool readItems(Cursor& c, bool csa2, int32_t count, int32_t firstCount,
               std::vector<std::string>& items) {
    for (int32_t i = 0; i < count; ++i) {
        int32_t x[4];
        for (int32_t& v : x)
            if (!c.int32(v)) return false;
        const int64_t length = csa2 ? int64_t(x[1]) : int64_t(x[0]) - firstCount;
        if (length < 0 || uint64_t(length) > c.remaining()) return false;
        std::string item;
        if (!c.text(size_t(length), item)) return false;
        if (!(item = trimmed(item)).empty()) items.push_back(item);
        if (!c.skip(size_t((4 - length % 4) % 4))) return false;
    }
    return true;
}

}  // namespace

std::optional<std::map<std::string, std::vector<std::string>>> readCsaHeader(const char* data,
                                                                             size_t size) {
    Cursor c(data, size);
    const bool csa2 = c.startsWith("SV10");
    if (csa2 && !c.skip(8)) return std::nullopt;
    int32_t elements = 0, check = 0;
    if (!c.int32(elements) || !c.int32(check) || elements < 1 || elements > MAX_COUNT)
        return std::nullopt;
    std::map<std::string, std::vector<std::string>> out;
    int32_t firstCount = 0;
    for (int32_t e = 0; e < elements; ++e) {
        std::string name, vr;
        int32_t vm = 0, syngoDt = 0, items = 0, last = 0;
        if (!c.text(64, name) || !c.int32(vm) || !c.text(4, vr) || !c.int32(syngoDt) ||
            !c.int32(items) || !c.int32(last) || items < 0 || items > MAX_COUNT)
            return std::nullopt;
        if (e == 0) firstCount = items;
        std::vector<std::string> values;
        if (!readItems(c, csa2, items, firstCount, values)) return std::nullopt;
        out[name] = std::move(values);
    }
    return out;
}

}  // namespace volcast::dicomdetail
