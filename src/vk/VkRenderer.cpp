#include "vk/VkRenderer.h"

#include "core/Error.h"
#include "core/Log.h"
#include "core/Parallel.h"
#include "core/System.h"
#include "render/Geometry.h"
#include "render/Lod.h"
#include "render/StoreTransferFunction.h"
#include "render/SkipMap.h"
#include "vk/AtlasSlots.h"
#include "vk/VkContext.h"
#include "volume/BrickCache.h"

#include "include/Shared.h"
#include "raycast.spv.h"

#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <limits>
#include <set>
#include <tuple>

namespace volcast::vk {
namespace {

// The shader's gradient-mode specialization constant is the enum's value.
static_assert(uint32_t(GradientMode::PrecomputedCd6) == gpu::GRADIENT_PRECOMPUTED_CD6);
static_assert(uint32_t(GradientMode::PrecomputedCd27) == gpu::GRADIENT_PRECOMPUTED_CD27);
static_assert(uint32_t(GradientMode::DynamicCd6) == gpu::GRADIENT_DYNAMIC_CD6);
static_assert(uint32_t(GradientMode::Spherical) == gpu::GRADIENT_SPHERICAL);
static_assert(uint32_t(GradientMode::PrecomputedAdaptive) == gpu::GRADIENT_PRECOMPUTED_ADAPTIVE);

using store::Index3;
using store::LevelLayout;
constexpr uint32_t LUT_SIZE = 4096;
constexpr int64_t STAGING_BYTES = 64ll << 20;  // bricks per upload batch: this much staging

gpu::vec4 v4(double x, double y, double z, double w) {
    return {float(x), float(y), float(z), float(w)};
}

double seconds(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Every Vulkan object of one render, destroyed together.
struct Resources {
    VkDevice device;
    std::deque<Buffer> buffers;  // deque: references stay valid as resources are added
    std::vector<VkBufferView> views;
    std::deque<vk::GpuImage> images;
    VkSampler sampler = VK_NULL_HANDLE;
    VkSampler nearest = VK_NULL_HANDLE;  // integer images: never filtered
    VkDescriptorSetLayout setLayout = VK_NULL_HANDLE;
    VkPipelineLayout pipelineLayout = VK_NULL_HANDLE;
    VkShaderModule shader = VK_NULL_HANDLE;
    VkPipeline pipeline = VK_NULL_HANDLE;
    VkDescriptorPool pool = VK_NULL_HANDLE;
    VkQueryPool queries = VK_NULL_HANDLE;
    explicit Resources(VkDevice d) : device(d) {}
    ~Resources() {
        vkDeviceWaitIdle(device);
        if (queries) vkDestroyQueryPool(device, queries, nullptr);
        if (pool) vkDestroyDescriptorPool(device, pool, nullptr);
        if (pipeline) vkDestroyPipeline(device, pipeline, nullptr);
        if (shader) vkDestroyShaderModule(device, shader, nullptr);
        if (pipelineLayout) vkDestroyPipelineLayout(device, pipelineLayout, nullptr);
        if (setLayout) vkDestroyDescriptorSetLayout(device, setLayout, nullptr);
        if (sampler) vkDestroySampler(device, sampler, nullptr);
        if (nearest) vkDestroySampler(device, nearest, nullptr);
        for (VkBufferView v : views) vkDestroyBufferView(device, v, nullptr);
        for (auto& b : buffers) b.destroy(device);
        for (auto& i : images) i.destroy(device);
    }
    /// A view of @p b as texels of @p format, for a uniform texel buffer binding.
    VkBufferView texelView(const Buffer& b, VkFormat format) {
        VkBufferViewCreateInfo ci{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
        ci.buffer = b.buffer;
        ci.format = format;
        ci.range = VK_WHOLE_SIZE;
        VkBufferView v = VK_NULL_HANDLE;
        check(vkCreateBufferView(device, &ci, nullptr, &v), "vkCreateBufferView");
        views.push_back(v);
        return v;
    }
    Buffer& buffer(const Context& c, VkDeviceSize size, VkBufferUsageFlags usage, bool host) {
        buffers.push_back(createBuffer(c, std::max<VkDeviceSize>(size, 16), usage, host));
        return buffers.back();
    }
    vk::GpuImage& image(const Context& c, VkImageType type, VkFormat format, VkExtent3D e,
                     VkImageUsageFlags usage) {
        images.push_back(createImage(c, type, format, e, usage));
        return images.back();
    }
};

/// Page flags of every level (see Shared.h's page codes), decided once per transfer function
/// from the store's brick ranges.
struct LevelPlan {
    int64_t offset = 0;  ///< first page of the level in the page table
    LevelLayout layout;
    int64_t constant = 0, transparent = 0, visible = 0;
};

void planLevel(const store::StoreReader& reader, const TransferFunction& tf, int level,
               bool gradientFromStore, LevelPlan& plan, uint32_t* pages) {
    const LevelLayout& L = plan.layout;
    const auto idx = [&](int64_t x, int64_t y, int64_t z) {
        return size_t((z * L.bricks[1] + y) * L.bricks[0] + x);
    };
    const size_t n = size_t(L.brickCount());
    std::vector<store::BrickSummary> sum(n);
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x)
                sum[idx(x, y, z)] = reader.brickSummary(level, {x, y, z});
    // A sample in a brick interpolates voxels of its neighbours too (the apron): decide on the
    // union of the 3x3x3 neighbourhood's ranges (aprons are at most a brick wide).
    tbb::parallel_for(int64_t(0), L.bricks[2], [&](int64_t z) {
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                double vlo = 1e300, vhi = -1e300, glo = 1e300, ghi = -1e300;
                bool allEmpty = true;
                for (int64_t dz = -1; dz <= 1; ++dz)
                    for (int64_t dy = -1; dy <= 1; ++dy)
                        for (int64_t dx = -1; dx <= 1; ++dx) {
                            const int64_t bx = x + dx, by = y + dy, bz = z + dz;
                            if (bx < 0 || by < 0 || bz < 0 || bx >= L.bricks[0] ||
                                by >= L.bricks[1] || bz >= L.bricks[2])
                                continue;
                            const auto& s = sum[idx(bx, by, bz)];
                            allEmpty = allEmpty && s.empty;
                            vlo = std::min<double>(vlo, s.densityMin);
                            vhi = std::max<double>(vhi, s.densityMax);
                            glo = std::min<double>(glo, s.gradientMagnitudeMin);
                            ghi = std::max<double>(ghi, s.gradientMagnitudeMax);
                        }
                // Gradients estimated on the fly differ from the stored magnitudes: then only
                // a TF transparent for every magnitude may skip.
                if (!gradientFromStore) glo = 0, ghi = std::numeric_limits<double>::max();
                uint32_t page = gpu::PAGE_NO_SLOT;
                if (tf.transparentOver(vlo, vhi, glo, ghi, LUT_SIZE)) page |= gpu::PAGE_SKIP;
                if (allEmpty) page |= gpu::PAGE_CONSTANT;
                pages[idx(x, y, z)] = page;
            }
    });
    for (size_t i = 0; i < n; ++i) {
        const uint32_t p = pages[i];
        if (p & gpu::PAGE_CONSTANT) ++plan.constant;
        if (p & gpu::PAGE_SKIP) ++plan.transparent;
        if (!(p & (gpu::PAGE_CONSTANT | gpu::PAGE_SKIP))) ++plan.visible;
    }
}

/// Slots per atlas axis for @p count slots of @p edge texels (plus one padding texel per
/// axis) within the device's 3D limit and the page table's 10 bits per axis (coordinates
/// 0..1022); @p count is reduced to what fits. The grid is as close to a cube as it can be.
Index3 atlasSlots(int64_t& count, int edge, uint32_t maxDim) {
    const int64_t perAxis = std::clamp<int64_t>(int64_t(maxDim - 1) / edge, 1,
                                                (int64_t(1) << gpu::PAGE_SLOT_BITS) - 1);
    count = std::min(count, perAxis * perAxis * perAxis);
    const int64_t sx = std::clamp<int64_t>(int64_t(std::ceil(std::cbrt(double(count)))), 1, perAxis);
    const int64_t rest = (count + sx - 1) / sx;
    const int64_t sy = std::clamp<int64_t>(int64_t(std::ceil(std::sqrt(double(rest)))), 1, perAxis);
    int64_t sz = (count + sx * sy - 1) / (sx * sy);
    if (sz > perAxis) sz = perAxis, count = sx * sy * sz;
    return {sx, sy, std::max<int64_t>(sz, 1)};
}

int64_t physicalRamBytes() {
    const long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGE_SIZE);
    return pages > 0 && size > 0 ? int64_t(pages) * int64_t(size) : int64_t(8) << 30;
}

/// 1 / (hi - lo) for the shader's domain maps, in double, kept finite in float (0 for an
/// empty domain: the TF is constant there).
double reciprocalWidth(double lo, double hi) {
    const double w = hi - lo;
    return w > 0 ? std::min(1.0 / w, double(std::numeric_limits<float>::max())) : 0.0;
}

std::string mib(int64_t bytes) { return str(std::llround(double(bytes) / (1 << 20)), " MiB"); }

uint32_t packSlot(const Index3& slots, int64_t slot) {
    const uint32_t sx = uint32_t(slot % slots[0]);
    const uint32_t sy = uint32_t(slot / slots[0] % slots[1]);
    const uint32_t sz = uint32_t(slot / (slots[0] * slots[1]));
    CHECK(sx < 1023 && sy < 1023 && sz < 1023);  // atlasSlots keeps coordinates below NO_SLOT's
    return sx | (sy << gpu::PAGE_SLOT_BITS) | (sz << (2 * gpu::PAGE_SLOT_BITS));
}

}  // namespace

int stencilApron(const TransferFunction& tf, const RenderSettings& s) {
    const bool needGradient = tf.usesGradientMagnitude() || tf.usesShading() || tf.usesCurvature();
    double reach = 0;
    if (needGradient && s.gradient == GradientMode::DynamicCd6) reach = s.gradientDistance;
    // The spherical directions are unit vectors in float: r * d may round just above r.
    if (needGradient && s.gradient == GradientMode::Spherical) reach = s.sphereRadius * (1 + 1e-6);
    if (tf.usesCurvature()) reach += tf.curvature.distance;
    // The stencil reaches voxels floor(p - reach) .. floor(p + reach) + 1 for p in the brick.
    return int(std::ceil(reach)) + 1;
}

struct VolumeRenderer::Impl {
    Context& ctx;
    store::StoreReader& reader;
    TransferFunction tf;
    const RenderSettings s;
    const TextureFilter filter;  ///< s.filter resolved for this device (never Auto)
    const StreamingOptions streaming;
    const store::StoreManifest& m;
    Resources R;
    bool gradientAtlas = false;
    /// The density rides in the gradient atlas's fourth channel (instead of the magnitude,
    /// which the TF does not read): one fetch per sample gives both, and there is no density
    /// atlas. Only for r32f, the gradient atlas's own precision.
    bool packed = false;
    int apron = 1, slotEdge = 0;
    int64_t slotTexels = 0, slotBytes = 0;
    Index3 slotGrid{};
    int64_t batchSlots = 1;
    std::vector<LevelPlan> plans;
    std::vector<LevelGeometry> geometry;
    double baseMm = 1;  ///< baseVoxelMm of the store (RenderSettings.h)
    RaySampling sampling;  ///< of the frame's level: setLevel sets it, setCamera's rays use it
    int64_t totalPages = 0;
    std::unique_ptr<AtlasSlots> slots;
    std::unique_ptr<store::BrickCache> cache;
    GpuStats setup;  ///< budgets and what setting up cost
    Buffer *params = nullptr, *pageTable = nullptr, *pageHost = nullptr, *marks = nullptr,
           *rays = nullptr, *counters = nullptr, *staging = nullptr, *readback = nullptr,
           *skipHost = nullptr;
    /// Cells of a brick for empty-space skipping inside it: cellSize()^3 voxels each, at most
    /// 4^3 per brick (the shader's CELL; the skip map's cells).
    int cellSize() const { return std::max(8, m.brickSize / 4); }
    int cellsPerAxis() const { return m.brickSize / cellSize(); }
    /// Per slot and cell, the value and (precomputed) gradient-magnitude ranges of the voxels
    /// its samples interpolate (the cell and one voxel beyond on each upper face): 4 floats;
    /// NaN until the slot is filled.
    std::vector<float> cellRanges;
    size_t cellFloats() const { return size_t(4 * cellsPerAxis() * cellsPerAxis() * cellsPerAxis()); }
    /// Per slot, bit c set when cell c of its brick may be visible under the current TF
    /// (all set until the slot is filled).
    std::vector<uint64_t> slotMasks;
    /// The visible-cell mask of @p slot under the current TF, from cellRanges.
    void updateCellMask(int64_t slot);
    /// The skip map (SkipMap.h) of the level being rendered, over cells of cellSize()^3
    /// voxels: built on the host from the page flags and the resident bricks' cell masks, one
    /// byte per cell in skipHost, copied to skipImage before a pass when it changed. A stale
    /// map is still right (a cell known to be transparent stays so until the TF changes, and
    /// the TF change rebuilds it), only less sparse.
    GpuImage* skipImage = nullptr;
    int skipLevel = -1;
    bool skipDirty = true;
    Index3 skipCells(int level) const {
        const Index3& d = plans[size_t(level)].layout.dims;
        const int C = cellSize();
        return {(d[0] + C - 1) / C, (d[1] + C - 1) / C, (d[2] + C - 1) / C};
    }
    /// Fills skipHost for @p level; the caller copies it to skipImage.
    void buildSkipMap(int level);
    GpuImage *atlas = nullptr, *gradAtlas = nullptr, *output = nullptr, *lutImage = nullptr,
             *tableImage = nullptr;
    VkDescriptorSet set = VK_NULL_HANDLE;
    uint32_t stamp = 0;  ///< pass stamp written into the marks
    int framesRendered = 0;

    Impl(Context& context, store::StoreReader& store, const TransferFunction& transfer,
         const RenderSettings& settings, const StreamingOptions& streamingOptions);
    uint32_t* pages() { return static_cast<uint32_t*>(pageHost->mapped); }
    /// Bakes @p transfer into the LUT and 2D-table images and the parameters that depend on it.
    void uploadTables(const TransferFunction& transfer, bool first);
    /// Page flags of every level for @p transfer; resident bricks that stay visible keep their
    /// slots, those that become transparent give them up.
    void replan(const TransferFunction& transfer);
    void setLevel(int level);
    /// The rays of camera @p c at @p level; after setLevel(level).
    void setCamera(const Camera& c, int level);
    int64_t countFrustum(const Camera& c, int level) const;
    /// Makes as many of @p requested (page indices of @p level) resident as the atlas allows;
    /// returns those that did not fit.
    std::vector<int64_t> load(int level, const std::vector<int64_t>& requested, GpuStats& st);
    /// Decodes what @p pagesWanted's slots need into the host cache.
    void decode(int level, const std::vector<int64_t>& pagesWanted);
    /// Fills one slot's texels; @p ranges (4 floats per cell) gets its cells' value and
    /// gradient-magnitude ranges (the latter only with a gradient atlas).
    void gatherSlot(int level, const Index3& brick, uint8_t* density, float* gradient, float* ranges);
    int densityTexelBytes = 4;
    double encodeLo = 0, encodeScale = 1;  ///< narrow formats store (v - lo) / scale
    /// Passes of a frame for @p camera: a new frame when @p restart or the camera changed,
    /// else the current one goes on; at most @p maxPasses (0: until no ray waits).
    Image render(const Camera& camera, GpuStats& st, bool restart, int maxPasses, bool& done);

    /// The frame in progress (progressive display resumes it).
    struct Frame {
        bool active = false, done = false;
        Camera camera;
        int level = 0, pass = 0;
        int64_t inFrustum = 0;
        std::set<int64_t> requested;
        std::vector<int64_t> leftover;
    };
    Frame frame;
    int previewLevels = 0;  ///< levels coarser than chooseLevel's (interaction preview)
};

VolumeRenderer::Impl::Impl(Context& context, store::StoreReader& store,
                           const TransferFunction& transfer, const RenderSettings& settings,
                           const StreamingOptions& streamingOptions)
    : ctx(context), reader(store), tf(bindToStore(transfer, store.manifest())), s(settings),
      filter(resolveFilter(settings.filter, settings.atlasFormat, context.lavapipe())),
      streaming(streamingOptions),
      m(store.manifest()), R(context.device()) {
    const auto start = std::chrono::steady_clock::now();
    const bool needGradient = tf.usesGradientMagnitude() || tf.usesShading() || tf.usesCurvature();
    const bool precomputed = precomputedEstimator(s.gradient) != nullptr;
    gradientAtlas = precomputed && needGradient;
    packed = gradientAtlas && !tf.usesGradientMagnitude() && s.atlasFormat == AtlasFormat::Float32;
    if (gradientAtlas) {
        const std::string want = precomputedEstimator(s.gradient);
        if (m.gradientEstimator != want || !m.hasChannel(store::Channel::Gradient))
            fail(ErrorCategory::Usage, reader.folder().string(), ": --gradient ", toString(s.gradient),
                 " needs a store converted with --gradient ", want, " --store-gradient");
    }
    apron = stencilApron(tf, s);
    if (apron > m.brickSize)
        fail(ErrorCategory::Usage, "the gradient and curvature stencils reach ", apron - 1,
             " voxels, more than the store's brick size ", m.brickSize,
             " (use smaller distances or a store with larger bricks)");
    slotEdge = m.brickSize + 2 * apron;
    slotTexels = int64_t(slotEdge) * slotEdge * slotEdge;
    densityTexelBytes = packed ? 0
                        : s.atlasFormat == AtlasFormat::Float32 ? 4
                        : s.atlasFormat == AtlasFormat::Unorm8  ? 1
                                                                : 2;
    if (s.atlasFormat != AtlasFormat::Float32) {
        // Over the store's value range (the background lies within it).
        encodeLo = std::min(m.valueRange[0], m.background.value_or(m.valueRange[0]));
        const double hi = std::max(m.valueRange[1], m.background.value_or(m.valueRange[1]));
        encodeScale = hi > encodeLo ? hi - encodeLo : 1.0;
    }
    slotBytes = slotTexels * (densityTexelBytes + (gradientAtlas ? 16 : 0));

    // --- pages of every level ------------------------------------------------------------------
    for (size_t l = 0; l < m.levels.size(); ++l) {
        LevelPlan p;
        p.offset = totalPages;
        p.layout = m.levels[l].layout;
        totalPages += p.layout.brickCount();
        plans.push_back(p);
        geometry.push_back({m.levels[l].layout.dims, m.levels[l].indexToWorld});
    }
    baseMm = baseVoxelMm(m.levels[0].indexToWorld);
    std::vector<uint32_t> pageInit(static_cast<size_t>(totalPages));
    int64_t visible = 0;
    for (size_t l = 0; l < plans.size(); ++l) {
        planLevel(reader, tf, int(l), gradientAtlas, plans[l], pageInit.data() + plans[l].offset);
        visible += plans[l].visible;
    }

    // --- budgets and atlas -------------------------------------------------------------------
    const VkPhysicalDeviceMemoryProperties& mem = ctx.memoryProperties();
    VkDeviceSize heap = 0;
    for (uint32_t h = 0; h < mem.memoryHeapCount; ++h)
        if (mem.memoryHeaps[h].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT)
            heap = std::max(heap, mem.memoryHeaps[h].size);
    constexpr int64_t IMAGE_LIMIT = int64_t(2) << 30;  // lavapipe binds no larger 3D image
    const int64_t gpuBudget = streaming.gpuBudget > 0
                                  ? streaming.gpuBudget
                                  : std::min<int64_t>(int64_t(heap / 2), IMAGE_LIMIT);
    const int64_t hostBudget = streaming.hostBudget > 0
                                   ? streaming.hostBudget
                                   : std::min<int64_t>(physicalRamBytes() / 4, int64_t(4) << 30);
    if (gpuBudget < slotBytes)
        fail(ErrorCategory::Usage, "--gpu-budget ", gpuBudget, " bytes is less than one atlas slot (",
             slotBytes, " bytes: a ", m.brickSize, "^3 brick with a ", apron, "-voxel apron",
             gradientAtlas ? ", density and gradient" : "", ")");
    // No more slots than bricks that can ever be needed, nor than one image can hold.
    int64_t capacity = std::min<int64_t>(gpuBudget / slotBytes, std::max<int64_t>(visible, 1));
    capacity = std::min<int64_t>(capacity, IMAGE_LIMIT / (slotTexels * (gradientAtlas ? 16 : densityTexelBytes)));
    slotGrid = atlasSlots(capacity, slotEdge, ctx.properties().limits.maxImageDimension3D);
    slots = std::make_unique<AtlasSlots>(capacity);
    cellRanges.assign(size_t(capacity) * cellFloats(), std::numeric_limits<float>::quiet_NaN());
    slotMasks.assign(size_t(capacity), ~uint64_t(0));
    cache = std::make_unique<store::BrickCache>(reader, hostBudget);
    batchSlots = std::clamp<int64_t>(STAGING_BYTES / slotBytes, 1, capacity);
    logVerbose(str("atlas: ", capacity, " slots of ", slotEdge, "^3 (", mib(capacity * slotBytes),
                   " of a --gpu-budget of ", mib(gpuBudget), "), ", visible,
                   " bricks visible under the TF over ", plans.size(), " levels; host brick cache ",
                   mib(hostBudget)));

    // One padding texel per axis beyond the last slot: a fetch with weight 0 just past a slot
    // (round-off at a stencil's far end) stays inside the image.
    const VkExtent3D atlasExtent{uint32_t(slotGrid[0] * slotEdge + 1), uint32_t(slotGrid[1] * slotEdge + 1),
                                 uint32_t(slotGrid[2] * slotEdge + 1)};
    const VkImageUsageFlags sampled = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT;
    const VkFormat densityFormat = s.atlasFormat == AtlasFormat::Float32   ? VK_FORMAT_R32_SFLOAT
                                   : s.atlasFormat == AtlasFormat::Float16 ? VK_FORMAT_R16_SFLOAT
                                   : s.atlasFormat == AtlasFormat::Unorm16 ? VK_FORMAT_R16_UNORM
                                                                           : VK_FORMAT_R8_UNORM;
    atlas = &R.image(ctx, VK_IMAGE_TYPE_3D, densityFormat, packed ? VkExtent3D{1, 1, 1} : atlasExtent, sampled);
    gradAtlas = &R.image(ctx, VK_IMAGE_TYPE_3D, VK_FORMAT_R32G32B32A32_SFLOAT,
                         gradientAtlas ? atlasExtent : VkExtent3D{1, 1, 1}, sampled);
    const BakedTransferFunction baked = tf.bake(LUT_SIZE);
    const size_t lutBytes = size_t(LUT_SIZE) * 3 * 4 * sizeof(float);
    const size_t tableBytes = baked.table.rgba.size() * sizeof(float);
    staging = &R.buffer(ctx, std::max<VkDeviceSize>(VkDeviceSize(batchSlots * slotBytes), lutBytes + tableBytes),
                        VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
    GpuImage& lut = R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT, {LUT_SIZE, 3, 1}, sampled);
    GpuImage& table = R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT,
                              {baked.table.sizeValue, baked.table.sizeGradient, 1}, sampled);
    lutImage = &lut;
    tableImage = &table;
    output = &R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT,
                      {uint32_t(s.width), uint32_t(s.height), 1},
                      VK_IMAGE_USAGE_STORAGE_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT);

    // --- buffers -----------------------------------------------------------------------------
    const size_t pixels = size_t(s.width) * size_t(s.height);
    const VkDeviceSize maxRange = ctx.properties().limits.maxStorageBufferRange;
    if (pixels * sizeof(gpu::RayState) > maxRange || size_t(totalPages) * 8 > maxRange)
        fail(ErrorCategory::Usage, s.width, "x", s.height, " pixels or ", totalPages,
             " bricks exceed this device's storage buffer range (", maxRange, " bytes)");
    const uint32_t maxTexels = ctx.properties().limits.maxTexelBufferElements;
    if (uint64_t(totalPages) > maxTexels)
        fail(ErrorCategory::Usage, totalPages, " bricks exceed this device's texel buffer size (",
             maxTexels, " texels)");
    params = &R.buffer(ctx, sizeof(gpu::RenderParams), VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT, true);
    // The page table lives in device memory; a host-visible mirror feeds incremental copies.
    pageTable = &R.buffer(ctx, VkDeviceSize(totalPages) * 4,
                          VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT, false);
    pageHost = &R.buffer(ctx, VkDeviceSize(totalPages) * 4, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
    std::memcpy(pageHost->mapped, pageInit.data(), pageInit.size() * 4);
    marks = &R.buffer(ctx, VkDeviceSize(totalPages) * 8, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    std::memset(marks->mapped, 0, size_t(totalPages) * 8);
    Buffer& states = R.buffer(ctx, pixels * sizeof(gpu::RayState), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, false);
    rays = &R.buffer(ctx, pixels * 32, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    counters = &R.buffer(ctx, sizeof(gpu::Counters), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    readback = &R.buffer(ctx, pixels * 16, VK_BUFFER_USAGE_TRANSFER_DST_BIT, true);
    // The finest level has the most cells: one image and one host buffer serve every level.
    const Index3 cells0 = skipCells(0);
    const uint32_t maxDim = ctx.properties().limits.maxImageDimension3D;
    if (cells0[0] > maxDim || cells0[1] > maxDim || cells0[2] > maxDim)
        fail(ErrorCategory::Usage, reader.folder().string(), ": ", cells0[0], "x", cells0[1], "x",
             cells0[2], " skip-map cells of ", cellSize(), "^3 voxels exceed this device's 3D image size (",
             maxDim, ")");
    skipImage = &R.image(ctx, VK_IMAGE_TYPE_3D, VK_FORMAT_R8_UINT,
                         {uint32_t(cells0[0]), uint32_t(cells0[1]), uint32_t(cells0[2])}, sampled);
    skipHost = &R.buffer(ctx, VkDeviceSize(cells0[0] * cells0[1] * cells0[2]), VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);

    // Allocated once and pre-touched (first writes to fresh memory are slow on lavapipe).
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        const VkClearColorValue zero{};
        const VkImageSubresourceRange all{VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
        for (GpuImage* img : {atlas, gradAtlas, skipImage}) {  // skip map 0: nothing skipped
            transition(cmd, img->image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_GENERAL);
            vkCmdClearColorImage(cmd, img->image, VK_IMAGE_LAYOUT_GENERAL, &zero, 1, &all);
        }
        transition(cmd, output->image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_GENERAL);
        const VkBufferCopy pc{0, 0, VkDeviceSize(totalPages) * 4};
        vkCmdCopyBuffer(cmd, pageHost->buffer, pageTable->buffer, 1, &pc);
        memoryBarrier(cmd);
    });

    // --- parameters that do not change between frames ------------------------------------------
    {
        auto* p = static_cast<gpu::RenderParams*>(params->mapped);
        std::memset(p, 0, sizeof *p);
        p->slots = {int32_t(slotGrid[0]), int32_t(slotGrid[1]), int32_t(slotGrid[2]), slotEdge};
        p->atlasScale = v4(1.0 / atlasExtent.width, 1.0 / atlasExtent.height, 1.0 / atlasExtent.depth, apron);
        p->background = v4(s.background[0], s.background[1], s.background[2], s.background[3]);
        int directions = 0;
        if (s.gradient == GradientMode::Spherical) {
            if (s.sphereSamples > int(gpu::MAX_SPHERE_SAMPLES))
                fail(ErrorCategory::Usage, "--sphere-samples ", s.sphereSamples, ": at most ",
                     gpu::MAX_SPHERE_SAMPLES, " on the GPU");
            const SphericalStencil st = makeSphericalStencil(s.sphereSamples, s.sphereRadius);
            directions = int(st.directions.size());
            for (int i = 0; i < directions; ++i)
                p->sphereDirections[i] = v4(st.directions[size_t(i)][0], st.directions[size_t(i)][1],
                                            st.directions[size_t(i)][2], 0);
            p->sphereInverse0 = v4(st.inverse[0], st.inverse[1], st.inverse[2], 0);
            p->sphereInverse1 = v4(st.inverse[3], st.inverse[4], st.inverse[5], 0);
            p->sphereInverse2 = v4(st.inverse[6], st.inverse[7], st.inverse[8], 0);
        }
        p->modes = {int32_t(tf.kind), int32_t(s.gradient), int32_t(tf.shading.model), directions};
        p->image = {s.width, s.height, int32_t(LUT_SIZE), 0};
    }
    uploadTables(tf, /*first=*/true);

    // --- pipeline ----------------------------------------------------------------------------
    VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
    si.magFilter = si.minFilter = VK_FILTER_LINEAR;  // texelFetch ignores it (shader filter)
    si.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
    si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
    check(vkCreateSampler(ctx.device(), &si, nullptr, &R.sampler), "vkCreateSampler");
    si.magFilter = si.minFilter = VK_FILTER_NEAREST;
    check(vkCreateSampler(ctx.device(), &si, nullptr, &R.nearest), "vkCreateSampler");
    constexpr uint32_t BINDINGS = 12;
    const VkDescriptorType types[BINDINGS] = {
        VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,         VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER,
        VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
        VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE,
        VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,         VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
        VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,         VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
        VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,         VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER};
    std::vector<VkDescriptorSetLayoutBinding> bindings;
    for (uint32_t b = 0; b < BINDINGS; ++b)
        bindings.push_back({b, types[b], 1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr});
    VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    li.bindingCount = uint32_t(bindings.size());
    li.pBindings = bindings.data();
    check(vkCreateDescriptorSetLayout(ctx.device(), &li, nullptr, &R.setLayout), "descriptor set layout");
    VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
    pli.setLayoutCount = 1;
    pli.pSetLayouts = &R.setLayout;
    check(vkCreatePipelineLayout(ctx.device(), &pli, nullptr, &R.pipelineLayout), "pipeline layout");
    VkShaderModuleCreateInfo smi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    smi.codeSize = sizeof(spv_raycast);
    smi.pCode = spv_raycast;
    check(vkCreateShaderModule(ctx.device(), &smi, nullptr, &R.shader), "shader module");
    // Specialization: what the scene does not use is compiled out.
    const uint32_t spec[7] = {uint32_t(tf.kind), uint32_t(s.gradient), uint32_t(tf.shading.model),
                              needGradient ? 1u : 0u,
                              filter == TextureFilter::Shader ? 1u : 0u,
                              uint32_t(m.brickSize), packed ? 1u : 0u};
    VkSpecializationMapEntry entries[7];
    for (uint32_t i = 0; i < 7; ++i) entries[i] = {i, i * 4, 4};
    VkSpecializationInfo spi{7, entries, sizeof spec, spec};
    VkComputePipelineCreateInfo cpi{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
    cpi.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    cpi.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
    cpi.stage.module = R.shader;
    cpi.stage.pName = "main";
    cpi.stage.pSpecializationInfo = &spi;
    cpi.layout = R.pipelineLayout;
    check(vkCreateComputePipelines(ctx.device(), VK_NULL_HANDLE, 1, &cpi, nullptr, &R.pipeline),
          "compute pipeline");

    VkDescriptorPoolSize sizes[5] = {{VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 1},
                                     {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 4},
                                     {VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, 1},
                                     {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 5},
                                     {VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, 1}};
    VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    dpi.maxSets = 1;
    dpi.poolSizeCount = 5;
    dpi.pPoolSizes = sizes;
    check(vkCreateDescriptorPool(ctx.device(), &dpi, nullptr, &R.pool), "descriptor pool");
    VkDescriptorSetAllocateInfo dai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    dai.descriptorPool = R.pool;
    dai.descriptorSetCount = 1;
    dai.pSetLayouts = &R.setLayout;
    check(vkAllocateDescriptorSets(ctx.device(), &dai, &set), "descriptor set");
    VkDescriptorBufferInfo bParams{params->buffer, 0, VK_WHOLE_SIZE};
    const VkBufferView vPages = R.texelView(*pageTable, VK_FORMAT_R32_UINT);
    VkDescriptorBufferInfo bCounters{counters->buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorImageInfo iAtlas{R.sampler, atlas->view, VK_IMAGE_LAYOUT_GENERAL};
    VkDescriptorImageInfo iLut{R.sampler, lut.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorImageInfo iTable{R.sampler, table.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorImageInfo iOut{VK_NULL_HANDLE, output->view, VK_IMAGE_LAYOUT_GENERAL};
    VkDescriptorImageInfo iGrad{R.sampler, gradAtlas->view, VK_IMAGE_LAYOUT_GENERAL};
    VkDescriptorBufferInfo bRays{rays->buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorBufferInfo bMarks{marks->buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorBufferInfo bStates{states.buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorImageInfo iSkip{R.nearest, skipImage->view, VK_IMAGE_LAYOUT_GENERAL};
    std::vector<VkWriteDescriptorSet> writes(BINDINGS, VkWriteDescriptorSet{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET});
    for (uint32_t b = 0; b < BINDINGS; ++b) {
        writes[b].dstSet = set;
        writes[b].dstBinding = b;
        writes[b].descriptorCount = 1;
        writes[b].descriptorType = types[b];
    }
    writes[0].pBufferInfo = &bParams;
    writes[1].pTexelBufferView = &vPages;
    writes[2].pImageInfo = &iAtlas;
    writes[3].pImageInfo = &iLut;
    writes[4].pImageInfo = &iTable;
    writes[5].pImageInfo = &iOut;
    writes[6].pBufferInfo = &bCounters;
    writes[7].pImageInfo = &iGrad;
    writes[8].pBufferInfo = &bRays;
    writes[9].pBufferInfo = &bMarks;
    writes[10].pBufferInfo = &bStates;
    writes[11].pImageInfo = &iSkip;
    vkUpdateDescriptorSets(ctx.device(), BINDINGS, writes.data(), 0, nullptr);
    VkQueryPoolCreateInfo qpi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
    qpi.queryType = VK_QUERY_TYPE_TIMESTAMP;
    qpi.queryCount = 2;
    check(vkCreateQueryPool(ctx.device(), &qpi, nullptr, &R.queries), "query pool");
    setup.device = ctx.deviceName();
    setup.filter = toString(filter);
    setup.atlasSlots = capacity;
    setup.atlasBytes = capacity * slotBytes;
    setup.gpuBudget = gpuBudget;
    setup.hostBudget = hostBudget;
    setup.uploadBytes = int64_t(lutBytes + tableBytes) + totalPages * 4;
    setup.totalMs = 1e3 * seconds(start);
}

void VolumeRenderer::Impl::uploadTables(const TransferFunction& transfer, bool first) {
    const BakedTransferFunction baked = transfer.bake(LUT_SIZE);
    const size_t lutBytes = size_t(LUT_SIZE) * 3 * 4 * sizeof(float);
    const size_t tableBytes = baked.table.rgba.size() * sizeof(float);
    CHECK(lutBytes + tableBytes <= staging->size);
    CHECK(baked.table.sizeValue == tableImage->extent.width &&
          baked.table.sizeGradient == tableImage->extent.height);
    auto* base = static_cast<uint8_t*>(staging->mapped);
    float* lut = reinterpret_cast<float*>(base);
    std::memcpy(lut, baked.data.rgba.data(), LUT_SIZE * 16);
    std::memcpy(lut + LUT_SIZE * 4, baked.gradient.rgba.data(), LUT_SIZE * 16);
    if (baked.curvatureMap) std::memcpy(lut + LUT_SIZE * 8, baked.curvatureMap->rgba.data(), LUT_SIZE * 16);
    else std::memset(lut + LUT_SIZE * 8, 0, LUT_SIZE * 16);
    std::memcpy(base + lutBytes, baked.table.rgba.data(), tableBytes);
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        const VkImageLayout from = first ? VK_IMAGE_LAYOUT_UNDEFINED : VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
        for (GpuImage* img : {lutImage, tableImage})
            transition(cmd, img->image, from, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL);
        VkBufferImageCopy l{};
        l.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        l.imageExtent = {LUT_SIZE, 3, 1};
        vkCmdCopyBufferToImage(cmd, staging->buffer, lutImage->image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &l);
        VkBufferImageCopy t{};
        t.bufferOffset = lutBytes;
        t.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        t.imageExtent = {baked.table.sizeValue, baked.table.sizeGradient, 1};
        vkCmdCopyBufferToImage(cmd, staging->buffer, tableImage->image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &t);
        for (GpuImage* img : {lutImage, tableImage})
            transition(cmd, img->image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                       VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL);
    });
    auto* p = static_cast<gpu::RenderParams*>(params->mapped);
    p->tfDomain = v4(baked.data.domainMin, reciprocalWidth(baked.data.domainMin, baked.data.domainMax),
                     baked.gradient.domainMin,
                     reciprocalWidth(baked.gradient.domainMin, baked.gradient.domainMax));
    p->tfParams = v4(transfer.threshold, transfer.wData, transfer.wGradient, transfer.wCurvature);
    p->table2D = v4(baked.table.valueRange[0],
                    reciprocalWidth(baked.table.valueRange[0], baked.table.valueRange[1]),
                    baked.table.gradientRange[0],
                    reciprocalWidth(baked.table.gradientRange[0], baked.table.gradientRange[1]));
    p->curvature = v4(transfer.curvature.distance, baked.curvatureMap ? baked.curvatureMap->domainMin : 0,
                      baked.curvatureMap ? reciprocalWidth(baked.curvatureMap->domainMin,
                                                           baked.curvatureMap->domainMax)
                                         : 1,
                      baked.curvatureMap ? 1 : 0);
    p->shading = v4(transfer.shading.ambient, transfer.shading.diffuse, transfer.shading.specular,
                    transfer.shading.shininess);
}

void VolumeRenderer::Impl::replan(const TransferFunction& transfer) {
    std::vector<uint32_t> fresh(static_cast<size_t>(totalPages));
    for (size_t l = 0; l < plans.size(); ++l) {
        LevelPlan& p = plans[l];
        p.constant = p.transparent = p.visible = 0;
        planLevel(reader, transfer, int(l), gradientAtlas, p, fresh.data() + p.offset);
    }
    uint32_t* pg = pages();
    for (int64_t i = 0; i < totalPages; ++i) {
        const uint32_t slot = pg[i] & gpu::PAGE_SLOT_MASK;
        const bool resident = slot != gpu::PAGE_NO_SLOT;
        const uint32_t flags = fresh[size_t(i)] & ~gpu::PAGE_SLOT_MASK;
        if (resident && !(flags & (gpu::PAGE_SKIP | gpu::PAGE_CONSTANT))) {
            pg[i] = flags | slot;  // the atlas holds voxels, not colours: still valid
        } else {
            if (resident) slots->release(slots->find(i));
            pg[i] = flags | gpu::PAGE_NO_SLOT;
        }
    }
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        const VkBufferCopy pc{0, 0, VkDeviceSize(totalPages) * 4};
        vkCmdCopyBuffer(cmd, pageHost->buffer, pageTable->buffer, 1, &pc);
        memoryBarrier(cmd);
    });
}

void VolumeRenderer::Impl::setLevel(int level) {
    const store::LevelInfo& info = m.levels[size_t(level)];
    const LevelLayout& L = info.layout;
    auto* p = static_cast<gpu::RenderParams*>(params->mapped);
    const Affine w2i = inverseAffine(info.indexToWorld);
    // World gradient = (world-to-index linear part)^T * index gradient.
    p->indexToWorldT0 = v4(w2i[0], w2i[4], w2i[8], 0);
    p->indexToWorldT1 = v4(w2i[1], w2i[5], w2i[9], 0);
    p->indexToWorldT2 = v4(w2i[2], w2i[6], w2i[10], 0);
    sampling = raySampling(s, baseMm, level, tf.unitDistanceMm);
    p->dims = v4(double(L.dims[0]), double(L.dims[1]), double(L.dims[2]), 0);
    p->bricks = {int32_t(L.bricks[0]), int32_t(L.bricks[1]), int32_t(L.bricks[2]), m.brickSize};
    p->misc = v4(s.ertThreshold, m.background.value_or(0.0), s.gradientDistance,
                 shadingEpsilon(info.gradientMagnitudeRange[1],
                                std::max(std::fabs(m.valueRange[0]), std::fabs(m.valueRange[1])),
                                std::min({info.spacingMm[0], info.spacingMm[1], info.spacingMm[2]})));
    p->sampling = v4(s.sphereRadius, sampling.exponent, encodeLo, encodeScale);
    p->curvatureFlat = v4(tf.curvature.flatBelow.value_or(info.gradientMagnitudeMedian()), 0, 0, 0);
    p->stream.x = int32_t(plans[size_t(level)].offset);
    p->stream.w = int32_t(totalPages);
}

void VolumeRenderer::Impl::setCamera(const Camera& c, int level) {
    const store::LevelInfo& info = m.levels[size_t(level)];
    const LevelLayout& L = info.layout;
    auto* p = static_cast<gpu::RenderParams*>(params->mapped);
    const Vec3d f0{c.target[0] - c.eye[0], c.target[1] - c.eye[1], c.target[2] - c.eye[2]};
    const double fl = std::sqrt(f0[0] * f0[0] + f0[1] * f0[1] + f0[2] * f0[2]);
    const Vec3d f{f0[0] / fl, f0[1] / fl, f0[2] / fl};
    Vec3d r{f[1] * c.up[2] - f[2] * c.up[1], f[2] * c.up[0] - f[0] * c.up[2],
            f[0] * c.up[1] - f[1] * c.up[0]};
    const double rl = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    r = {r[0] / rl, r[1] / rl, r[2] / rl};
    const Vec3d u{r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]};
    const double aspect = double(s.width) / double(s.height);
    // Only the orthographic flag of eye is used by the shader: positions come with the rays.
    p->eye = v4(c.eye[0], c.eye[1], c.eye[2], c.orthographic() ? c.orthographicWidth / 2 : 0.0);
    p->forward = v4(f[0], f[1], f[2], std::tan(c.fovYDeg * M_PI / 360));
    p->right = v4(r[0], r[1], r[2], aspect);
    p->up = v4(u[0], u[1], u[2], 0);
    // Ray setup in double on the host (see BINDING_RAYS in the shader): first sample, count and
    // step. In index space the ray is o + t d with t the world distance (d is not normalised:
    // its length is index units per mm in this direction), so steps of stepMm are the same
    // world length in every direction.
    const Affine w2i = inverseAffine(info.indexToWorld);
    const double stepMm = sampling.stepMm;  // setLevel's, for this level
    const Vec3d lo{-0.5, -0.5, -0.5};
    const Vec3d hi{double(L.dims[0]) - 0.5, double(L.dims[1]) - 0.5, double(L.dims[2]) - 0.5};
    auto* out = static_cast<float*>(rays->mapped);
    const CameraRays cameraRays(c, s.width, s.height);
    tbb::parallel_for(0, s.height, [&](int y) {
        for (int x = 0; x < s.width; ++x) {
            const Ray ray = cameraRays(x, y);
            const Vec3d o = transformPoint(w2i, ray.origin);
            const Vec3d d = transformVector(w2i, ray.direction);
            // Samples at t = (k + j) * step, k integer, t in [max(t0, 0), t1].
            const double j = s.jitter ? jitterOffset(x, y) : 0.0;
            double t0, t1, kFirst = 0, count = 0;
            if (intersectBox(o, d, lo, hi, t0, t1) && t1 >= 0) {
                kFirst = std::ceil(std::max(t0, 0.0) / stepMm - j);
                count = std::max(0.0, std::floor(t1 / stepMm - j) - kFirst + 1);
            }
            float* rr = out + 8 * (size_t(y) * size_t(s.width) + size_t(x));
            const double t = (kFirst + j) * stepMm;
            for (int a = 0; a < 3; ++a) {
                rr[a] = float(o[size_t(a)] + t * d[size_t(a)]);
                rr[4 + a] = float(stepMm * d[size_t(a)]);
            }
            rr[3] = float(count);
            rr[7] = 0;
        }
    });
}

int64_t VolumeRenderer::Impl::countFrustum(const Camera& c, int level) const {
    const store::LevelInfo& info = m.levels[size_t(level)];
    const LevelLayout& L = info.layout;
    const int B = m.brickSize;
    int64_t n = 0;
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                const Vec3d lo{double(x * B) - 0.5, double(y * B) - 0.5, double(z * B) - 0.5};
                const Vec3d hi{double(std::min((x + 1) * B, L.dims[0])) - 0.5,
                               double(std::min((y + 1) * B, L.dims[1])) - 0.5,
                               double(std::min((z + 1) * B, L.dims[2])) - 0.5};
                n += boxInFrustum(c, s.width, s.height, info.indexToWorld, lo, hi) ? 1 : 0;
            }
    return n;
}

namespace {
Index3 brickOfPage(const LevelLayout& L, int64_t local) {
    return {local % L.bricks[0], local / L.bricks[0] % L.bricks[1], local / (L.bricks[0] * L.bricks[1])};
}
}  // namespace

void VolumeRenderer::Impl::decode(int level, const std::vector<int64_t>& pagesWanted) {
    const LevelPlan& plan = plans[size_t(level)];
    const LevelLayout& L = plan.layout;
    // A slot's apron reaches into all 26 neighbours (aprons are 1..brickSize voxels).
    std::vector<int64_t> needed;
    for (int64_t key : pagesWanted) {
        const Index3 b = brickOfPage(L, key - plan.offset);
        for (int64_t dz = -1; dz <= 1; ++dz)
            for (int64_t dy = -1; dy <= 1; ++dy)
                for (int64_t dx = -1; dx <= 1; ++dx) {
                    const Index3 n{b[0] + dx, b[1] + dy, b[2] + dz};
                    if (n[0] < 0 || n[1] < 0 || n[2] < 0 || n[0] >= L.bricks[0] ||
                        n[1] >= L.bricks[1] || n[2] >= L.bricks[2])
                        continue;
                    needed.push_back((n[2] * L.bricks[1] + n[1]) * L.bricks[0] + n[0]);
                }
    }
    std::sort(needed.begin(), needed.end());
    needed.erase(std::unique(needed.begin(), needed.end()), needed.end());
    // Reads drop OpenVDB grids: a faulty chunk must not cancel the other reads.
    parallelForAll(size_t(0), needed.size(), [&](size_t i) {
        const Index3 b = brickOfPage(L, needed[i]);
        cache->get(level, b, store::BrickCache::Kind::Density);
        if (gradientAtlas) cache->get(level, b, store::BrickCache::Kind::Gradient);
    });
}

void VolumeRenderer::Impl::gatherSlot(int level, const Index3& brick, uint8_t* density,
                                      float* gradient, float* ranges) {
    const LevelLayout& L = plans[size_t(level)].layout;
    const std::array<double, 3>& spacing = m.levels[size_t(level)].spacingMm;
    const int B = m.brickSize, E = slotEdge;
    // Per axis and slot texel: which neighbour (0, 1, 2 for -1, 0, +1) and where in it; voxels
    // beyond the volume's faces repeat the edge (the sampling contract's clamp).
    std::array<std::vector<int>, 3> rel, loc;
    std::array<std::array<int64_t, 3>, 3> extent{};
    for (int a = 0; a < 3; ++a) {
        rel[size_t(a)].resize(size_t(E));
        loc[size_t(a)].resize(size_t(E));
        for (int x = 0; x < E; ++x) {
            const int64_t g = std::clamp<int64_t>(brick[size_t(a)] * B + x - apron, 0, L.dims[size_t(a)] - 1);
            const int64_t nb = g / B;
            rel[size_t(a)][size_t(x)] = int(nb - brick[size_t(a)] + 1);
            loc[size_t(a)][size_t(x)] = int(g - nb * B);
        }
        for (int r = 0; r < 3; ++r) {
            const int64_t nb = brick[size_t(a)] + r - 1;
            extent[size_t(a)][size_t(r)] = std::clamp<int64_t>(L.dims[size_t(a)] - nb * B, 0, B);
        }
    }
    std::array<std::shared_ptr<const store::BrickData>, 27> dens, grad;
    for (int r = 0; r < 27; ++r) {
        const Index3 nb{brick[0] + r % 3 - 1, brick[1] + r / 3 % 3 - 1, brick[2] + r / 9 - 1};
        if (nb[0] < 0 || nb[1] < 0 || nb[2] < 0 || nb[0] >= L.bricks[0] || nb[1] >= L.bricks[1] ||
            nb[2] >= L.bricks[2])
            continue;
        dens[size_t(r)] = cache->get(level, nb, store::BrickCache::Kind::Density);
        if (gradient) grad[size_t(r)] = cache->get(level, nb, store::BrickCache::Kind::Gradient);
    }
    const int W = B + 1;  // brick-local voxels 0..B: the brick and the next voxel on each axis
    std::vector<float> window(size_t(W) * size_t(W) * size_t(W)), gwindow(gradient ? window.size() : 0);
    for (int z = 0; z < E; ++z)
        for (int y = 0; y < E; ++y) {
            const int rz = rel[2][size_t(z)], ry = rel[1][size_t(y)];
            const int64_t lz = loc[2][size_t(z)], ly = loc[1][size_t(y)];
            for (int x = 0; x < E; ++x) {
                const int rx = rel[0][size_t(x)];
                const size_t r = size_t(rx + 3 * (ry + 3 * rz));
                const size_t local = size_t(loc[0][size_t(x)] + extent[0][size_t(rx)] *
                                                                    (ly + extent[1][size_t(ry)] * lz));
                const size_t t = size_t(x) + size_t(E) * (size_t(y) + size_t(E) * size_t(z));
                const float v = dens[r]->density[local];
                const int wx = x - apron, wy = y - apron, wz = z - apron;
                const bool inWindow = wx >= 0 && wy >= 0 && wz >= 0 && wx < W && wy < W && wz < W;
                const size_t wi = inWindow ? size_t(wx) + size_t(W) * (size_t(wy) + size_t(W) * size_t(wz)) : 0;
                if (inWindow) window[wi] = v;
                if (!packed) switch (s.atlasFormat) {
                case AtlasFormat::Float32:
                    std::memcpy(density + 4 * t, &v, 4);
                    break;
                case AtlasFormat::Float16: {
                    const _Float16 h = static_cast<_Float16>((double(v) - encodeLo) / encodeScale);
                    std::memcpy(density + 2 * t, &h, 2);
                    break;
                }
                case AtlasFormat::Unorm16: {
                    const double u = std::clamp((double(v) - encodeLo) / encodeScale, 0.0, 1.0);
                    const uint16_t q = uint16_t(std::lround(u * 65535.0));
                    std::memcpy(density + 2 * t, &q, 2);
                    break;
                }
                case AtlasFormat::Unorm8: {
                    const double u = std::clamp((double(v) - encodeLo) / encodeScale, 0.0, 1.0);
                    density[t] = uint8_t(std::lround(u * 255.0));
                    break;
                }
                }
                if (gradient) {
                    // Stored per mm along each index axis: back to index units of this level.
                    const store::BrickData& g = *grad[r];
                    for (int a = 0; a < 3; ++a)
                        gradient[4 * t + size_t(a)] =
                            float(double(g.gradient[3 * local + size_t(a)]) * spacing[size_t(a)]);
                    gradient[4 * t + 3] = packed ? v : g.gradientMagnitude[local];
                    if (inWindow) gwindow[wi] = g.gradientMagnitude[local];
                }
            }
        }
    // A sample in cell c interpolates voxels c * C .. (c + 1) * C along each axis.
    const int C = cellSize(), N = cellsPerAxis();
    for (int cz = 0; cz < N; ++cz)
        for (int cy = 0; cy < N; ++cy)
            for (int cx = 0; cx < N; ++cx) {
                float lo = std::numeric_limits<float>::infinity(), hi = -lo, glo = lo, ghi = hi;
                for (int z = cz * C; z <= (cz + 1) * C; ++z)
                    for (int y = cy * C; y <= (cy + 1) * C; ++y) {
                        const size_t row = size_t(W) * (size_t(y) + size_t(W) * size_t(z));
                        for (int x = cx * C; x <= (cx + 1) * C; ++x) {
                            lo = std::min(lo, window[row + size_t(x)]), hi = std::max(hi, window[row + size_t(x)]);
                            if (gradient) glo = std::min(glo, gwindow[row + size_t(x)]), ghi = std::max(ghi, gwindow[row + size_t(x)]);
                        }
                    }
                if (!gradient) glo = 0, ghi = std::numeric_limits<float>::max();
                const size_t c = size_t((cz * N + cy) * N + cx);
                ranges[4 * c] = lo, ranges[4 * c + 1] = hi, ranges[4 * c + 2] = glo, ranges[4 * c + 3] = ghi;
            }
}

void VolumeRenderer::Impl::updateCellMask(int64_t slot) {
    const int n = cellsPerAxis() * cellsPerAxis() * cellsPerAxis();
    const float* r = cellRanges.data() + size_t(slot) * cellFloats();
    uint32_t mask[2] = {0xFFFFFFFFu, 0xFFFFFFFFu};
    if (s.cellSkipping && !std::isnan(r[0]))
        for (int c = 0; c < n; ++c)
            // With a gradient atlas the shader reads the stored magnitudes, whose range the
            // cell knows; gradients on the fly differ from them, and then only a TF
            // transparent for every magnitude hides the cell (as bricks are decided).
            if (tf.transparentOver(r[4 * c], r[4 * c + 1], r[4 * c + 2], r[4 * c + 3], LUT_SIZE))
                mask[c / 32] &= ~(1u << (c % 32));
    slotMasks[size_t(slot)] = uint64_t(mask[0]) | uint64_t(mask[1]) << 32;
}

void VolumeRenderer::Impl::buildSkipMap(int level) {
    const LevelPlan& plan = plans[size_t(level)];
    const LevelLayout& L = plan.layout;
    const Index3 cd = skipCells(level);
    const int N = cellsPerAxis();
    // Built in host memory and copied to the mapped buffer once: mapped memory may be
    // write-combined on a discrete GPU, slow to read back.
    std::vector<uint8_t> cells(size_t(cd[0] * cd[1] * cd[2]));
    const uint32_t* pg = pages();
    const auto cellAt = [&](int64_t x, int64_t y, int64_t z) -> uint8_t& {
        return cells[size_t((z * cd[1] + y) * cd[0] + x)];
    };
    // Per brick: all its cells empty (1) when the TF hides it, else visible (0) unless its
    // resident voxels show a cell transparent. Cells of bricks not resident stay visible:
    // a ray stops there and asks for the brick.
    tbb::parallel_for(int64_t(0), L.bricks[2], [&](int64_t bz) {
        for (int64_t by = 0; by < L.bricks[1]; ++by)
            for (int64_t bx = 0; bx < L.bricks[0]; ++bx) {
                const int64_t key = plan.offset + (bz * L.bricks[1] + by) * L.bricks[0] + bx;
                const uint32_t page = pg[key];
                uint64_t visible = ~uint64_t(0);
                if (page & gpu::PAGE_SKIP) visible = 0;
                else if (!(page & gpu::PAGE_CONSTANT) && (page & gpu::PAGE_SLOT_MASK) != gpu::PAGE_NO_SLOT)
                    visible = slotMasks[size_t(slots->find(key))];
                for (int cz = 0; cz < N; ++cz)
                    for (int cy = 0; cy < N; ++cy)
                        for (int cx = 0; cx < N; ++cx) {
                            const Index3 c{bx * N + cx, by * N + cy, bz * N + cz};
                            if (c[0] >= cd[0] || c[1] >= cd[1] || c[2] >= cd[2]) continue;
                            const int bit = (cz * N + cy) * N + cx;
                            cellAt(c[0], c[1], c[2]) = (visible >> bit) & 1u ? 0 : 1;
                        }
            }
    });
    chessboardDistance(cells, cd);
    std::memcpy(skipHost->mapped, cells.data(), cells.size());
}

std::vector<int64_t> VolumeRenderer::Impl::load(int level, const std::vector<int64_t>& requested,
                                                GpuStats& st) {
    slots->beginBatch();
    std::vector<std::pair<int64_t, int64_t>> assigned;  // page, slot
    std::vector<int64_t> leftover, dirty;
    uint32_t* pg = pages();
    const size_t cap = streaming.maxUploadsPerPass > 0 ? size_t(streaming.maxUploadsPerPass) : requested.size();
    for (int64_t key : requested) {
        const AtlasSlots::Assignment a = leftover.empty() && assigned.size() < cap ? slots->assign(key)
                                                                                    : AtlasSlots::Assignment{};
        if (a.slot == AtlasSlots::NONE) {
            leftover.push_back(key);
            continue;
        }
        if (a.evicted != AtlasSlots::NONE) {
            pg[a.evicted] = (pg[a.evicted] & ~gpu::PAGE_SLOT_MASK) | gpu::PAGE_NO_SLOT;
            dirty.push_back(a.evicted);
            ++st.bricksEvicted;
        }
        assigned.emplace_back(key, a.slot);
    }
    const LevelPlan& plan = plans[size_t(level)];
    auto* base = static_cast<uint8_t*>(staging->mapped);
    const size_t densityBytes = size_t(batchSlots * slotTexels) * size_t(densityTexelBytes);
    for (size_t first = 0; first < assigned.size(); first += size_t(batchSlots)) {
        const size_t n = std::min(assigned.size() - first, size_t(batchSlots));
        std::vector<int64_t> keys;
        for (size_t i = 0; i < n; ++i) keys.push_back(assigned[first + i].first);
        auto t0 = std::chrono::steady_clock::now();
        try {
            decode(level, keys);
            st.ioMs += 1e3 * seconds(t0);
            t0 = std::chrono::steady_clock::now();
            tbb::parallel_for(size_t(0), n, [&](size_t i) {
                const Index3 b = brickOfPage(plan.layout, keys[i] - plan.offset);
                const int64_t slot = assigned[first + i].second;
                gatherSlot(level, b, base + i * size_t(slotTexels) * size_t(densityTexelBytes),
                           gradientAtlas ? reinterpret_cast<float*>(base + densityBytes) + 4 * i * size_t(slotTexels)
                                         : nullptr,
                           cellRanges.data() + size_t(slot) * cellFloats());
                updateCellMask(slot);  // the GPU reads it only after this batch's upload
            });
        } catch (...) {
            // A brick could not be read (the error names it). Leave the atlas consistent for
            // a caller that goes on: slots not yet filled become free, and the device learns
            // of the evictions (those bricks' slots were not overwritten, but are free now).
            for (size_t i = first; i < assigned.size(); ++i) slots->release(assigned[i].second);
            skipDirty = true;
            ctx.submitAndWait([&](VkCommandBuffer cmd) {
                for (int64_t d : dirty) {
                    const VkBufferCopy c{VkDeviceSize(d) * 4, VkDeviceSize(d) * 4, 4};
                    vkCmdCopyBuffer(cmd, pageHost->buffer, pageTable->buffer, 1, &c);
                }
                memoryBarrier(cmd);
            });
            throw;
        }
        std::vector<VkBufferImageCopy> dRegions, gRegions;
        for (size_t i = 0; i < n; ++i) {
            const auto [key, slot] = assigned[first + i];
            pg[key] = (pg[key] & ~gpu::PAGE_SLOT_MASK) | packSlot(slotGrid, slot);
            dirty.push_back(key);
            VkBufferImageCopy r{};
            r.bufferOffset = i * size_t(slotTexels) * size_t(densityTexelBytes);
            r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
            r.imageOffset = {int32_t(slot % slotGrid[0] * slotEdge),
                             int32_t(slot / slotGrid[0] % slotGrid[1] * slotEdge),
                             int32_t(slot / (slotGrid[0] * slotGrid[1]) * slotEdge)};
            r.imageExtent = {uint32_t(slotEdge), uint32_t(slotEdge), uint32_t(slotEdge)};
            dRegions.push_back(r);
            r.bufferOffset = densityBytes + i * size_t(slotTexels) * 4 * sizeof(float);
            gRegions.push_back(r);
        }
        // Changed page entries only, as runs of consecutive pages.
        std::sort(dirty.begin(), dirty.end());
        dirty.erase(std::unique(dirty.begin(), dirty.end()), dirty.end());
        std::vector<VkBufferCopy> pageRegions;
        for (int64_t d : dirty) {
            if (!pageRegions.empty() && pageRegions.back().srcOffset + pageRegions.back().size == VkDeviceSize(d) * 4)
                pageRegions.back().size += 4;
            else
                pageRegions.push_back({VkDeviceSize(d) * 4, VkDeviceSize(d) * 4, 4});
        }
        // One copy command with a region per brick (batched uploads are ~25x faster on lavapipe).
        ctx.submitAndWait([&](VkCommandBuffer cmd) {
            memoryBarrier(cmd);  // the previous pass has finished reading the slots
            if (!packed)
                vkCmdCopyBufferToImage(cmd, staging->buffer, atlas->image, VK_IMAGE_LAYOUT_GENERAL,
                                       uint32_t(dRegions.size()), dRegions.data());
            if (gradientAtlas)
                vkCmdCopyBufferToImage(cmd, staging->buffer, gradAtlas->image, VK_IMAGE_LAYOUT_GENERAL,
                                       uint32_t(gRegions.size()), gRegions.data());
            vkCmdCopyBuffer(cmd, pageHost->buffer, pageTable->buffer, uint32_t(pageRegions.size()),
                            pageRegions.data());
            memoryBarrier(cmd);
        });
        st.uploadMs += 1e3 * seconds(t0);
        skipDirty = true;  // resident bricks and their cells changed
        st.bricksUploaded += int64_t(n);
        st.uploadBytes += int64_t(n) * slotBytes + int64_t(dirty.size()) * 4;
        dirty.clear();
    }
    return leftover;
}

Image VolumeRenderer::Impl::render(const Camera& camera, GpuStats& st, bool restart,
                                   int maxPasses, bool& done) {
    const auto start = std::chrono::steady_clock::now();
    const int64_t read0 = processBytesRead();
    const store::BrickCacheStats cache0 = cache->stats();
    if (restart || !frame.active || !(frame.camera == camera)) {
        frame = Frame{};
        frame.active = true;
        frame.camera = camera;
        frame.level = std::min(chooseLevel(camera, s.width, s.height, geometry, s.lod) + previewLevels,
                               int(m.levels.size()) - 1);
        setLevel(frame.level);
        setCamera(camera, frame.level);
        frame.inFrustum = countFrustum(camera, frame.level);  // once per frame, not per step
    }
    const int level = frame.level;
    const LevelPlan& plan = plans[size_t(level)];
    st.level = level;
    st.bricks = plan.layout.brickCount();
    st.bricksConstant = plan.constant;
    st.bricksTransparent = plan.transparent;
    st.bricksVisible = plan.visible;
    st.bricksInFrustum = frame.inFrustum;

    auto* p = static_cast<gpu::RenderParams*>(params->mapped);
    auto* cnt = static_cast<gpu::Counters*>(counters->mapped);
    const uint32_t* mk = static_cast<const uint32_t*>(marks->mapped);
    const int64_t n = plan.layout.brickCount();
    std::set<int64_t>& requestedAll = frame.requested;
    std::vector<int64_t>& leftover = frame.leftover;
    for (int step = 0; !frame.done && (maxPasses <= 0 || step < maxPasses); ++step) {
        const int pass = frame.pass++;
        if (++stamp == 0) {  // the stamp wrapped: old marks could match again
            std::memset(marks->mapped, 0, size_t(totalPages) * 8);
            stamp = 1;
        }
        p->stream.y = int32_t(stamp);
        p->stream.z = pass == 0 ? 1 : 0;
        std::memset(cnt, 0, sizeof *cnt);
        // While the GPU works, decode the bricks that did not fit last time into the host
        // cache (they are requested again by the rays waiting for them): as many as the next
        // upload can take, and only when the cache can hold them with their neighbours.
        if (leftover.size() > size_t(slots->capacity())) leftover.resize(size_t(slots->capacity()));
        const int64_t brickBytes = int64_t(m.brickSize) * m.brickSize * m.brickSize * 4 * (gradientAtlas ? 5 : 1);
        if (int64_t(leftover.size()) * 27 * brickBytes > cache->budget()) leftover.clear();
        std::exception_ptr prefetchError;  // before the task group: it outlives the task
        tbb::task_group prefetch;
        if (!leftover.empty())
            prefetch.run([&] {
                try {
                    decode(level, leftover);
                } catch (...) {
                    prefetchError = std::current_exception();
                }
            });
        const bool newSkipMap = skipDirty || skipLevel != level;
        if (newSkipMap) buildSkipMap(level);
        ctx.submitAndWait([&](VkCommandBuffer cmd) {
            if (newSkipMap) {
                const Index3 cd = skipCells(level);
                VkBufferImageCopy r{};
                r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
                r.imageExtent = {uint32_t(cd[0]), uint32_t(cd[1]), uint32_t(cd[2])};
                memoryBarrier(cmd);  // the previous pass has finished reading it
                vkCmdCopyBufferToImage(cmd, skipHost->buffer, skipImage->image, VK_IMAGE_LAYOUT_GENERAL, 1, &r);
                memoryBarrier(cmd);
            }
            vkCmdResetQueryPool(cmd, R.queries, 0, 2);
            vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, R.pipeline);
            vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, R.pipelineLayout, 0, 1, &set, 0, nullptr);
            vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, R.queries, 0);
            vkCmdDispatch(cmd, (uint32_t(s.width) + gpu::WORKGROUP_SIZE_X - 1) / gpu::WORKGROUP_SIZE_X,
                          (uint32_t(s.height) + gpu::WORKGROUP_SIZE_Y - 1) / gpu::WORKGROUP_SIZE_Y, 1);
            vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, R.queries, 1);
            memoryBarrier(cmd);
            hostReadBarrier(cmd);  // marks and counters are read on the host next
        });
        if (newSkipMap) {  // only once it is on the device: a failed submit leaves it dirty
            skipLevel = level;
            skipDirty = false;
        }
        prefetch.wait();
        if (prefetchError) std::rethrow_exception(prefetchError);
        uint64_t ts[2] = {0, 0};
        check(vkGetQueryPoolResults(ctx.device(), R.queries, 0, 2, sizeof ts, ts, sizeof(uint64_t),
                                    VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT),
              "timestamps");
        st.gpuMs += double(ts[1] - ts[0]) * ctx.properties().limits.timestampPeriod * 1e-6;
        st.samples += int64_t(cnt->counts.x) + (int64_t(cnt->counts.z) << 32);
        ++st.passes;
        // Least recently used: the bricks this pass sampled are the newest.
        std::vector<int64_t> requested;
        for (int64_t i = 0; i < n; ++i) {
            const int64_t key = plan.offset + i;
            if (mk[totalPages + key] == stamp)
                if (const int64_t slot = slots->find(key); slot != AtlasSlots::NONE) slots->touch(slot);
            if (mk[key] == stamp) requested.push_back(key);
        }
        if (cnt->counts.y == 0) {
            frame.done = true;
            break;
        }
        // Rays that paused (their trips in the pass ran out) go on in the next pass as they are.
        if (requested.empty()) {
            if (cnt->counts.w == 0)
                fail(ErrorCategory::Internal, cnt->counts.y, " rays wait for bricks but none was requested");
            leftover.clear();
            continue;
        }
        requestedAll.insert(requested.begin(), requested.end());
        leftover = load(level, requested, st);
    }
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        transition(cmd, output->image, VK_IMAGE_LAYOUT_GENERAL, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL);
        VkBufferImageCopy r{};
        r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        r.imageExtent = {uint32_t(s.width), uint32_t(s.height), 1};
        vkCmdCopyImageToBuffer(cmd, output->image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, readback->buffer, 1, &r);
        transition(cmd, output->image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, VK_IMAGE_LAYOUT_GENERAL);
        hostReadBarrier(cmd);
    });
    Image image;
    image.width = s.width;
    image.height = s.height;
    image.rgba.resize(size_t(s.width) * size_t(s.height) * 4);
    std::memcpy(image.rgba.data(), readback->mapped, image.rgba.size() * sizeof(float));

    st.bricksRequested = int64_t(requestedAll.size());
    st.bricksLoaded = cache->stats().misses - cache0.misses;
    for (int64_t i = 0; i < slots->capacity(); ++i) {
        const int64_t key = slots->keyOf(i);
        if (key >= plan.offset && key < plan.offset + n) ++st.bricksResident;
    }
    const int64_t read1 = processBytesRead();
    st.bytesRead = read0 >= 0 && read1 >= 0 ? read1 - read0 : -1;
    st.totalMs = 1e3 * seconds(start);
    done = frame.done;
    return image;
}

VolumeRenderer::VolumeRenderer(Context& context, store::StoreReader& store,
                               const TransferFunction& tf, const RenderSettings& settings,
                               const StreamingOptions& streaming)
    : mImpl(std::make_unique<Impl>(context, store, tf, settings, streaming)) {}

VolumeRenderer::~VolumeRenderer() = default;

namespace {
/// Whether a renderer built for @p a serves @p b by new tables and page flags alone: the same
/// compiled shader (kind, shading, gradient use), apron and 2D-table size.
bool sameStructure(const TransferFunction& a, const TransferFunction& b, const RenderSettings& s) {
    const auto needs = [](const TransferFunction& t) {
        return std::make_tuple(t.kind, t.shading.model, t.usesGradientMagnitude(), t.usesShading(),
                               t.usesCurvature());
    };
    if (needs(a) != needs(b) || stencilApron(a, s) != stencilApron(b, s)) return false;
    const BakedTransferFunction ba = a.bake(16), bb = b.bake(16);
    return ba.table.sizeValue == bb.table.sizeValue && ba.table.sizeGradient == bb.table.sizeGradient;
}
}  // namespace

void VolumeRenderer::setPreviewLevels(int levels) {
    levels = std::max(levels, 0);
    if (levels == mImpl->previewLevels) return;
    mImpl->previewLevels = levels;
    mImpl->frame.active = false;  // the same camera at another level is another frame
}

void VolumeRenderer::setTransferFunction(const TransferFunction& transfer) {
    Impl& I = *mImpl;
    const TransferFunction tf = bindToStore(transfer, I.m);
    if (!sameStructure(I.tf, tf, I.s)) {
        // Another shader or apron: start over (bricks are read again as rays ask for them).
        mImpl = std::make_unique<Impl>(I.ctx, I.reader, transfer, I.s, I.streaming);
        return;
    }
    I.uploadTables(tf, /*first=*/false);
    I.replan(tf);
    I.tf = tf;
    // Cells hidden or shown by the new TF: resident bricks' masks from their stored ranges.
    for (int64_t slot = 0; slot < I.slots->capacity(); ++slot) I.updateCellMask(slot);
    I.skipDirty = true;  // new page flags and cell masks
    I.frame = Impl::Frame{};  // the next step starts a new frame
}

Image VolumeRenderer::render(const Camera& camera, GpuStats* stats) {
    GpuStats st = mImpl->setup;
    // Setting up is paid once: the first frame reports it, later ones only their own work.
    if (mImpl->framesRendered++ > 0) st.totalMs = 0, st.uploadBytes = 0;
    const double setupMs = st.totalMs;
    bool done = false;
    Image image = mImpl->render(camera, st, /*restart=*/true, /*maxPasses=*/0, done);
    st.totalMs += setupMs;
    if (stats) *stats = st;
    return image;
}

Image VolumeRenderer::renderStep(const Camera& camera, int maxPasses, bool& done, GpuStats* stats) {
    GpuStats st = mImpl->setup;
    if (mImpl->framesRendered++ > 0) st.totalMs = 0, st.uploadBytes = 0;
    const double setupMs = st.totalMs;
    Image image = mImpl->render(camera, st, /*restart=*/false, std::max(maxPasses, 1), done);
    st.totalMs += setupMs;
    if (stats) *stats = st;
    return image;
}

Image renderVulkan(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings, GpuStats* stats,
                   const StreamingOptions& streaming) {
    VolumeRenderer renderer(context, store, tf, settings, streaming);
    return renderer.render(settings.camera, stats);
}

}  // namespace volcast::vk
