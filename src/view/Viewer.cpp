#include "view/Viewer.h"

#include "classify/CurveEditor.h"
#include "core/Error.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "view/Presets.h"
#include "volume/Histogram2D.h"
#include "render/Image.h"
#include "render/StoreTransferFunction.h"
#include "vk/VkContext.h"
#include "volume/StoreReader.h"

#define GLFW_INCLUDE_VULKAN
#include <GLFW/glfw3.h>
#include <imgui.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_vulkan.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <numbers>
#include <optional>

namespace fs = std::filesystem;

namespace volcast::view {
namespace {

void checkImGui(VkResult r) { vk::check(r, "ImGui Vulkan backend"); }

/// Linear values to 8-bit sRGB codes without a pow per channel (the display path runs every
/// frame): the code of v is the number of code midpoints, mapped back to linear, below it.
class SrgbEncoder {
public:
    SrgbEncoder() {
        for (int i = 0; i < 255; ++i) mEdges[size_t(i)] = srgbToLinear((float(i) + 0.5f) / 255.0f);
    }
    uint8_t operator()(float linear) const {
        return uint8_t(std::upper_bound(mEdges.begin(), mEdges.end(), linear) - mEdges.begin());
    }

private:
    std::array<float, 255> mEdges{};
};

std::string readText(const fs::path& path) {
    std::ifstream in(path);
    if (!in) fail(ErrorCategory::Io, path.string(), ": cannot read");
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void writeText(const fs::path& path, const std::string& text) {
    writeTextFile(path, text + "\n", true);
}

/// GLFW for the lifetime of the viewer; errors become exceptions with GLFW's description.
struct Glfw {
    Glfw() {
        glfwSetErrorCallback([](int code, const char* what) {
            logWarning(str("GLFW error ", code, ": ", what));
        });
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
            fail(ErrorCategory::Vulkan, c.deviceName(), ": the window's images cannot be copied into");
        uint32_t n = 0;
        vkGetPhysicalDeviceSurfaceFormatsKHR(c.physicalDevice(), c.surface(), &n, nullptr);
        std::vector<VkSurfaceFormatKHR> formats(n);
        vkGetPhysicalDeviceSurfaceFormatsKHR(c.physicalDevice(), c.surface(), &n, formats.data());
        // UNORM: we write sRGB-encoded bytes ourselves, and ImGui's colours are sRGB already.
        VkSurfaceFormatKHR chosen{};
        for (const auto& f : formats)
            if (f.format == VK_FORMAT_B8G8R8A8_UNORM || f.format == VK_FORMAT_R8G8B8A8_UNORM) {
                chosen = f;
                break;
            }
        if (chosen.format == VK_FORMAT_UNDEFINED)
            fail(ErrorCategory::Vulkan, c.deviceName(), ": no 8-bit UNORM window format");
        format = chosen.format;
        extent = caps.currentExtent.width != UINT32_MAX
                     ? caps.currentExtent
                     : VkExtent2D{std::clamp(uint32_t(width), caps.minImageExtent.width, caps.maxImageExtent.width),
                                  std::clamp(uint32_t(height), caps.minImageExtent.height, caps.maxImageExtent.height)};
        minImages = std::max(2u, caps.minImageCount);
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
        vkGetSwapchainImagesKHR(device, swapchain, &n, nullptr);
        images.resize(n);
        vkGetSwapchainImagesKHR(device, swapchain, &n, images.data());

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

/// Orbit camera state (ParaView-like): a focal point, a distance, azimuth/elevation angles.
struct Orbit {
    Vec3d focal{0, 0, 0};
    double distance = 1, azimuth = 0, elevation = 0, fovYDeg = 30;
    Camera initial;

    static Vec3d add(const Vec3d& a, const Vec3d& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
    static Vec3d scale(const Vec3d& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }

    void from(const Camera& c) {
        focal = c.target;
        const Vec3d d{c.eye[0] - c.target[0], c.eye[1] - c.target[1], c.eye[2] - c.target[2]};
        distance = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        // Angles about +z (patient head-foot): azimuth from -y (anterior), elevation up.
        elevation = std::asin(std::clamp(d[2] / distance, -1.0, 1.0)) * 180 / std::numbers::pi;
        azimuth = std::atan2(d[0], -d[1]) * 180 / std::numbers::pi;
        fovYDeg = c.fovYDeg;
    }
    Camera camera() const {
        const double a = azimuth * std::numbers::pi / 180, e = elevation * std::numbers::pi / 180;
        const Vec3d d{std::sin(a) * std::cos(e), -std::cos(a) * std::cos(e), std::sin(e)};
        Camera c;
        c.target = focal;
        c.eye = add(focal, scale(d, distance));
        // Up: +z tilted with the elevation so that it is never parallel to the view.
        c.up = {-std::sin(a) * std::sin(e), std::cos(a) * std::sin(e), std::cos(e)};
        c.fovYDeg = fovYDeg;
        return c;
    }
    /// Screen-space pan by (dx, dy) pixels of a window @p height pixels high.
    void pan(double dx, double dy, int height) {
        const Camera c = camera();
        const Vec3d f{c.target[0] - c.eye[0], c.target[1] - c.eye[1], c.target[2] - c.eye[2]};
        Vec3d r{f[1] * c.up[2] - f[2] * c.up[1], f[2] * c.up[0] - f[0] * c.up[2], f[0] * c.up[1] - f[1] * c.up[0]};
        const double rn = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
        r = scale(r, 1 / rn);
        const double mmPerPixel = 2 * distance * std::tan(fovYDeg * std::numbers::pi / 360) / height;
        focal = add(focal, add(scale(r, -dx * mmPerPixel), scale(c.up, dy * mmPerPixel)));
    }
};

/// The renderer's image as sRGB bytes in the swapchain's channel order, over black.
void encode(const Image& image, VkFormat format, uint8_t* out) {
    static const SrgbEncoder toSrgb8;
    const bool bgr = format == VK_FORMAT_B8G8R8A8_UNORM;
    const size_t n = size_t(image.width) * size_t(image.height);
    for (size_t p = 0; p < n; ++p) {
        const float* c = image.rgba.data() + 4 * p;
        out[4 * p + 0] = toSrgb8(bgr ? c[2] : c[0]);
        out[4 * p + 1] = toSrgb8(c[1]);
        out[4 * p + 2] = toSrgb8(bgr ? c[0] : c[2]);
        out[4 * p + 3] = 255;
    }
}

/// Log counts scaled to [0, 1] (histograms span orders of magnitude).
std::vector<float> logScaled(const std::vector<int64_t>& counts) {
    double peak = 1;
    for (int64_t c : counts) peak = std::max(peak, std::log1p(double(c)));
    std::vector<float> out;
    for (int64_t c : counts) out.push_back(float(std::log1p(double(c)) / peak));
    return out;
}

/// One 1D function of the transfer function: its editor (classify/CurveEditor.h, the tested
/// model) and the widget drawing it over a histogram of its variable.
struct CurvePanel {
    CurveEditor editor;
    std::vector<float> histogram;  ///< log-scaled counts over [histMin, histMax]
    double histMin = 0, histMax = 1;
    size_t selected = CurveEditor::NONE, dragging = CurveEditor::NONE;

    /// Left click adds or picks a point and drags it, right click removes one; a colour
    /// picker edits the selected point. Returns true when the function changed.
    bool draw(const char* id, float width, float height) {
        bool changed = false;
        ImGui::PushID(id);
        const ImVec2 size(width, height);
        const ImVec2 origin = ImGui::GetCursorScreenPos();
        ImGui::InvisibleButton("curve", size, ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight);
        ImDrawList* draw = ImGui::GetWindowDrawList();
        draw->AddRectFilled(origin, ImVec2(origin.x + size.x, origin.y + size.y), IM_COL32(20, 20, 20, 200));
        auto toScreen = [&](double x, double a) {
            return ImVec2(origin.x + float((x - editor.lo()) / (editor.hi() - editor.lo())) * size.x,
                          origin.y + float(1 - a) * size.y);
        };
        const double binWidth = (histMax - histMin) / double(std::max<size_t>(histogram.size(), 1));
        for (size_t i = 0; i < histogram.size(); ++i) {
            const ImVec2 top = toScreen(histMin + binWidth * double(i), histogram[i]);
            const ImVec2 bottom = toScreen(histMin + binWidth * double(i + 1), 0);
            draw->AddRectFilled(top, ImVec2(std::max(bottom.x, top.x + 1), bottom.y), IM_COL32(90, 90, 90, 255));
        }
        const auto& pts = editor.points();
        for (size_t i = 0; i + 1 < pts.size(); ++i)
            draw->AddLine(toScreen(pts[i].x, pts[i].rgba.a), toScreen(pts[i + 1].x, pts[i + 1].rgba.a),
                          IM_COL32(255, 255, 255, 255), 2);
        for (size_t i = 0; i < pts.size(); ++i) {
            const auto& c = pts[i].rgba;
            const float r = i == selected ? 7.0f : 5.0f;
            draw->AddCircleFilled(toScreen(pts[i].x, c.a), r, IM_COL32(int(c.r * 255), int(c.g * 255), int(c.b * 255), 255));
            draw->AddCircle(toScreen(pts[i].x, c.a), r, IM_COL32(255, 255, 255, 255));
        }
        const ImVec2 m = ImGui::GetIO().MousePos;
        const double mx = editor.lo() + (m.x - origin.x) / size.x * (editor.hi() - editor.lo());
        const double ma = std::clamp(1.0 - (m.y - origin.y) / size.y, 0.0, 1.0);
        if (ImGui::IsItemClicked(ImGuiMouseButton_Left)) {
            dragging = editor.pick(mx, ma, 0.03);
            if (dragging == CurveEditor::NONE) dragging = editor.insert(mx), changed = true;
            selected = dragging;
        }
        if (ImGui::IsItemClicked(ImGuiMouseButton_Right)) {
            const size_t hit = editor.pick(mx, ma, 0.03);
            if (hit != CurveEditor::NONE && editor.remove(hit))
                selected = dragging = CurveEditor::NONE, changed = true;
        }
        if (dragging != CurveEditor::NONE && ImGui::IsMouseDown(ImGuiMouseButton_Left)) {
            dragging = editor.drag(dragging, mx, ma);
            changed = true;
        } else {
            dragging = CurveEditor::NONE;
        }
        if (selected != CurveEditor::NONE && selected < pts.size()) {
            const auto& c = pts[selected].rgba;
            float rgb[3] = {float(c.r), float(c.g), float(c.b)};
            ImGui::Text("point %zu: x %.4g  opacity %.3f", selected, pts[selected].x, c.a);
            if (ImGui::ColorEdit3("colour", rgb)) {
                editor.setColour(selected, rgb[0], rgb[1], rgb[2]);
                changed = true;
            }
        }
        ImGui::PopID();
        return changed;
    }
};

/// The inverse of encode: window bytes back to linear RGBA (exact for 8-bit sRGB codes).
void decode(const uint8_t* in, VkFormat format, Image& image) {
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
}

}  // namespace

int runViewer(const ViewerOptions& o) {
    Glfw glfw;
    glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);
    GLFWwindow* window = glfwCreateWindow(o.settings.width, o.settings.height,
                                          ("volcast view - " + o.store.filename().string()).c_str(),
                                          nullptr, nullptr);
    if (!window) fail(ErrorCategory::Vulkan, "volcast view: cannot open a window");
    struct WindowGuard {
        GLFWwindow* w;
        ~WindowGuard() { glfwDestroyWindow(w); }
    } windowGuard{window};

    vk::Presentation presentation;
    uint32_t extensionCount = 0;
    const char** extensions = glfwGetRequiredInstanceExtensions(&extensionCount);
    presentation.instanceExtensions.assign(extensions, extensions + extensionCount);
    presentation.createSurface = [window](VkInstance instance) {
        VkSurfaceKHR surface = VK_NULL_HANDLE;
        vk::check(glfwCreateWindowSurface(instance, window, nullptr, &surface), "glfwCreateWindowSurface");
        return surface;
    };
    vk::Context ctx(vk::DeviceChoice{o.device}, o.validation, &presentation);
    logInfo(str("viewing on ", ctx.deviceName()));
    VkDevice device = ctx.device();

    store::StoreReader reader(o.store);
    const auto& manifest = reader.manifest();
    // Edited in the store's own units: relative domains are bound to the store on loading.
    TransferFunction tf = bindToStore(o.tf, manifest);
    RenderSettings settings = o.settings;
    Orbit orbit;
    orbit.from(settings.camera);
    orbit.initial = settings.camera;
    Camera camera = settings.camera;  // the exact camera until the user moves it

    // Per-frame objects: one frame in flight (the renderer itself waits for its passes).
    VkCommandPool pool;
    VkCommandPoolCreateInfo poolInfo{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
    poolInfo.queueFamilyIndex = ctx.queueFamily();
    poolInfo.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
    vk::check(vkCreateCommandPool(device, &poolInfo, nullptr, &pool), "vkCreateCommandPool");
    VkCommandBuffer cmd;
    VkCommandBufferAllocateInfo alloc{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
    alloc.commandPool = pool;
    alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    alloc.commandBufferCount = 1;
    vk::check(vkAllocateCommandBuffers(device, &alloc, &cmd), "vkAllocateCommandBuffers");
    VkSemaphore acquired, drawn;
    VkSemaphoreCreateInfo semInfo{VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
    vk::check(vkCreateSemaphore(device, &semInfo, nullptr, &acquired), "vkCreateSemaphore");
    vk::check(vkCreateSemaphore(device, &semInfo, nullptr, &drawn), "vkCreateSemaphore");
    VkFence fence;
    VkFenceCreateInfo fenceInfo{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    vk::check(vkCreateFence(device, &fenceInfo, nullptr, &fence), "vkCreateFence");
    VkDescriptorPool imguiPool;
    VkDescriptorPoolSize sizes[] = {{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 16}};
    VkDescriptorPoolCreateInfo dp{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    dp.flags = VK_DESCRIPTOR_POOL_CREATE_FREE_DESCRIPTOR_SET_BIT;
    dp.maxSets = 16;
    dp.poolSizeCount = 1;
    dp.pPoolSizes = sizes;
    vk::check(vkCreateDescriptorPool(device, &dp, nullptr, &imguiPool), "vkCreateDescriptorPool");

    int fbw = 0, fbh = 0;
    glfwGetFramebufferSize(window, &fbw, &fbh);
    Swapchain swap;
    swap.create(ctx, fbw, fbh);

    IMGUI_CHECKVERSION();
    ImGui::CreateContext();
    ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini left in the user's folder
    ImGui_ImplGlfw_InitForVulkan(window, true);
    ImGui_ImplVulkan_InitInfo ii{};
    ii.Instance = ctx.instance();
    ii.PhysicalDevice = ctx.physicalDevice();
    ii.Device = device;
    ii.QueueFamily = ctx.queueFamily();
    ii.Queue = ctx.queue();
    ii.DescriptorPool = imguiPool;
    ii.MinImageCount = swap.minImages;
    ii.ImageCount = uint32_t(swap.images.size());
    ii.MSAASamples = VK_SAMPLE_COUNT_1_BIT;
    ii.CheckVkResultFn = checkImGui;
    ImGui_ImplVulkan_Init(&ii, swap.renderPass);
    ctx.submitAndWait([](VkCommandBuffer c) { ImGui_ImplVulkan_CreateFontsTexture(c); });
    ImGui_ImplVulkan_DestroyFontUploadObjects();

    auto cleanup = [&] {
        vkDeviceWaitIdle(device);
        ImGui_ImplVulkan_Shutdown();
        ImGui_ImplGlfw_Shutdown();
        ImGui::DestroyContext();
        swap.destroy();
        vkDestroyDescriptorPool(device, imguiPool, nullptr);
        vkDestroyFence(device, fence, nullptr);
        vkDestroySemaphore(device, drawn, nullptr);
        vkDestroySemaphore(device, acquired, nullptr);
        vkDestroyCommandPool(device, pool, nullptr);
    };

    try {
        std::unique_ptr<vk::VolumeRenderer> renderer;
        vk::Buffer staging;
        // The camera and preview level whose converged image the staging buffer holds.
        std::optional<std::pair<Camera, int>> shown;
        auto rebuild = [&](int w, int h) {
            vkDeviceWaitIdle(device);
            shown.reset();
            settings.width = w, settings.height = h;
            renderer = std::make_unique<vk::VolumeRenderer>(ctx, reader, tf, settings, o.streaming);
            staging.destroy(device);
            staging = vk::createBuffer(ctx, VkDeviceSize(w) * VkDeviceSize(h) * 4,
                                       VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
        };
        rebuild(int(swap.extent.width), int(swap.extent.height));

        // The transfer-function panel: both 1D functions over their histograms (density from
        // the manifest; gradient magnitude and the 2D histogram from the finest level of at
        // most 4 M voxels, read once), the kind's parameters, shading and the estimator.
        int histLevel = int(manifest.levels.size()) - 1;
        while (histLevel > 0 && manifest.levels[size_t(histLevel - 1)].layout.voxelCount() <= (int64_t(1) << 22))
            --histLevel;
        const store::Histogram2D joint = store::histogram2D(reader, histLevel, 128, 64);
        std::vector<int64_t> gradientCounts(size_t(joint.binsGradient), 0);
        for (int g = 0; g < joint.binsGradient; ++g)
            for (int v = 0; v < joint.binsValue; ++v) gradientCounts[size_t(g)] += joint.at(v, g);
        const std::vector<float> jointScaled = logScaled(joint.counts);
        const double valueLo = manifest.valueRange[0],
                     valueHi = manifest.valueRange[1] > valueLo ? manifest.valueRange[1] : valueLo + 1;
        const double gradientHi = joint.gradientRange[1] > 0 ? joint.gradientRange[1] : 1;
        auto curvePanel = [](const TransferFunction1D& f, double lo, double hi, std::vector<float> histogram,
                             double histMin, double histMax) {
            return CurvePanel{CurveEditor(f, std::min(lo, f.domainMin()), std::max(hi, f.domainMax())),
                              std::move(histogram), histMin, histMax};
        };
        CurvePanel dataPanel = curvePanel(tf.data, valueLo, valueHi, logScaled(manifest.histogram.counts),
                                          manifest.histogram.min, manifest.histogram.max);
        CurvePanel gradientPanel = curvePanel(tf.gradient, 0, gradientHi, logScaled(gradientCounts),
                                              joint.gradientRange[0], joint.gradientRange[1]);
        // Eq. 7's curvature lies in [0, sqrt(3)] (sqrt(3) on flat surfaces): its map's axis.
        const TransferFunction1D identityMap({{0.0, {1, 1, 1, 0}}, {std::sqrt(3.0), {1, 1, 1, 1}}});
        CurvePanel curvaturePanel = curvePanel(tf.curvature.map.value_or(identityMap), 0, std::sqrt(3.0), {}, 0, 1);
        // A new TF from a file, a preset or the script: fresh editors over the same histograms.
        auto resetEditors = [&] {
            curvaturePanel = curvePanel(tf.curvature.map.value_or(identityMap), 0, std::sqrt(3.0), {}, 0, 1);
            dataPanel = curvePanel(tf.data, valueLo, valueHi, dataPanel.histogram, dataPanel.histMin, dataPanel.histMax);
            gradientPanel = curvePanel(tf.gradient, 0, gradientHi, gradientPanel.histogram,
                                       gradientPanel.histMin, gradientPanel.histMax);
        };
        bool settingsChanged = false;
        char tfPath[512] = "view-tf.json", cameraPath[512] = "view-camera.json";

        // The script.
        std::vector<nlohmann::json> actions;
        if (o.script) {
            const auto doc = nlohmann::json::parse(readText(*o.script), nullptr, false);
            if (doc.is_discarded() || !doc.contains("actions") || !doc["actions"].is_array())
                fail(ErrorCategory::Usage, o.script->string(), ": expected {\"actions\": [...]}");
            for (const auto& a : doc["actions"]) actions.push_back(a);
        }
        size_t nextAction = 0;
        int waitFrames = 0;
        bool waitConverged = false, quit = false, done = false, tfChanged = false, resize = false;
        int screenshots = 0;
        std::string windowShot;  // pending: read the next presented frame back
        bool showPanel = true;
        int forcedPreview = -1;  // -1: one coarser level while the user moves the camera
        auto lastMove = std::chrono::steady_clock::now() - std::chrono::seconds(1);
        RenderStats stats;
        double frameMs = 0;
        Image image;
        auto screenshot = [&](const fs::path& path) {
            writeImage(image, path, true);
            logInfo(str("screenshot ", path.string(), done ? "" : " (not converged yet)"));
        };

        double lastX = 0, lastY = 0;
        while (!quit && !glfwWindowShouldClose(window)) {
            glfwPollEvents();
            int w = 0, h = 0;
            glfwGetFramebufferSize(window, &w, &h);

            // Script actions at frame boundaries ({"frames": n}: n frames drawn before the next).
            if (waitFrames > 0) --waitFrames;
            while (nextAction < actions.size() && waitFrames == 0 && !(waitConverged && !done)) {
                waitConverged = false;
                const nlohmann::json& a = actions[nextAction++];
                const std::string what = a.dump();
                try {
                    if (a.contains("camera")) {
                        camera = parseCamera(a["camera"].dump(), "script camera");
                        orbit.from(camera);
                    } else if (a.contains("orbit")) {
                        orbit.azimuth += a["orbit"].at(0).get<double>();
                        orbit.elevation = std::clamp(orbit.elevation + a["orbit"].at(1).get<double>(), -89.0, 89.0);
                        camera = orbit.camera();
                    } else if (a.contains("tf")) {
                        tf = bindToStore(loadTransferFunction(a["tf"].get<std::string>()), manifest);
                        resetEditors();
                        tfChanged = true;
                    } else if (a.contains("resize")) {
                        glfwSetWindowSize(window, a["resize"].at(0).get<int>(), a["resize"].at(1).get<int>());
                    } else if (a.contains("iconify")) {
                        glfwIconifyWindow(window);
                    } else if (a.contains("restore")) {
                        glfwRestoreWindow(window);
                    } else if (a.contains("frames")) {
                        waitFrames = a["frames"].get<int>();
                    } else if (a.contains("waitConverged")) {
                        waitConverged = true;
                    } else if (a.contains("screenshot")) {
                        screenshot(a["screenshot"].get<std::string>());
                    } else if (a.contains("preview")) {
                        forcedPreview = a["preview"].get<int>();
                    } else if (a.contains("panel")) {
                        showPanel = a["panel"].get<bool>();
                    } else if (a.contains("windowShot")) {
                        if (!swap.readable) fail(ErrorCategory::Vulkan, "this device cannot read window images back");
                        windowShot = a["windowShot"].get<std::string>();
                        break;  // taken from this frame: later actions wait for it
                    } else if (a.contains("saveTf")) {
                        writeText(a["saveTf"].get<std::string>(), toJson(tf));
                    } else if (a.contains("saveCamera")) {
                        writeText(a["saveCamera"].get<std::string>(), toJson(camera));
                    } else if (a.contains("quit")) {
                        quit = true;
                    } else {
                        fail(ErrorCategory::Usage, "unknown action");
                    }
                } catch (const Error& e) {
                    fail(ErrorCategory::Usage, o.script->string(), ": action ", what, ": ", e.message());
                } catch (const nlohmann::json::exception& e) {
                    fail(ErrorCategory::Usage, o.script->string(), ": action ", what, ": ", e.what());
                }
            }
            if (quit) break;
            glfwGetFramebufferSize(window, &w, &h);
            if (w == 0 || h == 0 || glfwGetWindowAttrib(window, GLFW_ICONIFIED)) {
                glfwWaitEventsTimeout(0.05);  // minimised: nothing to draw into until restored
                continue;
            }

            if (w != int(swap.extent.width) || h != int(swap.extent.height) || resize) {
                vkDeviceWaitIdle(device);
                swap.destroy();
                swap.create(ctx, w, h);
                ImGui_ImplVulkan_SetMinImageCount(swap.minImages);
                rebuild(int(swap.extent.width), int(swap.extent.height));
                resize = false;
            }

            // Mouse: orbit, pan, zoom (ImGui keeps the events over its panels).
            ImGuiIO& io = ImGui::GetIO();
            double mx, my;
            glfwGetCursorPos(window, &mx, &my);
            const double dx = mx - lastX, dy = my - lastY;
            lastX = mx, lastY = my;
            bool moved = false;
            if (!io.WantCaptureMouse) {
                const bool left = glfwGetMouseButton(window, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS;
                const bool middle = glfwGetMouseButton(window, GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS;
                const bool right = glfwGetMouseButton(window, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS;
                const bool shift = glfwGetKey(window, GLFW_KEY_LEFT_SHIFT) == GLFW_PRESS ||
                                   glfwGetKey(window, GLFW_KEY_RIGHT_SHIFT) == GLFW_PRESS;
                if ((dx != 0 || dy != 0) && (left || middle || right)) {
                    if ((left && shift) || middle) orbit.pan(dx, dy, h);
                    else if (left) {
                        orbit.azimuth -= 0.4 * dx;
                        orbit.elevation = std::clamp(orbit.elevation + 0.4 * dy, -89.0, 89.0);
                    } else orbit.distance *= std::exp(0.01 * dy);
                    moved = true;
                }
                if (io.MouseWheel != 0) {
                    orbit.distance *= std::exp(-0.1 * io.MouseWheel);
                    moved = true;
                }
            }
            if (!io.WantCaptureKeyboard) {
                auto pressed = [&](int key) { return ImGui::IsKeyPressed(key, false); };
                const bool shift = io.KeyShift;
                if (pressed(GLFW_KEY_Q) || pressed(GLFW_KEY_ESCAPE)) break;
                if (pressed(GLFW_KEY_R)) orbit.from(orbit.initial), moved = true;
                if (pressed(GLFW_KEY_X)) orbit.azimuth = shift ? -90 : 90, orbit.elevation = 0, moved = true;
                if (pressed(GLFW_KEY_Y)) orbit.azimuth = shift ? 180 : 0, orbit.elevation = 0, moved = true;
                if (pressed(GLFW_KEY_Z)) orbit.azimuth = 0, orbit.elevation = shift ? -89 : 89, moved = true;
                if (pressed(GLFW_KEY_H)) showPanel = !showPanel;
                if (pressed(GLFW_KEY_S))
                    screenshot(o.screenshotDir / str("volcast-view-", screenshots++, ".png"));
            }
            if (moved) camera = orbit.camera(), lastMove = std::chrono::steady_clock::now();
            // While the camera moves, one level coarser: 8x fewer bricks to stream per frame; the
            // exact level again once it has been still for 150 ms.
            const bool interacting = std::chrono::steady_clock::now() - lastMove < std::chrono::milliseconds(150);
            if (settingsChanged) {  // the estimator is compiled into the renderer: a new one
                rebuild(int(swap.extent.width), int(swap.extent.height));
                settingsChanged = false;
                tfChanged = false;
                shown.reset();
            }
            if (tfChanged) {
                renderer->setTransferFunction(tf);
                tfChanged = false;
                shown.reset();
            }

            const int preview = forcedPreview >= 0 ? forcedPreview : interacting ? 1 : 0;
            renderer->setPreviewLevels(preview);
            // Render a few passes of the frame for this camera (progressive), unless the staging
            // buffer already holds its converged image (a still view: only the overlay redraws).
            if (!(done && shown && shown->first == camera && shown->second == preview)) {
                const auto t0 = std::chrono::steady_clock::now();
                image = renderer->renderStep(camera, o.passesPerFrame, done, &stats);
                frameMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
                encode(image, swap.format, static_cast<uint8_t*>(staging.mapped));
                if (done) shown = std::pair(camera, preview);
                else shown.reset();
            }

            // The overlay.
            ImGui_ImplVulkan_NewFrame();
            ImGui_ImplGlfw_NewFrame();
            ImGui::NewFrame();
            ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
            ImGui::SetNextWindowBgAlpha(0.6f);
            if (showPanel) {
            // Auto-sized, but never taller than the window (it scrolls instead).
            ImGui::SetNextWindowSizeConstraints(ImVec2(0, 0), ImVec2(float(w) - 16, float(h) - 16));
            ImGui::Begin("volcast (h hides)", nullptr, ImGuiWindowFlags_AlwaysAutoResize);
            ImGui::Text("level %d  bricks resident %lld  requested %lld  atlas %lld/%lld slots",
                        stats.level, (long long)stats.bricksResident, (long long)stats.bricksRequested,
                        (long long)stats.bricksResident, (long long)stats.atlasSlots);
            ImGui::Text("frame %.0f ms  passes %d  %s", frameMs, stats.passes,
                        done ? "converged" : "streaming...");
            if (ImGui::CollapsingHeader("Transfer function", ImGuiTreeNodeFlags_DefaultOpen)) {
                // At most half the window wide, so that the volume stays in view.
                const float cw = std::clamp(0.5f * float(w), 160.0f, 420.0f);
                const float ch = std::clamp(0.25f * float(h), 50.0f, 120.0f);
                ImGui::SetNextItemWidth(cw * 0.6f);
                if (ImGui::BeginCombo("preset", "choose...")) {
                    for (const Embedded& p : EMBEDDED)
                        if (ImGui::Selectable(p.name)) {
                            tf = bindToStore(parseTransferFunction(p.text, p.name), manifest);
                            resetEditors();
                            tfChanged = true;
                        }
                    ImGui::EndCombo();
                }
                ImGui::Text("type: %s", toString(tf.kind));
                const bool usesData = tf.kind != TfKind::Gradient1D && tf.kind != TfKind::Table2D;
                const bool usesGradient = tf.kind == TfKind::Gradient1D || tf.kind == TfKind::Thresholded ||
                                          tf.kind == TfKind::Weighted2D || tf.kind == TfKind::CurvatureWeighted2D;
                if (usesData) {
                    ImGui::TextDisabled("data T_d (density; left: add/drag, right: remove)");
                    if (dataPanel.draw("data", cw, ch)) tf.data = dataPanel.editor.function(), tfChanged = true;
                }
                if (usesGradient) {
                    ImGui::TextDisabled("gradient T_g (|gradient| per mm)");
                    if (gradientPanel.draw("gradient", cw, ch)) tf.gradient = gradientPanel.editor.function(), tfChanged = true;
                }
                if (tf.kind == TfKind::CurvatureWeighted2D) {
                    // Without a map eq. 8 uses k itself; ticking the box starts from that ramp.
                    bool useMap = tf.curvature.map.has_value();
                    if (ImGui::Checkbox("curvature map k' = map(k) (opacity)", &useMap)) {
                        tf.curvature.map = useMap ? std::optional(curvaturePanel.editor.function()) : std::nullopt;
                        tfChanged = true;
                    }
                    if (useMap && curvaturePanel.draw("curvature", cw, ch * 0.7f))
                        tf.curvature.map = curvaturePanel.editor.function(), tfChanged = true;
                    float dk = float(tf.curvature.distance);
                    if (ImGui::SliderFloat("curvature d (voxels)", &dk, 0.25f, 4.0f))
                        tf.curvature.distance = dk, tfChanged = true;
                }
                if (tf.kind == TfKind::Thresholded) {
                    float t = float(tf.threshold);
                    if (ImGui::SliderFloat("threshold", &t, float(valueLo), float(valueHi)))
                        tf.threshold = t, tfChanged = true;
                }
                if (tf.kind == TfKind::Weighted2D || tf.kind == TfKind::CurvatureWeighted2D) {
                    float wd = float(tf.wData), wg = float(tf.wGradient), wk = float(tf.wCurvature);
                    if (ImGui::SliderFloat("w_d", &wd, 0, 10)) tf.wData = wd, tfChanged = true;
                    if (ImGui::SliderFloat("w_g", &wg, 0, 10)) tf.wGradient = wg, tfChanged = true;
                    if (tf.kind == TfKind::CurvatureWeighted2D && ImGui::SliderFloat("w_k", &wk, 0, 10))
                        tf.wCurvature = wk, tfChanged = true;
                }
                if (tf.kind == TfKind::Weighted2D || tf.kind == TfKind::Table2D ||
                    tf.kind == TfKind::CurvatureWeighted2D) {
                    // The joint histogram (Kniss et al.): density across, |gradient| up.
                    ImGui::TextDisabled("density x |gradient| histogram (level %d)", histLevel);
                    const ImVec2 o2 = ImGui::GetCursorScreenPos();
                    ImGui::Dummy(ImVec2(cw, ch));
                    ImDrawList* draw = ImGui::GetWindowDrawList();
                    const float bw = cw / float(joint.binsValue), bh = ch / float(joint.binsGradient);
                    for (int g = 0; g < joint.binsGradient; ++g)
                        for (int v = 0; v < joint.binsValue; ++v) {
                            const int c = int(255 * jointScaled[size_t(g) * size_t(joint.binsValue) + size_t(v)]);
                            if (c == 0) continue;
                            const ImVec2 lo(o2.x + bw * float(v), o2.y + ch - bh * float(g + 1));
                            draw->AddRectFilled(lo, ImVec2(lo.x + bw, lo.y + bh), IM_COL32(c, c, c, 255));
                        }
                }
                // Opacity is per this world length along the ray (ParaView's and Slicer's scalar
                // opacity unit distance); unset, the shortest voxel edge.
                const double baseMm = baseVoxelMm(manifest.levels[0].indexToWorld);
                float unit = float(tf.unitDistanceMm.value_or(baseMm));
                if (ImGui::SliderFloat("opacity unit (mm)", &unit, float(baseMm / 16), float(baseMm * 64),
                                       "%.3g", ImGuiSliderFlags_Logarithmic))
                    tf.unitDistanceMm = std::max(double(unit), baseMm / 16), tfChanged = true;
                int model = int(tf.shading.model);
                const char* models[] = {"none", "phong", "blinn-phong"};
                if (ImGui::Combo("shading", &model, models, 3))
                    tf.shading.model = ShadingParams::Model(model), tfChanged = true;
                if (tf.shading.model != ShadingParams::Model::None) {
                    float k[4] = {float(tf.shading.ambient), float(tf.shading.diffuse), float(tf.shading.specular),
                                  float(tf.shading.shininess)};
                    if (ImGui::SliderFloat3("ambient/diffuse/specular", k, 0, 1)) tfChanged = true;
                    if (ImGui::SliderFloat("shininess", &k[3], 1, 200)) tfChanged = true;
                    tf.shading.ambient = k[0], tf.shading.diffuse = k[1], tf.shading.specular = k[2];
                    tf.shading.shininess = k[3];
                }
            }
            if (ImGui::CollapsingHeader("Gradient estimator")) {
                std::vector<GradientMode> modes{GradientMode::DynamicCd6, GradientMode::Spherical};
                if (manifest.hasChannel(store::Channel::Gradient))
                    modes.insert(modes.begin(), parseGradientMode(std::string("precomputed-") + manifest.gradientEstimator));
                int current = 0;
                for (size_t i = 0; i < modes.size(); ++i)
                    if (modes[i] == settings.gradient) current = int(i);
                if (ImGui::BeginCombo("estimator", toString(modes[size_t(current)]))) {
                    for (size_t i = 0; i < modes.size(); ++i)
                        if (ImGui::Selectable(toString(modes[i]), int(i) == current))
                            settings.gradient = modes[i], settingsChanged = true;
                    ImGui::EndCombo();
                }
                float d = float(settings.gradientDistance), r = float(settings.sphereRadius);
                int n = settings.sphereSamples;
                if (settings.gradient == GradientMode::DynamicCd6 &&
                    ImGui::SliderFloat("d (voxels)", &d, 0.25f, 4.0f))
                    settings.gradientDistance = d, settingsChanged = true;
                if (settings.gradient == GradientMode::Spherical) {
                    if (ImGui::SliderInt("n", &n, 2, 64)) settings.sphereSamples = std::max(2, n & ~1), settingsChanged = true;
                    if (ImGui::SliderFloat("r (voxels)", &r, 0.25f, 4.0f)) settings.sphereRadius = r, settingsChanged = true;
                }
            }
            if (ImGui::CollapsingHeader("Files")) {
                // A path with save and load buttons; a failed load is reported, the view kept.
                auto fileRow = [](const char* label, char* path, size_t size, const std::function<void()>& save,
                                  const std::function<void()>& load) {
                    ImGui::PushID(label);
                    ImGui::InputText(label, path, size);
                    ImGui::SameLine();
                    if (ImGui::Button("save")) save();
                    ImGui::SameLine();
                    if (ImGui::Button("load")) {
                        try {
                            load();
                        } catch (const Error& e) {
                            logWarning(e.message());
                        }
                    }
                    ImGui::PopID();
                };
                fileRow("TF", tfPath, sizeof tfPath, [&] { writeText(tfPath, toJson(tf)); }, [&] {
                    tf = bindToStore(loadTransferFunction(tfPath), manifest);
                    resetEditors();
                    tfChanged = true;
                });
                fileRow("camera", cameraPath, sizeof cameraPath, [&] { writeText(cameraPath, toJson(camera)); }, [&] {
                    camera = loadCamera(cameraPath);
                    orbit.from(camera);
                });
            }
            ImGui::End();
            }
            ImGui::Render();

            uint32_t index = 0;
            const VkResult acquire = vkAcquireNextImageKHR(device, swap.swapchain, UINT64_MAX, acquired,
                                                           VK_NULL_HANDLE, &index);
            if (acquire == VK_ERROR_OUT_OF_DATE_KHR) {
                resize = true;
                continue;
            }
            if (acquire != VK_SUBOPTIMAL_KHR) vk::check(acquire, "vkAcquireNextImageKHR");
            vk::check(vkResetCommandBuffer(cmd, 0), "vkResetCommandBuffer");
            VkCommandBufferBeginInfo begin{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
            begin.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
            vk::check(vkBeginCommandBuffer(cmd, &begin), "vkBeginCommandBuffer");
            VkImageMemoryBarrier b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
            b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
            b.image = swap.images[index];
            b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
            b.oldLayout = VK_IMAGE_LAYOUT_UNDEFINED;
            b.newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
            b.dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
            vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0,
                                 nullptr, 0, nullptr, 1, &b);
            VkBufferImageCopy region{};
            region.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
            region.imageExtent = {swap.extent.width, swap.extent.height, 1};
            vkCmdCopyBufferToImage(cmd, staging.buffer, swap.images[index],
                                   VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &region);
            b.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
            b.newLayout = VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL;
            b.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
            b.dstAccessMask = VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
            vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT,
                                 VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT, 0, 0, nullptr, 0, nullptr, 1, &b);
            VkRenderPassBeginInfo rp{VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO};
            rp.renderPass = swap.renderPass;
            rp.framebuffer = swap.framebuffers[index];
            rp.renderArea.extent = swap.extent;
            vkCmdBeginRenderPass(cmd, &rp, VK_SUBPASS_CONTENTS_INLINE);
            ImGui_ImplVulkan_RenderDrawData(ImGui::GetDrawData(), cmd);
            vkCmdEndRenderPass(cmd);
            vk::Buffer readback;
            if (!windowShot.empty()) {
                readback = vk::createBuffer(ctx, VkDeviceSize(swap.extent.width) * swap.extent.height * 4,
                                            VK_BUFFER_USAGE_TRANSFER_DST_BIT, true);
                b.oldLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
                b.newLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL;
                b.srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
                b.dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
                vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                                     VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, nullptr, 0, nullptr, 1, &b);
                vkCmdCopyImageToBuffer(cmd, swap.images[index], VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                                       readback.buffer, 1, &region);
                b.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL;
                b.newLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
                b.srcAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
                b.dstAccessMask = 0;
                vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT,
                                     VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, 0, 0, nullptr, 0, nullptr, 1, &b);
                VkMemoryBarrier host{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
                host.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
                host.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
                vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1,
                                     &host, 0, nullptr, 0, nullptr);
            }
            vk::check(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
            const VkPipelineStageFlags waitStage = VK_PIPELINE_STAGE_TRANSFER_BIT;
            VkSubmitInfo submit{VK_STRUCTURE_TYPE_SUBMIT_INFO};
            submit.waitSemaphoreCount = 1;
            submit.pWaitSemaphores = &acquired;
            submit.pWaitDstStageMask = &waitStage;
            submit.commandBufferCount = 1;
            submit.pCommandBuffers = &cmd;
            submit.signalSemaphoreCount = 1;
            submit.pSignalSemaphores = &drawn;
            vk::check(vkResetFences(device, 1, &fence), "vkResetFences");
            vk::check(vkQueueSubmit(ctx.queue(), 1, &submit, fence), "vkQueueSubmit");
            VkPresentInfoKHR present{VK_STRUCTURE_TYPE_PRESENT_INFO_KHR};
            present.waitSemaphoreCount = 1;
            present.pWaitSemaphores = &drawn;
            present.swapchainCount = 1;
            present.pSwapchains = &swap.swapchain;
            present.pImageIndices = &index;
            const VkResult presented = vkQueuePresentKHR(ctx.queue(), &present);
            vk::check(vkWaitForFences(device, 1, &fence, VK_TRUE, UINT64_MAX), "vkWaitForFences");
            if (presented == VK_ERROR_OUT_OF_DATE_KHR || presented == VK_SUBOPTIMAL_KHR) resize = true;
            else vk::check(presented, "vkQueuePresentKHR");
            if (readback.buffer) {
                Image shot;
                shot.width = int(swap.extent.width), shot.height = int(swap.extent.height);
                shot.rgba.resize(size_t(shot.width) * size_t(shot.height) * 4);
                decode(static_cast<const uint8_t*>(readback.mapped), swap.format, shot);
                readback.destroy(device);
                writeImage(shot, windowShot, true);
                logInfo(str("window shot ", windowShot));
                windowShot.clear();
            }
            // A finished still frame needs no more work: wait for input instead of spinning.
            if (done && !interacting && actions.size() == nextAction && !tfChanged) glfwWaitEventsTimeout(0.05);
        }
        vkDeviceWaitIdle(device);
        renderer.reset();
        staging.destroy(device);
    } catch (...) {
        cleanup();
        throw;
    }
    cleanup();
    return ctx.validationErrors();
}

}  // namespace volcast::view
