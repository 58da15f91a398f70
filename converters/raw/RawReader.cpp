#include "converters/raw/RawReader.h"
#include "converters/raw/RawDetail.h"

#include "core/Buffer.h"
#include "core/Error.h"

#include <zlib.h>

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <type_traits>

namespace fs = std::filesystem;

namespace volcast {

namespace {

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::string dimsString(int64_t x, int64_t y, int64_t z) { return str(x, "x", y, "x", z); }

/// Where the compressed stream of @p path begins: zero for a data file of its own, the first
/// byte after the header where the data file is a MetaImage or NRRD header (attached data).
///
/// RawSegment::offsetBytes counts bytes after decompression, so a compressed stream that
/// follows a text header in the same file is found here from the header itself.
uint64_t compressedStreamStart(const std::string& path) {
    const HeaderFormat format = headerFormat(path);
    const bool nrrd = format == HeaderFormat::Nrrd;
    if (!nrrd && format != HeaderFormat::MetaImage) return 0;
    std::ifstream in(path, std::ios::binary);
    if (!in) fail(ErrorCategory::Input, path, ": cannot open the file");
    std::string line;
    uint64_t pos = 0;
    bool first = true;
    while (std::getline(in, line)) {
        pos += line.size() + 1;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (nrrd) {
            if (!first && line.empty()) return pos;
        } else {
            const size_t start = line.find_first_not_of(" \t");
            if (start != std::string::npos && line.compare(start, 15, "ElementDataFile") == 0)
                return pos;
        }
        first = false;
    }
    fail(ErrorCategory::Input, path, ": cannot find where the compressed data starts (no end of "
         "header)");
}

// --- segment readers: one open data file, read front to back ---------------------------------

constexpr size_t SCRATCH_BYTES = size_t(1) << 16;

class SegmentReader {
public:
    virtual ~SegmentReader() = default;
    /// Reads exactly @p bytes into @p dst or throws Error(Input) naming the file.
    virtual void read(uint8_t* dst, size_t bytes) = 0;
    /// Called after the segment's last plane; throws when data is left over.
    virtual void finish() = 0;
    /// Reads and drops @p bytes (a header inside a compressed stream, planes before a seek).
    virtual void skip(uint64_t bytes) {
        std::vector<uint8_t> scratch(std::min<uint64_t>(SCRATCH_BYTES, bytes));
        for (uint64_t left = bytes; left > 0;) {
            const size_t n = static_cast<size_t>(std::min<uint64_t>(left, scratch.size()));
            read(scratch.data(), n);
            left -= n;
        }
    }
};

struct FileCloser {
    void operator()(std::FILE* f) const { std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

FilePtr openFile(const std::string& path) {
    FilePtr f(std::fopen(path.c_str(), "rb"));
    if (!f) fail(ErrorCategory::Input, path, ": cannot open: ", std::strerror(errno));
    return f;
}

void seekFile(std::FILE* f, uint64_t offset, const std::string& path) {
    if (offset > uint64_t(LLONG_MAX) || fseeko(f, static_cast<off_t>(offset), SEEK_SET) != 0)
        fail(ErrorCategory::Input, path, ": cannot seek to byte ", offset);
}

// Sizes were validated before the first read, so a short read means the file changed.
class PlainReader final : public SegmentReader {
public:
    explicit PlainReader(const RawSegment& segment)
        : mPath(segment.path), mFile(openFile(segment.path)) {
        seekFile(mFile.get(), segment.offsetBytes, mPath);
        mPosition = segment.offsetBytes;
    }
    void read(uint8_t* dst, size_t bytes) override {
        const size_t got = std::fread(dst, 1, bytes, mFile.get());
        if (got != bytes) {
            fail(ErrorCategory::Input, mPath, ": file ends at byte ", mPosition + got,
                 " but data was expected up to byte ", mPosition + bytes,
                 " (truncated while reading; did the file change?)");
        }
        mPosition += bytes;
    }
    void finish() override {}
    void skip(uint64_t bytes) override {
        seekFile(mFile.get(), mPosition + bytes, mPath);
        mPosition += bytes;
    }

private:
    std::string mPath;
    FilePtr mFile;
    uint64_t mPosition = 0;
};

constexpr unsigned IO_CHUNK = 1u << 30;  // zlib counts in (unsigned) int

struct GzCloser {
    void operator()(gzFile file) const { gzclose(file); }
};

class GzipReader final : public SegmentReader {
public:
    GzipReader(const RawSegment& segment, uint64_t planeBytes)
        : mPath(segment.path),
          mExpected(segment.offsetBytes + uint64_t(segment.planes) * planeBytes),
          mTrailing(segment.trailingBytes) {
        const uint64_t start = compressedStreamStart(mPath);
        const int fd = ::open(mPath.c_str(), O_RDONLY);
        if (fd < 0) fail(ErrorCategory::Input, mPath, ": cannot open: ", std::strerror(errno));
        if (::lseek(fd, static_cast<off_t>(start), SEEK_SET) < 0) {
            ::close(fd);
            fail(ErrorCategory::Input, mPath, ": cannot seek to byte ", start);
        }
        mGz.reset(gzdopen(fd, "rb"));
        if (!mGz) {
            ::close(fd);
            fail(ErrorCategory::Input, mPath, ": cannot open as gzip");
        }
        gzbuffer(mGz.get(), 1u << 18);
        // gzread would pass a file without a gzip header through unchanged; here that is an error.
        if (gzdirect(mGz.get()))
            fail(ErrorCategory::Input, mPath, ": not gzip data (no gzip header)");
        skip(segment.offsetBytes);
    }
    void read(uint8_t* dst, size_t bytes) override {
        while (bytes > 0) {
            const unsigned want = static_cast<unsigned>(std::min<size_t>(bytes, IO_CHUNK));
            const int got = gzread(mGz.get(), dst, want);
            if (got < 0) throwGzError();
            if (got == 0) {
                fail(ErrorCategory::Input, mPath, ": gzip stream ends after ", mConsumed,
                     " bytes but ", mExpected, " bytes were expected (truncated)");
            }
            mConsumed += uint64_t(got);
            dst += got;
            bytes -= size_t(got);
        }
    }

    void finish() override {
        // Read to the end: this also checks the CRC of the last gzip member.
        std::vector<uint8_t> scratch(SCRATCH_BYTES);
        uint64_t extra = 0;
        for (;;) {
            const int got = gzread(mGz.get(), scratch.data(), unsigned(scratch.size()));
            if (got < 0) throwGzError();
            if (got == 0) break;
            extra += uint64_t(got);
        }
        if (extra < mTrailing)
            fail(ErrorCategory::Input, mPath, ": gzip stream ends after ", mExpected + extra,
                 " bytes but ", mExpected + mTrailing, " bytes were expected (truncated)");
        if (extra > mTrailing) {
            fail(ErrorCategory::Input, mPath, ": gzip stream holds ", mExpected + extra,
                 " bytes but ", mExpected + mTrailing,
                 " bytes were expected (oversized: ", extra - mTrailing,
                 " bytes too many; check the dims and dtype)");
        }
    }

private:
    [[noreturn]] void throwGzError() {
        int code = 0;
        const char* msg = gzerror(mGz.get(), &code);
        fail(ErrorCategory::Input, mPath, ": corrupt gzip data after ", mConsumed,
             " bytes: ", msg ? msg : "unknown zlib error");
    }

    std::string mPath;
    uint64_t mExpected;
    uint64_t mTrailing;
    uint64_t mConsumed = 0;
    std::unique_ptr<gzFile_s, GzCloser> mGz;
};

/// A z_stream set up for inflating, ended however it is left (a constructor may throw).
struct InflateStream {
    InflateStream() {
        // 15 + 32: a zlib or a gzip header, detected (as MetaIO reads .zraw).
        if (inflateInit2(&s, 15 + 32) != Z_OK)
            fail(ErrorCategory::Internal, "inflateInit2 failed");
    }
    ~InflateStream() { inflateEnd(&s); }
    InflateStream(const InflateStream&) = delete;
    InflateStream& operator=(const InflateStream&) = delete;
    z_stream s{};
};

class ZlibReader final : public SegmentReader {
public:
    ZlibReader(const RawSegment& segment, uint64_t planeBytes)
        : mPath(segment.path),
          mExpected(segment.offsetBytes + uint64_t(segment.planes) * planeBytes),
          mFile(openFile(segment.path)),
          mIn(SCRATCH_BYTES * 4) {
        seekFile(mFile.get(), compressedStreamStart(mPath), mPath);
        skip(segment.offsetBytes);
    }
    void read(uint8_t* dst, size_t bytes) override {
        while (bytes > 0) {
            const size_t got = inflateSome(dst, std::min<size_t>(bytes, IO_CHUNK));
            if (got == 0) {
                fail(ErrorCategory::Input, mPath, ": zlib stream ends after ", mConsumed,
                     " bytes but ", mExpected, " bytes were expected (truncated)");
            }
            dst += got;
            bytes -= got;
        }
    }

    void finish() override {
        std::vector<uint8_t> scratch(SCRATCH_BYTES);
        uint64_t extra = 0;
        while (!mEnded) {
            const size_t got = inflateSome(scratch.data(), scratch.size());
            if (got == 0 && !mEnded) {
                fail(ErrorCategory::Input, mPath, ": zlib stream is cut short after its ",
                     mExpected, " bytes of data (truncated: its end and checksum are missing)");
            }
            extra += got;
        }
        if (extra > 0) {
            fail(ErrorCategory::Input, mPath, ": zlib stream holds ", mExpected + extra,
                 " bytes but ", mExpected, " bytes were expected (oversized: ", extra,
                 " bytes too many; check the dims and dtype)");
        }
        uint64_t after = mZ.s.avail_in;
        while (!mEof) after += fill();
        if (after > 0) {
            fail(ErrorCategory::Input, mPath, ": ", after,
                 " bytes follow the end of the zlib stream (oversized file)");
        }
    }

private:
    size_t fill() {
        const size_t n = std::fread(mIn.data(), 1, mIn.size(), mFile.get());
        if (n < mIn.size()) mEof = true;
        mZ.s.next_in = mIn.data();
        mZ.s.avail_in = static_cast<uInt>(n);
        return n;
    }

    // Inflates up to @p bytes; returns how many came out (0 only at the end of the stream or
    // of the file).
    size_t inflateSome(uint8_t* dst, size_t bytes) {
        if (mEnded) return 0;
        mZ.s.next_out = dst;
        mZ.s.avail_out = static_cast<uInt>(bytes);
        while (mZ.s.avail_out > 0) {
            if (mZ.s.avail_in == 0) {
                if (mEof) break;
                fill();
                if (mZ.s.avail_in == 0) break;
            }
            const int ret = inflate(&mZ.s, Z_NO_FLUSH);
            if (ret == Z_STREAM_END) {
                mEnded = true;
                break;
            }
            if (ret == Z_NEED_DICT || ret == Z_DATA_ERROR || ret == Z_MEM_ERROR ||
                ret == Z_STREAM_ERROR) {
                fail(ErrorCategory::Input, mPath, ": corrupt zlib data after ",
                     mConsumed + (bytes - mZ.s.avail_out),
                     " bytes: ", mZ.s.msg ? mZ.s.msg : zError(ret));
            }
        }
        const size_t got = bytes - mZ.s.avail_out;
        mConsumed += got;
        return got;
    }

    std::string mPath;
    uint64_t mExpected;
    uint64_t mConsumed = 0;
    FilePtr mFile;
    std::vector<uint8_t> mIn;
    InflateStream mZ;
    bool mEof = false;
    bool mEnded = false;
};

// --- the volume source ----------------------------------------------------------------------

class RawVolumeSource final : public VolumeSource {
public:
    explicit RawVolumeSource(RawLayout layout) : mLayout(std::move(layout)) {
        const VolumeInfo& info = mLayout.info;
        mPlaneVoxels = size_t(info.dims[0]) * size_t(info.dims[1]);
        mPlaneBytes = mPlaneVoxels * size_t(dtypeSize(mLayout.fileDType()));
        mSwap = mLayout.bigEndian != (std::endian::native == std::endian::big);
    }

    const VolumeInfo& info() const override { return mLayout.info; }
    int64_t nextPlane() const override { return mNextPlane; }

    void readPlanes(int64_t count, float* out) override {
        if (count < 0 || count > mLayout.info.dims[2] - mNextPlane) {
            fail(ErrorCategory::Internal, mLayout.info.source, ": asked for ", count,
                 " planes from plane ", mNextPlane, " of ", mLayout.info.dims[2]);
        }
        for (int64_t p = 0; p < count; ++p) {
            const RawSegment& segment = mLayout.segments[mSegment];
            if (!mReader) mReader = openSegment(segment);
            // On the first read, not at open: the caller checks a plane's size against its
            // budget in between.
            mPlane.resize(mPlaneBytes);
            mReader->read(mPlane.data(), mPlaneBytes);
            float* dst = out + size_t(p) * mPlaneVoxels;
            const DType type = mLayout.fileDType();
            convertToFloat(type, mPlane.data(), dst, mPlaneVoxels, mSwap);
            if (mLayout.rescale) {
                // In double, as DICOM's rescale: float(slope * v + intercept).
                const double slope = mLayout.rescale->slope, intercept = mLayout.rescale->intercept;
                for (size_t i = 0; i < mPlaneVoxels; ++i)
                    dst[i] = float(slope * double(dst[i]) + intercept);
            }
            ++mNextPlane;
            if (++mPlaneInSegment == segment.planes) {
                mReader->finish();
                mReader.reset();
                ++mSegment;
                mPlaneInSegment = 0;
            }
        }
    }

    void rewind() override {
        mReader.reset();
        mSegment = 0;
        mPlaneInSegment = 0;
        mNextPlane = 0;
    }

    void selectPlanes(int64_t z, int64_t end) override {
        checkSelection(z, end);
        rewind();
        while (mSegment < mLayout.segments.size() &&
               z - mNextPlane >= mLayout.segments[mSegment].planes) {
            mNextPlane += mLayout.segments[mSegment].planes;
            ++mSegment;
        }
        if (z == mNextPlane) return;
        // Within a segment: uncompressed files seek, compressed ones decompress and drop.
        mReader = openSegment(mLayout.segments[mSegment]);
        mPlaneInSegment = z - mNextPlane;
        mReader->skip(uint64_t(mPlaneInSegment) * mPlaneBytes);
        mNextPlane = z;
    }

private:
    std::unique_ptr<SegmentReader> openSegment(const RawSegment& segment) const {
        switch (segment.compression) {
        case RawCompression::None: return std::make_unique<PlainReader>(segment);
        case RawCompression::Gzip: return std::make_unique<GzipReader>(segment, mPlaneBytes);
        case RawCompression::Zlib: return std::make_unique<ZlibReader>(segment, mPlaneBytes);
        }
        fail(ErrorCategory::Internal, segment.path, ": unknown compression");
    }

    RawLayout mLayout;
    size_t mPlaneVoxels = 0;
    size_t mPlaneBytes = 0;
    bool mSwap = false;
    std::vector<uint8_t, DefaultInitAllocator<uint8_t>> mPlane;
    std::unique_ptr<SegmentReader> mReader;
    size_t mSegment = 0;
    int64_t mPlaneInSegment = 0;
    int64_t mNextPlane = 0;
};

// What to check when an uncompressed file is too long, in the terms of where dims came from.
std::string trailingHint(const std::string& format, uint64_t trailing) {
    if (format == "metaimage") return "check DimSize, ElementType and HeaderSize in the header";
    if (format == "nrrd") return "check sizes, type and byte skip in the header";
    return str("if they are a header, pass ", optionName("offset"), " ", trailing,
               "; otherwise check ", optionName("dims"), " and ", optionName("dtype"));
}

void validateSegment(const RawLayout& layout, const RawSegment& segment, uint64_t planeBytes) {
    const VolumeInfo& info = layout.info;
    std::error_code ec;
    const fs::file_status status = fs::status(segment.path, ec);
    if (!fs::exists(status)) {
        if (segment.path == info.source)
            fail(ErrorCategory::Input, segment.path, ": file not found");
        fail(ErrorCategory::Input, segment.path, ": data file not found (named by ", info.source,
             ")");
    }
    if (fs::is_directory(status))
        fail(ErrorCategory::Input, segment.path, ": is a directory, not a data file");
    if (segment.planes <= 0) {
        fail(ErrorCategory::Input, segment.path, ": holds ", segment.planes,
             " planes (must be at least 1)");
    }
    const uint64_t size = fs::file_size(segment.path, ec);
    if (ec) fail(ErrorCategory::Input, segment.path, ": cannot read its size: ", ec.message());
    uint64_t dataBytes = 0, needed = 0;
    if (segment.compression != RawCompression::None) {
        // Deflate expands at most 1032:1 (a 258-byte match per two bits), so a header that
        // needs more than that of the file fails before a plane is allocated; the exact
        // length is checked while streaming.
        if (__builtin_mul_overflow(uint64_t(segment.planes), planeBytes, &dataBytes) ||
            __builtin_add_overflow(dataBytes, segment.trailingBytes, &dataBytes) ||
            dataBytes / 1032 > size)
            fail(ErrorCategory::Input, segment.path, ": ", size,
                 " compressed bytes cannot hold the ", segment.planes, " planes of ", planeBytes,
                 " bytes the header describes");
        return;
    }
    if (__builtin_mul_overflow(uint64_t(segment.planes), planeBytes, &dataBytes) ||
        __builtin_add_overflow(dataBytes, segment.offsetBytes, &needed) ||
        __builtin_add_overflow(needed, segment.trailingBytes, &needed)) {
        fail(ErrorCategory::Input, segment.path, ": offset ", segment.offsetBytes,
             " plus the data overflows a 64-bit file size");
    }
    if (size == needed) return;
    const std::string offsetText =
        segment.offsetBytes > 0 ? str("a ", segment.offsetBytes, "-byte offset and ") : "";
    const std::string need = str(
        offsetText, "dims ", dimsString(info.dims[0], info.dims[1], segment.planes), " ",
        toString(layout.fileDType()), segment.trailingBytes > 0 ? " (with the other volumes)" : "",
        " need ", needed, " bytes");
    if (size < needed)
        fail(ErrorCategory::Input, segment.path, ": file is ", size, " bytes but ", need,
             " (truncated)");
    const uint64_t trailing = size - needed;
    fail(ErrorCategory::Input, segment.path, ": file is ", size, " bytes but ", need, ": has ",
         trailing, " trailing bytes (", trailingHint(info.format, trailing), ")");
}

RawLayout headerlessLayout(const std::string& path, const RawOptions& options) {
    std::error_code ec;
    if (!fs::exists(path, ec)) fail(ErrorCategory::Input, path, ": file not found");
    const auto named = parseSciVisName(path);
    RawLayout layout;
    VolumeInfo& info = layout.info;
    if (options.dims && (*options.dims)[2] == 0) {
        fail(ErrorCategory::Usage, path, ": ", optionName("dims"),
             " needs WxHxD for a raw file (WxH is for slice stacks)");
    }
    if (options.dims) info.dims = *options.dims;
    else if (named) info.dims = named->first;
    else
        fail(ErrorCategory::Usage, path, ": dims unknown: pass ", optionName("dims"),
             " WxHxD (or name the file "
             "like name_256x256x128_uint8.raw)");
    if (options.dtype) info.dtype = *options.dtype;
    else if (named) info.dtype = named->second;
    else
        fail(ErrorCategory::Usage, path, ": dtype unknown: pass ", optionName("dtype"),
             " (uint8, int16, float32, "
             "...) or name the file like name_256x256x128_uint8.raw");
    if (options.spacingMm) info.spacingMm = *options.spacingMm;
    info.source = path;
    const bool gzip = rawdetail::startsWithGzipMagic(path);
    info.format = gzip ? "raw+gzip" : "raw";
    applyModality(info, options.modality);
    layout.bigEndian = options.bigEndian.value_or(false);
    checkedVoxelCount(info.dims, path);

    RawSegment segment;
    segment.path = path;
    segment.offsetBytes = options.offsetBytes.value_or(0);
    segment.compression = gzip ? RawCompression::Gzip : RawCompression::None;
    segment.planes = info.dims[2];
    layout.segments.push_back(segment);
    return layout;
}

// Slice stacks: one file per z-plane, the files named by a printf integer pattern.
RawLayout sliceStackLayout(const std::string& pattern, const RawOptions& options) {
    if (!options.dims) {
        fail(ErrorCategory::Usage, pattern, ": a slice stack needs ", optionName("dims"),
             " WxH (or WxHxD, D the "
             "number of slices)");
    }
    if (!options.dtype)
        fail(ErrorCategory::Usage, pattern, ": a slice stack needs ", optionName("dtype"));
    auto name = [&](int64_t i) { return rawdetail::formatSliceName(pattern, i, pattern); };
    auto exists = [](const std::string& p) {
        std::error_code ec;
        return fs::is_regular_file(p, ec);
    };
    const int64_t wantSlices = (*options.dims)[2];  // 0 when --dims was WxH

    int64_t first = 0, count = 0;
    if (options.sliceRange) {
        first = options.sliceRange->first;
        const int64_t last = options.sliceRange->second;
        if (first < 0 || last < first) {
            fail(ErrorCategory::Usage, pattern, ": ", optionName("slice-range"), " ", first, ":",
                 last, " must be FIRST:LAST with 0 <= FIRST <= LAST");
        }
        count = last - first + 1;
        if (wantSlices > 0 && wantSlices != count) {
            fail(ErrorCategory::Usage, pattern, ": ", optionName("dims"), " says ", wantSlices,
                 " slices but ", optionName("slice-range"), " ", first, ":", last, " names ",
                 count);
        }
    } else {
        if (exists(name(0))) first = 0;
        else if (exists(name(1))) first = 1;
        else
            fail(ErrorCategory::Input, pattern, ": no slice files found (tried ", name(0), " and ",
                 name(1), ")");
        if (wantSlices > 0) {
            count = wantSlices;  // a missing file is reported by name below
        } else {
            while (exists(name(first + count))) ++count;
        }
    }

    RawLayout layout;
    VolumeInfo& info = layout.info;
    info.dims = {(*options.dims)[0], (*options.dims)[1], count};
    info.dtype = *options.dtype;
    if (options.spacingMm) info.spacingMm = *options.spacingMm;
    info.source = pattern;
    info.format = "slices";
    applyModality(info, options.modality);
    layout.bigEndian = options.bigEndian.value_or(false);
    checkedVoxelCount(info.dims, pattern);
    for (int64_t i = 0; i < count; ++i) {
        RawSegment segment;
        segment.path = name(first + i);
        // The count comes from the command line: the first missing file ends the list.
        if (!exists(segment.path))
            fail(ErrorCategory::Input, segment.path, ": data file not found (named by ", pattern,
                 ")");
        segment.offsetBytes = options.offsetBytes.value_or(0);
        segment.planes = 1;
        if (exists(segment.path) && rawdetail::startsWithGzipMagic(segment.path))
            segment.compression = RawCompression::Gzip;
        layout.segments.push_back(std::move(segment));
    }
    return layout;
}

}  // namespace

std::unique_ptr<VolumeSource> openRawLayout(RawLayout layout) {
    const VolumeInfo& info = layout.info;
    checkedVoxelCount(info.dims, info.source);
    if (layout.segments.empty()) fail(ErrorCategory::Input, info.source, ": no data files");
    int64_t planes = 0;
    for (const RawSegment& segment : layout.segments) {
        if (__builtin_add_overflow(planes, segment.planes, &planes))
            fail(ErrorCategory::Input, info.source, ": plane count overflows");
    }
    if (planes != info.dims[2]) {
        fail(ErrorCategory::Input, info.source, ": its ", layout.segments.size(),
             " data file(s) hold ", planes, " planes but dims ",
             dimsString(info.dims[0], info.dims[1], info.dims[2]), " need ", info.dims[2]);
    }
    const uint64_t planeBytes =
        uint64_t(info.dims[0]) * uint64_t(info.dims[1]) * uint64_t(dtypeSize(layout.fileDType()));
    for (const RawSegment& segment : layout.segments) validateSegment(layout, segment, planeBytes);
    return std::make_unique<RawVolumeSource>(std::move(layout));
}

HeaderFormat headerFormat(const std::string& path) {
    const std::string p = lower(path);
    auto ends = [&](std::string_view e) { return p.ends_with(e); };
    if (ends(".mhd") || ends(".mha")) return HeaderFormat::MetaImage;
    if (ends(".nrrd") || ends(".nhdr")) return HeaderFormat::Nrrd;
    if (ends(".nii") || ends(".nii.gz") || ends(".hdr") || ends(".hdr.gz"))
        return HeaderFormat::Nifti;
    return HeaderFormat::None;
}

std::unique_ptr<VolumeSource> openRawFamily(const std::string& path, const RawOptions& options) {
    const HeaderFormat format = headerFormat(path);
    std::error_code ec;
    RawLayout layout;
    if (format == HeaderFormat::MetaImage || format == HeaderFormat::Nrrd) {
        // A header says everything; the options fill in only what it cannot say.
        layout = format == HeaderFormat::MetaImage ? parseMetaImage(path) : parseNrrd(path);
        if (layout.info.modality.empty()) applyModality(layout.info, options.modality);
    } else if (format == HeaderFormat::Nifti) {
        layout = parseNifti(path, options.volume);
        applyModality(layout.info, options.modality);
    } else if (rawdetail::hasIntegerConversion(path) && !fs::is_regular_file(path, ec)) {
        // (A file that exists under the very name "scan%d.raw" is read as headerless raw.)
        layout = sliceStackLayout(path, options);
    } else {
        layout = headerlessLayout(path, options);
    }
    return openRawLayout(std::move(layout));
}

}  // namespace volcast
