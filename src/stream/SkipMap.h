#pragma once
/// @file SkipMap.h
/// Empty-space skipping over a grid of cells: each empty cell holds its chessboard
/// (L-infinity) distance, in cells, to the nearest cell that may hold a visible sample. A ray in
/// an empty cell c at distance d may jump out of the cube of cells c +- (d - 1), which holds
/// only empty cells, in one step: one texel fetch decides a jump over many cells and bricks.

#include <array>
#include <cstdint>
#include <vector>

namespace volcast::stream {

/// The largest distance stored (one byte per cell); farther cells say SKIP_DISTANCE_MAX.
constexpr int SKIP_DISTANCE_MAX = 255;

/// In place over @p cells (x fastest, @p dims cells per axis): 0 marks a cell that may be
/// visible and stays 0; any other value marks an empty cell, which gets its chessboard distance
/// to the nearest 0 cell, at most SKIP_DISTANCE_MAX (also when there is no 0 cell).
/// Two raster passes over the 26-neighbourhood with unit weights, which is exact for this
/// metric (a chessboard distance is the length of a shortest 26-connected path).
void chessboardDistance(std::vector<uint8_t>& cells, const std::array<int64_t, 3>& dims);

}  // namespace volcast::stream
