#pragma once
/// The one Vulkan context of the test binary (lavapipe in CI), shared by every GPU suite.

#include "vk/VkContext.h"

#include <dlfcn.h>

namespace volcast::test {

/// One Vulkan context for the whole binary, with validation on when the layer is installed;
/// every GPU test checks that no validation error was reported.
inline vk::Context& vulkanContext() {
#if defined(__SANITIZE_ADDRESS__)
    // The Vulkan loader dlcloses lavapipe when an instance is destroyed; LeakSanitizer then
    // cannot see the pointers held in the unmapped driver's data and reports what they own
    // (128 bytes) as leaked. Keeping the driver mapped (RTLD_NODELETE) removes that false
    // report; with it, the Vulkan tests leak nothing.
    static const bool keepLavapipeMapped = [] {
        dlopen("libvulkan_lvp.so", RTLD_NOW | RTLD_NODELETE);
        return true;
    }();
    (void)keepLavapipeMapped;
#endif
    static vk::Context c(vk::DeviceChoice{}, /*validation=*/true);
    return c;
}

}  // namespace volcast::test
