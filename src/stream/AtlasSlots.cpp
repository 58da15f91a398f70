#include "stream/AtlasSlots.h"

#include "core/Error.h"

#include <algorithm>

namespace volcast::stream {

AtlasSlots::AtlasSlots(int64_t capacity) {
    if (capacity < 1) fail(ErrorCategory::Usage, "an atlas needs at least one slot");
    mKey.assign(size_t(capacity), NONE);
    mLastUse.assign(size_t(capacity), 0);
    mBatchOf.assign(size_t(capacity), 0);
    for (int64_t s = capacity - 1; s >= 0; --s) mFree.push_back(s);  // slot 0 first
}

int64_t AtlasSlots::find(int64_t key) const {
    auto it = mIndex.find(key);
    return it == mIndex.end() ? NONE : it->second;
}

bool AtlasSlots::pinned(int64_t slot) const {
    return mBatchOf[size_t(slot)] == mBatch;
}

void AtlasSlots::touch(int64_t slot) {
    const size_t s = size_t(slot);
    if (mKey[s] == NONE) return;
    if (pinned(slot)) {  // not in mByAge until the batch ends
        mLastUse[s] = ++mClock;
        return;
    }
    mByAge.erase({mLastUse[s], slot});
    mLastUse[s] = ++mClock;
    mByAge.insert({mLastUse[s], slot});
}

void AtlasSlots::beginBatch() {
    for (int64_t slot : mPinned)
        if (mKey[size_t(slot)] != NONE) mByAge.insert({mLastUse[size_t(slot)], slot});
    mPinned.clear();
    ++mBatch;
}

AtlasSlots::Assignment AtlasSlots::assign(int64_t key) {
    Assignment a;
    if (!mFree.empty()) {
        a.slot = mFree.back();
        mFree.pop_back();
    } else {
        // Slots filled in this batch are not in mByAge: they are not evictable.
        const auto oldest = mByAge.begin();
        if (oldest == mByAge.end()) return a;
        a.slot = oldest->second;
        a.evicted = mKey[size_t(a.slot)];
        mByAge.erase(oldest);
        mIndex.erase(a.evicted);
    }
    const size_t s = size_t(a.slot);
    mKey[s] = key;
    mLastUse[s] = ++mClock;
    mBatchOf[s] = mBatch;
    mPinned.push_back(a.slot);
    mIndex[key] = a.slot;
    return a;
}

void AtlasSlots::release(int64_t slot) {
    const size_t s = size_t(slot);
    if (mKey[s] == NONE) return;
    if (pinned(slot))
        std::erase(mPinned, slot);
    else
        mByAge.erase({mLastUse[s], slot});
    mIndex.erase(mKey[s]);
    mKey[s] = NONE;
    mFree.push_back(slot);
}

}  // namespace volcast::stream
