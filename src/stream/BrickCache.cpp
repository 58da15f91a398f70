#include "stream/BrickCache.h"

#include "classify/Gradient.h"

namespace volcast::stream {

BrickCache::BrickCache(StoreReader& reader, int64_t budgetBytes)
    : mReader(reader), mBudget(std::max<int64_t>(budgetBytes, 0)) {}

std::shared_ptr<const BrickData> BrickCache::get(int level, const Index3& brick, Kind kind) {
    const Key key{level, brick, kind};
    {
        std::lock_guard<std::mutex> lock(mMutex);
        if (auto it = mEntries.find(key); it != mEntries.end()) {
            mLru.splice(mLru.begin(), mLru, it->second.lru);
            ++mStats.hits;
            return it->second.data;
        }
    }
    // Decode outside the lock so that misses proceed in parallel. Two threads missing the same
    // brick both decode it; the second insert finds the first and keeps it.
    auto data = std::make_shared<BrickData>();
    if (kind == Kind::Density) {
        mReader.readBrick(level, Channel::Density, brick, data->density);
    } else {
        mReader.readBrick(level, Channel::Gradient, brick, data->gradient);
        if (mReader.manifest().storesChannel(Channel::GradientMagnitude)) {
            mReader.readBrick(level, Channel::GradientMagnitude, brick, data->gradientMagnitude);
        } else {  // derived here from the gradient just read, rather than reading it again
            const std::vector<float>& g = data->gradient;
            data->gradientMagnitude.resize(g.size() / 3);
            for (size_t i = 0; i < data->gradientMagnitude.size(); ++i)
                data->gradientMagnitude[i] =
                    gradientMagnitude({g[3 * i], g[3 * i + 1], g[3 * i + 2]});
        }
    }
    std::lock_guard<std::mutex> lock(mMutex);
    ++mStats.misses;
    if (auto it = mEntries.find(key); it != mEntries.end()) return it->second.data;
    mLru.push_front(key);
    mEntries.emplace(key, Entry{data, mLru.begin()});
    mStats.bytes += data->bytes();
    while (mStats.bytes > mBudget && mLru.size() > 1) {
        auto victim = mEntries.find(mLru.back());
        mStats.bytes -= victim->second.data->bytes();
        mEntries.erase(victim);
        mLru.pop_back();
        ++mStats.evicted;
    }
    return data;
}

BrickCacheStats BrickCache::stats() const {
    std::lock_guard<std::mutex> lock(mMutex);
    return mStats;
}

}  // namespace volcast::stream
