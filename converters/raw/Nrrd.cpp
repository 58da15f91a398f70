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

}  // namespace

RawLayout parseNrrd(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        std::error_code ec;
        if (!fs::exists(path, ec)) fail(ErrorCategory::Input, path, ": file not found");
        fail(ErrorCategory::Input, path, ": cannot open the file");
    }

    std::string line;
    uint64_t position = 0;
    auto nextLine = [&]() {
        if (!std::getline(in, line)) return false;
        position += line.size() + (in.eof() ? 0 : 1);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        return true;
    };
    if (!nextLine() || line.size() != 8 || line.compare(0, 7, "NRRD000") != 0 ||
        !std::isdigit(static_cast<unsigned char>(line[7]))) {
        fail(ErrorCategory::Input, path, ": not a NRRD file (the first line must be the magic "
             "NRRD000N)");
    }

    // Fields up to the blank line that ends an attached header (or the end of a detached one).
    NrrdHeader header(path, rawdetail::NRRD_STYLE);
    std::vector<std::string> listedFiles;
    bool blankLine = false;
    for (size_t lineNo = 2; lineNo <= MAX_HEADER_LINES && nextLine(); ++lineNo) {
        if (line.empty()) {
            blankLine = true;
            break;
        }
        if (line[0] == '#') continue;
        const size_t colon = line.find(':');
        if (colon == std::string::npos)
            fail(ErrorCategory::Input, path, ": line ", lineNo, " '", line,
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
            while (nextLine()) {
                if (!trim(line).empty()) listedFiles.push_back(trim(line));
            }
            break;
        }
    }

    RawLayout layout;
    VolumeInfo& info = layout.info;
    info.source = path;
    info.format = "nrrd";

    const std::string& typeText = header.require("type");
    try {
        info.dtype = parseDType(typeText, str(path, ": type"));
    } catch (const Error& e) {
        throw Error(ErrorCategory::Input, e.message());
    }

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
    // Index of the first spatial axis: 4-D images drop their leading axis of size 1.
    const size_t first = dimension == 4 ? 1 : 0;
    const size_t spatial = size_t(dimension) - first;
    info.dims = {sizes[first], sizes[first + 1], spatial == 3 ? sizes[first + 2] : 1};

    if (const std::string* v = header.find("spacings")) {
        const std::vector<std::string> w = words(*v);
        if (int64_t(w.size()) != dimension)
            header.bad("spacings", *v, str("expected ", dimension, " spacings (the dimension)"));
        for (size_t axis = 0; axis < spatial; ++axis) {
            const double s = header.number("spacings", *v, w[first + axis], /*allowNan=*/true);
            if (!std::isnan(s)) info.spacingMm[axis] = std::fabs(s);
        }
    }
    if (const std::string* v = header.find("space directions")) {
        const auto dirs = vectors(header, "space directions", *v);
        if (int64_t(dirs.size()) != dimension) {
            header.bad("space directions", *v,
                       str("expected ", dimension, " entries (the dimension)"));
        }
        std::array<Vec3, 3> unit{Vec3{1, 0, 0}, Vec3{0, 1, 0}, Vec3{0, 0, 1}};
        for (size_t axis = 0; axis < spatial; ++axis) {
            const std::vector<double>& d = dirs[first + axis];
            if (d.empty()) {
                header.bad("space directions", *v,
                           str("axis ", first + axis, " is 'none': a non-spatial axis is not "
                               "supported"));
            }
            if (d.size() > 3) header.bad("space directions", *v, "vectors of more than 3 numbers");
            Vec3 vec{0, 0, 0};
            for (size_t c = 0; c < d.size(); ++c) vec[c] = d[c];
            const double length = norm(vec);
            if (!(length > 0) || !std::isfinite(length))
                header.bad("space directions", *v, str("axis ", first + axis, " has length 0"));
            info.spacingMm[axis] = length;
            for (size_t c = 0; c < 3; ++c) unit[axis][c] = vec[c] / length;
        }
        if (spatial == 2) {
            // One slice: its normal completes the frame.
            const Vec3& a = unit[0];
            const Vec3& b = unit[1];
            const Vec3 n{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                         a[0] * b[1] - a[1] * b[0]};
            const double length = norm(n);
            unit[2] = length > 0 ? Vec3{n[0] / length, n[1] / length, n[2] / length}
                                 : Vec3{0, 0, 1};
        }
        for (size_t axis = 0; axis < 3; ++axis) {
            for (size_t row = 0; row < 3; ++row) info.direction[row * 3 + axis] = unit[axis][row];
        }
    }
    if (const std::string* v = header.find("space origin")) {
        const auto origin = vectors(header, "space origin", *v);
        if (origin.size() != 1 || origin[0].empty() || origin[0].size() > 3)
            header.bad("space origin", *v, "expected one (x,y,z) vector");
        for (size_t c = 0; c < origin[0].size(); ++c) info.originMm[c] = origin[0][c];
    }

    if (const std::string* v = header.find("endian")) {
        const std::string e = lower(*v);
        if (e != "little" && e != "big") header.bad("endian", *v, "expected little or big");
        layout.bigEndian = e == "big";
    } else if (dtypeSize(info.dtype) > 1) {
        fail(ErrorCategory::Input, path, ": field 'endian' is missing (required for type ",
             typeText, ")");
    }

    const std::string& encodingText = header.require("encoding");
    const std::string encoding = lower(encodingText);
    RawCompression compression = RawCompression::None;
    if (encoding == "gzip" || encoding == "gz") {
        compression = RawCompression::Gzip;
    } else if (encoding != "raw") {
        header.bad("encoding", encodingText,
                   "unsupported encoding (only raw and gzip are supported)");
    }

    int64_t lineSkip = 0, byteSkip = 0;
    if (const std::string* v = header.find("line skip")) {
        lineSkip = header.integer("line skip", *v);
        if (lineSkip < 0) header.bad("line skip", *v, "must be >= 0");
        if (lineSkip > 0 && compression != RawCompression::None)
            header.bad("line skip", *v, "line skip with gzip encoding is not supported");
    }
    if (const std::string* v = header.find("byte skip")) {
        byteSkip = header.integer("byte skip", *v);
        if (byteSkip < -1) header.bad("byte skip", *v, "must be -1 (data at the end) or >= 0");
        if (byteSkip == -1 && compression != RawCompression::None)
            header.bad("byte skip", *v, "-1 is only valid with raw encoding");
    }

    checkedVoxelCount(info.dims, path);
    const uint64_t planeBytes =
        uint64_t(info.dims[0]) * uint64_t(info.dims[1]) * uint64_t(dtypeSize(info.dtype));
    // For gzip, byte skip counts decompressed bytes and the reader finds an attached stream.
    auto addSegment = [&](const std::string& file, int64_t planes, uint64_t dataStart) {
        RawSegment segment;
        segment.path = file;
        segment.planes = planes;
        segment.compression = compression;
        if (compression != RawCompression::None) {
            segment.offsetBytes = uint64_t(byteSkip);
        } else if (byteSkip == -1) {
            std::error_code ec;
            const uint64_t size = fs::file_size(file, ec);
            const uint64_t bytes = uint64_t(planes) * planeBytes;
            segment.offsetBytes = ec || size < bytes ? 0 : size - bytes;  // else: size check fails
        } else {
            segment.offsetBytes =
                dataStart + lineSkipBytes(header, file, dataStart, lineSkip) + uint64_t(byteSkip);
        }
        layout.segments.push_back(std::move(segment));
    };

    const std::string* dataFile = header.find("data file");
    const int64_t depth = info.dims[2];
    if (!dataFile) {
        if (!blankLine) {
            fail(ErrorCategory::Input, path, ": no 'data file' field and no blank line ending "
                 "the header before attached data");
        }
        addSegment(path, depth, position);
        return layout;
    }

    // Multi-file forms: "LIST [subdim]" and "<format> <min> <max> <step> [subdim]"; subdim
    // counts the axes in each file, and only one z-plane per file is supported.
    const std::vector<std::string> w = words(*dataFile);
    auto checkSubdim = [&](const std::string& text) {
        const int64_t subdim = header.integer("data file", text);
        const int64_t perSlice = spatial == 3 ? dimension - 1 : dimension;
        if (subdim != perSlice) {
            header.bad("data file", *dataFile,
                       str("subdim ", subdim, " is not supported (only one slice per file: ",
                           perSlice, ")"));
        }
    };
    if (!w.empty() && w[0] == "LIST") {
        if (w.size() > 2) header.bad("data file", *dataFile, "expected LIST [<subdim>]");
        if (w.size() == 2) checkSubdim(w[1]);
        if (spatial == 2 && w.size() == 1)
            header.bad("data file", *dataFile, "a LIST for a 2-D image needs subdim 2");
        if (int64_t(listedFiles.size()) != depth) {
            header.bad("data file", *dataFile,
                       str("the list names ", listedFiles.size(), " files but sizes need ",
                           depth));
        }
        for (const std::string& name : listedFiles) addSegment(rawdetail::existingDataFile(path, name), 1, 0);
    } else if (w.size() >= 4 && rawdetail::hasIntegerConversion(w[0])) {
        if (w.size() > 5)
            header.bad("data file", *dataFile, "expected <format> <min> <max> <step> [<subdim>]");
        if (w.size() == 5) checkSubdim(w[4]);
        if (spatial == 2 && w.size() == 4)
            header.bad("data file", *dataFile, "a file pattern for a 2-D image needs subdim 2");
        const int64_t min = header.integer("data file", w[1]);
        const int64_t max = header.integer("data file", w[2]);
        const int64_t step = header.integer("data file", w[3]);
        if (step == 0 || (max - min) / step < 0)
            header.bad("data file", *dataFile, "the step must lead from min to max");
        const int64_t files = (max - min) / step + 1;
        if (files != depth) {
            header.bad("data file", *dataFile,
                       str("the pattern names ", files, " files but sizes need ", depth));
        }
        for (int64_t i = 0; i < files; ++i) {
            const std::string name = rawdetail::formatSliceName(w[0], min + i * step, path);
            addSegment(rawdetail::existingDataFile(path, name), 1, 0);
        }
    } else {
        if (dataFile->empty()) header.bad("data file", *dataFile, "names no file");
        addSegment(rawdetail::resolveDataFile(path, *dataFile), depth, 0);
    }
    return layout;
}

}  // namespace volcast
