#pragma once
/// @file AtlasSlots.h
/// Which brick occupies which atlas slot, and which slot to give up next: least recently used
/// first, never a slot filled in the current batch (those hold the bricks that waiting rays
/// need now). Plain C++ (no Vulkan), unit-tested on its own.

#include <cstddef>
#include <cstdint>
#include <set>
#include <unordered_map>
#include <utility>
#include <vector>

namespace volcast::stream {

class AtlasSlots {
public:
    static constexpr int64_t NONE = -1;

    explicit AtlasSlots(int64_t capacity);

    int64_t capacity() const { return int64_t(mKey.size()); }
    int64_t occupied() const { return int64_t(mIndex.size()); }
    /// The slot holding @p key, or NONE.
    int64_t find(int64_t key) const;
    /// The brick in @p slot, or NONE.
    int64_t keyOf(int64_t slot) const { return mKey[size_t(slot)]; }
    /// Records a use of @p slot now (it becomes the most recently used).
    void touch(int64_t slot);

    /// Starts a batch of assignments: slots assigned before are evictable again.
    void beginBatch();
    struct Assignment {
        int64_t slot = NONE;     ///< NONE: every slot holds a brick of this batch
        int64_t evicted = NONE;  ///< the brick that had the slot, if any
    };
    /// A slot for @p key (not resident): a free one, else the least recently used one.
    Assignment assign(int64_t key);
    /// Empties @p slot (its brick is gone from the page table).
    void release(int64_t slot);

private:
    bool pinned(int64_t slot) const;

    std::vector<int64_t> mKey;       // per slot: brick key or NONE
    std::vector<uint64_t> mLastUse;  // per slot: clock of the last use
    std::vector<uint64_t> mBatchOf;  // per slot: batch that filled it
    std::vector<int64_t> mFree;      // free slots, taken from the back
    std::vector<int64_t> mPinned;    // filled in this batch (not evictable, not in mByAge)
    std::set<std::pair<uint64_t, int64_t>> mByAge;  // other occupied slots, oldest first
    std::unordered_map<int64_t, int64_t> mIndex;    // key -> slot
    uint64_t mClock = 0, mBatch = 1;
};

}  // namespace volcast::stream
