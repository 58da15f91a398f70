#include "stream/SlotFill.h"

#include "include/Shared.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <vector>

namespace volcast::stream {

int cellEdge(int brickSize) {
    return std::max(int(gpu::CELL_MIN_EDGE), brickSize / int(gpu::CELLS_PER_BRICK_EDGE));
}

namespace {

/// Writes density @p v as texel @p t of format @p f.
void encodeDensity(const SlotFormat& f, float v, size_t t, uint8_t* density) {
    switch (f.density) {
        case AtlasFormat::Float32:
            std::memcpy(density + 4 * t, &v, 4);
            break;
        case AtlasFormat::Float16: {
            const _Float16 h = static_cast<_Float16>((double(v) - f.encodeLo) / f.encodeScale);
            std::memcpy(density + 2 * t, &h, 2);
            break;
        }
        case AtlasFormat::Unorm16: {
            const double u = std::clamp((double(v) - f.encodeLo) / f.encodeScale, 0.0, 1.0);
            const uint16_t q = uint16_t(std::lround(u * 65535.0));
            std::memcpy(density + 2 * t, &q, 2);
            break;
        }
        case AtlasFormat::Unorm8: {
            const double u = std::clamp((double(v) - f.encodeLo) / f.encodeScale, 0.0, 1.0);
            density[t] = uint8_t(std::lround(u * 255.0));
            break;
        }
    }
}

/// Value and magnitude ranges of each cell from the window of brick-local voxels 0..B (the
/// brick and the next voxel on each axis; W = B + 1 per axis).
void cellRanges(const std::vector<float>& window, const std::vector<float>& gwindow, int B,
                bool gradient, float* ranges) {
    const int W = B + 1, C = cellEdge(B), N = cellsPerBrickAxis(B);
    // A sample in cell c interpolates voxels c * C .. (c + 1) * C along each axis.
    for (int cz = 0; cz < N; ++cz)
        for (int cy = 0; cy < N; ++cy)
            for (int cx = 0; cx < N; ++cx) {
                float lo = std::numeric_limits<float>::infinity(), hi = -lo, glo = lo, ghi = hi;
                for (int z = cz * C; z <= (cz + 1) * C; ++z)
                    for (int y = cy * C; y <= (cy + 1) * C; ++y) {
                        const size_t row = size_t(W) * (size_t(y) + size_t(W) * size_t(z));
                        for (int x = cx * C; x <= (cx + 1) * C; ++x) {
                            lo = std::min(lo, window[row + size_t(x)]),
                            hi = std::max(hi, window[row + size_t(x)]);
                            if (gradient)
                                glo = std::min(glo, gwindow[row + size_t(x)]),
                                ghi = std::max(ghi, gwindow[row + size_t(x)]);
                        }
                    }
                if (!gradient) glo = 0, ghi = std::numeric_limits<float>::max();
                const size_t c = size_t((cz * N + cy) * N + cx);
                ranges[4 * c] = lo, ranges[4 * c + 1] = hi, ranges[4 * c + 2] = glo,
                           ranges[4 * c + 3] = ghi;
            }
}

}  // namespace

void fillSlot(BrickCache& cache, const store::StoreManifest& m, int level,
              const store::Index3& brick, const SlotFormat& f, uint8_t* density, float* gradient,
              float* ranges) {
    const store::LevelLayout& L = m.levels[size_t(level)].layout;
    const std::array<double, 3>& spacing = m.levels[size_t(level)].spacingMm;
    const int B = f.brickSize, E = f.edge, apron = f.apron;
    // Per axis and slot texel: which neighbour (0, 1, 2 for -1, 0, +1) and where in it; voxels
    // beyond the volume's faces repeat the edge (the sampling contract's clamp).
    std::array<std::vector<int>, 3> rel, loc;
    std::array<std::array<int64_t, 3>, 3> extent{};
    for (int a = 0; a < 3; ++a) {
        rel[size_t(a)].resize(size_t(E));
        loc[size_t(a)].resize(size_t(E));
        for (int x = 0; x < E; ++x) {
            const int64_t g =
                std::clamp<int64_t>(brick[size_t(a)] * B + x - apron, 0, L.dims[size_t(a)] - 1);
            const int64_t nb = g / B;
            rel[size_t(a)][size_t(x)] = int(nb - brick[size_t(a)] + 1);
            loc[size_t(a)][size_t(x)] = int(g - nb * B);
        }
        for (int r = 0; r < 3; ++r) {
            const int64_t nb = brick[size_t(a)] + r - 1;
            extent[size_t(a)][size_t(r)] = std::clamp<int64_t>(L.dims[size_t(a)] - nb * B, 0, B);
        }
    }
    std::array<std::shared_ptr<const BrickData>, 27> dens, grad;
    for (int r = 0; r < 27; ++r) {
        const store::Index3 nb{brick[0] + r % 3 - 1, brick[1] + r / 3 % 3 - 1,
                               brick[2] + r / 9 - 1};
        if (nb[0] < 0 || nb[1] < 0 || nb[2] < 0 || nb[0] >= L.bricks[0] || nb[1] >= L.bricks[1] ||
            nb[2] >= L.bricks[2])
            continue;
        dens[size_t(r)] = cache.get(level, nb, BrickCache::Kind::Density);
        if (gradient) grad[size_t(r)] = cache.get(level, nb, BrickCache::Kind::Gradient);
    }
    const int W = B + 1;  // brick-local voxels 0..B: the brick and the next voxel on each axis
    std::vector<float> window(size_t(W) * size_t(W) * size_t(W)),
        gwindow(gradient ? window.size() : 0);
    for (int z = 0; z < E; ++z)
        for (int y = 0; y < E; ++y) {
            const int rz = rel[2][size_t(z)], ry = rel[1][size_t(y)];
            const int64_t lz = loc[2][size_t(z)], ly = loc[1][size_t(y)];
            for (int x = 0; x < E; ++x) {
                const int rx = rel[0][size_t(x)];
                const size_t r = size_t(rx + 3 * (ry + 3 * rz));
                const size_t local = size_t(
                    loc[0][size_t(x)] + extent[0][size_t(rx)] * (ly + extent[1][size_t(ry)] * lz));
                const size_t t = size_t(x) + size_t(E) * (size_t(y) + size_t(E) * size_t(z));
                const float v = dens[r]->density[local];
                const int wx = x - apron, wy = y - apron, wz = z - apron;
                const bool inWindow = wx >= 0 && wy >= 0 && wz >= 0 && wx < W && wy < W && wz < W;
                const size_t wi =
                    inWindow ? size_t(wx) + size_t(W) * (size_t(wy) + size_t(W) * size_t(wz)) : 0;
                if (inWindow) window[wi] = v;
                if (!f.packed) encodeDensity(f, v, t, density);
                if (gradient) {
                    // Stored per mm along each index axis: back to index units of this level.
                    const BrickData& g = *grad[r];
                    for (int a = 0; a < 3; ++a)
                        gradient[4 * t + size_t(a)] =
                            float(double(g.gradient[3 * local + size_t(a)]) * spacing[size_t(a)]);
                    gradient[4 * t + 3] = f.packed ? v : g.gradientMagnitude[local];
                    if (inWindow) gwindow[wi] = g.gradientMagnitude[local];
                }
            }
        }
    cellRanges(window, gwindow, B, gradient != nullptr, ranges);
}

uint64_t visibleCells(const float* r, int brickSize, const TransferFunction& tf,
                      bool cellSkipping) {
    const int N = cellsPerBrickAxis(brickSize), n = N * N * N;
    uint32_t mask[2] = {0xFFFFFFFFu, 0xFFFFFFFFu};
    if (cellSkipping && !std::isnan(r[0]))
        for (int c = 0; c < n; ++c)
            // With a gradient atlas the shader reads the stored magnitudes, whose range the
            // cell knows; gradients on the fly differ from them, and then only a TF
            // transparent for every magnitude hides the cell (as bricks are decided).
            if (tf.transparentOver(r[4 * c], r[4 * c + 1], r[4 * c + 2], r[4 * c + 3],
                                   gpu::LUT_SIZE))
                mask[c / 32] &= ~(1u << (c % 32));
    return uint64_t(mask[0]) | uint64_t(mask[1]) << 32;
}

}  // namespace volcast::stream
