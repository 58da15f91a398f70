#pragma once
/// @file BrickStreamer.h
/// The streaming policy of the ray caster, independent of the graphics API: the page table of
/// every level under the current transfer function, which brick occupies which atlas slot,
/// what a pass's requests load and what they evict (least recently used first), slot filling
/// through the host brick cache, prefetching, and the skip map of resident cells.
///
/// A frame runs as passes (vk/VkRenderer.h): rays stop at a brick that is visible but not
/// resident and mark a request; after the pass the backend hands the marks to takeRequests,
/// load() makes the requested bricks resident through the backend's AtlasBackend, and the
/// next pass resumes the waiting rays. The streamer never touches GPU memory itself: it fills
/// the backend's staging memory and says which slots and page entries to send.

#include "classify/TransferFunction.h"
#include "render/RenderSettings.h"
#include "store/StoreReader.h"
#include "stream/AtlasLayout.h"
#include "stream/AtlasSlots.h"
#include "stream/BrickCache.h"
#include "stream/PagePlan.h"

#include <cstdint>
#include <memory>
#include <span>
#include <utility>
#include <vector>

namespace volcast::stream {

/// Consecutive page-table entries [first, first + count).
struct PageRun {
    int64_t first = 0, count = 0;
};

/// What the streamer needs of a backend's atlas, page table and staging memory.
class AtlasBackend {
public:
    virtual ~AtlasBackend() = default;
    /// Host memory for one batch of BrickStreamer::batchSlots() slots, laid out by
    /// SlotFormat::densityOffset and gradientOffset; the streamer fills it before upload().
    virtual uint8_t* staging() = 0;
    /// Sends staged slot i to atlas slot @p slots[i] (i < slots.size()) and then the page
    /// entries @p runs of @p pages to the device's page table, after any pass in flight has
    /// finished reading them. @p slots may be empty (page entries alone).
    virtual void upload(std::span<const int64_t> slots, std::span<const PageRun> runs,
                        const uint32_t* pages) = 0;
};

/// Budgets, already resolved (see AtlasLayout.h's defaults).
struct StreamBudget {
    int64_t gpuBytes = 0;   ///< atlas
    /// RAM for bricks: a quarter (at most StoreReader's default) for the reader's compressed
    /// chunk files, the rest for decoded bricks.
    int64_t hostBytes = 0;
    /// Bricks uploaded per pass at most (0: as many as the atlas takes).
    int64_t maxUploadsPerPass = 0;
};

/// What one load() did, added to the caller's counts.
struct LoadStats {
    int64_t uploaded = 0;     ///< brick uploads into the atlas
    int64_t evicted = 0;      ///< slots given up for another brick
    int64_t uploadBytes = 0;  ///< slot texels and page entries sent
    double ioMs = 0, uploadMs = 0;
};

class BrickStreamer {
public:
    /// Plans the pages of every level of @p reader's store for @p tf (bound to the store:
    /// render/StoreTransferFunction.h) and sizes the atlas for @p budget within @p limits.
    /// Throws Error(Usage) as slotFormat and atlasShape do.
    BrickStreamer(store::StoreReader& reader, const TransferFunction& tf,
                  const RenderSettings& settings, const StreamBudget& budget,
                  const AtlasLimits& limits);

    const SlotFormat& slot() const { return mSlot; }
    const AtlasShape& shape() const { return mShape; }
    /// Slots per upload batch (what the backend's staging holds).
    int64_t batchSlots() const { return mBatchSlots; }
    int64_t pageCount() const { return int64_t(mPages.codes.size()); }
    /// The page table of every level (Shared.h's codes), as the device should hold it.
    const std::vector<uint32_t>& pages() const { return mPages.codes; }
    const LevelPlan& plan(int level) const { return mPages.plans[size_t(level)]; }
    int levels() const { return int(mPages.plans.size()); }
    /// Bricks visible under the TF over all levels.
    int64_t visibleBricks() const { return mPages.visible(); }
    const TransferFunction& transferFunction() const { return mTf; }
    /// The decoded bricks' share of StreamBudget::hostBytes.
    int64_t hostBudget() const { return mCache.budget(); }
    BrickCacheStats cacheStats() const { return mCache.stats(); }
    /// Bricks of @p level in the atlas now.
    int64_t resident(int level) const;

    /// A new TF of the same slot format (the caller checks that): pages are planned again;
    /// resident bricks that stay visible keep their slots, those that become transparent give
    /// them up; cell masks are redone. Sends the whole page table through @p backend.
    void setTransferFunction(const TransferFunction& tf, AtlasBackend& backend);

    /// After a pass with stamp @p stamp: @p marks holds per page of every level the stamp of
    /// the last pass that requested it, then per page the stamp of the last pass that sampled
    /// it (Shared.h's BINDING_MARKS). Records the sampled slots of @p level as the most
    /// recently used and returns the requested pages.
    std::vector<int64_t> takeRequests(int level, const uint32_t* marks, uint32_t stamp);

    /// Makes as many of @p requested (pages of @p level) resident as the atlas allows in one
    /// pass, in batches through @p backend; returns those that did not fit. On a read error
    /// the atlas and page table stay consistent (unfilled slots are freed) and it rethrows.
    std::vector<int64_t> load(int level, const std::vector<int64_t>& requested,
                              AtlasBackend& backend, LoadStats& stats);

    /// Cuts @p leftover (pages load() could not take) to what is worth decoding ahead while a
    /// pass runs: as many as the next upload takes, and nothing when the host cache could not
    /// hold them with their neighbours.
    void trimPrefetch(std::vector<int64_t>& leftover) const;
    /// Decodes what the slots of @p pagesWanted (of @p level) need into the host cache.
    void decode(int level, const std::vector<int64_t>& pagesWanted);

    /// Skip-map cells of @p level per axis (cells of cellEdge voxels).
    store::Index3 skipCells(int level) const;
    /// Whether the skip map last marked sent is @p level's and still current.
    bool skipMapCurrent(int level) const { return !mSkipDirty && mSkipLevel == level; }
    /// The skip map of @p level (SkipMap.h) from the page flags and the resident bricks' cell
    /// masks, one byte per cell, x fastest. A stale map is still right (a cell known to be
    /// transparent stays so until the TF changes, which makes it stale), only less sparse.
    std::vector<uint8_t> buildSkipMap(int level) const;
    /// The backend has sent @p level's map built now.
    void skipMapSent(int level) { mSkipLevel = level, mSkipDirty = false; }

private:
    void updateCellMask(int64_t slot);
    float* cellRanges(int64_t slot) { return mCellRanges.data() + size_t(slot) * mCellFloats; }
    /// Frees @p slots[from..] and sends the page entries @p dirty (a failed batch).
    void abandon(const std::vector<std::pair<int64_t, int64_t>>& assigned, size_t from,
                 const std::vector<int64_t>& dirty, AtlasBackend& backend);

    store::StoreReader& mReader;
    const store::StoreManifest& mManifest;
    TransferFunction mTf;
    const bool mCellSkipping;
    const int64_t mMaxUploads;
    const SlotFormat mSlot;
    const size_t mCellFloats;
    PageTable mPages;
    const AtlasShape mShape;
    const int64_t mBatchSlots;
    AtlasSlots mSlots;
    BrickCache mCache;
    /// Per slot, cellRangeFloats of the voxels its cells interpolate; NaN until filled.
    std::vector<float> mCellRanges;
    /// Per slot, bit c set when cell c may be visible under the TF (all set until filled).
    std::vector<uint64_t> mSlotMasks;
    int mSkipLevel = -1;
    bool mSkipDirty = true;
};

}  // namespace volcast::stream
