#include "view/Display.h"

#include "core/Error.h"
#include "core/Log.h"
#include "render/Image.h"

#define GLFW_INCLUDE_VULKAN
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_vulkan.h>
#include <imgui.h>

#include <algorithm>
#include <vector>

namespace volcast::view {
namespace {

void checkImGui(VkResult r) {
    vk::check(r, "ImGui Vulkan backend");
}

/// GLFW for the lifetime of the viewer; errors become exceptions with GLFW's description.
struct Glfw {
    Glfw() {
        glfwSetErrorCallback(
            [](int code, const char* what) { logWarning(str("GLFW error ", code, ": ", what)); });
        if (!glfwInit())
            fail(ErrorCategory::Usage,
                 "volcast view: no display (set DISPLAY, or run under xvfb-run for a virtual one)");
        if (!glfwVulkanSupported()) {
            glfwTerminate();
            fail(ErrorCategory::Vulkan, "volcast view: GLFW finds no Vulkan loader for windows");
        }
    }
    ~Glfw() { glfwTerminate(); }
};

/// The swapchain with what draws into it: a render pass for the overlay (loads the copied
/// image) and one framebuffer per image.
struct Swapchain {
    VkDevice device = VK_NULL_HANDLE;
    VkSwapchainKHR swapchain = VK_NULL_HANDLE;
    VkFormat format = VK_FORMAT_UNDEFINED;
    VkExtent2D extent{};
    uint32_t minImages = 2;
    bool readable = false;
    std::vector<VkImage> images;
    std::vector<VkImageView> views;
    std::vector<VkFramebuffer> framebuffers;
    VkRenderPass renderPass = VK_NULL_HANDLE;

    void create(const vk::Context& c, int width, int height) {
        device = c.device();
        VkSurfaceCapabilitiesKHR caps;
        vk::check(vkGetPhysicalDeviceSurfaceCapabilitiesKHR(c.physicalDevice(), c.surface(), &caps),
                  "surface capabilities");
        if (!(caps.supportedUsageFlags & VK_IMAGE_USAGE_TRANSFER_DST_BIT))
            fail(ErrorCategory::Vulkan, c.deviceName(),
                 ": the window's images cannot be copied into");
        const VkSurfaceFormatKHR chosen = chooseFormat(c);
        format = chosen.format;
        extent = caps.currentExtent.width != UINT32_MAX
                     ? caps.currentExtent
                     : VkExtent2D{std::clamp(uint32_t(width), caps.minImageExtent.width,
                                             caps.maxImageExtent.width),
                                  std::clamp(uint32_t(height), caps.minImageExtent.height,
                                             caps.maxImageExtent.height)};
        minImages = std::max(2u, caps.minImageCount);
        createSwapchain(c, caps, chosen);
        createRenderPass();
        createFramebuffers();
    }

    /// UNORM: the viewer writes sRGB-encoded bytes itself, and ImGui's colours are sRGB already.
    static VkSurfaceFormatKHR chooseFormat(const vk::Context& c) {
        uint32_t n = 0;
        vkGetPhysicalDeviceSurfaceFormatsKHR(c.physicalDevice(), c.surface(), &n, nullptr);
        std::vector<VkSurfaceFormatKHR> formats(n);
        vkGetPhysicalDeviceSurfaceFormatsKHR(c.physicalDevice(), c.surface(), &n, formats.data());
        for (const auto& f : formats)
            if (f.format == VK_FORMAT_B8G8R8A8_UNORM || f.format == VK_FORMAT_R8G8B8A8_UNORM)
                return f;
        fail(ErrorCategory::Vulkan, c.deviceName(), ": no 8-bit UNORM window format");
    }

    void createSwapchain(const vk::Context& c, const VkSurfaceCapabilitiesKHR& caps,
                         VkSurfaceFormatKHR chosen) {
        uint32_t count = caps.minImageCount + 1;
        if (caps.maxImageCount > 0) count = std::min(count, caps.maxImageCount);
        VkSwapchainCreateInfoKHR info{VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR};
        info.surface = c.surface();
        info.minImageCount = count;
        info.imageFormat = chosen.format;
        info.imageColorSpace = chosen.colorSpace;
        info.imageExtent = extent;
        info.imageArrayLayers = 1;
        info.imageUsage = VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT;
        // Window shots (what is on screen, overlay included) read the image back.
        readable = (caps.supportedUsageFlags & VK_IMAGE_USAGE_TRANSFER_SRC_BIT) != 0;
        if (readable) info.imageUsage |= VK_IMAGE_USAGE_TRANSFER_SRC_BIT;
        info.imageSharingMode = VK_SHARING_MODE_EXCLUSIVE;
        info.preTransform = caps.currentTransform;
        info.compositeAlpha = VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR;
        info.presentMode = VK_PRESENT_MODE_FIFO_KHR;  // always supported
        info.clipped = VK_TRUE;
        vk::check(vkCreateSwapchainKHR(device, &info, nullptr, &swapchain), "vkCreateSwapchainKHR");
        uint32_t n = 0;
        vkGetSwapchainImagesKHR(device, swapchain, &n, nullptr);
        images.resize(n);
        vkGetSwapchainImagesKHR(device, swapchain, &n, images.data());
    }

    void createRenderPass() {
        VkAttachmentDescription colour{};
        colour.format = format;
        colour.samples = VK_SAMPLE_COUNT_1_BIT;
        colour.loadOp = VK_ATTACHMENT_LOAD_OP_LOAD;  // the volume image copied in first
        colour.storeOp = VK_ATTACHMENT_STORE_OP_STORE;
        colour.stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE;
        colour.stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE;
        colour.initialLayout = VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL;
        colour.finalLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
        VkAttachmentReference ref{0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
        VkSubpassDescription subpass{};
        subpass.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
        subpass.colorAttachmentCount = 1;
        subpass.pColorAttachments = &ref;
        VkRenderPassCreateInfo rp{VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO};
        rp.attachmentCount = 1;
        rp.pAttachments = &colour;
        rp.subpassCount = 1;
        rp.pSubpasses = &subpass;
        vk::check(vkCreateRenderPass(device, &rp, nullptr, &renderPass), "vkCreateRenderPass");
    }

    void createFramebuffers() {
        for (VkImage image : images) {
            VkImageViewCreateInfo v{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
            v.image = image;
            v.viewType = VK_IMAGE_VIEW_TYPE_2D;
            v.format = format;
            v.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
            VkImageView view;
            vk::check(vkCreateImageView(device, &v, nullptr, &view), "vkCreateImageView");
            views.push_back(view);
            VkFramebufferCreateInfo f{VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO};
            f.renderPass = renderPass;
            f.attachmentCount = 1;
            f.pAttachments = &view;
            f.width = extent.width;
            f.height = extent.height;
            f.layers = 1;
            VkFramebuffer fb;
            vk::check(vkCreateFramebuffer(device, &f, nullptr, &fb), "vkCreateFramebuffer");
            framebuffers.push_back(fb);
        }
    }

    void destroy() {
        if (!device) return;
        for (VkFramebuffer f : framebuffers) vkDestroyFramebuffer(device, f, nullptr);
        for (VkImageView v : views) vkDestroyImageView(device, v, nullptr);
        framebuffers.clear(), views.clear(), images.clear();
        if (renderPass) vkDestroyRenderPass(device, renderPass, nullptr);
        if (swapchain) vkDestroySwapchainKHR(device, swapchain, nullptr);
        renderPass = VK_NULL_HANDLE, swapchain = VK_NULL_HANDLE;
    }
};

/// The window itself, destroyed before GLFW terminates.
struct Window {
    GLFWwindow* handle = nullptr;
    Window(const std::string& title, int width, int height) {
        glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);
        handle = glfwCreateWindow(width, height, title.c_str(), nullptr, nullptr);
        if (!handle) fail(ErrorCategory::Vulkan, "volcast view: cannot open a window");
    }
    ~Window() { glfwDestroyWindow(handle); }
};

vk::Presentation presentationFor(GLFWwindow* window) {
    vk::Presentation p;
    uint32_t count = 0;
    const char** extensions = glfwGetRequiredInstanceExtensions(&count);
    p.instanceExtensions.assign(extensions, extensions + count);
    p.createSurface = [window](VkInstance instance) {
        VkSurfaceKHR surface = VK_NULL_HANDLE;
        vk::check(glfwCreateWindowSurface(instance, window, nullptr, &surface),
                  "glfwCreateWindowSurface");
        return surface;
    };
    return p;
}

/// What one frame in flight needs: the viewer keeps one (the renderer waits for its own passes).
struct FrameSync {
    VkDevice device = VK_NULL_HANDLE;
    VkCommandPool pool = VK_NULL_HANDLE;
    VkCommandBuffer cmd = VK_NULL_HANDLE;
    VkSemaphore acquired = VK_NULL_HANDLE, drawn = VK_NULL_HANDLE;
    VkFence fence = VK_NULL_HANDLE;
    VkDescriptorPool imguiPool = VK_NULL_HANDLE;

    explicit FrameSync(const vk::Context& ctx) : device(ctx.device()) {
        VkCommandPoolCreateInfo poolInfo{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
        poolInfo.queueFamilyIndex = ctx.queueFamily();
        poolInfo.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
        vk::check(vkCreateCommandPool(device, &poolInfo, nullptr, &pool), "vkCreateCommandPool");
        VkCommandBufferAllocateInfo alloc{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
        alloc.commandPool = pool;
        alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
        alloc.commandBufferCount = 1;
        vk::check(vkAllocateCommandBuffers(device, &alloc, &cmd), "vkAllocateCommandBuffers");
        VkSemaphoreCreateInfo semInfo{VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
        vk::check(vkCreateSemaphore(device, &semInfo, nullptr, &acquired), "vkCreateSemaphore");
        vk::check(vkCreateSemaphore(device, &semInfo, nullptr, &drawn), "vkCreateSemaphore");
        VkFenceCreateInfo fenceInfo{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
        vk::check(vkCreateFence(device, &fenceInfo, nullptr, &fence), "vkCreateFence");
        VkDescriptorPoolSize sizes[] = {{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 16}};
        VkDescriptorPoolCreateInfo dp{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
        dp.flags = VK_DESCRIPTOR_POOL_CREATE_FREE_DESCRIPTOR_SET_BIT;
        dp.maxSets = 16;
        dp.poolSizeCount = 1;
        dp.pPoolSizes = sizes;
        vk::check(vkCreateDescriptorPool(device, &dp, nullptr, &imguiPool),
                  "vkCreateDescriptorPool");
    }
    ~FrameSync() {
        vkDeviceWaitIdle(device);
        vkDestroyDescriptorPool(device, imguiPool, nullptr);
        vkDestroyFence(device, fence, nullptr);
        vkDestroySemaphore(device, drawn, nullptr);
        vkDestroySemaphore(device, acquired, nullptr);
        vkDestroyCommandPool(device, pool, nullptr);
    }
    FrameSync(const FrameSync&) = delete;
    FrameSync& operator=(const FrameSync&) = delete;
};

/// One layout transition of a whole colour image.
void transition(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to,
                VkAccessFlags srcAccess, VkAccessFlags dstAccess, VkPipelineStageFlags srcStage,
                VkPipelineStageFlags dstStage) {
    VkImageMemoryBarrier b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
    b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    b.image = image;
    b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    b.oldLayout = from;
    b.newLayout = to;
    b.srcAccessMask = srcAccess;
    b.dstAccessMask = dstAccess;
    vkCmdPipelineBarrier(cmd, srcStage, dstStage, 0, 0, nullptr, 0, nullptr, 1, &b);
}

/// Window bytes back to linear RGBA (exact for 8-bit sRGB codes).
Image decode(const uint8_t* in, VkFormat format, VkExtent2D extent) {
    Image image;
    image.width = int(extent.width), image.height = int(extent.height);
    image.rgba.resize(size_t(image.width) * size_t(image.height) * 4);
    const bool bgr = format == VK_FORMAT_B8G8R8A8_UNORM;
    auto linear = [](uint8_t v) { return srgbToLinear(float(v) / 255.0f); };
    const size_t n = size_t(image.width) * size_t(image.height);
    for (size_t p = 0; p < n; ++p) {
        float* c = image.rgba.data() + 4 * p;
        c[0] = linear(in[4 * p + (bgr ? 2 : 0)]);
        c[1] = linear(in[4 * p + 1]);
        c[2] = linear(in[4 * p + (bgr ? 0 : 2)]);
        c[3] = 1;
    }
    return image;
}

}  // namespace

struct Display::Impl {
    // Declaration order is destruction order reversed: GLFW outlives the window, the window the
    // context, the context everything drawn with it.
    Glfw glfw;
    Window window;
    vk::Presentation presentation;
    vk::Context ctx;
    FrameSync sync;
    Swapchain swap;
    bool outOfDate = false;

    Impl(const std::string& title, int width, int height, const vk::DeviceChoice& device,
         bool validation)
        : window(title, width, height),
          presentation(presentationFor(window.handle)),
          ctx(device, validation, &presentation),
          sync(ctx) {
        int fbw = 0, fbh = 0;
        glfwGetFramebufferSize(window.handle, &fbw, &fbh);
        swap.create(ctx, fbw, fbh);
        initImGui();
    }
    ~Impl() {
        vkDeviceWaitIdle(ctx.device());
        ImGui_ImplVulkan_Shutdown();
        ImGui_ImplGlfw_Shutdown();
        ImGui::DestroyContext();
        swap.destroy();
    }

    void initImGui() {
        IMGUI_CHECKVERSION();
        ImGui::CreateContext();
        ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini left in the user's folder
        ImGui_ImplGlfw_InitForVulkan(window.handle, true);
        ImGui_ImplVulkan_InitInfo ii{};
        ii.Instance = ctx.instance();
        ii.PhysicalDevice = ctx.physicalDevice();
        ii.Device = ctx.device();
        ii.QueueFamily = ctx.queueFamily();
        ii.Queue = ctx.queue();
        ii.DescriptorPool = sync.imguiPool;
        ii.MinImageCount = swap.minImages;
        ii.ImageCount = uint32_t(swap.images.size());
        ii.MSAASamples = VK_SAMPLE_COUNT_1_BIT;
        ii.CheckVkResultFn = checkImGui;
        ImGui_ImplVulkan_Init(&ii, swap.renderPass);
        ctx.submitAndWait([](VkCommandBuffer c) { ImGui_ImplVulkan_CreateFontsTexture(c); });
        ImGui_ImplVulkan_DestroyFontUploadObjects();
    }

    /// Frame bytes into the image, then the overlay drawn over them in the render pass.
    void recordDraw(VkCommandBuffer cmd, const vk::Buffer& frame, uint32_t index,
                    const VkBufferImageCopy& region) {
        VkImage image = swap.images[index];
        transition(cmd, image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                   VK_ACCESS_TRANSFER_WRITE_BIT, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                   VK_PIPELINE_STAGE_TRANSFER_BIT);
        vkCmdCopyBufferToImage(cmd, frame.buffer, image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1,
                               &region);
        transition(cmd, image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                   VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL, VK_ACCESS_TRANSFER_WRITE_BIT,
                   VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                   VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT);
        VkRenderPassBeginInfo rp{VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO};
        rp.renderPass = swap.renderPass;
        rp.framebuffer = swap.framebuffers[index];
        rp.renderArea.extent = swap.extent;
        vkCmdBeginRenderPass(cmd, &rp, VK_SUBPASS_CONTENTS_INLINE);
        ImGui_ImplVulkan_RenderDrawData(ImGui::GetDrawData(), cmd);
        vkCmdEndRenderPass(cmd);
    }

    /// The presented image copied to @p readback (host-visible), back in the present layout.
    void recordReadback(VkCommandBuffer cmd, uint32_t index, const VkBufferImageCopy& region,
                        const vk::Buffer& readback) {
        VkImage image = swap.images[index];
        transition(cmd, image, VK_IMAGE_LAYOUT_PRESENT_SRC_KHR,
                   VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                   VK_ACCESS_TRANSFER_READ_BIT, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                   VK_PIPELINE_STAGE_TRANSFER_BIT);
        vkCmdCopyImageToBuffer(cmd, image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, readback.buffer, 1,
                               &region);
        transition(cmd, image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                   VK_IMAGE_LAYOUT_PRESENT_SRC_KHR, VK_ACCESS_TRANSFER_READ_BIT, 0,
                   VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT);
        VkMemoryBarrier host{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
        host.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
        host.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
        vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1,
                             &host, 0, nullptr, 0, nullptr);
    }

    /// Submits the recorded frame after the acquire, presents it and waits for it to finish.
    void submitAndPresent(uint32_t index) {
        const VkPipelineStageFlags waitStage = VK_PIPELINE_STAGE_TRANSFER_BIT;
        VkSubmitInfo submit{VK_STRUCTURE_TYPE_SUBMIT_INFO};
        submit.waitSemaphoreCount = 1;
        submit.pWaitSemaphores = &sync.acquired;
        submit.pWaitDstStageMask = &waitStage;
        submit.commandBufferCount = 1;
        submit.pCommandBuffers = &sync.cmd;
        submit.signalSemaphoreCount = 1;
        submit.pSignalSemaphores = &sync.drawn;
        vk::check(vkResetFences(ctx.device(), 1, &sync.fence), "vkResetFences");
        vk::check(vkQueueSubmit(ctx.queue(), 1, &submit, sync.fence), "vkQueueSubmit");
        VkPresentInfoKHR present{VK_STRUCTURE_TYPE_PRESENT_INFO_KHR};
        present.waitSemaphoreCount = 1;
        present.pWaitSemaphores = &sync.drawn;
        present.swapchainCount = 1;
        present.pSwapchains = &swap.swapchain;
        present.pImageIndices = &index;
        const VkResult presented = vkQueuePresentKHR(ctx.queue(), &present);
        vk::check(vkWaitForFences(ctx.device(), 1, &sync.fence, VK_TRUE, UINT64_MAX),
                  "vkWaitForFences");
        if (presented == VK_ERROR_OUT_OF_DATE_KHR || presented == VK_SUBOPTIMAL_KHR)
            outOfDate = true;
        else
            vk::check(presented, "vkQueuePresentKHR");
    }

    bool present(const vk::Buffer& frame, const std::filesystem::path& windowShot) {
        uint32_t index = 0;
        const VkResult acquire = vkAcquireNextImageKHR(ctx.device(), swap.swapchain, UINT64_MAX,
                                                       sync.acquired, VK_NULL_HANDLE, &index);
        if (acquire == VK_ERROR_OUT_OF_DATE_KHR) return !(outOfDate = true);
        if (acquire != VK_SUBOPTIMAL_KHR) vk::check(acquire, "vkAcquireNextImageKHR");
        VkCommandBuffer cmd = sync.cmd;
        vk::check(vkResetCommandBuffer(cmd, 0), "vkResetCommandBuffer");
        VkCommandBufferBeginInfo begin{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
        begin.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
        vk::check(vkBeginCommandBuffer(cmd, &begin), "vkBeginCommandBuffer");
        VkBufferImageCopy region{};
        region.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        region.imageExtent = {swap.extent.width, swap.extent.height, 1};
        recordDraw(cmd, frame, index, region);
        vk::Buffer readback;
        if (!windowShot.empty()) {
            if (!swap.readable)
                fail(ErrorCategory::Vulkan, "this device cannot read window images back");
            readback =
                vk::createBuffer(ctx, VkDeviceSize(swap.extent.width) * swap.extent.height * 4,
                                 VK_BUFFER_USAGE_TRANSFER_DST_BIT, true);
            recordReadback(cmd, index, region, readback);
        }
        vk::check(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
        submitAndPresent(index);
        if (readback.buffer) {
            const Image shot =
                decode(static_cast<const uint8_t*>(readback.mapped), swap.format, swap.extent);
            readback.destroy(ctx.device());
            writeImage(shot, windowShot, true);
            logInfo(str("window shot ", windowShot.string()));
        }
        return true;
    }
};

Display::Display(const std::string& title, int width, int height, const vk::DeviceChoice& device,
                 bool validation)
    : mImpl(std::make_unique<Impl>(title, width, height, device, validation)) {}
Display::~Display() = default;

GLFWwindow* Display::window() const {
    return mImpl->window.handle;
}
vk::Context& Display::context() {
    return mImpl->ctx;
}
VkExtent2D Display::extent() const {
    return mImpl->swap.extent;
}
VkFormat Display::format() const {
    return mImpl->swap.format;
}
bool Display::readable() const {
    return mImpl->swap.readable;
}

bool Display::hidden() const {
    int w = 0, h = 0;
    glfwGetFramebufferSize(mImpl->window.handle, &w, &h);
    return w == 0 || h == 0 || glfwGetWindowAttrib(mImpl->window.handle, GLFW_ICONIFIED);
}

bool Display::fitToWindow() {
    Impl& d = *mImpl;
    int w = 0, h = 0;
    glfwGetFramebufferSize(d.window.handle, &w, &h);
    if (!d.outOfDate && w == int(d.swap.extent.width) && h == int(d.swap.extent.height))
        return false;
    vkDeviceWaitIdle(d.ctx.device());
    d.swap.destroy();
    d.swap.create(d.ctx, w, h);
    ImGui_ImplVulkan_SetMinImageCount(d.swap.minImages);
    d.outOfDate = false;
    return true;
}

bool Display::present(const vk::Buffer& frame, const std::filesystem::path& windowShot) {
    return mImpl->present(frame, windowShot);
}

}  // namespace volcast::view
