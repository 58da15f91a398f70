#pragma once
/// @file Display.h
/// The viewer's window: GLFW, a Vulkan context that can present to it, the swapchain and the
/// Dear ImGui backends. Each frame the host-encoded image (8-bit sRGB in the swapchain's
/// channel order, one buffer the size of the window) is copied into the next swapchain image,
/// ImGui's draw data is drawn over it, and the image is presented.

#include "vk/VkContext.h"

#include <filesystem>
#include <memory>
#include <string>

struct GLFWwindow;

namespace volcast::view {

class Display {
public:
    /// Opens a window of @p width x @p height (screen coordinates) titled @p title and a Vulkan
    /// device on it. Throws Error(Usage) without a display, Error(Vulkan) without a window-capable
    /// device.
    Display(const std::string& title, int width, int height, const vk::DeviceChoice& device,
            bool validation);
    ~Display();
    Display(const Display&) = delete;
    Display& operator=(const Display&) = delete;

    GLFWwindow* window() const;
    vk::Context& context();
    /// The swapchain's size in pixels and format (B8G8R8A8 or R8G8B8A8 UNORM).
    VkExtent2D extent() const;
    VkFormat format() const;

    /// Whether the window is minimised or has no pixels (nothing to draw into).
    bool hidden() const;
    /// Recreates the swapchain when the window's size changed or the last present found it out
    /// of date. Returns true when it did (the caller resizes what it draws).
    bool fitToWindow();
    /// Copies @p frame (extent() pixels, see the file comment) to the next swapchain image,
    /// draws the ImGui frame rendered last over it and presents. With @p windowShot non-empty,
    /// also reads the presented image back and writes it there (what the window shows).
    /// Returns false when the swapchain went out of date before drawing (call fitToWindow).
    bool present(const vk::Buffer& frame, const std::filesystem::path& windowShot);
    /// Whether present can read window images back (the device supports it for this surface).
    bool readable() const;

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

}  // namespace volcast::view
