#include "Bench.h"
#include "Commands.h"
#include "bench/Resources.h"

#include "converters/Convert.h"
#include "converters/dicom/DicomReader.h"
#include "converters/raw/RawReader.h"
#include "core/Error.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "core/System.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "render/Image.h"
#include "render/StoreTransferFunction.h"
#include "store/StoreReader.h"
#include "study/EstimatorAccuracy.h"
#include "study/Sweep.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <algorithm>
#include <optional>

#include <nlohmann/json.hpp>

#include <unistd.h>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <random>

namespace fs = std::filesystem;

namespace volcast::cli {
namespace {

double now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

/// A CT-like uint16 test volume: a ball of nested shells with a smooth texture, zero (the
/// background) outside, so about 38% of the voxels are active.
void writeVolume(const fs::path& path, int64_t n) {
    std::ofstream out(path, std::ios::binary);
    std::vector<uint16_t> plane(size_t(n * n));
    const double c = 0.5 * double(n - 1);
    for (int64_t z = 0; z < n; ++z) {
        for (int64_t y = 0; y < n; ++y)
            for (int64_t x = 0; x < n; ++x) {
                const double dx = (x - c) / n, dy = (y - c) / n, dz = (z - c) / n;
                const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
                double v = 0;
                if (r < 0.45)
                    v = 1000 + 800 * std::cos(40 * r) + 150 * std::sin(0.3 * x) * std::cos(0.2 * y);
                plane[size_t(y * n + x)] = uint16_t(std::clamp(v, 0.0, 65535.0));
            }
        out.write(reinterpret_cast<const char*>(plane.data()), std::streamsize(plane.size() * 2));
    }
    if (!out) fail(ErrorCategory::Io, path.string(), ": cannot write the benchmark volume");
}

int64_t folderBytes(const fs::path& dir) {
    int64_t total = 0;
    for (const auto& e : fs::recursive_directory_iterator(dir))
        if (e.is_regular_file()) total += int64_t(e.file_size());
    return total;
}

/// Splits "a,b,c" and converts each item with @p parse(item) (which returns nullopt when the
/// item is invalid); Error(Usage) naming @p what and the item otherwise.
template <typename T, typename Parse>
std::vector<T> parseList(const std::string& list, const char* what, const char* expected,
                         const Parse& parse) {
    std::vector<T> out;
    for (size_t start = 0; start <= list.size();) {
        size_t at = list.find(',', start);
        if (at == std::string::npos) at = list.size();
        const std::string item = list.substr(start, at - start);
        const std::optional<T> v = parse(item);
        if (item.empty() || !v) fail(ErrorCategory::Usage, what, ": '", item, "' is not ", expected);
        out.push_back(*v);
        start = at + 1;
    }
    return out;
}

/// "512,1024" as numbers in 8..65536; Error(Usage) naming @p what otherwise.
std::vector<int64_t> parseSizes(const std::string& list, const char* what) {
    return parseList<int64_t>(list, what, "a size in 8..65536", [](const std::string& item) {
        char* end = nullptr;
        const long long v = std::strtoll(item.c_str(), &end, 10);
        return *end == '\0' && v >= 8 && v <= 65536 ? std::optional<int64_t>(v) : std::nullopt;
    });
}

/// "0,0.01" as finite numbers; Error(Usage) naming @p what otherwise.
std::vector<double> parseNumbers(const std::string& list, const char* what) {
    return parseList<double>(list, what, "a number", [](const std::string& item) {
        char* end = nullptr;
        const double v = std::strtod(item.c_str(), &end);
        return *end == '\0' && std::isfinite(v) ? std::optional<double>(v) : std::nullopt;
    });
}

/// --repeat as a count in 1..1000, @p fallback when absent; Error(Usage) otherwise.
int repeatCount(const Args& a, int fallback) {
    if (!a.has("repeat")) return fallback;
    const double n = parseNumbers(a.get("repeat"), "--repeat")[0];
    if (n < 1 || n > 1000 || n != std::floor(n))
        fail(ErrorCategory::Usage, "--repeat: ", a.get("repeat"), " is not a count in 1..1000");
    return int(n);
}

/// This binary in a child process, measured (runMeasured: its own peak RSS and CPU time).
ChildRun runSelf(const std::vector<std::string>& args, const fs::path& stdoutFile = {}) {
    return runMeasured(fs::read_symlink("/proc/self/exe").string(), args, stdoutFile);
}

/// A benchmark's scratch folder: --dir (default the system's temporary folder), created when it
/// does not exist yet.
fs::path scratchDir(const Args& a) {
    const fs::path dir = a.getOr("dir", fs::temp_directory_path().string());
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) fail(ErrorCategory::Io, dir.string(), ": cannot create the benchmark folder (", ec.message(), ")");
    return dir;
}

/// Writes the embedded file @p name (bench/Resources.h) to @p path; returns @p path.
fs::path writeEmbedded(const std::string& name, const fs::path& path) {
    for (const bench::Embedded& e : bench::EMBEDDED)
        if (e.name == name) {
            writeTextFile(path, e.text, /*force=*/true);
            return path;
        }
    fail(ErrorCategory::Internal, "no embedded file '", name, "'");
}

}  // namespace

/// volcast bench stream: the scale demonstration. Sparse nested shells of a fixed
/// physical size (512 mm) at growing extents, converted once, rendered at 1024^2 in a child
/// process under a 256 MiB atlas and a 1 GiB host cache; the largest also at full budget.
int benchStream(const Args& a) {
    const std::vector<int64_t> extents = parseSizes(a.getOr("extents", "256,512,1024,2048"), "--extents");
    const fs::path dir = scratchDir(a);
    const std::string size = a.getOr("width", "1024");
    const std::string tf = writeEmbedded("shells", dir / "shells.json").string();
    std::printf("%-6s %12s %9s %6s %9s %9s %12s %10s %10s %10s %10s\n", "extent", "dense", "convert s",
                "level", "in view", "uploaded", "bytes read", "peak RSS", "frame ms", "gpu ms", "passes");
    nlohmann::json results = nlohmann::json::array();
    for (size_t i = 0; i < extents.size(); ++i) {
        const int64_t n = extents[i];
        const fs::path store = dir / str("volcast-stream-", n, ".volcast");
        double convertSeconds = 0;
        if (!fs::exists(store)) {
            // Shells at 0.35, 0.6 and 0.85 of the half extent, 1.5% of the extent thick.
            const double c = 0.5 * double(n - 1), h = 0.5 * double(n), t = 0.015 * double(n);
            auto src = synth::makeFunctionSource(
                {n, n, n}, {512.0 / double(n), 512.0 / double(n), 512.0 / double(n)}, DType::UInt16,
                [=](int64_t x, int64_t y, int64_t z) {
                    const double r = std::sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c));
                    for (double f : {0.35, 0.6, 0.85})
                        if (std::fabs(r - f * h) < t) return 1000.0 + 20.0 * f;
                    return 0.0;
                },
                str("shells-", n));
            ConvertOptions o;
            o.background = 0.0;
            const double t0 = now();
            convertToStore(*src, store, o);
            convertSeconds = now() - t0;
        }
        auto renderOnce = [&](const std::string& name, std::vector<std::string> extra) {
            const fs::path img = dir / str("volcast-stream-", n, "-", name, ".exr");
            const fs::path stats = dir / str("volcast-stream-", n, "-", name, ".json");
            std::vector<std::string> args{"render", store.string(), "-o", img.string(), "--width", size,
                                          "--tf", tf, "--azimuth", "30", "--elevation", "20",
                                          "--stats", stats.string(), "--force", "-q"};
            args.insert(args.end(), extra.begin(), extra.end());
            const ChildRun r = runSelf(args);
            if (!r.succeeded())
                fail(ErrorCategory::Internal, "bench stream: the render of ", store.string(), " failed");
            std::ifstream in(stats);
            return std::make_tuple(r, nlohmann::json::parse(in), img);
        };
        auto [r, st, img] = renderOnce("budget", {"--gpu-budget", "256MiB", "--host-budget", "1GiB"});
        const double dense = double(n) * double(n) * double(n) * 2;
        std::printf("%-6lld %12s %9.1f %6d %9lld %9lld %12s %10s %10.0f %10.0f %10d\n", (long long)n,
                    formatBytes(int64_t(dense)).c_str(), convertSeconds, st["level"].get<int>(),
                    (long long)st["bricks"]["inFrustum"].get<int64_t>(),
                    (long long)st["bricks"]["uploaded"].get<int64_t>(),
                    formatBytes(st["bytesRead"].get<int64_t>()).c_str(), formatBytes(r.peakRssBytes).c_str(),
                    st["ms"]["total"].get<double>(), st["ms"]["gpu"].get<double>(), st["passes"].get<int>());
        std::fflush(stdout);
        nlohmann::json row = {{"extent", n}, {"denseBytes", dense}, {"convertSeconds", convertSeconds},
                              {"peakRssBytes", r.peakRssBytes}, {"wallSeconds", r.wallSeconds}, {"stats", st}};
        if (i + 1 == extents.size()) {
            // The same view with everything the device allows: the same image.
            auto [rf, stf, imgf] = renderOnce("full", {});
            const ImageDifference d = compareImages(readImage(img), readImage(imgf));
            std::printf("full budget (%s atlas): max abs difference %.3g, frame %.0f ms, peak RSS %s\n",
                        formatBytes(stf["atlas"]["bytes"].get<int64_t>()).c_str(), d.maxAbs,
                        stf["ms"]["total"].get<double>(), formatBytes(rf.peakRssBytes).c_str());
            row["fullBudget"] = {{"maxAbsDifference", d.maxAbs}, {"stats", stf}, {"peakRssBytes", rf.peakRssBytes}};
        }
        results.push_back(row);
    }
    if (a.has("json")) std::cout << results.dump(2) << "\n";
    return 0;
}

/// volcast bench dicom DIR: our conversion (gradients, pyramid, Blosc) against dcm2niix, the
/// peer a user would otherwise reach for, on the same folder in the same run: its default
/// uncompressed NIfTI, and its gzipped one (-z y) as the like-for-like compressed output.
int benchDicom(const Args& a) {
    if (a.positional.size() != 2)
        fail(ErrorCategory::Usage, "volcast bench dicom: expected a DICOM folder");
    const fs::path dir = scratchDir(a);
    const std::string input = a.positional[1];
    const int repeats = 3;
    const fs::path store = dir / "volcast-bench-dicom.volcast";
    const fs::path summary = dir / "volcast-bench-dicom.json";
    const fs::path niiDir = dir / "volcast-bench-dcm2niix";
    const bool havePeer = std::system("command -v dcm2niix >/dev/null 2>&1") == 0;
    struct Runs {
        std::vector<double> wall, cpu, fileWrite;
        int64_t peakRss = 0;
        void add(const ChildRun& r) {
            wall.push_back(r.wallSeconds);
            cpu.push_back(r.cpuSeconds);
            peakRss = std::max(peakRss, r.peakRssBytes);
        }
    } ours, peer, peerGz;
    std::vector<double> decode;
    for (int i = 0; i < repeats; ++i) {
        // The DICOM floor: scan the folder and decode every plane through the same source,
        // doing nothing else (no bricking, gradients, pyramid or store), in this process.
        const double t0 = now();
        {
            // Its report of ignored files is the conversion's to make, not the floor's.
            const Verbosity saved = verbosity();
            if (saved == Verbosity::Normal) setVerbosity(Verbosity::Quiet);
            auto src = openDicom({input});
            setVerbosity(saved);
            const auto& d = src->info().dims;
            std::vector<float> plane(size_t(d[0] * d[1]));
            for (int64_t z = 0; z < d[2]; ++z) src->readPlanes(1, plane.data());
        }
        decode.push_back(now() - t0);
        const ChildRun r =
            runSelf({"convert", input, "-o", store.string(), "--force", "-q", "--json"}, summary);
        if (!r.succeeded())
            fail(ErrorCategory::Internal, "bench: the conversion of ", input, " failed");
        ours.add(r);
        ours.fileWrite.push_back(
            nlohmann::json::parse(std::ifstream(summary)).at("fileWriteCpuSeconds").get<double>());
        if (havePeer) {
            for (const bool gz : {false, true}) {
                fs::remove_all(niiDir);
                fs::create_directories(niiDir);
                (gz ? peerGz : peer)
                    .add(runMeasured("/usr/bin/dcm2niix", {"-z", gz ? "y" : "n", "-o",
                                                          niiDir.string(), "-f", "out", input}));
            }
        }
    }
    auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
    };
    store::StoreReader reader(store);
    const double voxels = double(reader.manifest().levels[0].layout.voxelCount());
    std::printf("volcast convert: median %.2f s of %d (%.1f M voxels/s), %.2f s of CPU, peak RSS "
                "%s, %s written\n",
                median(ours.wall), repeats, voxels / median(ours.wall) / 1e6, median(ours.cpu),
                formatBytes(ours.peakRss).c_str(), formatBytes(folderBytes(store)).c_str());
    std::printf("  of which writing the chunk files (OpenVDB's serialisation and Blosc, the "
                "kernel's writes): at least %.2f s of CPU\n",
                median(ours.fileWrite));
    std::printf("scan + decode:   median %.2f s of %d (the DICOM part of the conversion: no "
                "bricking, no store; in process, no start-up)\n",
                median(decode), repeats);
    if (havePeer) {
        std::printf("dcm2niix:        median %.2f s of %d, %.2f s of CPU, peak RSS %s "
                    "(uncompressed NIfTI, its default; no gradients, no pyramid)\n",
                    median(peer.wall), repeats, median(peer.cpu), formatBytes(peer.peakRss).c_str());
        std::printf("dcm2niix -z y:   median %.2f s of %d, %.2f s of CPU (gzipped NIfTI)\n",
                    median(peerGz.wall), repeats, median(peerGz.cpu));
    } else {
        std::printf("dcm2niix: not installed (apt-get install dcm2niix)\n");
    }
    fs::remove_all(store);
    fs::remove(summary);
    fs::remove_all(niiDir);
    return 0;
}

struct PeerResult {
    double firstSeconds = 0;   ///< volume in memory to the first image
    double medianSeconds = 0;  ///< later frames
    std::vector<double> seconds;
    Image image;
};

/// RGB differences only (VTK's window has no meaningful alpha).
ImageDifference compareRgb(Image a, Image b) {
    for (Image* i : {&a, &b})
        for (size_t p = 3; p < i->rgba.size(); p += 4) i->rgba[p] = 1;
    return compareImages(a, b);
}

/// @p i rounded to 8 bits per channel, as VTK's peer images are (linear 8-bit PNG): so that
/// both sides carry the same quantisation when measured against a float reference.
Image quantised8(Image i) {
    for (float& v : i.rgba) v = std::round(std::clamp(v, 0.0f, 1.0f) * 255.0f) / 255.0f;
    return i;
}

/// Renders the scene with VTK's fixed-point or GPU mapper (tools/bench/vtk_peer.py under
/// Xvfb); nothing when VTK or Xvfb is missing.
std::optional<PeerResult> runVtkPeer(const fs::path& dir, store::StoreReader& reader,
                                     const TransferFunction& tf, const RenderSettings& s,
                                     const std::string& mapper, int frames = 5) {
    static const bool available =
        std::system("command -v xvfb-run >/dev/null 2>&1 && /usr/bin/python3 -c "
                    "'import vtkmodules.vtkRenderingVolumeOpenGL2' >/dev/null 2>&1") == 0;
    if (!available) {
        static bool said = false;
        if (!said) logWarning("VTK peer skipped: apt-get install python3-vtk9 xvfb xauth");
        said = true;
        return std::nullopt;
    }
    const auto& m = reader.manifest();
    const fs::path raw = dir / (reader.folder().filename().string() + ".raw");  // per volume
    if (!fs::exists(raw)) {
        const std::vector<float> values = reader.readLevel(0, store::Channel::Density);
        std::ofstream(raw, std::ios::binary)
            .write(reinterpret_cast<const char*>(values.data()), std::streamsize(values.size() * 4));
    }
    // The same world step and opacity unit (VTK's ScalarOpacityUnitDistance) as volcast's.
    const double base = baseVoxelMm(m.levels[0].indexToWorld);
    const TransferFunction bound = bindToStore(tf, m);
    nlohmann::json points = nlohmann::json::array();
    for (const auto& p : bound.data.points())
        points.push_back({p.x, p.rgba.r, p.rgba.g, p.rgba.b, p.rgba.a});
    nlohmann::json scene = {{"raw", raw.string()},
                            {"dims", m.dims},
                            {"spacing", m.spacingMm},
                            {"origin", m.originMm},
                            {"mapper", mapper},
                            {"width", s.width},
                            {"height", s.height},
                            {"eye", s.camera.eye},
                            {"target", s.camera.target},
                            {"up", s.camera.up},
                            {"fovYDeg", s.camera.fovYDeg},
                            {"stepMm", raySampling(s, base, 0, tf.unitDistanceMm).stepMm},
                            {"unitDistanceMm", tf.unitDistanceMm.value_or(base)},
                            {"points", points},
                            {"output", (dir / "peer.png").string()},
                            {"frames", frames}};
    if (tf.usesShading())
        scene["shading"] = {{"ambient", tf.shading.ambient}, {"diffuse", tf.shading.diffuse},
                            {"specular", tf.shading.specular}, {"shininess", tf.shading.shininess}};
    else
        scene["shading"] = nullptr;
    std::ofstream(dir / "scene.json") << scene.dump();
    const std::string script = writeEmbedded("vtk_peer", dir / "vtk_peer.py").string();
    const std::string cmd =
        "xvfb-run -a -s '-screen 0 2048x2048x24 +extension GLX -noreset' env "
        "LIBGL_ALWAYS_SOFTWARE=1 GALLIUM_DRIVER=llvmpipe LP_NUM_THREADS=2 VTK_SMP_MAX_THREADS=2 "
        "/usr/bin/python3 '" + script + "' '" + (dir / "scene.json").string() + "' > '" +
        (dir / "peer.json").string() + "' 2>/dev/null";
    if (std::system(cmd.c_str()) != 0) {
        logWarning(str("VTK peer (", mapper, ") failed"));
        return std::nullopt;
    }
    std::ifstream in(dir / "peer.json");
    std::string line, last;
    while (std::getline(in, line))
        if (!line.empty() && line[0] == '{') last = line;
    PeerResult r;
    const auto j = nlohmann::json::parse(last);
    r.firstSeconds = j.at("firstSeconds").get<double>();
    r.medianSeconds = j.at("medianSeconds").get<double>();
    r.seconds = j.at("seconds").get<std::vector<double>>();
    r.image = readImage(dir / "peer.png", /*pngIsLinear=*/true);
    return r;
}

/// The converged image's settings: the CPU reference at level 0, an eighth of the step, no
/// early termination (the image the benchmarks measure every renderer's error against).
RenderSettings convergedSettings(RenderSettings s) {
    s.lod = 0;
    s.stepVoxels /= 8;
    s.ertThreshold = 1.0;
    return s;
}

/// Unshaded samples per second (millions) of a bare sampling loop on lavapipe with 2 threads
/// (../shared/PLATFORM.md): the platform's floor the store benchmark reports its rate against.
constexpr double LAVAPIPE_FLOOR_MSAMPLES = 147.0;

struct Timed {
    double medianMs = 0, minMs = 0, maxMs = 0;  ///< GPU time (timestamps)
    double wallMs = 0;  ///< median frame wall time: rays set up, passes, image read back
    int64_t samples = 0;
    std::string device;
    Image image;
};

/// GPU frame time: the median of @p frames frames after a warm-up frame that uploads the
/// bricks; the image of the last.
Timed timeVolcast(vk::Context& context, store::StoreReader& reader, const RenderSettings& s,
                  const TransferFunction& tf, int frames) {
    vk::VolumeRenderer renderer(context, reader, tf, s);
    RenderStats stats;
    renderer.render(s.camera, &stats);
    std::vector<double> ms, wall;
    Timed t;
    for (int f = 0; f < frames; ++f) {
        t.image = renderer.render(s.camera, &stats);
        ms.push_back(stats.gpuMs);
        wall.push_back(stats.totalMs);
    }
    std::sort(ms.begin(), ms.end());
    std::sort(wall.begin(), wall.end());
    t.wallMs = wall[wall.size() / 2];
    t.medianMs = ms[ms.size() / 2];
    t.minMs = ms.front();
    t.maxMs = ms.back();
    t.samples = stats.samples;
    t.device = stats.device;
    return t;
}

/// One scene (a 1D data TF, the only kind VTK's mappers take; their gradients are their own)
/// rendered by VTK's fixed-point and GPU mappers and by volcast at several settings, all
/// measured against a converged image: the reference at 1/8 of the step without early
/// termination (VTK samples elsewhere along the rays than volcast, whose own reference shares
/// its sample positions). volcast renders at 0.5x-4x the step and with a later early
/// termination too (VTK's mappers stop later than volcast's default); the fastest of its
/// settings whose RMSE is no larger than a mapper's is the comparison at equal error. Like for
/// like: volcast's images are rounded to 8 bits as VTK's PNGs are, and times are frame wall
/// times on both sides (VTK: Render()), not GPU timestamps. @p t: the scene at @p s, timed.
void compareWithVtk(vk::Context& context, const fs::path& dir, store::StoreReader& reader,
                    const TransferFunction& tf, const RenderSettings& s, const Timed& t, int frames,
                    const std::string& volume, const char* tfName, nlohmann::json& results) {
    RenderSettings sc = convergedSettings(s);
    sc.background = {0, 0, 0, 1};
    const Image converged = renderReference(reader, tf, sc);
    struct Row {
        std::string name;
        double ms, rmse, maxAbs;
    };
    std::vector<Row> own;
    for (double ert : {s.ertThreshold, 0.999})
        for (double factor : {0.5, 1.0, 2.0, 4.0}) {
            RenderSettings sv = s;
            sv.stepVoxels = s.stepVoxels * factor;
            sv.ertThreshold = ert;
            const bool same = factor == 1.0 && ert == s.ertThreshold;
            const Timed tv = same ? t : timeVolcast(context, reader, sv, tf, frames);
            const ImageDifference e = compareRgb(quantised8(tv.image), converged);
            own.push_back({str("volcast step ", sv.stepVoxels, " ert ", ert), tv.wallMs,
                           e.rmse, e.maxAbs});
        }
    std::vector<Row> peers;
    for (const char* mapper : {"fixed", "gpu"}) {
        const auto peer = runVtkPeer(dir, reader, tf, s, mapper);
        if (!peer) continue;
        const ImageDifference pd = compareRgb(peer->image, converged);
        peers.push_back({mapper == std::string("fixed") ? "VTK fixed-point" : "VTK GPU (llvmpipe)",
                         1e3 * peer->medianSeconds, pd.rmse, pd.maxAbs});
    }
    for (const auto& rows : {own, peers})
        for (const Row& r : rows) {
            std::printf("%-18s %5d %-28s %-14s %10.1f %12s %10.2g %10.2g  %s\n",
                        volume.c_str(), s.width, r.name.c_str(), tfName, r.ms, "-",
                        r.rmse, r.maxAbs, "converged, wall ms");
            results.push_back({{"volume", volume}, {"size", s.width}, {"estimator", r.name},
                               {"tf", tfName}, {"wallMs", r.ms}, {"rmse", r.rmse},
                               {"maxAbs", r.maxAbs}, {"reference", "converged"}});
        }
    for (const Row& peer : peers) {
        const Row* best = nullptr;
        for (const Row& r : own)
            if (r.rmse <= peer.rmse && (!best || r.ms < best->ms)) best = &r;
        if (best)
            std::printf("  equal error: %s %.1f ms (rmse %.2g) against %s %.1f ms (rmse %.2g): "
                        "%.2fx the time\n", best->name.c_str(), best->ms, best->rmse,
                        peer.name.c_str(), peer.ms, peer.rmse, best->ms / peer.ms);
        else
            std::printf("  equal error: no volcast step here is as close as %s (rmse %.2g)\n",
                        peer.name.c_str(), peer.rmse);
    }
    std::fflush(stdout);
}

// --- bench render STORE: the defaults on real scans ------------------------------------------

struct Spread {
    double median = 0, min = 0, max = 0;
};

Spread spreadOf(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? Spread{} : Spread{v[v.size() / 2], v.front(), v.back()};
}

/// volcast on one store at the scene options' settings.
struct StoreRun {
    RenderSettings settings;
    double firstMs = 0;  ///< store opened to the first image in memory, in process
    RenderStats first;   ///< the first frame's account
    Image firstImage, lastImage;
    Spread wallMs, gpuMs;  ///< later frames (same camera)
    int64_t samples = 0;   ///< of a later frame
};

StoreRun runStore(vk::Context& context, const std::string& path, const Args& a,
                  const TransferFunction& tf, int frames) {
    StoreRun r;
    const double t0 = now();
    store::StoreReader reader(path);
    r.settings = renderSettings(a, reader.manifest());
    vk::VolumeRenderer renderer(context, reader, tf, r.settings, streamingOptions(a));
    r.firstImage = renderer.render(r.settings.camera, &r.first);
    r.firstMs = (now() - t0) * 1e3;
    std::vector<double> wall, gpu;
    RenderStats st;
    for (int f = 0; f < frames; ++f) {
        r.lastImage = renderer.render(r.settings.camera, &st);
        wall.push_back(st.totalMs);
        gpu.push_back(st.gpuMs);
    }
    r.wallMs = spreadOf(wall);
    r.gpuMs = spreadOf(gpu);
    r.samples = st.samples;
    return r;
}

/// Null without a converged image (--no-reference).
nlohmann::json errorJson(const Image& image, const Image& converged) {
    if (converged.rgba.empty()) return nullptr;
    const ImageDifference d = compareImages(image, converged);
    const ImageDifference d8 = compareRgb(quantised8(image), converged);
    return {
        {"rmse", d.rmse}, {"maxAbs", d.maxAbs}, {"rmseRgb8", d8.rmse}, {"maxAbsRgb8", d8.maxAbs}};
}

nlohmann::json spreadJson(const Spread& s) {
    return {{"medianMs", s.median}, {"minMs", s.min}, {"maxMs", s.max}};
}

/// volcast's row of the store benchmark: its first and later frames, their error, its rate.
nlohmann::json volcastJson(const StoreRun& r, const Image& converged) {
    const double msps = double(r.samples) / (r.gpuMs.median * 1e3);
    nlohmann::json j = {{"firstMs", r.firstMs},
                        {"firstStats", statsJson(r.first, r.settings)},
                        {"firstError", errorJson(r.firstImage, converged)},
                        {"later", spreadJson(r.wallMs)},
                        {"laterGpu", spreadJson(r.gpuMs)},
                        {"laterError", errorJson(r.lastImage, converged)},
                        {"samples", r.samples},
                        {"msamplesPerSecond", msps}};
    if (r.first.device.find("llvmpipe") != std::string::npos)
        j["floorRatio"] = msps / LAVAPIPE_FLOOR_MSAMPLES;
    return j;
}

/// VTK's fixed-point and GPU mappers on the same level-0 volume, camera, size, step and TF.
nlohmann::json vtkJson(const fs::path& dir, store::StoreReader& reader, const TransferFunction& tf,
                       const RenderSettings& s, int frames, const Image& converged) {
    nlohmann::json rows = nlohmann::json::array();
    for (const char* mapper : {"fixed", "gpu"}) {
        const auto peer = runVtkPeer(dir, reader, tf, s, mapper, frames);
        if (!peer) continue;
        std::vector<double> ms;
        for (double sec : peer->seconds) ms.push_back(sec * 1e3);
        nlohmann::json error = nullptr;
        if (!converged.rgba.empty()) {
            const ImageDifference d = compareRgb(peer->image, converged);
            error = {{"rmseRgb8", d.rmse}, {"maxAbsRgb8", d.maxAbs}};
        }
        rows.push_back({{"mapper", mapper},
                        {"firstMs", peer->firstSeconds * 1e3},
                        {"later", spreadJson(spreadOf(ms))},
                        {"error", error}});
    }
    return rows;
}

void printStoreRows(const std::string& store, const nlohmann::json& row) {
    auto line = [&](const std::string& who, double first, const nlohmann::json& later,
                    const nlohmann::json& error) {
        std::printf("%-28s %-16s %10.1f %10.1f %8.1f-%-8.1f %10.2g %10.2g\n", store.c_str(),
                    who.c_str(), first, later.at("medianMs").get<double>(),
                    later.at("minMs").get<double>(), later.at("maxMs").get<double>(),
                    error.is_null() ? NAN : error.at("rmseRgb8").get<double>(),
                    error.is_null() ? NAN : error.at("maxAbsRgb8").get<double>());
    };
    const auto& v = row.at("volcast");
    line("volcast", v.at("firstMs"), v.at("later"), v.at("laterError"));
    for (const auto& p : row.at("vtk"))
        line(p.at("mapper") == "fixed" ? "VTK fixed-point" : "VTK GPU", p.at("firstMs"),
             p.at("later"), p.at("error"));
    const std::string floor = v.contains("floorRatio") ? str(", ", v.at("floorRatio").get<double>(),
                                                             "x the lavapipe floor")
                                                       : "";
    const std::string reference =
        v.at("laterError").is_null()
            ? "no converged reference"
            : str("converged reference ", row.at("referenceSeconds").get<double>(), " s");
    std::printf("%-28s %.1f Msamples/s (GPU time)%s; %s\n", "",
                v.at("msamplesPerSecond").get<double>(), floor.c_str(), reference.c_str());
    std::fflush(stdout);
}

/// volcast bench render STORE...: the scene options' settings (render's defaults unless
/// given) on each store: the first image from opening the store, later frames, and each one's
/// error against the converged reference; with --vtk, VTK's mappers on the same scene.
int benchRenderStores(const Args& a) {
    vk::Context context(vk::DeviceChoice{a.getOr("device", "")}, false);
    const TransferFunction tf = sceneTransferFunction(a);
    const int frames = repeatCount(a, 5);
    const fs::path dir = scratchDir(a) / str("volcast-bench-render-", getpid());
    fs::create_directories(dir);
    std::printf("device: %s\n%-28s %-16s %10s %10s %17s %10s %10s\n", context.deviceName().c_str(),
                "store", "renderer", "first ms", "later ms", "later min-max", "rmse rgb8",
                "max rgb8");
    nlohmann::json results = nlohmann::json::array();
    for (size_t i = 1; i < a.positional.size(); ++i) {
        const std::string& path = a.positional[i];
        const StoreRun run = runStore(context, path, a, tf, frames);
        store::StoreReader reader(path);
        const double t0 = now();
        const Image converged = a.has("no-reference")
                                    ? Image{}
                                    : renderReference(reader, tf, convergedSettings(run.settings));
        nlohmann::json row = {{"store", path},
                              {"device", run.first.device},
                              {"width", run.settings.width},
                              {"height", run.settings.height},
                              {"tf", a.getOr("tf", "built-in CT TF")},
                              {"referenceSeconds", now() - t0},
                              {"volcast", volcastJson(run, converged)},
                              {"vtk", nlohmann::json::array()}};
        if (a.has("vtk") && tf.kind != TfKind::Data1D)
            logWarning("VTK peer skipped: its mappers take a 1D data TF only");
        if (a.has("vtk") && tf.kind == TfKind::Data1D) {
            RenderSettings level0 = run.settings;
            level0.lod = 0;  // VTK renders the full-resolution volume
            row["vtk"] = vtkJson(dir, reader, tf, level0, frames, converged);
        }
        printStoreRows(path, row);
        results.push_back(std::move(row));
    }
    if (a.has("keep"))
        std::printf("kept %s\n", dir.c_str());
    else
        fs::remove_all(dir);
    if (a.has("json")) std::cout << results.dump(2) << "\n";
    return 0;
}

/// volcast bench render: frame time (median of --repeat frames after a warm-up frame) and samples/s of the
/// Vulkan ray caster per estimator and transfer function, each with its error against the CPU
/// reference at the same settings.
int benchRender(const Args& a) {
    const bool quick = a.has("quick");
    const fs::path dir = scratchDir(a) /
                         str("volcast-bench-render-", getpid());
    fs::create_directories(dir);
    struct Volume {
        std::string name;
        std::unique_ptr<VolumeSource> source;
    };
    std::vector<Volume> volumes;
    for (int64_t n : parseSizes(a.getOr("volume-sizes", quick ? "64" : "256"), "--volume-sizes")) {
        volumes.push_back({str("marschner-lobb-", n), synth::makeMarschnerLobb(n)});
        if (!quick) volumes.push_back({str("shepp-logan-", n), synth::makeSheppLogan(n)});
    }
    std::vector<int> sizes;
    for (int64_t s : parseSizes(a.getOr("image-sizes", quick ? "128" : "512"), "--image-sizes"))
        sizes.push_back(int(s));
    struct Tf {
        const char* name;
        std::string json;
    };
    auto tfFor = [](const std::string& volume) {
        const bool ml = volume.rfind("marschner", 0) == 0;  // values 0..1 versus HU
        const std::string lo = ml ? "0.45" : "300", hi = ml ? "0.55" : "1000";
        const std::string glo = ml ? "0.5" : "100", ghi = ml ? "4" : "500";
        return std::vector<Tf>{
            {"data unshaded", R"({"type": "data", "data": {"points": [{"x": )" + lo +
                                  R"(, "rgba": [1, 1, 1, 0]}, {"x": )" + hi +
                                  R"(, "rgba": [1, 0.9, 0.8, 0.8]}]}, "shading": {"model": "none"}})"},
            {"data phong", R"({"type": "data", "data": {"points": [{"x": )" + lo +
                               R"(, "rgba": [1, 1, 1, 0]}, {"x": )" + hi +
                               R"(, "rgba": [1, 0.9, 0.8, 0.8]}]}})"},
            {"thresholded", R"({"type": "thresholded", "threshold": )" + lo +
                                R"(, "data": {"points": [{"x": )" + lo + R"(, "rgba": [1, 1, 1, 0]}, {"x": )" +
                                hi + R"(, "rgba": [1, 1, 1, 0.8]}]}, "gradient": {"points": [{"x": )" + glo +
                                R"(, "rgba": [0.9, 0.6, 0.5, 0]}, {"x": )" + ghi +
                                R"(, "rgba": [0.9, 0.6, 0.5, 0.3]}]}})"},
        };
    };
    vk::Context context(vk::DeviceChoice{a.getOr("device", "")}, false);
    const int frames = repeatCount(a, 5);
    std::printf("device: %s\n", context.deviceName().c_str());
    std::printf("%-18s %5s %-28s %-14s %10s %12s %10s %10s  %s\n", "volume", "size", "estimator",
                "tf", "median ms", "Msamples/s", "rmse", "max abs", "reference");
    nlohmann::json results = nlohmann::json::array();
    const int brickSize = int(parseSizes(a.getOr("brick-size", "32"), "--brick-size")[0]);
    const std::string only = a.getOr("only", "");
    const TextureFilter filter = parseTextureFilter(a.getOr("filter", "auto"));
    const double step =
        parseNumbers(a.getOr("step", str(RenderSettings{}.stepVoxels)), "--step")[0];
    if (!(step >= 1.0 / 64 && step <= 8)) fail(ErrorCategory::Usage, "--step must be in [1/64, 8] voxels");
    for (Volume& v : volumes) {
        ConvertOptions o;
        o.brickSize = brickSize;
        o.storeGradient = true;
        o.background = v.source->info().backgroundHint;
        if (!o.background) o.background.reset();
        const fs::path storePath = dir / (v.name + ".volcast");
        convertToStore(*v.source, storePath, o);
        store::StoreReader reader(storePath);
        const auto& m = reader.manifest();
        const Vec3d centre = transformPoint(m.levels[0].indexToWorld,
                                            {(m.dims[0] - 1) / 2.0, (m.dims[1] - 1) / 2.0, (m.dims[2] - 1) / 2.0});
        double diagonal = 0;
        for (int ax = 0; ax < 3; ++ax)
            diagonal += std::pow(double(m.dims[size_t(ax)]) * m.spacingMm[size_t(ax)], 2);
        for (int size : sizes)
            for (const Tf& tfSpec : tfFor(v.name))
                for (GradientMode g : {GradientMode::PrecomputedCd6, GradientMode::DynamicCd6,
                                       GradientMode::Spherical}) {
                    const TransferFunction tf = parseTransferFunction(tfSpec.json, tfSpec.name);
                    if (!tf.usesShading() && !tf.usesGradientMagnitude() && g != GradientMode::DynamicCd6)
                        continue;  // the estimator does not matter: run it once
                    if (!only.empty() && str(v.name, " ", tfSpec.name, " ", toString(g)).find(only) == std::string::npos)
                        continue;
                    RenderSettings s;
                    s.width = s.height = size;
                    s.lod = 0;  // full resolution, as the reference
                    s.stepVoxels = step;
                    s.gradient = g;
                    s.filter = filter;
                    s.atlasFormat = parseAtlasFormat(a.getOr("atlas-format", "r32f"));
                    s.cellSkipping = !a.has("no-cell-skipping");
                    s.camera = orbitCamera(centre, std::sqrt(diagonal), 30, 20, 1.0);
                    const Timed t = timeVolcast(context, reader, s, tf, frames);
                    const Image ref = renderReference(reader, tf, s);
                    const ImageDifference d = compareImages(t.image, ref);
                    const double msps = double(t.samples) / (t.medianMs * 1e3);
                    std::printf("%-18s %5d %-28s %-14s %10.1f %12.1f %10.2g %10.2g  %s\n", v.name.c_str(),
                                size, toString(g), tfSpec.name, t.medianMs, msps, d.rmse, d.maxAbs, "same");
                    std::fflush(stdout);
                    if (a.has("vtk") && tf.kind == TfKind::Data1D &&
                        (g == GradientMode::PrecomputedCd6 || !tf.usesShading()))
                        compareWithVtk(context, dir, reader, tf, s, t, frames, v.name, tfSpec.name, results);
                    results.push_back({{"volume", v.name}, {"size", size}, {"estimator", toString(g)},
                                       {"tf", tfSpec.name}, {"medianMs", t.medianMs},
                                       {"minMs", t.minMs}, {"maxMs", t.maxMs},
                                       {"samples", t.samples}, {"msamplesPerSecond", msps},
                                       {"rmse", d.rmse}, {"maxAbs", d.maxAbs}, {"reference", "same"},
                                       {"device", t.device}});
                }
    }
    if (a.has("keep")) std::printf("kept %s\n", dir.c_str());
    else fs::remove_all(dir);
    if (a.has("json")) std::cout << results.dump(2) << "\n";
    return 0;
}

/// volcast bench estimators: the estimator accuracy study (study/EstimatorAccuracy.h).
int benchEstimators(const Args& a) {
    study::StudyOptions o;
    if (a.has("sizes")) o.sizes = parseSizes(a.getOr("sizes", ""), "--sizes");
    if (a.has("noise")) o.noise = parseNumbers(a.getOr("noise", ""), "--noise");
    for (double n : o.noise)
        if (n < 0 || n > 1) fail(ErrorCategory::Usage, "--noise: ", n, " is not in [0, 1]");
    const auto rows = study::runEstimatorStudy(o, study::defaultMethods());
    const bool json = a.has("json");  // JSON only, for scripts
    if (!json)
        std::printf("%-5s %-6s %-20s %-5s %7s %7s %7s %7s %7s %7s %8s %7s %8s\n", "size", "noise",
                "estimator", "where", "points", "mean", "p95", "max", "|g|rel", "k err", "k p95",
                "fetch", "ns/est");
    nlohmann::json out = nlohmann::json::array();
    for (const auto& r : rows) {
        if (!json)
            std::printf("%-5lld %-6.3g %-20s %-5s %7zu %7.2f %7.2f %7.1f %7.3f %7.4f %8.4f %7d %8.1f\n",
                    (long long)r.size, r.noise, r.method.c_str(), r.where.c_str(), r.count,
                    r.meanDeg, r.p95Deg, r.maxDeg, r.meanRel, r.curvatureMeanAbs,
                    r.curvatureP95Abs, r.fetchesPerSample, r.nsPerEstimate);
        out.push_back({{"size", r.size}, {"noise", r.noise}, {"estimatedNoise", r.estimatedNoise},
                       {"method", r.method}, {"origin", r.origin}, {"where", r.where},
                       {"points", r.count}, {"meanDeg", r.meanDeg}, {"p95Deg", r.p95Deg},
                       {"maxDeg", r.maxDeg}, {"meanRelMagnitude", r.meanRel},
                       {"p95RelMagnitude", r.p95Rel}, {"curvatureMeanAbs", r.curvatureMeanAbs},
                       {"curvatureP95Abs", r.curvatureP95Abs}, {"fetchesPerSample", r.fetchesPerSample},
                       {"nsPerEstimate", r.nsPerEstimate}});
    }
    if (a.has("json")) std::cout << out.dump(2) << "\n";
    return 0;
}

/// The command line of this process, for the outputs that must say what produced them.
std::string commandLine() {
    std::ifstream in("/proc/self/cmdline", std::ios::binary);
    std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()), out;
    for (size_t start = 0; start < all.size();) {
        const size_t end = all.find('\0', start);
        std::string arg = all.substr(start, end - start);
        if (start == 0) arg = "volcast";
        out += (out.empty() ? "" : " ") + arg;
        start = end == std::string::npos ? all.size() : end + 1;
    }
    return out;
}

/// volcast bench sweep: run time against error for each setting (study/Sweep.h).
int benchSweep(const Args& a) {
    study::SweepOptions o;
    o.quick = a.has("quick");
    o.out = a.getOr("output", "volcast-sweep");
    o.force = a.has("force");
    o.scratch = scratchDir(a) / str("volcast-sweep-", getpid());
    if (a.positional.size() == 2) o.store = a.positional[1];
    else if (a.positional.size() > 2) fail(ErrorCategory::Usage, "volcast bench sweep: expected at most one store");
    if (a.has("tf")) {
        std::ifstream in(a.get("tf"));
        if (!in) fail(ErrorCategory::Io, a.get("tf"), ": cannot read the transfer function");
        o.tfJson.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    if (a.has("image-sizes")) o.imageSize = int(parseSizes(a.get("image-sizes"), "--image-sizes")[0]);
    if (a.has("volume-sizes")) o.volumeSize = parseSizes(a.get("volume-sizes"), "--volume-sizes")[0];
    if (a.has("repeat")) o.repeats = repeatCount(a, o.repeats);
    o.device = a.getOr("device", "");
    o.command = commandLine();
    struct Cleanup {
        fs::path dir;
        ~Cleanup() {
            std::error_code ec;
            fs::remove_all(dir, ec);
        }
    } cleanup{o.scratch};
    const study::SweepResult r = study::runSweep(o);
    std::printf("device: %s\n%-20s %-20s %-24s %9s %9s %9s %10s %8s %8s %7s %s\n", r.device.c_str(), "dataset",
                "factor", "value", "median ms", "min ms", "max ms", "rmse", "psnr dB", "max abs", "ssim", "pareto");
    for (const auto& p : r.points)
        std::printf("%-20s %-20s %-24s %9.1f %9.1f %9.1f %10.3g %8.1f %8.3g %7.4f %s\n", p.dataset.c_str(),
                    p.factor.c_str(), p.value.c_str(), p.medianMs, p.minMs, p.maxMs, p.rmse, p.psnr, p.maxAbs,
                    p.ssim, p.pareto ? "*" : "");
    std::printf("wrote %zu files to %s%s\n", r.written.size(), o.out.c_str(),
                r.plotted ? "" : " (no plots: gnuplot missing)");
    return 0;
}

/// One timed pass over @p bricks of level 0 in the given order.
struct BrickPass {
    double seconds = 0;
    int64_t bytesRead = 0;  ///< by the process (/proc/self/io rchar): files, page cache or disk
};

BrickPass readBricks(store::StoreReader& reader, const std::vector<store::Index3>& bricks) {
    std::vector<float> out;
    const int64_t read0 = processBytesRead();
    const double t0 = now();
    for (const store::Index3& b : bricks) reader.readBrick(0, store::Channel::Density, b, out);
    return {now() - t0, processBytesRead() - read0};
}

/// Single density bricks of level 0 in a seeded random order: once through a fresh reader (no
/// chunk file open yet; the operating system's page cache as it is) and once more through the
/// same reader (its chunk files open).
int benchBricks(const Args& a) {
    if (a.positional.size() < 2)
        fail(ErrorCategory::Usage, "volcast bench bricks: expected STORE...");
    nlohmann::json results = nlohmann::json::array();
    std::printf("%-40s %6s %8s %12s %12s %12s %12s\n", "store", "format", "bricks", "cold brick/s",
                "warm brick/s", "cold MB read", "warm MB read");
    for (size_t i = 1; i < a.positional.size(); ++i) {
        store::StoreReader reader(a.positional[i]);
        const store::LevelLayout& L = reader.manifest().levels[0].layout;
        std::vector<store::Index3> bricks;
        for (int64_t z = 0; z < L.bricks[2]; ++z)
            for (int64_t y = 0; y < L.bricks[1]; ++y)
                for (int64_t x = 0; x < L.bricks[0]; ++x)
                    if (!reader.brickSummary(0, {x, y, z}).empty) bricks.push_back({x, y, z});
        std::mt19937 rng(12345);
        std::shuffle(bricks.begin(), bricks.end(), rng);
        const BrickPass cold = readBricks(reader, bricks), warm = readBricks(reader, bricks);
        const double n = double(bricks.size());
        std::printf("%-40s %6d %8zu %12.0f %12.0f %12.1f %12.1f\n", a.positional[i].c_str(),
                    reader.manifest().formatVersion, bricks.size(), n / cold.seconds,
                    n / warm.seconds, double(cold.bytesRead) / 1e6, double(warm.bytesRead) / 1e6);
        results.push_back({{"store", a.positional[i]},
                           {"formatVersion", reader.manifest().formatVersion},
                           {"bricks", bricks.size()},
                           {"coldBricksPerSecond", n / cold.seconds},
                           {"warmBricksPerSecond", n / warm.seconds},
                           {"coldBytesRead", cold.bytesRead},
                           {"warmBytesRead", warm.bytesRead}});
    }
    if (a.has("json")) std::cout << results.dump(2) << "\n";
    return 0;
}

namespace {

/// `volcast convert RAW --json` split over @p ranks ranks by mpirun, the median of @p repeats
/// by wall time: its summary (every rank's figures) and "wallSeconds", mpirun's start included.
nlohmann::json splitConversion(const fs::path& raw, const fs::path& store, int ranks,
                               const std::string& gradient, int repeats, const fs::path& dir) {
#ifdef VOLCAST_MPIEXEC
    const fs::path json = dir / "volcast-bench-ranks.json";
    std::vector<nlohmann::json> runs;
    for (int i = 0; i < repeats; ++i) {
        const ChildRun r = runMeasured(
            VOLCAST_MPIEXEC,
            // Unbound: Open MPI would pin each rank to one core, and a rank's bricking runs on
            // every core it may use (TBB), as with one rank per node.
            {"--oversubscribe", "--allow-run-as-root", "--bind-to", "none", "-n",
             std::to_string(ranks), fs::read_symlink("/proc/self/exe").string(), "convert",
             raw.string(), "-o", store.string(), "--force", "-q", "--gradient", gradient, "--json"},
            json);
        if (!r.succeeded())
            fail(ErrorCategory::Internal, "bench: the conversion of ", raw.string(), " on ", ranks,
                 " ranks failed");
        std::ifstream in(json);
        runs.push_back(nlohmann::json::parse(in));
        runs.back()["wallSeconds"] = r.wallSeconds;
    }
    fs::remove(json);
    std::sort(runs.begin(), runs.end(), [](const nlohmann::json& x, const nlohmann::json& y) {
        return x["wallSeconds"].get<double>() < y["wallSeconds"].get<double>();
    });
    return runs[runs.size() / 2];
#else
    (void)raw, (void)store, (void)ranks, (void)gradient, (void)repeats, (void)dir;
    fail(ErrorCategory::Usage,
         "--ranks: this volcast was built without MPI (cmake -DVOLCAST_MPI=ON, "
         "or the mpi preset)");
#endif
}

/// One line per rank count, then one per rank: the split conversion's figures.
void printSplit(const nlohmann::json& run, int ranks, double voxels) {
    const double wall = run["wallSeconds"].get<double>();
    std::printf("  %d ranks: %.2f s wall (mpirun included), %.1f M voxels/s\n", ranks, wall,
                voxels / wall / 1e6);
    int r = 0;
    for (const auto& rank : run["ranks"])
        std::printf(
            "    rank %d: %.2f s, %lld chunks, %.1f M voxels/s, read %s, wrote %s, peak "
            "RSS %s\n",
            r++, rank["seconds"].get<double>(), (long long)rank["chunks"].get<int64_t>(),
            rank["voxelsPerSecond"].get<double>() / 1e6,
            formatBytes(rank["bytesRead"].get<int64_t>()).c_str(),
            formatBytes(rank["bytesWritten"].get<int64_t>()).c_str(),
            formatBytes(rank["peakRssBytes"].get<int64_t>()).c_str());
    std::fflush(stdout);
}

}  // namespace

int runBench(const Args& a) {
    if (!a.positional.empty() && a.positional[0] == "estimators") return benchEstimators(a);
    if (!a.positional.empty() && a.positional[0] == "sweep") return benchSweep(a);
    if (!a.positional.empty() && a.positional[0] == "dicom") return benchDicom(a);
    if (!a.positional.empty() && a.positional[0] == "render")
        return a.positional.size() > 1 ? benchRenderStores(a) : benchRender(a);
    if (!a.positional.empty() && a.positional[0] == "stream") return benchStream(a);
    if (!a.positional.empty() && a.positional[0] == "bricks") return benchBricks(a);
    if (a.positional.empty() || a.positional[0] != "convert")
        fail(ErrorCategory::Usage, "volcast bench: expected 'convert' or 'dicom' (see 'volcast help bench')");
    const std::vector<int64_t> sizes = parseSizes(a.getOr("sizes", "512,1024"), "--sizes");
    std::vector<int> rankCounts;
    if (a.has("ranks"))
        for (int64_t r : parseList<int64_t>(
                 a.get("ranks"), "--ranks", "a rank count in 1..1024", [](const std::string& item) {
                     char* end = nullptr;
                     const long long v = std::strtoll(item.c_str(), &end, 10);
                     return *end == '\0' && v >= 1 && v <= 1024 ? std::optional<int64_t>(v)
                                                                : std::nullopt;
                 }))
            rankCounts.push_back(int(r));
    const fs::path dir = scratchDir(a);
    const std::string gradient = a.getOr("gradient", "cd6");
    const int repeats = repeatCount(a, 3);
    nlohmann::json results = nlohmann::json::array();
    std::printf("median of %d conversions per size\n", repeats);
    std::printf("%-6s %10s %10s %12s %12s %10s %12s\n", "size", "read s", "convert s",
                "Mvox/s", "read Mvox/s", "peak RSS", "written");
    for (int64_t n : sizes) {
        const fs::path raw = dir / str("volcast-bench_", n, "x", n, "x", n, "_uint16.raw");
        const fs::path store = dir / str("volcast-bench-", n, ".volcast");
        writeVolume(raw, n);
        // The I/O floor: stream the same file through the same reader, doing nothing else.
        const double t0 = now();
        {
            auto src = openRawFamily(raw.string(), RawOptions{});
            std::vector<float> plane(size_t(n * n));
            for (int64_t z = 0; z < n; ++z) src->readPlanes(1, plane.data());
        }
        const double readSeconds = now() - t0;
        // The median of several runs: this machine is shared, single runs vary by ~10%.
        std::vector<ChildRun> runs;
        for (int i = 0; i < repeats; ++i) {
            runs.push_back(runSelf({"convert", raw.string(), "-o", store.string(), "--force",
                                    "-q", "--gradient", gradient}));
            if (!runs.back().succeeded())
                fail(ErrorCategory::Internal, "bench: the conversion of ", raw.string(), " failed");
        }
        std::sort(runs.begin(), runs.end(),
                  [](const ChildRun& x, const ChildRun& y) { return x.wallSeconds < y.wallSeconds; });
        ChildRun r = runs[runs.size() / 2];
        for (const auto& run : runs) r.peakRssBytes = std::max(r.peakRssBytes, run.peakRssBytes);
        const int64_t written = folderBytes(store);
        const double voxels = double(n) * double(n) * double(n);
        std::printf("%-6lld %10.2f %10.2f %12.1f %12.1f %10s %12s\n", (long long)n, readSeconds,
                    r.wallSeconds, voxels / r.wallSeconds / 1e6, voxels / readSeconds / 1e6,
                    formatBytes(r.peakRssBytes).c_str(), formatBytes(written).c_str());
        std::fflush(stdout);
        nlohmann::json row = {{"size", n},
                              {"readSeconds", readSeconds},
                              {"convertSeconds", r.wallSeconds},
                              {"voxelsPerSecond", voxels / r.wallSeconds},
                              {"peakRssBytes", r.peakRssBytes},
                              {"bytesWritten", written},
                              {"inputBytes", int64_t(voxels) * 2},
                              {"gradient", gradient}};
        for (int ranks : rankCounts) {
            nlohmann::json split = splitConversion(raw, store, ranks, gradient, repeats, dir);
            printSplit(split, ranks, voxels);
            row["split"].push_back({{"ranks", ranks},
                                    {"wallSeconds", split["wallSeconds"]},
                                    {"seconds", split["seconds"]},
                                    {"rankFigures", split["ranks"]}});
        }
        results.push_back(row);
        fs::remove(raw);
        fs::remove_all(store);
    }
    if (a.has("json")) std::cout << results.dump(2) << "\n";
    return 0;
}

}  // namespace volcast::cli
