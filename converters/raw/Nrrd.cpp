// NRRD (.nrrd/.nhdr) headers, after the NRRD0005 format definition (teem.sourceforge.net).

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
#include <map>
#include <sstream>

namespace fs = std::filesystem;

namespace volcast {

namespace {

constexpr size_t MAX_HEADER_LINES = 1000000;

using NrrdHeader = rawdetail::HeaderFields;
using rawdetail::lower;
using rawdetail::trim;
using rawdetail::words;
using Vec3 = std::array<double, 3>;

/// "(x,y,z)" vectors and "none" entries: an empty vector for "none".
std::vector<std::vector<double>> vectors(const NrrdHeader& header, const std::string& field,
                                         const std::string& value) {
    std::vector<std::vector<double>> out;
    size_t i = 0;
    while (true) {
        i = value.find_first_not_of(" \t", i);
        if (i == std::string::npos) break;
        if (value[i] == '(') {
            const size_t close = value.find(')', i);
            if (close == std::string::npos) header.bad(field, value, "a '(' has no matching ')'");
            std::vector<double> v;
            std::istringstream parts(value.substr(i + 1, close - i - 1));
            for (std::string part; std::getline(parts, part, ',');)
                v.push_back(header.number(field, value, trim(part), /*allowNan=*/true));
            if (v.empty()) header.bad(field, value, "an empty vector");
            out.push_back(std::move(v));
            i = close + 1;
        } else {
            const size_t end = value.find_first_of(" \t", i);
            const std::string word = value.substr(i, end == std::string::npos ? end : end - i);
            if (lower(word) != "none")
                header.bad(field, value, str("'", word, "' is neither a (x,y,z) vector nor none"));
            out.emplace_back();
            i = end;
        }
    }
    return out;
}

double norm(const Vec3& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

// Bytes taken by the first @p lines lines of @p file from byte @p from on.
uint64_t lineSkipBytes(const NrrdHeader& header, const std::string& file, uint64_t from,
                       int64_t lines) {
    if (lines == 0) return 0;
    std::ifstream in(file, std::ios::binary);
    if (!in) return 0;  // openRawLayout reports the missing file
    in.seekg(std::streamoff(from));
    uint64_t bytes = 0;
    std::string line;
    for (int64_t i = 0; i < lines; ++i) {
        if (!std::getline(in, line) || in.eof()) {
            header.bad("line skip", std::to_string(lines),
                       str(file, " has only ", i, " lines to skip"));
        }
        bytes += line.size() + 1;
    }
    return bytes;
}

// Header lines with the bytes they take, so that attached data can be found after them.
struct LineReader {
    explicit LineReader(std::istream& input) : in(input) {}

    std::istream& in;
    std::string line;
    uint64_t position = 0;  ///< bytes read so far

    bool next() {
        if (!std::getline(in, line)) return false;
        position += line.size() + (in.eof() ? 0 : 1);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        return true;
    }
};

void checkMagic(LineReader& lines, const std::string& path) {
    const std::string& line = lines.line;
    if (!lines.next() || line.size() != 8 || line.compare(0, 7, "NRRD000") != 0 ||
        !std::isdigit(static_cast<unsigned char>(line[7]))) {
        fail(ErrorCategory::Input, path, ": not a NRRD file (the first line must be the magic "
             "NRRD000N)");
    }
}

/// Reads the fields up to the blank line that ends an attached header (or the end of a
/// detached one) into @p header, and the names that follow "data file: LIST" into
/// @p listedFiles. True when a blank line ended the header.
bool readFields(LineReader& lines, NrrdHeader& header, std::vector<std::string>& listedFiles) {
    const std::string& line = lines.line;
    for (size_t lineNo = 2; lineNo <= MAX_HEADER_LINES && lines.next(); ++lineNo) {
        if (line.empty()) return true;
        if (line[0] == '#') continue;
        const size_t colon = line.find(':');
        if (colon == std::string::npos)
            fail(ErrorCategory::Input, header.path(), ": line ", lineNo, " '", line,
                 "' is not 'field: value'");
        if (colon + 1 < line.size() && line[colon + 1] == '=') continue;  // key:=value
        std::string field = lower(trim(line.substr(0, colon)));
        const std::string value = trim(line.substr(colon + 1));
        if (field == "datafile") field = "data file";
        if (field == "lineskip") field = "line skip";
        if (field == "byteskip") field = "byte skip";
        header.set(field, value);
        if (field == "data file" && !words(value).empty() && words(value)[0] == "LIST") {
            // The rest of the header names the data files, one a line.
            while (lines.next()) {
                if (!trim(line).empty()) listedFiles.push_back(trim(line));
            }
            return false;
        }
    }
    return false;
}

/// The axes of the image: NRRD's dimension, and which of its axes are spatial.
struct NrrdAxes {
    int64_t dimension = 0;
    size_t first = 0;    ///< the first spatial axis: 4-D images drop their leading axis of size 1
    size_t spatial = 0;  ///< 2 or 3
};

/// Checks "dimension" and "sizes" and sets info.dims.
NrrdAxes readDims(const NrrdHeader& header, VolumeInfo& info) {
    const std::string& dimensionText = header.require("dimension");
    const int64_t dimension = header.integer("dimension", dimensionText);
    const std::string& sizesText = header.require("sizes");
    std::vector<int64_t> sizes;
    for (const std::string& w : words(sizesText)) sizes.push_back(header.integer("sizes", w));
    if (int64_t(sizes.size()) != dimension)
        header.bad("sizes", sizesText, str("expected ", dimension, " sizes (the dimension)"));
    if (dimension == 4 && sizes[0] != 1) {
        header.bad("sizes", sizesText,
                   "a 4-D image whose first axis is not of size 1 (vector or multi-channel data) "
                   "is not supported");
    }
    if (dimension < 2 || dimension > 4) {
        header.bad("dimension", dimensionText,
                   "only 3-D images (2-D as one slice, 4-D with a first axis of size 1) are "
                   "supported");
    }
    NrrdAxes axes;
    axes.dimension = dimension;
    axes.first = dimension == 4 ? 1 : 0;
    axes.spatial = size_t(dimension) - axes.first;
    const size_t first = axes.first;
    info.dims = {sizes[first], sizes[first + 1], axes.spatial == 3 ? sizes[first + 2] : 1};
    return axes;
}

void readSpacings(const NrrdHeader& header, const NrrdAxes& axes, VolumeInfo& info) {
    const std::string* v = header.find("spacings");
    if (!v) return;
    const std::vector<std::string> w = words(*v);
    if (int64_t(w.size()) != axes.dimension)
        header.bad("spacings", *v, str("expected ", axes.dimension, " spacings (the dimension)"));
    for (size_t axis = 0; axis < axes.spatial; ++axis) {
        const double s = header.number("spacings", *v, w[axes.first + axis], /*allowNan=*/true);
        if (!std::isnan(s)) info.spacingMm[axis] = std::fabs(s);
    }
}

// One slice: its normal completes the frame ((0, 0, 1) for parallel axes).
Vec3 sliceNormal(const Vec3& a, const Vec3& b) {
    const Vec3 n{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    const double length = norm(n);
    return length > 0 ? Vec3{n[0] / length, n[1] / length, n[2] / length} : Vec3{0, 0, 1};
}

/// "space directions": the spacing (vector lengths) and info.direction (their unit vectors).
void readSpaceDirections(const NrrdHeader& header, const NrrdAxes& axes, VolumeInfo& info) {
    const std::string* v = header.find("space directions");
    if (!v) return;
    const auto dirs = vectors(header, "space directions", *v);
    if (int64_t(dirs.size()) != axes.dimension) {
        header.bad("space directions", *v,
                   str("expected ", axes.dimension, " entries (the dimension)"));
    }
    std::array<Vec3, 3> unit{Vec3{1, 0, 0}, Vec3{0, 1, 0}, Vec3{0, 0, 1}};
    for (size_t axis = 0; axis < axes.spatial; ++axis) {
        const size_t index = axes.first + axis;
        const std::vector<double>& d = dirs[index];
        if (d.empty()) {
            header.bad("space directions", *v,
                       str("axis ", index, " is 'none': a non-spatial axis is not supported"));
        }
        if (d.size() > 3) header.bad("space directions", *v, "vectors of more than 3 numbers");
        Vec3 vec{0, 0, 0};
        for (size_t c = 0; c < d.size(); ++c) vec[c] = d[c];
        const double length = norm(vec);
        if (!(length > 0) || !std::isfinite(length))
            header.bad("space directions", *v, str("axis ", index, " has length 0"));
        info.spacingMm[axis] = length;
        for (size_t c = 0; c < 3; ++c) unit[axis][c] = vec[c] / length;
    }
    if (axes.spatial == 2) unit[2] = sliceNormal(unit[0], unit[1]);
    for (size_t axis = 0; axis < 3; ++axis) {
        for (size_t row = 0; row < 3; ++row) info.direction[row * 3 + axis] = unit[axis][row];
    }
}

void readSpaceOrigin(const NrrdHeader& header, VolumeInfo& info) {
    const std::string* v = header.find("space origin");
    if (!v) return;
    const auto origin = vectors(header, "space origin", *v);
    if (origin.size() != 1 || origin[0].empty() || origin[0].size() > 3)
        header.bad("space origin", *v, "expected one (x,y,z) vector");
    for (size_t c = 0; c < origin[0].size(); ++c) info.originMm[c] = origin[0][c];
}

/// True for big-endian data; "endian" may only be left out for single-byte types.
bool readBigEndian(const NrrdHeader& header, DType dtype, const std::string& typeText) {
    if (const std::string* v = header.find("endian")) {
        const std::string e = lower(*v);
        if (e != "little" && e != "big") header.bad("endian", *v, "expected little or big");
        return e == "big";
    }
    if (dtypeSize(dtype) > 1) {
        fail(ErrorCategory::Input, header.path(), ": field 'endian' is missing (required for type ",
             typeText, ")");
    }
    return false;
}

/// How the data is stored in each data file: its encoding and what precedes it.
struct NrrdEncoding {
    RawCompression compression = RawCompression::None;
    int64_t lineSkip = 0;
    int64_t byteSkip = 0;  ///< -1: the data ends the file
};

NrrdEncoding readEncoding(const NrrdHeader& header) {
    NrrdEncoding out;
    const std::string& encodingText = header.require("encoding");
    const std::string encoding = lower(encodingText);
    if (encoding == "gzip" || encoding == "gz") {
        out.compression = RawCompression::Gzip;
    } else if (encoding != "raw") {
        header.bad("encoding", encodingText,
                   "unsupported encoding (only raw and gzip are supported)");
    }
    if (const std::string* v = header.find("line skip")) {
        out.lineSkip = header.integer("line skip", *v);
        if (out.lineSkip < 0) header.bad("line skip", *v, "must be >= 0");
        if (out.lineSkip > 0 && out.compression != RawCompression::None)
            header.bad("line skip", *v, "line skip with gzip encoding is not supported");
    }
    if (const std::string* v = header.find("byte skip")) {
        out.byteSkip = header.integer("byte skip", *v);
        if (out.byteSkip < -1) header.bad("byte skip", *v, "must be -1 (data at the end) or >= 0");
        if (out.byteSkip == -1 && out.compression != RawCompression::None)
            header.bad("byte skip", *v, "-1 is only valid with raw encoding");
    }
    return out;
}

/// Appends to a layout the segment of each data file, placed by the encoding and the skips.
struct SegmentWriter {
    const NrrdHeader& header;
    const NrrdEncoding& encoding;
    uint64_t planeBytes;
    RawLayout& layout;

    // For gzip, byte skip counts decompressed bytes and the reader finds an attached stream.
    void add(const std::string& file, int64_t planes, uint64_t dataStart) {
        RawSegment segment;
        segment.path = file;
        segment.planes = planes;
        segment.compression = encoding.compression;
        if (encoding.compression != RawCompression::None) {
            segment.offsetBytes = uint64_t(encoding.byteSkip);
        } else if (encoding.byteSkip == -1) {
            std::error_code ec;
            const uint64_t size = fs::file_size(file, ec);
            const uint64_t bytes = uint64_t(planes) * planeBytes;
            segment.offsetBytes = ec || size < bytes ? 0 : size - bytes;  // else: size check fails
        } else {
            segment.offsetBytes = dataStart +
                                  lineSkipBytes(header, file, dataStart, encoding.lineSkip) +
                                  uint64_t(encoding.byteSkip);
        }
        layout.segments.push_back(std::move(segment));
    }
};

// subdim counts the axes in each data file; only one z-plane per file is supported.
void checkSubdim(const NrrdHeader& header, const NrrdAxes& axes, const std::string& dataFile,
                 const std::string& text) {
    const int64_t subdim = header.integer("data file", text);
    const int64_t perSlice = axes.spatial == 3 ? axes.dimension - 1 : axes.dimension;
    if (subdim != perSlice) {
        header.bad(
            "data file", dataFile,
            str("subdim ", subdim, " is not supported (only one slice per file: ", perSlice, ")"));
    }
}

/// "data file: LIST [subdim]": the files named after the header, one slice each.
void addListedFiles(SegmentWriter& segments, const NrrdAxes& axes, const std::string& dataFile,
                    const std::vector<std::string>& listedFiles, int64_t depth) {
    const NrrdHeader& header = segments.header;
    const std::vector<std::string> w = words(dataFile);
    if (w.size() > 2) header.bad("data file", dataFile, "expected LIST [<subdim>]");
    if (w.size() == 2) checkSubdim(header, axes, dataFile, w[1]);
    if (axes.spatial == 2 && w.size() == 1)
        header.bad("data file", dataFile, "a LIST for a 2-D image needs subdim 2");
    if (int64_t(listedFiles.size()) != depth) {
        header.bad("data file", dataFile,
                   str("the list names ", listedFiles.size(), " files but sizes need ", depth));
    }
    for (const std::string& name : listedFiles)
        segments.add(rawdetail::existingDataFile(header.path(), name), 1, 0);
}

/// "data file: <format> <min> <max> <step> [subdim]": numbered files, one slice each.
void addPatternFiles(SegmentWriter& segments, const NrrdAxes& axes, const std::string& dataFile,
                     int64_t depth) {
    const NrrdHeader& header = segments.header;
    const std::vector<std::string> w = words(dataFile);
    if (w.size() > 5)
        header.bad("data file", dataFile, "expected <format> <min> <max> <step> [<subdim>]");
    if (w.size() == 5) checkSubdim(header, axes, dataFile, w[4]);
    if (axes.spatial == 2 && w.size() == 4)
        header.bad("data file", dataFile, "a file pattern for a 2-D image needs subdim 2");
    const int64_t min = header.integer("data file", w[1]);
    const int64_t max = header.integer("data file", w[2]);
    const int64_t step = header.integer("data file", w[3]);
    if (step == 0 || (max - min) / step < 0)
        header.bad("data file", dataFile, "the step must lead from min to max");
    const int64_t files = (max - min) / step + 1;
    if (files != depth) {
        header.bad("data file", dataFile,
                   str("the pattern names ", files, " files but sizes need ", depth));
    }
    for (int64_t i = 0; i < files; ++i) {
        const std::string name = rawdetail::formatSliceName(w[0], min + i * step, header.path());
        segments.add(rawdetail::existingDataFile(header.path(), name), 1, 0);
    }
}

/// The segments of a detached header's "data file": a LIST, a file pattern or one file.
void addDataFiles(SegmentWriter& segments, const NrrdAxes& axes, const std::string& dataFile,
                  const std::vector<std::string>& listedFiles, int64_t depth) {
    const std::vector<std::string> w = words(dataFile);
    if (!w.empty() && w[0] == "LIST") {
        addListedFiles(segments, axes, dataFile, listedFiles, depth);
    } else if (w.size() >= 4 && rawdetail::hasIntegerConversion(w[0])) {
        addPatternFiles(segments, axes, dataFile, depth);
    } else {
        const NrrdHeader& header = segments.header;
        if (dataFile.empty()) header.bad("data file", dataFile, "names no file");
        segments.add(rawdetail::resolveDataFile(header.path(), dataFile), depth, 0);
    }
}

}  // namespace

RawLayout parseNrrd(const std::string& path) {
    std::ifstream in = rawdetail::openHeaderFile(path);
    LineReader lines(in);
    checkMagic(lines, path);
    NrrdHeader header(path, rawdetail::NRRD_STYLE);
    std::vector<std::string> listedFiles;
    const bool blankLine = readFields(lines, header, listedFiles);

    RawLayout layout;
    VolumeInfo& info = layout.info;
    info.source = path;
    info.format = "nrrd";
    const std::string& typeText = header.require("type");
    info.dtype = header.dtype("type", typeText);
    const NrrdAxes axes = readDims(header, info);
    readSpacings(header, axes, info);
    readSpaceDirections(header, axes, info);
    readSpaceOrigin(header, info);
    layout.bigEndian = readBigEndian(header, info.dtype, typeText);
    const NrrdEncoding encoding = readEncoding(header);

    checkedVoxelCount(info.dims, path);
    const uint64_t planeBytes =
        uint64_t(info.dims[0]) * uint64_t(info.dims[1]) * uint64_t(dtypeSize(info.dtype));
    SegmentWriter segments{header, encoding, planeBytes, layout};
    const std::string* dataFile = header.find("data file");
    if (!dataFile) {
        if (!blankLine) {
            fail(ErrorCategory::Input, path, ": no 'data file' field and no blank line ending "
                 "the header before attached data");
        }
        segments.add(path, info.dims[2], lines.position);
        return layout;
    }
    addDataFiles(segments, axes, *dataFile, listedFiles, info.dims[2]);
    return layout;
}

}  // namespace volcast
