#include "converters/dicom/ElementWalk.h"

#include "core/Error.h"

#include <fcntl.h>
#include <unistd.h>

#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <vector>

namespace volcast::dicomdetail {
namespace {

constexpr uint32_t UNDEFINED = 0xFFFFFFFF;
constexpr int MAX_DEPTH = 32;

/// Bytes the walk reads, in small pieces at increasing positions (it skips values).
class Source {
public:
    virtual ~Source() = default;
    /// @p n bytes at @p pos, or false past the end or on a read error.
    virtual bool read(uint64_t pos, void* out, size_t n) = 0;
};

/// A file, through a 64 KiB window.
class FileSource : public Source {
public:
    FileSource(const std::string& path, uint64_t size) : mSize(size), mBytes(WINDOW) {
        mFd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    }
    ~FileSource() override {
        if (mFd >= 0) ::close(mFd);
    }
    FileSource(const FileSource&) = delete;
    FileSource& operator=(const FileSource&) = delete;
    bool open() const { return mFd >= 0; }

    bool read(uint64_t pos, void* out, size_t n) override {
        if (pos > mSize || n > mSize - pos) return false;
        if (pos < mStart || pos + n > mStart + mFilled) {
            const ssize_t r = ::pread(mFd, mBytes.data(), WINDOW, off_t(pos));
            if (r < ssize_t(n)) return false;
            mStart = pos;
            mFilled = size_t(r);
        }
        std::memcpy(out, mBytes.data() + (pos - mStart), n);
        return true;
    }

private:
    static constexpr size_t WINDOW = 65536;
    int mFd = -1;
    uint64_t mSize;
    std::vector<unsigned char> mBytes;
    uint64_t mStart = 0;
    size_t mFilled = 0;
};

/// The deflated data set of a file (raw deflate from @p start to the end), inflated as the
/// walk goes: memory is a window, whatever the inflated size.
class InflatedSource : public Source {
public:
    InflatedSource(FileSource& file, uint64_t start, uint64_t fileSize)
        : mFile(file), mStart(start), mFileSize(fileSize) {
        reset();
    }
    ~InflatedSource() override { inflateEnd(&mZ); }
    InflatedSource(const InflatedSource&) = delete;
    InflatedSource& operator=(const InflatedSource&) = delete;

    /// Inflates the whole stream once to count its bytes (up to a damaged spot), then
    /// starts again for the walk.
    uint64_t size() {
        uint64_t total = 0;
        while (more()) {
            total += mWindow.size();
            mWindow.clear();
        }
        reset();
        return total;
    }

    bool read(uint64_t pos, void* out, size_t n) override {
        if (pos < mWindowStart) return false;  // behind the window: never asked for
        while (pos + n > mWindowStart + mWindow.size()) {
            if (pos > mWindowStart + KEEP && mWindow.size() > KEEP) {  // drop what was skipped
                const size_t drop =
                    size_t(std::min<uint64_t>(pos - mWindowStart - KEEP, mWindow.size()));
                mWindow.erase(mWindow.begin(), mWindow.begin() + long(drop));
                mWindowStart += drop;
            }
            if (!more()) return false;
        }
        std::memcpy(out, mWindow.data() + (pos - mWindowStart), n);
        return true;
    }

private:
    static constexpr size_t CHUNK = 65536, KEEP = 65536;

    void reset() {
        if (mInitialised) inflateEnd(&mZ);
        mZ = z_stream{};
        mInitialised = inflateInit2(&mZ, -15) == Z_OK;  // raw deflate (PS3.5 A.5)
        mIn = mStart;
        mDone = !mInitialised;
        mWindow.clear();
        mWindowStart = 0;
    }
    /// Appends the next inflated bytes to the window; false at the end or a damaged spot.
    bool more() {
        if (mDone) return false;
        unsigned char out[CHUNK];
        if (mZ.avail_in == 0) {
            const size_t n = size_t(std::min<uint64_t>(CHUNK, mFileSize - mIn));
            if (n == 0 || !mFile.read(mIn, mInBuffer, n)) {
                mDone = true;
                return false;
            }
            mIn += n;
            mZ.next_in = mInBuffer;
            mZ.avail_in = unsigned(n);
        }
        mZ.next_out = out;
        mZ.avail_out = CHUNK;
        const int r = inflate(&mZ, Z_NO_FLUSH);
        const size_t produced = CHUNK - mZ.avail_out;
        mWindow.insert(mWindow.end(), out, out + produced);
        if (r == Z_STREAM_END || (r != Z_OK && r != Z_BUF_ERROR)) mDone = true;
        return produced > 0 || !mDone;
    }

    FileSource& mFile;
    uint64_t mStart, mFileSize, mIn = 0;
    z_stream mZ{};
    bool mInitialised = false, mDone = false;
    unsigned char mInBuffer[CHUNK];
    std::vector<unsigned char> mWindow;
    uint64_t mWindowStart = 0;
};

struct Syntax {
    bool explicitVr = true;
    bool bigEndian = false;
};

/// Whether an explicit VR has a 2-byte length; the others (OB, OW, SQ, UN, UT, ... PS3.5
/// 7.1.2) have a 2-byte reserved field and a 4-byte length, and so, as GDCM reads them, do
/// letters that are no VR at all (a damaged "LO" read as "MO").
bool shortLength(const char vr[2]) {
    static const char* const SHORT[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT",
                                        "FL", "FD", "IS", "LO", "LT", "PN", "SH",
                                        "SL", "SS", "ST", "TM", "UI", "UL", "US"};
    for (const char* v : SHORT)
        if (vr[0] == v[0] && vr[1] == v[1]) return true;
    return false;
}

class Walk {
public:
    Walk(Source& source, uint64_t size) : mFile(source), mSize(size) {}

    /// Walks a whole file of @p fileSize bytes, @p file being its source.
    static std::optional<LengthProblem> file(FileSource& file, uint64_t fileSize, bool& deflated) {
        Walk w(file, fileSize);
        uint64_t deflatedStart = 0;
        auto problem = w.run(deflatedStart);
        deflated = deflatedStart != 0;
        if (problem || !deflated) return problem;
        // A deflated data set: the same walk over its inflated bytes.
        InflatedSource inflated(file, deflatedStart, fileSize);
        const uint64_t size = inflated.size();
        Walk inner(inflated, size);
        inner.mInflated = true;
        inner.dataSet(0, size, Syntax{true, false}, false, 0);
        if (inner.mProblem) inner.mProblem->inflated = true;
        return inner.mProblem;
    }

    /// Sets @p deflatedStart (and walks nothing more) when the data set is deflated.
    std::optional<LengthProblem> run(uint64_t& deflatedStart) {
        uint64_t pos = 0;
        Syntax syntax;
        char magic[4];
        unsigned char b[6];
        const bool preamble = mFile.read(128, magic, 4) && std::memcmp(magic, "DICM", 4) == 0;
        if (!preamble && !mFile.read(0, b, 6)) return std::nullopt;
        if (preamble || u16(b, false) == 0x0002) {  // the meta group, after a preamble or not
            const auto meta = metaGroup(preamble ? 132 : 0);
            if (!meta) return mProblem;
            pos = meta->first;
            if (meta->second == "1.2.840.10008.1.2.1.99") {
                deflatedStart = pos;
                return std::nullopt;
            }
            syntax.explicitVr = meta->second != "1.2.840.10008.1.2";
            syntax.bigEndian = meta->second == "1.2.840.10008.1.2.2";
        } else {
            // A bare data set, followed when it starts as most do, with group 0008: explicit
            // when a VR follows the first tag. GDCM judges the others (group 0000).
            const bool letters = b[4] >= 'A' && b[4] <= 'Z' && b[5] >= 'A' && b[5] <= 'Z';
            if (u16(b, false) == 0x0008) {
                syntax.explicitVr = letters;
            } else if (u16(b, true) == 0x0008 && letters) {
                syntax.bigEndian = true;
            } else {
                return std::nullopt;
            }
        }
        dataSet(pos, mSize, syntax, false, 0);
        return mProblem;
    }

private:
    uint16_t u16(const unsigned char* b, bool big) const {
        return big ? uint16_t(b[0] << 8 | b[1]) : uint16_t(b[1] << 8 | b[0]);
    }
    uint32_t u32(const unsigned char* b, bool big) const {
        return big ? uint32_t(b[0]) << 24 | uint32_t(b[1]) << 16 | uint32_t(b[2]) << 8 | b[3]
                   : uint32_t(b[3]) << 24 | uint32_t(b[2]) << 16 | uint32_t(b[1]) << 8 | b[0];
    }
    /// Records the problem and stops the walk.
    std::nullopt_t impossible(uint64_t at, uint16_t g, uint16_t e, uint64_t length,
                              uint64_t available) {
        mProblem = LengthProblem{at, g, e, length, available};
        return std::nullopt;
    }

    struct Element {
        uint16_t group = 0, element = 0;
        char vr[2] = {0, 0};
        uint32_t length = 0;
        uint64_t value = 0;  ///< position of the value
    };
    /// The element header at @p pos, or none when the file ends or it is not one.
    std::optional<Element> header(uint64_t pos, const Syntax& s) {
        unsigned char b[12];
        if (!mFile.read(pos, b, 8)) return std::nullopt;
        Element el;
        el.group = u16(b, s.bigEndian);
        el.element = u16(b + 2, s.bigEndian);
        if (!s.explicitVr || el.group == 0xFFFE) {  // items and delimiters carry no VR
            el.length = u32(b + 4, s.bigEndian);
            el.value = pos + 8;
            return el;
        }
        el.vr[0] = char(b[4]);
        el.vr[1] = char(b[5]);
        if (el.vr[0] < 'A' || el.vr[0] > 'Z' || el.vr[1] < 'A' || el.vr[1] > 'Z') {
            // No VR where one belongs: GDCM reads such an element as implicit VR (its
            // "explicit/implicit" mode), and so does the walk.
            el.vr[0] = el.vr[1] = 0;
            el.length = u32(b + 4, s.bigEndian);
            el.value = pos + 8;
            return el;
        }
        if (shortLength(el.vr)) {
            el.length = u16(b + 6, s.bigEndian);
            el.value = pos + 8;
            return el;
        }
        if (!mFile.read(pos + 8, b + 8, 4)) return std::nullopt;
        el.length = u32(b + 8, s.bigEndian);
        el.value = pos + 12;
        return el;
    }

    /// The file meta group (explicit VR little endian): where the data set starts and its
    /// transfer syntax UID.
    std::optional<std::pair<uint64_t, std::string>> metaGroup(uint64_t pos) {
        std::string syntax;
        const Syntax meta;
        while (true) {
            const auto el = header(pos, meta);
            if (!el || el->group != 0x0002) return std::make_pair(pos, syntax);
            if (el->length > mSize - el->value)
                return impossible(pos, el->group, el->element, el->length, mSize - el->value);
            if (el->element == 0x0010 && el->length <= 64) {
                char uid[64];
                if (mFile.read(el->value, uid, el->length)) syntax.assign(uid, el->length);
                while (!syntax.empty() && (syntax.back() == '\0' || syntax.back() == ' '))
                    syntax.pop_back();
            }
            pos = el->value + el->length;
        }
    }

    /// Walks the elements in [pos, end); with @p itemEnd, until an item delimiter. Returns the
    /// position after them, or none to stop (a problem, or a structure it cannot follow).
    std::optional<uint64_t> dataSet(uint64_t pos, uint64_t end, const Syntax& s, bool itemEnd,
                                    int depth) {
        while (pos + 8 <= end) {
            const auto el = header(pos, s);
            if (!el) return std::nullopt;
            if (el->group == 0xFFFE)
                return itemEnd && el->element == 0xE00D ? std::optional(el->value) : std::nullopt;
            const uint64_t available = end >= el->value ? end - el->value : 0;
            const bool pixelData = el->group == 0x7FE0 && el->element == 0x0010;
            if (el->length == UNDEFINED) {
                const bool sq =
                    !s.explicitVr || el->vr[0] == 0 || std::memcmp(el->vr, "SQ", 2) == 0;
                const bool un = s.explicitVr && std::memcmp(el->vr, "UN", 2) == 0;
                if (!pixelData && !sq && !un) return std::nullopt;
                // UN of undefined length holds implicit VR little endian (PS3.5 6.2.2).
                const Syntax inner = un ? Syntax{false, false} : s;
                const auto next = pixelData ? fragments(el->value, end)
                                            : sequence(el->value, end, inner, depth + 1);
                if (!next) return std::nullopt;
                pos = *next;
                continue;
            }
            if (el->length > available) {
                // Truncated native pixel data is reported apart; inflated, GDCM reads it whole.
                if (pixelData && !mInflated) return std::nullopt;
                return impossible(pos, el->group, el->element, el->length, available);
            }
            if (s.explicitVr && std::memcmp(el->vr, "SQ", 2) == 0 &&
                !definedSequence(el->value, el->value + el->length, s, depth + 1))
                return std::nullopt;
            pos = el->value + el->length;
        }
        return itemEnd ? std::nullopt : std::optional(pos);
    }

    /// Items of a sequence of undefined length, up to its delimiter.
    std::optional<uint64_t> sequence(uint64_t pos, uint64_t end, const Syntax& s, int depth) {
        if (depth > MAX_DEPTH) return std::nullopt;
        while (true) {
            const auto item = header(pos, Syntax{false, s.bigEndian});
            if (!item || item->group != 0xFFFE || item->value > end) return std::nullopt;
            if (item->element == 0xE0DD) return item->value;
            if (item->element != 0xE000) return std::nullopt;
            if (item->length == UNDEFINED) {
                const auto next = dataSet(item->value, end, s, true, depth);
                if (!next) return std::nullopt;
                pos = *next;
                continue;
            }
            if (item->length > end - item->value)
                return impossible(pos, item->group, item->element, item->length, end - item->value);
            if (!dataSet(item->value, item->value + item->length, s, false, depth))
                return std::nullopt;
            pos = item->value + item->length;
        }
    }

    /// Items of a sequence of defined length, which must fill it.
    bool definedSequence(uint64_t pos, uint64_t end, const Syntax& s, int depth) {
        if (depth > MAX_DEPTH) return false;
        while (pos + 8 <= end) {
            const auto item = header(pos, Syntax{false, s.bigEndian});
            if (!item || item->group != 0xFFFE || item->element != 0xE000) return false;
            if (item->value > end) return false;
            if (item->length == UNDEFINED) {
                const auto next = dataSet(item->value, end, s, true, depth);
                if (!next) return false;
                pos = *next;
                continue;
            }
            if (item->length > end - item->value) {
                impossible(pos, item->group, item->element, item->length, end - item->value);
                return false;
            }
            if (!dataSet(item->value, item->value + item->length, s, false, depth)) return false;
            pos = item->value + item->length;
        }
        return true;
    }

    /// The fragments of encapsulated pixel data, up to the sequence delimiter. Every
    /// fragment's length must fit.
    std::optional<uint64_t> fragments(uint64_t pos, uint64_t end) {
        while (true) {
            unsigned char b[8];
            if (pos + 8 > end || !mFile.read(pos, b, 8)) return std::nullopt;
            const uint16_t g = u16(b, false), e = u16(b + 2, false);
            const uint32_t length = u32(b + 4, false);
            if (g == 0xFFFE && e == 0xE0DD) return pos + 8;
            if (length > end - (pos + 8)) return impossible(pos, g, e, length, end - (pos + 8));
            // Anything but an item ends the fragments of a damaged file, and GDCM reads on
            // from there as elements: so does the walk.
            if (g != 0xFFFE || e != 0xE000) return pos;
            pos += 8 + uint64_t(length);
        }
    }

    Source& mFile;
    uint64_t mSize;
    bool mInflated = false;
    std::optional<LengthProblem> mProblem;
};

}  // namespace

std::optional<LengthProblem> findImpossibleLength(const std::string& path, uint64_t fileSize,
                                                  bool* deflated) {
    FileSource file(path, fileSize);
    bool isDeflated = false;
    auto problem = file.open() ? Walk::file(file, fileSize, isDeflated) : std::nullopt;
    if (deflated) *deflated = isDeflated;
    return problem;
}

std::string describe(const LengthProblem& p) {
    char tag[16];
    std::snprintf(tag, sizeof tag, "(%04X,%04X)", p.group, p.element);
    const bool item = p.group == 0xFFFE;
    return str(item ? "item " : "element ", tag, " at byte ", p.offset,
               p.inflated ? " of the inflated data set" : "", " declares ", p.length,
               " bytes, but ", p.available, " follow");
}

}  // namespace volcast::dicomdetail
