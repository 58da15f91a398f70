#include "converters/VolumeSource.h"

#include "core/Error.h"

#include <cctype>
#include <cfloat>
#include <cstring>
#include <string_view>
#include <type_traits>

namespace volcast {

namespace {

struct DTypeName {
    std::string_view name;  // lower case, single spaces
    DType type;
};

// The canonical names, the C and MetaIO names and NRRD's type names (NRRD0005 spec, section 5).
constexpr DTypeName DTYPE_NAMES[] = {
    {"uint8", DType::UInt8},
    {"uchar", DType::UInt8},
    {"unsigned char", DType::UInt8},
    {"uint8_t", DType::UInt8},
    {"met_uchar", DType::UInt8},
    {"int8", DType::Int8},
    {"char", DType::Int8},
    {"signed char", DType::Int8},
    {"int8_t", DType::Int8},
    {"met_char", DType::Int8},
    {"uint16", DType::UInt16},
    {"ushort", DType::UInt16},
    {"unsigned short", DType::UInt16},
    {"unsigned short int", DType::UInt16},
    {"uint16_t", DType::UInt16},
    {"met_ushort", DType::UInt16},
    {"int16", DType::Int16},
    {"short", DType::Int16},
    {"short int", DType::Int16},
    {"signed short", DType::Int16},
    {"signed short int", DType::Int16},
    {"int16_t", DType::Int16},
    {"met_short", DType::Int16},
    {"uint32", DType::UInt32},
    {"uint", DType::UInt32},
    {"unsigned int", DType::UInt32},
    {"uint32_t", DType::UInt32},
    {"met_uint", DType::UInt32},
    {"int32", DType::Int32},
    {"int", DType::Int32},
    {"signed int", DType::Int32},
    {"int32_t", DType::Int32},
    {"met_int", DType::Int32},
    {"float32", DType::Float32},
    {"float", DType::Float32},
    {"met_float", DType::Float32},
    {"float64", DType::Float64},
    {"double", DType::Float64},
    {"met_double", DType::Float64},
};

constexpr const char* ACCEPTED_NAMES =
    "uint8 (uchar, unsigned char, uint8_t, MET_UCHAR), "
    "int8 (char, signed char, int8_t, MET_CHAR), "
    "uint16 (ushort, unsigned short [int], uint16_t, MET_USHORT), "
    "int16 (short [int], signed short [int], int16_t, MET_SHORT), "
    "uint32 (uint, unsigned int, uint32_t, MET_UINT), "
    "int32 (int, signed int, int32_t, MET_INT), "
    "float32 (float, MET_FLOAT), float64 (double, MET_DOUBLE)";

// Lower case, trimmed, blanks collapsed to one space: "Unsigned  Short" -> "unsigned short".
std::string normalized(const std::string& name) {
    std::string out;
    bool pendingSpace = false;
    for (char c : name) {
        if (std::isspace(static_cast<unsigned char>(c))) {
            pendingSpace = !out.empty();
            continue;
        }
        if (pendingSpace) out += ' ';
        pendingSpace = false;
        out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
    return out;
}

template <size_t N>
using UIntOfSize = std::conditional_t<
    N == 1, uint8_t,
    std::conditional_t<N == 2, uint16_t, std::conditional_t<N == 4, uint32_t, uint64_t>>>;

template <typename T, bool Swap>
void convertPlane(const uint8_t* src, float* dst, size_t count) {
    using U = UIntOfSize<sizeof(T)>;
    for (size_t i = 0; i < count; ++i) {
        U bits;
        std::memcpy(&bits, src + i * sizeof(T), sizeof(T));
        if constexpr (Swap) {
            if constexpr (sizeof(T) == 2) bits = __builtin_bswap16(bits);
            if constexpr (sizeof(T) == 4) bits = __builtin_bswap32(bits);
            if constexpr (sizeof(T) == 8) bits = __builtin_bswap64(bits);
        }
        T value;
        std::memcpy(&value, &bits, sizeof(T));
        dst[i] = static_cast<float>(value);
    }
}

template <bool Swap>
void convertPlane(DType type, const uint8_t* src, float* dst, size_t count) {
    switch (type) {
        case DType::UInt8:
            convertPlane<uint8_t, false>(src, dst, count);
            break;
        case DType::Int8:
            convertPlane<int8_t, false>(src, dst, count);
            break;
        case DType::UInt16:
            convertPlane<uint16_t, Swap>(src, dst, count);
            break;
        case DType::Int16:
            convertPlane<int16_t, Swap>(src, dst, count);
            break;
        case DType::UInt32:
            convertPlane<uint32_t, Swap>(src, dst, count);
            break;
        case DType::Int32:
            convertPlane<int32_t, Swap>(src, dst, count);
            break;
        case DType::Float32:
            convertPlane<float, Swap>(src, dst, count);
            break;
        case DType::Float64:
            convertPlane<double, Swap>(src, dst, count);
            break;
    }
}

}  // namespace

int dtypeSize(DType t) {
    switch (t) {
    case DType::UInt8:
    case DType::Int8: return 1;
    case DType::UInt16:
    case DType::Int16: return 2;
    case DType::UInt32:
    case DType::Int32:
    case DType::Float32: return 4;
    case DType::Float64: return 8;
    }
    return 0;
}

const char* toString(DType t) {
    switch (t) {
    case DType::UInt8: return "uint8";
    case DType::Int8: return "int8";
    case DType::UInt16: return "uint16";
    case DType::Int16: return "int16";
    case DType::UInt32: return "uint32";
    case DType::Int32: return "int32";
    case DType::Float32: return "float32";
    case DType::Float64: return "float64";
    }
    return "unknown";
}

DType parseDType(const std::string& name, const std::string& what) {
    const std::string key = normalized(name);
    for (const DTypeName& entry : DTYPE_NAMES) {
        if (entry.name == key) return entry.type;
    }
    fail(ErrorCategory::Usage, what, ": unknown dtype '", name, "' (accepted: ", ACCEPTED_NAMES,
         "; case does not matter)");
}

std::array<double, 2> dtypeLimits(DType t) {
    switch (t) {
        case DType::UInt8:
            return {0, 255};
        case DType::Int8:
            return {-128, 127};
        case DType::UInt16:
            return {0, 65535};
        case DType::Int16:
            return {-32768, 32767};
        case DType::UInt32:
            return {0, 4294967295.0};
        case DType::Int32:
            return {-2147483648.0, 2147483647.0};
        case DType::Float32:
            return {-double(FLT_MAX), double(FLT_MAX)};
        case DType::Float64:
            return {-DBL_MAX, DBL_MAX};
    }
    return {0, 0};
}

bool dtypeExactInFloat(DType t) {
    switch (t) {
    case DType::UInt8:
    case DType::Int8:
    case DType::UInt16:
    case DType::Int16:
    case DType::Float32: return true;
    case DType::UInt32:
    case DType::Int32:
    case DType::Float64: return false;
    }
    return false;
}

void convertToFloat(DType type, const uint8_t* src, float* dst, size_t count, bool swapBytes) {
    if (swapBytes)
        convertPlane<true>(type, src, dst, count);
    else
        convertPlane<false>(type, src, dst, count);
}

void applyModality(VolumeInfo& info, const std::string& modality) {
    if (modality.empty()) return;
    info.modality = modality;
    for (char& c : info.modality) c = char(std::toupper(static_cast<unsigned char>(c)));
    info.units = info.modality == "CT" ? "HU" : "";
}

void VolumeSource::checkSelection(int64_t first, int64_t end) const {
    const VolumeInfo& i = info();
    if (first < 0 || first > end || end > i.dims[2])
        fail(ErrorCategory::Internal, i.source, ": selecting planes ", first, "..", end, " of ",
             i.dims[2]);
}

void VolumeSource::selectPlanes(int64_t first, int64_t end) {
    checkSelection(first, end);
    const VolumeInfo& i = info();
    if (first == end) return;  // nothing to read
    if (first < nextPlane()) rewind();
    std::vector<float> scratch(size_t(i.dims[0] * i.dims[1]));
    while (nextPlane() < first) readPlanes(1, scratch.data());
}

}  // namespace volcast
