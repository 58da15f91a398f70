#include "render/RenderSettings.h"

#include "classify/TransferFunction.h"
#include "core/Error.h"
#include "store/Manifest.h"

#include <algorithm>
#include <cmath>

namespace volcast {

const char* toString(GradientMode m) {
    switch (m) {
    case GradientMode::PrecomputedCd6: return "precomputed-cd6";
    case GradientMode::PrecomputedCd27: return "precomputed-cd27";
    case GradientMode::PrecomputedAdaptive: return "precomputed-adaptive";
    case GradientMode::DynamicCd6: return "dynamic-cd6";
    case GradientMode::Spherical: return "spherical";
    }
    return "?";
}

GradientMode parseGradientMode(const std::string& name) {
    for (GradientMode m : {GradientMode::PrecomputedCd6, GradientMode::PrecomputedCd27,
                           GradientMode::PrecomputedAdaptive, GradientMode::DynamicCd6,
                           GradientMode::Spherical})
        if (name == toString(m)) return m;
    fail(ErrorCategory::Usage, optionName("gradient"), ": unknown estimator '", name,
         "' (precomputed-cd6, precomputed-cd27, precomputed-adaptive, dynamic-cd6, spherical)");
}

const char* precomputedEstimator(GradientMode m) {
    switch (m) {
    case GradientMode::PrecomputedCd6: return "cd6";
    case GradientMode::PrecomputedCd27: return "cd27";
    case GradientMode::PrecomputedAdaptive: return "adaptive";
    default: return nullptr;
    }
}

void requireStoredGradient(GradientMode mode, const TransferFunction& tf,
                           const store::StoreManifest& manifest, const std::string& storeName) {
    const char* want = precomputedEstimator(mode);
    if (!want || !tf.usesGradient()) return;
    if (manifest.gradientEstimator != want || !manifest.hasChannel(store::Channel::Gradient))
        fail(ErrorCategory::Usage, storeName, ": gradient mode ", toString(mode),
             " needs a store converted with the ", want, " estimator and stored gradients (",
             optionName("gradient"), " ", want, " and ", optionName("store-gradient"),
             "; this one: the ", manifest.gradientEstimator, " estimator, ",
             manifest.hasChannel(store::Channel::Gradient) ? "gradients stored)"
                                                           : "no stored gradients)");
}

const char* toString(AtlasFormat f) {
    switch (f) {
    case AtlasFormat::Float32: return "r32f";
    case AtlasFormat::Float16: return "r16f";
    case AtlasFormat::Unorm16: return "r16";
    case AtlasFormat::Unorm8: return "r8";
    }
    return "?";
}

AtlasFormat parseAtlasFormat(const std::string& name) {
    for (AtlasFormat f : {AtlasFormat::Float32, AtlasFormat::Float16, AtlasFormat::Unorm16,
                          AtlasFormat::Unorm8})
        if (name == toString(f)) return f;
    fail(ErrorCategory::Usage, optionName("atlas-format"), ": unknown format '", name,
         "' (r32f, r16f, r16, r8)");
}

const char* toString(TextureFilter f) {
    switch (f) {
    case TextureFilter::Auto: return "auto";
    case TextureFilter::Shader: return "shader";
    case TextureFilter::Hardware: return "hardware";
    }
    return "?";
}

TextureFilter parseTextureFilter(const std::string& name) {
    for (TextureFilter f : {TextureFilter::Auto, TextureFilter::Shader, TextureFilter::Hardware})
        if (name == toString(f)) return f;
    fail(ErrorCategory::Usage, optionName("filter"), ": unknown filter '", name,
         "' (auto, shader, hardware)");
}

TextureFilter resolveFilter(TextureFilter f, AtlasFormat atlas, bool lavapipe) {
    if (f != TextureFilter::Auto) return f;
    const bool floatWeights = atlas == AtlasFormat::Float32 || atlas == AtlasFormat::Unorm16;
    return lavapipe && floatWeights ? TextureFilter::Hardware : TextureFilter::Shader;
}

double baseVoxelMm(const Affine& m) {
    double base = INFINITY;
    for (int c = 0; c < 3; ++c)
        base = std::min(base, std::sqrt(m[size_t(c)] * m[size_t(c)] + m[size_t(4 + c)] * m[size_t(4 + c)] +
                                        m[size_t(8 + c)] * m[size_t(8 + c)]));
    if (!(base > 0) || !std::isfinite(base))
        fail(ErrorCategory::Format, "index-to-world transform has a voxel edge of length ", base, " mm");
    return base;
}

RaySampling raySampling(const RenderSettings& s, double baseMm, int level,
                        std::optional<double> unitMm) {
    RaySampling r;
    r.stepMm = std::ldexp(s.stepVoxels * baseMm, level);
    r.exponent = s.opacityCorrection ? r.stepMm / unitMm.value_or(baseMm) : 1.0;
    return r;
}

SampleSpan sampleSpan(double t0, double t1, double stepMm, double jitter) {
    SampleSpan span;
    if (!(t1 >= 0) || !(t1 >= t0)) return span;
    span.first = std::ceil(std::max(t0, 0.0) / stepMm - jitter);
    span.count = int64_t(std::max(0.0, std::floor(t1 / stepMm - jitter) - span.first + 1));
    return span;
}

double shadingEpsilon(double gradientMagnitudeMax, double valueMagnitude, double minSpacingMm) {
    const double floor = 1e-3 * valueMagnitude / std::max(minSpacingMm, 1e-30);
    return 1e-4 * std::max({gradientMagnitudeMax, floor, 1e-30});
}

}  // namespace volcast
