#include "converters/raw/RawDetail.h"

#include "converters/raw/RawReader.h"
#include "core/Error.h"

#include <cctype>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace fs = std::filesystem;

namespace volcast {

// Helpers shared by the raw-family parsers (declared in RawDetail.h).
namespace rawdetail {

namespace {

struct SlicePattern {
    std::string prefix;
    std::string suffix;
    bool leftAlign = false;
    bool zeroPad = false;
    bool plusSign = false;
    bool spaceSign = false;
    int width = 0;
    int conversions = 0;  // integer conversions found
    bool otherConversion = false;
};

// Splits a printf-style pattern around its integer conversion; "%%" is a literal '%'.
SlicePattern splitPattern(const std::string& pattern) {
    SlicePattern p;
    std::string* part = &p.prefix;
    for (size_t i = 0; i < pattern.size(); ++i) {
        if (pattern[i] != '%') {
            *part += pattern[i];
            continue;
        }
        if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
            *part += '%';
            ++i;
            continue;
        }
        size_t j = i + 1;
        bool left = false, zero = false, plus = false, space = false;
        for (; j < pattern.size() && std::strchr("-0+ #", pattern[j]) && pattern[j] != '\0'; ++j) {
            left |= pattern[j] == '-';
            zero |= pattern[j] == '0';
            plus |= pattern[j] == '+';
            space |= pattern[j] == ' ';
        }
        int width = 0;
        for (; j < pattern.size() && std::isdigit(static_cast<unsigned char>(pattern[j])); ++j)
            width = std::min(width * 10 + (pattern[j] - '0'), 64);
        for (; j < pattern.size() && (pattern[j] == 'l' || pattern[j] == 'h'); ++j) {
        }
        if (j < pattern.size() && std::strchr("diu", pattern[j]) && pattern[j] != '\0') {
            ++p.conversions;
            p.leftAlign = left;
            p.zeroPad = zero && !left;
            p.plusSign = plus;
            p.spaceSign = space;
            p.width = width;
            part = &p.suffix;
            i = j;
        } else {
            p.otherConversion = true;
            *part += '%';
        }
    }
    return p;
}

}  // namespace

/// True when @p pattern holds a printf integer conversion (%d, %03d, %i, %u, ...).
bool hasIntegerConversion(const std::string& pattern) {
    return splitPattern(pattern).conversions > 0;
}

/// @p pattern with its one integer conversion replaced by @p index, as printf would write it
/// (no user text ever reaches printf). Throws Error(Input) mentioning @p what otherwise.
std::string formatSliceName(const std::string& pattern, int64_t index, const std::string& what) {
    const SlicePattern p = splitPattern(pattern);
    if (p.conversions != 1 || p.otherConversion) {
        fail(ErrorCategory::Input, what, ": file name pattern '", pattern,
             "' must hold exactly one integer conversion such as %d or %03d (and %% for a "
             "literal %)");
    }
    std::string digits = std::to_string(index < 0 ? -(index + 1) + uint64_t(1) : uint64_t(index));
    std::string sign = index < 0 ? "-" : p.plusSign ? "+" : p.spaceSign ? " " : "";
    std::string number;
    const size_t len = sign.size() + digits.size();
    const size_t width = static_cast<size_t>(p.width);
    if (len >= width) {
        number = sign + digits;
    } else if (p.zeroPad) {
        number = sign + std::string(width - len, '0') + digits;
    } else if (p.leftAlign) {
        number = sign + digits + std::string(width - len, ' ');
    } else {
        number = std::string(width - len, ' ') + sign + digits;
    }
    return p.prefix + number + p.suffix;
}

/// True when the file starts with the gzip magic bytes 1f 8b.
bool startsWithGzipMagic(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    unsigned char magic[2] = {0, 0};
    in.read(reinterpret_cast<char*>(magic), 2);
    return in.gcount() == 2 && magic[0] == 0x1f && magic[1] == 0x8b;
}

std::string resolveDataFile(const std::string& header, const std::string& name) {
    if (fs::path(name).is_absolute()) return name;
    const fs::path dir = fs::path(header).parent_path();
    return dir.empty() ? name : (dir / name).string();
}

std::string existingDataFile(const std::string& header, const std::string& name) {
    std::string file = resolveDataFile(header, name);
    std::error_code ec;
    if (!fs::exists(file, ec))
        fail(ErrorCategory::Input, file, ": data file not found (named by ", header, ")");
    return file;
}

}  // namespace rawdetail

int64_t checkedVoxelCount(const std::array<int64_t, 3>& dims, const std::string& what) {
    const std::string dimsText = str(dims[0], "x", dims[1], "x", dims[2]);
    if (dims[0] <= 0 || dims[1] <= 0 || dims[2] <= 0) {
        fail(ErrorCategory::Input, what, ": dims ", dimsText,
             " are invalid (zero or negative; every dimension must be at least 1)");
    }
    constexpr int64_t MAX_VOXELS = int64_t(1) << 48;
    int64_t plane = 0, total = 0;
    if (__builtin_mul_overflow(dims[0], dims[1], &plane) ||
        __builtin_mul_overflow(plane, dims[2], &total) || total > MAX_VOXELS) {
        fail(ErrorCategory::Input, what, ": dims ", dimsText,
             " overflow: more than 2^48 voxels (too large)");
    }
    return total;
}

}  // namespace volcast
