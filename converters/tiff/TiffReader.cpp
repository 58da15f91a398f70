#include "converters/tiff/TiffReader.h"

#include "converters/raw/RawDetail.h"
#include "converters/tiff/TiffMetadata.h"
#include "core/Error.h"
#include "core/Log.h"

#include <tiffio.h>

#include <algorithm>
#include <cctype>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace fs = std::filesystem;

namespace volcast {
namespace {

std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

bool hasTiffExtension(const fs::path& p) {
    const std::string ext = lower(p.extension().string());
    return ext == ".tif" || ext == ".tiff";
}

/// libtiff's largest single allocation for one file: a damaged size cannot make it allocate
/// more (a plane larger than this is refused by the converter's budget anyway).
constexpr tmsize_t MAX_TIFF_ALLOCATION = tmsize_t(1) << 30;

/// An open TIFF file whose libtiff messages are kept (for the error that names the file)
/// instead of printed.
class TiffFile {
public:
    explicit TiffFile(std::string path) : mPath(std::move(path)), mMessage(new std::string) {
        TIFFOpenOptions* options = TIFFOpenOptionsAlloc();
        TIFFOpenOptionsSetMaxSingleMemAlloc(options, MAX_TIFF_ALLOCATION);
        TIFFOpenOptionsSetErrorHandlerExtR(options, &TiffFile::keep, mMessage.get());
        TIFFOpenOptionsSetWarningHandlerExtR(options, &TiffFile::ignore, nullptr);
        mTiff = TIFFOpenExt(mPath.c_str(), "r", options);
        TIFFOpenOptionsFree(options);
        if (!mTiff) fail(ErrorCategory::Input, mPath, ": not a readable TIFF file", why());
    }
    ~TiffFile() {
        if (mTiff) TIFFClose(mTiff);
    }
    TiffFile(const TiffFile&) = delete;
    TiffFile& operator=(const TiffFile&) = delete;

    TIFF* get() const { return mTiff; }
    const std::string& path() const { return mPath; }
    /// " (libtiff: <its last error>)", or "" when it reported none.
    std::string why() const { return mMessage->empty() ? "" : " (libtiff: " + *mMessage + ")"; }
    bool reportedError() const { return !mMessage->empty(); }

private:
    static int keep(TIFF*, void* message, const char* module, const char* fmt, va_list ap) {
        char text[512];
        std::vsnprintf(text, sizeof text, fmt, ap);
        *static_cast<std::string*>(message) = std::string(module ? module : "") + ": " + text;
        return 1;  // handled: nothing on stderr
    }
    static int ignore(TIFF*, void*, const char*, const char*, va_list) { return 1; }

    std::string mPath;
    std::unique_ptr<std::string> mMessage;  // stable: libtiff holds its address
    TIFF* mTiff = nullptr;
};

/// What every page of the volume must share.
struct PageLayout {
    uint32_t width = 0, height = 0;
    DType dtype = DType::UInt8;
    friend bool operator==(const PageLayout&, const PageLayout&) = default;
};

std::string describe(const PageLayout& l) {
    return str(l.width, " x ", l.height, " ", toString(l.dtype));
}

DType sampleType(uint16_t bits, uint16_t format, const std::string& where) {
    const bool isInt = format == SAMPLEFORMAT_UINT || format == SAMPLEFORMAT_INT;
    const bool isSigned = format == SAMPLEFORMAT_INT;
    if (isInt && bits == 8) return isSigned ? DType::Int8 : DType::UInt8;
    if (isInt && bits == 16) return isSigned ? DType::Int16 : DType::UInt16;
    if (isInt && bits == 32) return isSigned ? DType::Int32 : DType::UInt32;
    if (format == SAMPLEFORMAT_IEEEFP && bits == 32) return DType::Float32;
    if (format == SAMPLEFORMAT_IEEEFP && bits == 64) return DType::Float64;
    const char* kind = format == SAMPLEFORMAT_IEEEFP ? "float"
                       : isSigned                    ? "signed integer"
                       : isInt                       ? "unsigned integer"
                                                     : "complex or undefined";
    fail(ErrorCategory::Input, where, ": ", bits, "-bit ", kind,
         " samples are not supported (8/16/32-bit integers, 32/64-bit floats)");
}

/// The current page's layout, checked: one greyscale sample a pixel, a supported sample type,
/// a compression libtiff can decode. Errors name @p where (the file and page).
PageLayout pageLayout(const TiffFile& f, const std::string& where) {
    TIFF* t = f.get();
    PageLayout l;
    uint16_t spp = 1, bits = 1, format = SAMPLEFORMAT_UINT, photometric = PHOTOMETRIC_MINISBLACK;
    uint16_t compression = COMPRESSION_NONE;
    if (!TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &l.width) ||
        !TIFFGetField(t, TIFFTAG_IMAGELENGTH, &l.height))
        fail(ErrorCategory::Input, where, ": no image size", f.why());
    TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &spp);
    TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &bits);
    TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &format);
    TIFFGetFieldDefaulted(t, TIFFTAG_COMPRESSION, &compression);
    TIFFGetField(t, TIFFTAG_PHOTOMETRIC, &photometric);
    if (l.width == 0 || l.height == 0)
        fail(ErrorCategory::Input, where, ": an image of ", l.width, " x ", l.height, " pixels");
    if (spp != 1 ||
        (photometric != PHOTOMETRIC_MINISBLACK && photometric != PHOTOMETRIC_MINISWHITE))
        fail(ErrorCategory::Input, where, ": a ",
             photometric == PHOTOMETRIC_PALETTE ? std::string("palette")
                                                : str(spp, "-sample colour"),
             " image; volcast reads greyscale (one sample a pixel)");
    l.dtype = sampleType(bits, format, where);
    if (!TIFFIsCODECConfigured(compression))
        fail(ErrorCategory::Input, where, ": compression ", compression,
             " is one this libtiff cannot decode");
    return l;
}

bool isReducedResolution(TIFF* t) {
    uint32_t subfile = 0;
    return TIFFGetField(t, TIFFTAG_SUBFILETYPE, &subfile) && (subfile & FILETYPE_REDUCEDIMAGE);
}

/// One z-plane: a page of a file.
struct Page {
    size_t file = 0;
    tdir_t directory = 0;
};

std::string pageName(const std::string& file, tdir_t directory, bool multiPage) {
    return multiPage ? str(file, ", page ", directory + 1) : file;
}

/// Decodes the current page (stripped) into @p out, rows top to bottom.
void decodeStrips(const TiffFile& f, const PageLayout& l, uint8_t* out, const std::string& where) {
    TIFF* t = f.get();
    const uint64_t rowBytes = uint64_t(l.width) * uint64_t(dtypeSize(l.dtype));
    uint32_t rowsPerStrip = 0;
    TIFFGetFieldDefaulted(t, TIFFTAG_ROWSPERSTRIP, &rowsPerStrip);
    if (rowsPerStrip == 0 || rowsPerStrip > l.height) rowsPerStrip = l.height;
    const uint32_t strips = (l.height + rowsPerStrip - 1) / rowsPerStrip;
    if (TIFFNumberOfStrips(t) < strips)
        fail(ErrorCategory::Input, where, ": ", TIFFNumberOfStrips(t), " strips for ", l.height,
             " rows of ", rowsPerStrip);
    for (uint32_t s = 0; s < strips; ++s) {
        const uint32_t rows = std::min(rowsPerStrip, l.height - s * rowsPerStrip);
        const auto want = tmsize_t(uint64_t(rows) * rowBytes);
        const tmsize_t got =
            TIFFReadEncodedStrip(t, s, out + uint64_t(s) * rowsPerStrip * rowBytes, want);
        if (got != want)
            fail(ErrorCategory::Input, where, ": strip ", s + 1, " of ", strips,
                 " cannot be decoded", f.why());
    }
}

/// Decodes the current page (tiled) into @p out, rows top to bottom.
void decodeTiles(const TiffFile& f, const PageLayout& l, uint8_t* out, const std::string& where) {
    TIFF* t = f.get();
    uint32_t tw = 0, th = 0;
    if (!TIFFGetField(t, TIFFTAG_TILEWIDTH, &tw) || !TIFFGetField(t, TIFFTAG_TILELENGTH, &th) ||
        tw == 0 || th == 0)
        fail(ErrorCategory::Input, where, ": a tiled page without a tile size", f.why());
    const size_t bps = size_t(dtypeSize(l.dtype));
    const tmsize_t tileBytes = TIFFTileSize(t);
    if (tileBytes <= 0 || uint64_t(tileBytes) < uint64_t(tw) * th * bps)
        fail(ErrorCategory::Input, where, ": tiles of ", tw, " x ", th, " do not fit ", tileBytes,
             " bytes", f.why());
    // A tile buffer beside the plane: a damaged tile size must not cost more than the plane
    // the converter's budget admitted (plus room for small images in large tiles).
    const uint64_t planeBytes = uint64_t(l.width) * l.height * bps;
    if (uint64_t(tileBytes) > 2 * planeBytes + (uint64_t(64) << 20))
        fail(ErrorCategory::Input, where, ": tiles of ", tw, " x ", th, " (", tileBytes,
             " bytes) for an image of ", l.width, " x ", l.height);
    std::vector<uint8_t> tile(static_cast<size_t>(tileBytes));
    for (uint32_t y0 = 0; y0 < l.height; y0 += th)
        for (uint32_t x0 = 0; x0 < l.width; x0 += tw) {
            const ttile_t index = TIFFComputeTile(t, x0, y0, 0, 0);
            if (TIFFReadEncodedTile(t, index, tile.data(), tileBytes) != tileBytes)
                fail(ErrorCategory::Input, where, ": the tile at (", x0, ", ", y0,
                     ") cannot be decoded", f.why());
            const uint32_t rows = std::min(th, l.height - y0), cols = std::min(tw, l.width - x0);
            for (uint32_t r = 0; r < rows; ++r)
                std::memcpy(out + (uint64_t(y0 + r) * l.width + x0) * bps,
                            tile.data() + uint64_t(r) * tw * bps, cols * bps);
        }
}

/// The files of TIFF input @p inputs, in the order their pages stack.
std::vector<std::string> tiffFiles(const std::vector<std::string>& inputs,
                                   const RawOptions& options) {
    std::vector<std::string> files;
    std::error_code ec;
    const std::string& first = inputs[0];
    if (inputs.size() == 1 && fs::is_directory(first, ec)) {
        int64_t ignored = 0;
        for (const auto& e : fs::directory_iterator(first, ec)) {
            if (!e.is_regular_file(ec) || e.path().filename().string().starts_with(".")) continue;
            if (hasTiffExtension(e.path()))
                files.push_back(e.path().string());
            else
                ++ignored;
        }
        if (ignored) logInfo(str(first, ": ignored ", ignored, " files not named .tif/.tiff"));
    } else if (inputs.size() == 1 && !fs::exists(first, ec) &&
               rawdetail::hasIntegerConversion(first)) {
        auto name = [&](int64_t i) { return rawdetail::formatSliceName(first, i, first); };
        int64_t from = fs::is_regular_file(name(0), ec) ? 0 : 1, to = INT64_MAX;
        if (options.sliceRange) std::tie(from, to) = *options.sliceRange;
        for (int64_t i = from; i <= to && (options.sliceRange || fs::is_regular_file(name(i), ec));
             ++i) {
            if (!fs::is_regular_file(name(i), ec))
                fail(ErrorCategory::Input, name(i), ": slice file not found (named by ", first,
                     ")");
            files.push_back(name(i));
        }
    } else {
        files = inputs;
    }
    if (files.empty()) fail(ErrorCategory::Input, first, ": no TIFF files");
    if (files.size() > 1) std::stable_sort(files.begin(), files.end(), naturalLess);
    return files;
}

/// The voxel size per axis: what the files state, else --spacing, else 1 mm (with a warning).
std::array<double, 3> spacingOf(const tiff::TiffCalibration& c, const RawOptions& options,
                                const std::string& source) {
    std::array<double, 3> s{1, 1, 1};
    std::string unstated, ignored;
    const char* axes[3] = {"x", "y", "z"};
    for (size_t a = 0; a < 3; ++a) {
        if (c.spacingMm[a]) {
            s[a] = *c.spacingMm[a];
            if (options.spacingMm) ignored += axes[a];
        } else if (options.spacingMm) {
            s[a] = (*options.spacingMm)[a];
        } else {
            unstated += axes[a];
        }
    }
    if (!ignored.empty())
        logWarning(str(source, ": ", c.from, " states the spacing of ", ignored,
                       "; --spacing applies only to axes the file leaves unstated"));
    if (!unstated.empty())
        logWarning(str(source, ": no spacing stated for ", unstated,
                       ": 1 mm assumed (pass --spacing X,Y,Z)"));
    return s;
}

/// What the current page's description and resolution tags say of the grid.
tiff::TiffCalibration calibrationOf(const TiffFile& f) {
    char* description = nullptr;
    float xRes = 0, yRes = 0;
    TIFFGetField(f.get(), TIFFTAG_IMAGEDESCRIPTION, &description);
    TIFFGetField(f.get(), TIFFTAG_XRESOLUTION, &xRes);
    TIFFGetField(f.get(), TIFFTAG_YRESOLUTION, &yRes);
    return tiff::parseTiffDescription(description ? description : "", xRes, yRes, f.path());
}

class TiffSource final : public VolumeSource {
public:
    TiffSource(VolumeInfo info, std::vector<std::string> files, std::vector<Page> pages,
               PageLayout layout, bool multiPage)
        : mInfo(std::move(info)),
          mFiles(std::move(files)),
          mPages(std::move(pages)),
          mLayout(layout),
          mMultiPage(multiPage) {}

    const VolumeInfo& info() const override { return mInfo; }
    int64_t nextPlane() const override { return mNext; }
    void rewind() override {
        mNext = 0;
        mOpen.reset();
    }
    void selectPlanes(int64_t first, int64_t end) override {
        checkSelection(first, end);
        mNext = first;  // goTo() finds any page's directory
    }

    void readPlanes(int64_t count, float* out) override {
        if (count < 0 || count > int64_t(mPages.size()) - mNext)
            fail(ErrorCategory::Internal, mInfo.source, ": asked for ", count,
                 " planes from plane ", mNext, " of ", mPages.size());
        const size_t voxels = size_t(mLayout.width) * mLayout.height;
        // On the first read, not at open: the caller checks a plane's size against its
        // budget in between.
        mBytes.resize(voxels * size_t(dtypeSize(mLayout.dtype)));
        for (int64_t p = 0; p < count; ++p, ++mNext) {
            const Page& page = mPages[size_t(mNext)];
            const std::string where = pageName(mFiles[page.file], page.directory, mMultiPage);
            goTo(page, where);
            if (pageLayout(*mOpen, where) != mLayout)
                fail(ErrorCategory::Input, where, ": ", describe(pageLayout(*mOpen, where)),
                     " where the first page is ", describe(mLayout));
            if (TIFFIsTiled(mOpen->get()))
                decodeTiles(*mOpen, mLayout, mBytes.data(), where);
            else
                decodeStrips(*mOpen, mLayout, mBytes.data(), where);
            convertToFloat(mLayout.dtype, mBytes.data(), out + size_t(p) * voxels, voxels, false);
        }
    }

private:
    void goTo(const Page& page, const std::string& where) {
        if (!mOpen || mOpen->path() != mFiles[page.file]) {
            mOpen = std::make_unique<TiffFile>(mFiles[page.file]);
            mDirectory = 0;
        }
        // Pages are read in order, so the next directory is usually one step on.
        const bool ok = page.directory == mDirectory + 1 ? TIFFReadDirectory(mOpen->get())
                        : page.directory != mDirectory
                            ? TIFFSetDirectory(mOpen->get(), page.directory)
                            : 1;
        if (!ok) fail(ErrorCategory::Input, where, ": cannot be read", mOpen->why());
        mDirectory = page.directory;
    }

    VolumeInfo mInfo;
    std::vector<std::string> mFiles;
    std::vector<Page> mPages;
    PageLayout mLayout;
    bool mMultiPage = false;
    int64_t mNext = 0;
    std::unique_ptr<TiffFile> mOpen;
    tdir_t mDirectory = 0;
    std::vector<uint8_t> mBytes;
};

}  // namespace

bool isTiffFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    unsigned char b[4] = {};
    if (!in.read(reinterpret_cast<char*>(b), 4)) return false;
    const bool little = b[0] == 'I' && b[1] == 'I' && b[3] == 0 && (b[2] == 42 || b[2] == 43);
    const bool big = b[0] == 'M' && b[1] == 'M' && b[2] == 0 && (b[3] == 42 || b[3] == 43);
    return little || big;
}

bool isTiffInput(const std::vector<std::string>& inputs) {
    if (inputs.empty()) return false;
    std::error_code ec;
    if (inputs.size() > 1) return std::all_of(inputs.begin(), inputs.end(), isTiffFile);
    const std::string& in = inputs[0];
    if (fs::is_directory(in, ec)) {
        for (const auto& e : fs::directory_iterator(in, ec))
            if (e.is_regular_file(ec) && hasTiffExtension(e.path())) return true;
        return false;
    }
    if (fs::is_regular_file(in, ec)) return isTiffFile(in);
    return rawdetail::hasIntegerConversion(in) && hasTiffExtension(in);
}

bool naturalLess(const std::string& a, const std::string& b) {
    size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        const bool da = std::isdigit(static_cast<unsigned char>(a[i]));
        const bool db = std::isdigit(static_cast<unsigned char>(b[j]));
        if (da && db) {
            size_t ie = i, je = j;
            while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
            while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
            // Compare the runs as numbers: without leading zeros, the shorter is smaller.
            size_t is = i, js = j;
            while (is + 1 < ie && a[is] == '0') ++is;
            while (js + 1 < je && b[js] == '0') ++js;
            if (ie - is != je - js) return ie - is < je - js;
            if (const int c = a.compare(is, ie - is, b, js, je - js); c != 0) return c < 0;
            i = ie;
            j = je;
        } else {
            if (a[i] != b[j]) return a[i] < b[j];
            ++i;
            ++j;
        }
    }
    if (a.size() - i != b.size() - j) return a.size() - i < b.size() - j;
    return a < b;  // equal as numbers ("01" and "1"): a fixed order all the same
}

std::unique_ptr<VolumeSource> openTiff(const std::vector<std::string>& inputs,
                                       const RawOptions& options) {
    if (inputs.empty()) fail(ErrorCategory::Usage, "no TIFF input");
    const std::vector<std::string> files = tiffFiles(inputs, options);
    std::vector<Page> pages;
    std::optional<PageLayout> layout;
    tiff::TiffCalibration calibration;
    bool multiPage = false;
    for (size_t fi = 0; fi < files.size(); ++fi) {
        TiffFile f(files[fi]);
        const bool pagesOfFile = TIFFNumberOfDirectories(f.get()) > 1;
        multiPage = multiPage || pagesOfFile;
        tdir_t directory = 0;
        do {
            if (isReducedResolution(f.get())) continue;  // thumbnails and pyramid levels
            const std::string where = pageName(files[fi], directory, pagesOfFile);
            const PageLayout l = pageLayout(f, where);
            if (!layout) {
                layout = l;
                calibration = calibrationOf(f);
            } else if (l != *layout) {
                fail(ErrorCategory::Input, where, ": ", describe(l), " where ",
                     pageName(files[0], pages[0].directory, multiPage), " is ", describe(*layout));
            }
            pages.push_back({fi, directory});
        } while (++directory, TIFFReadDirectory(f.get()));
        if (f.reportedError())
            fail(ErrorCategory::Input, files[fi], ": damaged after page ", directory, f.why());
    }
    if (pages.empty()) fail(ErrorCategory::Input, files[0], ": no full-resolution page");
    const std::string& source = inputs.size() == 1 ? inputs[0] : files[0];
    if (calibration.channels > 1 || calibration.frames > 1)
        fail(ErrorCategory::Input, files[0], ": a ", calibration.from, " hyperstack of ",
             calibration.channels, " channels and ", calibration.frames,
             " time points; volcast reads one greyscale volume (save one channel and time point)");
    if (calibration.images && *calibration.images > int64_t(pages.size()))
        fail(ErrorCategory::Input, files[0], ": ImageJ says ", *calibration.images,
             " images but the file has ", pages.size(),
             " pages (an ImageJ stack over 4 GiB saved without BigTIFF: save it as OME-TIFF)");

    VolumeInfo info;
    info.dims = {int64_t(layout->width), int64_t(layout->height), int64_t(pages.size())};
    checkedVoxelCount(info.dims, source);
    info.dtype = layout->dtype;
    info.spacingMm = spacingOf(calibration, options, source);
    info.source = source;
    info.name = sourceName(inputs);
    info.format = "tiff";
    if (!calibration.from.empty()) info.metadata["tiffMetadata"] = calibration.from;
    applyModality(info, options.modality);
    return std::make_unique<TiffSource>(std::move(info), files, std::move(pages), *layout,
                                        multiPage);
}

}  // namespace volcast
