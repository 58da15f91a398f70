#pragma once
/// @file VkRenderer.h
/// The Vulkan compute ray caster over a brick atlas and a page table (shaders/raycast.comp),
/// streaming bricks out of core. There is one path: even when the whole volume fits, bricks go
/// through the atlas and page table.
///
/// Streaming is ray-guided (Hadwiger et al. 2012; Tuvok): rays march front to back, and a ray
/// that reaches a brick that is needed but not resident records a request and stops, keeping
/// its state; the host decodes the requested bricks (in parallel, through a host cache), uploads
/// them into free or least recently used slots, and dispatches again until no ray waits. The
/// image is the in-core image exactly (the same samples composited in the same order) for any
/// atlas of at least one slot. Multi-pass brick ordering was the alternative; it was not chosen
/// because rays from one camera cross bricks in different orders (no global front-to-back brick
/// order exists for perspective views inside the volume), while ray-guided requests load
/// exactly the bricks that rays reach: nothing outside the frustum, nothing behind opaque
/// material (rays terminated early never ask), nothing transparent under the TF (the page
/// table marks those from the store's brick ranges, so they are never requested).

#include "classify/TransferFunction.h"
#include "render/Image.h"
#include "render/RenderSettings.h"
#include "volume/StoreReader.h"

#include <memory>
#include <string>

namespace volcast::vk {

class Context;

/// Memory the renderer may use. 0 picks the default (printed with -v; stream/AtlasLayout.h):
/// for the atlas, half the device's largest device-local heap, at most 2 GiB (lavapipe binds
/// no larger 3D image); for the host brick cache, a quarter of physical RAM, at most 4 GiB.
struct StreamingOptions {
    int64_t gpuBudget = 0;   ///< atlas bytes (density and, when used, gradient atlas)
    int64_t hostBudget = 0;  ///< decoded bricks kept in RAM
    /// Bricks uploaded per pass at most (0: as many as the atlas takes). The viewer caps it so
    /// that no displayed frame waits for a large batch; the rest are decoded into the host
    /// cache during the next pass and uploaded after it. The image does not change.
    int64_t maxUploadsPerPass = 0;
};

/// One frame's account (the first frame includes setting up).
struct GpuStats {
    std::string device;
    std::string filter;             ///< the trilinear filter used ("shader" or "hardware")
    int level = 0;                  ///< pyramid level rendered
    int64_t samples = 0;            ///< samples classified on the GPU
    int64_t bricks = 0;             ///< bricks of the level
    int64_t bricksInFrustum = 0;    ///< bricks whose box meets the view frustum
    int64_t bricksVisible = 0;      ///< neither constant nor transparent under the TF
    int64_t bricksConstant = 0;     ///< background only: never read or uploaded
    int64_t bricksTransparent = 0;  ///< invisible under the TF: never requested
    int64_t bricksRequested = 0;    ///< distinct bricks that rays asked for
    int64_t bricksUploaded = 0;     ///< brick uploads into the atlas (a brick may come twice)
    int64_t bricksEvicted = 0;      ///< atlas slots given up for another brick
    int64_t bricksLoaded = 0;       ///< bricks decoded from the store (with apron neighbours)
    int64_t bricksResident = 0;     ///< of this level, in the atlas at the end of the frame
    int64_t bytesRead = 0;          ///< read by the process during the frame (/proc/self/io)
    int64_t uploadBytes = 0;        ///< bricks, page-table entries and tables sent to the GPU
    int passes = 0;                 ///< dispatches until no ray waited
    double ioMs = 0, uploadMs = 0, gpuMs = 0, totalMs = 0;
    int64_t atlasSlots = 0, atlasBytes = 0, gpuBudget = 0, hostBudget = 0;
};

/// A prepared scene: pages planned for every level, atlas and pipeline built once; then any
/// number of frames from different cameras (each frame picks its level, see stream/Lod.h).
/// Bricks stay resident across frames, evicted least recently used first.
class VolumeRenderer {
public:
    VolumeRenderer(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings, const StreamingOptions& streaming = {});
    ~VolumeRenderer();
    VolumeRenderer(const VolumeRenderer&) = delete;
    VolumeRenderer& operator=(const VolumeRenderer&) = delete;

    /// One whole frame: passes until no ray waits (the exact image).
    Image render(const Camera& camera, GpuStats* stats = nullptr);

    /// Progressive display: at most @p maxPasses passes (at least one) of the frame for
    /// @p camera, resuming the current frame when the camera is unchanged and starting a new
    /// one otherwise. The image shows rays that still wait for bricks as their composite so
    /// far over the background; @p done turns true when no ray waits, and the image is then
    /// the one render() gives. @p stats covers this call only.
    Image renderStep(const Camera& camera, int maxPasses, bool& done, GpuStats* stats = nullptr);

    /// Changes the transfer function between frames (an interactive editor's path). Resident
    /// bricks stay: the atlas holds voxels, not colours. Tables and page flags are redone;
    /// bricks that become transparent free their slots and newly visible ones stream in when
    /// rays ask. A TF that needs another compiled shader (kind, shading, gradient use) or a
    /// wider apron rebuilds the renderer.
    void setTransferFunction(const TransferFunction& tf);

    /// Interaction preview: frames render @p levels pyramid levels coarser than the level rule
    /// picks (clamped to the coarsest), so a moving camera streams 8x fewer bricks per level;
    /// 0 (the default) is the exact image. A change starts a new frame.
    void setPreviewLevels(int levels);

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

/// Renders @p store with @p tf and @p settings (its camera, its lod) on @p context's device.
Image renderVulkan(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings, GpuStats* stats = nullptr,
                   const StreamingOptions& streaming = {});

}  // namespace volcast::vk
