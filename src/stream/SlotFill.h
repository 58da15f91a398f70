#pragma once
/// @file SlotFill.h
/// Filling one atlas slot from decoded bricks: the brick and an apron of its 26 neighbours'
/// voxels (voxels beyond the volume's faces repeat the edge: the sampling contract's clamp),
/// encoded in the slot's texel formats, and the value and gradient-magnitude ranges of its
/// cells for empty-space skipping inside the brick.

#include "classify/TransferFunction.h"
#include "stream/AtlasLayout.h"
#include "stream/BrickCache.h"

#include <cstdint>

namespace volcast::stream {

/// Edge (voxels) of the skip cells of bricks of @p brickSize (Shared.h's rule).
int cellEdge(int brickSize);
/// Cells per brick axis (at most 4).
inline int cellsPerBrickAxis(int brickSize) {
    return brickSize / cellEdge(brickSize);
}
/// Floats of one slot's cell ranges: 4 per cell (value lo, hi; magnitude lo, hi).
inline size_t cellRangeFloats(int brickSize) {
    const int n = cellsPerBrickAxis(brickSize);
    return size_t(4 * n * n * n);
}

/// Fills the slot of @p brick of @p level: @p density gets f.texels texels in f.density
/// (unless f.packed), @p gradient (when f.gradient) 4 floats per texel (the gradient in index
/// units of the level, then the magnitude, or the density when packed), and @p ranges the
/// ranges of the voxels each cell's samples interpolate (the cell and one voxel beyond on each
/// upper face; magnitudes only with a gradient atlas, else [0, FLT_MAX]). Bricks come from
/// @p cache (errors from reading propagate).
void fillSlot(BrickCache& cache, const store::StoreManifest& m, int level,
              const store::Index3& brick, const SlotFormat& f, uint8_t* density, float* gradient,
              float* ranges);

/// Bit c set when cell c of a slot with @p ranges may hold a visible sample under @p tf (all
/// set when @p ranges is unfilled, NaN, or @p cellSkipping is off).
uint64_t visibleCells(const float* ranges, int brickSize, const TransferFunction& tf,
                      bool cellSkipping);

}  // namespace volcast::stream
