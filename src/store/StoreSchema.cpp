#include "store/StoreSchema.h"

#include "core/Error.h"

#include <algorithm>

namespace volcast::store {

const char* channelName(Channel c) {
    switch (c) {
        case Channel::Density:
            return "density";
        case Channel::GradientMagnitude:
            return "gradient_magnitude";
        case Channel::Gradient:
            return "gradient";
    }
    return "?";
}

Channel parseChannel(const std::string& name) {
    for (Channel c : {Channel::Density, Channel::GradientMagnitude, Channel::Gradient})
        if (name == channelName(c)) return c;
    fail(ErrorCategory::Format, "unknown channel '", name, "'");
}

int channelComponents(Channel c) {
    return c == Channel::Gradient ? 3 : 1;
}

std::string channelUnits(Channel c, const std::string& densityUnits) {
    const std::string u = densityUnits.empty() ? "1" : densityUnits;
    return c == Channel::Density ? u : u + "/mm";
}

static int64_t ceilDiv(int64_t a, int64_t b) {
    return (a + b - 1) / b;
}

std::vector<LevelLayout> makeLevels(const Index3& dims0, int brickSize, const Index3& chunkBricks,
                                    bool pyramid) {
    std::vector<LevelLayout> levels;
    Index3 dims = dims0;
    for (int level = 0;; ++level) {
        LevelLayout l;
        l.level = level;
        l.dims = dims;
        for (int a = 0; a < 3; ++a) {
            l.bricks[a] = ceilDiv(dims[a], brickSize);
            l.chunks[a] = ceilDiv(l.bricks[a], chunkBricks[a]);
        }
        levels.push_back(l);
        const bool fits = std::max({dims[0], dims[1], dims[2]}) <= brickSize;
        if (!pyramid || fits) break;
        for (auto& d : dims) d = ceilDiv(d, 2);
    }
    return levels;
}

Index3 brickExtent(const LevelLayout& layout, int brickSize, const Index3& brick) {
    Index3 e;
    for (int a = 0; a < 3; ++a)
        e[a] = std::min<int64_t>(brickSize, layout.dims[a] - brick[a] * brickSize);
    return e;
}

std::string brickGridName(Channel c, const Index3& brick) {
    return str(channelName(c), "@", brick[0], ",", brick[1], ",", brick[2]);
}

std::string chunkPath(int level, const Index3& chunk) {
    return str("L", level, "/c_", chunk[0], "_", chunk[1], "_", chunk[2], ".vdb");
}

std::string summaryGridName(int level, Channel c, bool max) {
    return str("L", level, "/", channelName(c), max ? "_max" : "_min");
}

void validateLayout(int brickSize, const Index3& chunkBricks) {
    if (brickSize < 8 || brickSize > 256 || brickSize % 8 != 0)
        fail(ErrorCategory::Usage, optionName("brick-size"), " ", brickSize,
             ": must be a multiple of 8 between 8 and 256");
    for (int64_t c : chunkBricks)
        if (c < 1 || c > 64)
            fail(ErrorCategory::Usage, optionName("chunk-bricks"),
                 ": each count must be in 1..64, got ", c);
}

}  // namespace volcast::store
