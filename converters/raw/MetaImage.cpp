// MetaImage (.mhd/.mha) headers, after the MetaIO documentation and ITK's MetaIO reader.

#include "converters/raw/HeaderFields.h"
#include "converters/raw/RawDetail.h"
#include "converters/raw/RawReader.h"

#include "core/Error.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <map>
#include <sstream>

namespace fs = std::filesystem;

namespace volcast {

namespace {

constexpr size_t MAX_HEADER_LINES = 100000;

using MetaHeader = rawdetail::HeaderFields;
using rawdetail::trim;
using rawdetail::words;

/// A single integer: exactly one word (MetaIO's scalar keys).
int64_t oneInteger(const MetaHeader& header, const std::string& key, const std::string& value) {
    return header.integers(key, value, 1)[0];
}

// Per-file header bytes: HeaderSize > 0 is an absolute offset (MetaIO seeks there from the start
// of each data file), -1 puts the data at the end of the file.
uint64_t dataOffset(const std::string& file, int64_t headerSize, uint64_t dataBytes,
                    uint64_t fallback) {
    if (headerSize > 0) return uint64_t(headerSize);
    if (headerSize == 0) return fallback;
    std::error_code ec;
    const uint64_t size = fs::file_size(file, ec);
    // A missing or short file keeps offset 0 and is reported by openRawLayout's size check.
    return ec || size < dataBytes ? 0 : size - dataBytes;
}

/// Reads the keys up to ElementDataFile, the last key, into @p header and returns its value;
/// @p position becomes the offset of what follows that line (data for LOCAL, else file names
/// or nothing).
std::string readKeys(std::istream& in, MetaHeader& header, uint64_t& position) {
    std::string line;
    for (size_t lineNo = 1; lineNo <= MAX_HEADER_LINES && std::getline(in, line); ++lineNo) {
        position += line.size() + (in.eof() ? 0 : 1);
        if (line.find('\0') != std::string::npos) break;  // binary data: the header has ended
        const size_t eq = line.find('=');
        if (eq == std::string::npos) {
            if (trim(line).empty()) continue;
            fail(ErrorCategory::Input, header.path(), ": line ", lineNo, " '", trim(line),
                 "' is not 'Key = Value'");
        }
        const std::string key = trim(line.substr(0, eq));
        const std::string value = trim(line.substr(eq + 1));
        if (key == "ElementDataFile") return value;
        header.set(key, value);
    }
    fail(ErrorCategory::Input, header.path(),
         ": required key ElementDataFile is missing (it must be the last key of the header)");
}

int64_t readNDims(const MetaHeader& header) {
    const std::string& ndimsText = header.require("NDims");
    const int64_t ndims = oneInteger(header, "NDims", ndimsText);
    if (ndims != 2 && ndims != 3) {
        header.bad("NDims", ndimsText, "only 3-D images (or 2-D, read as one slice) are supported");
    }
    return ndims;
}

/// The voxel type: one channel of binary data.
void readElementType(const MetaHeader& header, VolumeInfo& info) {
    info.dtype = header.dtype("ElementType", header.require("ElementType"));
    if (const std::string* v = header.find("ElementNumberOfChannels")) {
        const int64_t channels = oneInteger(header, "ElementNumberOfChannels", *v);
        if (channels != 1) {
            header.bad("ElementNumberOfChannels", *v,
                       str(channels, " channels are not supported (only single-channel images)"));
        }
    }
    if (const std::string* v = header.find("BinaryData"); v && !header.boolean("BinaryData", *v))
        header.bad("BinaryData", *v, "ASCII element data is not supported");
}

/// Spacing, origin and direction of the @p n index axes.
void readSpaceTransform(const MetaHeader& header, size_t n, VolumeInfo& info) {
    std::string key;
    if (const std::string* v = header.findAny({"ElementSpacing", "ElementSize"}, &key)) {
        const std::vector<double> s = header.numbers(key, *v, n);
        info.spacingMm = {s[0], s[1], n == 3 ? s[2] : 1.0};
    }
    if (const std::string* v = header.findAny({"Offset", "Position", "Origin"}, &key)) {
        const std::vector<double> o = header.numbers(key, *v, n);
        info.originMm = {o[0], o[1], n == 3 ? o[2] : 0.0};
    }
    if (const std::string* v =
            header.findAny({"TransformMatrix", "Rotation", "Orientation"}, &key)) {
        // MetaIO writes the direction of index axis i as the i-th run of NDims numbers (ITK's
        // MetaImageIO: direction axis ii = matrix[ii * NDims + jj]), so each run is a column of
        // VolumeInfo::direction.
        const std::vector<double> m = header.numbers(key, *v, n * n);
        info.direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        for (size_t axis = 0; axis < n; ++axis) {
            for (size_t row = 0; row < n; ++row) info.direction[row * 3 + axis] = m[axis * n + row];
        }
    }
}

/// How the data is stored in each data file.
struct MetaStorage {
    bool bigEndian = false;
    bool compressed = false;
    int64_t headerSize = 0;  ///< see dataOffset
};

MetaStorage readStorage(const MetaHeader& header) {
    MetaStorage out;
    std::string key;
    if (const std::string* v =
            header.findAny({"ElementByteOrderMSB", "BinaryDataByteOrderMSB"}, &key)) {
        out.bigEndian = header.boolean(key, *v);
    }
    if (const std::string* v = header.find("CompressedData"))
        out.compressed = header.boolean("CompressedData", *v);
    if (const std::string* v = header.find("HeaderSize")) {
        out.headerSize = oneInteger(header, "HeaderSize", *v);
        if (out.headerSize < -1)
            header.bad("HeaderSize", *v, "must be -1 (data at the end) or >= 0");
        if (out.compressed && out.headerSize != 0) {
            header.bad("HeaderSize", *v,
                       "a header before compressed data (CompressedData = True) is not supported");
        }
    }
    return out;
}

void readModality(const MetaHeader& header, VolumeInfo& info) {
    if (const std::string* v = header.find("Modality")) {
        if (*v == "MET_MOD_CT") {
            info.modality = "CT";
            info.units = "HU";
        } else if (*v == "MET_MOD_MR") info.modality = "MR";
        else if (*v == "MET_MOD_NM") info.modality = "NM";
        else if (*v == "MET_MOD_US") info.modality = "US";
    }
}

/// Appends to a layout the segment of each data file, placed by HeaderSize.
struct SegmentWriter {
    const MetaHeader& header;
    const MetaStorage& storage;
    uint64_t planeBytes;
    RawLayout& layout;

    void add(const std::string& file, int64_t planes, uint64_t fallbackOffset) {
        RawSegment segment;
        segment.path = file;
        segment.planes = planes;
        segment.compression = storage.compressed ? RawCompression::Zlib : RawCompression::None;
        // Compressed: offsets count decompressed bytes, and the stream starts the file.
        if (!storage.compressed) {
            segment.offsetBytes =
                dataOffset(file, storage.headerSize, uint64_t(planes) * planeBytes, fallbackOffset);
        }
        layout.segments.push_back(std::move(segment));
    }
};

/// "LIST [nD]": the file names follow the header in @p in; each file holds an nD block
/// (MetaIO's default n is NDims - 1).
void addListedFiles(SegmentWriter& segments, std::istream& in, const std::string& dataFile,
                    int64_t ndims, int64_t depth) {
    const MetaHeader& header = segments.header;
    const std::vector<std::string> dataWords = words(dataFile);
    int64_t fileDims = ndims - 1;
    if (dataWords.size() > 1) fileDims = std::atoi(dataWords[1].c_str());
    if (fileDims <= 0 || fileDims > ndims) fileDims = ndims - 1;
    if (fileDims < 2)
        header.bad("ElementDataFile", dataFile, "a LIST of 1-D files is not supported");
    const int64_t planesPerFile = fileDims == 3 ? depth : 1;
    const int64_t files = depth / planesPerFile;
    std::string line;
    for (int64_t i = 0; i < files; ++i) {
        std::string name;
        while (std::getline(in, line) && (name = trim(line)).empty()) {
        }
        if (name.empty()) {
            header.bad("ElementDataFile", dataFile,
                       str("the list names ", i, " files but DimSize needs ", files));
        }
        segments.add(rawdetail::existingDataFile(header.path(), name), planesPerFile, 0);
    }
}

/// "name%03d.raw min max step"; a name with spaces keeps the last three words as numbers.
void addPatternFiles(SegmentWriter& segments, const std::string& dataFile, int64_t depth) {
    const MetaHeader& header = segments.header;
    const std::vector<std::string> dataWords = words(dataFile);
    std::string pattern = dataWords[0];
    std::vector<std::string> numbers(dataWords.begin() + 1, dataWords.end());
    if (dataWords.size() >= 5) {
        for (size_t i = 1; i + 3 < dataWords.size(); ++i) pattern += " " + dataWords[i];
        numbers.assign(dataWords.end() - 3, dataWords.end());
    }
    const int64_t first = oneInteger(header, "ElementDataFile", numbers[0]);
    int64_t step = 1;
    int64_t last = first + depth - 1;
    if (numbers.size() >= 2) last = oneInteger(header, "ElementDataFile", numbers[1]);
    if (numbers.size() >= 3) step = oneInteger(header, "ElementDataFile", numbers[2]);
    if (step <= 0 || last < first)
        header.bad("ElementDataFile", dataFile, "needs min <= max and a step above 0");
    const int64_t files = (last - first) / step + 1;
    if (files != depth) {
        header.bad("ElementDataFile", dataFile,
                   str("the pattern names ", files, " files but DimSize needs ", depth));
    }
    for (int64_t i = 0; i < files; ++i) {
        const std::string name =
            rawdetail::formatSliceName(pattern, first + i * step, header.path());
        segments.add(rawdetail::existingDataFile(header.path(), name), 1, 0);
    }
}

/// The segments ElementDataFile names: LOCAL (after the header at @p position), a LIST, a
/// file pattern or one file.
void addDataFiles(SegmentWriter& segments, std::istream& in, const std::string& dataFile,
                  int64_t ndims, int64_t depth, uint64_t position) {
    const std::string& path = segments.header.path();
    const std::vector<std::string> dataWords = words(dataFile);
    if (dataFile == "LOCAL" || dataFile == "Local" || dataFile == "local") {
        // The data follows the header line; the reader finds a compressed stream there itself.
        segments.add(path, depth, position);
    } else if (!dataWords.empty() && dataWords[0] == "LIST") {
        addListedFiles(segments, in, dataFile, ndims, depth);
    } else if (rawdetail::hasIntegerConversion(dataFile) && dataWords.size() >= 2) {
        addPatternFiles(segments, dataFile, depth);
    } else if (rawdetail::hasIntegerConversion(dataFile)) {
        // A bare pattern: MetaIO numbers the files from 1.
        for (int64_t i = 0; i < depth; ++i) {
            const std::string name = rawdetail::formatSliceName(dataFile, i + 1, path);
            segments.add(rawdetail::existingDataFile(path, name), 1, 0);
        }
    } else {
        if (dataFile.empty()) segments.header.bad("ElementDataFile", dataFile, "names no file");
        segments.add(rawdetail::resolveDataFile(path, dataFile), depth, 0);
    }
}

}  // namespace

RawLayout parseMetaImage(const std::string& path) {
    std::ifstream in = rawdetail::openHeaderFile(path);
    MetaHeader header(path, rawdetail::META_STYLE);
    uint64_t position = 0;
    const std::string dataFile = readKeys(in, header, position);
    const int64_t ndims = readNDims(header);
    const size_t n = size_t(ndims);

    RawLayout layout;
    VolumeInfo& info = layout.info;
    info.source = path;
    info.format = "metaimage";
    const std::vector<int64_t> dimSize = header.integers("DimSize", header.require("DimSize"), n);
    info.dims = {dimSize[0], dimSize[1], n == 3 ? dimSize[2] : 1};
    readElementType(header, info);
    readSpaceTransform(header, n, info);
    const MetaStorage storage = readStorage(header);
    layout.bigEndian = storage.bigEndian;
    readModality(header, info);

    checkedVoxelCount(info.dims, path);
    const uint64_t planeBytes =
        uint64_t(info.dims[0]) * uint64_t(info.dims[1]) * uint64_t(dtypeSize(info.dtype));
    SegmentWriter segments{header, storage, planeBytes, layout};
    addDataFiles(segments, in, dataFile, ndims, info.dims[2], position);
    return layout;
}

}  // namespace volcast
