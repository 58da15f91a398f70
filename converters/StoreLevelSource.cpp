#include "converters/StoreLevelSource.h"

#include "core/Error.h"

#include <tbb/parallel_for.h>

#include <cstring>

namespace volcast {

StoreLevelSource::StoreLevelSource(store::StoreReader& reader, int level)
    : mReader(reader), mLevel(level) {
    const store::StoreManifest& m = reader.manifest();
    mInfo.dims = m.levels.at(size_t(level)).layout.dims;
    mInfo.spacingMm = m.levels[size_t(level)].spacingMm;
    mInfo.dtype = DType::Float32;
    mInfo.source = str(reader.folder().string(), " (level ", level, ")");
    mInfo.format = "volcast";
}

void StoreLevelSource::selectPlanes(int64_t first, int64_t end) {
    checkSelection(first, end);
    mNext = first;
}

void StoreLevelSource::loadRow(int64_t bz) {
    const store::StoreManifest& m = mReader.manifest();
    const store::LevelLayout& layout = m.levels[size_t(mLevel)].layout;
    const int64_t B = m.brickSize, nx = layout.dims[0], ny = layout.dims[1];
    const int64_t depth = std::min(B, layout.dims[2] - bz * B);
    mRow.resize(size_t(nx * ny * depth));
    const int64_t bricksX = layout.bricks[0];
    tbb::parallel_for(int64_t(0), bricksX * layout.bricks[1], [&](int64_t i) {
        const store::Index3 b{i % bricksX, i / bricksX, bz};
        std::vector<float> voxels;
        mReader.readBrick(mLevel, store::Channel::Density, b, voxels);
        const store::Index3 e = store::brickExtent(layout, m.brickSize, b);
        for (int64_t z = 0; z < e[2]; ++z)
            for (int64_t y = 0; y < e[1]; ++y)
                std::memcpy(mRow.data() + size_t((z * ny + b[1] * B + y) * nx + b[0] * B),
                            voxels.data() + size_t((z * e[1] + y) * e[0]),
                            size_t(e[0]) * sizeof(float));
    });
    mRowZ = bz;
}

void StoreLevelSource::readPlanes(int64_t count, float* out) {
    if (count < 0 || count > mInfo.dims[2] - mNext)
        fail(ErrorCategory::Internal, mInfo.source, ": asked for ", count, " planes from plane ",
             mNext, " of ", mInfo.dims[2]);
    const int64_t B = mReader.manifest().brickSize;
    const size_t plane = size_t(mInfo.dims[0] * mInfo.dims[1]);
    for (int64_t p = 0; p < count; ++p, ++mNext) {
        if (mNext / B != mRowZ) loadRow(mNext / B);
        std::memcpy(out + size_t(p) * plane, mRow.data() + size_t(mNext % B) * plane,
                    plane * sizeof(float));
    }
}

}  // namespace volcast
