// One DICOM file: its header (read with GDCM up to the pixel data) and the decoding of its
// frames. GDCM parses and decodes; this file only interprets what GDCM returns.

#include "converters/dicom/Codestream.h"
#include "converters/dicom/Csa.h"
#include "converters/dicom/DicomDetail.h"
#include "converters/dicom/ElementWalk.h"
#include "converters/dicom/Fragments.h"
#include "converters/dicom/Rle.h"

#include "core/AllocationLimit.h"
#include "core/Buffer.h"
#include "core/Error.h"
#include "core/Log.h"
#include "core/System.h"

#include <gdcmBoxRegion.h>
#include <gdcmDataSet.h>
#include <gdcmFile.h>
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmImageRegionReader.h>
#include <gdcmPrivateTag.h>
#include <gdcmReader.h>
#include <gdcmSequenceOfFragments.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>
#include <gdcmUIDs.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <streambuf>
#include <type_traits>

namespace fs = std::filesystem;

namespace volcast::dicomdetail {

namespace {

// --- gdcm::Trace routing --------------------------------------------------------------------

// GDCM writes its warnings to process-wide streams. They go to one streambuf that appends to
// a per-thread buffer; GdcmScope hands them to logVerbose with the file name and keeps them
// for error messages. Messages outside a scope are dropped.
thread_local std::string tTrace;
thread_local bool tTraceActive = false;

class TraceBuf : public std::streambuf {
protected:
    int overflow(int c) override {
        if (c != traits_type::eof() && tTraceActive) tTrace.push_back(char(c));
        return traits_type::not_eof(c);
    }
    std::streamsize xsputn(const char* s, std::streamsize n) override {
        if (tTraceActive) tTrace.append(s, size_t(n));
        return n;
    }
};

/// GDCM's messages, one per entry, without the "Warning: In file, line, function" preamble.
std::vector<std::string> splitTrace(const std::string& text) {
    std::vector<std::string> out;
    std::string current;
    size_t pos = 0;
    auto flush = [&] {
        while (!current.empty() && std::isspace(static_cast<unsigned char>(current.back())))
            current.pop_back();
        if (!current.empty()) out.push_back(current);
        current.clear();
    };
    while (pos < text.size()) {
        size_t end = text.find('\n', pos);
        if (end == std::string::npos) end = text.size();
        std::string line = text.substr(pos, end - pos);
        pos = end + 1;
        if (line.empty()) {
            flush();
            continue;
        }
        // Location lines: "Warning: In ./Source/...", "./Source/Common/gdcmException.h:74 ():"
        if (line.rfind("Warning: In ", 0) == 0 || line.rfind("Error: In ", 0) == 0 ||
            line.rfind("Debug: In ", 0) == 0 || line.rfind("./Source/", 0) == 0)
            continue;
        if (!current.empty()) current += ' ';
        current += line;
    }
    flush();
    return out;
}

/// Collects GDCM's messages while one file is read on this thread.
/// The largest single allocation GDCM may make for a file: its bytes (1032 times them when
/// deflated, deflate's largest ratio) or the decoded image, with room for GDCM's own tables.
uint64_t gdcmAllocationLimit(uint64_t fileSize, bool deflated, uint64_t decodedBytes) {
    return std::max(fileSize * (deflated ? 1032 : 1), decodedBytes) + (uint64_t(64) << 20);
}

/// While alive: GDCM's messages are collected for the file, and no single allocation on this
/// thread exceeds @p allocationLimit (what the file can hold: GDCM allocates a length it reads
/// before reading the bytes, so a damaged length is refused here rather than allocated).
class GdcmScope {
public:
    GdcmScope(const std::string& path, uint64_t allocationLimit)
        : mPath(path), mLimit(size_t(std::min<uint64_t>(allocationLimit, SIZE_MAX))) {
        installGdcmTrace();
        tTrace.clear();
        tTraceActive = true;
    }
    ~GdcmScope() {
        tTraceActive = false;
        for (const auto& m : messages()) logVerbose(str("gdcm: ", mPath, ": ", m));
        tTrace.clear();
    }
    GdcmScope(const GdcmScope&) = delete;
    GdcmScope& operator=(const GdcmScope&) = delete;

    std::vector<std::string> messages() const { return splitTrace(tTrace); }
    /// GDCM's messages joined with "; " ("" when none).
    std::string joined() const {
        std::string out;
        for (const auto& m : messages())
            if (m != "Serious bug" && out.find(m) == std::string::npos)
                out += (out.empty() ? "" : "; ") + m;
        return out;
    }
    /// " (GDCM: messages)" or "".
    std::string suffix() const {
        const std::string j = joined();
        return j.empty() ? j : str(" (GDCM: ", j, ")");
    }

private:
    std::string mPath;
    AllocationLimit mLimit;
};

// --- GDCM's assertions ---------------------------------------------------------------------------

// Debian builds GDCM with assert() enabled, and its parser asserts (aborts the process) when a
// file ends inside an element header: `head -c 700 CT_small.dcm` kills gdcmdump, and would
// kill volcast. Each GDCM call on file data runs under abortGuarded(), which turns a failed
// assertion into a failed call on this thread. Objects GDCM was building when it asserted are
// leaked (a few bytes per broken file); the reader objects live outside the guarded call and
// are destroyed normally.
}  // namespace
thread_local sigjmp_buf* tAbortJump = nullptr;
namespace {

/// Runs @p f; false when an assertion failed in it. Exceptions from @p f propagate.
template <typename F>
bool abortGuarded(F&& f) {
    sigjmp_buf env;
    sigjmp_buf* const outer = tAbortJump;
    if (sigsetjmp(env, 1) != 0) {
        tAbortJump = outer;
        return false;
    }
    tAbortJump = &env;
    try {
        f();
    } catch (...) {
        tAbortJump = outer;
        throw;
    }
    tAbortJump = outer;
    return true;
}

constexpr const char* GDCM_ABORTED =
    "GDCM stopped on an internal assertion: the file is truncated or malformed";

// --- reading values ----------------------------------------------------------------------------

/// Why a header is not an Image; thrown inside readDicomHeader only.
struct HeaderProblem {
    FileKind kind;
    std::string reason;
};

[[noreturn]] void problem(FileKind kind, std::string reason) {
    throw HeaderProblem{kind, std::move(reason)};
}

std::string tagName(uint16_t g, uint16_t e) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "(%04X,%04X)", g, e);
    return buf;
}

const gdcm::DataElement* findElement(const gdcm::DataSet& ds, uint16_t g, uint16_t e) {
    const gdcm::Tag t(g, e);
    if (!ds.FindDataElement(t)) return nullptr;
    const gdcm::DataElement& de = ds.GetDataElement(t);
    if (de.IsEmpty()) return nullptr;
    return &de;
}

std::string trim(std::string s) {
    auto junk = [](char c) { return c == ' ' || c == '\0' || c == '\t' || c == '\r' || c == '\n'; };
    while (!s.empty() && junk(s.back())) s.pop_back();
    size_t i = 0;
    while (i < s.size() && junk(s[i])) ++i;
    return s.substr(i);
}

/// The value of a text element, trimmed; "" when absent or empty.
std::string valueText(const gdcm::DataElement* de) {
    if (!de || !de->GetByteValue()) return "";
    const gdcm::ByteValue* bv = de->GetByteValue();
    return trim(std::string(bv->GetPointer(), bv->GetLength()));
}

std::string text(const gdcm::DataSet& ds, uint16_t g, uint16_t e) {
    return valueText(findElement(ds, g, e));
}

/// A US/SS element (GDCM has already swapped big-endian files to native order).
std::optional<int64_t> binary16(const gdcm::DataSet& ds, uint16_t g, uint16_t e, bool isSigned) {
    const gdcm::DataElement* de = findElement(ds, g, e);
    if (!de || !de->GetByteValue() || de->GetByteValue()->GetLength() < 2) return std::nullopt;
    uint16_t u = 0;
    std::memcpy(&u, de->GetByteValue()->GetPointer(), 2);
    return isSigned ? int64_t(int16_t(u)) : int64_t(u);
}

}  // namespace

std::vector<std::string> splitValues(const std::string& s) {
    std::vector<std::string> out;
    size_t start = 0;
    while (true) {
        size_t end = s.find('\\', start);
        out.push_back(trim(s.substr(start, end == std::string::npos ? end : end - start)));
        if (end == std::string::npos) break;
        start = end + 1;
    }
    return out;
}

bool parseDouble(const std::string& s, double& out) {
    if (s.empty()) return false;
    char* end = nullptr;
    errno = 0;
    out = std::strtod(s.c_str(), &end);
    return end == s.c_str() + s.size() && errno == 0 && std::isfinite(out);
}

namespace {

/// A DS element with exactly @p N values; nullopt when absent or empty, Bad otherwise.
template <size_t N>
std::optional<std::array<double, N>> decimals(const gdcm::DataSet& ds, uint16_t g, uint16_t e,
                                              const char* name) {
    const std::string s = text(ds, g, e);
    if (s.empty()) return std::nullopt;
    auto parts = splitValues(s);
    std::array<double, N> v{};
    bool ok = parts.size() == N;
    for (size_t i = 0; ok && i < N; ++i) ok = parseDouble(parts[i], v[i]);
    if (!ok)
        problem(FileKind::Bad, str(name, " ", tagName(g, e), " is '", s, "' (expected ", N,
                                   N == 1 ? " number)" : " numbers)"));
    return v;
}

std::optional<double> decimal(const gdcm::DataSet& ds, uint16_t g, uint16_t e, const char* name) {
    // A multi-valued DS where one value is expected (seen in the wild): take the first value.
    const std::string s = text(ds, g, e);
    if (s.empty()) return std::nullopt;
    double v = 0;
    if (!parseDouble(splitValues(s)[0], v))
        problem(FileKind::Bad, str(name, " ", tagName(g, e), " is '", s, "' (not a number)"));
    return v;
}

std::optional<int64_t> integerString(const gdcm::DataSet& ds, uint16_t g, uint16_t e,
                                     const char* name) {
    const std::string s = text(ds, g, e);
    if (s.empty()) return std::nullopt;
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(s.c_str(), &end, 10);
    if (end != s.c_str() + s.size() || errno != 0)
        problem(FileKind::Bad, str(name, " ", tagName(g, e), " is '", s, "' (not an integer)"));
    return int64_t(v);
}

/// Items of a sequence element, kept alive by @p keep (GDCM may build the sequence on the
/// fly from a UN element).
std::vector<const gdcm::DataSet*> items(
    const gdcm::DataSet& ds, uint16_t g, uint16_t e,
    std::vector<gdcm::SmartPointer<gdcm::SequenceOfItems>>& keep) {
    std::vector<const gdcm::DataSet*> out;
    const gdcm::Tag t(g, e);
    if (!ds.FindDataElement(t)) return out;
    gdcm::SmartPointer<gdcm::SequenceOfItems> sq;
    try {
        // A UN element is parsed here, as implicit VR: GDCM may assert on a broken one.
        if (!abortGuarded([&] { sq = ds.GetDataElement(t).GetValueAsSQ(); })) sq = nullptr;
    } catch (const std::exception&) {
        sq = nullptr;
    }
    if (!sq) {
        if (ds.GetDataElement(t).IsEmpty()) return out;
        problem(FileKind::Bad, str("sequence ", tagName(g, e), " cannot be parsed"));
    }
    keep.push_back(sq);
    for (gdcm::SequenceOfItems::SizeType i = 1; i <= sq->GetNumberOfItems(); ++i)
        out.push_back(&sq->GetItem(i).GetNestedDataSet());
    return out;
}

const gdcm::DataSet* firstItem(const gdcm::DataSet* ds, uint16_t g, uint16_t e,
                               std::vector<gdcm::SmartPointer<gdcm::SequenceOfItems>>& keep) {
    if (!ds) return nullptr;
    auto v = items(*ds, g, e, keep);
    return v.empty() ? nullptr : v.front();
}

bool hasDicmPreamble(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    char buf[132];
    if (!in.read(buf, sizeof buf)) return false;
    return std::memcmp(buf + 128, "DICM", 4) == 0;
}

std::string lowerExtension(const std::string& path) {
    std::string ext = fs::path(path).extension().string();
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    return ext;
}

/// Whether a file without preamble starts like a bare data set: its first tag in group 0000,
/// 0002 or 0008 (either byte order). Keeps GDCM away from large non-DICOM files, which it
/// would otherwise try to parse as implicit VR data.
bool plausibleDataSetStart(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    uint8_t b[4];
    if (!in.read(reinterpret_cast<char*>(b), sizeof b)) return false;
    const unsigned le = unsigned(b[0]) | unsigned(b[1]) << 8;
    const unsigned be = unsigned(b[1]) | unsigned(b[0]) << 8;
    auto group = [](unsigned g) { return g == 0x0000 || g == 0x0002 || g == 0x0008; };
    return group(le) || group(be);
}

bool dicomExtension(const std::string& path) {
    const std::string ext = lowerExtension(path);
    return ext == ".dcm" || ext == ".dicom" || ext == ".ima";
}

std::string sopClassName(const std::string& uid) {
    gdcm::UIDs u;
    if (!uid.empty() && u.SetFromUID(uid.c_str()) && u.GetName()) return u.GetName();
    return uid;
}

constexpr const char* SEG_STORAGE = "1.2.840.10008.5.1.4.1.1.66.4";
constexpr const char* RTDOSE_STORAGE = "1.2.840.10008.5.1.4.1.1.481.2";
constexpr const char* RLE_LOSSLESS = "1.2.840.10008.1.2.5";

/// Pixel data element facts from the bytes just before its value (the tag and the 4-byte
/// value length end every element header, explicit or implicit VR).
struct PixelDataHeader {
    bool found = false;
    uint32_t valueLength = 0;  ///< 0xFFFFFFFF: encapsulated (undefined length)
};

PixelDataHeader peekPixelData(const std::string& path, uint64_t valuePos, bool bigEndian) {
    PixelDataHeader h;
    if (valuePos < 8) return h;
    std::ifstream in(path, std::ios::binary);
    const uint64_t start = valuePos >= 12 ? valuePos - 12 : valuePos - 8;
    uint8_t b[12] = {};
    in.seekg(std::streamoff(start));
    if (!in.read(reinterpret_cast<char*>(b), std::streamsize(valuePos - start))) return h;
    const uint8_t* end = b + (valuePos - start);  // one past the VL
    const uint8_t le[4] = {0xE0, 0x7F, 0x10, 0x00};
    const uint8_t be[4] = {0x7F, 0xE0, 0x00, 0x10};
    const uint8_t* tag = bigEndian ? be : le;
    // explicit VR: tag VR VR 0 0 VL; implicit VR: tag VL
    const bool explicitVr = valuePos - start == 12 && std::memcmp(end - 12, tag, 4) == 0;
    const bool implicitVr = std::memcmp(end - 8, tag, 4) == 0;
    if (!explicitVr && !implicitVr) return h;
    h.found = true;
    const uint8_t* vl = end - 4;
    h.valueLength = bigEndian ? (uint32_t(vl[0]) << 24 | uint32_t(vl[1]) << 16 |
                                 uint32_t(vl[2]) << 8 | uint32_t(vl[3]))
                              : (uint32_t(vl[3]) << 24 | uint32_t(vl[2]) << 16 |
                                 uint32_t(vl[1]) << 8 | uint32_t(vl[0]));
    return h;
}

/// Bytes of pixel data the header promises.
uint64_t expectedPixelBytes(const DicomFileHeader& h, int samplesPerPixel) {
    const uint64_t n = uint64_t(h.rows) * uint64_t(h.columns) * uint64_t(h.frames) *
                       uint64_t(std::max(samplesPerPixel, 1));
    return h.bitsAllocated == 1 ? (n + 7) / 8 : n * uint64_t(h.bitsAllocated / 8);
}

/// Bad when the file cannot hold the image its header describes: native pixels take their
/// bytes (at most 1032 times the file when deflated, deflate's largest ratio), and every
/// encapsulated frame at least one 8-byte fragment item. Checked before the per-frame tables
/// and decode buffers that NumberOfFrames and Rows x Columns size are allocated.
void checkImageFitsFile(const DicomFileHeader& h) {
    if (h.encapsulated) {
        if (uint64_t(h.frames) * 8 > h.fileSize)
            problem(FileKind::Bad, str("NumberOfFrames ", h.frames, " cannot fit in ", h.fileSize,
                                       " bytes of encapsulated pixel data"));
        // Compressed frames have no size bound but memory: one decoded frame must fit.
        const uint64_t frame =
            uint64_t(h.rows) * uint64_t(h.columns) * uint64_t(h.bitsAllocated / 8);
        if (frame > uint64_t(physicalMemoryBytes()) / 4)
            problem(FileKind::Bad, str(h.columns, " x ", h.rows, " voxels of ", h.bitsAllocated,
                                       " bits take ", frame,
                                       " bytes a frame, more than a quarter "
                                       "of this machine's memory"));
        return;
    }
    const uint64_t capacity = h.deflated ? h.fileSize * 1032 : h.fileSize;
    const uint64_t needed = expectedPixelBytes(h, 1);
    if (needed > capacity)
        problem(FileKind::Bad,
                str(h.columns, " x ", h.rows, " x ", h.frames, " voxels of ", h.bitsAllocated,
                    " bits need ", needed, " bytes, but the file holds ", h.fileSize,
                    h.deflated ? " deflated" : ""));
}

// --- the tags that tell the volumes of a series apart (DicomDetail.h VolumeTag) -----------------

const gdcm::DataElement* findPrivate(const gdcm::DataSet& ds, uint16_t g, uint16_t e,
                                     const char* creator) {
    const gdcm::PrivateTag t(g, e, creator);
    if (!ds.FindDataElement(t)) return nullptr;
    const gdcm::DataElement& de = ds.GetDataElement(t);
    return de.IsEmpty() ? nullptr : &de;
}

/// Volume tag values longer than this count as absent: real ones are short (a number, a
/// direction, CONTROL), and every frame keeps a copy of its values.
constexpr size_t VOLUME_TAG_MAX_BYTES = 64;
constexpr size_t VOLUME_TAG_MAX_VALUES = 16;

std::string volumeTagText(const gdcm::DataElement* de) {
    std::string v = valueText(de);
    return v.size() <= VOLUME_TAG_MAX_BYTES ? v : "";
}

/// A binary element of T values (FD, UL, US) as text, joined by '\\'; "" when absent, not a
/// whole number of values or more than VOLUME_TAG_MAX_VALUES.
template <typename T>
std::string binaryText(const gdcm::DataElement* de) {
    if (!de || !de->GetByteValue()) return "";
    const gdcm::ByteValue* bv = de->GetByteValue();
    const size_t n = bv->GetLength() / sizeof(T);
    if (n == 0 || bv->GetLength() % sizeof(T) != 0 || n > VOLUME_TAG_MAX_VALUES) return "";
    std::string out;
    for (size_t i = 0; i < n; ++i) {
        T v;
        std::memcpy(&v, bv->GetPointer() + i * sizeof(T), sizeof(T));
        char buf[32];
        if constexpr (std::is_floating_point_v<T>)
            std::snprintf(buf, sizeof buf, "%.10g", double(v));
        else
            std::snprintf(buf, sizeof buf, "%llu", static_cast<unsigned long long>(v));
        out += (i ? "\\" : "") + std::string(buf);
    }
    return out;
}

/// GE's b-value: the first value of (0043,1039), which may carry 10^9 as a flag.
std::string geBValue(const gdcm::DataSet& ds) {
    const std::string first =
        splitValues(volumeTagText(findPrivate(ds, 0x0043, 0x39, "GEMS_PARM_01")))[0];
    double b = 0;
    if (!parseDouble(first, b)) return first;
    return std::to_string(int64_t(std::fmod(b, 1e9)));
}

/// The volume tags of a classic image (and the fallback for every frame of an enhanced one).
void readVolumeTags(const gdcm::DataSet& ds, FrameInfo& fi) {
    auto& t = fi.volumeTags;
    t[size_t(VolumeTag::TemporalPosition)] = volumeTagText(findElement(ds, 0x0020, 0x0100));
    t[size_t(VolumeTag::AcquisitionNumber)] = volumeTagText(findElement(ds, 0x0020, 0x0012));
    t[size_t(VolumeTag::Echo)] = volumeTagText(findElement(ds, 0x0018, 0x0086));
    std::string& b = t[size_t(VolumeTag::BValue)];
    b = binaryText<double>(findElement(ds, 0x0018, 0x9087));
    if (b.empty()) b = volumeTagText(findPrivate(ds, 0x0019, 0x0C, "SIEMENS MR HEADER"));
    if (b.empty()) b = geBValue(ds);
    std::string& g = t[size_t(VolumeTag::GradientDirection)];
    g = binaryText<double>(findElement(ds, 0x0018, 0x9089));
    if (g.empty()) g = binaryText<double>(findPrivate(ds, 0x0019, 0x0E, "SIEMENS MR HEADER"));
    t[size_t(VolumeTag::PhilipsPhase)] =
        volumeTagText(findPrivate(ds, 0x2001, 0x08, "Philips Imaging DD 001"));
    t[size_t(VolumeTag::PhilipsLabel)] =
        volumeTagText(findPrivate(ds, 0x2005, 0x29, "Philips MR Imaging DD 005"));
    t[size_t(VolumeTag::StackId)] = volumeTagText(findElement(ds, 0x0020, 0x9056));
}

void setIfGiven(std::string& tag, std::string value) {
    if (!value.empty()) tag = std::move(value);
}

/// The volume tags an enhanced frame's functional group items give (own before shared).
template <typename Macro>
void readFrameVolumeTags(const Macro& macro,
                         std::vector<gdcm::SmartPointer<gdcm::SequenceOfItems>>& keep,
                         FrameInfo& fi) {
    auto& t = fi.volumeTags;
    for (const gdcm::DataSet* m : macro(0x0020, 0x9111))  // FrameContentSequence
        if (m) {
            setIfGiven(t[size_t(VolumeTag::TemporalPosition)],
                       binaryText<uint32_t>(findElement(*m, 0x0020, 0x9128)));
            setIfGiven(t[size_t(VolumeTag::AcquisitionNumber)],
                       binaryText<uint16_t>(findElement(*m, 0x0020, 0x9156)));
            setIfGiven(t[size_t(VolumeTag::StackId)],
                       volumeTagText(findElement(*m, 0x0020, 0x9056)));
            const std::string index = binaryText<uint32_t>(findElement(*m, 0x0020, 0x9157));
            if (!index.empty()) fi.dimensionIndex = splitValues(index);
            break;
        }
    for (const gdcm::DataSet* m : macro(0x0018, 0x9114))  // MREchoSequence
        if (m) {
            setIfGiven(t[size_t(VolumeTag::Echo)],
                       binaryText<double>(findElement(*m, 0x0018, 0x9082)));
            break;
        }
    for (const gdcm::DataSet* m : macro(0x0018, 0x9117))  // MRDiffusionSequence
        if (m) {
            setIfGiven(t[size_t(VolumeTag::BValue)],
                       binaryText<double>(findElement(*m, 0x0018, 0x9087)));
            if (const gdcm::DataSet* d = firstItem(m, 0x0018, 0x9076, keep))  // gradient direction
                setIfGiven(t[size_t(VolumeTag::GradientDirection)],
                           binaryText<double>(findElement(*d, 0x0018, 0x9089)));
            break;
        }
}

/// What each DimensionIndexValues entry indexes, from the DimensionIndexSequence.
std::vector<std::string> dimensionPointers(
    const gdcm::DataSet& ds, std::vector<gdcm::SmartPointer<gdcm::SequenceOfItems>>& keep) {
    std::vector<std::string> out;
    for (const gdcm::DataSet* item : items(ds, 0x0020, 0x9222, keep)) {
        const gdcm::DataElement* de = findElement(*item, 0x0020, 0x9165);
        uint16_t ge[2] = {0, 0};
        if (de && de->GetByteValue() && de->GetByteValue()->GetLength() == 4) {
            std::memcpy(ge, de->GetByteValue()->GetPointer(), 4);
            out.push_back(tagName(ge[0], ge[1]));
        } else {
            out.emplace_back();
        }
    }
    return out;
}

/// Fills the per-frame facts of @p h from the data set: enhanced functional groups first,
/// then the top level (and GridFrameOffsetVector for RT Dose).
void readFrames(DicomFileHeader& h, const gdcm::DataSet& ds) {
    std::vector<gdcm::SmartPointer<gdcm::SequenceOfItems>> keep;
    const gdcm::DataSet* shared = firstItem(&ds, 0x5200, 0x9229, keep);
    const std::vector<const gdcm::DataSet*> perFrame = items(ds, 0x5200, 0x9230, keep);
    const bool enhanced = shared || !perFrame.empty();
    if (!perFrame.empty() && int64_t(perFrame.size()) != h.frames)
        problem(FileKind::Bad, str("PerFrameFunctionalGroupsSequence has ", perFrame.size(),
                                   " items for ", h.frames, " frames"));

    // Top-level values (classic images, and the fallback for enhanced ones).
    FrameInfo top;
    top.positionMm = decimals<3>(ds, 0x0020, 0x0032, "ImagePositionPatient");
    top.orientation = decimals<6>(ds, 0x0020, 0x0037, "ImageOrientationPatient");
    top.pixelSpacingMm = decimals<2>(ds, 0x0028, 0x0030, "PixelSpacing");
    if (auto s = decimal(ds, 0x0028, 0x1053, "RescaleSlope")) top.slope = *s;
    if (auto i = decimal(ds, 0x0028, 0x1052, "RescaleIntercept")) top.intercept = *i;
    if (h.sopClassUid == RTDOSE_STORAGE && !findElement(ds, 0x0028, 0x1053))
        if (auto s = decimal(ds, 0x3004, 0x000E, "DoseGridScaling")) top.slope = *s;
    top.windowCenter = text(ds, 0x0028, 0x1050);
    top.windowWidth = text(ds, 0x0028, 0x1051);
    readVolumeTags(ds, top);
    h.rescaleType = text(ds, 0x0028, 0x1054);

    h.frameInfo.assign(size_t(h.frames), top);
    if (enhanced) {
        h.dimensionPointers = dimensionPointers(ds, keep);
        bool allPositions = true;
        for (int64_t f = 0; f < h.frames; ++f) {
            const gdcm::DataSet* own = perFrame.empty() ? nullptr : perFrame[size_t(f)];
            FrameInfo& fi = h.frameInfo[size_t(f)];
            // The functional group macro item of this frame (own first, then shared).
            auto macro = [&](uint16_t g, uint16_t e) -> std::array<const gdcm::DataSet*, 2> {
                return {firstItem(own, g, e, keep), firstItem(shared, g, e, keep)};
            };
            try {
                readFrameVolumeTags(macro, keep, fi);
            } catch (const HeaderProblem&) {
                // A damaged sequence among these leaves the frame the data set's volume tags:
                // they only tell volumes apart, the image is readable without them.
            }
            bool framePosition = false;
            for (const gdcm::DataSet* m : macro(0x0020, 0x9113))  // PlanePositionSequence
                if (m && !framePosition)
                    if (auto p = decimals<3>(*m, 0x0020, 0x0032, "ImagePositionPatient")) {
                        fi.positionMm = p;
                        framePosition = true;
                    }
            allPositions &= framePosition;
            for (const gdcm::DataSet* m : macro(0x0020, 0x9116))  // PlaneOrientationSequence
                if (m)
                    if (auto o = decimals<6>(*m, 0x0020, 0x0037, "ImageOrientationPatient")) {
                        fi.orientation = o;
                        break;
                    }
            for (const gdcm::DataSet* m : macro(0x0028, 0x9110))  // PixelMeasuresSequence
                if (m)
                    if (auto s = decimals<2>(*m, 0x0028, 0x0030, "PixelSpacing")) {
                        fi.pixelSpacingMm = s;
                        if (!h.sliceThicknessMm)
                            h.sliceThicknessMm = decimal(*m, 0x0018, 0x0050, "SliceThickness");
                        if (!h.spacingBetweenSlicesMm)
                            h.spacingBetweenSlicesMm =
                                decimal(*m, 0x0018, 0x0088, "SpacingBetweenSlices");
                        break;
                    }
            for (const gdcm::DataSet* m : macro(0x0028, 0x9145))  // PixelValueTransformation
                if (m && (findElement(*m, 0x0028, 0x1053) || findElement(*m, 0x0028, 0x1052))) {
                    fi.slope = decimal(*m, 0x0028, 0x1053, "RescaleSlope").value_or(1.0);
                    fi.intercept = decimal(*m, 0x0028, 0x1052, "RescaleIntercept").value_or(0.0);
                    if (h.rescaleType.empty()) h.rescaleType = text(*m, 0x0028, 0x1054);
                    break;
                }
            for (const gdcm::DataSet* m : macro(0x0028, 0x9132))  // FrameVOILUTSequence
                if (m && findElement(*m, 0x0028, 0x1050)) {
                    fi.windowCenter = text(*m, 0x0028, 0x1050);
                    fi.windowWidth = text(*m, 0x0028, 0x1051);
                    break;
                }
        }
        h.framePositionsKnown = allPositions || (h.frames == 1 && top.positionMm);
    } else if (h.frames == 1) {
        h.framePositionsKnown = bool(top.positionMm);
    } else if (findElement(ds, 0x3004, 0x000C) && top.positionMm && top.orientation) {
        // RT Dose: GridFrameOffsetVector gives each frame's offset along the normal, relative
        // to ImagePositionPatient when its first value is 0, else as absolute coordinates.
        const auto parts = splitValues(text(ds, 0x3004, 0x000C));
        if (int64_t(parts.size()) != h.frames)
            problem(FileKind::Bad, str("GridFrameOffsetVector (3004,000C) has ", parts.size(),
                                       " values for ", h.frames, " frames"));
        const auto& o = *top.orientation;
        const Vec3 n{o[1] * o[5] - o[2] * o[4], o[2] * o[3] - o[0] * o[5],
                     o[0] * o[4] - o[1] * o[3]};
        const Vec3 p0 = *top.positionMm;
        std::vector<double> off(parts.size());
        for (size_t i = 0; i < parts.size(); ++i)
            if (!parseDouble(parts[i], off[i]))
                problem(FileKind::Bad, str("GridFrameOffsetVector (3004,000C) value '", parts[i],
                                           "' is not a number"));
        const double base = off[0] == 0.0 ? 0.0 : p0[0] * n[0] + p0[1] * n[1] + p0[2] * n[2];
        for (int64_t f = 0; f < h.frames; ++f) {
            const double d = off[size_t(f)] - base;
            h.frameInfo[size_t(f)].positionMm =
                Vec3{p0[0] + d * n[0], p0[1] + d * n[1], p0[2] + d * n[2]};
        }
        h.framePositionsKnown = true;
    }
}

void readImageHeader(DicomFileHeader& h, const gdcm::DataSet& ds, int& samplesPerPixel) {
    if (h.sopClassUid == SEG_STORAGE || h.modality == "SEG")
        problem(FileKind::Unsupported,
                "segmentation (SEG) object: not a scalar image volume (convert the series it "
                "segments, or a label map)");
    if (findElement(ds, 0x7FE0, 0x0008) || findElement(ds, 0x7FE0, 0x0009))
        problem(FileKind::Unsupported, "float pixel data (7FE0,0008/0009) is not supported");

    samplesPerPixel = int(binary16(ds, 0x0028, 0x0002, false).value_or(1));
    h.photometric = text(ds, 0x0028, 0x0004);
    if (h.photometric == "PALETTE COLOR")
        problem(FileKind::Unsupported,
                "palette colour image (PhotometricInterpretation "
                "PALETTE COLOR): volcast reads greyscale volumes only");
    if (samplesPerPixel != 1 || (!h.photometric.empty() && h.photometric != "MONOCHROME1" &&
                                 h.photometric != "MONOCHROME2"))
        problem(FileKind::Unsupported,
                str("colour image (PhotometricInterpretation ",
                    h.photometric.empty() ? "unset" : h.photometric, ", ", samplesPerPixel,
                    " samples per pixel): volcast reads greyscale volumes only"));
    h.monochrome1 = h.photometric == "MONOCHROME1";
    if (findElement(ds, 0x0028, 0x3000))
        problem(FileKind::Unsupported,
                "Modality LUT Sequence (0028,3000) is not supported (only linear rescale)");

    h.rows = binary16(ds, 0x0028, 0x0010, false).value_or(0);
    h.columns = binary16(ds, 0x0028, 0x0011, false).value_or(0);
    if (h.rows <= 0 || h.columns <= 0)
        problem(FileKind::Bad, str("Rows x Columns is ", h.rows, " x ", h.columns));
    h.frames = integerString(ds, 0x0028, 0x0008, "NumberOfFrames").value_or(1);
    if (h.frames < 1 || h.frames > (int64_t(1) << 24))
        problem(FileKind::Bad, str("NumberOfFrames (0028,0008) is ", h.frames));

    h.bitsAllocated = int(binary16(ds, 0x0028, 0x0100, false).value_or(0));
    h.bitsStored = int(binary16(ds, 0x0028, 0x0101, false).value_or(h.bitsAllocated));
    h.highBit = int(binary16(ds, 0x0028, 0x0102, false).value_or(h.bitsStored - 1));
    h.pixelRepresentation = int(binary16(ds, 0x0028, 0x0103, false).value_or(0));
    if (h.bitsAllocated == 1)
        problem(FileKind::Unsupported, "1-bit images (BitsAllocated 1) are not supported");
    if (h.bitsAllocated != 8 && h.bitsAllocated != 16 && h.bitsAllocated != 32)
        problem(h.bitsAllocated == 64 ? FileKind::Unsupported : FileKind::Bad,
                str("BitsAllocated ", h.bitsAllocated, " (expected 8, 16 or 32)"));
    if (h.bitsStored < 1 || h.bitsStored > h.bitsAllocated)
        problem(FileKind::Bad,
                str("BitsStored ", h.bitsStored, " does not fit BitsAllocated ", h.bitsAllocated));
    if (h.highBit < h.bitsStored - 1 || h.highBit >= h.bitsAllocated)
        problem(FileKind::Bad, str("HighBit ", h.highBit, " does not fit BitsStored ", h.bitsStored,
                                   " and BitsAllocated ", h.bitsAllocated));
    if (h.pixelRepresentation != 0 && h.pixelRepresentation != 1)
        problem(FileKind::Bad,
                str("PixelRepresentation ", h.pixelRepresentation, " (expected 0 or 1)"));

    checkImageFitsFile(h);

    const bool sgn = h.pixelRepresentation == 1;
    h.paddingValue = binary16(ds, 0x0028, 0x0120, sgn);
    if (h.paddingValue) h.paddingLimit = binary16(ds, 0x0028, 0x0121, sgn);
    h.instanceNumber = integerString(ds, 0x0020, 0x0013, "InstanceNumber");
    h.sliceThicknessMm = decimal(ds, 0x0018, 0x0050, "SliceThickness");
    h.spacingBetweenSlicesMm = decimal(ds, 0x0018, 0x0088, "SpacingBetweenSlices");
    readFrames(h, ds);
    for (const auto& fi : h.frameInfo)
        if (!(fi.slope != 0.0)) problem(FileKind::Bad, "RescaleSlope (0028,1053) is 0");

    if (h.modality == "CT")
        h.units = "HU";
    else if (h.sopClassUid == RTDOSE_STORAGE)
        h.units = text(ds, 0x3004, 0x0002);  // DoseUnits: GY or RELATIVE
    else if (!h.rescaleType.empty() && h.rescaleType != "US")
        h.units = h.rescaleType;
}

/// The CSA image header (0029,xx10 of "SIEMENS CSA HEADER"), read by volcast's bounds-checked
/// reader (converters/dicom/Csa.h): GDCM's CSAHeader asserts on damaged bytes and aborts. None
/// when the file has none; a damaged one is an error, since a mosaic's slice direction comes
/// from it.
std::optional<std::map<std::string, std::vector<std::string>>> csaImageHeader(
    const gdcm::DataSet& ds) {
    const gdcm::PrivateTag tag(0x0029, 0x0010, "SIEMENS CSA HEADER");
    if (!ds.FindDataElement(tag)) return std::nullopt;
    const gdcm::ByteValue* bv = ds.GetDataElement(tag).GetByteValue();
    if (!bv || !bv->GetPointer()) return std::nullopt;
    auto csa = readCsaHeader(bv->GetPointer(), bv->GetLength());
    if (!csa)
        problem(FileKind::Bad,
                "damaged Siemens CSA header (0029,1010): the mosaic's slice direction is unknown");
    return csa;
}

/// A Siemens mosaic becomes a multi-frame image: its tiles are the slices. The stored
/// ImagePositionPatient is the corner of the whole mosaic as if it were one slice, so the
/// first tile's corner is shifted by half the size difference along the rows and columns
/// (as dcm2niix and SPM do); slices follow the normal row x column, flipped when the CSA
/// header's SliceNormalVector points the other way, at SpacingBetweenSlices (else
/// SliceThickness): a single file has no second position to measure it from.
void unpackMosaic(DicomFileHeader& h, const gdcm::DataSet& ds) {
    bool mosaic = false;
    for (const auto& v : splitValues(text(ds, 0x0008, 0x0008))) mosaic = mosaic || v == "MOSAIC";
    if (!mosaic) return;
    std::optional<int64_t> tiles;
    if (text(ds, 0x0019, 0x0010) == "SIEMENS MR HEADER")
        tiles = binary16(ds, 0x0019, 0x100A, false);  // NumberOfImagesInMosaic
    std::optional<Vec3> csaNormal;
    if (const auto csa = csaImageHeader(ds)) {
        auto values = [&](const char* name) {
            std::vector<double> out;
            const auto it = csa->find(name);
            if (it == csa->end()) return out;
            for (const auto& item : it->second) {
                double d = 0;
                if (parseDouble(item, d)) out.push_back(d);
            }
            return out;
        };
        if (!tiles)  // a US in the CSA header: anything outside 1..65535 is not a count
            if (const auto n = values("NumberOfImagesInMosaic"); !n.empty() && n[0] >= 1 && n[0] <= 65535)
                tiles = int64_t(n[0]);
        if (const auto v = values("SliceNormalVector"); v.size() == 3) csaNormal = Vec3{v[0], v[1], v[2]};
    }
    if (!tiles || *tiles < 1)
        problem(FileKind::Bad, "Siemens mosaic without NumberOfImagesInMosaic (0019,100A or the CSA header)");
    if (h.frames != 1) problem(FileKind::Bad, str("a mosaic with NumberOfFrames ", h.frames));
    const auto grid = int64_t(std::ceil(std::sqrt(double(*tiles))));
    if (h.rows % grid != 0 || h.columns % grid != 0)
        problem(FileKind::Bad, str("mosaic of ", h.columns, " x ", h.rows, " does not divide into ", grid,
                                   " x ", grid, " tiles for ", *tiles, " images"));
    const FrameInfo top = h.frameInfo.at(0);
    if (!top.positionMm || !top.orientation || !top.pixelSpacingMm)
        problem(FileKind::Bad, "mosaic without ImagePositionPatient, ImageOrientationPatient or PixelSpacing");
    const double spacing = h.spacingBetweenSlicesMm.value_or(h.sliceThicknessMm.value_or(0.0));
    if (!(spacing > 0)) problem(FileKind::Bad, "mosaic without SpacingBetweenSlices or SliceThickness");
    h.mosaicGrid = grid;
    h.mosaicRows = h.rows, h.mosaicColumns = h.columns;
    h.rows /= grid, h.columns /= grid;
    h.frames = *tiles;
    const auto& o = *top.orientation;
    const Vec3 r{o[0], o[1], o[2]}, c{o[3], o[4], o[5]};
    Vec3 n{r[1] * c[2] - r[2] * c[1], r[2] * c[0] - r[0] * c[2], r[0] * c[1] - r[1] * c[0]};
    if (csaNormal && n[0] * (*csaNormal)[0] + n[1] * (*csaNormal)[1] + n[2] * (*csaNormal)[2] < 0)
        n = {-n[0], -n[1], -n[2]};
    // PixelSpacing is row spacing (between rows, along c) \ column spacing (along r).
    const double alongR = (*top.pixelSpacingMm)[1] * double(h.mosaicColumns - h.columns) / 2;
    const double alongC = (*top.pixelSpacingMm)[0] * double(h.mosaicRows - h.rows) / 2;
    const Vec3& p = *top.positionMm;
    const Vec3 corner{p[0] + alongR * r[0] + alongC * c[0], p[1] + alongR * r[1] + alongC * c[1],
                      p[2] + alongR * r[2] + alongC * c[2]};
    h.frameInfo.assign(size_t(h.frames), top);
    for (int64_t k = 0; k < h.frames; ++k) {
        const double d = spacing * double(k);
        h.frameInfo[size_t(k)].positionMm = Vec3{corner[0] + d * n[0], corner[1] + d * n[1], corner[2] + d * n[2]};
    }
    h.framePositionsKnown = true;
}

}  // namespace

// --- public (private-module) functions ---------------------------------------------------------

int64_t DicomFileHeader::storedMin() const {
    return pixelRepresentation == 1 ? -(int64_t(1) << (bitsStored - 1)) : 0;
}
int64_t DicomFileHeader::storedMax() const {
    return pixelRepresentation == 1 ? (int64_t(1) << (bitsStored - 1)) - 1
                                    : (int64_t(1) << bitsStored) - 1;
}

void installGdcmTrace() {
    static std::once_flag once;
    std::call_once(once, [] {
        // Leaked on purpose: GDCM may write from static destructors after ours have run.
        static auto* buf = new TraceBuf;
        static auto* stream = new std::ostream(buf);
        gdcm::Trace::SetStream(*stream);
        gdcm::Trace::SetDebugStream(*stream);
        gdcm::Trace::SetWarningStream(*stream);
        gdcm::Trace::SetErrorStream(*stream);
        gdcm::Trace::DebugOff();
        gdcm::Trace::WarningOn();
        gdcm::Trace::ErrorOn();
    });
}

std::string transferSyntaxName(const std::string& uid) {
    gdcm::UIDs u;
    if (!uid.empty() && u.SetFromUID(uid.c_str()) && u.GetName()) return u.GetName();
    return "";
}

namespace {

/// Whether @p path can be sized and opened; otherwise @p h says why (kind Bad).
bool fileReadable(const std::string& path, DicomFileHeader& h) {
    std::error_code ec;
    h.fileSize = fs::file_size(path, ec);
    if (ec) {
        h.kind = FileKind::Bad;
        h.reason = str("cannot read (", ec.message(), ")");
        return false;
    }
    std::ifstream probe(path, std::ios::binary);
    if (!probe) {
        h.kind = FileKind::Bad;
        h.reason = str("cannot open (", std::strerror(errno), ")");
        return false;
    }
    return true;
}

/// What GDCM made of a file read up to its pixel data.
struct ParseResult {
    bool aborted = false;       ///< GDCM stopped on an internal assertion
    bool ok = false;            ///< GDCM read the header
    std::string exceptionText;  ///< GDCM's last message when it threw ("" otherwise)
};

ParseResult readUpToPixelData(gdcm::Reader& reader) {
    ParseResult r;
    try {
        const std::set<gdcm::Tag> skip{gdcm::Tag(0x7FE0, 0x0010)};
        if (!abortGuarded([&] { r.ok = reader.ReadUpToTag(gdcm::Tag(0x7FE0, 0x0010), skip); }))
            r.aborted = true;
    } catch (const std::exception& e) {
        r.exceptionText = splitTrace(e.what()).empty() ? e.what() : splitTrace(e.what()).back();
    }
    return r;
}

/// Whether @p ds has a SOPClassUID, Modality, SeriesInstanceUID or Rows.
bool recognisable(const gdcm::DataSet& ds) {
    return findElement(ds, 0x0008, 0x0016) || findElement(ds, 0x0008, 0x0060) ||
           findElement(ds, 0x0020, 0x000E) || findElement(ds, 0x0028, 0x0010);
}

/// Classifies a file GDCM did not read as a recognisable data set: NotDicom when neither its
/// preamble nor its name claims DICOM, else Bad with GDCM's reason.
void classifyUnreadable(DicomFileHeader& h, const ParseResult& parsed, const gdcm::DataSet& ds,
                        bool preamble, bool dicomName, const GdcmScope& scope) {
    if (!preamble && !dicomName && (!parsed.ok || !recognisable(ds))) {
        h.kind = FileKind::NotDicom;
        return;
    }
    h.kind = FileKind::Bad;
    std::string why = parsed.exceptionText;
    if (why.empty()) why = scope.joined();
    h.reason = str("not readable as DICOM: ",
                   preamble ? "the File Meta Information or the data set is broken"
                            : "no DICM preamble, and GDCM cannot parse it as a bare data set",
                   why.empty() ? "" : str(" (GDCM: ", why, ")"));
}

/// The transfer syntax, SOP class, modality, series and equipment.
void readIdentification(DicomFileHeader& h, const gdcm::Reader& reader) {
    const gdcm::TransferSyntax ts = reader.GetFile().GetHeader().GetDataSetTransferSyntax();
    h.transferSyntaxUid = ts.GetString() ? ts.GetString() : "";
    h.encapsulated = ts.IsEncapsulated();
    h.bigEndian = ts.GetSwapCode() == gdcm::SwapCode::BigEndian;
    h.deflated = ts == gdcm::TransferSyntax::DeflatedExplicitVRLittleEndian;

    const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
    h.sopClassUid = text(ds, 0x0008, 0x0016);
    if (h.sopClassUid.empty()) h.sopClassUid = text(reader.GetFile().GetHeader(), 0x0002, 0x0002);
    h.modality = text(ds, 0x0008, 0x0060);
    h.seriesUid = text(ds, 0x0020, 0x000E);
    h.seriesNumber = text(ds, 0x0020, 0x0011);
    h.seriesDescription = text(ds, 0x0008, 0x103E);
    h.manufacturer = text(ds, 0x0008, 0x0070);
    h.manufacturerModel = text(ds, 0x0008, 0x1090);
}

/// The pixel data of a deflated file: offsets are in the inflated stream, so the whole file
/// is read and looked at. valueLength 0xFFFFFFFF when unknown.
PixelDataHeader inflatedPixelData(const std::string& path) {
    PixelDataHeader out{false, 0xFFFFFFFF};
    gdcm::Reader full;
    full.SetFileName(path.c_str());
    bool fullOk = false;
    if (!abortGuarded([&] { fullOk = full.Read(); })) problem(FileKind::Bad, GDCM_ABORTED);
    if (fullOk && full.GetFile().GetDataSet().FindDataElement(gdcm::Tag(0x7FE0, 0x10))) {
        const auto& pd = full.GetFile().GetDataSet().GetDataElement(gdcm::Tag(0x7FE0, 0x10));
        out.found = !pd.IsEmpty();
        if (pd.GetByteValue()) out.valueLength = pd.GetByteValue()->GetLength();
    }
    return out;
}

/// The pixel data element whose value starts at @p pos, where GDCM stopped (npos when the file
/// has none); Bad when the file ends before the value does. valueLength 0xFFFFFFFF when
/// unknown.
PixelDataHeader pixelDataAt(const DicomFileHeader& h, size_t pos) {
    if (pos == size_t(-1) || pos > h.fileSize) return PixelDataHeader{false, 0xFFFFFFFF};
    const PixelDataHeader pd = peekPixelData(h.path, pos, h.bigEndian);
    if (pd.found && pd.valueLength != 0xFFFFFFFF) {
        const uint64_t available = h.fileSize - pos;
        if (available < pd.valueLength)
            problem(FileKind::Bad, str("pixel data truncated: the file holds ", available, " of ",
                                       pd.valueLength, " bytes"));
    }
    return pd;
}

/// Throws why a data set without pixel data is not an image.
[[noreturn]] void noPixelData(const DicomFileHeader& h, const gdcm::DataSet& ds) {
    // An image header without pixels is stripped on purpose or cut short at an element
    // boundary: a bad slice of its series (never dropped silently), unlike SR or
    // RTSTRUCT objects.
    if (findElement(ds, 0x0028, 0x0010) && findElement(ds, 0x0028, 0x0100))
        problem(FileKind::Bad,
                "image attributes but no PixelData (a header-only file, "
                "or truncated before the pixel data)");
    const std::string what =
        !h.modality.empty() ? h.modality + " object" : sopClassName(h.sopClassUid);
    problem(FileKind::NonImage, str(what.empty() ? "DICOM object" : what, " without PixelData"));
}

/// Bad when native (not encapsulated) pixel data of a known length is shorter than the
/// header promises.
void checkPixelDataLength(const DicomFileHeader& h, uint32_t valueLength, int samplesPerPixel) {
    if (valueLength == 0xFFFFFFFF || h.encapsulated) return;
    const uint64_t expected = expectedPixelBytes(h, samplesPerPixel);
    if (valueLength < expected)
        problem(FileKind::Bad, str("pixel data too short: ", valueLength, " bytes for ", h.columns,
                                   " x ", h.rows, " x ", h.frames, " voxels of ", h.bitsAllocated,
                                   " bits (", expected, " bytes)"));
}

/// Bad when RLE pixel data would not decode to exactly the frames the header describes: GDCM's
/// RLE codec trusts the frame headers (see Rle.h), so it sees only frames that do.
void checkRle(const DicomFileHeader& h, size_t pixelPos) {
    if (h.transferSyntaxUid != RLE_LOSSLESS) return;
    const RleLayout layout{uint32_t(h.bitsAllocated / 8), uint64_t(h.rows) * uint64_t(h.columns)};
    if (const auto p = rlePixelDataProblem(h.path, pixelPos, h.fileSize, h.frames, layout))
        problem(FileKind::Bad, *p);
}

/// Bad when a JPEG, JPEG-LS or JPEG 2000 frame declares another size, more components or more
/// bits than the header: GDCM sizes its buffers from the header and writes what the codec
/// decodes (see Codestream.h). Each fragment that starts a codestream is checked.
void checkCodestreams(const DicomFileHeader& h, size_t pixelPos) {
    if (!h.encapsulated || !isJpegFamily(h.transferSyntaxUid)) return;
    const FrameShape shape{h.columns, h.rows, 1, h.bitsAllocated};
    auto frame = [&](int64_t item, const ByteBuffer& bytes) -> std::optional<std::string> {
        if (item == 0) return std::nullopt;  // the basic offset table
        auto p = codestreamProblem(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(),
                                   h.transferSyntaxUid, shape);
        if (p) p = str("pixel data fragment ", item, ": ", *p);
        return p;
    };
    int64_t items = 0;
    constexpr size_t HEADER_BYTES = 65536;  // where a frame's codestream declares its size
    if (const auto p =
            visitFragments(h.path, pixelPos, h.fileSize, INT64_MAX, HEADER_BYTES, frame, items))
        problem(FileKind::Bad, *p);
}

/// Interprets a header GDCM has read; throws HeaderProblem when it is not a readable image.
void interpretHeader(DicomFileHeader& h, const gdcm::Reader& reader) {
    readIdentification(h, reader);
    // Where the pixel data value starts: GDCM stops there (npos when the file has none).
    const size_t pixelPos = reader.GetStreamCurrentPosition();
    const PixelDataHeader pd = h.deflated ? inflatedPixelData(h.path) : pixelDataAt(h, pixelPos);
    const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
    if (!pd.found) noPixelData(h, ds);
    int samplesPerPixel = 1;
    readImageHeader(h, ds, samplesPerPixel);
    checkPixelDataLength(h, pd.valueLength, samplesPerPixel);
    checkRle(h, pixelPos);
    checkCodestreams(h, pixelPos);
    unpackMosaic(h, ds);
    if (h.seriesUid.empty()) h.seriesUid = "(no SeriesInstanceUID)";
    h.kind = FileKind::Image;
}

}  // namespace

DicomFileHeader readDicomHeader(const std::string& path) {
    DicomFileHeader h;
    h.path = path;
    if (!fileReadable(path, h)) return h;
    const bool preamble = hasDicmPreamble(path);
    const bool dicomName = dicomExtension(path);
    if (!preamble && !plausibleDataSetStart(path)) {
        // GDCM would guess at such a file under every syntax it knows, allocating whatever
        // lengths each guess reads: only a named DICOM file gets a reason.
        h.kind = dicomName ? FileKind::Bad : FileKind::NotDicom;
        if (dicomName)
            h.reason =
                "not readable as DICOM: no DICM preamble, and it does not start like a "
                "data set (group 0000, 0002 or 0008)";
        return h;
    }
    // GDCM allocates what a length declares before reading it: check them all first.
    bool deflated = false;
    if (const auto damaged = dicomdetail::findImpossibleLength(path, h.fileSize, &deflated)) {
        h.kind = FileKind::Bad;
        h.reason = str("damaged: ", dicomdetail::describe(*damaged));
        return h;
    }

    GdcmScope scope(path, gdcmAllocationLimit(h.fileSize, deflated, 0));
    gdcm::Reader reader;
    reader.SetFileName(path.c_str());
    const ParseResult parsed = readUpToPixelData(reader);
    if (parsed.aborted) {
        h.kind = FileKind::Bad;
        h.reason = GDCM_ABORTED;
        return h;
    }
    const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
    if (!parsed.ok || ds.IsEmpty() || !recognisable(ds)) {
        classifyUnreadable(h, parsed, ds, preamble, dicomName, scope);
        return h;
    }

    try {
        interpretHeader(h, reader);
    } catch (const HeaderProblem& p) {
        h.kind = p.kind;
        h.reason = p.reason;
    } catch (const std::exception& e) {
        h.kind = FileKind::Bad;
        h.reason = str("cannot be parsed (", e.what(), ")");
    }
    return h;
}

// --- decoding ------------------------------------------------------------------------------------

namespace {

/// The signedness a JPEG 2000 codestream declares for its first component (SIZ marker), or
/// nullopt when the marker cannot be found.
std::optional<bool> j2kSigned(const char* data, size_t size) {
    const auto* b = reinterpret_cast<const uint8_t*>(data);
    for (size_t i = 0; i + 42 < size && i < 4096; ++i) {
        if (b[i] == 0xFF && b[i + 1] == 0x4F && b[i + 2] == 0xFF && b[i + 3] == 0x51) {
            // SOC, SIZ: Lsiz(2) Rsiz(2) Xsiz..YTOsiz(8x4) Csiz(2), then Ssiz of component 0.
            const uint8_t ssiz = b[i + 4 + 2 + 2 + 32 + 2];
            return (ssiz & 0x80) != 0;
        }
    }
    return std::nullopt;
}

template <typename U>
int64_t convertFrame(const U* src, float* dst, size_t n, const DicomFileHeader& h,
                     const FrameInfo& fi, const OutputMapping& m) {
    const int bs = h.bitsStored;
    const int shift = h.highBit + 1 - bs;
    const uint64_t mask = bs >= 64 ? ~uint64_t(0) : (uint64_t(1) << bs) - 1;
    const bool sgn = h.pixelRepresentation == 1;
    const int64_t signBit = int64_t(1) << (bs - 1);
    const int64_t wrap = int64_t(1) << bs;
    const int64_t flip = h.storedMin() + h.storedMax();  // MONOCHROME1: min + max - v
    int64_t padLo = 1, padHi = 0;                        // empty unless the file has padding
    if (h.paddingValue) {
        padLo = std::min(*h.paddingValue, h.paddingLimit.value_or(*h.paddingValue));
        padHi = std::max(*h.paddingValue, h.paddingLimit.value_or(*h.paddingValue));
    }
    const float padOut = float(m.paddingValue);
    int64_t clamped = 0;
    for (size_t i = 0; i < n; ++i) {
        int64_t v = int64_t((uint64_t(src[i]) >> shift) & mask);
        if (sgn && (v & signBit)) v -= wrap;
        if (v >= padLo && v <= padHi) {
            dst[i] = padOut;
            continue;
        }
        if (h.monochrome1) v = flip - v;
        double o = fi.slope * double(v) + fi.intercept;
        if (m.clamp) {
            if (o < m.clampMin) {
                o = m.clampMin;
                ++clamped;
            } else if (o > m.clampMax) {
                o = m.clampMax;
                ++clamped;
            }
        }
        dst[i] = float(o);
    }
    return clamped;
}

int64_t convertFrameBytes(const char* frameBytes, float* dst, const DicomFileHeader& h,
                          const FrameInfo& fi, const OutputMapping& m) {
    const size_t n = size_t(h.rows * h.columns);
    switch (h.bitsAllocated) {
        case 8:
            return convertFrame(reinterpret_cast<const uint8_t*>(frameBytes), dst, n, h, fi, m);
        case 16: {
            std::vector<uint16_t> tmp(n);  // GDCM's buffer carries no alignment promise
            std::memcpy(tmp.data(), frameBytes, n * 2);
            return convertFrame(tmp.data(), dst, n, h, fi, m);
        }
        default: {
            std::vector<uint32_t> tmp(n);
            std::memcpy(tmp.data(), frameBytes, n * 4);
            return convertFrame(tmp.data(), dst, n, h, fi, m);
        }
    }
}

/// Whole-file decode with gdcm::ImageReader into @p bytes (all frames).
void decodeWhole(const DicomFileHeader& h, ByteBuffer& bytes) {
    GdcmScope scope(h.path, gdcmAllocationLimit(h.fileSize, h.deflated, expectedPixelBytes(h, 1)));
    const std::string tsName = transferSyntaxName(h.transferSyntaxUid);
    gdcm::ImageReader reader;
    reader.SetFileName(h.path.c_str());
    bool ok = false;
    try {
        if (!abortGuarded([&] { ok = reader.Read(); }))
            fail(ErrorCategory::Input, h.path, ": cannot read the image (", GDCM_ABORTED, ")");
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        fail(ErrorCategory::Input, h.path, ": cannot read the image (GDCM: ",
             splitTrace(e.what()).empty() ? e.what() : splitTrace(e.what()).back(), ")");
    }
    if (!ok) fail(ErrorCategory::Input, h.path, ": GDCM cannot read the image", scope.suffix());
    const gdcm::Image& img = reader.GetImage();
    const int64_t frames = img.GetNumberOfDimensions() > 2 ? img.GetDimension(2) : 1;
    // A mosaic is stored as one image of all its tiles.
    const int64_t columns = h.mosaicGrid ? h.mosaicColumns : h.columns;
    const int64_t rows = h.mosaicGrid ? h.mosaicRows : h.rows;
    const int64_t storedFrames = h.mosaicGrid ? 1 : h.frames;
    if (img.GetDimension(0) != columns || img.GetDimension(1) != rows || frames != storedFrames)
        fail(ErrorCategory::Input, h.path, ": GDCM reads ", img.GetDimension(0), " x ",
             img.GetDimension(1), " x ", frames, " voxels, the header says ", columns, " x ", rows,
             " x ", storedFrames);
    const gdcm::PixelFormat& pf = img.GetPixelFormat();
    if (pf.GetSamplesPerPixel() != 1)
        fail(ErrorCategory::Input, h.path, ": decoded image has ", pf.GetSamplesPerPixel(),
             " samples per pixel (greyscale expected)");
    if (int(pf.GetBitsAllocated()) != h.bitsAllocated)
        fail(ErrorCategory::Input, h.path, ": decoded BitsAllocated ", pf.GetBitsAllocated(),
             " differs from the header's ", h.bitsAllocated);
    const uint64_t expected =
        uint64_t(rows) * uint64_t(columns) * uint64_t(storedFrames) * uint64_t(h.bitsAllocated / 8);
    if (img.GetBufferLength() != expected)
        fail(ErrorCategory::Input, h.path, ": decoded pixel data is ", img.GetBufferLength(),
             " bytes, expected ", expected);
    bytes.resize(expected);
    bool decoded = false;
    try {
        if (!abortGuarded([&] { decoded = img.GetBuffer(bytes.data()); }))
            fail(ErrorCategory::Input, h.path, ": cannot decode the pixel data (", tsName, "; ",
                 GDCM_ABORTED, ")");
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        fail(ErrorCategory::Input, h.path, ": cannot decode the pixel data (", tsName,
             "; GDCM: ", splitTrace(e.what()).empty() ? e.what() : splitTrace(e.what()).back(),
             ")");
    }
    if (!decoded)
        fail(ErrorCategory::Input, h.path, ": cannot decode the pixel data (",
             tsName.empty() ? h.transferSyntaxUid : tsName, ")", scope.suffix());
    // GDCM swaps big-endian OW pixel data as 16-bit words, which leaves the halves of 32-bit
    // values exchanged (measured with GDCM 3.0.21 on rtdose_expb.dcm).
    if (h.bigEndian && h.bitsAllocated == 32 && img.GetDataElement().GetVR() == gdcm::VR::OW)
        for (size_t i = 0; i + 4 <= bytes.size(); i += 4) {
            std::swap(bytes[i], bytes[i + 2]);
            std::swap(bytes[i + 1], bytes[i + 3]);
        }

    // The header is authoritative for signedness (PS3.5 8.2.4); say so when the JPEG 2000
    // stream disagrees, since other readers may show different values.
    const gdcm::TransferSyntax ts = img.GetTransferSyntax();
    if ((ts == gdcm::TransferSyntax::JPEG2000Lossless || ts == gdcm::TransferSyntax::JPEG2000) &&
        img.GetDataElement().GetSequenceOfFragments()) {
        const auto* frags = img.GetDataElement().GetSequenceOfFragments();
        if (frags->GetNumberOfFragments() > 0 && frags->GetFragment(0).GetByteValue()) {
            const gdcm::ByteValue* bv = frags->GetFragment(0).GetByteValue();
            const auto streamSigned = j2kSigned(bv->GetPointer(), bv->GetLength());
            if (streamSigned && *streamSigned != (h.pixelRepresentation == 1))
                logWarning(str(h.path, ": pixel representation mismatch: the JPEG 2000 stream is ",
                               *streamSigned ? "signed" : "unsigned",
                               " but PixelRepresentation is ", h.pixelRepresentation,
                               "; values are read as ",
                               h.pixelRepresentation ? "signed" : "unsigned", " ", h.bitsStored,
                               "-bit per the DICOM header"));
        }
    }
}

/// Frames of a multi-frame file with gdcm::ImageRegionReader, one frame at a time; false
/// when GDCM cannot (the caller then decodes the whole file).
bool decodeRegions(const DicomFileHeader& h, const std::vector<int64_t>& frames,
                   const std::vector<float*>& out, const OutputMapping& mapping, int64_t& clamped) {
    if (h.bigEndian || h.deflated) return false;  // the region reader does not swap or inflate
    if (h.mosaicGrid) return false;                // tiles are regions of one stored frame
    GdcmScope scope(h.path, gdcmAllocationLimit(h.fileSize, h.deflated, expectedPixelBytes(h, 1)));
    try {
        gdcm::ImageRegionReader reader;
        reader.SetFileName(h.path.c_str());
        bool ok = false;
        if (!abortGuarded([&] { ok = reader.ReadInformation(); }) || !ok) return false;
        const size_t frameBytes = size_t(h.rows * h.columns) * size_t(h.bitsAllocated / 8);
        ByteBuffer buf(frameBytes);  // filled by GDCM
        for (size_t i = 0; i < frames.size(); ++i) {
            gdcm::BoxRegion box;
            const auto f = unsigned(frames[i]);
            box.SetDomain(0, unsigned(h.columns - 1), 0, unsigned(h.rows - 1), f, f);
            reader.SetRegion(box);
            if (reader.ComputeBufferLength() != frameBytes) return false;
            if (!abortGuarded([&] { ok = reader.ReadIntoBuffer(buf.data(), buf.size()); }) || !ok)
                return false;
            clamped += convertFrameBytes(buf.data(), out[i], h, h.frameInfo[size_t(f)], mapping);
        }
        return true;
    } catch (const std::exception&) {
        return false;
    }
}

}  // namespace

int64_t decodeFrames(const DicomFileHeader& h, const std::vector<int64_t>& frames,
                     const std::vector<float*>& out, const OutputMapping& mapping) {
    CHECK_EQ(frames.size(), out.size());
    int64_t clamped = 0;
    if (h.frames > 1 && decodeRegions(h, frames, out, mapping, clamped)) return clamped;
    clamped = 0;
    ByteBuffer bytes;  // not cleared: GDCM fills it, and a bogus size costs no pages
    decodeWhole(h, bytes);
    const size_t voxelBytes = size_t(h.bitsAllocated / 8);
    const size_t frameBytes = size_t(h.rows * h.columns) * voxelBytes;
    std::vector<char> tile(h.mosaicGrid ? frameBytes : 0);
    for (size_t i = 0; i < frames.size(); ++i) {
        const auto f = size_t(frames[i]);
        const char* src = bytes.data() + f * frameBytes;
        if (h.mosaicGrid) {
            // Tile f: row f / grid, column f % grid of the stored mosaic.
            const size_t tileRow = f / size_t(h.mosaicGrid), tileColumn = f % size_t(h.mosaicGrid);
            const size_t rowBytes = size_t(h.columns) * voxelBytes;
            for (int64_t y = 0; y < h.rows; ++y) {
                const size_t storedRow = tileRow * size_t(h.rows) + size_t(y);
                std::memcpy(tile.data() + size_t(y) * rowBytes,
                            bytes.data() + (storedRow * size_t(h.mosaicColumns) + tileColumn * size_t(h.columns)) * voxelBytes,
                            rowBytes);
            }
            src = tile.data();
        }
        clamped += convertFrameBytes(src, out[i], h, h.frameInfo[f], mapping);
    }
    return clamped;
}

}  // namespace volcast::dicomdetail

// GDCM's failed assertions reach glibc's __assert_fail, which prints and aborts. volcast's own
// definition (the executable's and libvolcast's symbols come before libc's, so GDCM binds to it)
// jumps back to the guarded call instead, without raising SIGABRT. Aborts that are no assertion
// of a guarded call, glibc's own heap checks among them, still end the process: jumping out of
// them would leave malloc's lock held and hang the next allocation.
extern "C" __attribute__((visibility("default"))) void __assert_fail(
    const char* assertion, const char* file, unsigned int line, const char* function) noexcept {
    if (volcast::dicomdetail::tAbortJump) siglongjmp(*volcast::dicomdetail::tAbortJump, 1);
    std::fprintf(stderr, "%s:%u: %s: Assertion `%s' failed.\n", file, line,
                 function ? function : "?", assertion);
    std::abort();
}
