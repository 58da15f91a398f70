#include "vk/VkContext.h"

#include "core/Error.h"
#include "core/Log.h"

#include <cstring>

#if defined(__SANITIZE_ADDRESS__)
#include <dlfcn.h>
#endif

namespace volcast::vk {

void check(VkResult r, const char* what) {
    if (r != VK_SUCCESS)
        throw Error(ErrorCategory::Vulkan, str(what, " failed (VkResult ", int(r), ")"),
                    int32_t(r));
}

namespace {

VKAPI_ATTR VkBool32 VKAPI_CALL onValidation(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                            VkDebugUtilsMessageTypeFlagsEXT,
                                            const VkDebugUtilsMessengerCallbackDataEXT* data,
                                            void* user) {
    static_cast<Context*>(user)->reportValidation(
        data->pMessage, severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT);
    return VK_FALSE;
}

bool hasLayer(const char* name) {
    uint32_t n = 0;
    vkEnumerateInstanceLayerProperties(&n, nullptr);
    std::vector<VkLayerProperties> layers(n);
    vkEnumerateInstanceLayerProperties(&n, layers.data());
    for (const auto& l : layers)
        if (std::strcmp(l.layerName, name) == 0) return true;
    return false;
}

const char* typeName(VkPhysicalDeviceType t) {
    switch (t) {
        case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
            return "discrete GPU";
        case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
            return "integrated GPU";
        case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
            return "virtual GPU";
        case VK_PHYSICAL_DEVICE_TYPE_CPU:
            return "CPU";
        default:
            return "other";
    }
}

VkInstance makeInstance(bool validation, bool& validationOn,
                        const std::vector<const char*>& extraExtensions = {}) {
    VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
    app.pApplicationName = "volcast";
    app.apiVersion = VK_API_VERSION_1_2;
    VkInstanceCreateInfo info{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
    info.pApplicationInfo = &app;
    const char* layer = "VK_LAYER_KHRONOS_validation";
    const char* extension = VK_EXT_DEBUG_UTILS_EXTENSION_NAME;
    validationOn = validation && hasLayer(layer);
    if (validation && !validationOn)
        logWarning("Vulkan validation requested but VK_LAYER_KHRONOS_validation is not installed");
    std::vector<const char*> extensions = extraExtensions;
    if (validationOn) {
        info.enabledLayerCount = 1;
        info.ppEnabledLayerNames = &layer;
        extensions.push_back(extension);
    }
    info.enabledExtensionCount = uint32_t(extensions.size());
    info.ppEnabledExtensionNames = extensions.empty() ? nullptr : extensions.data();
    VkInstance instance = VK_NULL_HANDLE;
    const VkResult r = vkCreateInstance(&info, nullptr, &instance);
    if (r == VK_ERROR_INCOMPATIBLE_DRIVER || r == VK_ERROR_INITIALIZATION_FAILED)
        throw Error(ErrorCategory::Vulkan,
                    "no Vulkan driver found (install mesa-vulkan-drivers for lavapipe, or a GPU "
                    "driver)",
                    int32_t(r));
    check(r, "vkCreateInstance");
    return instance;
}

std::vector<VkPhysicalDevice> devices(VkInstance instance) {
    uint32_t n = 0;
    check(vkEnumeratePhysicalDevices(instance, &n, nullptr), "vkEnumeratePhysicalDevices");
    std::vector<VkPhysicalDevice> d(n);
    check(vkEnumeratePhysicalDevices(instance, &n, d.data()), "vkEnumeratePhysicalDevices");
    return d;
}

/// Under AddressSanitizer, keeps lavapipe mapped for the life of the process. The Vulkan
/// loader dlcloses lavapipe when an instance is destroyed; LeakSanitizer then cannot see the
/// pointers held in the unmapped driver's data and reports what they own (240 bytes) as
/// leaked. Keeping the driver mapped (RTLD_NODELETE) removes that false report, in the tests
/// and in the viewer alike.
void keepLavapipeMapped() {
#if defined(__SANITIZE_ADDRESS__)
    static const bool kept = [] {
        dlopen("libvulkan_lvp.so", RTLD_NOW | RTLD_NODELETE);
        return true;
    }();
    (void)kept;
#endif
}

/// The index in @p all of the device @p choice names (first discrete GPU, else the first
/// device, when it names none); Error(Usage) listing the devices when none matches.
size_t pickDevice(const std::vector<VkPhysicalDevice>& all, const DeviceChoice& choice) {
    int pick = -1;
    for (size_t i = 0; i < all.size() && pick < 0; ++i) {
        VkPhysicalDeviceProperties p;
        vkGetPhysicalDeviceProperties(all[i], &p);
        const std::string name = p.deviceName;
        if (choice.spec.empty()
                ? p.deviceType == VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU
                : (choice.spec == std::to_string(i) || name.find(choice.spec) != std::string::npos))
            pick = int(i);
    }
    if (pick < 0 && choice.spec.empty()) pick = 0;  // no discrete GPU: e.g. lavapipe
    if (pick < 0) {
        std::string list;
        for (const auto& d : Context::listDevices()) list += "\n  " + d;
        fail(ErrorCategory::Usage, optionName("device"), " ", choice.spec,
             ": no such device; found:", list);
    }
    return size_t(pick);
}

}  // namespace

std::vector<std::string> Context::listDevices() {
    bool on = false;
    VkInstance instance = makeInstance(false, on);
    std::vector<std::string> out;
    int i = 0;
    for (VkPhysicalDevice d : devices(instance)) {
        VkPhysicalDeviceProperties p;
        vkGetPhysicalDeviceProperties(d, &p);
        out.push_back(str(i++, ": ", p.deviceName, " (", typeName(p.deviceType), ")"));
    }
    vkDestroyInstance(instance, nullptr);
    return out;
}

Context::Context(const DeviceChoice& choice, bool validation, const Presentation* presentation) {
    keepLavapipeMapped();
    bool validationOn = false;
    mInstance = makeInstance(validation, validationOn,
                             presentation ? presentation->instanceExtensions : std::vector<const char*>{});
    try {
        if (presentation) mSurface = presentation->createSurface(mInstance);
        if (validationOn) createMessenger();
        choosePhysicalDevice(choice);
        chooseQueueFamily();
        createDevice();
    } catch (...) {
        destroy();
        throw;
    }
}

void Context::createMessenger() {
    auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(mInstance, "vkCreateDebugUtilsMessengerEXT"));
    VkDebugUtilsMessengerCreateInfoEXT m{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
    m.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                        VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
    m.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT;
    m.pfnUserCallback = onValidation;
    m.pUserData = this;
    if (create) check(create(mInstance, &m, nullptr, &mMessenger), "debug messenger");
}

void Context::choosePhysicalDevice(const DeviceChoice& choice) {
    const auto all = devices(mInstance);
    if (all.empty()) fail(ErrorCategory::Vulkan, "no Vulkan device found");
    mPhysical = all[pickDevice(all, choice)];
    vkGetPhysicalDeviceProperties(mPhysical, &mProperties);
    vkGetPhysicalDeviceMemoryProperties(mPhysical, &mMemory);
    if (mProperties.apiVersion < VK_API_VERSION_1_2)
        fail(ErrorCategory::Vulkan, mProperties.deviceName, ": Vulkan 1.2 is required");
    VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
    VkPhysicalDeviceProperties2 properties2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
    properties2.pNext = &driver;
    vkGetPhysicalDeviceProperties2(mPhysical, &properties2);
    mDriverId = driver.driverID;
}

void Context::chooseQueueFamily() {
    uint32_t nq = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(mPhysical, &nq, nullptr);
    std::vector<VkQueueFamilyProperties> families(nq);
    vkGetPhysicalDeviceQueueFamilyProperties(mPhysical, &nq, families.data());
    bool found = false;
    for (uint32_t i = 0; i < nq && !found; ++i) {
        if (!(families[i].queueFlags & VK_QUEUE_COMPUTE_BIT)) continue;
        if (mSurface) {
            // A window draws its overlay with graphics and presents from the same queue.
            VkBool32 present = VK_FALSE;
            vkGetPhysicalDeviceSurfaceSupportKHR(mPhysical, i, mSurface, &present);
            if (!present || !(families[i].queueFlags & VK_QUEUE_GRAPHICS_BIT)) continue;
        }
        mQueueFamily = i, found = true;
    }
    if (!found)
        fail(ErrorCategory::Vulkan, mProperties.deviceName,
             mSurface ? ": no queue that computes, draws and presents to the window"
                      : ": no compute queue");
}

void Context::createDevice() {
    const float priority = 1.0f;
    VkDeviceQueueCreateInfo q{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
    q.queueFamilyIndex = mQueueFamily;
    q.queueCount = 1;
    q.pQueuePriorities = &priority;
    VkDeviceCreateInfo d{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
    d.queueCreateInfoCount = 1;
    d.pQueueCreateInfos = &q;
    const char* swapchain = VK_KHR_SWAPCHAIN_EXTENSION_NAME;
    if (mSurface) {
        d.enabledExtensionCount = 1;
        d.ppEnabledExtensionNames = &swapchain;
    }
    check(vkCreateDevice(mPhysical, &d, nullptr, &mDevice), "vkCreateDevice");
    vkGetDeviceQueue(mDevice, mQueueFamily, 0, &mQueue);
    VkCommandPoolCreateInfo pool{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
    pool.queueFamilyIndex = mQueueFamily;
    pool.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
    check(vkCreateCommandPool(mDevice, &pool, nullptr, &mPool), "vkCreateCommandPool");
}

Context::~Context() {
    destroy();
}

void Context::destroy() {
    if (mDevice) {
        vkDeviceWaitIdle(mDevice);
        if (mPool) vkDestroyCommandPool(mDevice, mPool, nullptr);
        vkDestroyDevice(mDevice, nullptr);
        mDevice = VK_NULL_HANDLE;
    }
    if (mSurface) {
        vkDestroySurfaceKHR(mInstance, mSurface, nullptr);
        mSurface = VK_NULL_HANDLE;
    }
    if (mMessenger) {
        auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
            vkGetInstanceProcAddr(mInstance, "vkDestroyDebugUtilsMessengerEXT"));
        if (destroy) destroy(mInstance, mMessenger, nullptr);
        mMessenger = VK_NULL_HANDLE;
    }
    if (mInstance) {
        vkDestroyInstance(mInstance, nullptr);
        mInstance = VK_NULL_HANDLE;
    }
}

void Context::reportValidation(const char* message, bool error) {
    if (error) {
        ++mValidationErrors;
        mLastValidationMessage = message;
        logWarning(str("Vulkan validation error: ", message));
    } else {
        logVerbose(str("Vulkan validation: ", message));
    }
}

uint32_t Context::memoryType(uint32_t typeBits, VkMemoryPropertyFlags flags) const {
    for (uint32_t i = 0; i < mMemory.memoryTypeCount; ++i)
        if ((typeBits & (1u << i)) && (mMemory.memoryTypes[i].propertyFlags & flags) == flags)
            return i;
    fail(ErrorCategory::Vulkan, deviceName(), ": no memory type with flags ", flags);
}

void Context::submitAndWait(const std::function<void(VkCommandBuffer)>& record) {
    VkCommandBufferAllocateInfo a{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
    a.commandPool = mPool;
    a.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    a.commandBufferCount = 1;
    VkCommandBuffer cmd;
    check(vkAllocateCommandBuffers(mDevice, &a, &cmd), "vkAllocateCommandBuffers");
    VkCommandBufferBeginInfo b{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    b.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
    VkFence fence = VK_NULL_HANDLE;
    try {
        check(vkBeginCommandBuffer(cmd, &b), "vkBeginCommandBuffer");
        record(cmd);
        check(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
        VkFenceCreateInfo f{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
        check(vkCreateFence(mDevice, &f, nullptr, &fence), "vkCreateFence");
        VkSubmitInfo s{VK_STRUCTURE_TYPE_SUBMIT_INFO};
        s.commandBufferCount = 1;
        s.pCommandBuffers = &cmd;
        check(vkQueueSubmit(mQueue, 1, &s, fence), "vkQueueSubmit");
        check(vkWaitForFences(mDevice, 1, &fence, VK_TRUE, UINT64_MAX), "vkWaitForFences");
    } catch (...) {
        if (fence) vkDestroyFence(mDevice, fence, nullptr);
        vkFreeCommandBuffers(mDevice, mPool, 1, &cmd);
        throw;
    }
    vkDestroyFence(mDevice, fence, nullptr);
    vkFreeCommandBuffers(mDevice, mPool, 1, &cmd);
}

void Buffer::destroy(VkDevice d) {
    if (buffer) vkDestroyBuffer(d, buffer, nullptr);
    if (memory) vkFreeMemory(d, memory, nullptr);
    *this = Buffer{};
}

namespace {
/// Memory for @p req with @p flags; the caller binds it.
VkDeviceMemory allocate(const Context& c, const VkMemoryRequirements& req,
                        VkMemoryPropertyFlags flags, const char* what) {
    VkMemoryAllocateInfo alloc{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
    alloc.allocationSize = req.size;
    alloc.memoryTypeIndex = c.memoryType(req.memoryTypeBits, flags);
    VkDeviceMemory memory = VK_NULL_HANDLE;
    check(vkAllocateMemory(c.device(), &alloc, nullptr, &memory), what);
    return memory;
}
}  // namespace

Buffer createBuffer(const Context& c, VkDeviceSize size, VkBufferUsageFlags usage,
                    bool hostVisible) {
    Buffer b;
    b.size = size;
    VkBufferCreateInfo info{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    info.size = size;
    info.usage = usage;
    check(vkCreateBuffer(c.device(), &info, nullptr, &b.buffer), "vkCreateBuffer");
    try {  // a failure past this point must not leak what was already created
        VkMemoryRequirements req;
        vkGetBufferMemoryRequirements(c.device(), b.buffer, &req);
        b.memoryBytes = req.size;
        b.hostVisible = hostVisible;
        b.memory = allocate(
            c, req,
            hostVisible ? VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT
                        : VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT,
            "vkAllocateMemory (buffer)");
        check(vkBindBufferMemory(c.device(), b.buffer, b.memory, 0), "vkBindBufferMemory");
        if (hostVisible)
            check(vkMapMemory(c.device(), b.memory, 0, size, 0, &b.mapped), "vkMapMemory");
    } catch (...) {
        b.destroy(c.device());
        throw;
    }
    return b;
}

void GpuImage::destroy(VkDevice d) {
    if (view) vkDestroyImageView(d, view, nullptr);
    if (image) vkDestroyImage(d, image, nullptr);
    if (memory) vkFreeMemory(d, memory, nullptr);
    *this = GpuImage{};
}

GpuImage createImage(const Context& c, VkImageType type, VkFormat format, VkExtent3D extent,
                     VkImageUsageFlags usage) {
    GpuImage img;
    img.extent = extent;
    VkImageCreateInfo info{VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO};
    info.imageType = type;
    info.format = format;
    info.extent = extent;
    info.mipLevels = 1;
    info.arrayLayers = 1;
    info.samples = VK_SAMPLE_COUNT_1_BIT;
    info.tiling = VK_IMAGE_TILING_OPTIMAL;
    info.usage = usage;
    info.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
    check(vkCreateImage(c.device(), &info, nullptr, &img.image), "vkCreateImage");
    try {  // a failure past this point must not leak what was already created
        VkMemoryRequirements req;
        vkGetImageMemoryRequirements(c.device(), img.image, &req);
        img.memoryBytes = req.size;
        img.memory =
            allocate(c, req, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT, "vkAllocateMemory (image)");
        check(vkBindImageMemory(c.device(), img.image, img.memory, 0), "vkBindImageMemory");
        VkImageViewCreateInfo v{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
        v.image = img.image;
        v.viewType = type == VK_IMAGE_TYPE_3D   ? VK_IMAGE_VIEW_TYPE_3D
                     : type == VK_IMAGE_TYPE_2D ? VK_IMAGE_VIEW_TYPE_2D
                                                : VK_IMAGE_VIEW_TYPE_1D;
        v.format = format;
        v.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
        check(vkCreateImageView(c.device(), &v, nullptr, &img.view), "vkCreateImageView");
    } catch (...) {
        img.destroy(c.device());
        throw;
    }
    return img;
}

void memoryBarrier(VkCommandBuffer cmd) {
    VkMemoryBarrier b{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    b.srcAccessMask = VK_ACCESS_MEMORY_WRITE_BIT;
    b.dstAccessMask = VK_ACCESS_MEMORY_READ_BIT | VK_ACCESS_MEMORY_WRITE_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT,
                         VK_PIPELINE_STAGE_ALL_COMMANDS_BIT, 0, 1, &b, 0, nullptr, 0, nullptr);
}

void hostReadBarrier(VkCommandBuffer cmd) {
    VkMemoryBarrier b{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    b.srcAccessMask = VK_ACCESS_MEMORY_WRITE_BIT;
    b.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1,
                         &b, 0, nullptr, 0, nullptr);
}

void transition(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to) {
    VkImageMemoryBarrier b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
    b.oldLayout = from;
    b.newLayout = to;
    b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    b.image = image;
    b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    b.srcAccessMask = VK_ACCESS_MEMORY_WRITE_BIT;
    b.dstAccessMask = VK_ACCESS_MEMORY_READ_BIT | VK_ACCESS_MEMORY_WRITE_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT,
                         VK_PIPELINE_STAGE_ALL_COMMANDS_BIT, 0, 0, nullptr, 0, nullptr, 1, &b);
}

}  // namespace volcast::vk
