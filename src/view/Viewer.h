#pragma once
/// @file Viewer.h
/// `volcast view`: the interactive viewer. A GLFW window with a Vulkan swapchain
/// shows the same ray caster as `volcast render` (vk::VolumeRenderer, no second renderer),
/// progressively: each displayed frame runs a few passes (renderStep), so a moving camera
/// shows what is resident while the requested bricks stream in (one pyramid level coarser
/// while it moves: 8x fewer bricks), and a still camera converges to the exact image
/// `volcast render` gives. A Dear ImGui panel docked right of the image (view/ControlPanel.h)
/// shows the status (level, bricks resident and requested, atlas fill, frame time) and edits
/// the transfer function; the window opens as wide as the image plus the panel, and hiding the
/// panel gives its column to the image.
///
/// Display path (view/Display.h): the renderer's image (linear, premultiplied, over the
/// background) is encoded to 8-bit sRGB on the host and copied into the swapchain image, under
/// the overlay. On lavapipe that is the cheap part; on a discrete GPU it is a round trip through
/// host memory (a device-side blit would save it; docs/viewer.md).
///
/// Mouse and keys (ParaView / 3D Slicer conventions, view/CameraControl.h): left drag orbits
/// about the focal point, shift + left or middle drag pans, right drag or the wheel zooms; r
/// resets; x, y, z (shift: the opposite side) look along an axis; h hides the panel; s writes a
/// screenshot; q or Esc quits.
///
/// Scripted runs (tests, demos; view/Script.h): --script FILE.json is a list of actions done in
/// order at frame boundaries:
///   {"actions": [{"camera": {...camera JSON...}}, {"tf": "tf.json"}, {"resize": [w, h]},
///                {"orbit": [dAzimuthDeg, dElevationDeg]}, {"frames": n}, {"iconify": true},
///                {"restore": true}, {"waitConverged": true}, {"screenshot": "out.png"},
///                {"saveTf": "f.json"}, {"saveCamera": "c.json"}, {"windowShot": "w.png"},
///                {"panel": false}, {"preview": levels (-1: auto)}, {"quit": true}]}
/// "resize" sets the image's size (the window adds the panel's column while it shows). A
/// screenshot is the renderer's image (no overlay), written like `volcast render` writes it; a
/// window shot is what the window shows (panel included), read back from the swapchain.

#include "classify/TransferFunction.h"
#include "render/RenderSettings.h"
#include "vk/VkRenderer.h"

#include <filesystem>
#include <optional>
#include <string>

namespace volcast::view {

struct ViewerOptions {
    std::filesystem::path store;
    TransferFunction tf;
    RenderSettings settings;  ///< the initial camera and image size (width, height)
    vk::StreamingOptions streaming;
    std::string device;
    bool validation = false;
    std::optional<std::filesystem::path> script;
    std::filesystem::path screenshotDir = ".";
    int passesPerFrame = 2;  ///< renderStep passes per displayed frame
};

/// Runs the viewer until the window closes or the script quits. Throws Error on a failure
/// (no display, no presentable device, a bad script action naming the action).
/// Returns the number of Vulkan validation errors seen (0 when all is well).
int runViewer(const ViewerOptions& options);

}  // namespace volcast::view
