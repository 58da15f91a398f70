#include "view/ControlPanel.h"

#include "core/Error.h"
#include "core/Log.h"
#include "core/OutputPath.h"
#include "render/StoreTransferFunction.h"
#include "view/Presets.h"

#include <imgui.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <utility>

namespace volcast::view {
namespace {

/// Log counts scaled to [0, 1] (histograms span orders of magnitude).
std::vector<float> logScaled(const std::vector<int64_t>& counts) {
    double peak = 1;
    for (int64_t c : counts) peak = std::max(peak, std::log1p(double(c)));
    std::vector<float> out;
    for (int64_t c : counts) out.push_back(float(std::log1p(double(c)) / peak));
    return out;
}

/// The finest level of at most 4 M voxels: the 2D histogram reads it once, in full.
int histogramLevel(const store::StoreManifest& m) {
    int level = int(m.levels.size()) - 1;
    while (level > 0 && m.levels[size_t(level - 1)].layout.voxelCount() <= (int64_t(1) << 22))
        --level;
    return level;
}

std::vector<int64_t> gradientCounts(const store::Histogram2D& joint) {
    std::vector<int64_t> counts(size_t(joint.binsGradient), 0);
    for (int g = 0; g < joint.binsGradient; ++g)
        for (int v = 0; v < joint.binsValue; ++v) counts[size_t(g)] += joint.at(v, g);
    return counts;
}

// Eq. 7's curvature lies in [0, sqrt(3)] (sqrt(3) on flat surfaces): its map's axis.
const double CURVATURE_MAX = std::sqrt(3.0);
TransferFunction1D identityCurvatureMap() {
    return TransferFunction1D({{0.0, {1, 1, 1, 0}}, {CURVATURE_MAX, {1, 1, 1, 1}}});
}

void writeText(const std::filesystem::path& path, const std::string& text) {
    writeTextFile(path, text + "\n", true);
}

/// A path with save and load buttons; a failed load is reported and the view kept.
void fileRow(const char* label, char* path, size_t size, const std::function<void()>& save,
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
}

}  // namespace

namespace {

/// A curve's screen mapping: the function's x over [lo, hi] across, opacity up.
struct CurveCanvas {
    ImVec2 origin, size;
    double lo, hi;
    ImVec2 toScreen(double x, double a) const {
        return ImVec2(origin.x + float((x - lo) / (hi - lo)) * size.x,
                      origin.y + float(1 - a) * size.y);
    }
    /// The function coordinates (x, opacity) under the mouse.
    std::pair<double, double> mouse() const {
        const ImVec2 m = ImGui::GetIO().MousePos;
        return {lo + (m.x - origin.x) / size.x * (hi - lo),
                std::clamp(1.0 - (m.y - origin.y) / size.y, 0.0, 1.0)};
    }
};

/// The histogram, the function's opacity as a polyline and its points in their colours.
void drawCurve(const CurvePanel& p, const CurveCanvas& c) {
    ImDrawList* draw = ImGui::GetWindowDrawList();
    draw->AddRectFilled(c.origin, ImVec2(c.origin.x + c.size.x, c.origin.y + c.size.y),
                        IM_COL32(20, 20, 20, 200));
    const double binWidth =
        (p.histMax - p.histMin) / double(std::max<size_t>(p.histogram.size(), 1));
    for (size_t i = 0; i < p.histogram.size(); ++i) {
        const ImVec2 top = c.toScreen(p.histMin + binWidth * double(i), p.histogram[i]);
        const ImVec2 bottom = c.toScreen(p.histMin + binWidth * double(i + 1), 0);
        draw->AddRectFilled(top, ImVec2(std::max(bottom.x, top.x + 1), bottom.y),
                            IM_COL32(90, 90, 90, 255));
    }
    const auto& pts = p.editor.points();
    for (size_t i = 0; i + 1 < pts.size(); ++i)
        draw->AddLine(c.toScreen(pts[i].x, pts[i].rgba.a),
                      c.toScreen(pts[i + 1].x, pts[i + 1].rgba.a), IM_COL32(255, 255, 255, 255), 2);
    for (size_t i = 0; i < pts.size(); ++i) {
        const auto& rgba = pts[i].rgba;
        const float r = i == p.selected ? 7.0f : 5.0f;
        const ImVec2 at = c.toScreen(pts[i].x, rgba.a);
        draw->AddCircleFilled(
            at, r, IM_COL32(int(rgba.r * 255), int(rgba.g * 255), int(rgba.b * 255), 255));
        draw->AddCircle(at, r, IM_COL32(255, 255, 255, 255));
    }
}

}  // namespace

bool CurvePanel::draw(const char* id, float width, float height) {
    ImGui::PushID(id);
    const CurveCanvas canvas{ImGui::GetCursorScreenPos(), ImVec2(width, height), editor.lo(),
                             editor.hi()};
    ImGui::InvisibleButton("curve", canvas.size,
                           ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight);
    drawCurve(*this, canvas);
    bool changed = false;
    const auto [mx, ma] = canvas.mouse();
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
    const auto& pts = editor.points();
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

ControlPanel::ControlPanel(store::StoreReader& reader, const TransferFunction& tf)
    : mManifest(reader.manifest()),
      mHistLevel(histogramLevel(mManifest)),
      mJoint(store::histogram2D(reader, mHistLevel, 128, 64)),
      mJointScaled(logScaled(mJoint.counts)),
      mValueLo(mManifest.valueRange[0]),
      mValueHi(mManifest.valueRange[1] > mValueLo ? mManifest.valueRange[1] : mValueLo + 1),
      mGradientHi(mJoint.gradientRange[1] > 0 ? mJoint.gradientRange[1] : 1),
      mData(curvePanel(tf.data, mValueLo, mValueHi, logScaled(mManifest.histogram.counts),
                       mManifest.histogram.min, mManifest.histogram.max)),
      mGradient(curvePanel(tf.gradient, 0, mGradientHi, logScaled(gradientCounts(mJoint)),
                           mJoint.gradientRange[0], mJoint.gradientRange[1])),
      mCurvature(curvePanel(tf.curvature.map.value_or(identityCurvatureMap()), 0, CURVATURE_MAX, {},
                            0, 1)) {}

CurvePanel ControlPanel::curvePanel(const TransferFunction1D& f, double lo, double hi,
                                    std::vector<float> histogram, double histMin,
                                    double histMax) const {
    return CurvePanel{CurveEditor(f, std::min(lo, f.domainMin()), std::max(hi, f.domainMax())),
                      std::move(histogram), histMin, histMax};
}

void ControlPanel::reset(const TransferFunction& tf) {
    mCurvature =
        curvePanel(tf.curvature.map.value_or(identityCurvatureMap()), 0, CURVATURE_MAX, {}, 0, 1);
    mData = curvePanel(tf.data, mValueLo, mValueHi, mData.histogram, mData.histMin, mData.histMax);
    mGradient = curvePanel(tf.gradient, 0, mGradientHi, mGradient.histogram, mGradient.histMin,
                           mGradient.histMax);
}

PanelEdits ControlPanel::draw(int x, int height, const FrameStatus& frame, TransferFunction& tf,
                              RenderSettings& settings, const Camera& camera) {
    PanelEdits edits;
    ImGui::SetNextWindowPos(ImVec2(float(x), 0));
    ImGui::SetNextWindowSize(ImVec2(float(WIDTH), float(height)));
    ImGui::Begin("volcast (h hides)", nullptr,
                 ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoResize | ImGuiWindowFlags_NoCollapse);
    ImGui::PushItemWidth(-170.0f);  // widgets leave room for their labels on the right
    const RenderStats& s = frame.stats;
    ImGui::Text("level %d  bricks %lld resident, %lld requested", s.level,
                (long long)s.bricksResident, (long long)s.bricksRequested);
    ImGui::Text("atlas %lld/%lld slots  frame %.0f ms  passes %d", (long long)s.bricksResident,
                (long long)s.atlasSlots, frame.frameMs, s.passes);
    ImGui::Text("%s", frame.converged ? "converged" : "streaming...");
    mCurveWidth = ImGui::GetContentRegionAvail().x;  // inside the padding and any scroll bar
    mCurveHeight = std::clamp(0.2f * float(height), 50.0f, 110.0f);
    if (ImGui::CollapsingHeader("Transfer function", ImGuiTreeNodeFlags_DefaultOpen)) {
        drawPresets(tf, edits);
        drawFunctions(tf, edits);
        drawKindParameters(tf, edits);
        drawShading(tf, edits);
    }
    if (ImGui::CollapsingHeader("Gradient estimator")) drawEstimator(settings, edits);
    if (ImGui::CollapsingHeader("Files")) drawFiles(tf, camera, edits);
    ImGui::PopItemWidth();
    ImGui::End();
    return edits;
}

void ControlPanel::drawPresets(TransferFunction& tf, PanelEdits& edits) {
    if (ImGui::BeginCombo("preset", "choose...")) {
        for (const Embedded& p : EMBEDDED)
            if (ImGui::Selectable(p.name)) {
                tf = bindToStore(parseTransferFunction(p.text, p.name), mManifest);
                reset(tf);
                edits.tf = true;
            }
        ImGui::EndCombo();
    }
    ImGui::Text("type: %s", toString(tf.kind));
}

void ControlPanel::drawFunctions(TransferFunction& tf, PanelEdits& edits) {
    const float cw = mCurveWidth, ch = mCurveHeight;
    if (tf.hasDataFunction()) {
        ImGui::TextDisabled("data T_d (density; left: add/drag, right: remove)");
        if (mData.draw("data", cw, ch)) tf.data = mData.editor.function(), edits.tf = true;
    }
    if (tf.hasGradientFunction()) {
        ImGui::TextDisabled("gradient T_g (|gradient| per mm)");
        if (mGradient.draw("gradient", cw, ch))
            tf.gradient = mGradient.editor.function(), edits.tf = true;
    }
    if (tf.kind == TfKind::CurvatureWeighted2D) {
        // Without a map eq. 8 uses k itself; ticking the box starts from that ramp.
        bool useMap = tf.curvature.map.has_value();
        if (ImGui::Checkbox("curvature map k' = map(k) (opacity)", &useMap)) {
            tf.curvature.map = useMap ? std::optional(mCurvature.editor.function()) : std::nullopt;
            edits.tf = true;
        }
        if (useMap && mCurvature.draw("curvature", cw, ch * 0.7f))
            tf.curvature.map = mCurvature.editor.function(), edits.tf = true;
        float dk = float(tf.curvature.distance);
        if (ImGui::SliderFloat("curvature d (voxels)", &dk, 0.25f, 4.0f))
            tf.curvature.distance = dk, edits.tf = true;
    }
}

void ControlPanel::drawKindParameters(TransferFunction& tf, PanelEdits& edits) {
    if (tf.kind == TfKind::Thresholded) {
        float t = float(tf.threshold);
        if (ImGui::SliderFloat("threshold", &t, float(mValueLo), float(mValueHi)))
            tf.threshold = t, edits.tf = true;
    }
    if (tf.kind == TfKind::Weighted2D || tf.kind == TfKind::CurvatureWeighted2D) {
        float wd = float(tf.wData), wg = float(tf.wGradient), wk = float(tf.wCurvature);
        if (ImGui::SliderFloat("w_d", &wd, 0, 10)) tf.wData = wd, edits.tf = true;
        if (ImGui::SliderFloat("w_g", &wg, 0, 10)) tf.wGradient = wg, edits.tf = true;
        if (tf.kind == TfKind::CurvatureWeighted2D && ImGui::SliderFloat("w_k", &wk, 0, 10))
            tf.wCurvature = wk, edits.tf = true;
    }
    if (tf.kind == TfKind::Weighted2D || tf.kind == TfKind::Table2D ||
        tf.kind == TfKind::CurvatureWeighted2D)
        drawJointHistogram();
}

/// The joint histogram (Kniss et al.): density across, |gradient| up.
void ControlPanel::drawJointHistogram() {
    ImGui::TextDisabled("density x |gradient| histogram (level %d)", mHistLevel);
    const float cw = mCurveWidth, ch = mCurveHeight;
    const ImVec2 o = ImGui::GetCursorScreenPos();
    ImGui::Dummy(ImVec2(cw, ch));
    ImDrawList* draw = ImGui::GetWindowDrawList();
    const float bw = cw / float(mJoint.binsValue), bh = ch / float(mJoint.binsGradient);
    for (int g = 0; g < mJoint.binsGradient; ++g)
        for (int v = 0; v < mJoint.binsValue; ++v) {
            const int c = int(255 * mJointScaled[size_t(g) * size_t(mJoint.binsValue) + size_t(v)]);
            if (c == 0) continue;
            const ImVec2 lo(o.x + bw * float(v), o.y + ch - bh * float(g + 1));
            draw->AddRectFilled(lo, ImVec2(lo.x + bw, lo.y + bh), IM_COL32(c, c, c, 255));
        }
}

void ControlPanel::drawShading(TransferFunction& tf, PanelEdits& edits) {
    // Opacity is per this world length along the ray (ParaView's and Slicer's scalar opacity
    // unit distance); unset, the shortest voxel edge.
    const double baseMm = baseVoxelMm(mManifest.levels[0].indexToWorld);
    float unit = float(tf.unitDistanceMm.value_or(baseMm));
    if (ImGui::SliderFloat("opacity unit (mm)", &unit, float(baseMm / 16), float(baseMm * 64),
                           "%.3g", ImGuiSliderFlags_Logarithmic))
        tf.unitDistanceMm = std::max(double(unit), baseMm / 16), edits.tf = true;
    int model = int(tf.shading.model);
    const char* models[] = {"none", "phong", "blinn-phong"};
    if (ImGui::Combo("shading", &model, models, 3))
        tf.shading.model = ShadingParams::Model(model), edits.tf = true;
    if (tf.shading.model == ShadingParams::Model::None) return;
    float k[4] = {float(tf.shading.ambient), float(tf.shading.diffuse), float(tf.shading.specular),
                  float(tf.shading.shininess)};
    if (ImGui::SliderFloat3("ambient/diffuse/specular", k, 0, 1)) edits.tf = true;
    if (ImGui::SliderFloat("shininess", &k[3], 1, 200)) edits.tf = true;
    tf.shading.ambient = k[0], tf.shading.diffuse = k[1], tf.shading.specular = k[2];
    tf.shading.shininess = k[3];
}

void ControlPanel::drawEstimator(RenderSettings& settings, PanelEdits& edits) {
    std::vector<GradientMode> modes{GradientMode::DynamicCd6, GradientMode::Spherical};
    if (mManifest.hasChannel(store::Channel::Gradient))
        modes.insert(modes.begin(),
                     parseGradientMode(std::string("precomputed-") + mManifest.gradientEstimator));
    int current = 0;
    for (size_t i = 0; i < modes.size(); ++i)
        if (modes[i] == settings.gradient) current = int(i);
    if (ImGui::BeginCombo("estimator", toString(modes[size_t(current)]))) {
        for (size_t i = 0; i < modes.size(); ++i)
            if (ImGui::Selectable(toString(modes[i]), int(i) == current))
                settings.gradient = modes[i], edits.settings = true;
        ImGui::EndCombo();
    }
    float d = float(settings.gradientDistance), r = float(settings.sphereRadius);
    int n = settings.sphereSamples;
    if (settings.gradient == GradientMode::DynamicCd6 &&
        ImGui::SliderFloat("d (voxels)", &d, 0.25f, 4.0f))
        settings.gradientDistance = d, edits.settings = true;
    if (settings.gradient == GradientMode::Spherical) {
        if (ImGui::SliderInt("n", &n, 2, 64))
            settings.sphereSamples = std::max(2, n & ~1), edits.settings = true;
        if (ImGui::SliderFloat("r (voxels)", &r, 0.25f, 4.0f))
            settings.sphereRadius = r, edits.settings = true;
    }
}

void ControlPanel::drawFiles(TransferFunction& tf, const Camera& camera, PanelEdits& edits) {
    fileRow(
        "TF", mTfPath, sizeof mTfPath, [&] { writeText(mTfPath, toJson(tf)); },
        [&] {
            tf = bindToStore(loadTransferFunction(mTfPath), mManifest);
            reset(tf);
            edits.tf = true;
        });
    fileRow(
        "camera", mCameraPath, sizeof mCameraPath, [&] { writeText(mCameraPath, toJson(camera)); },
        [&] { edits.camera = loadCamera(mCameraPath); });
}

}  // namespace volcast::view
