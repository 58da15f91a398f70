#include "converters/raw/RawReader.h"

#include <charconv>
#include <cctype>
#include <filesystem>
#include <string_view>

namespace volcast {

namespace {

bool endsWithNoCase(std::string_view s, std::string_view suffix) {
    if (s.size() < suffix.size()) return false;
    for (size_t i = 0; i < suffix.size(); ++i) {
        const char a = static_cast<char>(std::tolower(static_cast<unsigned char>(
            s[s.size() - suffix.size() + i])));
        if (a != suffix[i]) return false;
    }
    return true;
}

std::optional<int64_t> parsePositive(std::string_view s) {
    if (s.empty() || !std::isdigit(static_cast<unsigned char>(s.front()))) return std::nullopt;
    int64_t value = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
    if (ec != std::errc() || end != s.data() + s.size() || value <= 0) return std::nullopt;
    return value;
}

std::optional<DType> sciVisDType(std::string_view s) {
    // The Open SciVis data sets name their types exactly like this (lower case).
    constexpr std::pair<std::string_view, DType> NAMES[] = {
        {"uint8", DType::UInt8},     {"int8", DType::Int8},       {"uint16", DType::UInt16},
        {"int16", DType::Int16},     {"uint32", DType::UInt32},   {"int32", DType::Int32},
        {"float32", DType::Float32}, {"float64", DType::Float64},
    };
    for (const auto& [name, type] : NAMES) {
        if (name == s) return type;
    }
    return std::nullopt;
}

}  // namespace

std::optional<std::pair<std::array<int64_t, 3>, DType>> parseSciVisName(const std::string& path) {
    const std::string fileName = std::filesystem::path(path).filename().string();
    std::string_view stem = fileName;
    if (endsWithNoCase(stem, ".gz")) stem.remove_suffix(3);
    if (!endsWithNoCase(stem, ".raw")) return std::nullopt;
    stem.remove_suffix(4);

    const size_t typeAt = stem.rfind('_');
    if (typeAt == std::string_view::npos) return std::nullopt;
    const auto type = sciVisDType(stem.substr(typeAt + 1));
    if (!type) return std::nullopt;
    stem = stem.substr(0, typeAt);

    const size_t dimsAt = stem.rfind('_');
    if (dimsAt == std::string_view::npos || dimsAt == 0) return std::nullopt;  // needs a name
    std::string_view dimsText = stem.substr(dimsAt + 1);
    std::array<int64_t, 3> dims{};
    for (int axis = 0; axis < 3; ++axis) {
        const size_t x = axis < 2 ? dimsText.find('x') : dimsText.size();
        if (x == std::string_view::npos) return std::nullopt;
        const auto value = parsePositive(dimsText.substr(0, x));
        if (!value) return std::nullopt;
        dims[axis] = *value;
        dimsText = axis < 2 ? dimsText.substr(x + 1) : std::string_view();
    }
    return std::make_pair(dims, *type);
}

}  // namespace volcast
