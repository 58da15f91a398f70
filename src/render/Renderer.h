#pragma once
/// @file Renderer.h
/// What every backend offers: a renderer prepared for one store, transfer function and
/// settings renders frames from any camera, and accounts for each in one stats type. The
/// Vulkan ray caster (vk/VkRenderer.h) and the CPU reference (reference/ReferenceRenderer.h)
/// implement it; both sample rays as RenderSettings.h's contract says.

#include "render/Camera.h"
#include "render/Image.h"

#include <cstdint>
#include <string>

namespace volcast {

/// One frame's account, whichever backend rendered it (the first frame of a renderer includes
/// setting it up). Both backends fill backend, device, level, samples and totalMs; the rest
/// (streaming, budgets, io, upload and GPU times) is the Vulkan backend's, 0 for the reference.
/// What a renderer allocated through Vulkan, in bytes of its allocations. Of it, only the
/// atlases are bounded by the GPU budget; the rest follows the image size and the store's
/// brick count and is reported here.
struct RendererMemory {
    int64_t atlas = 0;        ///< density and gradient atlases (device-local)
    int64_t skipMap = 0;      ///< empty-space skip map (device-local)
    int64_t pageTable = 0;    ///< device copy of the page table
    int64_t rayStates = 0;    ///< per-pixel ray state between passes (device-local)
    int64_t output = 0;       ///< the image (device-local)
    int64_t tables = 0;       ///< TF lookup tables (device-local)
    int64_t hostVisible = 0;  ///< staging, rays, read-back, page-table mirror, marks, parameters
    int64_t deviceLocal() const {
        return atlas + skipMap + pageTable + rayStates + output + tables;
    }
};

struct RenderStats {
    std::string backend;            ///< "vulkan" or "reference"
    std::string device;             ///< the Vulkan device, or "cpu"
    std::string filter;             ///< the trilinear filter used ("shader" or "hardware")
    int level = 0;                  ///< pyramid level rendered
    int64_t samples = 0;            ///< samples classified
    int64_t bricks = 0;             ///< bricks of the level
    int64_t bricksInFrustum = 0;    ///< bricks whose box meets the view frustum
    int64_t bricksVisible = 0;      ///< neither constant nor transparent under the TF
    int64_t bricksConstant = 0;     ///< background only: never read or uploaded
    int64_t bricksTransparent = 0;  ///< invisible under the TF: never requested
    int64_t bricksRequested = 0;    ///< distinct bricks that rays asked for
    int64_t bricksPrefetched = 0;   ///< loaded for the view before its first pass
    int64_t bricksUploaded = 0;     ///< brick uploads into the atlas (a brick may come twice)
    int64_t bricksEvicted = 0;      ///< atlas slots given up for another brick
    int64_t bricksLoaded = 0;       ///< bricks decoded from the store (with apron neighbours)
    int64_t bricksResident = 0;     ///< of this level, in the atlas at the end of the frame
    int64_t bytesRead = 0;          ///< read by the process during the frame (/proc/self/io)
    int64_t uploadBytes = 0;        ///< bricks, page-table entries and tables sent to the GPU
    int passes = 0;                 ///< dispatches until no ray waited
    double ioMs = 0, uploadMs = 0, gpuMs = 0, totalMs = 0;
    int64_t atlasSlots = 0, atlasBytes = 0, gpuBudget = 0, hostBudget = 0;
    RendererMemory memory;  ///< Vulkan backend only
};

class Renderer {
public:
    virtual ~Renderer() = default;
    /// One whole frame for @p camera (the settings' image size, level rule and sampling):
    /// the exact image at its level. Throws Error naming the file on a read failure.
    virtual Image render(const Camera& camera, RenderStats* stats = nullptr) = 0;
};

}  // namespace volcast
