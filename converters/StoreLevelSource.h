#pragma once
/// @file StoreLevelSource.h
/// One level of a store's density as a VolumeSource: a split conversion makes each pyramid
/// level from the level below as written, since no process holds all of its planes.

#include "converters/VolumeSource.h"
#include "store/StoreReader.h"

namespace volcast {

class StoreLevelSource final : public VolumeSource {
public:
    StoreLevelSource(store::StoreReader& reader, int level);

    const VolumeInfo& info() const override { return mInfo; }
    /// Reads the bricks of a brick row of the level at a time (in parallel), each once.
    void readPlanes(int64_t count, float* out) override;
    int64_t nextPlane() const override { return mNext; }
    void rewind() override { mNext = 0; }
    void selectPlanes(int64_t first, int64_t end) override;

private:
    void loadRow(int64_t bz);

    store::StoreReader& mReader;
    int mLevel;
    VolumeInfo mInfo;
    int64_t mNext = 0;
    int64_t mRowZ = -1;       ///< brick row z held in mRow; -1: none
    std::vector<float> mRow;  ///< its planes, x fastest
};

}  // namespace volcast
