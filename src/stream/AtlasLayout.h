#pragma once
/// @file AtlasLayout.h
/// The shape of the brick atlas, whatever the backend: what one slot holds (a brick, an apron
/// of its neighbours' voxels, the texel formats), how many slots a memory budget buys, and how
/// slots are arranged in a 3D image. Also the default budgets.

#include "classify/TransferFunction.h"
#include "render/RenderSettings.h"
#include "store/Manifest.h"

#include <cstdint>
#include <string>

namespace volcast::stream {

/// The apron (voxels) that a scene's stencil needs: trilinear interpolation needs one voxel;
/// gradients on the fly at distance d or radius r, and curvature at distance d_k, add their
/// reach, so every sample reads only its own brick's slot.
int stencilApron(const TransferFunction& tf, const RenderSettings& settings);

/// One atlas slot: a brick of brickSize^3 voxels with an apron on every side, as density
/// texels and, when the scene reads precomputed gradients, rgba32f gradient texels.
struct SlotFormat {
    int brickSize = 0;
    int apron = 1;
    int edge = 0;           ///< brickSize + 2 apron texels per axis
    int64_t texels = 0;     ///< edge^3
    bool gradient = false;  ///< a gradient atlas: xyz the gradient in index units of the level
    /// The density rides in the gradient atlas's fourth channel (instead of the magnitude,
    /// which the TF does not read): one fetch per sample gives both, and there is no density
    /// atlas. Only for r32f, the gradient atlas's own precision.
    bool packed = false;
    AtlasFormat density = AtlasFormat::Float32;
    int densityTexelBytes = 4;  ///< 0 when packed
    /// Narrow density formats store (v - encodeLo) / encodeScale over the store's value range;
    /// r16 over integer values takes a whole number of codes per unit (level 0 exact).
    double encodeLo = 0, encodeScale = 1;

    int64_t densityBytes() const { return texels * densityTexelBytes; }
    int64_t gradientBytes() const { return gradient ? texels * 16 : 0; }
    int64_t bytes() const { return densityBytes() + gradientBytes(); }
    /// Staging layout of a batch of @p batch slots: all density slots, then all gradient slots.
    int64_t densityOffset(int64_t i) const { return i * densityBytes(); }
    int64_t gradientOffset(int64_t i, int64_t batch) const {
        return batch * densityBytes() + i * gradientBytes();
    }
};

/// The slot format for @p tf (bound to the store) and @p settings over store @p m (named
/// @p storeName in errors). Throws Error(Usage) when a precomputed estimator is asked of a
/// store without that gradient channel, or the stencil reaches beyond a neighbouring brick.
SlotFormat slotFormat(const TransferFunction& tf, const RenderSettings& settings,
                      const store::StoreManifest& m, const std::string& storeName);

/// What a backend's 3D images allow.
struct AtlasLimits {
    uint32_t maxImageDimension = 2048;         ///< texels per axis of one 3D image
    int64_t maxImageBytes = int64_t(2) << 30;  ///< lavapipe binds no larger 3D image
};

/// Slots the atlas has and their arrangement: grid[0] x grid[1] x grid[2] slots, slot s at
/// (s % gx, s / gx % gy, s / (gx gy)). One padding texel per axis follows the last slot.
struct AtlasShape {
    int64_t capacity = 0;
    store::Index3 grid{};
    /// Texels per axis of the atlas image.
    store::Index3 extent(const SlotFormat& f) const {
        return {grid[0] * f.edge + 1, grid[1] * f.edge + 1, grid[2] * f.edge + 1};
    }
    /// The first texel of @p slot.
    store::Index3 origin(int64_t slot, const SlotFormat& f) const {
        return {slot % grid[0] * f.edge, slot / grid[0] % grid[1] * f.edge,
                slot / (grid[0] * grid[1]) * f.edge};
    }
};

/// As many slots as @p budgetBytes buys, no more than @p visibleBricks (the most a frame can
/// need) nor than one image of @p limits holds, arranged as close to a cube as the limits and
/// the page table's 10 bits per axis allow. Throws Error(Usage) when the budget is less than
/// one slot.
AtlasShape atlasShape(int64_t budgetBytes, const SlotFormat& f, int64_t visibleBricks,
                      const AtlasLimits& limits);

/// The page-table code of @p slot (Shared.h: x | y << 10 | z << 20).
uint32_t packSlot(const AtlasShape& shape, int64_t slot);

/// Default atlas budget: half the device-local heap, at most the image limit.
int64_t defaultGpuBudget(int64_t deviceLocalHeapBytes, const AtlasLimits& limits);
/// Default host brick cache: a quarter of physical RAM, at most 4 GiB.
int64_t defaultHostBudget();

}  // namespace volcast::stream
