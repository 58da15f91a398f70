#include "stream/AtlasLayout.h"

#include "core/Error.h"
#include "core/System.h"

#include "include/Shared.h"

#include <algorithm>
#include <cmath>

namespace volcast::stream {

int stencilApron(const TransferFunction& tf, const RenderSettings& s) {
    const bool needGradient = tf.usesGradient();
    double reach = 0;
    if (needGradient && s.gradient == GradientMode::DynamicCd6) reach = s.gradientDistance;
    // The spherical directions are unit vectors in float: r * d may round just above r.
    if (needGradient && s.gradient == GradientMode::Spherical) reach = s.sphereRadius * (1 + 1e-6);
    if (tf.usesCurvature()) reach += tf.curvature.distance;
    // The stencil reaches voxels floor(p - reach) .. floor(p + reach) + 1 for p in the brick.
    return int(std::ceil(reach)) + 1;
}

namespace {
/// The stored values' range, the background included.
std::array<double, 2> storedRange(const store::StoreManifest& m) {
    return {std::min(m.valueRange[0], m.background.value_or(m.valueRange[0])),
            std::max(m.valueRange[1], m.background.value_or(m.valueRange[1]))};
}

/// Whether every level-0 value is an integer within 65536 consecutive ones: a source of 8- or
/// 16-bit integers (DICOM with a non-integral rescale is float32) and an integral background.
bool integerValued(const store::StoreManifest& m) {
    const std::string& t = m.sourceDType;
    if (t != "uint8" && t != "int8" && t != "uint16" && t != "int16") return false;
    const auto [lo, hi] = storedRange(m);
    return std::floor(lo) == lo && std::floor(hi) == hi && hi - lo <= 65535;
}
}  // namespace

SlotFormat slotFormat(const TransferFunction& tf, const RenderSettings& s,
                      const store::StoreManifest& m, const std::string& storeName) {
    SlotFormat f;
    f.brickSize = m.brickSize;
    f.gradient = precomputedEstimator(s.gradient) != nullptr && tf.usesGradient();
    const AtlasFormat format = s.atlasFormat;
    f.packed = f.gradient && !tf.usesGradientMagnitude() && format == AtlasFormat::Float32;
    requireStoredGradient(s.gradient, tf, m, storeName);
    f.apron = stencilApron(tf, s);
    if (f.apron > m.brickSize)
        fail(ErrorCategory::Usage, "the gradient and curvature stencils reach ", f.apron - 1,
             " voxels, more than the store's brick size ", m.brickSize,
             " (use smaller distances or a store with larger bricks)");
    f.edge = m.brickSize + 2 * f.apron;
    f.texels = int64_t(f.edge) * f.edge * f.edge;
    f.density = format;
    f.densityTexelBytes = f.packed                         ? 0
                          : format == AtlasFormat::Float32 ? 4
                          : format == AtlasFormat::Unorm8  ? 1
                                                           : 2;
    if (format != AtlasFormat::Float32) {
        // Over the store's value range (the background lies within it).
        const auto [lo, hi] = storedRange(m);
        f.encodeLo = lo;
        f.encodeScale = hi > lo ? hi - lo : 1.0;
        // Integers: k codes per unit (k = 65535 / range, rounded down), so that each level-0
        // value v is code (v - lo) k exactly; the averaged coarser levels round to 1/k.
        if (format == AtlasFormat::Unorm16 && integerValued(m))
            f.encodeScale = 65535.0 / std::floor(65535.0 / std::max(hi - lo, 1.0));
    }
    return f;
}

namespace {
/// Slots per atlas axis for @p count slots of @p edge texels (plus one padding texel per
/// axis) within the 3D limit and the page table's 10 bits per axis (coordinates 0..1022);
/// @p count is reduced to what fits. The grid is as close to a cube as it can be.
store::Index3 slotGrid(int64_t& count, int edge, uint32_t maxDim) {
    const int64_t perAxis =
        std::clamp<int64_t>(int64_t(maxDim - 1) / edge, 1, (int64_t(1) << gpu::PAGE_SLOT_BITS) - 1);
    count = std::min(count, perAxis * perAxis * perAxis);
    const int64_t sx =
        std::clamp<int64_t>(int64_t(std::ceil(std::cbrt(double(count)))), 1, perAxis);
    const int64_t rest = (count + sx - 1) / sx;
    const int64_t sy = std::clamp<int64_t>(int64_t(std::ceil(std::sqrt(double(rest)))), 1, perAxis);
    int64_t sz = (count + sx * sy - 1) / (sx * sy);
    if (sz > perAxis) sz = perAxis, count = sx * sy * sz;
    return {sx, sy, std::max<int64_t>(sz, 1)};
}
}  // namespace

AtlasShape atlasShape(int64_t budgetBytes, const SlotFormat& f, int64_t visibleBricks,
                      const AtlasLimits& limits) {
    if (budgetBytes < f.bytes())
        fail(ErrorCategory::Usage, "an atlas budget of ", budgetBytes,
             " bytes is less than one atlas slot (", f.bytes(), " bytes: a ", f.brickSize,
             "^3 brick with a ", f.apron, "-voxel apron",
             f.gradient ? ", density and gradient" : "", ")");
    // No more slots than bricks that can ever be needed, nor than one image can hold.
    AtlasShape shape;
    shape.capacity =
        std::min<int64_t>(budgetBytes / f.bytes(), std::max<int64_t>(visibleBricks, 1));
    shape.capacity =
        std::min<int64_t>(shape.capacity, limits.maxImageBytes /
                                              (f.texels * (f.gradient ? 16 : f.densityTexelBytes)));
    shape.grid = slotGrid(shape.capacity, f.edge, limits.maxImageDimension);
    return shape;
}

uint32_t packSlot(const AtlasShape& shape, int64_t slot) {
    const store::Index3& g = shape.grid;
    const uint32_t sx = uint32_t(slot % g[0]);
    const uint32_t sy = uint32_t(slot / g[0] % g[1]);
    const uint32_t sz = uint32_t(slot / (g[0] * g[1]));
    CHECK(sx < 1023 && sy < 1023 && sz < 1023);  // slotGrid keeps coordinates below NO_SLOT's
    return sx | (sy << gpu::PAGE_SLOT_BITS) | (sz << (2 * gpu::PAGE_SLOT_BITS));
}

int64_t defaultGpuBudget(int64_t deviceLocalHeapBytes, const AtlasLimits& limits) {
    return std::min<int64_t>(deviceLocalHeapBytes / 2, limits.maxImageBytes);
}

int64_t defaultHostBudget() {
    return std::min<int64_t>(physicalMemoryBytes() / 4, int64_t(4) << 30);
}

}  // namespace volcast::stream
