#pragma once
/// @file RenderSettings.h
/// What both renderers (Vulkan and the CPU reference) are asked to do, and the sampling
/// contract they share. Lengths along rays are world lengths (mm), so a scan renders with the
/// same optical depth per millimetre in every direction, whatever its voxel shape:
///  - A frame renders one pyramid level (`lod`, see stream/Lod.h). Index space is that level's
///    voxel coordinates (voxel centres at integers); the volume is the box
///    [-0.5, dims - 0.5]^3 and values are trilinear over voxels clamped to the edge.
///  - A ray is the camera's world ray o + s u (u unit length, s in mm). In index space it is
///    W(o) + s L(u), W the level's world-to-index map and L its linear part, so s stays the
///    world distance through anisotropic, tilted and sheared maps alike. Samples lie at
///    s = (k + j) * stepMm (k integer, s >= 0), inside the box, so the same samples are taken
///    whatever the bricking; j is 0, or with jitter on, jitterOffset(px, py) in [0, 1): a
///    fixed per-pixel offset that turns the wood-grain rings of regular sampling into fine
///    noise, deterministically.
///  - The step: stepMm = stepVoxels * baseVoxelMm * 2^level (raySampling). `--step` counts
///    voxels of the shortest level-0 voxel edge (baseVoxelMm); a coarse level steps
///    proportionally further, the same number of steps per level voxel.
///  - Opacity: a transfer function's opacity a is per unit of world length along the ray, its
///    unitDistanceMm (default baseVoxelMm, so that on isotropic scans opacity is per voxel).
///    Each sample is corrected for the length it stands for: a' = 1 - (1 - a)^e with
///    e = stepMm / unit, so the optical depth of a path is its length over the unit, from
///    every direction and at every level.
///  - Front-to-back compositing of premultiplied colour, stopping once alpha >= ertThreshold;
///    the result is composited over the background colour.
///  - Lengths around a sample are in index space, voxels of the rendered level along each index
///    axis: the gradient distance d (eq. 2), the sphere radius r (eq. 3) and the curvature
///    distance (eq. 7); the estimates are carried to world gradients by the covector map
///    (exact for linear fields through any affine map), and shading normals are world-space.
///    The level choice compares world lengths (pixel footprint against voxel size, Lod.h).

#include "render/Camera.h"
#include "render/Geometry.h"

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>

namespace volcast {

struct TransferFunction;
namespace store {
struct StoreManifest;
}

enum class GradientMode {
    PrecomputedCd6,   ///< the store's gradient channel (converted with --gradient cd6)
    PrecomputedCd27,  ///< the store's gradient channel (converted with --gradient cd27)
    DynamicCd6,       ///< eq. 2 on the trilinear reconstruction at distance d
    Spherical,        ///< eq. 3: n samples at radius r, least-squares normalised
    PrecomputedAdaptive,  ///< the store's gradient channel (converted with --gradient adaptive)
};

const char* toString(GradientMode m);
/// "precomputed-cd6", "precomputed-cd27", "precomputed-adaptive", "dynamic-cd6", "spherical";
/// Error(Usage) otherwise.
GradientMode parseGradientMode(const std::string& name);
/// The converter's estimator a precomputed mode reads ("cd6", "cd27", "adaptive"), or null
/// for the on-the-fly modes.
const char* precomputedEstimator(GradientMode m);
/// Throws Error(Usage) naming @p storeName when rendering @p tf with gradient mode @p mode
/// reads the store's gradient channel (a precomputed mode and a TF that uses the gradient) and
/// @p manifest holds none from that mode's estimator.
void requireStoredGradient(GradientMode mode, const TransferFunction& tf,
                           const store::StoreManifest& manifest, const std::string& storeName);

/// How the GPU reconstructs between voxels (the reference always interpolates in double).
enum class TextureFilter {
    Auto,      ///< Hardware where the texture unit filters in float (see resolveFilter), else Shader
    Shader,    ///< eight texel fetches, float weights: exact and bricking-invariant
    Hardware,  ///< the texture unit's linear filter: faster on GPUs, weights may be quantised
};
const char* toString(TextureFilter f);
/// "auto", "shader", "hardware"; Error(Usage) otherwise.
TextureFilter parseTextureFilter(const std::string& name);

/// How the GPU atlas stores density (the reference always reads the store's float32 values).
/// Below 32 bits, values are stored as (v - lo) / (hi - lo) over the store's value range and
/// mapped back in the shader: 16-bit unorm quantises to (hi - lo) / 65535, 8-bit to / 255,
/// half floats to about 1/2048 relative. Smaller texels mean less memory and bandwidth.
enum class AtlasFormat { Float32, Float16, Unorm16, Unorm8 };
const char* toString(AtlasFormat f);
/// "r32f", "r16f", "r16", "r8"; Error(Usage) otherwise.
AtlasFormat parseAtlasFormat(const std::string& name);

/// The filter Auto stands for. lavapipe filters r32f and r16 texels with float weights: its
/// texture unit gives the shader filter's image to float round-off (max abs 8e-6 on
/// Marschner-Lobb) at about 0.75x the time, and stays within the GPU-vs-reference bounds on
/// the real scans of tests/integration/TestAccuracy.cpp for every TF kind and estimator tested
/// there (curvature thanks to its flat-gradient regularisation), so Auto takes it there. It quantises r8 (max abs
/// 0.047) and r16f (0.0017), GPUs quantise the weights themselves (8 bits on common hardware),
/// and other CPU implementations were not measured, so everywhere else Auto keeps the exact
/// shader filter.
TextureFilter resolveFilter(TextureFilter f, AtlasFormat atlas, bool lavapipe);

/// lod: the level rule of stream/Lod.h (voxels no larger than a pixel) instead of a level.
constexpr int LOD_AUTO = -1;

/// The defaults are those of `volcast render` (the CLI takes them from here).
struct RenderSettings {
    int width = 512, height = 512;
    Camera camera;
    double stepVoxels = 0.5;         ///< in baseVoxelMm * 2^level (see the contract above)
    GradientMode gradient = GradientMode::DynamicCd6;
    double gradientDistance = 1.0;   ///< d of eq. 2 (voxels of the rendered level, per index axis)
    int sphereSamples = 16;          ///< n of eq. 3
    double sphereRadius = 1.0;       ///< r of eq. 3 (voxels of the rendered level, index space)
    double ertThreshold = 0.99;      ///< early ray termination
    std::array<double, 4> background{0, 0, 0, 0};  ///< straight RGBA under the volume
    TextureFilter filter = TextureFilter::Auto;
    bool jitter = false;             ///< per-pixel sample offset (see jitterOffset)
    int lod = LOD_AUTO;              ///< pyramid level, or LOD_AUTO (stream/Lod.h's rule)
    AtlasFormat atlasFormat = AtlasFormat::Float32;  ///< GPU only
    /// Off: TF opacities are taken per sample, whatever the step (what a renderer without
    /// opacity correction does; for benchmarks that measure what the correction buys).
    bool opacityCorrection = true;
    /// GPU only: skip cells of 8^3 or more voxels inside resident bricks that are transparent
    /// under the TF (the image is the same; off for tests and benchmarks of what it saves).
    /// Off, the skip map still holds the bricks the TF hides.
    bool cellSkipping = true;
};

/// The world length (mm) that steps are counted in, and the default opacity unit: the
/// shortest edge of a level-0 voxel, i.e. the smallest norm of the columns of the linear part
/// of @p level0IndexToWorld (the smallest spacing of an axis-aligned scan; through a tilted
/// or sheared map, the world length of one step along each index axis).
double baseVoxelMm(const Affine& level0IndexToWorld);

/// How a frame samples its rays (the contract above).
struct RaySampling {
    double stepMm = 0;    ///< world distance between samples
    double exponent = 1;  ///< opacity-correction exponent stepMm / unit (1 without correction)
};

/// The sampling of a frame of @p s at @p level of a store whose baseVoxelMm is @p baseMm,
/// with opacity per @p unitMm of world length (a transfer function's unitDistanceMm; unset:
/// per @p baseMm).
RaySampling raySampling(const RenderSettings& s, double baseMm, int level,
                        std::optional<double> unitMm);

/// Where a ray's samples lie: at s = (first + i + j) stepMm for i = 0 .. count - 1, the
/// samples of the contract above with max(t0, 0) <= s <= t1 for a ray inside the box over
/// [t0, t1] (mm along it; t0 < 0 when the eye is inside). count is 0 when it misses.
struct SampleSpan {
    double first = 0;  ///< k of the first sample (an integer)
    int64_t count = 0;
};
SampleSpan sampleSpan(double t0, double t1, double stepMm, double jitter);

/// The deterministic jitter of pixel (px, py), in [0, 1): a PCG hash of the pixel index.
inline double jitterOffset(int px, int py) {
    uint32_t h = uint32_t(px) * 0x9E3779B1u ^ uint32_t(py) * 0x85EBCA77u;
    h = h * 747796405u + 2891336453u;
    h = ((h >> ((h >> 28u) + 4u)) ^ h) * 277803737u;
    h = (h >> 22u) ^ h;
    return double(h) / 4294967296.0;
}

/// The gradient magnitude below which shading fades out (w = |g|^2 / (|g|^2 + eps^2)): 1e-4 of
/// the data's largest gradient magnitude, floored by a value-scale term so that a flat volume
/// (largest magnitude 0) does not shade round-off. Both renderers use it.
double shadingEpsilon(double gradientMagnitudeMax, double valueMagnitude, double minSpacingMm);

}  // namespace volcast
