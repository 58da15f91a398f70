#include "stream/SkipMap.h"

#include "core/Error.h"

#include <algorithm>

namespace volcast::stream {

namespace {
uint8_t plusOne(uint8_t v) {
    return uint8_t(std::min<int>(v, SKIP_DISTANCE_MAX - 1) + 1);
}
}  // namespace

void chessboardDistance(std::vector<uint8_t>& cells, const std::array<int64_t, 3>& dims) {
    const int64_t nx = dims[0], ny = dims[1], nz = dims[2];
    CHECK_EQ(int64_t(cells.size()), nx * ny * nz);
    // A one-cell border of "far" cells, so that no neighbour needs a bounds test.
    const int64_t px = nx + 2, py = ny + 2, pz = nz + 2;
    std::vector<uint8_t> g(size_t(px * py * pz), uint8_t(SKIP_DISTANCE_MAX));
    const auto row = [&](int64_t y, int64_t z) { return g.data() + (z * py + y) * px; };
    for (int64_t z = 0; z < nz; ++z)
        for (int64_t y = 0; y < ny; ++y)
            for (int64_t x = 0; x < nx; ++x)
                row(y + 1, z + 1)[x + 1] =
                    cells[size_t((z * ny + y) * nx + x)] == 0 ? 0 : uint8_t(SKIP_DISTANCE_MAX);
    // Each pass visits cells in raster order (forward) or its reverse and takes 1 + the least
    // of the 13 neighbours visited before. Twelve of them lie in earlier rows, final for the
    // pass: their minimum is a loop over the row that vectorises; the thirteenth, the previous
    // cell of the same row, is a running minimum after it.
    std::vector<uint8_t> t(static_cast<size_t>(px));
    for (const int s : {1, -1}) {
        for (int64_t z = s > 0 ? 1 : nz; z >= 1 && z <= nz; z += s)
            for (int64_t y = s > 0 ? 1 : ny; y >= 1 && y <= ny; y += s) {
                uint8_t* r = row(y, z);
                const uint8_t* n[4] = {row(y - 1, z - s), row(y, z - s), row(y + 1, z - s),
                                       row(y - s, z)};
                for (int64_t x = 1; x <= nx; ++x) {
                    uint8_t m = r[x];
                    for (const uint8_t* q : n)
                        m = std::min({m, plusOne(q[x - 1]), plusOne(q[x]), plusOne(q[x + 1])});
                    t[size_t(x)] = m;
                }
                if (s > 0)
                    for (int64_t x = 1; x <= nx; ++x)
                        r[x] = std::min(t[size_t(x)], plusOne(r[x - 1]));
                else
                    for (int64_t x = nx; x >= 1; --x)
                        r[x] = std::min(t[size_t(x)], plusOne(r[x + 1]));
            }
    }
    for (int64_t z = 0; z < nz; ++z)
        for (int64_t y = 0; y < ny; ++y)
            std::copy_n(row(y + 1, z + 1) + 1, nx, cells.data() + (z * ny + y) * nx);
}

}  // namespace volcast::stream
