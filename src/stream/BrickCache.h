#pragma once
/// @file BrickCache.h
/// Decoded bricks in RAM under a byte budget (the host budget), least recently used evicted
/// first. Renderers gather atlas slots (a brick plus an apron of its neighbours' voxels) from
/// it, so a brick read for one slot's apron is not read again for its own slot. Thread-safe:
/// worker threads decode misses in parallel; a brick being used stays valid after eviction
/// (shared ownership), so the budget bounds the cache, not bricks in flight.

#include "store/StoreReader.h"

#include <list>
#include <map>
#include <memory>
#include <mutex>

namespace volcast::stream {
using store::Channel;
using store::Index3;
using store::StoreReader;

/// One brick's voxels (brickExtent of them, x fastest). Density bricks hold only density;
/// gradient bricks the gradient (3 per voxel, per mm along each index axis) and its magnitude.
struct BrickData {
    std::vector<float> density, gradient, gradientMagnitude;
    int64_t bytes() const {
        return int64_t((density.size() + gradient.size() + gradientMagnitude.size()) *
                       sizeof(float));
    }
};

struct BrickCacheStats {
    int64_t hits = 0, misses = 0, evicted = 0;  ///< misses: bricks decoded from the store
    int64_t bytes = 0;                          ///< held now
};

class BrickCache {
public:
    /// @p budgetBytes: the most the cache holds (at least one brick is always kept).
    BrickCache(StoreReader& reader, int64_t budgetBytes);

    enum class Kind { Density, Gradient };
    /// The brick, from memory or decoded from the store now (errors from readBrick propagate).
    std::shared_ptr<const BrickData> get(int level, const Index3& brick, Kind kind);

    BrickCacheStats stats() const;
    int64_t budget() const { return mBudget; }

private:
    struct Key {
        int level;
        Index3 brick;
        Kind kind;
        auto operator<=>(const Key&) const = default;
    };
    struct Entry {
        std::shared_ptr<const BrickData> data;
        std::list<Key>::iterator lru;
    };

    StoreReader& mReader;
    const int64_t mBudget;
    mutable std::mutex mMutex;
    std::map<Key, Entry> mEntries;
    std::list<Key> mLru;  // most recently used first
    BrickCacheStats mStats;
};

}  // namespace volcast::stream
