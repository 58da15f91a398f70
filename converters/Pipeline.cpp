#include "converters/Pipeline.h"

#include "core/Error.h"
#include "core/Parallel.h"
#include "core/System.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

namespace volcast {

using store::Index3;

std::optional<Plane> Downsampler::push(const Plane& in) {
    const int64_t nx = mDims[0], ny = mDims[1];
    CHECK_EQ(int64_t(in.size()), nx * ny);
    // 2x2 box sums in double (exact for any float), halved in z when the partner arrives.
    const int64_t hx = (nx + 1) / 2, hy = (ny + 1) / 2;
    const bool even = mReceived++ % 2 == 0;
    if (even) mPending.assign(size_t(hx * hy), 0.0);
    for (int64_t j = 0; j < hy; ++j) {
        const float* r0 = in.data() + 2 * j * nx;
        const float* r1 = in.data() + std::min(2 * j + 1, ny - 1) * nx;
        for (int64_t i = 0; i < hx; ++i) {
            const int64_t i1 = std::min(2 * i + 1, nx - 1);
            mPending[size_t(j * hx + i)] +=
                double(r0[2 * i]) + double(r0[i1]) + double(r1[2 * i]) + double(r1[i1]);
        }
    }
    if (even) return std::nullopt;
    Plane down(mPending.size());
    for (size_t i = 0; i < down.size(); ++i) down[i] = float(mPending[i] / 8.0);
    mPending.clear();
    return down;
}

std::optional<Plane> Downsampler::finish() {
    if (mPending.empty()) return std::nullopt;
    Plane down(mPending.size());  // an odd plane count: the last plane replicated in z
    for (size_t i = 0; i < down.size(); ++i) down[i] = float(mPending[i] / 4.0);
    mPending.clear();
    return down;
}

LevelBuilder::LevelBuilder(const store::StoreManifest& manifest, int level,
                           store::StoreWriter& writer, GradientEstimator estimator,
                           LevelBuilder* next, Progress* progress, LevelShare share)
    : mManifest(manifest),
      mLevel(manifest.levels.at(size_t(level))),
      mWriter(writer),
      mEstimator(estimator),
      mNext(next),
      mProgress(progress),
      mSlabPlanes(manifest.chunkBricks[2] * manifest.brickSize),
      mHalo(gradientReach(estimator)),
      // White noise averaged over the 2x2x2 boxes of each level: sigma / sqrt(8) per level.
      mNoiseSigma(manifest.gradientNoiseSigma * std::pow(8.0, -0.5 * level)),
      mShare(share),
      mDown(mLevel.layout.dims) {
    const store::LevelLayout& layout = mLevel.layout;
    const int64_t perSlab = layout.chunks[0] * layout.chunks[1];
    mShare.endChunk = std::min(mShare.endChunk, perSlab * layout.chunks[2]);
    mShare.firstChunk = std::clamp<int64_t>(mShare.firstChunk, 0, mShare.endChunk);
    if (mShare.firstChunk < mShare.endChunk) {
        mSlabStart = mShare.firstChunk / perSlab * mSlabPlanes;
        mSlabEnd =
            std::min((mShare.endChunk - 1) / perSlab * mSlabPlanes + mSlabPlanes, layout.dims[2]);
        mStartPlane = mFirstPlane = std::max<int64_t>(mSlabStart - mHalo, 0);
        mEndPlane = std::min(mSlabEnd + mHalo, layout.dims[2]);
    }
    mReceived = mFirstPlane;
    // The next level takes every plane of this one.
    CHECK(!mNext || (mFirstPlane == 0 && mEndPlane == layout.dims[2]));
}

const Plane& LevelBuilder::plane(int64_t z) const {
    z = std::clamp<int64_t>(z, 0, mLevel.layout.dims[2] - 1);
    CHECK_GE(z, mFirstPlane);
    CHECK_LT(z, mReceived);
    return mPlanes[size_t(z - mFirstPlane)];
}

void LevelBuilder::push(Plane&& in) {
    CHECK_EQ(int64_t(in.size()), mLevel.layout.dims[0] * mLevel.layout.dims[1]);
    CHECK_LT(mReceived, mEndPlane);
    if (mNext)
        if (std::optional<Plane> down = mDown.push(in)) mNext->push(std::move(*down));
    mPlanes.push_back(std::move(in));
    ++mReceived;
    const int64_t slabEnd = std::min(mSlabStart + mSlabPlanes, mSlabEnd);
    // A slab is ready once the planes after it (its upper halo) have arrived.
    if (mSlabStart < mSlabEnd && mReceived >= std::min(slabEnd + mHalo, mEndPlane)) processSlab();
}

void LevelBuilder::finish() {
    CHECK_EQ(mReceived, mEndPlane);
    while (mSlabStart < mSlabEnd) processSlab();
    if (mNext) {
        if (std::optional<Plane> down = mDown.finish()) mNext->push(std::move(*down));
        mNext->finish();
    }
}

void LevelBuilder::processSlab() {
    throwIfInterrupted();
    const store::LevelLayout& layout = mLevel.layout;
    const int B = mManifest.brickSize;
    const Index3& cb = mManifest.chunkBricks;
    const int64_t slabEnd = std::min(mSlabStart + mSlabPlanes, layout.dims[2]);
    const int64_t cz = mSlabStart / mSlabPlanes;
    const bool withGradient = mManifest.hasChannel(store::Channel::Gradient);
    const std::array<int64_t, 3>& dims = layout.dims;
    std::array<double, 3> invSpacing;
    for (int a = 0; a < 3; ++a) invSpacing[a] = 1.0 / mLevel.spacingMm[a];

    // Plane pointers for z in [slabStart - halo, slabEnd + halo), clamped at the volume's faces.
    const int64_t zBase = mSlabStart - mHalo;
    std::vector<const float*> planes(size_t(slabEnd - mSlabStart + 2 * mHalo));
    for (int64_t z = zBase; z < slabEnd + mHalo; ++z) planes[size_t(z - zBase)] = plane(z).data();
    const int64_t nx = dims[0];
    auto fetch = [&](int64_t i, int64_t j, int64_t k) {
        return planes[size_t(k - zBase)][size_t(j * nx + i)];
    };

    const int64_t chunksX = layout.chunks[0], chunksY = layout.chunks[1];
    auto processChunk = [&](int64_t c) {
        const int64_t index = cz * chunksX * chunksY + c;
        if (index < mShare.firstChunk || index >= mShare.endChunk) return;
        const Index3 chunk{c % chunksX, c / chunksX, cz};
        std::vector<Index3> brickIds;
        for (int64_t bz = chunk[2] * cb[2]; bz < std::min((chunk[2] + 1) * cb[2], layout.bricks[2]);
             ++bz)
            for (int64_t by = chunk[1] * cb[1];
                 by < std::min((chunk[1] + 1) * cb[1], layout.bricks[1]); ++by)
                for (int64_t bx = chunk[0] * cb[0];
                     bx < std::min((chunk[0] + 1) * cb[0], layout.bricks[0]); ++bx)
                    brickIds.push_back({bx, by, bz});
        std::vector<store::BrickBuffers> bricks(brickIds.size());
        tbb::parallel_for(size_t(0), brickIds.size(), [&](size_t bi) {
            store::BrickBuffers& b = bricks[bi];
            b.brick = brickIds[bi];
            b.extent = store::brickExtent(layout, B, b.brick);
            const size_t n = size_t(b.extent[0] * b.extent[1] * b.extent[2]);
            b.density.resize(n);
            b.gradientMagnitude.resize(n);
            if (withGradient) b.gradient.resize(3 * n);
            const int64_t x0 = b.brick[0] * B, y0 = b.brick[1] * B, z0 = b.brick[2] * B;
            auto store = [&](size_t v, const std::array<float, 3>& g, float magnitude) {
                b.gradientMagnitude[v] = magnitude;
                if (withGradient) {
                    b.gradient[3 * v] = g[0];
                    b.gradient[3 * v + 1] = g[1];
                    b.gradient[3 * v + 2] = g[2];
                }
            };
            auto generic = [&](size_t v, int64_t x, int64_t y, int64_t z) {
                const auto g =
                    estimateGradient(mEstimator, fetch, x, y, z, dims, invSpacing, mNoiseSigma);
                store(v, g, gradientMagnitude(g));
            };
            const float sx = float(invSpacing[0] / 2), sy = float(invSpacing[1] / 2),
                        sz = float(invSpacing[2] / 2);
            size_t v = 0;
            for (int64_t z = z0; z < z0 + b.extent[2]; ++z)
                for (int64_t y = y0; y < y0 + b.extent[1]; ++y) {
                    const float* row = planes[size_t(z - zBase)] + y * nx;
                    std::copy(row + x0, row + x0 + b.extent[0], b.density.begin() + long(v));
                    const bool interiorRow = y > 0 && y + 1 < dims[1] && z > 0 &&
                                             z + 1 < dims[2];
                    if (mEstimator == GradientEstimator::Cd6 && interiorRow) {
                        // Hot path: eq. 1 in float on raw row pointers, in a branch-free loop
                        // the compiler vectorises. The row's ends at the volume's faces, and
                        // any voxel whose float arithmetic overflowed (extreme float data: a
                        // non-finite magnitude), go to the generic estimator, which works in
                        // double and saturates.
                        const float* ym = row - nx;
                        const float* yp = row + nx;
                        const float* zm = planes[size_t(z - 1 - zBase)] + y * nx;
                        const float* zp = planes[size_t(z + 1 - zBase)] + y * nx;
                        const int64_t x1 = x0 + b.extent[0];
                        const int64_t xa = std::max<int64_t>(x0, 1), xb = std::min(x1, nx - 1);
                        for (int64_t x = x0; x < xa; ++x) generic(v + size_t(x - x0), x, y, z);
                        // Row-relative pointers: element i is voxel x = x0 + i. The magnitude
                        // is gradientMagnitude()'s float expression, written out to vectorise.
                        float* gm = b.gradientMagnitude.data() + v;
                        const float *r = row + x0, *rym = ym + x0, *ryp = yp + x0,
                                    *rzm = zm + x0, *rzp = zp + x0;
                        const int64_t ia = xa - x0, ib = xb - x0;
                        if (withGradient) {
                            float* gv = b.gradient.data() + 3 * v;
                            for (int64_t i = ia; i < ib; ++i) {
                                const float gx = (r[i + 1] - r[i - 1]) * sx;
                                const float gy = (ryp[i] - rym[i]) * sy;
                                const float gz = (rzp[i] - rzm[i]) * sz;
                                gv[3 * i] = gx, gv[3 * i + 1] = gy, gv[3 * i + 2] = gz;
                                gm[i] = std::sqrt(gx * gx + gy * gy + gz * gz);
                            }
                        } else {
                            for (int64_t i = ia; i < ib; ++i) {
                                const float gx = (r[i + 1] - r[i - 1]) * sx;
                                const float gy = (ryp[i] - rym[i]) * sy;
                                const float gz = (rzp[i] - rzm[i]) * sz;
                                gm[i] = std::sqrt(gx * gx + gy * gy + gz * gz);
                            }
                        }
                        for (int64_t i = ia; i < ib; ++i)
                            if (!std::isfinite(gm[i])) generic(v + size_t(i), x0 + i, y, z);
                        for (int64_t x = std::max(xb, xa); x < x1; ++x)
                            generic(v + size_t(x - x0), x, y, z);
                        v += size_t(b.extent[0]);
                        continue;
                    }
                    for (int64_t x = x0; x < x0 + b.extent[0]; ++x, ++v) generic(v, x, y, z);
                }
        });
        mWriter.writeChunk(layout.level, chunk, bricks);
        if (mProgress) {
            int64_t voxels = 0;
            for (const auto& b : bricks) voxels += int64_t(b.density.size());
            mProgress->update(voxels);
        }
    };
    // Chunks build and drop OpenVDB grids: a failed write must not cancel the others.
    parallelForAll(int64_t(0), chunksX * chunksY, processChunk);

    // Keep the last planes of this slab: they are the lower halo of the next one.
    mSlabStart = slabEnd;
    while (mFirstPlane < mSlabStart - mHalo && !mPlanes.empty()) {
        mPlanes.pop_front();
        ++mFirstPlane;
    }
}

}  // namespace volcast
