#include "vk/VkRenderer.h"

#include "core/Error.h"
#include "core/Log.h"
#include "core/Parallel.h"
#include "core/System.h"
#include "render/Geometry.h"
#include "render/StoreTransferFunction.h"
#include "stream/BrickStreamer.h"
#include "stream/Lod.h"
#include "stream/SlotFill.h"
#include "vk/VkContext.h"

#include "include/Shared.h"
#include "raycast.spv.h"

#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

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

using gpu::LUT_SIZE;
using store::Index3;
using store::LevelLayout;
/// The three baked rows (data, gradient, curvature map) of LUT_SIZE rgba32f texels.
constexpr size_t LUT_BYTES = size_t(LUT_SIZE) * 3 * 4 * sizeof(float);

/// The descriptor type of each of the shader's bindings (BINDING_PARAMS ... BINDING_SKIP_MAP).
constexpr uint32_t BINDINGS = 12;
constexpr VkDescriptorType DESCRIPTOR_TYPES[BINDINGS] = {
    VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,         VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER,
    VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
    VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE,
    VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,         VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
    VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,         VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
    VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,         VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER};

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

/// 1 / (hi - lo) for the shader's domain maps, in double, kept finite in float (0 for an
/// empty domain: the TF is constant there).
double reciprocalWidth(double lo, double hi) {
    const double w = hi - lo;
    return w > 0 ? std::min(1.0 / w, double(std::numeric_limits<float>::max())) : 0.0;
}

std::string mib(int64_t bytes) {
    return str(std::llround(double(bytes) / (1 << 20)), " MiB");
}
}  // namespace

struct VolumeRenderer::Impl : stream::AtlasBackend {
    Context& ctx;
    store::StoreReader& reader;
    TransferFunction tf;
    const RenderSettings s;
    const TextureFilter filter;  ///< s.filter resolved for this device (never Auto)
    const StreamingOptions streaming;
    const store::StoreManifest& m;
    Resources R;
    /// The streaming policy: pages, slots, host cache, skip map (stream/BrickStreamer.h).
    std::unique_ptr<stream::BrickStreamer> streamer;
    std::vector<stream::LevelGeometry> geometry;
    double baseMm = 1;  ///< baseVoxelMm of the store (RenderSettings.h)
    RaySampling sampling;  ///< of the frame's level: setLevel sets it, setCamera's rays use it
    RenderStats setup;     ///< budgets and what setting up cost
    Buffer *params = nullptr, *pageTable = nullptr, *pageHost = nullptr, *marks = nullptr,
           *rays = nullptr, *states = nullptr, *counters = nullptr, *stagingBuffer = nullptr,
           *readback = nullptr, *skipHost = nullptr;
    /// The skip map of the level being rendered: built by the streamer, copied to skipImage
    /// before a pass when it changed.
    GpuImage* skipImage = nullptr;
    GpuImage *atlas = nullptr, *gradAtlas = nullptr, *output = nullptr, *lutImage = nullptr,
             *tableImage = nullptr;
    VkDescriptorSet set = VK_NULL_HANDLE;
    size_t tableBytes = 0;  ///< of the baked 2D table (its size is fixed by the TF's structure)
    uint32_t stamp = 0;  ///< pass stamp written into the marks
    int framesRendered = 0;

    Impl(Context& context, store::StoreReader& store, const TransferFunction& transfer,
         const RenderSettings& settings, const StreamingOptions& streamingOptions);
    /// The atlas, LUT, 2D-table, output and skip-map images.
    void createImages();
    /// Parameters, page table and its mirror, marks, rays and their states, read-back.
    void createBuffers();
    /// Zeroed images and the initial page table on the device.
    void clearAndUploadPages();
    /// The parameters that do not change between frames.
    void initParams();
    /// Sampler, layouts, the specialised compute pipeline, descriptors, timestamp queries.
    void createPipeline();
    /// The linear sampler and the nearest one (integer images).
    void createSamplers();
    /// The descriptor set layout of the shader's bindings and the pipeline layout.
    void createLayouts();
    /// The shader module and the compute pipeline, specialised for this scene.
    void createComputePipeline();
    /// The descriptor pool and its one set.
    void allocateDescriptorSet();
    /// Points every binding of the set at its buffer or image.
    void writeDescriptors();
    /// Bakes @p transfer into the LUT and 2D-table images and the parameters that depend on it.
    void uploadTables(const TransferFunction& transfer, bool first);
    void setLevel(int level);
    /// The rays of camera @p c at @p level; after setLevel(level).
    void setCamera(const Camera& c, int level);
    /// What the images and buffers allocated (RendererMemory).
    RendererMemory memory() const;
    /// Passes of a frame for @p camera: a new frame when @p restart or the camera changed,
    /// else the current one goes on; at most @p maxPasses (0: until no ray waits).
    Image render(const Camera& camera, RenderStats& st, bool restart, int maxPasses, bool& done);
    /// A new frame for @p camera: its level, parameters and rays.
    void startFrame(const Camera& camera);
    /// StreamingOptions::prefetchView for the frame just started at @p level.
    void prefetchView(int level, RenderStats& st);
    /// Adds what a load() did to the frame's counts.
    void addLoad(const stream::LoadStats& loaded, RenderStats& st);
    /// One pass of the frame at @p level: dispatch, then load the bricks its rays requested.
    void runPass(int level, RenderStats& st);
    /// dispatch(level) while the bricks left over from the last pass are decoded on the host.
    void dispatchWithPrefetch(int level);
    /// One dispatch of the frame's rays (with the skip map first when it changed).
    void dispatch(int level);
    /// The output image, read back.
    Image readOutput();

    // stream::AtlasBackend
    uint8_t* staging() override { return static_cast<uint8_t*>(stagingBuffer->mapped); }
    void upload(std::span<const int64_t> slots, std::span<const stream::PageRun> runs,
                const uint32_t* pages) override;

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
    /// What the rays buffer and the frustum count were last set up for: a frame of the same
    /// camera, level and step reuses them (ray setup is W x H intersections in double).
    struct RaySetup {
        bool valid = false;
        Camera camera;
        int level = 0;
        double stepMm = 0;
        std::vector<int64_t> inFrustum;  ///< bricks of the level in the view's frustum
    };
    RaySetup rays0;
};

namespace {
/// Resolved budgets and the device's image limits.
stream::AtlasLimits atlasLimits(const Context& ctx) {
    stream::AtlasLimits limits;
    limits.maxImageDimension = ctx.properties().limits.maxImageDimension3D;
    return limits;
}

stream::StreamBudget resolveBudget(const Context& ctx, const StreamingOptions& o) {
    const VkPhysicalDeviceMemoryProperties& mem = ctx.memoryProperties();
    VkDeviceSize heap = 0;
    for (uint32_t h = 0; h < mem.memoryHeapCount; ++h)
        if (mem.memoryHeaps[h].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT)
            heap = std::max(heap, mem.memoryHeaps[h].size);
    stream::StreamBudget b;
    b.gpuBytes =
        o.gpuBudget > 0 ? o.gpuBudget : stream::defaultGpuBudget(int64_t(heap), atlasLimits(ctx));
    b.hostBytes = o.hostBudget > 0 ? o.hostBudget : stream::defaultHostBudget();
    b.maxUploadsPerPass = o.maxUploadsPerPass;
    return b;
}
}  // namespace

VolumeRenderer::Impl::Impl(Context& context, store::StoreReader& store,
                           const TransferFunction& transfer, const RenderSettings& settings,
                           const StreamingOptions& streamingOptions)
    : ctx(context),
      reader(store),
      tf(bindToStore(transfer, store.manifest())),
      s(settings),
      filter(resolveFilter(settings.filter, settings.atlasFormat, context.lavapipe())),
      streaming(streamingOptions),
      m(store.manifest()),
      R(context.device()) {
    const auto start = std::chrono::steady_clock::now();
    const stream::StreamBudget budget = resolveBudget(ctx, streaming);
    streamer = std::make_unique<stream::BrickStreamer>(reader, tf, s, budget, atlasLimits(ctx));
    geometry = stream::levelGeometry(m);
    baseMm = baseVoxelMm(m.levels[0].indexToWorld);
    const stream::SlotFormat& slot = streamer->slot();
    const int64_t capacity = streamer->shape().capacity;
    logVerbose(str("atlas: ", capacity, " slots of ", slot.edge, "^3 (",
                   mib(capacity * slot.bytes()), " of a GPU budget of ", mib(budget.gpuBytes),
                   "), ", streamer->visibleBricks(), " bricks visible under the TF over ",
                   streamer->levels(), " levels; host brick cache ", mib(budget.hostBytes)));
    createImages();
    createBuffers();
    clearAndUploadPages();
    initParams();
    uploadTables(tf, /*first=*/true);
    createPipeline();
    setup.backend = "vulkan";
    setup.device = ctx.deviceName();
    setup.filter = toString(filter);
    setup.atlasSlots = capacity;
    setup.atlasBytes = capacity * slot.bytes();
    setup.gpuBudget = budget.gpuBytes;
    setup.hostBudget = budget.hostBytes;
    setup.uploadBytes = int64_t(LUT_BYTES + tableBytes) + streamer->pageCount() * 4;
    setup.memory = memory();
    setup.totalMs = 1e3 * seconds(start);
}

RendererMemory VolumeRenderer::Impl::memory() const {
    RendererMemory mem;
    auto bytes = [](const auto* r) { return int64_t(r->memoryBytes); };
    mem.atlas = bytes(atlas) + bytes(gradAtlas);
    mem.skipMap = bytes(skipImage);
    mem.pageTable = bytes(pageTable);
    mem.rayStates = bytes(states);
    mem.output = bytes(output);
    mem.tables = bytes(lutImage) + bytes(tableImage);
    for (const Buffer& b : R.buffers)
        if (b.hostVisible) mem.hostVisible += int64_t(b.memoryBytes);
    return mem;
}

void VolumeRenderer::Impl::createImages() {
    const stream::SlotFormat& slot = streamer->slot();
    const Index3 e = streamer->shape().extent(slot);
    const VkExtent3D atlasExtent{uint32_t(e[0]), uint32_t(e[1]), uint32_t(e[2])};
    const VkImageUsageFlags sampled = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT;
    const VkFormat densityFormat = s.atlasFormat == AtlasFormat::Float32   ? VK_FORMAT_R32_SFLOAT
                                   : s.atlasFormat == AtlasFormat::Float16 ? VK_FORMAT_R16_SFLOAT
                                   : s.atlasFormat == AtlasFormat::Unorm16 ? VK_FORMAT_R16_UNORM
                                                                           : VK_FORMAT_R8_UNORM;
    const VkExtent3D none{1, 1, 1};
    atlas =
        &R.image(ctx, VK_IMAGE_TYPE_3D, densityFormat, slot.packed ? none : atlasExtent, sampled);
    gradAtlas = &R.image(ctx, VK_IMAGE_TYPE_3D, VK_FORMAT_R32G32B32A32_SFLOAT,
                         slot.gradient ? atlasExtent : none, sampled);
    const BakedTransferFunction baked = tf.bake(LUT_SIZE);
    tableBytes = baked.table.rgba.size() * sizeof(float);
    stagingBuffer =
        &R.buffer(ctx,
                  std::max<VkDeviceSize>(VkDeviceSize(streamer->batchSlots() * slot.bytes()),
                                         LUT_BYTES + tableBytes),
                  VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
    lutImage =
        &R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT, {LUT_SIZE, 3, 1}, sampled);
    tableImage = &R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT,
                          {baked.table.sizeValue, baked.table.sizeGradient, 1}, sampled);
    output = &R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT,
                      {uint32_t(s.width), uint32_t(s.height), 1},
                      VK_IMAGE_USAGE_STORAGE_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT);
    // The finest level has the most cells: one image serves every level.
    const Index3 cells0 = streamer->skipCells(0);
    const uint32_t maxDim = ctx.properties().limits.maxImageDimension3D;
    if (cells0[0] > maxDim || cells0[1] > maxDim || cells0[2] > maxDim)
        fail(ErrorCategory::Usage, reader.folder().string(), ": ", cells0[0], "x", cells0[1], "x",
             cells0[2], " skip-map cells of ", stream::cellEdge(m.brickSize),
             "^3 voxels exceed this device's 3D image size (", maxDim, ")");
    skipImage = &R.image(ctx, VK_IMAGE_TYPE_3D, VK_FORMAT_R8_UINT,
                         {uint32_t(cells0[0]), uint32_t(cells0[1]), uint32_t(cells0[2])}, sampled);
}

void VolumeRenderer::Impl::createBuffers() {
    const int64_t totalPages = streamer->pageCount();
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
    marks = &R.buffer(ctx, VkDeviceSize(totalPages) * 8, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    std::memset(marks->mapped, 0, size_t(totalPages) * 8);
    states =
        &R.buffer(ctx, pixels * sizeof(gpu::RayState), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, false);
    rays = &R.buffer(ctx, pixels * 32, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    counters = &R.buffer(ctx, sizeof(gpu::Counters), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    readback = &R.buffer(ctx, pixels * 16, VK_BUFFER_USAGE_TRANSFER_DST_BIT, true);
    const Index3 cells0 = streamer->skipCells(0);
    skipHost = &R.buffer(ctx, VkDeviceSize(cells0[0] * cells0[1] * cells0[2]), VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
}

void VolumeRenderer::Impl::clearAndUploadPages() {
    std::memcpy(pageHost->mapped, streamer->pages().data(), streamer->pages().size() * 4);
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        const VkClearColorValue zero{};
        const VkImageSubresourceRange all{VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
        // The atlases are not cleared: no texel of a slot is sampled before an upload fills
        // the slot, aprons included (the page table says which slots hold bricks), and
        // clearing would touch the whole atlas, sized for every level's visible bricks, where a
        // view fills a part (first writes to fresh memory are slow on lavapipe: 0.6 s for the
        // 197 MB atlas of a 512x512x169 CT). The skip map starts at 0: nothing skipped.
        for (GpuImage* img : {atlas, gradAtlas, skipImage})
            transition(cmd, img->image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_GENERAL);
        vkCmdClearColorImage(cmd, skipImage->image, VK_IMAGE_LAYOUT_GENERAL, &zero, 1, &all);
        transition(cmd, output->image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_GENERAL);
        const VkBufferCopy pc{0, 0, VkDeviceSize(streamer->pageCount()) * 4};
        vkCmdCopyBuffer(cmd, pageHost->buffer, pageTable->buffer, 1, &pc);
        memoryBarrier(cmd);
    });
}

void VolumeRenderer::Impl::initParams() {
    const stream::SlotFormat& slot = streamer->slot();
    const Index3 grid = streamer->shape().grid, e = streamer->shape().extent(slot);
    auto* p = static_cast<gpu::RenderParams*>(params->mapped);
    std::memset(p, 0, sizeof *p);
    p->slots = {int32_t(grid[0]), int32_t(grid[1]), int32_t(grid[2]), slot.edge};
    p->atlasScale = v4(1.0 / double(e[0]), 1.0 / double(e[1]), 1.0 / double(e[2]), slot.apron);
    p->background = v4(s.background[0], s.background[1], s.background[2], s.background[3]);
    int directions = 0;
    if (s.gradient == GradientMode::Spherical) {
        if (s.sphereSamples > int(gpu::MAX_SPHERE_SAMPLES))
            fail(ErrorCategory::Usage, "the spherical estimator takes at most ",
                 gpu::MAX_SPHERE_SAMPLES, " samples on the GPU (asked for ", s.sphereSamples, ")");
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

void VolumeRenderer::Impl::createPipeline() {
    createSamplers();
    createLayouts();
    createComputePipeline();
    allocateDescriptorSet();
    writeDescriptors();
    VkQueryPoolCreateInfo qpi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
    qpi.queryType = VK_QUERY_TYPE_TIMESTAMP;
    qpi.queryCount = 2;
    check(vkCreateQueryPool(ctx.device(), &qpi, nullptr, &R.queries), "query pool");
}

void VolumeRenderer::Impl::createSamplers() {
    VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
    si.magFilter = si.minFilter = VK_FILTER_LINEAR;  // texelFetch ignores it (shader filter)
    si.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
    si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
    check(vkCreateSampler(ctx.device(), &si, nullptr, &R.sampler), "vkCreateSampler");
    si.magFilter = si.minFilter = VK_FILTER_NEAREST;
    check(vkCreateSampler(ctx.device(), &si, nullptr, &R.nearest), "vkCreateSampler");
}

void VolumeRenderer::Impl::createLayouts() {
    std::vector<VkDescriptorSetLayoutBinding> bindings;
    for (uint32_t b = 0; b < BINDINGS; ++b)
        bindings.push_back({b, DESCRIPTOR_TYPES[b], 1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr});
    VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    li.bindingCount = uint32_t(bindings.size());
    li.pBindings = bindings.data();
    check(vkCreateDescriptorSetLayout(ctx.device(), &li, nullptr, &R.setLayout), "descriptor set layout");
    VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
    pli.setLayoutCount = 1;
    pli.pSetLayouts = &R.setLayout;
    check(vkCreatePipelineLayout(ctx.device(), &pli, nullptr, &R.pipelineLayout), "pipeline layout");
}

void VolumeRenderer::Impl::createComputePipeline() {
    VkShaderModuleCreateInfo smi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    smi.codeSize = sizeof(spv_raycast);
    smi.pCode = spv_raycast;
    check(vkCreateShaderModule(ctx.device(), &smi, nullptr, &R.shader), "shader module");
    // Specialization: what the scene does not use is compiled out.
    const uint32_t spec[7] = {uint32_t(tf.kind),
                              uint32_t(s.gradient),
                              uint32_t(tf.shading.model),
                              tf.usesGradient() ? 1u : 0u,
                              filter == TextureFilter::Shader ? 1u : 0u,
                              uint32_t(m.brickSize),
                              streamer->slot().packed ? 1u : 0u};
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
}

void VolumeRenderer::Impl::allocateDescriptorSet() {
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
}

void VolumeRenderer::Impl::writeDescriptors() {
    VkDescriptorBufferInfo bParams{params->buffer, 0, VK_WHOLE_SIZE};
    const VkBufferView vPages = R.texelView(*pageTable, VK_FORMAT_R32_UINT);
    VkDescriptorBufferInfo bCounters{counters->buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorImageInfo iAtlas{R.sampler, atlas->view, VK_IMAGE_LAYOUT_GENERAL};
    VkDescriptorImageInfo iLut{R.sampler, lutImage->view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorImageInfo iTable{R.sampler, tableImage->view,
                                 VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorImageInfo iOut{VK_NULL_HANDLE, output->view, VK_IMAGE_LAYOUT_GENERAL};
    VkDescriptorImageInfo iGrad{R.sampler, gradAtlas->view, VK_IMAGE_LAYOUT_GENERAL};
    VkDescriptorBufferInfo bRays{rays->buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorBufferInfo bMarks{marks->buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorBufferInfo bStates{states->buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorImageInfo iSkip{R.nearest, skipImage->view, VK_IMAGE_LAYOUT_GENERAL};
    std::vector<VkWriteDescriptorSet> writes(BINDINGS, VkWriteDescriptorSet{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET});
    for (uint32_t b = 0; b < BINDINGS; ++b) {
        writes[b].dstSet = set;
        writes[b].dstBinding = b;
        writes[b].descriptorCount = 1;
        writes[b].descriptorType = DESCRIPTOR_TYPES[b];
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
}

void VolumeRenderer::Impl::uploadTables(const TransferFunction& transfer, bool first) {
    const BakedTransferFunction baked = transfer.bake(LUT_SIZE);
    const size_t lutBytes = LUT_BYTES;
    CHECK(lutBytes + tableBytes <= stagingBuffer->size);
    CHECK_EQ(tableBytes, baked.table.rgba.size() * sizeof(float));
    CHECK(baked.table.sizeValue == tableImage->extent.width &&
          baked.table.sizeGradient == tableImage->extent.height);
    auto* base = static_cast<uint8_t*>(stagingBuffer->mapped);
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
        vkCmdCopyBufferToImage(cmd, stagingBuffer->buffer, lutImage->image,
                               VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &l);
        VkBufferImageCopy t{};
        t.bufferOffset = lutBytes;
        t.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        t.imageExtent = {baked.table.sizeValue, baked.table.sizeGradient, 1};
        vkCmdCopyBufferToImage(cmd, stagingBuffer->buffer, tableImage->image,
                               VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &t);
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
    p->sampling = v4(s.sphereRadius, sampling.exponent, streamer->slot().encodeLo,
                     streamer->slot().encodeScale);
    p->curvatureFlat = v4(tf.curvature.flatBelow.value_or(info.gradientMagnitudeMedian()), 0, 0, 0);
    p->stream.x = int32_t(streamer->plan(level).offset);
    p->stream.w = int32_t(streamer->pageCount());
}

void VolumeRenderer::Impl::setCamera(const Camera& c, int level) {
    const store::LevelInfo& info = m.levels[size_t(level)];
    const LevelLayout& L = info.layout;
    auto* p = static_cast<gpu::RenderParams*>(params->mapped);
    const CameraRays cameraRays(c, s.width, s.height);
    const auto [f, r, u] = cameraRays.frame();  // the rays' own basis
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
    tbb::parallel_for(0, s.height, [&](int y) {
        for (int x = 0; x < s.width; ++x) {
            const Ray ray = cameraRays(x, y);
            const Vec3d o = transformPoint(w2i, ray.origin);
            const Vec3d d = transformVector(w2i, ray.direction);
            // Samples at t = (k + j) * step, k integer, t in [max(t0, 0), t1].
            const double j = s.jitter ? jitterOffset(x, y) : 0.0;
            double t0, t1;
            const SampleSpan span =
                intersectBox(o, d, lo, hi, t0, t1) ? sampleSpan(t0, t1, stepMm, j) : SampleSpan{};
            float* rr = out + 8 * (size_t(y) * size_t(s.width) + size_t(x));
            const double t = (span.first + j) * stepMm;
            for (int a = 0; a < 3; ++a) {
                rr[a] = float(o[size_t(a)] + t * d[size_t(a)]);
                rr[4 + a] = float(stepMm * d[size_t(a)]);
            }
            rr[3] = float(span.count);
            rr[7] = 0;
        }
    });
}

void VolumeRenderer::Impl::upload(std::span<const int64_t> slots,
                                  std::span<const stream::PageRun> runs, const uint32_t* pages) {
    const stream::SlotFormat& f = streamer->slot();
    const stream::AtlasShape& shape = streamer->shape();
    std::vector<VkBufferImageCopy> dRegions, gRegions;
    for (size_t i = 0; i < slots.size(); ++i) {
        const Index3 o = shape.origin(slots[i], f);
        VkBufferImageCopy r{};
        r.bufferOffset = VkDeviceSize(f.densityOffset(int64_t(i)));
        r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        r.imageOffset = {int32_t(o[0]), int32_t(o[1]), int32_t(o[2])};
        r.imageExtent = {uint32_t(f.edge), uint32_t(f.edge), uint32_t(f.edge)};
        dRegions.push_back(r);
        r.bufferOffset = VkDeviceSize(f.gradientOffset(int64_t(i), streamer->batchSlots()));
        gRegions.push_back(r);
    }
    // Changed page entries go through the host mirror, one copy region per run.
    auto* mirror = static_cast<uint32_t*>(pageHost->mapped);
    std::vector<VkBufferCopy> pageRegions;
    for (const stream::PageRun& run : runs) {
        std::memcpy(mirror + run.first, pages + run.first, size_t(run.count) * 4);
        pageRegions.push_back({VkDeviceSize(run.first) * 4, VkDeviceSize(run.first) * 4,
                               VkDeviceSize(run.count) * 4});
    }
    // One copy command with a region per brick (batched uploads are ~25x faster on lavapipe).
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        memoryBarrier(cmd);  // the previous pass has finished reading the slots
        if (!dRegions.empty() && !f.packed)
            vkCmdCopyBufferToImage(cmd, stagingBuffer->buffer, atlas->image,
                                   VK_IMAGE_LAYOUT_GENERAL, uint32_t(dRegions.size()),
                                   dRegions.data());
        if (!gRegions.empty() && f.gradient)
            vkCmdCopyBufferToImage(cmd, stagingBuffer->buffer, gradAtlas->image,
                                   VK_IMAGE_LAYOUT_GENERAL, uint32_t(gRegions.size()),
                                   gRegions.data());
        if (!pageRegions.empty())
            vkCmdCopyBuffer(cmd, pageHost->buffer, pageTable->buffer, uint32_t(pageRegions.size()),
                            pageRegions.data());
        memoryBarrier(cmd);
    });
}

void VolumeRenderer::Impl::dispatch(int level) {
    const bool newSkipMap = !streamer->skipMapCurrent(level);
    if (newSkipMap) {
        // Built in host memory and copied to the mapped buffer once: mapped memory may be
        // write-combined on a discrete GPU, slow to read back.
        const std::vector<uint8_t> cells = streamer->buildSkipMap(level);
        std::memcpy(skipHost->mapped, cells.data(), cells.size());
    }
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        if (newSkipMap) {
            const Index3 cd = streamer->skipCells(level);
            VkBufferImageCopy r{};
            r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
            r.imageExtent = {uint32_t(cd[0]), uint32_t(cd[1]), uint32_t(cd[2])};
            memoryBarrier(cmd);  // the previous pass has finished reading it
            vkCmdCopyBufferToImage(cmd, skipHost->buffer, skipImage->image, VK_IMAGE_LAYOUT_GENERAL,
                                   1, &r);
            memoryBarrier(cmd);
        }
        vkCmdResetQueryPool(cmd, R.queries, 0, 2);
        vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, R.pipeline);
        vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, R.pipelineLayout, 0, 1, &set,
                                0, nullptr);
        vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, R.queries, 0);
        vkCmdDispatch(cmd, (uint32_t(s.width) + gpu::WORKGROUP_SIZE_X - 1) / gpu::WORKGROUP_SIZE_X,
                      (uint32_t(s.height) + gpu::WORKGROUP_SIZE_Y - 1) / gpu::WORKGROUP_SIZE_Y, 1);
        vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, R.queries, 1);
        memoryBarrier(cmd);
        hostReadBarrier(cmd);  // marks and counters are read on the host next
    });
    // Only once it is on the device: a failed submit leaves it stale.
    if (newSkipMap) streamer->skipMapSent(level);
}

Image VolumeRenderer::Impl::render(const Camera& camera, RenderStats& st, bool restart,
                                   int maxPasses, bool& done) {
    const auto start = std::chrono::steady_clock::now();
    const int64_t read0 = processBytesRead();
    const stream::BrickCacheStats cache0 = streamer->cacheStats();
    if (restart || !frame.active || !(frame.camera == camera)) {
        startFrame(camera);
        // A whole frame loads what the view needs at once; progressive steps (the viewer's)
        // show each pass, so there rays ask for bricks as they reach them.
        if (maxPasses <= 0) prefetchView(frame.level, st);
    }
    const int level = frame.level;
    const stream::LevelPlan& plan = streamer->plan(level);
    st.level = level;
    st.bricks = plan.layout.brickCount();
    st.bricksConstant = plan.constant;
    st.bricksTransparent = plan.transparent;
    st.bricksVisible = plan.visible;
    st.bricksInFrustum = frame.inFrustum;
    for (int step = 0; !frame.done && (maxPasses <= 0 || step < maxPasses); ++step)
        runPass(level, st);
    Image image = readOutput();
    st.bricksRequested = int64_t(frame.requested.size());
    st.bricksLoaded = streamer->cacheStats().misses - cache0.misses;
    st.bricksResident = streamer->resident(level);
    const int64_t read1 = processBytesRead();
    st.bytesRead = read0 >= 0 && read1 >= 0 ? read1 - read0 : -1;
    st.totalMs = 1e3 * seconds(start);
    done = frame.done;
    return image;
}

void VolumeRenderer::Impl::startFrame(const Camera& camera) {
    frame = Frame{};
    frame.active = true;
    frame.camera = camera;
    frame.level =
        std::min(stream::chooseLevel(camera, s.width, s.height, geometry, s.lod) + previewLevels,
                 int(m.levels.size()) - 1);
    setLevel(frame.level);
    if (!(rays0.valid && rays0.camera == camera && rays0.level == frame.level &&
          rays0.stepMm == sampling.stepMm)) {
        setCamera(camera, frame.level);
        // Once per frame, not per step.
        rays0 = {true, camera, frame.level, sampling.stepMm,
                 stream::bricksInFrustum(camera, s.width, s.height, m, frame.level)};
    }
    frame.inFrustum = int64_t(rays0.inFrustum.size());
}

void VolumeRenderer::Impl::prefetchView(int level, RenderStats& st) {
    if (!streaming.prefetchView || streaming.maxUploadsPerPass > 0) return;
    const stream::LevelPlan& plan = streamer->plan(level);
    const std::vector<uint32_t>& pages = streamer->pages();
    std::vector<int64_t> missing;
    int64_t visible = 0;
    for (const int64_t i : rays0.inFrustum) {
        const uint32_t code = pages[size_t(plan.offset + i)];
        if (code & (gpu::PAGE_SKIP | gpu::PAGE_CONSTANT)) continue;
        ++visible;
        if ((code & gpu::PAGE_SLOT_MASK) == gpu::PAGE_NO_SLOT) missing.push_back(plan.offset + i);
    }
    if (missing.empty() || visible > streamer->shape().capacity) return;
    stream::LoadStats loaded;
    const std::vector<int64_t> left = streamer->load(level, missing, *this, loaded);
    st.bricksPrefetched += int64_t(missing.size() - left.size());
    addLoad(loaded, st);
}

void VolumeRenderer::Impl::addLoad(const stream::LoadStats& loaded, RenderStats& st) {
    st.bricksUploaded += loaded.uploaded;
    st.bricksEvicted += loaded.evicted;
    st.uploadBytes += loaded.uploadBytes;
    st.ioMs += loaded.ioMs;
    st.uploadMs += loaded.uploadMs;
}

void VolumeRenderer::Impl::runPass(int level, RenderStats& st) {
    const int pass = frame.pass++;
    if (++stamp == 0) {  // the stamp wrapped: old marks could match again
        std::memset(marks->mapped, 0, size_t(streamer->pageCount()) * 8);
        stamp = 1;
    }
    auto* p = static_cast<gpu::RenderParams*>(params->mapped);
    auto* cnt = static_cast<gpu::Counters*>(counters->mapped);
    p->stream.y = int32_t(stamp);
    p->stream.z = pass == 0 ? 1 : 0;
    std::memset(cnt, 0, sizeof *cnt);
    dispatchWithPrefetch(level);
    uint64_t ts[2] = {0, 0};
    check(vkGetQueryPoolResults(ctx.device(), R.queries, 0, 2, sizeof ts, ts, sizeof(uint64_t),
                                VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT),
          "timestamps");
    st.gpuMs += double(ts[1] - ts[0]) * ctx.properties().limits.timestampPeriod * 1e-6;
    st.samples += int64_t(cnt->counts.x) + (int64_t(cnt->counts.z) << 32);
    ++st.passes;
    const std::vector<int64_t> requested =
        streamer->takeRequests(level, static_cast<const uint32_t*>(marks->mapped), stamp);
    if (cnt->counts.y == 0) {
        frame.done = true;
        return;
    }
    // Rays that paused (their trips in the pass ran out) go on in the next pass as they are.
    if (requested.empty()) {
        if (cnt->counts.w == 0)
            fail(ErrorCategory::Internal, cnt->counts.y,
                 " rays wait for bricks but none was requested");
        frame.leftover.clear();
        return;
    }
    frame.requested.insert(requested.begin(), requested.end());
    stream::LoadStats loaded;
    frame.leftover = streamer->load(level, requested, *this, loaded);
    addLoad(loaded, st);
}

void VolumeRenderer::Impl::dispatchWithPrefetch(int level) {
    std::vector<int64_t>& leftover = frame.leftover;
    // While the GPU works, decode the bricks that did not fit last time into the host
    // cache (they are requested again by the rays waiting for them).
    streamer->trimPrefetch(leftover);
    std::exception_ptr prefetchError;  // before the task group: it outlives the task
    tbb::task_group prefetch;
    if (!leftover.empty())
        prefetch.run([&] {
            try {
                streamer->decode(level, leftover);
            } catch (...) {
                prefetchError = std::current_exception();
            }
        });
    try {
        dispatch(level);
    } catch (...) {
        prefetch.wait();
        throw;
    }
    prefetch.wait();
    if (prefetchError) std::rethrow_exception(prefetchError);
}

Image VolumeRenderer::Impl::readOutput() {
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
    if (needs(a) != needs(b) || stream::stencilApron(a, s) != stream::stencilApron(b, s))
        return false;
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
        const int preview = I.previewLevels;
        mImpl = std::make_unique<Impl>(I.ctx, I.reader, transfer, I.s, I.streaming);
        mImpl->previewLevels = preview;
        return;
    }
    I.uploadTables(tf, /*first=*/false);
    I.tf = tf;
    I.streamer->setTransferFunction(tf, I);  // new page flags and cell masks
    I.frame = Impl::Frame{};  // the next step starts a new frame
}

Image VolumeRenderer::render(const Camera& camera, RenderStats* stats) {
    RenderStats st = mImpl->setup;
    // Setting up is paid once: the first frame reports it, later ones only their own work.
    if (mImpl->framesRendered++ > 0) st.totalMs = 0, st.uploadBytes = 0;
    const double setupMs = st.totalMs;
    bool done = false;
    Image image = mImpl->render(camera, st, /*restart=*/true, /*maxPasses=*/0, done);
    st.totalMs += setupMs;
    if (stats) *stats = st;
    return image;
}

Image VolumeRenderer::renderStep(const Camera& camera, int maxPasses, bool& done,
                                 RenderStats* stats) {
    RenderStats st = mImpl->setup;
    if (mImpl->framesRendered++ > 0) st.totalMs = 0, st.uploadBytes = 0;
    const double setupMs = st.totalMs;
    Image image = mImpl->render(camera, st, /*restart=*/false, std::max(maxPasses, 1), done);
    st.totalMs += setupMs;
    if (stats) *stats = st;
    return image;
}

Image renderVulkan(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings, RenderStats* stats,
                   const StreamingOptions& streaming) {
    VolumeRenderer renderer(context, store, tf, settings, streaming);
    return renderer.render(settings.camera, stats);
}

}  // namespace volcast::vk
