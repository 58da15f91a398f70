#include "render/SkipMap.h"

#include "core/Error.h"

#include <algorithm>

namespace volcast {

void chessboardDistance(std::vector<uint8_t>& cells, const std::array<int64_t, 3>& dims) {
    const int64_t nx = dims[0], ny = dims[1], nz = dims[2];
    CHECK_EQ(int64_t(cells.size()), nx * ny * nz);
    for (uint8_t& c : cells) c = c == 0 ? 0 : uint8_t(SKIP_DISTANCE_MAX);
    const auto at = [&](int64_t x, int64_t y, int64_t z) -> uint8_t& {
        return cells[size_t((z * ny + y) * nx + x)];
    };
    // Forward over the 13 neighbours that precede a cell in raster order, then backward over
    // the 13 that follow it.
    for (const bool forward : {true, false}) {
        const int64_t step = forward ? 1 : -1;
        for (int64_t z = forward ? 0 : nz - 1; z >= 0 && z < nz; z += step)
            for (int64_t y = forward ? 0 : ny - 1; y >= 0 && y < ny; y += step)
                for (int64_t x = forward ? 0 : nx - 1; x >= 0 && x < nx; x += step) {
                    uint8_t& c = at(x, y, z);
                    if (c == 0) continue;
                    int best = c;
                    for (int dz = -1; dz <= 1; ++dz)
                        for (int dy = -1; dy <= 1; ++dy)
                            for (int dx = -1; dx <= 1; ++dx) {
                                // Only neighbours this pass has already visited.
                                const int order = (dz * 3 + dy) * 3 + dx;
                                if (forward ? order >= 0 : order <= 0) continue;
                                const int64_t qx = x + dx, qy = y + dy, qz = z + dz;
                                if (qx < 0 || qy < 0 || qz < 0 || qx >= nx || qy >= ny || qz >= nz)
                                    continue;
                                best = std::min(best, at(qx, qy, qz) + 1);
                            }
                    c = uint8_t(std::min(best, SKIP_DISTANCE_MAX));
                }
    }
}

}  // namespace volcast
