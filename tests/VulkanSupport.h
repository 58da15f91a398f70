#pragma once
/// The one Vulkan context of the test binary (lavapipe in CI), shared by every GPU suite.

#include "vk/VkContext.h"

namespace volcast::test {

/// One Vulkan context for the whole binary, with validation on when the layer is installed;
/// every GPU test checks that no validation error was reported.
inline vk::Context& vulkanContext() {
    // Under ASan, vk::Context keeps lavapipe mapped so that LeakSanitizer can follow the
    // driver's pointers (see VkContext.cpp).
    static vk::Context c(vk::DeviceChoice{}, /*validation=*/true);
    return c;
}

}  // namespace volcast::test
