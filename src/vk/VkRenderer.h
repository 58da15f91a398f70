#pragma once
/// @file VkRenderer.h
/// The Vulkan compute ray caster over a brick atlas and a page table (shaders/raycast.comp).
/// There is one path: even when the whole volume fits, bricks go through the atlas and page
/// table. Bricks that are constant (background only, with their neighbours) or invisible under
/// the transfer function (with their neighbours) are never read from the store or uploaded.

#include "classify/TransferFunction.h"
#include "render/Image.h"
#include "render/RenderSettings.h"
#include "volume/StoreReader.h"

#include <memory>
#include <string>

namespace volcast::vk {

class Context;

struct GpuStats {
    std::string device;
    int64_t samples = 0;            ///< samples classified on the GPU
    int64_t bricks = 0;             ///< bricks of level 0
    int64_t bricksResident = 0;     ///< uploaded to the atlas
    int64_t bricksConstant = 0;     ///< background only: never read or uploaded
    int64_t bricksTransparent = 0;  ///< invisible under the TF: never sampled
    int64_t bricksRead = 0;         ///< read from the store (resident bricks and their aprons)
    int64_t uploadBytes = 0;
    double uploadMs = 0, gpuMs = 0, totalMs = 0;
};

/// A prepared scene: residency decided, bricks and tables uploaded, pipeline built (once);
/// then any number of frames from different cameras (the settings' image size, estimator, TF
/// and step stay fixed).
class VolumeRenderer {
public:
    VolumeRenderer(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings);
    ~VolumeRenderer();
    VolumeRenderer(const VolumeRenderer&) = delete;
    VolumeRenderer& operator=(const VolumeRenderer&) = delete;

    /// One frame. @p stats: the first frame includes the set-up (uploads); later ones only
    /// their own time.
    Image render(const Camera& camera, GpuStats* stats = nullptr);

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

/// Renders @p store's level 0 with @p tf and @p settings on @p context's device (one frame).
Image renderVulkan(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings, GpuStats* stats = nullptr);

}  // namespace volcast::vk
