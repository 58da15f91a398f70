#include "Commands.h"

#include "Bench.h"
#include "converters/Convert.h"
#include "converters/OpenInput.h"
#include "converters/dicom/DicomReader.h"
#include "converters/raw/RawReader.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "core/System.h"
#include "demo/Tfs.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "store/StoreReader.h"
#include "store/Verify.h"
#include "synth/Phantom.h"
#include "view/ContactSheet.h"
#include "view/Viewer.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>

namespace fs = std::filesystem;

namespace volcast::cli {
namespace {
using volcast::Affine;
using volcast::Vec3d;

std::vector<std::string> splitList(const std::string& s, char sep) {
    std::vector<std::string> parts;
    size_t start = 0;
    for (;;) {
        const size_t at = s.find(sep, start);
        parts.push_back(s.substr(start, at - start));
        if (at == std::string::npos) return parts;
        start = at + 1;
    }
}

double parseNumber(const std::string& s, const std::string& what) {
    size_t pos = 0;
    double v = 0;
    try {
        v = std::stod(s, &pos);
    } catch (const std::exception&) {
        pos = 0;
    }
    if (pos != s.size() || s.empty())
        fail(ErrorCategory::Usage, what, ": '", s, "' is not a number");
    return v;
}

int64_t parseInteger(const std::string& s, const std::string& what) {
    const double v = parseNumber(s, what);
    if (v != std::floor(v) || std::fabs(v) > 9.0e15)
        fail(ErrorCategory::Usage, what, ": '", s, "' is not an integer");
    return int64_t(v);
}

/// "512x512x128" (or "64x64" when @p allow2) into dims.
std::array<int64_t, 3> parseDims(const std::string& s, const std::string& what, bool allow2) {
    auto parts = splitList(s, 'x');
    if (parts.size() != 3 && !(allow2 && parts.size() == 2))
        fail(ErrorCategory::Usage, what, ": '", s, "' is not WxHxD");
    std::array<int64_t, 3> d{0, 0, 0};
    for (size_t i = 0; i < parts.size(); ++i) d[i] = parseInteger(parts[i], what);
    return d;
}

template <typename T>
std::array<T, 3> parseTriple(const std::string& s, const std::string& what) {
    auto parts = splitList(s, ',');
    if (parts.size() == 1) parts = {parts[0], parts[0], parts[0]};
    if (parts.size() != 3) fail(ErrorCategory::Usage, what, ": '", s, "' is not X,Y,Z");
    std::array<T, 3> v{};
    for (int i = 0; i < 3; ++i)
        v[size_t(i)] = std::is_integral_v<T> ? T(parseInteger(parts[size_t(i)], what))
                                             : T(parseNumber(parts[size_t(i)], what));
    return v;
}

void applyVerbosity(const Args& a) {
    if (a.has("quiet")) setVerbosity(Verbosity::Quiet);
    else if (a.has("verbose")) setVerbosity(Verbosity::Verbose);
}

DicomOptions dicomOptions(const Args& a) {
    DicomOptions o;
    o.series = a.getOr("series", "");
    o.skipBadSlices = a.has("skip-bad-slices");
    o.fillMissingSlices = a.has("fill-missing-slices");
    if (a.has("volume")) o.volume = parseInteger(a.get("volume"), "--volume");
    return o;
}

/// What the convert options say about a raw-family input (all optional).
RawOptions rawOptions(const Args& a) {
    RawOptions o;
    if (a.has("dims")) o.dims = parseDims(a.get("dims"), "--dims", true);
    if (a.has("dtype")) o.dtype = parseDType(a.get("dtype"), "--dtype");
    if (a.has("spacing")) o.spacingMm = parseTriple<double>(a.get("spacing"), "--spacing");
    if (a.has("endian")) {
        const std::string e = a.get("endian");
        if (e != "little" && e != "big")
            fail(ErrorCategory::Usage, "--endian: '", e, "' (expected little or big)");
        o.bigEndian = e == "big";
    }
    if (a.has("offset")) {
        const int64_t off = parseInteger(a.get("offset"), "--offset");
        if (off < 0) fail(ErrorCategory::Usage, "--offset: must not be negative");
        o.offsetBytes = uint64_t(off);
    }
    if (a.has("slice-range")) {
        auto parts = splitList(a.get("slice-range"), ':');
        if (parts.size() != 2) fail(ErrorCategory::Usage, "--slice-range: expected FIRST:LAST");
        o.sliceRange = {parseInteger(parts[0], "--slice-range"),
                        parseInteger(parts[1], "--slice-range")};
    }
    o.modality = a.getOr("modality", "");
    if (a.has("volume")) o.volume = parseInteger(a.get("volume"), "--volume");
    return o;
}

}  // namespace

std::unique_ptr<VolumeSource> openScan(const std::vector<std::string>& inputs, const Args& a) {
    if (inputs.empty()) fail(ErrorCategory::Usage, "expected an INPUT to convert");
    const std::string& input = inputs[0];
    if (inputs.size() == 1 && input.rfind("synthetic:", 0) == 0) {
        auto parts = splitList(input, ':');
        const int64_t n = parts.size() > 2 ? parseInteger(parts[2], input) : 128;
        if (parts[1] == "shepp-logan") return synth::makeSheppLogan(n);
        if (parts[1] == "marschner-lobb") return synth::makeMarschnerLobb(n);
        fail(ErrorCategory::Usage, input,
             ": unknown synthetic volume (shepp-logan[:N] or marschner-lobb[:N])");
    }
    return openInput(inputs, InputOptions{rawOptions(a), dicomOptions(a)});
}

namespace {

/// "[lo, hi]", or "(-inf, hi]" for an unbounded low end.
std::string rangeText(const std::array<double, 2>& r) {
    return std::isfinite(r[0]) ? str("[", r[0], ", ", r[1], "]") : str("(-inf, ", r[1], "]");
}

/// --background-below V and --background-range LO,HI: values in the range become the
/// background (V, or LO, unless --background names another value).
void backgroundRangeOptions(const Args& a, ConvertOptions& o) {
    if (a.has("background-below") && a.has("background-range"))
        fail(ErrorCategory::Usage, "--background-below and --background-range: give one of them");
    if (a.has("background-below")) {
        const double v = parseNumber(a.get("background-below"), "--background-below");
        o.backgroundRange = std::array<double, 2>{-std::numeric_limits<double>::infinity(), v};
        if (!a.has("background")) o.background = v;
    } else if (a.has("background-range")) {
        const auto parts = splitList(a.get("background-range"), ',');
        if (parts.size() != 2) fail(ErrorCategory::Usage, "--background-range: expected LO,HI");
        o.backgroundRange = std::array<double, 2>{parseNumber(parts[0], "--background-range"),
                                                  parseNumber(parts[1], "--background-range")};
        if (!a.has("background")) o.background = (*o.backgroundRange)[0];
    }
}

}  // namespace

namespace {
Collective* gJob = nullptr;  // set once by main(), before any command runs
}  // namespace

Collective& job() {
    return gJob ? *gJob : soloCollective();
}

void setJob(Collective& j) {
    gJob = &j;
}

ConvertOptions convertOptions(const Args& a, const VolumeSource& source) {
    ConvertOptions o;
    o.estimator = parseGradientEstimator(a.getOr("gradient", "cd6"), "--gradient");
    o.storeGradient = a.has("store-gradient");
    o.brickSize = int(parseInteger(a.getOr("brick-size", "32"), "--brick-size"));
    if (a.has("chunk-bricks")) o.chunkBricks = parseTriple<int64_t>(a.get("chunk-bricks"), "--chunk-bricks");
    o.pyramid = !a.has("no-pyramid");
    o.force = a.has("force");
    o.compression = a.getOr("compression", "blosc");
    if (a.has("background")) {
        const std::string b = a.get("background");
        if (b == "none") o.background.reset();
        else o.background = parseNumber(b, "--background");
    } else if (source.info().backgroundHint) {
        o.background = *source.info().backgroundHint;  // e.g. DICOM padding, phantom air
    }
    backgroundRangeOptions(a, o);
    if (a.has("host-budget")) o.hostBudget = parseBytes(a.get("host-budget"), "--host-budget");
    if (a.has("nan")) {
        const std::string p = a.get("nan");
        if (p == "error") o.nanPolicy = NanPolicy::Error;
        else if (p == "background") o.nanPolicy = NanPolicy::Background;
        else fail(ErrorCategory::Usage, "--nan: '", p, "' (expected error or background)");
    }
    return o;
}

namespace {

/// The lossy range's effect, or the range that would make a dense-looking store sparse.
void reportSparsity(const ConvertSummary& s, const ConvertOptions& o, const fs::path& output) {
    if (o.backgroundRange) {
        logInfo(str(s.backgroundRangeVoxels, " voxels (",
                    100.0 * double(s.backgroundRangeVoxels) / double(s.voxels),
                    "%) with values in ", rangeText(*o.backgroundRange),
                    " are stored as the background ", *o.background,
                    " (lossy, recorded in the manifest)"));
        return;
    }
    if (const auto hint =
            suggestBackgroundRange(store::readManifest(output / store::MANIFEST_FILE)))
        logInfo(str("hint: ", 100 * s.activeFraction,
                    "% of the voxels are active; the histogram's low peak ends near ", hint->below,
                    ": --background-below ", hint->below, " would make ",
                    100 * hint->inactiveFraction, "% of them inactive (lossy: they would read as ",
                    hint->below, ")"));
}

nlohmann::json ranksJson(const ConvertSummary& s) {
    nlohmann::json ranks = nlohmann::json::array();
    for (const ConvertSummary::Rank& r : s.ranks)
        ranks.push_back({{"seconds", r.seconds},
                         {"chunks", r.chunks},
                         {"voxels", r.voxels},
                         {"voxelsPerSecond", double(r.voxels) / std::max(r.seconds, 1e-9)},
                         {"peakRssBytes", r.peakRssBytes},
                         {"planesRead", r.planesRead},
                         {"bytesRead", r.bytesRead},
                         {"bytesWritten", r.bytesWritten}});
    return ranks;
}

int runConvert(const Args& a) {
    Collective& team = job();
    std::unique_ptr<VolumeSource> source;
    ConvertOptions o;
    // On every rank: a rank that cannot open its input stops all of them, with its message.
    team.phase([&] {
        applyVerbosity(a);
        if (team.rank() != 0) setVerbosity(Verbosity::Quiet);  // rank 0 speaks for the job
        if (a.positional.empty())
            fail(ErrorCategory::Usage,
                 "volcast convert: expected an INPUT (see 'volcast help convert')");
        if (!a.has("output")) fail(ErrorCategory::Usage, "volcast convert: -o STORE is required");
        source = openScan(a.positional, a);
        o = convertOptions(a, *source);
    });
    const VolumeInfo& info = source->info();
    logVerbose(str("input ", info.source, ": ", info.format, " ", toString(info.dtype), " ",
                   info.dims[0], "x", info.dims[1], "x", info.dims[2]));
    const ConvertSummary s = convertToStore(*source, a.get("output"), o, team);
    if (team.rank() != 0) return 0;
    if (a.has("json")) {
        nlohmann::json j = {{"output", a.get("output")},
                            {"voxels", s.voxels},
                            {"seconds", s.seconds},
                            {"voxelsPerSecond", double(s.voxels) / std::max(s.seconds, 1e-9)},
                            {"activeFraction", s.activeFraction},
                            {"bytesWritten", s.bytesWritten},
                            {"peakRssBytes", s.peakRssBytes},
                            {"levels", s.levels},
                            {"nanVoxelsReplaced", s.nanVoxelsReplaced},
                            {"backgroundRangeVoxels", s.backgroundRangeVoxels},
                            {"valueRange", s.valueRange},
                            {"fileWriteCpuSeconds", s.fileWriteCpuSeconds}};
        if (!s.ranks.empty()) j["ranks"] = ranksJson(s);
        std::cout << j.dump(2) << "\n";
        return 0;
    }
    logInfo(str("wrote ", a.get("output"), ": ", s.voxels, " voxels in ", s.seconds, " s (",
                double(s.voxels) / std::max(s.seconds, 1e-9) / 1e6, " M voxels/s), ", s.levels,
                " levels, active ", 100 * s.activeFraction, "%, ", formatBytes(s.bytesWritten),
                " written, peak memory ", formatBytes(s.peakRssBytes)));
    reportSparsity(s, o, a.get("output"));
    return 0;
}

/// What `info` says of a lossy background range.
std::string backgroundRangeText(const store::StoreManifest& m) {
    if (!m.backgroundRange) return "";
    return str("; values in ", rangeText(*m.backgroundRange), " stored as it (",
               m.backgroundRangeVoxels, " voxels, lossy)");
}

std::string triple(const std::array<double, 3>& v, const char* sep = " x ") {
    return str(v[0], sep, v[1], sep, v[2]);
}
std::string triple(const std::array<int64_t, 3>& v, const char* sep = " x ") {
    return str(v[0], sep, v[1], sep, v[2]);
}

/// Whether @p path is a file whose header describes its volume (MetaImage, NRRD, NIfTI).
bool describedByHeader(const std::string& path) {
    return fs::is_regular_file(path) && headerFormat(path) != HeaderFormat::None;
}

/// What `volcast info` says of an input file before conversion: what the converter would read.
void describeInput(const VolumeInfo& info) {
    std::cout << "input:        " << info.source << " (" << info.format << ", "
              << toString(info.dtype) << ")\n"
              << "dims:         " << triple(info.dims) << " voxels\n"
              << "spacing:      " << triple(info.spacingMm) << " mm\n"
              << "origin:       " << triple(info.originMm, ", ") << " mm (LPS)\n"
              << "direction:    ";
    for (int c = 0; c < 3; ++c)
        std::cout << (c ? "; " : "") << info.direction[size_t(c)] << ", "
                  << info.direction[size_t(3 + c)] << ", " << info.direction[size_t(6 + c)];
    std::cout << " (i; j; k axes)\n";
    for (const auto& [key, value] : info.metadata)
        std::cout << "  " << key << ": " << value << "\n";
}

/// A DICOM folder or file: the volumes it holds, then what the converter reads of the only one
/// (or of the one --series names; volume --volume, else 0, of a 4D series) when it can be read.
void describeDicom(const std::string& path, const Args& a) {
    const DicomScanResult scan = scanDicom({path});
    std::cout << describeDicomScan(scan);
    DicomOptions o = dicomOptions(a);
    if (!o.volume) o.volume = 0;
    const bool readable = scan.volumes.size() == 1 && scan.volumes[0].problem.empty() &&
                          scan.volumes[0].badFiles.empty() && scan.broken.empty();
    if (!readable && o.series.empty()) return;
    std::cout << "\n";
    describeInput(openDicom({path}, o)->info());
}

int runInfo(const Args& a) {
    applyVerbosity(a);
    if (a.positional.size() != 1)
        fail(ErrorCategory::Usage,
             "volcast info: expected one STORE, input file or DICOM folder (see 'volcast help "
             "info')");
    const std::string& path = a.positional[0];
    const bool store = std::filesystem::exists(fs::path(path) / store::MANIFEST_FILE);
    const InputKind kind = store ? InputKind::RawFamily : inputKind({path}, RawOptions{});
    if (kind == InputKind::Tiff || kind == InputKind::Hdf5) {
        InputOptions none;
        describeInput(openInput({path}, none)->info());
        return 0;
    }
    if (kind == InputKind::Dicom) {
        describeDicom(path, a);
        return 0;
    }
    if (describedByHeader(path)) {
        RawOptions o;
        if (a.has("volume"))
            o.volume = parseInteger(a.get("volume"), "--volume");
        else if (headerFormat(path) == HeaderFormat::Nifti)
            o.volume = 0;  // a 4D file: its first volume, and the count
        describeInput(openRawFamily(path, o)->info());
        return 0;
    }
    store::StoreReader reader(path);
    const store::StoreManifest& m = reader.manifest();
    if (a.has("json")) {
        auto j = nlohmann::json::parse(store::manifestJson(m, false));
        j["store"] = a.positional[0];
        std::cout << j.dump(2) << "\n";
        return 0;
    }
    std::string channels;
    for (auto c : m.channels)
        channels += str(channels.empty() ? "" : ", ", store::channelName(c), " (",
                        store::channelUnits(c, m.units), ")");
    std::cout << "store:        " << a.positional[0] << " (format version " << m.formatVersion
              << ")\n"
              << "source:       " << m.source << " (" << m.sourceFormat << ", " << m.sourceDType
              << ")\n"
              << "modality:     " << (m.modality.empty() ? "unknown" : m.modality) << ", units "
              << (m.units.empty() ? "unknown" : m.units) << "\n"
              << "dims:         " << triple(m.dims) << " voxels\n"
              << "spacing:      " << triple(m.spacingMm) << " mm\n"
              << "origin:       " << triple(m.originMm, ", ") << " mm\n"
              << "bricks:       " << m.brickSize << "^3 voxels, chunks of " << triple(m.chunkBricks)
              << " bricks\n"
              << "channels:     " << channels << "\n"
              << "gradient:     " << m.gradientEstimator
              << (m.gradientEstimator == "adaptive" ? str(", noise sigma ", m.gradientNoiseSigma)
                                                    : "")
              << " (" << m.gradientBoundary << ")\n"
              << "background:   "
              << (m.background ? str(*m.background, " (inactive)") : std::string("none (dense)"))
              << backgroundRangeText(m) << "\n"
              << "value range:  " << m.valueRange[0] << " .. " << m.valueRange[1] << "\n";
    std::cout << "levels:\n";
    for (const auto& l : m.levels) {
        const double active = double(l.activeVoxels) / double(l.layout.voxelCount());
        std::cout << "  L" << l.layout.level << "  " << triple(l.layout.dims) << "  spacing "
                  << triple(l.spacingMm) << " mm  bricks " << l.nonEmptyBricks << "/"
                  << l.layout.brickCount() << " non-empty  chunks " << l.chunkFiles.size() << "/"
                  << l.layout.chunkCount() << "  active " << 100 * active << "%  |grad| "
                  << l.gradientMagnitudeRange[0] << " .. " << l.gradientMagnitudeRange[1] << "\n";
    }
    return 0;
}

/// One line per store, then its problems and notes, indented.
void printVerifyReport(const std::string& store, const store::VerifyReport& r, double seconds) {
    std::cout << store << ": " << (r.ok() ? "ok" : str("damaged, ", r.problems.size(), " problems"))
              << " (format " << r.formatVersion << ", " << r.filesChecked << " files, "
              << formatBytes(r.bytesChecked) << " checked in "
              << str(std::fixed, std::setprecision(2), seconds) << " s)\n";
    for (const auto& p : r.problems) std::cout << "  problem: " << p << "\n";
    for (const auto& n : r.notes) std::cout << "  note: " << n << "\n";
}

int runVerify(const Args& a) {
    applyVerbosity(a);
    if (a.positional.empty())
        fail(ErrorCategory::Usage, "volcast verify: expected STORE... (see 'volcast help verify')");
    bool allOk = true;
    nlohmann::json all = nlohmann::json::array();
    for (const std::string& store : a.positional) {
        const auto t0 = std::chrono::steady_clock::now();
        const store::VerifyReport r = store::verifyStore(store);
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        allOk = allOk && r.ok();
        if (!a.has("json")) {
            printVerifyReport(store, r, seconds);
            continue;
        }
        all.push_back({{"store", store},
                       {"ok", r.ok()},
                       {"formatVersion", r.formatVersion},
                       {"filesChecked", r.filesChecked},
                       {"bytesChecked", r.bytesChecked},
                       {"seconds", seconds},
                       {"problems", r.problems},
                       {"notes", r.notes}});
    }
    if (a.has("json")) std::cout << all.dump(2) << "\n";
    return allOk ? 0 : 1;
}

int runExport(const Args& a) {
    applyVerbosity(a);
    if (a.positional.size() != 1 || !a.has("output"))
        fail(ErrorCategory::Usage, "volcast export: expected STORE -o FILE.vdb");
    store::StoreReader reader(a.positional[0]);
    const int level = int(parseInteger(a.getOr("level", "0"), "--level"));
    if (level < 0 || size_t(level) >= reader.manifest().levels.size())
        fail(ErrorCategory::Usage, "--level ", level, ": the store has levels 0..",
             reader.manifest().levels.size() - 1);
    OutputPath out(a.get("output"), a.has("force"));
    reader.exportVdb(level, out.temp());
    out.commit();
    logInfo(str("wrote ", a.get("output"), " (level ", level, ")"));
    return 0;
}


/// A thresholded transfer function (paper Fig. 4(b)) for CT in HU: below 300 HU the skin is
/// picked out by its gradient, above it bone by its density.
const char* DEMO_TF = R"({
  "type": "thresholded",
  "threshold": 300,
  "data": {"points": [{"x": 300, "rgba": [0.9, 0.85, 0.75, 0.0]},
                      {"x": 700, "rgba": [0.95, 0.9, 0.8, 0.6]},
                      {"x": 1200, "rgba": [1.0, 1.0, 0.95, 0.9]}]},
  "gradient": {"points": [{"x": 0, "rgba": [0.9, 0.6, 0.5, 0.0]},
                          {"x": 100, "rgba": [0.9, 0.6, 0.5, 0.0]},
                          {"x": 400, "rgba": [0.95, 0.65, 0.55, 0.15]}]},
  "shading": {"model": "phong", "ambient": 0.25, "diffuse": 0.7, "specular": 0.25,
              "shininess": 24}
})";

/// The world-space centre and diagonal of level 0's box (for the orbit camera).
std::pair<Vec3d, double> worldBounds(const store::StoreManifest& m) {
    const Affine& t = m.levels[0].indexToWorld;
    Vec3d lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    for (int c = 0; c < 8; ++c) {
        const Vec3d p{(c & 1) ? m.dims[0] - 0.5 : -0.5, (c & 2) ? m.dims[1] - 0.5 : -0.5,
                      (c & 4) ? m.dims[2] - 0.5 : -0.5};
        const Vec3d w = transformPoint(t, p);
        for (int a = 0; a < 3; ++a) {
            lo[size_t(a)] = std::min(lo[size_t(a)], w[size_t(a)]);
            hi[size_t(a)] = std::max(hi[size_t(a)], w[size_t(a)]);
        }
    }
    const Vec3d centre{(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
    const double diagonal = std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) +
                                      (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                                      (hi[2] - lo[2]) * (hi[2] - lo[2]));
    return {centre, diagonal};
}

/// A number as the help text and the parser's default show it ("0.5", "16").
std::string number(double v) {
    return str(v);
}

}  // namespace

RenderSettings renderSettings(const Args& a, const store::StoreManifest& m) {
    const RenderSettings d;  // the defaults
    RenderSettings s;
    s.width = int(parseInteger(a.getOr("width", number(d.width)), "--width"));
    s.height = int(parseInteger(a.getOr("height", std::to_string(s.width)), "--height"));
    if (s.width < 1 || s.height < 1 || s.width > 16384 || s.height > 16384)
        fail(ErrorCategory::Usage, "--width/--height must be in 1..16384");
    if (a.has("camera")) {
        s.camera = loadCamera(a.get("camera"));
    } else {
        const auto [centre, diagonal] = worldBounds(m);
        const double zoom = parseNumber(a.getOr("zoom", "1"), "--zoom");
        if (!(zoom > 0)) fail(ErrorCategory::Usage, "--zoom must be positive");
        s.camera = orbitCamera(centre, diagonal, parseNumber(a.getOr("azimuth", "0"), "--azimuth"),
                               parseNumber(a.getOr("elevation", "0"), "--elevation"), zoom);
    }
    s.stepVoxels = parseNumber(a.getOr("step", number(d.stepVoxels)), "--step");
    if (!(s.stepVoxels >= 1e-3 && s.stepVoxels <= 64))
        fail(ErrorCategory::Usage, "--step must be in [0.001, 64] voxels");
    s.gradient = parseGradientMode(a.getOr("gradient", toString(d.gradient)));
    s.gradientDistance = parseNumber(a.getOr("gradient-distance", number(d.gradientDistance)),
                                     "--gradient-distance");
    // Below ~1e-3 voxel the central difference of float data is cancellation noise.
    if (!(s.gradientDistance >= 1e-3 && s.gradientDistance <= 8))
        fail(ErrorCategory::Usage, "--gradient-distance must be in [0.001, 8] voxels");
    s.sphereSamples =
        int(parseInteger(a.getOr("sphere-samples", number(d.sphereSamples)), "--sphere-samples"));
    s.sphereRadius =
        parseNumber(a.getOr("sphere-radius", number(d.sphereRadius)), "--sphere-radius");
    s.jitter = a.has("jitter");
    s.opacityCorrection = !a.has("no-opacity-correction");
    s.filter = parseTextureFilter(a.getOr("filter", toString(d.filter)));
    s.ertThreshold = parseNumber(a.getOr("ert", number(d.ertThreshold)), "--ert");
    if (!(s.ertThreshold > 0 && s.ertThreshold <= 1))
        fail(ErrorCategory::Usage, "--ert must be in (0, 1]");
    s.atlasFormat = parseAtlasFormat(a.getOr("atlas-format", toString(d.atlasFormat)));
    const std::string lod = a.getOr("lod", d.lod == LOD_AUTO ? "auto" : number(d.lod));
    s.lod = lod == "auto" ? LOD_AUTO : int(parseInteger(lod, "--lod"));
    if (s.lod != LOD_AUTO && (s.lod < 0 || size_t(s.lod) >= m.levels.size()))
        fail(ErrorCategory::Usage, "--lod ", lod, ": 'auto' or a level of this store (0..",
             m.levels.size() - 1, ")");
    if (a.has("background")) {
        const auto parts = splitList(a.get("background"), ',');
        if (parts.size() != 4) fail(ErrorCategory::Usage, "--background: expected R,G,B,A");
        for (size_t i = 0; i < 4; ++i) {
            s.background[i] = parseNumber(parts[i], "--background");
            if (!(s.background[i] >= 0 && s.background[i] <= 1))
                fail(ErrorCategory::Usage, "--background: components must be in [0, 1]");
        }
    }
    return s;
}

bool validationWanted(const Args& a) {
    const char* env = std::getenv("VOLCAST_VALIDATION");
    return a.has("validation") || (env ? std::string(env) == "1" : VOLCAST_VALIDATION_DEFAULT != 0);
}

vk::StreamingOptions streamingOptions(const Args& a) {
    vk::StreamingOptions o;
    if (a.has("gpu-budget")) o.gpuBudget = parseBytes(a.get("gpu-budget"), "--gpu-budget");
    if (a.has("host-budget")) o.hostBudget = parseBytes(a.get("host-budget"), "--host-budget");
    return o;
}

/// What `render --stats` writes of a frame's account.
nlohmann::json statsJson(const RenderStats& st, const RenderSettings& s) {
    nlohmann::json j = {{"backend", st.backend},
                        {"device", st.device},
                        {"width", s.width},
                        {"height", s.height},
                        {"gradient", toString(s.gradient)},
                        {"stepVoxels", s.stepVoxels},
                        {"level", st.level},
                        {"lod", s.lod == LOD_AUTO ? "auto" : std::to_string(s.lod)}};
    if (st.backend != "vulkan") return j;
    j["filter"] = st.filter;
    j["bricks"] = {{"volume", st.bricks},
                   {"inFrustum", st.bricksInFrustum},
                   {"prefetched", st.bricksPrefetched},
                   {"visibleUnderTf", st.bricksVisible},
                   {"constant", st.bricksConstant},
                   {"transparent", st.bricksTransparent},
                   {"requested", st.bricksRequested},
                   {"loadedFromDisk", st.bricksLoaded},
                   {"uploaded", st.bricksUploaded},
                   {"evicted", st.bricksEvicted},
                   {"residentAtEnd", st.bricksResident}};
    j["bytesRead"] = st.bytesRead;
    j["bytesUploaded"] = st.uploadBytes;
    j["passes"] = st.passes;
    j["coarserFallback"] = false;  // every frame is exact at its level (no preview mode here)
    j["atlas"] = {{"format", toString(s.atlasFormat)},
                  {"slots", st.atlasSlots},
                  {"bytes", st.atlasBytes},
                  {"gpuBudget", st.gpuBudget},
                  {"hostBudget", st.hostBudget}};
    j["ms"] = {{"io", st.ioMs}, {"upload", st.uploadMs}, {"gpu", st.gpuMs}, {"total", st.totalMs}};
    const RendererMemory& mem = st.memory;
    if (st.backend == "vulkan")
        j["memory"] = {{"atlas", mem.atlas},
                       {"skipMap", mem.skipMap},
                       {"pageTable", mem.pageTable},
                       {"rayStates", mem.rayStates},
                       {"output", mem.output},
                       {"tables", mem.tables},
                       {"deviceLocal", mem.deviceLocal()},
                       {"hostVisible", mem.hostVisible}};
    return j;
}

std::unique_ptr<vk::Context> sceneContext(const Args& a) {
    const std::string backend = a.getOr("backend", "vulkan");
    if (backend == "reference") return nullptr;
    if (backend != "vulkan")
        fail(ErrorCategory::Usage, "--backend: '", backend, "' (vulkan or reference)");
    auto context =
        std::make_unique<vk::Context>(vk::DeviceChoice{a.getOr("device", "")}, validationWanted(a));
    logInfo(str("rendering on ", context->deviceName()));
    return context;
}

std::unique_ptr<Renderer> sceneRenderer(const Args& a, vk::Context* context,
                                        store::StoreReader& reader, const TransferFunction& tf,
                                        const RenderSettings& s) {
    if (!context) return std::make_unique<ReferenceRenderer>(reader, tf, s);
    return std::make_unique<vk::VolumeRenderer>(*context, reader, tf, s, streamingOptions(a));
}

void addSamplingJson(nlohmann::json& j, const RenderStats& st, const RenderSettings& s,
                     const store::StoreManifest& m, const TransferFunction& tf) {
    // The world lengths behind the image (the sampling contract), for the level rendered.
    const double base = baseVoxelMm(m.levels[0].indexToWorld);
    const double seconds = st.totalMs / 1e3;
    j["stepMm"] = raySampling(s, base, st.level, tf.unitDistanceMm).stepMm;
    j["opacityUnitMm"] = tf.unitDistanceMm.value_or(base);
    j["samples"] = st.samples;
    j["seconds"] = seconds;
    j["samplesPerSecond"] = double(st.samples) / std::max(seconds, 1e-9);
}

TransferFunction sceneTransferFunction(const Args& a) {
    return a.has("tf") ? loadTransferFunction(a.get("tf"))
                       : parseTransferFunction(DEMO_TF, "built-in CT TF");
}

namespace {

int renderToFile(const std::string& storePath, const Args& a, const TransferFunction& tf) {
    store::StoreReader reader(storePath);
    const RenderSettings s = renderSettings(a, reader.manifest());
    const std::string backend = a.getOr("backend", "vulkan");
    std::unique_ptr<vk::Context> context = sceneContext(a);
    std::unique_ptr<Renderer> renderer = sceneRenderer(a, context.get(), reader, tf, s);
    RenderStats stats;
    const Image image = renderer->render(s.camera, &stats);
    nlohmann::json j = statsJson(stats, s);
    if (context && a.has("lod-error") && stats.level > 0) {
        // The price of the level of detail: the same view at full resolution.
        RenderSettings full = s;
        full.lod = 0;
        vk::VolumeRenderer fine(*context, reader, tf, full, streamingOptions(a));
        const ImageDifference d = compareImages(image, fine.render(s.camera));
        j["lodErrorVsLevel0"] = {{"rmse", d.rmse}, {"maxAbs", d.maxAbs}};
    }
    if (context && context->validationErrors() > 0)
        fail(ErrorCategory::Vulkan, context->validationErrors(),
             " Vulkan validation errors; the last: ", context->lastValidationMessage());
    writeImage(image, a.get("output"), a.has("force"));
    addSamplingJson(j, stats, s, reader.manifest(), tf);
    const double seconds = stats.totalMs / 1e3;
    if (a.has("stats")) writeTextFile(a.get("stats"), j.dump(2) + "\n", true);
    logInfo(str("wrote ", a.get("output"), " (", s.width, "x", s.height, ", level ", stats.level,
                ", ", stats.samples, " samples in ", seconds, " s, ", backend, ")"));
    return 0;
}

int runRender(const Args& a) {
    applyVerbosity(a);
    if (a.positional.size() != 1 || !a.has("output"))
        fail(ErrorCategory::Usage, "volcast render: expected STORE -o IMAGE (see 'volcast help render')");
    return renderToFile(a.positional[0], a, sceneTransferFunction(a));
}

int runView(const Args& a) {
    applyVerbosity(a);
    if (a.positional.size() != 1)
        fail(ErrorCategory::Usage, "volcast view: expected STORE (see 'volcast help view')");
    view::ViewerOptions o;
    o.store = a.positional[0];
    o.tf = sceneTransferFunction(a);
    {
        store::StoreReader reader(o.store);
        o.settings = renderSettings(a, reader.manifest());
    }
    o.streaming = streamingOptions(a);
    o.streaming.maxUploadsPerPass = parseInteger(a.getOr("uploads-per-pass", "64"), "--uploads-per-pass");
    if (o.streaming.maxUploadsPerPass < 1)
        fail(ErrorCategory::Usage, "--uploads-per-pass must be at least 1");
    o.device = a.getOr("device", "");
    o.validation = validationWanted(a);
    if (a.has("script")) o.script = a.get("script");
    o.screenshotDir = a.getOr("screenshot-dir", ".");
    o.passesPerFrame = int(parseInteger(a.getOr("passes", "2"), "--passes"));
    if (o.passesPerFrame < 1 || o.passesPerFrame > 1000)
        fail(ErrorCategory::Usage, "--passes must be in 1..1000");
    const int errors = view::runViewer(o);
    if (errors > 0) fail(ErrorCategory::Vulkan, errors, " Vulkan validation errors in the viewer");
    return 0;
}

int runCompare(const Args& a) {
    applyVerbosity(a);
    if (a.positional.size() != 2)
        fail(ErrorCategory::Usage, "volcast compare: expected two images (see 'volcast help compare')");
    const Image x = readImage(a.positional[0]), y = readImage(a.positional[1]);
    const ImageDifference d = compareImages(x, y);
    const double db = psnr(d), ssim = structuralSimilarity(x, y);
    if (a.has("diff")) {
        Image diff = x;
        for (size_t i = 0; i < diff.rgba.size(); i += 4) {
            double e = 0;
            for (size_t c = 0; c < 4; ++c) e = std::max(e, std::fabs(double(x.rgba[i + c]) - double(y.rgba[i + c])));
            const float v = float(std::min(1.0, e * parseNumber(a.getOr("diff-scale", "10"), "--diff-scale")));
            diff.rgba[i] = v, diff.rgba[i + 1] = v, diff.rgba[i + 2] = v, diff.rgba[i + 3] = 1;
        }
        writeImage(diff, a.get("diff"), true);
    }
    if (a.has("json")) {
        nlohmann::json j = {{"rmse", d.rmse}, {"maxAbs", d.maxAbs}, {"worst", {d.worstX, d.worstY}},
                            {"psnr", std::isfinite(db) ? nlohmann::json(db) : nlohmann::json("inf")},
                            {"ssim", ssim}};
        std::cout << j.dump(2) << "\n";
    } else {
        std::cout << "rmse " << d.rmse << "  max abs " << d.maxAbs << " at (" << d.worstX << ", "
                  << d.worstY << ")  psnr " << db << " dB  ssim " << ssim << "\n";
    }
    const double tolerance = parseNumber(a.getOr("max-abs", "inf"), "--max-abs");
    return d.maxAbs <= tolerance ? 0 : 1;
}

/// The demo's contact sheet: the phantom under each of the paper's classifications
/// (tools/tf/demo/*.json, embedded), jittered, captioned, side by side in one PNG.
void renderDemoSheet(const fs::path& storePath, const fs::path& output) {
    static const std::pair<const char*, const char*> CAPTIONS[] = {
        {"1-data", "data (Fig. 3a)"},
        {"2-gradient", "gradient (Fig. 3b)"},
        {"3-thresholded", "thresholded (Fig. 4b)"},
        {"4-2d-weighted", "2D weighted (Fig. 5)"},
        {"5-curvature", "curvature (Fig. 6)"}};
    store::StoreReader reader(storePath);
    Args view;
    for (const auto& [key, value] : {std::pair{"width", "256"},
                                     {"azimuth", "30"},
                                     {"elevation", "15"},
                                     {"zoom", "1.5"},
                                     {"jitter", "1"}})
        view.set(key, value);
    const RenderSettings s = renderSettings(view, reader.manifest());
    vk::Context context(vk::DeviceChoice{}, validationWanted(Args{}));
    std::vector<view::Panel> panels;
    for (const auto& [name, caption] : CAPTIONS)
        for (const demo::Embedded& e : demo::EMBEDDED)
            if (std::string(e.name) == name) {
                const TransferFunction tf =
                    parseTransferFunction(e.text, str("tools/tf/demo/", name, ".json"));
                panels.push_back({caption, vk::renderVulkan(context, reader, tf, s)});
            }
    CHECK_EQ(panels.size(), std::size(CAPTIONS));
    const Image sheet = view::contactSheet(panels, int(panels.size()));
    checkFinite(sheet, output.string());
    writeImage(sheet, output, /*force=*/true);
    logInfo(str("wrote ", output.string(), ": the phantom under each classification, on ",
                context.deviceName()));
}

int runDemo(const Args& a) {
    applyVerbosity(a);
    const fs::path dir = a.getOr("output", "volcast-demo");
    const int64_t n = parseInteger(a.getOr("size", "128"), "--size");
    fs::create_directories(dir);
    const fs::path storePath = dir / "shepp-logan.volcast";
    auto source = synth::makeSheppLogan(n);
    ConvertOptions o;
    o.background = -1000.0;
    o.force = true;
    const ConvertSummary s = convertToStore(*source, storePath, o);
    logInfo(str("converted the built-in Shepp-Logan phantom (", n, "^3) in ", s.seconds, " s"));
    Args info;
    info.positional.push_back(storePath.string());
    runInfo(info);
    renderDemoSheet(storePath, dir / "shepp-logan.png");
    return 0;
}

const std::vector<OptionSpec> COMMON = {
    {"quiet", 'q', "", "no progress bar or summary"},
    {"verbose", 'v', "", "more detail"},
};

std::vector<OptionSpec> withCommon(std::vector<OptionSpec> o) {
    o.insert(o.end(), COMMON.begin(), COMMON.end());
    return o;
}

/// How `render` and `view` measure lengths (render/RenderSettings.h's sampling contract).
const char* const SCENE_UNITS =
    "units:\n"
    "  Lengths along rays are world lengths (mm), the same in every direction, through\n"
    "  anisotropic, tilted and sheared voxels alike. --step counts the shortest voxel edge of\n"
    "  the rendered level (level 0: `volcast info`'s smallest spacing): 0.5 on a 0.98 x 0.98 x 5\n"
    "  mm CT is a 0.49 mm step along every ray at level 0; level l steps 2^l times further.\n"
    "  A transfer function's opacity is per unit of world length, its \"unitDistanceMm\" (default:\n"
    "  the shortest voxel edge, i.e. per voxel on isotropic scans), and each sample is corrected\n"
    "  for its step, so the image does not depend on --step but for sampling error.\n"
    "  --gradient-distance, --sphere-radius and a curvature TF's distance are in voxels of the\n"
    "  rendered level along each index axis; --lod auto compares world sizes (voxel and pixel).\n";

/// The scene options `render` and `view` share (renderSettings reads them): the same
/// options give the same image in both.
std::vector<OptionSpec> withScene(std::vector<OptionSpec> o) {
    static const RenderSettings D;  // the defaults the help states
    static const std::vector<OptionSpec> SCENE = {
        {"width", 0, "N", str("image width (default ", D.width, ")")},
        {"height", 0, "N", "image height (default: the width)"},
        {"camera", 0, "FILE.json", "camera (eye, target, up, fovYDeg | orthographicWidth)"},
        {"azimuth", 0, "DEG", "orbit camera: turn about the up axis (default 0: anterior)"},
        {"elevation", 0, "DEG", "orbit camera: raise the eye (default 0)"},
        {"zoom", 0, "F", "orbit camera: > 1 moves closer (default 1)"},
        {"tf", 0, "FILE.json", "transfer function (default: a thresholded CT bone/skin TF)"},
        {"step", 0, "VOXELS",
         str("sample spacing along rays, in shortest voxel edges (default ", D.stepVoxels,
             "; see units)")},
        {"gradient", 0, "MODE",
         "precomputed-cd6|precomputed-cd27|precomputed-adaptive|dynamic-cd6 (default)|spherical"},
        {"gradient-distance", 0, "D",
         str("dynamic-cd6: d of eq. 2 in voxels of the rendered level (default ",
             D.gradientDistance, ")")},
        {"sphere-samples", 0, "N", str("spherical: n of eq. 3 (default ", D.sphereSamples, ")")},
        {"sphere-radius", 0, "R",
         str("spherical: r of eq. 3 in voxels of the rendered level (default ", D.sphereRadius,
             ")")},
        {"ert", 0, "A", str("early ray termination opacity (default ", D.ertThreshold, ")")},
        {"filter", 0, "auto|shader|hardware",
         "GPU trilinear: auto (default: the texture unit where it filters in float: lavapipe with "
         "r32f/r16), exact in-shader, or texture unit"},
        {"jitter", 0, "", "deterministic per-pixel sample offset (no wood-grain rings)"},
        {"no-opacity-correction", 0, "",
         "take TF opacities per sample, whatever the step (for comparison)"},
        {"background", 0, "R,G,B,A", "background colour (default 0,0,0,0)"},
        {"device", 0, "N|NAME", "Vulkan device (default: the first discrete GPU, else the first)"},
        {"validation", 0, "", "enable Vulkan validation layers (also VOLCAST_VALIDATION=1)"},
        {"lod", 0, "auto|N", "pyramid level: auto (default: voxels no larger than a pixel) or N"},
        {"atlas-format", 0, "r32f|r16f|r16|r8",
         "GPU density texels (default r32f; narrower: less memory, quantised)"},
        {"gpu-budget", 0, "BYTES",
         "atlas memory, e.g. 256MiB (default: half the device, <= 2 GiB)"},
        {"host-budget", 0, "BYTES",
         "chunk and decoded-brick caches in RAM, e.g. 1GiB (default: RAM/4, <= 4 GiB)"},
    };
    // A command's own description of an option wins (bench's per-benchmark defaults).
    for (const OptionSpec& scene : SCENE)
        if (std::none_of(o.begin(), o.end(),
                         [&](const OptionSpec& own) { return own.name == scene.name; }))
            o.push_back(scene);
    return withCommon(o);
}

}  // namespace

const std::vector<CommandSpec>& commands() {
    static const std::vector<CommandSpec> table = {
        {"convert",
         "Convert a volume into a volcast brick store (OpenVDB chunks + manifest).",
         "volcast convert INPUT... -o STORE [options]\n"
         "  INPUT: a DICOM folder (scanned recursively) or files, raw (.raw, .raw.gz, Open\n"
         "         SciVis names like skull_256x256x256_uint8.raw),\n"
         "         MetaImage (.mhd/.mha), NRRD (.nrrd/.nhdr), NIfTI (.nii, .nii.gz, .hdr),\n"
         "         a slice stack ('dir/quarter.%d'), TIFF (a multi-page or BigTIFF file, a\n"
         "         folder of .tif slices, several files, or 'dir/slice_%04d.tif'), HDF5\n"
         "         ('scan.h5' or 'scan.h5:/path/to/dataset'),\n"
         "         or synthetic:shepp-logan[:N] / synthetic:marschner-lobb[:N]",
         withCommon({
             {"output", 'o', "STORE", "the store folder to create"},
             {"force", 0, "", "replace an existing STORE"},
             {"dims", 0, "WxHxD", "raw: voxel dims (WxH for a slice stack)"},
             {"dtype", 0, "TYPE", "raw: uint8|int8|uint16|int16|uint32|int32|float32|float64"},
             {"spacing", 0, "X,Y,Z",
              "raw, TIFF, HDF5: voxel spacing in mm (default 1,1,1; spacing the file states "
              "wins)"},
             {"endian", 0, "little|big", "raw: byte order (default little)"},
             {"offset", 0, "BYTES", "raw: header bytes to skip (default 0)"},
             {"slice-range", 0, "FIRST:LAST",
              "slice stack, TIFF pattern: file numbers (default: detected)"},
             {"modality", 0, "CT|MR|...", "raw, TIFF, HDF5: modality metadata (CT implies HU)"},
             {"volume", 0, "T", "4D NIfTI or DICOM series: the volume to convert (0 is the first)"},
             {"series", 0, "UID|N", "DICOM: the volume to convert when several are found"},
             {"skip-bad-slices", 0, "", "DICOM: leave out corrupt slices (reported)"},
             {"fill-missing-slices", 0, "", "DICOM: fill missing slices with the background"},
             {"gradient", 0, "cd6|cd27|adaptive",
              "gradient estimator (default cd6; adaptive: noise-adaptive, one extra read pass)"},
             {"store-gradient", 0, "", "also store gradient vectors (Vec3f channel)"},
             {"brick-size", 0, "N", "brick edge in voxels, multiple of 8 (default 32)"},
             {"chunk-bricks", 0, "X,Y,Z", "bricks per chunk file (default 4,4,1)"},
             {"no-pyramid", 0, "", "store level 0 only"},
             {"compression", 0, "blosc|zip|none", "chunk file compression (default blosc)"},
             {"background", 0, "VALUE|none",
              "density of inactive voxels, exact match (default 0; -1000 for the phantom)"},
             {"background-below", 0, "VALUE",
              "values <= VALUE become the background (VALUE unless --background): lossy"},
             {"background-range", 0, "LO,HI",
              "values in [LO, HI] become the background (LO unless --background): lossy"},
             {"nan", 0, "error|background", "NaN/Inf voxels: fail (default) or replace"},
             {"host-budget", 0, "BYTES",
              "memory for the planes in flight, e.g. 2GiB (default: RAM/2)"},
             {"json", 0, "", "print the summary as JSON"},
         }),
         {"volcast convert scan_512x512x300_int16.raw -o scan.volcast --modality CT "
          "--background -1024",
          "volcast convert head.mhd -o head.volcast --gradient cd27",
          "volcast convert 'headsq/quarter.%d' --dims 64x64 --dtype uint16 --spacing 3.2,3.2,1.5 "
          "-o headsq.volcast"},
         runConvert},
        {"info",
         "Describe a brick store, an input file (MetaImage, NRRD, NIfTI, TIFF, HDF5) before "
         "conversion, "
         "or "
         "list the volumes of a DICOM folder (4D series: their count and what tells them apart).",
         "volcast info STORE|FILE|DICOM_DIR [--json]",
         withCommon(
             {{"json", 0, "", "machine-readable output (the manifest, without chunk lists)"},
              {"series", 0, "UID|N", "DICOM: the volume to describe when several are found"},
              {"volume", 0, "T", "4D NIfTI or DICOM series: the volume to describe (default 0)"}}),
         {"volcast info scan.volcast", "volcast info scan.volcast --json",
          "volcast info bold.nii.gz"},
         runInfo},
        {"verify",
         "Check a store copied between machines: every file's size and checksum against the "
         "manifest, and that each file holds the grids of its bricks.",
         "volcast verify STORE... [--json]",
         withCommon({{"json", 0, "",
                      "machine-readable output: per store ok, formatVersion, filesChecked, "
                      "bytesChecked, seconds, problems, notes"}}),
         {"volcast verify scan.volcast", "volcast verify /mnt/copy/*.volcast --json"},
         runVerify},
        {"export",
         "Write one level of a store as one ordinary .vdb (for scans that fit in RAM).",
         "volcast export STORE -o FILE.vdb [--level N]",
         withCommon({{"output", 'o', "FILE.vdb", "the file to write"},
                     {"level", 0, "N", "pyramid level (default 0)"},
                     {"force", 0, "", "replace an existing FILE"}}),
         {"volcast export scan.volcast -o scan.vdb && vdb_print -l scan.vdb"},
         runExport},
        {"render",
         "Render a store to an image (PNG or EXR).",
         "volcast render STORE -o IMAGE.png|IMAGE.exr [options]",
         withScene({
             {"output", 'o', "IMAGE", "the image to write (.png: 8-bit sRGB + alpha, .exr: float)"},
             {"force", 0, "", "replace an existing IMAGE"},
             {"backend", 0, "NAME",
              "vulkan (default) or reference (the double-precision CPU oracle)"},
             {"lod-error", 0, "", "with --stats: also render level 0 and report the difference"},
             {"stats", 0, "FILE.json", "write bricks, bytes, passes and timings"},
         }),
         {"volcast render head.volcast -o head.png --tf tools/tf/ct-bone.json",
          "volcast render head.volcast -o head.exr --azimuth 90 --gradient spherical"},
         runRender,
         SCENE_UNITS},
        {"view",
         "Interactive viewer: orbit, stream progressively, edit the transfer function.",
         "volcast view STORE [render's scene options] [--script FILE.json]",
         withScene({
             {"script", 0, "FILE.json",
              "timed actions (camera, tf, waitConverged, screenshot, quit; see docs/viewer.md)"},
             {"passes", 0, "N", "renderer passes per displayed frame (default 2)"},
             {"uploads-per-pass", 0, "N",
              "bricks uploaded per pass at most, so frames stay short (default 64)"},
             {"screenshot-dir", 0, "DIR", "where the s key writes screenshots (default .)"},
         }),
         {"volcast view head.volcast --tf tools/tf/ct-bone.json",
          "xvfb-run -a volcast view head.volcast --script script.json"},
         runView,
         SCENE_UNITS},
        {"compare",
         "Compare two images in linear float (RMSE, max abs error, PSNR, SSIM).",
         "volcast compare A.exr B.exr [--diff DIFF.png] [--max-abs E] [--json]",
         withCommon(
             {{"diff", 0, "FILE", "write |A - B| (max over channels) scaled by --diff-scale"},
              {"diff-scale", 0, "F", "diff image gain (default 10)"},
              {"max-abs", 0, "E", "exit 1 when the max abs difference exceeds E"},
              {"json", 0, "", "machine-readable output"}}),
         {"volcast compare gpu.exr reference.exr --diff diff.png"},
         runCompare},
        {"demo",
         "Convert the built-in Shepp-Logan phantom, describe it and render it under each "
         "classification of the paper (data, gradient, thresholded, 2D weighted, curvature) into "
         "one captioned PNG.",
         "volcast demo [-o DIR] [--size N]",
         withCommon({{"output", 'o', "DIR", "output folder (default volcast-demo)"},
                     {"size", 0, "N", "phantom edge in voxels (default 128)"}}),
         {"volcast demo"},
         runDemo},
        {"bench",
         "Benchmarks (see docs/benchmarks/): bench convert, dicom, render, stream, bricks, "
         "estimators, sweep.",
         "volcast bench convert [--sizes 512,1024] [--dir DIR] [--gradient cd6|cd27] [--ranks "
         "1,2]\n"
         "       volcast bench dicom DICOM_DIR [--dir DIR]   (against dcm2niix)\n"
         "       volcast bench render [--quick] [--device N]  (Vulkan against the reference)\n"
         "       volcast bench render STORE... [scene options] [--repeat N] [--vtk]  (first image\n"
         "         and later frames at these settings, against a converged reference and VTK)\n"
         "       volcast bench stream [--extents 256,512,1024,2048] [--dir DIR]  (out of core)\n"
         "       volcast bench bricks STORE... [--json]  (single-brick reads, cold and warm)\n"
         "       volcast bench estimators [--sizes 41,64,128] [--noise 0,0.01,0.03]  (gradient "
         "accuracy)\n"
         "       volcast bench sweep [STORE] [--quick] [-o DIR] [--tf TF]  (run time against "
         "error, Pareto plots)",
         withScene(withCommon(
             {{"sizes", 0, "N,N",
               "convert: cube edges of the generated uint16 volumes; estimators: Marschner-Lobb "
               "sizes (default 41,64,128)"},
              {"noise", 0, "S,S",
               "estimators: noise sigmas as fractions of the range (default 0,0.01,0.03)"},
              {"extents", 0, "N,N", "stream: cube edges of the generated sparse shells"},
              {"width", 0, "N", "stream: image size (default 1024); render STORE: image width"},
              {"dir", 0, "DIR", "scratch folder (default: the system temp folder)"},
              {"gradient", 0, "cd6|cd27|adaptive", "convert: gradient estimator (default cd6)"},
              {"ranks", 0, "N,N",
               "convert: also split each conversion over N MPI ranks (mpirun; builds with "
               "VOLCAST_MPI), with each rank's figures"},
              {"quick", 0, "",
               "render, sweep: a small sweep (64^3, 128^2) that runs in about a minute"},
              {"output", 'o', "DIR", "sweep: output folder (default volcast-sweep)"},
              {"force", 0, "", "sweep: replace an existing output folder"},
              {"tf", 0, "TF.json",
               "sweep: transfer function for STORE (default: a shaded ramp over its range); "
               "render STORE: as render's (default: the built-in CT TF)"},
              {"repeat", 0, "N",
               "convert: runs per size (default 3); render: timed frames per case (default 5; "
               "STORE: later frames, VTK's too); "
               "sweep: timed frames per setting (default 7, --quick 3)"},
              {"keep", 0, "", "render: keep the scratch folder (stores, peer images)"},
              {"vtk", 0, "",
               "render: also time VTK's fixed-point and GPU mappers (python3-vtk9, xvfb)"},
              {"device", 0, "N|NAME", "render: Vulkan device"},
              {"brick-size", 0, "N", "render: brick size of the stores (default 32)"},
              {"image-sizes", 0, "N,N",
               "render: image edges (default 512; --quick 128); sweep: the first (default 256; "
               "--quick 128)"},
              {"volume-sizes", 0, "N,N",
               "render: volume edges (default 256; --quick 64); sweep: the first (default 128; "
               "--quick 64)"},
              {"filter", 0, "auto|shader|hardware",
               "render: GPU trilinear filtering (default auto)"},
              {"step", 0, "VOXELS", "render: sample spacing (default 0.5)"},
              {"atlas-format", 0, "r32f|r16f|r16|r8", "render: GPU density texels (default r32f)"},
              {"only", 0, "TEXT", "render: only cases whose 'volume tf estimator' contains TEXT"},
              {"no-reference", 0, "",
               "render STORE: no converged reference (times only; it takes the longest)"},
              {"no-cell-skipping", 0, "",
               "render: no empty-space skipping inside bricks (to measure it)"},
              {"json", 0, "", "print results as JSON"}})),
         {"volcast bench convert --sizes 512,1024",
          "volcast bench dicom ../shared/data/ct_atcm_phantom_ge"},
         runBench},
    };
    return table;
}

}  // namespace volcast::cli
