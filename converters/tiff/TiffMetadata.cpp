#include "converters/tiff/TiffMetadata.h"

#include "core/Error.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <map>
#include <string_view>

namespace volcast::tiff {
namespace {

std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::string_view trimmed(std::string_view s) {
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
    return s;
}

std::optional<double> number(std::string_view s) {
    s = trimmed(s);
    double v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || end != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
    return v;
}

/// The attributes of the first element named @p name (any namespace prefix) in @p xml.
std::map<std::string, std::string> elementAttributes(const std::string& xml,
                                                     const std::string& name) {
    std::map<std::string, std::string> out;
    size_t at = 0;
    for (;; ++at) {
        at = xml.find(name, at);
        if (at == std::string::npos) return out;
        const bool opens = at > 0 && (xml[at - 1] == '<' || xml[at - 1] == ':');
        const size_t after = at + name.size();
        if (opens && after < xml.size() && std::isspace(static_cast<unsigned char>(xml[after])))
            break;
    }
    const size_t end = xml.find('>', at);
    for (size_t i = at + name.size(); i < end && i < xml.size();) {
        const size_t eq = xml.find('=', i);
        if (eq == std::string::npos || eq >= end) break;
        const std::string key(trimmed(std::string_view(xml).substr(i, eq - i)));
        size_t q = eq + 1;
        while (q < end && std::isspace(static_cast<unsigned char>(xml[q]))) ++q;
        if (q >= end || (xml[q] != '"' && xml[q] != '\'')) break;
        const size_t close = xml.find(xml[q], q + 1);
        if (close == std::string::npos || close > end) break;
        out[key] = xml.substr(q + 1, close - q - 1);
        i = close + 1;
    }
    return out;
}

double positiveLength(const std::string& text, const std::string& what, const std::string& file) {
    const auto v = number(text);
    if (!v || *v <= 0)
        fail(ErrorCategory::Input, file, ": ", what, " '", text, "' is not a positive number");
    return *v;
}

double unitOrFail(const std::string& unit, const std::string& what, const std::string& file) {
    const auto mm = unitToMm(unit);
    if (!mm) fail(ErrorCategory::Input, file, ": ", what, " '", unit, "' is not a length unit");
    return *mm;
}

int64_t count(const std::string& text, const std::string& what, const std::string& file) {
    const auto v = number(text);
    if (!v || *v < 1 || *v != std::floor(*v) || *v > 1e15)
        fail(ErrorCategory::Input, file, ": ", what, " '", text, "' is not a positive integer");
    return int64_t(*v);
}

void parseOme(const std::string& xml, const std::string& file, TiffCalibration& c) {
    const auto pixels = elementAttributes(xml, "Pixels");
    c.from = "OME-XML";
    const char* axes[3] = {"X", "Y", "Z"};
    for (int a = 0; a < 3; ++a) {
        const std::string key = std::string("PhysicalSize") + axes[a];
        const auto size = pixels.find(key);
        if (size == pixels.end()) continue;
        const auto unit = pixels.find(key + "Unit");
        const double mm = unit == pixels.end() ? 1e-3  // OME's default unit is the micrometre
                                               : unitOrFail(unit->second, key + "Unit", file);
        c.spacingMm[size_t(a)] = positiveLength(size->second, "OME-XML " + key, file) * mm;
    }
    if (auto it = pixels.find("SizeC"); it != pixels.end())
        c.channels = count(it->second, "OME-XML SizeC", file);
    if (auto it = pixels.find("SizeT"); it != pixels.end())
        c.frames = count(it->second, "OME-XML SizeT", file);
}

void parseImageJ(const std::string& text, double xRes, double yRes, const std::string& file,
                 TiffCalibration& c) {
    std::map<std::string, std::string> fields;
    for (size_t at = 0; at < text.size();) {
        size_t end = text.find('\n', at);
        if (end == std::string::npos) end = text.size();
        const std::string_view line(text.data() + at, end - at);
        if (const size_t eq = line.find('='); eq != std::string_view::npos)
            fields[std::string(trimmed(line.substr(0, eq)))] = trimmed(line.substr(eq + 1));
        at = end + 1;
    }
    c.from = "ImageJ";
    if (auto it = fields.find("channels"); it != fields.end())
        c.channels = count(it->second, "ImageJ channels", file);
    if (auto it = fields.find("frames"); it != fields.end())
        c.frames = count(it->second, "ImageJ frames", file);
    if (auto it = fields.find("images"); it != fields.end())
        c.images = count(it->second, "ImageJ images", file);
    const auto unit = fields.find("unit");
    if (unit == fields.end()) return;  // uncalibrated: ImageJ's pixels
    const auto mm = unitToMm(unit->second);
    if (!mm) {
        if (lower(unit->second) == "pixel" || lower(unit->second) == "pixels") return;
        fail(ErrorCategory::Input, file, ": ImageJ unit '", unit->second, "' is not a length unit");
    }
    if (xRes > 0) c.spacingMm[0] = *mm / xRes;
    if (yRes > 0) c.spacingMm[1] = *mm / yRes;
    if (auto it = fields.find("spacing"); it != fields.end())
        c.spacingMm[2] = positiveLength(it->second, "ImageJ spacing", file) * *mm;
}

}  // namespace

std::optional<double> unitToMm(const std::string& unit) {
    const std::string u = lower(std::string(trimmed(unit)));
    if (u == "nm" || u == "nanometer" || u == "nanometre") return 1e-6;
    // µ as UTF-8 (micro sign or Greek mu), Latin-1, and as ImageJ writes it escaped.
    if (u == "\xc2\xb5m" || u == "\xce\xbcm" || u == "\xb5m" || u == "\\u00b5m" || u == "um" ||
        u == "micron" || u == "microns" || u == "micrometer" || u == "micrometre")
        return 1e-3;
    if (u == "mm" || u == "millimeter" || u == "millimetre") return 1.0;
    if (u == "cm" || u == "centimeter" || u == "centimetre") return 10.0;
    if (u == "m" || u == "meter" || u == "metre") return 1000.0;
    if (u == "inch" || u == "in") return 25.4;
    return std::nullopt;
}

TiffCalibration parseTiffDescription(const std::string& description, double xResolution,
                                     double yResolution, const std::string& file) {
    TiffCalibration c;
    const std::string_view d = trimmed(description);
    const bool ome = description.find("<OME") != std::string::npos ||
                     description.find(":OME") != std::string::npos;
    if (d.starts_with("<") && ome)
        parseOme(description, file, c);
    else if (d.starts_with("ImageJ="))
        parseImageJ(description, xResolution, yResolution, file, c);
    return c;
}

}  // namespace volcast::tiff
