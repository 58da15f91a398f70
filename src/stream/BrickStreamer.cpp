#include "stream/BrickStreamer.h"

#include "core/Error.h"
#include "core/Parallel.h"
#include "stream/SkipMap.h"
#include "stream/SlotFill.h"

#include "include/Shared.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <limits>

namespace volcast::stream {
namespace {

constexpr int64_t STAGING_BYTES = 64ll << 20;  // bricks per upload batch: this much staging

double msSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

/// @p pages (sorted, unique) as runs of consecutive entries.
std::vector<PageRun> runsOf(const std::vector<int64_t>& pages) {
    std::vector<PageRun> runs;
    for (int64_t p : pages) {
        if (!runs.empty() && runs.back().first + runs.back().count == p)
            ++runs.back().count;
        else
            runs.push_back({p, 1});
    }
    return runs;
}

/// The host budget holds the reader's compressed chunk files and the decoded bricks: the chunks
/// get a quarter of it, at most the reader's default.
int64_t chunkShare(int64_t hostBytes) {
    return std::min(store::StoreReader::DEFAULT_CHUNK_CACHE_BYTES, hostBytes / 4);
}

}  // namespace

BrickStreamer::BrickStreamer(store::StoreReader& reader, const TransferFunction& tf,
                             const RenderSettings& settings, const StreamBudget& budget,
                             const AtlasLimits& limits)
    : mReader(reader),
      mManifest(reader.manifest()),
      mTf(tf),
      mCellSkipping(settings.cellSkipping),
      mMaxUploads(budget.maxUploadsPerPass),
      mSlot(slotFormat(tf, settings, mManifest, reader.folder().string())),
      mCellFloats(cellRangeFloats(mManifest.brickSize)),
      mPages(planPages(reader, tf, mSlot.gradient)),
      mShape(atlasShape(budget.gpuBytes, mSlot, mPages.visible(), limits)),
      mBatchSlots(std::clamp<int64_t>(STAGING_BYTES / mSlot.bytes(), 1, mShape.capacity)),
      mSlots(mShape.capacity),
      mCache(reader, budget.hostBytes - chunkShare(budget.hostBytes)),
      mCellRanges(size_t(mShape.capacity) * mCellFloats, std::numeric_limits<float>::quiet_NaN()),
      mSlotMasks(size_t(mShape.capacity), ~uint64_t(0)) {
    reader.setChunkCacheBudget(chunkShare(budget.hostBytes));
}

int64_t BrickStreamer::resident(int level) const {
    const LevelPlan& p = plan(level);
    int64_t n = 0;
    for (int64_t i = 0; i < mSlots.capacity(); ++i) {
        const int64_t key = mSlots.keyOf(i);
        if (key >= p.offset && key < p.offset + p.layout.brickCount()) ++n;
    }
    return n;
}

void BrickStreamer::setTransferFunction(const TransferFunction& tf, AtlasBackend& backend) {
    PageTable fresh = planPages(mReader, tf, mSlot.gradient);
    for (size_t i = 0; i < fresh.codes.size(); ++i) {
        const uint32_t slot = mPages.codes[i] & gpu::PAGE_SLOT_MASK;
        const bool resident = slot != gpu::PAGE_NO_SLOT;
        const uint32_t flags = fresh.codes[i] & ~gpu::PAGE_SLOT_MASK;
        if (resident && !(flags & (gpu::PAGE_SKIP | gpu::PAGE_CONSTANT))) {
            fresh.codes[i] = flags | slot;  // the atlas holds voxels, not colours: still valid
        } else {
            if (resident) mSlots.release(mSlots.find(int64_t(i)));
            fresh.codes[i] = flags | gpu::PAGE_NO_SLOT;
        }
    }
    mPages = std::move(fresh);
    mTf = tf;
    // Cells hidden or shown by the new TF: resident bricks' masks from their stored ranges.
    for (int64_t slot = 0; slot < mSlots.capacity(); ++slot) updateCellMask(slot);
    mSkipDirty = true;
    const PageRun all{0, pageCount()};
    backend.upload({}, std::span(&all, 1), mPages.codes.data());
}

std::vector<int64_t> BrickStreamer::takeRequests(int level, const uint32_t* marks, uint32_t stamp) {
    const LevelPlan& p = plan(level);
    const int64_t total = pageCount();
    std::vector<int64_t> requested;
    for (int64_t i = 0; i < p.layout.brickCount(); ++i) {
        const int64_t key = p.offset + i;
        // Least recently used: the bricks this pass sampled are the newest.
        if (marks[total + key] == stamp)
            if (const int64_t slot = mSlots.find(key); slot != AtlasSlots::NONE) mSlots.touch(slot);
        if (marks[key] == stamp) requested.push_back(key);
    }
    return requested;
}

void BrickStreamer::trimPrefetch(std::vector<int64_t>& leftover) const {
    if (leftover.size() > size_t(mSlots.capacity())) leftover.resize(size_t(mSlots.capacity()));
    const int64_t B = mManifest.brickSize;
    const int64_t brickBytes = B * B * B * 4 * (mSlot.gradient ? 5 : 1);
    if (int64_t(leftover.size()) * 27 * brickBytes > mCache.budget()) leftover.clear();
}

void BrickStreamer::decode(int level, const std::vector<int64_t>& pagesWanted) {
    const LevelPlan& p = plan(level);
    const store::LevelLayout& L = p.layout;
    // A slot's apron reaches into all 26 neighbours (aprons are 1..brickSize voxels).
    std::vector<int64_t> needed;
    for (int64_t key : pagesWanted) {
        const store::Index3 b = brickOfPage(L, key - p.offset);
        for (int64_t dz = -1; dz <= 1; ++dz)
            for (int64_t dy = -1; dy <= 1; ++dy)
                for (int64_t dx = -1; dx <= 1; ++dx) {
                    const store::Index3 n{b[0] + dx, b[1] + dy, b[2] + dz};
                    if (n[0] < 0 || n[1] < 0 || n[2] < 0 || n[0] >= L.bricks[0] ||
                        n[1] >= L.bricks[1] || n[2] >= L.bricks[2])
                        continue;
                    needed.push_back((n[2] * L.bricks[1] + n[1]) * L.bricks[0] + n[0]);
                }
    }
    std::sort(needed.begin(), needed.end());
    needed.erase(std::unique(needed.begin(), needed.end()), needed.end());
    // Reads drop OpenVDB grids: a faulty chunk must not cancel the other reads.
    parallelForAll(size_t(0), needed.size(), [&](size_t i) {
        const store::Index3 b = brickOfPage(L, needed[i]);
        mCache.get(level, b, BrickCache::Kind::Density);
        if (mSlot.gradient) mCache.get(level, b, BrickCache::Kind::Gradient);
    });
}

std::vector<int64_t> BrickStreamer::load(int level, const std::vector<int64_t>& requested,
                                         AtlasBackend& backend, LoadStats& st) {
    mSlots.beginBatch();
    std::vector<std::pair<int64_t, int64_t>> assigned;  // page, slot
    std::vector<int64_t> leftover, dirty;
    uint32_t* pg = mPages.codes.data();
    const size_t cap = mMaxUploads > 0 ? size_t(mMaxUploads) : requested.size();
    for (int64_t key : requested) {
        const AtlasSlots::Assignment a = leftover.empty() && assigned.size() < cap
                                             ? mSlots.assign(key)
                                             : AtlasSlots::Assignment{};
        if (a.slot == AtlasSlots::NONE) {
            leftover.push_back(key);
            continue;
        }
        if (a.evicted != AtlasSlots::NONE) {
            pg[a.evicted] = (pg[a.evicted] & ~gpu::PAGE_SLOT_MASK) | gpu::PAGE_NO_SLOT;
            dirty.push_back(a.evicted);
            ++st.evicted;
        }
        assigned.emplace_back(key, a.slot);
    }
    const LevelPlan& p = plan(level);
    for (size_t first = 0; first < assigned.size(); first += size_t(mBatchSlots)) {
        const size_t n = std::min(assigned.size() - first, size_t(mBatchSlots));
        std::vector<int64_t> keys, slots;
        for (size_t i = 0; i < n; ++i) keys.push_back(assigned[first + i].first);
        for (size_t i = 0; i < n; ++i) slots.push_back(assigned[first + i].second);
        auto t0 = std::chrono::steady_clock::now();
        try {
            decode(level, keys);
            st.ioMs += msSince(t0);
            t0 = std::chrono::steady_clock::now();
            uint8_t* base = backend.staging();
            tbb::parallel_for(size_t(0), n, [&](size_t i) {
                const store::Index3 b = brickOfPage(p.layout, keys[i] - p.offset);
                float* gradient = mSlot.gradient
                                      ? reinterpret_cast<float*>(
                                            base + mSlot.gradientOffset(int64_t(i), mBatchSlots))
                                      : nullptr;
                fillSlot(mCache, mManifest, level, b, mSlot, base + mSlot.densityOffset(int64_t(i)),
                         gradient, cellRanges(slots[i]));
                updateCellMask(slots[i]);  // the GPU reads it only after this batch's upload
            });
        } catch (...) {
            abandon(assigned, first, dirty, backend);
            throw;
        }
        for (size_t i = 0; i < n; ++i) {
            const int64_t key = keys[i];
            pg[key] = (pg[key] & ~gpu::PAGE_SLOT_MASK) | packSlot(mShape, slots[i]);
            dirty.push_back(key);
        }
        // Changed page entries only, as runs of consecutive pages.
        std::sort(dirty.begin(), dirty.end());
        dirty.erase(std::unique(dirty.begin(), dirty.end()), dirty.end());
        backend.upload(slots, runsOf(dirty), pg);
        st.uploadMs += msSince(t0);
        mSkipDirty = true;  // resident bricks and their cells changed
        st.uploaded += int64_t(n);
        st.uploadBytes += int64_t(n) * mSlot.bytes() + int64_t(dirty.size()) * 4;
        dirty.clear();
    }
    return leftover;
}

void BrickStreamer::abandon(const std::vector<std::pair<int64_t, int64_t>>& assigned, size_t from,
                            const std::vector<int64_t>& dirty, AtlasBackend& backend) {
    // A brick could not be read (the error names it). Leave the atlas consistent for a caller
    // that goes on: slots not yet filled become free, and the device learns of the evictions
    // (those bricks' slots were not overwritten, but are free now).
    for (size_t i = from; i < assigned.size(); ++i) mSlots.release(assigned[i].second);
    mSkipDirty = true;
    std::vector<int64_t> sorted = dirty;
    std::sort(sorted.begin(), sorted.end());
    sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
    backend.upload({}, runsOf(sorted), mPages.codes.data());
}

void BrickStreamer::updateCellMask(int64_t slot) {
    mSlotMasks[size_t(slot)] =
        visibleCells(cellRanges(slot), mManifest.brickSize, mTf, mCellSkipping);
}

store::Index3 BrickStreamer::skipCells(int level) const {
    const store::Index3& d = plan(level).layout.dims;
    const int C = cellEdge(mManifest.brickSize);
    return {(d[0] + C - 1) / C, (d[1] + C - 1) / C, (d[2] + C - 1) / C};
}

std::vector<uint8_t> BrickStreamer::buildSkipMap(int level) const {
    const LevelPlan& p = plan(level);
    const store::LevelLayout& L = p.layout;
    const store::Index3 cd = skipCells(level);
    const int N = cellsPerBrickAxis(mManifest.brickSize);
    std::vector<uint8_t> cells(size_t(cd[0] * cd[1] * cd[2]));
    const uint32_t* pg = mPages.codes.data();
    const auto cellAt = [&](int64_t x, int64_t y, int64_t z) -> uint8_t& {
        return cells[size_t((z * cd[1] + y) * cd[0] + x)];
    };
    // Per brick: all its cells empty (1) when the TF hides it, else visible (0) unless its
    // resident voxels show a cell transparent. Cells of bricks not resident stay visible:
    // a ray stops there and asks for the brick.
    tbb::parallel_for(int64_t(0), L.bricks[2], [&](int64_t bz) {
        for (int64_t by = 0; by < L.bricks[1]; ++by)
            for (int64_t bx = 0; bx < L.bricks[0]; ++bx) {
                const int64_t key = p.offset + (bz * L.bricks[1] + by) * L.bricks[0] + bx;
                const uint32_t page = pg[key];
                uint64_t visible = ~uint64_t(0);
                if (page & gpu::PAGE_SKIP)
                    visible = 0;
                else if (!(page & gpu::PAGE_CONSTANT) &&
                         (page & gpu::PAGE_SLOT_MASK) != gpu::PAGE_NO_SLOT)
                    visible = mSlotMasks[size_t(mSlots.find(key))];
                for (int cz = 0; cz < N; ++cz)
                    for (int cy = 0; cy < N; ++cy)
                        for (int cx = 0; cx < N; ++cx) {
                            const store::Index3 c{bx * N + cx, by * N + cy, bz * N + cz};
                            if (c[0] >= cd[0] || c[1] >= cd[1] || c[2] >= cd[2]) continue;
                            const int bit = (cz * N + cy) * N + cx;
                            cellAt(c[0], c[1], c[2]) = (visible >> bit) & 1u ? 0 : 1;
                        }
            }
    });
    chessboardDistance(cells, cd);
    return cells;
}

}  // namespace volcast::stream
