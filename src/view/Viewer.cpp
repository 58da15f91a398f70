#include "view/Viewer.h"

#include "core/Error.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "render/Image.h"
#include "render/StoreTransferFunction.h"
#include "store/StoreReader.h"
#include "view/CameraControl.h"
#include "view/ControlPanel.h"
#include "view/Display.h"
#include "view/Script.h"

#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_vulkan.h>
#include <imgui.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstring>
#include <memory>
#include <optional>

namespace fs = std::filesystem;

namespace volcast::view {
namespace {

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

/// The renderer's image as sRGB bytes in the swapchain's channel order, over black, into the
/// left of a frame @p frameWidth pixels wide.
void encode(const Image& image, VkFormat format, uint8_t* frame, int frameWidth) {
    static const SrgbEncoder toSrgb8;
    const bool bgr = format == VK_FORMAT_B8G8R8A8_UNORM;
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            const float* c = image.rgba.data() + 4 * (size_t(y) * size_t(image.width) + size_t(x));
            uint8_t* out = frame + 4 * (size_t(y) * size_t(frameWidth) + size_t(x));
            out[0] = toSrgb8(bgr ? c[2] : c[0]);
            out[1] = toSrgb8(c[1]);
            out[2] = toSrgb8(bgr ? c[0] : c[2]);
            out[3] = 255;
        }
}

void writeText(const fs::path& path, const std::string& text) {
    writeTextFile(path, text + "\n", true);
}

/// The viewer's state and its frame loop; scripts drive it through ScriptTarget.
class ViewerLoop final : public ScriptTarget {
public:
    explicit ViewerLoop(const ViewerOptions& o)
        : mOptions(o),
          mDisplay("volcast view - " + o.store.filename().string(),
                   o.settings.width + ControlPanel::WIDTH, o.settings.height,
                   vk::DeviceChoice{o.device}, o.validation),
          mReader(o.store),
          mTf(bindToStore(o.tf, mReader.manifest())),
          mSettings(o.settings),
          mCamera(o.settings.camera),
          mPanel(mReader, mTf) {
        // Edited in the store's own units: relative domains are bound to the store on loading.
        logInfo(str("viewing on ", mDisplay.context().deviceName()));
        if (o.script) mScript = ScriptPlayer(*o.script);
        applyPanelLimits();
        rebuild();
    }
    ~ViewerLoop() override {
        vkDeviceWaitIdle(mDisplay.context().device());
        mRenderer.reset();
        mFrame.destroy(mDisplay.context().device());
    }

    int run() {
        while (!mQuit && !glfwWindowShouldClose(mDisplay.window())) {
            glfwPollEvents();
            mScript.advance(*this, mConverged);
            if (mQuit) break;
            if (mDisplay.hidden()) {
                glfwWaitEventsTimeout(0.05);  // minimised: nothing to draw into until restored
                continue;
            }
            if (mDisplay.fitToWindow() || mLayoutChanged) rebuild();
            handleInput();
            applyChanges();
            renderFrame();
            drawOverlay();
            if (!mDisplay.present(mFrame, mWindowShot)) continue;  // out of date: the shot waits
            mWindowShot.clear();
            // A finished still frame needs no more work: wait for input instead of spinning.
            if (mConverged && !mCamera.interacting() && mScript.finished() && !mTfChanged)
                glfwWaitEventsTimeout(0.05);
        }
        return mDisplay.context().validationErrors();
    }

    // ScriptTarget
    void setCamera(const Camera& c) override { mCamera.set(c); }
    void orbitBy(double da, double de) override { mCamera.orbitBy(da, de); }
    void loadTransferFunction(const fs::path& file) override {
        setTf(bindToStore(volcast::loadTransferFunction(file), mReader.manifest()));
    }
    void resizeImage(int w, int h) override {
        glfwSetWindowSize(mDisplay.window(), w + panelWidth(), h);
    }
    void iconify() override { glfwIconifyWindow(mDisplay.window()); }
    void restore() override { glfwRestoreWindow(mDisplay.window()); }
    void screenshot(const fs::path& file) override {
        writeImage(mImage, file, true);
        logInfo(str("screenshot ", file.string(), mConverged ? "" : " (not converged yet)"));
    }
    void windowShot(const fs::path& file) override {
        if (!mDisplay.readable())
            fail(ErrorCategory::Vulkan, "this device cannot read window images back");
        mWindowShot = file;
    }
    void forcePreview(int levels) override { mForcedPreview = levels; }
    void showPanel(bool show) override {
        mLayoutChanged = mLayoutChanged || show != mPanelShown;
        mPanelShown = show;
        applyPanelLimits();
    }
    void saveTransferFunction(const fs::path& file) override { writeText(file, toJson(mTf)); }
    void saveCamera(const fs::path& file) override { writeText(file, toJson(mCamera.camera())); }
    void quit() override { mQuit = true; }

private:
    int panelWidth() const { return mPanelShown ? ControlPanel::WIDTH : 0; }
    int imageWidth() const { return std::max(1, int(mDisplay.extent().width) - panelWidth()); }

    /// While the panel shows, the window keeps room for it and a sliver of image.
    void applyPanelLimits() {
        glfwSetWindowSizeLimits(mDisplay.window(), panelWidth() + 16, 16, GLFW_DONT_CARE,
                                GLFW_DONT_CARE);
    }

    void setTf(const TransferFunction& tf) {
        mTf = tf;
        mPanel.reset(mTf);
        mTfChanged = true;
    }

    /// A renderer for the image's size and a frame buffer for the window's (the estimator and
    /// the size are compiled into the renderer).
    void rebuild() {
        VkDevice device = mDisplay.context().device();
        vkDeviceWaitIdle(device);
        mShown.reset();
        mSettings.width = imageWidth(), mSettings.height = int(mDisplay.extent().height);
        mRenderer = std::make_unique<vk::VolumeRenderer>(mDisplay.context(), mReader, mTf,
                                                         mSettings, mOptions.streaming);
        mFrame.destroy(device);
        const VkExtent2D e = mDisplay.extent();
        mFrame = vk::createBuffer(mDisplay.context(), VkDeviceSize(e.width) * e.height * 4,
                                  VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
        std::memset(mFrame.mapped, 0, size_t(mFrame.size));
        mLayoutChanged = mSettingsChanged = mTfChanged = false;
    }

    void handleInput() {
        mCamera.handleInput(mDisplay.window(), mSettings.height);
        const ImGuiIO& io = ImGui::GetIO();
        if (io.WantCaptureKeyboard) return;
        auto pressed = [](int key) { return ImGui::IsKeyPressed(key, false); };
        if (pressed(GLFW_KEY_Q) || pressed(GLFW_KEY_ESCAPE)) mQuit = true;
        if (pressed(GLFW_KEY_H)) showPanel(!mPanelShown);
        if (pressed(GLFW_KEY_S))
            screenshot(mOptions.screenshotDir / str("volcast-view-", mScreenshots++, ".png"));
    }

    void applyChanges() {
        if (mSettingsChanged || mLayoutChanged) rebuild();
        if (mTfChanged) {
            mRenderer->setTransferFunction(mTf);
            mTfChanged = false;
            mShown.reset();
        }
    }

    /// A few passes of the frame for this camera (progressive), unless the frame buffer already
    /// holds its converged image (a still view: only the overlay redraws). While the camera
    /// moves, one level coarser: 8x fewer bricks to stream per frame.
    void renderFrame() {
        const int preview = mForcedPreview >= 0 ? mForcedPreview : mCamera.interacting() ? 1 : 0;
        mRenderer->setPreviewLevels(preview);
        const Camera& camera = mCamera.camera();
        if (mConverged && mShown && mShown->first == camera && mShown->second == preview) return;
        const auto t0 = std::chrono::steady_clock::now();
        mImage = mRenderer->renderStep(camera, mOptions.passesPerFrame, mConverged, &mStats);
        mFrameMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                       .count();
        encode(mImage, mDisplay.format(), static_cast<uint8_t*>(mFrame.mapped),
               int(mDisplay.extent().width));
        if (mConverged)
            mShown = std::pair(camera, preview);
        else
            mShown.reset();
    }

    void drawOverlay() {
        ImGui_ImplVulkan_NewFrame();
        ImGui_ImplGlfw_NewFrame();
        ImGui::NewFrame();
        if (mPanelShown) {
            const PanelEdits edits =
                mPanel.draw(imageWidth(), int(mDisplay.extent().height),
                            {mStats, mFrameMs, mConverged}, mTf, mSettings, mCamera.camera());
            mTfChanged = mTfChanged || edits.tf;
            mSettingsChanged = mSettingsChanged || edits.settings;
            if (edits.camera) mCamera.set(*edits.camera);
        }
        ImGui::Render();
    }

    const ViewerOptions& mOptions;
    Display mDisplay;
    store::StoreReader mReader;
    TransferFunction mTf;
    RenderSettings mSettings;
    CameraControl mCamera;
    ControlPanel mPanel;
    ScriptPlayer mScript;
    std::unique_ptr<vk::VolumeRenderer> mRenderer;
    vk::Buffer mFrame;  ///< the window's pixels: the image on the left, the panel's column right
    /// The camera and preview level whose converged image the frame buffer holds.
    std::optional<std::pair<Camera, int>> mShown;
    Image mImage;
    RenderStats mStats;
    double mFrameMs = 0;
    fs::path mWindowShot;     ///< pending: read the next presented frame back
    int mForcedPreview = -1;  ///< -1: one coarser level while the user moves the camera
    int mScreenshots = 0;
    bool mPanelShown = true, mConverged = false, mQuit = false;
    bool mTfChanged = false, mSettingsChanged = false, mLayoutChanged = false;
};

}  // namespace

int runViewer(const ViewerOptions& options) {
    ViewerLoop loop(options);
    return loop.run();
}

}  // namespace volcast::view
