// convertToStore() split across the ranks of a Collective (Convert.h says what it guarantees).
#include "converters/ConvertSteps.h"
#include "converters/StoreLevelSource.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "core/System.h"
#include "store/StoreWriter.h"

#include <chrono>
#include <cstring>

namespace volcast {
namespace {

/// Rank @p rank's share of a level: an equal number of chunks each, in index order (z slowest),
/// so that ranks take whole slabs where the counts allow.
LevelShare shareOf(const store::LevelLayout& layout, int rank, int ranks) {
    const int64_t n = layout.chunks[0] * layout.chunks[1] * layout.chunks[2];
    return {n * rank / ranks, n * (rank + 1) / ranks};
}

/// The voxels of the chunks of @p share (the progress bar's total).
int64_t shareVoxels(const store::StoreManifest& m, const store::LevelLayout& layout,
                    const LevelShare& share) {
    int64_t voxels = 0;
    const store::Index3& c = layout.chunks;
    for (int64_t i = share.firstChunk; i < share.endChunk; ++i) {
        const store::Index3 chunk{i % c[0], i / c[0] % c[1], i / (c[0] * c[1])};
        int64_t v = 1;
        for (int a = 0; a < 3; ++a) {
            const int64_t edge = m.chunkBricks[size_t(a)] * m.brickSize;
            v *= std::min((chunk[size_t(a)] + 1) * edge, layout.dims[size_t(a)]) -
                 chunk[size_t(a)] * edge;
        }
        voxels += v;
    }
    return voxels;
}

/// The level-0 planes whose statistics @p share counts: those of the slabs whose first chunk
/// it holds (every plane is counted once, halos by nobody else).
std::array<int64_t, 2> countedPlanes(const store::StoreManifest& m, const LevelShare& share) {
    const store::LevelLayout& layout = m.levels[0].layout;
    const int64_t perSlab = layout.chunks[0] * layout.chunks[1];
    const int64_t slabPlanes = m.chunkBricks[2] * m.brickSize;
    auto slabStart = [&](int64_t chunk) {
        return std::min((chunk + perSlab - 1) / perSlab * slabPlanes, layout.dims[2]);
    };
    return {slabStart(share.firstChunk),
            std::max(slabStart(share.endChunk), slabStart(share.firstChunk))};
}

std::string bytesOf(double v) {
    return std::string(reinterpret_cast<const char*>(&v), sizeof v);
}
double doubleOf(const std::string& bytes) {
    double v = 0;
    CHECK_EQ(bytes.size(), sizeof v);
    std::memcpy(&v, bytes.data(), sizeof v);
    return v;
}

/// Builds @p share of level @p level (1 or more) from the level below as written.
int64_t buildFromBelow(const store::StoreManifest& m, int level, store::StoreWriter& writer,
                       const ConvertOptions& options, const LevelShare& share, int64_t queue,
                       Progress& progress) {
    LevelBuilder builder(m, level, writer, options.estimator, nullptr, &progress, share);
    int64_t planesRead = 0;
    if (builder.firstPlane() < builder.endPlane()) {
        const std::unique_ptr<store::StoreReader> reader = writer.reader();
        StoreLevelSource below(*reader, level - 1);
        const store::LevelLayout& layout = m.levels[size_t(level - 1)].layout;
        // Plane k of this level is the box of planes 2k and 2k + 1 below.
        const int64_t z0 = 2 * builder.firstPlane();
        const int64_t z1 = std::min(2 * builder.endPlane(), layout.dims[2]);
        Downsampler down(layout.dims);
        PlaneReader planes(
            below, queue, [](int64_t, Plane&) {}, z0, z1);
        for (int64_t z = z0; z < z1; ++z) {
            throwIfInterrupted();
            if (std::optional<Plane> d = down.push(planes.next())) builder.push(std::move(*d));
        }
        if (z1 == layout.dims[2])
            if (std::optional<Plane> d = down.finish()) builder.push(std::move(*d));
        planesRead = z1 - z0;
    }
    builder.finish();
    return planesRead;
}

}  // namespace

ConvertSummary convertSplit(VolumeSource& source, const std::filesystem::path& output,
                            const ConvertOptions& options, Collective& job) {
    const auto start = std::chrono::steady_clock::now();
    const VolumeInfo& info = source.info();
    const int rank = job.rank(), ranks = job.size();
    store::StoreManifest m;
    int64_t queue = 0;
    std::optional<OutputPath> out;
    job.phase([&] {  // the single process's checks, in its order
        checkSource(info, options);
        queue = queuePlanes(info, options,
                            options.hostBudget > 0 ? options.hostBudget : defaultConvertBudget());
        if (rank == 0) out.emplace(output, options.force);
        m = planManifest(info, options);
    });
    // Every rank must have opened the same volume with the same options.
    const std::vector<std::string> plans = job.allGather(store::manifestJson(m, false));
    job.phase([&] {
        for (size_t r = 1; r < plans.size(); ++r)
            if (plans[r] != plans[0])
                fail(ErrorCategory::Input, info.source, ": rank ", r,
                     " reads another volume or options than rank 0 (are the input and the "
                     "command line the same on every node?)");
    });
    const std::filesystem::path temp =
        job.broadcast(rank == 0 ? std::filesystem::absolute(out->temp()).string() : "", 0);
    installInterruptHandler();
    tuneAllocator();

    const float replacement = float(options.background.value_or(0.0));
    InputScanner scanner(info, options.nanPolicy, replacement, options.backgroundRange);
    const LevelShare share0 = shareOf(m.levels[0].layout, rank, ranks);
    const bool adaptive = options.estimator == GradientEstimator::Adaptive;
    if (adaptive || scanner.needsRangePass()) {
        job.phase([&] {
            // The noise estimate samples the whole volume in one sequence, which the ranks'
            // shares would not reproduce: rank 0 reads it all, as one process would.
            if (adaptive && rank == 0) {
                NoiseEstimator noise(info.dims);
                firstPass(source, nullptr, &noise, 0, info.dims[2]);
                m.gradientNoiseSigma = noiseLevel(info, noise);
            }
            const std::array<int64_t, 2> counted = countedPlanes(m, share0);
            if (scanner.needsRangePass())
                firstPass(source, &scanner, nullptr, counted[0], counted[1]);
        });
        m.gradientNoiseSigma = doubleOf(job.broadcast(bytesOf(m.gradientNoiseSigma), 0));
        if (scanner.needsRangePass()) {
            const std::array<double, 2> r = scanner.observedRange();
            std::vector<double> lo{r[0]}, hi{r[1]};
            job.min(lo);
            job.max(hi);
            scanner.setObservedRange({lo[0], hi[0]});
            scanner.finishRange();
        }
    }

    // Rank 0 makes the folder before the others join it.
    std::unique_ptr<store::StoreWriter> writer;
    job.phase([&] {
        if (rank == 0) writer = std::make_unique<store::StoreWriter>(temp, m);
    });
    job.phase([&] {
        if (rank != 0)
            writer = std::make_unique<store::StoreWriter>(temp, m, store::StoreFolder::Join);
    });
    std::vector<LevelShare> shares;
    int64_t shareTotal = 0;
    for (const store::LevelInfo& l : m.levels) {
        shares.push_back(shareOf(l.layout, rank, ranks));
        shareTotal += shareVoxels(m, l.layout, shares.back());
    }
    Progress progress(shareTotal, "converting", rank == 0 ? options.progress : ProgressCallback{});
    // Every rank adds every other's records of a level before the next level reads it.
    auto exchange = [&](int level) {
        const std::vector<std::string> all = job.allGather(writer->exportLevel(level));
        job.phase([&] {
            for (int r = 0; r < ranks; ++r)
                if (r != rank) writer->importLevel(level, all[size_t(r)]);
        });
    };

    ConvertSummary::Rank mine;
    const int64_t planeBytes = info.dims[0] * info.dims[1] * int64_t(sizeof(float));
    job.phase([&] {
        LevelBuilder builder(m, 0, *writer, options.estimator, nullptr, &progress, share0);
        const std::array<int64_t, 2> counted = countedPlanes(m, share0);
        const int64_t first = builder.firstPlane(), end = builder.endPlane();
        PlaneReader reader(
            source, queue,
            [&](int64_t z, Plane& p) { scanner.scan(z, p, z >= counted[0] && z < counted[1]); },
            first, end);
        for (int64_t z = first; z < end; ++z) {
            throwIfInterrupted();
            builder.push(reader.next());
        }
        builder.finish();
        mine.planesRead += end - first;
        mine.bytesRead += (end - first) * planeBytes;
    });
    exchange(0);
    for (size_t l = 1; l < m.levels.size(); ++l) {
        job.phase([&] {
            const int64_t planes =
                buildFromBelow(m, int(l), *writer, options, shares[l], queue, progress);
            const store::Index3& below = m.levels[l - 1].layout.dims;
            mine.planesRead += planes;
            mine.bytesRead += planes * below[0] * below[1] * int64_t(sizeof(float));
        });
        exchange(int(l));
    }
    for (const LevelShare& s : shares) mine.chunks += s.endChunk - s.firstChunk;
    mine.voxels = shareTotal;
    mine.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    std::vector<int64_t> tallies = scanner.tallies();
    job.sum(tallies);
    scanner.setTallies(tallies);
    job.phase([&] {
        if (rank != 0) return;
        scanner.finish(m);
        writer->finish(m);
        progress.done();  // its callback may cancel: before the store appears
        throwIfInterrupted();
        out->commit();
    });

    mine.bytesWritten = writer->bytesWritten();
    mine.peakRssBytes = peakRssBytes();
    ConvertSummary s;
    if (rank == 0) {
        s = summarise(
            m, *writer, scanner,
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
        reportValueChanges(info, s, replacement);
    }
    s.bytesWritten = 0;
    for (const std::string& r :
         job.allGather(std::string(reinterpret_cast<const char*>(&mine), sizeof mine))) {
        CHECK_EQ(r.size(), sizeof mine);
        ConvertSummary::Rank& figures = s.ranks.emplace_back();
        std::memcpy(&figures, r.data(), sizeof figures);
        s.bytesWritten += figures.bytesWritten;
    }
    return s;
}

}  // namespace volcast
