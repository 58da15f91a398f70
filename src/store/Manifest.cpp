#include "store/Manifest.h"

#include "core/Error.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>

using nlohmann::json;

namespace volcast::store {

bool StoreManifest::storesChannel(Channel c) const {
    for (Channel x : channels)
        if (x == c) return true;
    return false;
}

bool StoreManifest::hasChannel(Channel c) const {
    return storesChannel(c) ||
           (c == Channel::GradientMagnitude && storesChannel(Channel::Gradient));
}

const FileDigest* StoreManifest::digest(const std::string& relativePath) const {
    auto it = files.find(relativePath);
    return it == files.end() ? nullptr : &it->second;
}

std::array<double, 16> levelIndexToWorld(const StoreManifest& m, int level) {
    const double f = std::ldexp(1.0, level);
    const double shift = (f - 1) / 2;  // level voxel 0 is the centre of level-0 voxels [0, f)
    std::array<double, 16> t{};
    for (int r = 0; r < 3; ++r) {
        double offset = m.originMm[r];
        for (int c = 0; c < 3; ++c) {
            t[r * 4 + c] = m.direction[r * 3 + c] * m.spacingMm[c] * f;
            offset += m.direction[r * 3 + c] * m.spacingMm[c] * shift;
        }
        t[r * 4 + 3] = offset;
    }
    t[15] = 1;
    return t;
}

/// [lo, hi] with an unbounded lo as null (JSON has no infinity).
static json rangeJson(const std::array<double, 2>& r) {
    return json::array({std::isfinite(r[0]) ? json(r[0]) : json(nullptr), r[1]});
}

static json toJson(const StoreManifest& m, bool withChunks) {
    json channels = json::array();
    for (Channel c : m.channels) channels.push_back(channelName(c));
    json levels = json::array();
    for (const LevelInfo& l : m.levels) {
        json chunks = json::array();
        if (withChunks)
            for (const Index3& c : l.chunkFiles) chunks.push_back(c);
        json lj = {{"level", l.layout.level},
                   {"dims", l.layout.dims},
                   {"bricks", l.layout.bricks},
                   {"chunks", l.layout.chunks},
                   {"spacingMm", l.spacingMm},
                   {"indexToWorld", l.indexToWorld},
                   {"activeVoxels", l.activeVoxels},
                   {"nonEmptyBricks", l.nonEmptyBricks},
                   {"gradientMagnitudeRange", l.gradientMagnitudeRange},
                   {"gradientMagnitudePercentiles", l.gradientMagnitudePercentiles}};
        if (withChunks) lj["chunkFiles"] = chunks;
        levels.push_back(lj);
    }
    json j = {
        {"format", FORMAT_NAME},
        {"formatVersion", m.formatVersion},
        {"brickSize", m.brickSize},
        {"chunkBricks", m.chunkBricks},
        {"channels", channels},
        {"gradientEstimator", m.gradientEstimator},
        {"gradientNoiseSigma", m.gradientNoiseSigma},
        {"gradientBoundary", m.gradientBoundary},
        {"downsampling", m.downsampling},
        {"compression", m.compression},
        {"background", m.background ? json(*m.background) : json(nullptr)},
        {"backgroundRange", m.backgroundRange ? rangeJson(*m.backgroundRange) : json(nullptr)},
        {"backgroundRangeVoxels", m.backgroundRangeVoxels},
        {"nanPolicy", m.nanPolicy},
        {"nanVoxelsReplaced", m.nanVoxelsReplaced},
        {"densityExactInFloat", m.densityExactInFloat},
        {"dims", m.dims},
        {"spacingMm", m.spacingMm},
        {"originMm", m.originMm},
        {"direction", m.direction},
        {"source", m.source},
        {"sourceFormat", m.sourceFormat},
        {"sourceDType", m.sourceDType},
        {"modality", m.modality},
        {"units", m.units},
        {"valueRange", m.valueRange},
        {"metadata", m.metadata},
        {"histogram",
         {{"min", m.histogram.min}, {"max", m.histogram.max}, {"counts", m.histogram.counts}}},
        {"levels", levels},
    };
    if (withChunks && !m.files.empty()) {
        json files = json::object();
        for (const auto& [path, d] : m.files)
            files[path] = {{"bytes", d.bytes}, {"xxh3", checksumHex(d.xxh3)}};
        j["files"] = files;
    }
    return j;
}

std::string manifestJson(const StoreManifest& m, bool withChunks) {
    return toJson(m, withChunks).dump(2);
}

std::vector<double> percentiles(const Histogram& h) {
    std::vector<double> out(101, 0.0);
    int64_t n = 0;
    for (int64_t c : h.counts) n += c;
    if (n == 0) return out;
    const double width = (h.max - h.min) / double(h.counts.size());
    size_t bin = 0;
    int64_t before = 0;
    for (int p = 0; p <= 100; ++p) {
        const double rank = p / 100.0 * double(n - 1);
        while (bin + 1 < h.counts.size() && rank >= double(before + h.counts[bin]))
            before += h.counts[bin++];
        const double f =
            h.counts[bin] ? std::min((rank - double(before)) / double(h.counts[bin]), 1.0) : 0.0;
        out[size_t(p)] = h.min + (double(bin) + f) * width;
    }
    return out;
}

void writeManifest(const StoreManifest& m, const std::filesystem::path& path) {
    std::ofstream out(path);
    out << toJson(m, true).dump(1) << "\n";
    out.close();
    if (!out) fail(ErrorCategory::Io, path.string(), ": cannot write the manifest");
}

namespace {
/// Reads field @p name of @p j into @p out, naming the file and field on any mismatch.
template <typename T>
void field(const json& j, const char* name, T& out, const std::string& file) {
    auto it = j.find(name);
    if (it == j.end()) fail(ErrorCategory::Format, file, ": missing field '", name, "'");
    try {
        out = it->get<T>();
    } catch (const json::exception& e) {
        fail(ErrorCategory::Format, file, ": field '", name, "' has the wrong type (", e.what(),
             ")");
    }
}

/// The optional backgroundRange and its count (absent from stores written before them).
void readBackgroundRange(const json& j, StoreManifest& m, const std::string& file) {
    if (auto it = j.find("backgroundRangeVoxels"); it != j.end())
        field(j, "backgroundRangeVoxels", m.backgroundRangeVoxels, file);
    auto it = j.find("backgroundRange");
    if (it == j.end() || it->is_null()) return;
    if (!it->is_array() || it->size() != 2 || !(it->at(0).is_null() || it->at(0).is_number()) ||
        !it->at(1).is_number())
        fail(ErrorCategory::Format, file, ": field 'backgroundRange' must be [lo or null, hi]");
    const double lo =
        it->at(0).is_null() ? -std::numeric_limits<double>::infinity() : it->at(0).get<double>();
    m.backgroundRange = std::array<double, 2>{lo, it->at(1).get<double>()};
}
/// The files table, which must list the summary and every chunk file, and nothing else.
void readFiles(const json& j, StoreManifest& m, const std::string& file) {
    json files;
    field(j, "files", files, file);
    if (!files.is_object()) fail(ErrorCategory::Format, file, ": 'files' must be an object");
    for (const auto& [path, entry] : files.items()) {
        FileDigest d;
        std::string hex;
        field(entry, "bytes", d.bytes, file);
        field(entry, "xxh3", hex, file);
        const auto sum = parseChecksumHex(hex);
        if (d.bytes < 0 || !sum)
            fail(ErrorCategory::Format, file, ": files entry '", path,
                 "' needs bytes >= 0 and a 16-digit hex xxh3");
        d.xxh3 = *sum;
        m.files[path] = d;
    }
    size_t expected = 1;
    if (!m.digest(SUMMARY_FILE))
        fail(ErrorCategory::Format, file, ": 'files' lacks ", SUMMARY_FILE);
    for (const LevelInfo& l : m.levels)
        for (const Index3& c : l.chunkFiles) {
            ++expected;
            if (!m.digest(chunkPath(l.layout.level, c)))
                fail(ErrorCategory::Format, file, ": 'files' lacks ", chunkPath(l.layout.level, c));
        }
    if (m.files.size() != expected)
        fail(ErrorCategory::Format, file, ": 'files' lists ", m.files.size() - expected,
             " files that no level lists");
}
}  // namespace

StoreManifest readManifest(const std::filesystem::path& path) {
    const std::string file = path.string();
    std::ifstream in(path);
    if (!in) fail(ErrorCategory::Io, file, ": cannot open (is this a volcast store?)");
    json j;
    try {
        j = json::parse(in);
    } catch (const json::exception& e) {
        fail(ErrorCategory::Format, file, ": not valid JSON (", e.what(), ")");
    }
    if (!j.is_object()) fail(ErrorCategory::Format, file, ": not a JSON object");
    std::string format;
    field(j, "format", format, file);
    if (format != FORMAT_NAME)
        fail(ErrorCategory::Format, file, ": format is '", format, "', expected '", FORMAT_NAME,
             "'");
    StoreManifest m;
    field(j, "formatVersion", m.formatVersion, file);
    if (m.formatVersion > FORMAT_VERSION || m.formatVersion < 1)
        fail(ErrorCategory::Format, file, ": format version ", m.formatVersion,
             " is not supported (this volcast reads version ", FORMAT_VERSION, ")");
    field(j, "brickSize", m.brickSize, file);
    field(j, "chunkBricks", m.chunkBricks, file);
    try {
        validateLayout(m.brickSize, m.chunkBricks);
    } catch (const Error& e) {
        fail(ErrorCategory::Format, file, ": ", e.message());
    }
    std::vector<std::string> channels;
    field(j, "channels", channels, file);
    for (const auto& c : channels) {
        try {
            m.channels.push_back(parseChannel(c));
        } catch (const Error& e) {
            fail(ErrorCategory::Format, file, ": ", e.message());
        }
    }
    field(j, "gradientEstimator", m.gradientEstimator, file);
    if (j.contains("gradientNoiseSigma")) {  // absent in stores written before it existed
        field(j, "gradientNoiseSigma", m.gradientNoiseSigma, file);
        if (!(m.gradientNoiseSigma >= 0) || !std::isfinite(m.gradientNoiseSigma))
            fail(ErrorCategory::Format, file, ": gradientNoiseSigma ", m.gradientNoiseSigma,
                 " is not a non-negative number");
    }
    field(j, "gradientBoundary", m.gradientBoundary, file);
    field(j, "downsampling", m.downsampling, file);
    field(j, "compression", m.compression, file);
    if (m.compression != "blosc" && m.compression != "zip" && m.compression != "none")
        fail(ErrorCategory::Format, file, ": unknown compression '", m.compression, "'");
    if (auto it = j.find("background"); it != j.end() && !it->is_null()) {
        double b = 0;
        field(j, "background", b, file);
        m.background = b;
    }
    readBackgroundRange(j, m, file);
    field(j, "nanPolicy", m.nanPolicy, file);
    field(j, "nanVoxelsReplaced", m.nanVoxelsReplaced, file);
    field(j, "densityExactInFloat", m.densityExactInFloat, file);
    field(j, "dims", m.dims, file);
    // Voxel coordinates are OpenVDB's 32-bit Coords: a damaged size fails here, not later.
    for (int64_t d : m.dims)
        if (d < 1 || d > (int64_t(1) << 30))
            fail(ErrorCategory::Format, file, ": dims ", m.dims[0], "x", m.dims[1], "x", m.dims[2],
                 " out of range [1, 2^30]");
    if (m.dims[0] * m.dims[1] > (int64_t(1) << 48) / m.dims[2])  // the converter's own limit
        fail(ErrorCategory::Format, file, ": dims ", m.dims[0], "x", m.dims[1], "x", m.dims[2],
             " exceed 2^48 voxels");
    field(j, "spacingMm", m.spacingMm, file);
    field(j, "originMm", m.originMm, file);
    field(j, "direction", m.direction, file);
    field(j, "source", m.source, file);
    field(j, "sourceFormat", m.sourceFormat, file);
    field(j, "sourceDType", m.sourceDType, file);
    field(j, "modality", m.modality, file);
    field(j, "units", m.units, file);
    field(j, "valueRange", m.valueRange, file);
    field(j, "metadata", m.metadata, file);
    json h;
    field(j, "histogram", h, file);
    field(h, "min", m.histogram.min, file);
    field(h, "max", m.histogram.max, file);
    field(h, "counts", m.histogram.counts, file);
    json levels;
    field(j, "levels", levels, file);
    if (!levels.is_array() || levels.empty())
        fail(ErrorCategory::Format, file, ": 'levels' must be a non-empty array");
    const auto expected = makeLevels(m.dims, m.brickSize, m.chunkBricks, levels.size() > 1);
    if (expected.size() != levels.size())
        fail(ErrorCategory::Format, file, ": ", levels.size(), " levels listed, but dims ",
             m.dims[0], "x", m.dims[1], "x", m.dims[2], " give ", expected.size());
    for (size_t i = 0; i < levels.size(); ++i) {
        LevelInfo l;
        l.layout = expected[i];
        Index3 dims{};
        field(levels[i], "dims", dims, file);
        if (dims != l.layout.dims)
            fail(ErrorCategory::Format, file, ": level ", i, " dims do not follow the pyramid");
        field(levels[i], "spacingMm", l.spacingMm, file);
        field(levels[i], "indexToWorld", l.indexToWorld, file);
        field(levels[i], "activeVoxels", l.activeVoxels, file);
        field(levels[i], "nonEmptyBricks", l.nonEmptyBricks, file);
        field(levels[i], "gradientMagnitudeRange", l.gradientMagnitudeRange, file);
        // Optional: stores written before it was recorded lack it.
        if (levels[i].contains("gradientMagnitudePercentiles")) {
            field(levels[i], "gradientMagnitudePercentiles", l.gradientMagnitudePercentiles, file);
            const auto& q = l.gradientMagnitudePercentiles;
            if (q.size() != 101 || !(q[0] >= 0) || !std::is_sorted(q.begin(), q.end()))
                fail(ErrorCategory::Format, file, ": level ", i,
                     " gradientMagnitudePercentiles must be 101 increasing values >= 0");
        }
        field(levels[i], "chunkFiles", l.chunkFiles, file);
        for (const Index3& c : l.chunkFiles)
            for (int a = 0; a < 3; ++a)
                if (c[a] < 0 || c[a] >= l.layout.chunks[a])
                    fail(ErrorCategory::Format, file, ": level ", i, " lists chunk ", c[0], ",",
                         c[1], ",", c[2], " outside its chunk grid");
        m.levels.push_back(std::move(l));
    }
    if (m.formatVersion >= 2) readFiles(j, m, file);
    return m;
}

}  // namespace volcast::store
