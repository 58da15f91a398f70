#include "vk/VkRenderer.h"

#include "core/Error.h"
#include "core/Log.h"
#include "render/Geometry.h"
#include "vk/VkContext.h"

#include "include/Shared.h"
#include "raycast.spv.h"

#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <limits>
#include <map>

namespace volcast::vk {
namespace {

using store::Index3;
constexpr int APRON = 1;  // trilinear needs one voxel beyond the brick; offsets look up pages
constexpr uint32_t LUT_SIZE = 4096;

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
    std::deque<vk::GpuImage> images;
    VkSampler sampler = VK_NULL_HANDLE;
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
        for (auto& b : buffers) b.destroy(device);
        for (auto& i : images) i.destroy(device);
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

/// Residency decisions for level 0 (see Shared.h's page codes).
struct PagePlan {
    std::vector<uint32_t> pages;
    std::vector<Index3> resident;  ///< in slot order
    int64_t constant = 0, transparent = 0;
};

PagePlan planPages(const store::StoreReader& reader, const TransferFunction& tf,
                   bool gradientFromStore) {
    const store::StoreManifest& m = reader.manifest();
    const store::LevelLayout& L = m.levels[0].layout;
    const auto idx = [&](int64_t x, int64_t y, int64_t z) {
        return size_t((z * L.bricks[1] + y) * L.bricks[0] + x);
    };
    const size_t n = size_t(L.brickCount());
    std::vector<store::BrickSummary> sum(n);
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x)
                sum[idx(x, y, z)] = reader.brickSummary(0, {x, y, z});
    // A sample in a brick interpolates voxels of its neighbours too (the apron): decide on the
    // union of the 3x3x3 neighbourhood's ranges.
    std::vector<bool> empty(n), skip(n);
    for (int64_t z = 0; z < L.bricks[2]; ++z)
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
                empty[idx(x, y, z)] = allEmpty;
                skip[idx(x, y, z)] = tf.transparentOver(vlo, vhi, glo, ghi, LUT_SIZE);
            }
    PagePlan plan;
    plan.pages.assign(n, gpu::PAGE_NO_SLOT);
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                const size_t i = idx(x, y, z);
                uint32_t page = gpu::PAGE_NO_SLOT;
                if (skip[i]) {
                    page |= gpu::PAGE_SKIP;
                    ++plan.transparent;
                }
                if (empty[i]) {
                    page |= gpu::PAGE_CONSTANT;
                    ++plan.constant;
                } else {
                    // Resident unless skipped with every neighbour skipped too: only then can
                    // no visible sample's gradient or curvature stencil reach into it.
                    bool needed = !skip[i];
                    for (int64_t dz = -1; dz <= 1 && !needed; ++dz)
                        for (int64_t dy = -1; dy <= 1 && !needed; ++dy)
                            for (int64_t dx = -1; dx <= 1 && !needed; ++dx) {
                                const int64_t bx = x + dx, by = y + dy, bz = z + dz;
                                if (bx < 0 || by < 0 || bz < 0 || bx >= L.bricks[0] ||
                                    by >= L.bricks[1] || bz >= L.bricks[2])
                                    continue;
                                needed = !skip[idx(bx, by, bz)];
                            }
                    if (needed) plan.resident.push_back({x, y, z});
                }
                plan.pages[i] = page;
            }
    return plan;
}

/// Copies resident bricks with their aprons (neighbour voxels, edge-clamped at the volume's
/// faces) into slot-ordered staging memory. @p comps 1 (density) or 4 (gradient + |grad|).
class BrickGatherer {
public:
    BrickGatherer(store::StoreReader& reader, bool gradient)
        : mReader(reader), mGradient(gradient), mM(reader.manifest()),
          mL(mM.levels[0].layout) {}

    int64_t bricksRead() const { return int64_t(mCache.size()); }

    void gather(const Index3& brick, float* out, int slotEdge) {
        const int B = mM.brickSize;
        const int comps = mGradient ? 4 : 1;
        for (int z = 0; z < slotEdge; ++z)
            for (int y = 0; y < slotEdge; ++y)
                for (int x = 0; x < slotEdge; ++x) {
                    const int64_t gx = std::clamp<int64_t>(brick[0] * B + x - APRON, 0, mL.dims[0] - 1);
                    const int64_t gy = std::clamp<int64_t>(brick[1] * B + y - APRON, 0, mL.dims[1] - 1);
                    const int64_t gz = std::clamp<int64_t>(brick[2] * B + z - APRON, 0, mL.dims[2] - 1);
                    const Index3 nb{gx / B, gy / B, gz / B};
                    const Entry& e = entry(nb);
                    const Index3 ext = store::brickExtent(mL, B, nb);
                    const size_t local = size_t((gx - nb[0] * B) +
                                                ext[0] * ((gy - nb[1] * B) + ext[1] * (gz - nb[2] * B)));
                    float* dst = out + comps * (size_t(x) + size_t(slotEdge) * (size_t(y) + size_t(slotEdge) * size_t(z)));
                    if (!mGradient) {
                        *dst = e.density[local];
                    } else {
                        // Stored per mm along each index axis: back to index units.
                        for (int a = 0; a < 3; ++a)
                            dst[a] = float(double(e.gradient[3 * local + size_t(a)]) * mM.spacingMm[size_t(a)]);
                        dst[3] = e.gradientMagnitude[local];
                    }
                }
    }

private:
    struct Entry {
        std::vector<float> density, gradient, gradientMagnitude;
    };
    const Entry& entry(const Index3& b) {
        auto it = mCache.find(b);
        if (it != mCache.end()) return it->second;
        Entry e;
        if (mGradient) {
            mReader.readBrick(0, store::Channel::Gradient, b, e.gradient);
            mReader.readBrick(0, store::Channel::GradientMagnitude, b, e.gradientMagnitude);
        } else {
            mReader.readBrick(0, store::Channel::Density, b, e.density);
        }
        return mCache.emplace(b, std::move(e)).first->second;
    }

    store::StoreReader& mReader;
    bool mGradient;
    const store::StoreManifest& mM;
    const store::LevelLayout& mL;
    std::map<Index3, Entry> mCache;
};

/// Atlas slots per axis for @p count slots of @p edge texels within the device's 3D limit.
Index3 atlasSlots(int64_t count, int edge, uint32_t maxDim) {
    const int64_t perAxis = std::max<int64_t>(1, maxDim / uint32_t(edge));
    const int64_t sx = std::min<int64_t>(perAxis, std::max<int64_t>(1, int64_t(std::ceil(std::cbrt(double(count))))));
    const int64_t sy = std::min<int64_t>(perAxis, std::max<int64_t>(1, (count + sx - 1) / sx));
    const int64_t sz = std::max<int64_t>(1, (count + sx * sy - 1) / (sx * sy));
    if (sz > perAxis)
        fail(ErrorCategory::Usage, count, " resident bricks do not fit in one atlas of ", maxDim,
             "^3 texels (out-of-core streaming is the next step)");
    return {sx, sy, sz};
}

}  // namespace

struct VolumeRenderer::Impl {
    Context& ctx;
    store::StoreReader& reader;
    const TransferFunction tf;
    const RenderSettings s;
    Resources R;
    GpuStats prepared;  ///< what setting up cost (bricks, uploads)
    Buffer* params = nullptr;
    Buffer* rays = nullptr;
    Buffer* counters = nullptr;
    Buffer* readback = nullptr;
    vk::GpuImage* output = nullptr;
    VkDescriptorSet set = VK_NULL_HANDLE;
    int framesRendered = 0;

    Impl(Context& context, store::StoreReader& store, const TransferFunction& transfer,
         const RenderSettings& settings);
    void setCamera(const Camera& c);
    Image render(GpuStats* stats);
};

VolumeRenderer::Impl::Impl(Context& context, store::StoreReader& store,
                           const TransferFunction& transfer, const RenderSettings& settings)
    : ctx(context), reader(store), tf(transfer), s(settings), R(context.device()) {
    const auto start = std::chrono::steady_clock::now();
    const store::StoreManifest& m = reader.manifest();
    const store::LevelLayout& L = m.levels[0].layout;
    const bool needGradient = tf.usesGradientMagnitude() || tf.usesShading() || tf.usesCurvature();
    const bool precomputed = s.gradient == GradientMode::PrecomputedCd6 ||
                             s.gradient == GradientMode::PrecomputedCd27;
    const bool gradientAtlas = precomputed && needGradient;
    if (gradientAtlas) {
        const std::string want = s.gradient == GradientMode::PrecomputedCd6 ? "cd6" : "cd27";
        if (m.gradientEstimator != want || !m.hasChannel(store::Channel::Gradient))
            fail(ErrorCategory::Usage, reader.folder().string(), ": --gradient ", toString(s.gradient),
                 " needs a store converted with --gradient ", want, " --store-gradient");
    }

    // --- residency and atlas ---------------------------------------------------------------
    PagePlan plan = planPages(reader, tf, gradientAtlas);
    const int slotEdge = m.brickSize + 2 * APRON;
    const uint32_t maxDim = ctx.properties().limits.maxImageDimension3D;
    const Index3 slots = atlasSlots(std::max<int64_t>(1, int64_t(plan.resident.size())), slotEdge, maxDim);
    // Page entries hold slot coordinates (see Shared.h), in the order of slotRegions below.
    {
        const auto idx = [&](const Index3& b) {
            return size_t((b[2] * L.bricks[1] + b[1]) * L.bricks[0] + b[0]);
        };
        for (size_t i = 0; i < plan.resident.size(); ++i) {
            const uint32_t sx = uint32_t(i % size_t(slots[0]));
            const uint32_t sy = uint32_t(i / size_t(slots[0]) % size_t(slots[1]));
            const uint32_t sz = uint32_t(i / size_t(slots[0] * slots[1]));
            uint32_t& page = plan.pages[idx(plan.resident[i])];
            page = (page & ~gpu::PAGE_SLOT_MASK) | sx | (sy << gpu::PAGE_SLOT_BITS) |
                   (sz << (2 * gpu::PAGE_SLOT_BITS));
        }
    }
    const VkExtent3D atlasExtent{uint32_t(slots[0] * slotEdge), uint32_t(slots[1] * slotEdge),
                                 uint32_t(slots[2] * slotEdge)};
    const VkImageUsageFlags sampled = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT;
    vk::GpuImage& atlas = R.image(ctx, VK_IMAGE_TYPE_3D, VK_FORMAT_R32_SFLOAT, atlasExtent, sampled);
    vk::GpuImage& gradAtlas = R.image(ctx, VK_IMAGE_TYPE_3D, VK_FORMAT_R32G32B32A32_SFLOAT,
                                   gradientAtlas ? atlasExtent : VkExtent3D{1, 1, 1}, sampled);

    const auto uploadStart = std::chrono::steady_clock::now();
    const size_t slotTexels = size_t(slotEdge) * size_t(slotEdge) * size_t(slotEdge);
    const size_t densityBytes = plan.resident.size() * slotTexels * sizeof(float);
    const size_t gradientBytes = gradientAtlas ? plan.resident.size() * slotTexels * 4 * sizeof(float) : 0;
    // Tables: LUT rows and the 2D table.
    const BakedTransferFunction baked = tf.bake(LUT_SIZE);
    const size_t lutBytes = size_t(LUT_SIZE) * 3 * 4 * sizeof(float);
    const size_t tableBytes = baked.table.rgba.size() * sizeof(float);
    Buffer& staging = R.buffer(ctx, densityBytes + gradientBytes + lutBytes + tableBytes,
                               VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
    auto* base = static_cast<uint8_t*>(staging.mapped);
    BrickGatherer densities(reader, false);
    for (size_t i = 0; i < plan.resident.size(); ++i)
        densities.gather(plan.resident[i], reinterpret_cast<float*>(base) + i * slotTexels, slotEdge);
    int64_t bricksRead = densities.bricksRead();
    if (gradientAtlas) {
        BrickGatherer gradients(reader, true);
        for (size_t i = 0; i < plan.resident.size(); ++i)
            gradients.gather(plan.resident[i],
                             reinterpret_cast<float*>(base + densityBytes) + i * slotTexels * 4, slotEdge);
        bricksRead = std::max(bricksRead, gradients.bricksRead());
    }
    {
        float* lut = reinterpret_cast<float*>(base + densityBytes + gradientBytes);
        std::memcpy(lut, baked.data.rgba.data(), LUT_SIZE * 16);
        std::memcpy(lut + LUT_SIZE * 4, baked.gradient.rgba.data(), LUT_SIZE * 16);
        if (baked.curvatureMap) std::memcpy(lut + LUT_SIZE * 8, baked.curvatureMap->rgba.data(), LUT_SIZE * 16);
        else std::memset(lut + LUT_SIZE * 8, 0, LUT_SIZE * 16);
        std::memcpy(base + densityBytes + gradientBytes + lutBytes, baked.table.rgba.data(), tableBytes);
    }
    vk::GpuImage& lut = R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT, {LUT_SIZE, 3, 1}, sampled);
    vk::GpuImage& table = R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT,
                               {baked.table.sizeValue, baked.table.sizeGradient, 1}, sampled);
    vk::GpuImage& output = R.image(ctx, VK_IMAGE_TYPE_2D, VK_FORMAT_R32G32B32A32_SFLOAT,
                                {uint32_t(s.width), uint32_t(s.height), 1},
                                VK_IMAGE_USAGE_STORAGE_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT);

    // One copy command with a region per brick (batched uploads are ~25x faster on lavapipe).
    auto slotRegions = [&](VkDeviceSize offset, size_t texelBytes) {
        std::vector<VkBufferImageCopy> regions;
        for (size_t i = 0; i < plan.resident.size(); ++i) {
            VkBufferImageCopy r{};
            r.bufferOffset = offset + i * slotTexels * texelBytes;
            r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
            r.imageOffset = {int32_t((i % size_t(slots[0])) * size_t(slotEdge)),
                             int32_t((i / size_t(slots[0]) % size_t(slots[1])) * size_t(slotEdge)),
                             int32_t((i / size_t(slots[0] * slots[1])) * size_t(slotEdge))};
            r.imageExtent = {uint32_t(slotEdge), uint32_t(slotEdge), uint32_t(slotEdge)};
            regions.push_back(r);
        }
        return regions;
    };
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        for (vk::GpuImage* img : {&atlas, &gradAtlas, &lut, &table})
            transition(cmd, img->image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL);
        auto d = slotRegions(0, sizeof(float));
        if (!d.empty())
            vkCmdCopyBufferToImage(cmd, staging.buffer, atlas.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                                   uint32_t(d.size()), d.data());
        if (gradientAtlas) {
            auto g = slotRegions(densityBytes, 4 * sizeof(float));
            if (!g.empty())
                vkCmdCopyBufferToImage(cmd, staging.buffer, gradAtlas.image,
                                       VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, uint32_t(g.size()), g.data());
        }
        VkBufferImageCopy l{};
        l.bufferOffset = densityBytes + gradientBytes;
        l.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        l.imageExtent = {LUT_SIZE, 3, 1};
        vkCmdCopyBufferToImage(cmd, staging.buffer, lut.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &l);
        VkBufferImageCopy t{};
        t.bufferOffset = densityBytes + gradientBytes + lutBytes;
        t.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        t.imageExtent = {baked.table.sizeValue, baked.table.sizeGradient, 1};
        vkCmdCopyBufferToImage(cmd, staging.buffer, table.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &t);
        for (vk::GpuImage* img : {&atlas, &gradAtlas, &lut, &table})
            transition(cmd, img->image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                       VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL);
        transition(cmd, output.image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_GENERAL);
    });
    const double uploadMs = 1e3 * seconds(uploadStart);

    // --- parameters ------------------------------------------------------------------------
    Buffer& params = R.buffer(ctx, sizeof(gpu::RenderParams), VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT, true);
    Buffer& pageTable = R.buffer(ctx, plan.pages.size() * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    Buffer& counters = R.buffer(ctx, 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    const size_t pixels = size_t(s.width) * size_t(s.height);
    if (pixels * 16 > ctx.properties().limits.maxStorageBufferRange)
        fail(ErrorCategory::Usage, s.width, "x", s.height, " pixels exceed this device's storage "
             "buffer range for ray setup (", ctx.properties().limits.maxStorageBufferRange,
             " bytes)");
    Buffer& rays = R.buffer(ctx, pixels * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
    std::memcpy(pageTable.mapped, plan.pages.data(), plan.pages.size() * 4);
    std::memset(counters.mapped, 0, 16);
    {
        auto* p = static_cast<gpu::RenderParams*>(params.mapped);
        std::memset(p, 0, sizeof *p);
        const Affine w2i = inverseAffine(m.levels[0].indexToWorld);
        p->worldToIndex0 = v4(w2i[0], w2i[1], w2i[2], w2i[3]);
        p->worldToIndex1 = v4(w2i[4], w2i[5], w2i[6], w2i[7]);
        p->worldToIndex2 = v4(w2i[8], w2i[9], w2i[10], w2i[11]);
        // World gradient = (world-to-index linear part)^T * index gradient.
        p->indexToWorldT0 = v4(w2i[0], w2i[4], w2i[8], 0);
        p->indexToWorldT1 = v4(w2i[1], w2i[5], w2i[9], 0);
        p->indexToWorldT2 = v4(w2i[2], w2i[6], w2i[10], 0);
        p->dims = v4(double(L.dims[0]), double(L.dims[1]), double(L.dims[2]), s.stepVoxels);
        p->bricks = {int32_t(L.bricks[0]), int32_t(L.bricks[1]), int32_t(L.bricks[2]), m.brickSize};
        p->slots = {int32_t(slots[0]), int32_t(slots[1]), int32_t(slots[2]), slotEdge};
        p->atlasScale = v4(1.0 / atlasExtent.width, 1.0 / atlasExtent.height, 1.0 / atlasExtent.depth, APRON);
        p->background = v4(s.background[0], s.background[1], s.background[2], s.background[3]);
        p->tfDomain = v4(baked.data.domainMin, baked.data.domainMax, baked.gradient.domainMin,
                         baked.gradient.domainMax);
        p->tfParams = v4(tf.threshold, tf.wData, tf.wGradient, tf.wCurvature);
        p->table2D = v4(baked.table.valueRange[0], baked.table.valueRange[1],
                        baked.table.gradientRange[0], baked.table.gradientRange[1]);
        p->curvature = v4(tf.curvature.distance, baked.curvatureMap ? baked.curvatureMap->domainMin : 0,
                          baked.curvatureMap ? baked.curvatureMap->domainMax : 1, baked.curvatureMap ? 1 : 0);
        p->shading = v4(tf.shading.ambient, tf.shading.diffuse, tf.shading.specular, tf.shading.shininess);
        p->misc = v4(s.ertThreshold, m.background.value_or(0.0), s.gradientDistance,
                     shadingEpsilon(m.levels[0].gradientMagnitudeRange[1],
                                    std::max(std::fabs(m.valueRange[0]), std::fabs(m.valueRange[1])),
                                    std::min({m.spacingMm[0], m.spacingMm[1], m.spacingMm[2]})));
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
        p->sphereRadius = v4(s.sphereRadius, 0, 0, 0);
        p->modes = {int32_t(tf.kind), int32_t(s.gradient), int32_t(tf.shading.model), directions};
        p->image = {s.width, s.height, int32_t(LUT_SIZE), 0};
    }

    // --- pipeline ----------------------------------------------------------------------------
    VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
    si.magFilter = si.minFilter = VK_FILTER_LINEAR;  // texelFetch ignores it (shader filter)
    si.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
    si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
    check(vkCreateSampler(ctx.device(), &si, nullptr, &R.sampler), "vkCreateSampler");
    constexpr uint32_t BINDINGS = 9;
    const VkDescriptorType types[BINDINGS] = {
        VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,         VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
        VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
        VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE,
        VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,         VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
        VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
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
    const uint32_t spec[6] = {uint32_t(tf.kind), uint32_t(s.gradient), uint32_t(tf.shading.model),
                              needGradient ? 1u : 0u,
                              s.filter == TextureFilter::Shader ? 1u : 0u,
                              uint32_t(m.brickSize)};
    VkSpecializationMapEntry entries[6];
    for (uint32_t i = 0; i < 6; ++i) entries[i] = {i, i * 4, 4};
    VkSpecializationInfo spi{6, entries, sizeof spec, spec};
    VkComputePipelineCreateInfo cpi{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
    cpi.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    cpi.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
    cpi.stage.module = R.shader;
    cpi.stage.pName = "main";
    cpi.stage.pSpecializationInfo = &spi;
    cpi.layout = R.pipelineLayout;
    check(vkCreateComputePipelines(ctx.device(), VK_NULL_HANDLE, 1, &cpi, nullptr, &R.pipeline),
          "compute pipeline");

    VkDescriptorPoolSize sizes[4] = {{VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 1},
                                     {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 3},
                                     {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 4},
                                     {VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, 1}};
    VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    dpi.maxSets = 1;
    dpi.poolSizeCount = 4;
    dpi.pPoolSizes = sizes;
    check(vkCreateDescriptorPool(ctx.device(), &dpi, nullptr, &R.pool), "descriptor pool");
    VkDescriptorSetAllocateInfo dai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    dai.descriptorPool = R.pool;
    dai.descriptorSetCount = 1;
    dai.pSetLayouts = &R.setLayout;
    VkDescriptorSet set;
    check(vkAllocateDescriptorSets(ctx.device(), &dai, &set), "descriptor set");
    VkDescriptorBufferInfo bParams{params.buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorBufferInfo bPages{pageTable.buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorBufferInfo bCounters{counters.buffer, 0, VK_WHOLE_SIZE};
    VkDescriptorImageInfo iAtlas{R.sampler, atlas.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorImageInfo iLut{R.sampler, lut.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorImageInfo iTable{R.sampler, table.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorImageInfo iOut{VK_NULL_HANDLE, output.view, VK_IMAGE_LAYOUT_GENERAL};
    VkDescriptorImageInfo iGrad{R.sampler, gradAtlas.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkDescriptorBufferInfo bRays{rays.buffer, 0, VK_WHOLE_SIZE};
    std::vector<VkWriteDescriptorSet> writes(BINDINGS, VkWriteDescriptorSet{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET});
    for (uint32_t b = 0; b < BINDINGS; ++b) {
        writes[b].dstSet = set;
        writes[b].dstBinding = b;
        writes[b].descriptorCount = 1;
        writes[b].descriptorType = types[b];
    }
    writes[0].pBufferInfo = &bParams;
    writes[1].pBufferInfo = &bPages;
    writes[2].pImageInfo = &iAtlas;
    writes[3].pImageInfo = &iLut;
    writes[4].pImageInfo = &iTable;
    writes[5].pImageInfo = &iOut;
    writes[6].pBufferInfo = &bCounters;
    writes[7].pImageInfo = &iGrad;
    writes[8].pBufferInfo = &bRays;
    vkUpdateDescriptorSets(ctx.device(), BINDINGS, writes.data(), 0, nullptr);
    this->params = &params;
    this->rays = &rays;
    this->counters = &counters;
    this->output = &output;
    this->set = set;
    readback = &R.buffer(ctx, pixels * 16, VK_BUFFER_USAGE_TRANSFER_DST_BIT, true);
    VkQueryPoolCreateInfo qpi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
    qpi.queryType = VK_QUERY_TYPE_TIMESTAMP;
    qpi.queryCount = 2;
    check(vkCreateQueryPool(ctx.device(), &qpi, nullptr, &R.queries), "query pool");
    prepared.device = ctx.deviceName();
    prepared.bricks = L.brickCount();
    prepared.bricksResident = int64_t(plan.resident.size());
    prepared.bricksConstant = plan.constant;
    prepared.bricksTransparent = plan.transparent;
    prepared.bricksRead = bricksRead;
    prepared.uploadBytes = int64_t(densityBytes + gradientBytes + lutBytes + tableBytes);
    prepared.uploadMs = uploadMs;
    prepared.totalMs = 1e3 * seconds(start);
}

void VolumeRenderer::Impl::setCamera(const Camera& c) {
    const store::StoreManifest& m = reader.manifest();
    const store::LevelLayout& L = m.levels[0].layout;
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
    // Ray setup in double on the host (see BINDING_RAYS in the shader): first sample and count.
    {
        const Affine w2i = inverseAffine(m.levels[0].indexToWorld);
        const Vec3d lo{-0.5, -0.5, -0.5};
        const Vec3d hi{double(L.dims[0]) - 0.5, double(L.dims[1]) - 0.5, double(L.dims[2]) - 0.5};
        auto* out = static_cast<float*>(rays->mapped);
        tbb::parallel_for(0, s.height, [&](int y) {
            for (int x = 0; x < s.width; ++x) {
                const Ray ray = cameraRay(c, s.width, s.height, x, y);
                const Vec3d o = transformPoint(w2i, ray.origin);
                Vec3d d = transformVector(w2i, ray.direction);
                const double dl = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
                d = {d[0] / dl, d[1] / dl, d[2] / dl};
                // Samples at t = (k + j) * step, k integer, t in [max(t0, 0), t1].
                const double j = s.jitter ? jitterOffset(x, y) : 0.0;
                double t0, t1, kFirst = 0, count = 0;
                if (intersectBox(o, d, lo, hi, t0, t1) && t1 >= 0) {
                    kFirst = std::ceil(std::max(t0, 0.0) / s.stepVoxels - j);
                    count = std::max(0.0, std::floor(t1 / s.stepVoxels - j) - kFirst + 1);
                }
                float* r = out + 4 * (size_t(y) * size_t(s.width) + size_t(x));
                const double t = (kFirst + j) * s.stepVoxels;
                r[0] = float(o[0] + t * d[0]);
                r[1] = float(o[1] + t * d[1]);
                r[2] = float(o[2] + t * d[2]);
                r[3] = float(count);
            }
        });
    }
}

Image VolumeRenderer::Impl::render(GpuStats* stats) {
    const auto start = std::chrono::steady_clock::now();
    std::memset(counters->mapped, 0, 16);
    // --- dispatch and read back --------------------------------------------------------------
    const size_t outBytes = size_t(s.width) * size_t(s.height) * 16;
    ctx.submitAndWait([&](VkCommandBuffer cmd) {
        vkCmdResetQueryPool(cmd, R.queries, 0, 2);
        vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, R.pipeline);
        vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, R.pipelineLayout, 0, 1, &set, 0, nullptr);
        vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, R.queries, 0);
        vkCmdDispatch(cmd, (uint32_t(s.width) + gpu::WORKGROUP_SIZE_X - 1) / gpu::WORKGROUP_SIZE_X,
                      (uint32_t(s.height) + gpu::WORKGROUP_SIZE_Y - 1) / gpu::WORKGROUP_SIZE_Y, 1);
        vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, R.queries, 1);
        transition(cmd, output->image, VK_IMAGE_LAYOUT_GENERAL, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL);
        VkBufferImageCopy r{};
        r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        r.imageExtent = {uint32_t(s.width), uint32_t(s.height), 1};
        vkCmdCopyImageToBuffer(cmd, output->image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, readback->buffer, 1, &r);
    });
    uint64_t ts[2] = {0, 0};
    check(vkGetQueryPoolResults(ctx.device(), R.queries, 0, 2, sizeof ts, ts, sizeof(uint64_t),
                                VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT),
          "timestamps");
    Image image;
    image.width = s.width;
    image.height = s.height;
    image.rgba.resize(size_t(s.width) * size_t(s.height) * 4);
    std::memcpy(image.rgba.data(), readback->mapped, outBytes);
    if (stats) {
        *stats = prepared;
        stats->samples = int64_t(*static_cast<const uint32_t*>(counters->mapped));
        stats->gpuMs = double(ts[1] - ts[0]) * ctx.properties().limits.timestampPeriod * 1e-6;
        stats->totalMs = prepared.totalMs + 1e3 * seconds(start);
    }
    return image;
}

VolumeRenderer::VolumeRenderer(Context& context, store::StoreReader& store,
                               const TransferFunction& tf, const RenderSettings& settings)
    : mImpl(std::make_unique<Impl>(context, store, tf, settings)) {}

VolumeRenderer::~VolumeRenderer() = default;

Image VolumeRenderer::render(const Camera& camera, GpuStats* stats) {
    mImpl->setCamera(camera);
    GpuStats frame;
    Image image = mImpl->render(&frame);
    // Setting up is paid once: later frames report only their own time.
    if (mImpl->framesRendered++ > 0) frame.totalMs -= mImpl->prepared.totalMs, frame.uploadMs = 0;
    if (stats) *stats = frame;
    return image;
}

Image renderVulkan(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings, GpuStats* stats) {
    VolumeRenderer renderer(context, store, tf, settings);
    return renderer.render(settings.camera, stats);
}



}  // namespace volcast::vk
