#pragma once
/// @file ControlPanel.h
/// The viewer's panel, docked beside the image: the frame's status, the transfer function's 1D
/// functions over histograms of their variables (density from the manifest; gradient magnitude
/// and the 2D histogram from the finest level of at most 4 M voxels, read once), the kind's
/// parameters, shading, the gradient estimator, and saving and loading the TF and the camera.

#include "classify/CurveEditor.h"
#include "classify/TransferFunction.h"
#include "render/Camera.h"
#include "render/RenderSettings.h"
#include "render/Renderer.h"
#include "store/Histogram2D.h"
#include "store/StoreReader.h"

#include <optional>
#include <vector>

namespace volcast::view {

/// One 1D function of the transfer function: its editor (classify/CurveEditor.h, the tested
/// model) over a histogram of its variable.
struct CurvePanel {
    CurveEditor editor;
    std::vector<float> histogram;  ///< log-scaled counts over [histMin, histMax]
    double histMin = 0, histMax = 1;
    size_t selected = CurveEditor::NONE, dragging = CurveEditor::NONE;

    /// Left click adds or picks a point and drags it, right click removes one; a colour
    /// picker edits the selected point. Returns true when the function changed.
    bool draw(const char* id, float width, float height);
};

/// What the user changed in one frame of the panel.
struct PanelEdits {
    bool tf = false;        ///< the transfer function (the renderer keeps its atlas)
    bool settings = false;  ///< the gradient estimator (compiled into the renderer: a new one)
    std::optional<Camera> camera;  ///< a camera loaded from a file
};

/// What the panel shows of the frame.
struct FrameStatus {
    const RenderStats& stats;
    double frameMs;
    bool converged;
};

class ControlPanel {
public:
    /// The panel's width in pixels beside the image.
    static constexpr int WIDTH = 360;

    ControlPanel(store::StoreReader& reader, const TransferFunction& tf);
    /// Fresh editors for a new @p tf (from a file, a preset or a script) over the same histograms.
    void reset(const TransferFunction& tf);
    /// Draws the panel as an ImGui window filling x in [@p x, @p x + WIDTH) of a window
    /// @p height pixels high, and applies the user's edits to @p tf and @p settings.
    PanelEdits draw(int x, int height, const FrameStatus& frame, TransferFunction& tf,
                    RenderSettings& settings, const Camera& camera);

private:
    CurvePanel curvePanel(const TransferFunction1D& f, double lo, double hi,
                          std::vector<float> histogram, double histMin, double histMax) const;
    void drawPresets(TransferFunction& tf, PanelEdits& edits);
    void drawFunctions(TransferFunction& tf, PanelEdits& edits);
    void drawKindParameters(TransferFunction& tf, PanelEdits& edits);
    void drawJointHistogram();
    void drawShading(TransferFunction& tf, PanelEdits& edits);
    void drawEstimator(RenderSettings& settings, PanelEdits& edits);
    void drawFiles(TransferFunction& tf, const Camera& camera, PanelEdits& edits);

    const store::StoreManifest& mManifest;
    int mHistLevel = 0;
    store::Histogram2D mJoint;
    std::vector<float> mJointScaled;
    double mValueLo = 0, mValueHi = 1, mGradientHi = 1;
    CurvePanel mData, mGradient, mCurvature;
    float mCurveWidth = 0, mCurveHeight = 0;
    char mTfPath[512] = "view-tf.json", mCameraPath[512] = "view-camera.json";
};

}  // namespace volcast::view
