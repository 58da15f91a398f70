#pragma once
/// @file VkContext.h
/// Vulkan 1.2 compute, headless or for a window: instance, device choice, one queue, and the
/// small helpers the renderer needs (buffers, images, one-shot command buffers). Vulkan is
/// included only here, in VkRenderer and in the viewer (src/view/).

#include <vulkan/vulkan.h>

#include <functional>
#include <string>
#include <vector>

namespace volcast::vk {

/// Throws Error(Vulkan) with the VkResult when @p r is not VK_SUCCESS.
void check(VkResult r, const char* what);

struct DeviceChoice {
    std::string spec;  ///< "" (first discrete GPU, else the first device), an index, or a name part
};

/// What a window needs from the context (the viewer): the instance extensions its surface
/// needs, and the function that makes the surface once the instance exists. The device then
/// gets VK_KHR_swapchain and a queue family that computes, draws and presents.
struct Presentation {
    std::vector<const char*> instanceExtensions;
    std::function<VkSurfaceKHR(VkInstance)> createSurface;
};

class Context {
public:
    /// @p validation: enable VK_LAYER_KHRONOS_validation when installed (errors are counted).
    /// @p presentation: null for headless compute (render, tests), else a window's needs.
    Context(const DeviceChoice& choice, bool validation, const Presentation* presentation = nullptr);
    ~Context();
    Context(const Context&) = delete;
    Context& operator=(const Context&) = delete;

    VkDevice device() const { return mDevice; }
    VkInstance instance() const { return mInstance; }
    VkSurfaceKHR surface() const { return mSurface; }  ///< null when headless
    VkPhysicalDevice physicalDevice() const { return mPhysical; }
    VkQueue queue() const { return mQueue; }
    uint32_t queueFamily() const { return mQueueFamily; }
    const VkPhysicalDeviceProperties& properties() const { return mProperties; }
    const VkPhysicalDeviceMemoryProperties& memoryProperties() const { return mMemory; }
    std::string deviceName() const { return mProperties.deviceName; }
    /// Mesa's lavapipe (llvmpipe), whose texture filtering precision PLATFORM.md and
    /// TextureFilter::Auto rely on (other CPU implementations were never measured).
    bool lavapipe() const { return mDriverId == VK_DRIVER_ID_MESA_LLVMPIPE; }
    bool validationEnabled() const { return mMessenger != VK_NULL_HANDLE; }
    /// Validation-layer errors reported so far (tests fail on any).
    int validationErrors() const { return mValidationErrors; }
    std::string lastValidationMessage() const { return mLastValidationMessage; }

    uint32_t memoryType(uint32_t typeBits, VkMemoryPropertyFlags flags) const;
    /// Records with @p record into a fresh command buffer, submits it and waits.
    void submitAndWait(const std::function<void(VkCommandBuffer)>& record);

    /// All devices the loader reports, "index: name (type)".
    static std::vector<std::string> listDevices();

    // Called by the debug messenger.
    void reportValidation(const char* message, bool error);

private:
    /// The debug messenger that reports validation messages to reportValidation.
    void createMessenger();
    /// mPhysical as @p choice names it, with its properties and driver id.
    void choosePhysicalDevice(const DeviceChoice& choice);
    /// The first family that computes (and draws and presents, with a surface).
    void chooseQueueFamily();
    /// The device with one queue of mQueueFamily, the queue and its command pool.
    void createDevice();
    void destroy();

    VkInstance mInstance = VK_NULL_HANDLE;
    VkSurfaceKHR mSurface = VK_NULL_HANDLE;
    VkDebugUtilsMessengerEXT mMessenger = VK_NULL_HANDLE;
    VkPhysicalDevice mPhysical = VK_NULL_HANDLE;
    VkPhysicalDeviceProperties mProperties{};
    VkPhysicalDeviceMemoryProperties mMemory{};
    VkDriverId mDriverId{};
    VkDevice mDevice = VK_NULL_HANDLE;
    VkQueue mQueue = VK_NULL_HANDLE;
    uint32_t mQueueFamily = 0;
    VkCommandPool mPool = VK_NULL_HANDLE;
    int mValidationErrors = 0;
    std::string mLastValidationMessage;
};

/// A buffer with its own memory (host-visible ones stay mapped).
struct Buffer {
    VkBuffer buffer = VK_NULL_HANDLE;
    VkDeviceMemory memory = VK_NULL_HANDLE;
    VkDeviceSize size = 0;
    VkDeviceSize memoryBytes = 0;  ///< of its allocation (size rounded up by the driver)
    bool hostVisible = false;
    void* mapped = nullptr;
    void destroy(VkDevice d);
};
Buffer createBuffer(const Context& c, VkDeviceSize size, VkBufferUsageFlags usage, bool hostVisible);

struct GpuImage {
    VkImage image = VK_NULL_HANDLE;
    VkDeviceMemory memory = VK_NULL_HANDLE;
    VkImageView view = VK_NULL_HANDLE;
    VkExtent3D extent{};
    VkDeviceSize memoryBytes = 0;  ///< of its allocation (device-local)
    void destroy(VkDevice d);
};
GpuImage createImage(const Context& c, VkImageType type, VkFormat format, VkExtent3D extent,
                  VkImageUsageFlags usage);

/// Records a full memory barrier (all writes before visible to all reads and writes after).
void memoryBarrier(VkCommandBuffer cmd);

/// Records a barrier that makes all device writes before it visible to host reads (after the
/// submission's fence has signalled).
void hostReadBarrier(VkCommandBuffer cmd);

/// Records a layout transition of a whole colour image.
void transition(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to);

}  // namespace volcast::vk
