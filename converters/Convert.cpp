#include "converters/Convert.h"

#include "converters/ConvertSteps.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "core/System.h"
#include "store/StoreWriter.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <malloc.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <functional>
#include <limits>
#include <mutex>
#include <optional>
#include <thread>

namespace volcast {
namespace {

/// A background range needs a background value, and an integer source one of its own values
/// (the exact histogram of 8- and 16-bit data counts every stored value).
void checkBackgroundRange(const ConvertOptions& o, const VolumeInfo& info) {
    if (!o.backgroundRange) return;
    const auto [lo, hi] = *o.backgroundRange;
    if (!(lo <= hi) || std::isnan(hi) || !std::isfinite(hi))
        fail(ErrorCategory::Usage, optionName("background-range"), " ", lo, ",", hi,
             ": needs LO <= HI, HI finite");
    if (!o.background)
        fail(ErrorCategory::Usage, optionName("background-range"),
             " needs a background value (not ", optionName("background"), " none)");
    const double b = *o.background;
    const auto [tmin, tmax] = dtypeLimits(info.dtype);
    if (dtypeIsInteger(info.dtype) && (b != std::floor(b) || b < tmin || b > tmax))
        fail(ErrorCategory::Usage, info.source, ": the background value ", b, " is not a ",
             toString(info.dtype), " value", ", so voxels in the background range cannot take it");
}

}  // namespace

/// Planes of the reader's queue that @p budget leaves room for, beside the planes the pipeline
/// cannot do without: each level's slab with its gradient halos (a quarter of the plane per
/// level, so 4/3 of level 0's), the plane being read, the one being pushed and the source's
/// own (a DICOM series decodes up to 256 MiB of planes ahead besides). Error(Input) naming the
/// source when not even two queued planes fit: checked before anything is allocated, so that a
/// valid but huge plane is a clear error, not an OOM kill.
int64_t queuePlanes(const VolumeInfo& info, const ConvertOptions& options, int64_t budget) {
    // In double: two dims of 2^31 overflow int64 bytes.
    const double planeBytes = double(info.dims[0]) * double(info.dims[1]) * sizeof(float);
    const int64_t slab = options.chunkBricks[2] * options.brickSize;
    const int64_t pipeline = (slab + 2 * gradientReach(options.estimator)) * 4 / 3 + 4;
    const double fits = std::floor(double(budget) / std::max(planeBytes, 1.0)) - double(pipeline);
    if (fits < 2) {
        auto bytes = [](double b) { return formatBytes(int64_t(std::min(b, 0x1p62))); };
        fail(ErrorCategory::Input, info.source, ": planes of ", info.dims[0], " x ", info.dims[1],
             " voxels take ", bytes(planeBytes), " each, and converting holds at least ",
             pipeline + 2, " of them (", bytes(double(pipeline + 2) * planeBytes),
             "): more than the budget of ", formatBytes(budget), " (", optionName("host-budget"),
             ")");
    }
    return std::min(int64_t(fits), slab);
}

std::optional<BackgroundSuggestion> suggestBackgroundRange(const store::StoreManifest& m) {
    const auto& counts = m.histogram.counts;
    const int64_t voxels = m.levels.empty() ? 0 : m.levels[0].layout.voxelCount();
    if (m.backgroundRange || counts.empty() || voxels == 0 ||
        double(m.levels[0].activeVoxels) <= 0.9 * double(voxels))
        return std::nullopt;
    const size_t peak = size_t(std::max_element(counts.begin(), counts.end()) - counts.begin());
    // A low peak: in the lowest quarter of the values, and with what lies below it a tenth of
    // the voxels or more (noise spreads air over several bins).
    if (peak >= counts.size() / 4) return std::nullopt;
    size_t end = peak + 1;
    while (end < counts.size() && counts[end] * 20 >= counts[peak]) ++end;
    int64_t below = 0;
    for (size_t i = 0; i < end; ++i) below += counts[i];
    if (double(below) < 0.1 * double(voxels)) return std::nullopt;
    const double width = (m.histogram.max - m.histogram.min) / double(counts.size());
    return BackgroundSuggestion{m.histogram.min + width * double(end),
                                double(below) / double(voxels)};
}

int64_t defaultConvertBudget() {
    return physicalMemoryBytes() / 2;
}

void tuneAllocator() {
    // Every brick grid allocates OpenVDB internal nodes of ~300 KiB. Above glibc's mmap
    // threshold each would be fresh zeroed pages (page faults were 10% of the run time);
    // from the heap they are reused across bricks.
    mallopt(M_MMAP_THRESHOLD, 64 << 20);
    // Planes and bricks are freed and allocated again all the time: memory freed at the top
    // of the heap stays for the next ones instead of going back to the kernel (whose fresh
    // pages fault in again, zero-filled).
    mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

void checkSource(const VolumeInfo& info, const ConvertOptions& options) {
    store::validateLayout(options.brickSize, options.chunkBricks);
    for (int a = 0; a < 3; ++a)
        if (!(info.spacingMm[a] > 0) || !std::isfinite(info.spacingMm[a]))
            fail(ErrorCategory::Input, info.source, ": spacing ", info.spacingMm[a],
                 " mm along axis ", a, " is not a positive finite number");
}

store::StoreManifest planManifest(const VolumeInfo& info, const ConvertOptions& options) {
    store::StoreManifest m;
    m.brickSize = options.brickSize;
    m.chunkBricks = options.chunkBricks;
    // The gradient magnitude is derived where it is read (StoreReader): version 2 stores only
    // its per-brick ranges and percentiles.
    if (options.formatVersion < 1 || options.formatVersion > store::FORMAT_VERSION)
        fail(ErrorCategory::Usage, "store format version ", options.formatVersion,
             " (this volcast writes 1..", store::FORMAT_VERSION, ")");
    m.formatVersion = options.formatVersion;
    m.channels = {store::Channel::Density};
    if (options.formatVersion == 1) m.channels.push_back(store::Channel::GradientMagnitude);
    if (options.storeGradient) m.channels.push_back(store::Channel::Gradient);
    m.gradientEstimator = toString(options.estimator);
    if (options.estimator == GradientEstimator::Adaptive)
        m.gradientBoundary = "cd27 within three voxels of a face, one-sided differences at the faces";
    if (options.compression != "blosc" && options.compression != "zip" &&
        options.compression != "none")
        fail(ErrorCategory::Usage, optionName("compression"), ": '", options.compression,
             "' (expected blosc, zip or none)");
    m.compression = options.compression;
    m.background = options.background;
    m.nanPolicy = options.nanPolicy == NanPolicy::Error ? "error" : "background";
    m.dims = info.dims;
    m.spacingMm = info.spacingMm;
    m.originMm = info.originMm;
    m.direction = info.direction;
    m.source = info.name.empty() ? sourceName({info.source}) : info.name;
    m.sourceFormat = info.format;
    m.sourceDType = toString(info.dtype);
    m.modality = info.modality;
    m.units = info.units;
    m.metadata = info.metadata;
    for (const auto& layout :
         store::makeLevels(info.dims, options.brickSize, options.chunkBricks, options.pyramid)) {
        store::LevelInfo l;
        l.layout = layout;
        for (int a = 0; a < 3; ++a) l.spacingMm[a] = info.spacingMm[a] * std::ldexp(1.0, layout.level);
        l.indexToWorld = store::levelIndexToWorld(m, layout.level);
        m.levels.push_back(l);
    }
    checkBackgroundRange(options, info);
    m.densityExactInFloat = dtypeExactInFloat(info.dtype);
    return m;
}

ConvertSummary summarise(const store::StoreManifest& m, const store::StoreWriter& writer,
                         const InputScanner& scanner, double seconds) {
    ConvertSummary s;
    s.voxels = m.levels[0].layout.voxelCount();
    s.seconds = seconds;
    s.activeFraction = double(m.levels[0].activeVoxels) / double(std::max<int64_t>(s.voxels, 1));
    s.bytesWritten = writer.bytesWritten();
    s.fileWriteCpuSeconds = writer.fileWriteCpuSeconds();
    s.peakRssBytes = peakRssBytes();
    s.levels = int(m.levels.size());
    s.nanVoxelsReplaced = scanner.nanReplaced();
    s.backgroundRangeVoxels = scanner.rangeReplaced();
    s.densityExactInFloat = m.densityExactInFloat;
    s.valueRange = m.valueRange;
    return s;
}

void firstPass(VolumeSource& source, InputScanner* range, NoiseEstimator* noise, int64_t first,
               int64_t end) {
    const VolumeInfo& info = source.info();
    Plane p(size_t(info.dims[0] * info.dims[1]));
    source.selectPlanes(first, end);
    for (int64_t z = first; z < end; ++z) {
        throwIfInterrupted();
        source.readPlanes(1, p.data());
        if (range) range->observeRange(p);
        if (noise) noise->push(p.data());
    }
}

double noiseLevel(const VolumeInfo& info, const NoiseEstimator& noise) {
    logInfo(str(info.source, ": noise level for the adaptive gradient: sigma = ", noise.sigma(),
                " (", noise.samples(), " stencils)"));
    return noise.sigma();
}

void reportValueChanges(const VolumeInfo& info, const ConvertSummary& s, float replacement) {
    if (!s.densityExactInFloat)
        logWarning(str(info.source, ": ", toString(info.dtype),
                       " values are stored as float32 (exact up to 2^24 in magnitude)"));
    if (s.nanVoxelsReplaced > 0)
        logWarning(str(info.source, ": replaced ", s.nanVoxelsReplaced,
                       " NaN/Inf voxels by the background value ", replacement));
}

ConvertSummary convertToStore(VolumeSource& source, const std::filesystem::path& output,
                              const ConvertOptions& options, Collective& job) {
    // An MPI job of one rank too: `mpirun -n 1` measures the split path.
    if (&job != &soloCollective()) return convertSplit(source, output, options, job);
    const auto start = std::chrono::steady_clock::now();
    const VolumeInfo& info = source.info();
    checkSource(info, options);
    const int64_t queue = queuePlanes(
        info, options, options.hostBudget > 0 ? options.hostBudget : defaultConvertBudget());
    OutputPath out(output, options.force);
    installInterruptHandler();
    tuneAllocator();
    store::StoreManifest m = planManifest(info, options);

    const float replacement = float(options.background.value_or(0.0));
    InputScanner scanner(info, options.nanPolicy, replacement, options.backgroundRange);
    // A first pass when the histogram needs the range of 32/64-bit data, or the adaptive
    // estimator the noise level (it must be known before the first gradient is written).
    std::optional<NoiseEstimator> noise;
    if (options.estimator == GradientEstimator::Adaptive) noise.emplace(info.dims);
    if (scanner.needsRangePass() || noise) {
        firstPass(source, scanner.needsRangePass() ? &scanner : nullptr, noise ? &*noise : nullptr,
                  0, info.dims[2]);
        source.rewind();
        if (scanner.needsRangePass()) scanner.finishRange();
        if (noise) m.gradientNoiseSigma = noiseLevel(info, *noise);
    }

    int64_t totalVoxels = 0;
    for (const auto& l : m.levels) totalVoxels += l.layout.voxelCount();
    Progress progress(totalVoxels, "converting", options.progress);
    store::StoreWriter writer(out.temp(), m);
    std::vector<std::unique_ptr<LevelBuilder>> builders(m.levels.size());
    for (size_t l = m.levels.size(); l-- > 0;)
        builders[l] = std::make_unique<LevelBuilder>(
            m, int(l), writer, options.estimator,
            l + 1 < builders.size() ? builders[l + 1].get() : nullptr, &progress);

    {
        // Statistics and the NaN policy run on the reader thread, off the bricking path.
        PlaneReader reader(source, queue, [&](int64_t z, Plane& p) { scanner.scan(z, p); });
        for (int64_t z = 0; z < info.dims[2]; ++z) {
            throwIfInterrupted();
            builders[0]->push(reader.next());
        }
        builders[0]->finish();
    }
    scanner.finish(m);
    writer.finish(m);
    progress.done();  // its callback may cancel: before the store appears
    throwIfInterrupted();
    out.commit();
    const ConvertSummary s =
        summarise(m, writer, scanner,
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    reportValueChanges(info, s, replacement);
    return s;
}

}  // namespace volcast
