#include "study/Sweep.h"

#include "classify/TransferFunction.h"
#include "converters/Convert.h"
#include "core/Error.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "render/StoreTransferFunction.h"
#include "store/StoreReader.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <memory>

namespace fs = std::filesystem;

namespace volcast::study {
namespace {

/// A data TF ramping to @p alpha over [lo, hi], Phong shaded: it reads density and gradient,
/// so every factor of the sweep shows in the image.
std::string shadedRamp(double lo, double hi, double alpha) {
    return str(R"({"type": "data", "data": {"points": [{"x": )", lo,
               R"(, "rgba": [1, 0.95, 0.9, 0]}, {"x": )", hi, R"(, "rgba": [1, 0.85, 0.7, )", alpha,
               R"(]}]}, "shading": {"model": "phong"}})");
}

/// The stores a dataset's variants read, by key: "adaptive", "cd6", "cd27" (gradient vectors
/// stored), "brick16", "brick64" (cd6, no vectors).
struct Dataset {
    std::string name;
    std::function<std::unique_ptr<VolumeSource>()> make;  ///< null for a user's store
    std::string tf;
    std::map<std::string, fs::path> stores;
    std::string referenceStore;  ///< key into stores
    GradientMode referenceGradient = GradientMode::PrecomputedAdaptive;
    WorldGradient exact;         ///< the analytic gradient, where the dataset has one
};

/// One variant: a change of the baseline's settings, on one of the dataset's stores.
struct Variant {
    std::string factor, value;
    std::string store;  ///< key; "" = the baseline's store
    std::function<void(RenderSettings&)> apply;
};

std::vector<Variant> variants(bool quick, const Dataset& d, int levels) {
    std::vector<Variant> v;
    v.push_back({"baseline", "", "", [](RenderSettings&) {}});
    for (double step : quick ? std::vector<double>{0.25, 1, 2} : std::vector<double>{0.125, 0.25, 1, 2})
        v.push_back({"step", str(step), "", [step](RenderSettings& s) { s.stepVoxels = step; }});
    // Gradient estimators: the precomputed ones where the store has them.
    for (const auto& [key, mode] : {std::pair{"cd6", GradientMode::PrecomputedCd6},
                                    std::pair{"cd27", GradientMode::PrecomputedCd27},
                                    std::pair{"adaptive", GradientMode::PrecomputedAdaptive}})
        if (d.stores.count(key))
            v.push_back({"gradient", toString(mode), key, [m = mode](RenderSettings& s) { s.gradient = m; }});
    for (double dist : quick ? std::vector<double>{0.5, 2} : std::vector<double>{0.25, 0.5, 2})
        v.push_back({"gradient", str("dynamic-cd6 d=", dist), "",
                     [dist](RenderSettings& s) { s.gradientDistance = dist; }});
    for (const auto& [n, r] : quick ? std::vector<std::pair<int, double>>{{8, 1}, {32, 1}}
                                    : std::vector<std::pair<int, double>>{{8, 1}, {16, 1}, {32, 1}, {16, 0.5}})
        v.push_back({"gradient", str("spherical n=", n, " r=", r), "", [n, r](RenderSettings& s) {
                         s.gradient = GradientMode::Spherical;
                         s.sphereSamples = n;
                         s.sphereRadius = r;
                     }});
    for (AtlasFormat f : {AtlasFormat::Float16, AtlasFormat::Unorm16, AtlasFormat::Unorm8})
        v.push_back({"atlas", toString(f), "", [f](RenderSettings& s) { s.atlasFormat = f; }});
    v.push_back({"filter", "hardware", "", [](RenderSettings& s) { s.filter = TextureFilter::Hardware; }});
    v.push_back({"opacity correction", "off", "", [](RenderSettings& s) { s.opacityCorrection = false; }});
    // Off at the step it matters most: with a small step and no correction the volume
    // composites four times the optical depth.
    v.push_back({"opacity correction", "off, step 0.125", "", [](RenderSettings& s) {
                     s.opacityCorrection = false;
                     s.stepVoxels = 0.125;
                 }});
    for (int level = 1; level <= 2 && level < levels; ++level)
        v.push_back({"lod", str(level), "", [level](RenderSettings& s) { s.lod = level; }});
    for (const auto& [key, edge] : {std::pair{"brick16", "16"}, std::pair{"brick64", "64"}})
        if (d.stores.count(key)) v.push_back({"brick", edge, key, [](RenderSettings&) {}});
    for (double ert : {0.9, 0.95, 1.0})
        v.push_back({"ert", str(ert), "", [ert](RenderSettings& s) { s.ertThreshold = ert; }});
    return v;
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

std::string label(const SweepPoint& p) {
    return p.baseline ? std::string("baseline") : p.factor + " " + p.value;
}

void writeText(const fs::path& path, const std::string& text) {
    std::ofstream out(path);
    out << text;
    if (!out) fail(ErrorCategory::Io, path.string(), ": cannot write");
}

/// A CSV field, quoted when it holds a comma or a quote.
std::string csv(const std::string& s) {
    if (s.find_first_of(",\"") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
}

/// Writes the gnuplot script and data of one dataset's plot; runs gnuplot when installed.
bool plot(const fs::path& dir, const std::string& dataset, const std::vector<SweepPoint>& points,
          const std::string& device, const std::string& command, int repeats,
          std::vector<fs::path>& written) {
    std::string all, front;
    std::vector<const SweepPoint*> onFront;
    for (const auto& p : points) {
        if (p.dataset != dataset) continue;
        // Log axes: an error of exactly 0 is drawn at 1e-7.
        all += str('"', label(p), "\" ", p.medianMs, " ", std::max(p.rmse, 1e-7), "\n");
        if (p.pareto) onFront.push_back(&p);
    }
    std::sort(onFront.begin(), onFront.end(),
              [](const SweepPoint* a, const SweepPoint* b) { return a->medianMs < b->medianMs; });
    for (const SweepPoint* p : onFront) front += str(p->medianMs, " ", std::max(p->rmse, 1e-7), "\n");
    const fs::path data = dir / ("pareto-" + dataset + ".dat"), frontData = dir / ("pareto-" + dataset + "-front.dat");
    const fs::path script = dir / ("pareto-" + dataset + ".gp"), png = dir / ("pareto-" + dataset + ".png");
    writeText(data, all);
    writeText(frontData, front);
    std::string escaped;
    for (char c : command) escaped += c == '"' ? std::string("\\\"") : std::string(1, c);
    writeText(script,
              str("# gnuplot ", script.filename().string(), "  (written by volcast bench sweep)\n",
                  "set terminal pngcairo size 1100,750 font ',10'\n",
                  "set output '", png.filename().string(), "'\n",
                  "set logscale xy\nset grid\nset key top right\n",
                  "set xlabel 'frame time (ms, median of ", repeats, " after a warm-up frame)'\n",
                  "set ylabel 'RMSE against the reference (linear RGBA)'\n",
                  "set title \"", dataset, ": run time against error on ", device, "\"\n",
                  "set label 1 \"", escaped, "\" at screen 0.01, screen 0.015 font ',8'\n",
                  "plot '", data.filename().string(), "' using 2:3 with points pt 7 ps 1.2 title 'settings', \\\n",
                  "     '' using 2:3:1 with labels offset 0.6,0.6 left font ',8' notitle, \\\n",
                  "     '", frontData.filename().string(), "' using 1:2 with linespoints lw 2 pt 6 ps 2 title 'Pareto front'\n"));
    written.insert(written.end(), {data, frontData, script});
    static const bool haveGnuplot = std::system("command -v gnuplot >/dev/null 2>&1") == 0;
    if (!haveGnuplot) return false;
    const std::string cmd = str("cd '", dir.string(), "' && gnuplot '", script.filename().string(), "'");
    if (std::system(cmd.c_str()) != 0) {
        logWarning(str("gnuplot failed on ", script.string()));
        return false;
    }
    written.push_back(png);
    return true;
}

/// The sweep's sizes: the options' where given, else the defaults of a quick or a full sweep.
struct SweepSizes {
    int imageSize = 0;
    int64_t volumeSize = 0;
    int repeats = 0;
    double referenceStep = 0;
};

SweepSizes sweepSizes(const SweepOptions& o) {
    SweepSizes s;
    s.imageSize = o.imageSize > 0 ? o.imageSize : o.quick ? 128 : 256;
    s.volumeSize = o.volumeSize > 0 ? o.volumeSize : o.quick ? 64 : 128;
    s.repeats = o.repeats > 0 ? o.repeats : o.quick ? 3 : 7;
    s.referenceStep = o.referenceStep > 0 ? o.referenceStep : o.quick ? 0.125 : 0.0625;
    return s;
}

/// A user's store: its own precomputed gradient (else dynamic-cd6) shades the reference.
Dataset storeDataset(const SweepOptions& o) {
    store::StoreReader reader(*o.store);
    const auto& m = reader.manifest();
    Dataset d;
    d.name = o.store->stem().string();
    d.stores["base"] = *o.store;
    d.referenceStore = "base";
    if (m.hasChannel(store::Channel::Gradient)) {
        d.stores[m.gradientEstimator] = *o.store;
        d.referenceGradient = parseGradientMode("precomputed-" + m.gradientEstimator);
    } else {
        d.referenceGradient = GradientMode::DynamicCd6;
    }
    const double lo = m.valueRange[0], hi = m.valueRange[1];
    d.tf =
        o.tfJson.empty() ? shadedRamp(lo + 0.4 * (hi - lo), lo + 0.6 * (hi - lo), 0.8) : o.tfJson;
    return d;
}

/// The user's store, or the analytic volumes of @p n^3 voxels (one with --quick).
std::vector<Dataset> sweepDatasets(const SweepOptions& o, int64_t n) {
    std::vector<Dataset> datasets;
    if (o.store) {
        datasets.push_back(storeDataset(o));
        return datasets;
    }
    // The analytic volumes span [-1, 1]^3 from world 0 (spacing 2 / (n - 1)): their
    // reference shades with the true gradient.
    const double h = 2.0 / double(n - 1);
    datasets.push_back({str("marschner-lobb-", n),
                        [n] { return synth::makeMarschnerLobb(n); },
                        shadedRamp(0.45, 0.55, 0.8),
                        {},
                        "adaptive",
                        GradientMode::PrecomputedAdaptive,
                        [](const Vec3d& w) {
                            return synth::marschnerLobbGradient(w[0] - 1, w[1] - 1, w[2] - 1);
                        }});
    if (!o.quick) {
        datasets.push_back({str("spheres-", n),
                            [n] { return synth::makeSpheres(n); },
                            shadedRamp(0.3, 0.6, 0.7),
                            {},
                            "adaptive",
                            GradientMode::PrecomputedAdaptive,
                            [h](const Vec3d& w) {
                                return synth::spheresGradient(w[0] - 1, w[1] - 1, w[2] - 1, h);
                            }});
        datasets.push_back({str("shepp-logan-", n),
                            [n] { return synth::makeSheppLogan(n); },
                            shadedRamp(200, 900, 0.9),
                            {},
                            "adaptive",
                            GradientMode::PrecomputedAdaptive,
                            {}});
    }
    return datasets;
}

/// Converts a synthetic dataset into the stores its variants read (in o.scratch).
void convertStores(const SweepOptions& o, Dataset& d) {
    struct StoreSpec {
        const char* key;
        GradientEstimator estimator;
        bool vectors;
        int brick;
    };
    const StoreSpec specs[] = {{"adaptive", GradientEstimator::Adaptive, true, 32},
                               {"cd6", GradientEstimator::Cd6, true, 32},
                               {"cd27", GradientEstimator::Cd27, true, 32},
                               {"brick16", GradientEstimator::Cd6, false, 16},
                               {"brick64", GradientEstimator::Cd6, false, 64}};
    for (const StoreSpec& spec : specs) {
        if (o.quick && spec.brick == 64) continue;
        auto source = d.make();
        ConvertOptions c;
        c.brickSize = spec.brick;
        c.estimator = spec.estimator;
        c.storeGradient = spec.vectors;
        c.force = true;
        c.background = source->info().backgroundHint;
        const fs::path path = o.scratch / str(d.name, "-", spec.key, ".volcast");
        convertToStore(*source, path, c);
        d.stores[spec.key] = path;
    }
    d.stores["base"] = d.stores["adaptive"];
}

/// Opens each of a dataset's stores once, on first use.
class StoreReaders {
public:
    explicit StoreReaders(const Dataset& d) : mDataset(d) {}

    store::StoreReader& get(const std::string& key) {
        auto& r = mReaders[key];
        if (!r) r = std::make_unique<store::StoreReader>(mDataset.stores.at(key));
        return *r;
    }

private:
    const Dataset& mDataset;
    std::map<std::string, std::unique_ptr<store::StoreReader>> mReaders;
};

/// What the datasets of one sweep share.
struct SweepRun {
    const SweepOptions& options;
    const SweepSizes sizes;
    const fs::path& dir;  ///< the temporary output folder
    vk::Context& context;
    SweepResult& result;
};

/// The baseline of every variant, looking at the centre of the volume from outside it.
RenderSettings baselineSettings(const store::StoreManifest& m, int imageSize) {
    const Vec3d centre =
        transformPoint(m.levels[0].indexToWorld,
                       {(m.dims[0] - 1) / 2.0, (m.dims[1] - 1) / 2.0, (m.dims[2] - 1) / 2.0});
    double diagonal = 0;
    for (int a = 0; a < 3; ++a)
        diagonal += std::pow(double(m.dims[size_t(a)]) * m.spacingMm[size_t(a)], 2);
    RenderSettings baseline;
    baseline.width = baseline.height = imageSize;
    baseline.lod = 0;                         // full resolution; "lod" is a factor
    baseline.filter = TextureFilter::Shader;  // the exact filter; "filter hardware" is a factor
    baseline.camera = orbitCamera(centre, std::sqrt(diagonal), 30, 20, 1.0);
    return baseline;
}

/// The CPU reference of @p d, written as reference-<dataset>.png and .exr.
Image datasetReference(SweepRun& run, store::StoreReader& store, const Dataset& d,
                       const TransferFunction& tf, const RenderSettings& baseline) {
    RenderSettings refSettings = baseline;
    refSettings.stepVoxels = run.sizes.referenceStep;
    refSettings.ertThreshold = 1.0;
    refSettings.gradient = d.referenceGradient;
    Image reference = renderReference(store, tf, refSettings, nullptr, d.exact);
    for (const char* ext : {".png", ".exr"}) {
        const fs::path p = run.dir / ("reference-" + d.name + ext);
        writeImage(reference, p, true);
        run.result.written.push_back(p);
    }
    return reference;
}

/// One variant rendered: its timings and errors (dataset and variant not set) and its last frame.
struct Measurement {
    SweepPoint point;
    Image image;
};

/// Times settings @p s on the GPU (repeated frames after a warm-up frame that makes every needed
/// brick resident) and compares the last frame with @p reference.
Measurement measureVariant(SweepRun& run, store::StoreReader& store, const TransferFunction& tf,
                           const RenderSettings& s, const Image& reference) {
    vk::VolumeRenderer renderer(run.context, store, tf, s);
    RenderStats stats;
    renderer.render(s.camera, &stats);  // warm-up: every needed brick becomes resident
    std::vector<double> ms, gpu;
    Measurement out;
    for (int f = 0; f < run.sizes.repeats; ++f) {
        out.image = renderer.render(s.camera, &stats);
        ms.push_back(stats.totalMs);
        gpu.push_back(stats.gpuMs);
    }
    SweepPoint& p = out.point;
    p.medianMs = median(ms);
    p.minMs = *std::min_element(ms.begin(), ms.end());
    p.maxMs = *std::max_element(ms.begin(), ms.end());
    p.medianGpuMs = median(gpu);
    p.samples = stats.samples;
    const ImageDifference diff = compareImages(out.image, reference);
    p.rmse = diff.rmse;
    p.psnr = psnr(diff);
    p.maxAbs = diff.maxAbs;
    p.ssim = structuralSimilarity(out.image, reference);
    return out;
}

/// Renders every variant of @p d (converting its stores first when it is synthetic) against its
/// reference; adds the points and writes worst-<dataset>.png.
void sweepDataset(SweepRun& run, Dataset& d) {
    if (d.make) convertStores(run.options, d);
    StoreReaders readers(d);
    const auto& m = readers.get("base").manifest();
    // Bound once, to the base store: the variants' stores (other estimators) have other
    // gradient percentiles, and every setting must render the same classification.
    const TransferFunction tf =
        bindToStore(parseTransferFunction(d.tf, d.name + " transfer function"), m);
    const RenderSettings baseline = baselineSettings(m, run.sizes.imageSize);
    const Image reference = datasetReference(run, readers.get(d.referenceStore), d, tf, baseline);
    double worstRmse = -1;
    Image worst;
    std::string worstLabel;
    for (const Variant& v : variants(run.options.quick, d, int(m.levels.size()))) {
        RenderSettings s = baseline;
        v.apply(s);
        const Measurement measured =
            measureVariant(run, readers.get(v.store.empty() ? "base" : v.store), tf, s, reference);
        SweepPoint p = measured.point;
        p.dataset = d.name;
        p.factor = v.factor;
        p.value = v.value;
        p.baseline = v.factor == "baseline";
        logInfo(
            str(d.name, ": ", label(p), ": ", p.medianMs, " ms, rmse ", p.rmse, ", ssim ", p.ssim));
        if (p.rmse > worstRmse) worstRmse = p.rmse, worst = measured.image, worstLabel = label(p);
        run.result.points.push_back(p);
    }
    const fs::path worstPath = run.dir / ("worst-" + d.name + ".png");
    writeImage(worst, worstPath, true);
    run.result.written.push_back(worstPath);
    logInfo(str(d.name, ": worst setting ", worstLabel, " (rmse ", worstRmse, ")"));
}

/// sweep.csv: one row per point.
std::string csvTable(const std::vector<SweepPoint>& points) {
    std::string table =
        "dataset,factor,value,median_ms,min_ms,max_ms,median_gpu_ms,samples,rmse,psnr_db,max_abs,"
        "ssim,pareto\n";
    for (const auto& p : points) {
        table += str(csv(p.dataset), ",", csv(p.factor), ",", csv(p.value), ",", p.medianMs, ",",
                     p.minMs, ",", p.maxMs, ",", p.medianGpuMs, ",", p.samples, ",", p.rmse, ",",
                     p.psnr, ",", p.maxAbs, ",", p.ssim, ",", p.pareto ? 1 : 0, "\n");
    }
    return table;
}

/// The points of sweep.json; an infinite PSNR (identical images) is written "inf".
nlohmann::json jsonPoints(const std::vector<SweepPoint>& points) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& p : points) {
        out.push_back(
            {{"dataset", p.dataset},
             {"factor", p.factor},
             {"value", p.value},
             {"medianMs", p.medianMs},
             {"minMs", p.minMs},
             {"maxMs", p.maxMs},
             {"medianGpuMs", p.medianGpuMs},
             {"samples", p.samples},
             {"rmse", p.rmse},
             {"psnrDb", std::isfinite(p.psnr) ? nlohmann::json(p.psnr) : nlohmann::json("inf")},
             {"maxAbs", p.maxAbs},
             {"ssim", p.ssim},
             {"pareto", p.pareto},
             {"baseline", p.baseline}});
    }
    return out;
}

/// Writes sweep.csv, sweep.json and command.txt.
void writeTables(SweepRun& run) {
    const SweepOptions& o = run.options;
    SweepResult& result = run.result;
    const nlohmann::json doc = {{"command", o.command},
                                {"device", result.device},
                                {"imageSize", run.sizes.imageSize},
                                {"repeats", run.sizes.repeats},
                                {"referenceStepVoxels", run.sizes.referenceStep},
                                {"points", jsonPoints(result.points)}};
    writeText(run.dir / "sweep.csv", csvTable(result.points));
    writeText(run.dir / "sweep.json", doc.dump(2) + "\n");
    writeText(run.dir / "command.txt", o.command + "\n");
    result.written.insert(result.written.end(),
                          {run.dir / "sweep.csv", run.dir / "sweep.json", run.dir / "command.txt"});
}

/// Writes each dataset's plot, drawn where gnuplot is installed.
void plotDatasets(SweepRun& run, const std::vector<Dataset>& datasets) {
    SweepResult& result = run.result;
    result.plotted = true;
    for (const Dataset& d : datasets)
        result.plotted = plot(run.dir, d.name, result.points, result.device, run.options.command,
                              run.sizes.repeats, result.written) &&
                         result.plotted;
    if (!result.plotted)
        logWarning(
            "plots not drawn: gnuplot is missing (apt-get install gnuplot-nox); the scripts are "
            "written");
}

}  // namespace

void markParetoFront(std::vector<SweepPoint>& points) {
    for (auto& p : points) {
        p.pareto = true;
        for (const auto& q : points)
            if (&q != &p && q.dataset == p.dataset && q.medianMs <= p.medianMs && q.rmse <= p.rmse &&
                (q.medianMs < p.medianMs || q.rmse < p.rmse)) {
                p.pareto = false;
                break;
            }
    }
}

SweepResult runSweep(const SweepOptions& o, vk::Context* givenContext) {
    const SweepSizes sizes = sweepSizes(o);
    OutputPath outDir(o.out, o.force);
    const fs::path dir = outDir.temp();
    fs::create_directories(dir);
    fs::create_directories(o.scratch);
    std::vector<Dataset> datasets = sweepDatasets(o, sizes.volumeSize);

    SweepResult result;
    std::unique_ptr<vk::Context> ownContext;
    if (!givenContext) ownContext = std::make_unique<vk::Context>(vk::DeviceChoice{o.device}, false);
    vk::Context& context = givenContext ? *givenContext : *ownContext;
    result.device = context.deviceName();
    logInfo(str("bench sweep on ", result.device, ": ", sizes.imageSize, "^2 images, ",
                sizes.repeats, " timed frames per setting, reference step ", sizes.referenceStep,
                " voxel"));
    SweepRun run{o, sizes, dir, context, result};
    for (Dataset& d : datasets) sweepDataset(run, d);
    markParetoFront(result.points);
    writeTables(run);
    plotDatasets(run, datasets);
    outDir.commit();
    // Report final paths, not the temporary folder's.
    for (auto& p : result.written) p = o.out / p.filename();
    return result;
}

}  // namespace volcast::study
