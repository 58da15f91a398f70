#include "stream/PagePlan.h"

#include "core/Error.h"
#include "core/System.h"
#include "include/Shared.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>
#include <vector>

namespace volcast::stream {

void planLevel(const store::StoreReader& reader, const TransferFunction& tf, int level,
               bool gradientFromStore, LevelPlan& plan, uint32_t* pages) {
    const store::LevelLayout& L = plan.layout;
    const auto idx = [&](int64_t x, int64_t y, int64_t z) {
        return size_t((z * L.bricks[1] + y) * L.bricks[0] + x);
    };
    const size_t n = size_t(L.brickCount());
    std::vector<store::BrickSummary> sum(n);
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x)
                sum[idx(x, y, z)] = reader.brickSummary(level, {x, y, z});
    // A sample in a brick interpolates voxels of its neighbours too (the apron): decide on the
    // union of the 3x3x3 neighbourhood's ranges (aprons are at most a brick wide).
    tbb::parallel_for(int64_t(0), L.bricks[2], [&](int64_t z) {
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                double vlo = 1e300, vhi = -1e300, glo = 1e300, ghi = -1e300;
                bool allEmpty = true;
                for (int64_t dz = -1; dz <= 1; ++dz)
                    for (int64_t dy = -1; dy <= 1; ++dy)
                        for (int64_t dx = -1; dx <= 1; ++dx) {
                            const int64_t bx = x + dx, by = y + dy, bz = z + dz;
                            if (bx < 0 || by < 0 || bz < 0 || bx >= L.bricks[0] ||
                                by >= L.bricks[1] || bz >= L.bricks[2])
                                continue;
                            const auto& s = sum[idx(bx, by, bz)];
                            allEmpty = allEmpty && s.empty;
                            vlo = std::min<double>(vlo, s.densityMin);
                            vhi = std::max<double>(vhi, s.densityMax);
                            glo = std::min<double>(glo, s.gradientMagnitudeMin);
                            ghi = std::max<double>(ghi, s.gradientMagnitudeMax);
                        }
                // Gradients estimated on the fly differ from the stored magnitudes: then only
                // a TF transparent for every magnitude may skip.
                if (!gradientFromStore) glo = 0, ghi = std::numeric_limits<double>::max();
                uint32_t page = gpu::PAGE_NO_SLOT;
                if (tf.transparentOver(vlo, vhi, glo, ghi, gpu::LUT_SIZE)) page |= gpu::PAGE_SKIP;
                if (allEmpty) page |= gpu::PAGE_CONSTANT;
                pages[idx(x, y, z)] = page;
            }
    });
    for (size_t i = 0; i < n; ++i) {
        const uint32_t p = pages[i];
        if (p & gpu::PAGE_CONSTANT) ++plan.constant;
        if (p & gpu::PAGE_SKIP) ++plan.transparent;
        if (!(p & (gpu::PAGE_CONSTANT | gpu::PAGE_SKIP))) ++plan.visible;
    }
}

PageTable planPages(const store::StoreReader& reader, const TransferFunction& tf,
                    bool gradientFromStore) {
    const store::StoreManifest& m = reader.manifest();
    PageTable t;
    int64_t total = 0, largest = 0;
    for (const store::LevelInfo& info : m.levels) {
        LevelPlan p;
        p.offset = total;
        p.layout = info.layout;
        total += p.layout.brickCount();
        largest = std::max(largest, p.layout.brickCount());
        t.plans.push_back(p);
    }
    // The table (and one level's summaries while it is planned) are sized by the manifest's
    // dims alone, whatever the store's files hold: bounded before they are allocated.
    const double bytes =
        double(total) * sizeof(uint32_t) + double(largest) * sizeof(store::BrickSummary);
    if (bytes > double(physicalMemoryBytes()) / 4)
        fail(ErrorCategory::Input, reader.folder().string(), ": ", total,
             " bricks need a page table and summaries of ", formatBytes(int64_t(bytes)),
             ", more than a quarter of this machine's memory (check the manifest's dims)");
    t.codes.resize(size_t(total));
    for (size_t l = 0; l < t.plans.size(); ++l)
        planLevel(reader, tf, int(l), gradientFromStore, t.plans[l],
                  t.codes.data() + t.plans[l].offset);
    return t;
}

int64_t PageTable::visible() const {
    int64_t n = 0;
    for (const LevelPlan& p : plans) n += p.visible;
    return n;
}

}  // namespace volcast::stream
