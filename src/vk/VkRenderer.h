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
#include "render/Renderer.h"
#include "store/StoreReader.h"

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
    /// Before a frame's first pass, when every brick the view may sample (in the frustum and
    /// visible under the TF) fits the atlas, load the missing ones in one parallel batch: the
    /// frame then takes one pass instead of one per brick along the longest ray. Off (and
    /// whenever they do not fit, or maxUploadsPerPass is set), bricks load only as rays ask for
    /// them, so none that rays never reach is read. The image does not change.
    bool prefetchView = true;
};

/// A prepared scene: pages planned for every level, atlas and pipeline built once; then any
/// number of frames from different cameras (each frame picks its level, see stream/Lod.h).
/// Bricks stay resident across frames, evicted least recently used first.
class VolumeRenderer : public Renderer {
public:
    VolumeRenderer(Context& context, store::StoreReader& store, const TransferFunction& tf,
                   const RenderSettings& settings, const StreamingOptions& streaming = {});
    ~VolumeRenderer();
    VolumeRenderer(const VolumeRenderer&) = delete;
    VolumeRenderer& operator=(const VolumeRenderer&) = delete;

    /// One whole frame: passes until no ray waits (the exact image).
    Image render(const Camera& camera, RenderStats* stats = nullptr) override;

    /// Progressive display: at most @p maxPasses passes (at least one) of the frame for
    /// @p camera, resuming the current frame when the camera is unchanged and starting a new
    /// one otherwise. The image shows rays that still wait for bricks as their composite so
    /// far over the background; @p done turns true when no ray waits, and the image is then
    /// the one render() gives. @p stats covers this call only.
    Image renderStep(const Camera& camera, int maxPasses, bool& done, RenderStats* stats = nullptr);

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
                   const RenderSettings& settings, RenderStats* stats = nullptr,
                   const StreamingOptions& streaming = {});

}  // namespace volcast::vk
