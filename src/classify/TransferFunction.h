#pragma once
/// @file TransferFunction.h
/// Transfer functions of the paper (sections II and IV, eq. 4-8): how a sample's value,
/// gradient magnitude and curvature become colour and opacity; their JSON form; the baked
/// lookup tables the GPU samples. The GPU path and the CPU reference both use this model, so it
/// has no Vulkan in it.
///
/// Conventions. Colours are r, g, b in [0, 1], not premultiplied. Opacity a is per unit of world
/// length along the ray: the fraction of light a path of unitDistanceMm through the material
/// absorbs (VTK's ScalarOpacityUnitDistance). The unit defaults to the store's shortest level-0
/// voxel edge, so on isotropic scans opacity is per voxel; the renderer corrects each sample for
/// the length it stands for (render/RenderSettings.h), so the same tissue is as transparent per
/// millimetre along every axis of an anisotropic scan. Values are in the volume's units (HU for
/// CT, arbitrary 0..255 for MR), gradient magnitudes in units per mm.
///
/// Kinds (TransferFunction::classify), with T_d the data function, T_g the gradient function:
/// - Data1D:      T_d(value) (section II).
/// - Gradient1D:  T_g(|grad|) (eq. 4).
/// - Thresholded: value < threshold ? T_g(|grad|) : T_d(value) (section IV, Fig. 4).
/// - Weighted2D:  w_d T_d(value) + w_g T_g(|grad|) (eq. 5-6), read as follows. With the parts'
///   weighted opacities p_d = w_d a_d and p_g = w_g a_g, the opacity is p_d + p_g clamped to
///   [0, 1] and the colour is the opacity-weighted mix (p_d c_d + p_g c_g) / (p_d + p_g) (black
///   where both are 0). Eq. 6 is a sum of RGBA quadruplets; summing the colours themselves would
///   darken a feature wherever the other part is transparent (w_d c_d + w_g * 0, with w_d < 1)
///   and brighten past 1 where both are opaque, which is not what Fig. 5 shows. Weighting the
///   colours by their opacities is the sum of the parts' *premultiplied* colours, the usual
///   meaning of adding two emissive-absorptive media, and leaves a lone part's colour unchanged.
/// - Table2D:     a Kniss-style 2D table over (value, |grad|) (TransferFunction2DTable).
/// - CurvatureWeighted2D: eq. 8, T_2k = w_k k' (w_d T_d + w_g T_g): the colour is Weighted2D's,
///   the opacity is w_k k' (p_d + p_g) clamped once to [0, 1] (the unclamped sum is modulated).
///   k is eq. 7's estimate, the norm of the three dot products of normalised gradients at +-d
///   along each axis: sqrt(3) on a flat surface, less where it curves (it lies in [0, sqrt(3)]).
///   Where the gradients are small the directions are noise, and their dot product is
///   ill-conditioned (a float round-off in a gradient near zero turns it any way). Each dot
///   product is therefore the cosine between the 4-vectors (g_h, eps) and (g_l, eps):
///   (g_h . g_l + eps^2) / (sqrt(|g_h|^2 + eps^2) sqrt(|g_l|^2 + eps^2)), which is the plain
///   cosine where |g| >> eps, tends to 1 (flat) where |g| << eps, and changes by at most about
///   2 |dg| / eps for a change dg of a gradient (at |g| = eps a cosine is half-way to flat).
///   eps is CurvatureParams::flatBelow, by default the rendered level's median gradient
///   magnitude (the store records it: in a scan most voxels lie inside tissue or air, where the
///   gradient is noise). It is 0, plain eq. 7, where most voxels have no gradient at all (a
///   noise-free volume), and for stores converted before the median was recorded.
///   k' is k itself, or map(k).a (the opacity channel of CurvatureParams::map; its colour is
///   unused) when a map is given. Raw eq. 7 gives the LARGER factor to FLAT surfaces, so with
///   k' = k the flat skin would be emphasised over the curved brain, the opposite of Fig. 6(b)
///   (skin removed, brain kept). A decreasing map, e.g. k' = (sqrt(3) - k) / sqrt(3) or the
///   steeper ramp of tools/tf/mr-brain-curvature.json (1 below k = 1.5, 0 above k = 1.72),
///   reproduces the paper's intent; that is the recommended use.
///
/// All lookups are in double with no state and a fixed order of operations, so the CPU
/// reference is deterministic; 1D functions return control points' RGBA exactly at their x. A
/// NaN input evaluates like a value below the first control point (1D) or the first cell (2D);
/// a NaN curvature without a map gives opacity 0.
///
/// JSON form (strict: unknown keys, keys the type does not use, duplicate keys, wrong types,
/// non-finite or out-of-range numbers are errors naming the source and the JSON path):
/// @code
/// {
///   "type": "thresholded",            // data | gradient | thresholded | 2d-weighted |
///                                     // 2d-table | curvature            (required)
///   "description": "free text",       // optional string
///   "unitDistanceMm": 1,              // optional: the world length opacities are per (mm,
///                                     // finite, > 0); default the shortest level-0 voxel edge
///   "data":     {"domain": "absolute",  // absolute (default) | normalized | percentile:
///                                     // what x is in, see FunctionDomain (also threshold's)
///                "points": [{"x": 250, "rgba": [1, 1, 1, 0]},
///                           {"x": 600, "rgba": [1, 0.95, 0.85, 0.5]}]},
///   "gradient": {"domain": "absolute",  // likewise, over gradient magnitudes
///                "points": [{"x": 0, "rgba": [0.9, 0.6, 0.5, 0]},
///                           {"x": 300, "rgba": [0.9, 0.6, 0.5, 0.1]}]},
///   "threshold": 250,                 // thresholded only (required there)
///   "weights": {"data": 1, "gradient": 1, "curvature": 1},  // 2d-weighted and curvature;
///                                     // each optional (default 1), in [0, 100]; "curvature"
///                                     // only for type curvature
///   "table": {"valueRange": [-1000, 2000], "gradientRange": [0, 1000], "size": [2, 1],
///             "rgba": [0, 0, 0, 0,  1, 1, 1, 0.5]},  // 2d-table only: nv*ng RGBA, value fastest
///   "curvature": {"distance": 1,      // eq. 7's d in voxels of the rendered level along each
///                                     // index axis, > 0 (default 1)
///                 "flatBelow": 20,    // eps: the |grad| (units/mm, in [0, 1e30], absolute in
///                                     // every domain) around which eq. 7 turns to flat;
///                                     // default: the rendered level's median |grad|
///                 "map": {"points": [{"x": 1.5, "rgba": [1, 1, 1, 1]},
///                                    {"x": 1.72, "rgba": [1, 1, 1, 0]}]}},  // curvature only
///   "shading": {"model": "phong",     // none | phong | blinn-phong; every key optional, with
///               "ambient": 0.2, "diffuse": 0.7, "specular": 0.3,  // these defaults; in [0, 1]
///               "shininess": 32}      // in [1, 1000]
/// }
/// @endcode
/// (JSON has no comments; they are annotations here, and the example lists every key: a real
/// file holds only the parts its type uses, see tools/tf/.) A function's "points" needs at least
/// one point (one point is a constant); x strictly increasing; rgba components in [0, 1]. Required
/// parts: data: data; gradient: gradient; thresholded: data, gradient, threshold; 2d-weighted
/// and curvature: data, gradient; 2d-table: table.

#include <array>
#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <optional>
#include <string>
#include <vector>

namespace volcast {

/// Colour (0..1, not premultiplied) and opacity per unit distance (see the file comment).
struct Rgba {
    double r = 0, g = 0, b = 0, a = 0;
    bool operator==(const Rgba&) const = default;
};

/// One control point of a TransferFunction1D.
struct ControlPoint {
    double x = 0;
    Rgba rgba;
    bool operator==(const ControlPoint&) const = default;
};

/// A 1D lookup table baked from a TransferFunction1D for the GPU: size() entries of RGBA float,
/// entry i at x_i = domainMin + i (domainMax - domainMin) / (size() - 1), linear between entries,
/// clamped beyond. Sample it with u = clamp((x - domainMin) / (domainMax - domainMin), 0, 1) at
/// the normalised texel coordinate (0.5 + u (size() - 1)) / size() with linear filtering.
struct Lut1D {
    double domainMin = 0, domainMax = 1;  ///< domainMax > domainMin always
    std::vector<float> rgba;              ///< size() * 4 floats
    uint32_t size() const { return uint32_t(rgba.size() / 4); }
    /// What a GPU's linear filter returns at x, computed in double (for tests and comparisons).
    Rgba sample(double x) const;
};

/// A 1D piecewise-linear function x -> RGBA through control points (x strictly increasing),
/// constant beyond the end points. Default: one transparent black point at x = 0.
class TransferFunction1D {
public:
    TransferFunction1D() : mPoints{ControlPoint{}} {}
    /// Throws Error(Usage) unless there is at least one point, every x and component is finite,
    /// x strictly increases and components lie in [0, 1].
    explicit TransferFunction1D(std::vector<ControlPoint> points);
    /// As above; makes TransferFunction1D({{x, {r, g, b, a}}}) unambiguous.
    explicit TransferFunction1D(std::initializer_list<ControlPoint> points)
        : TransferFunction1D(std::vector<ControlPoint>(points)) {}

    /// Linear interpolation between the two control points around @p x; the end points' RGBA
    /// beyond them (and for NaN, the first point's). Exact at control points.
    Rgba evaluate(double x) const;

    double domainMin() const { return mPoints.front().x; }
    double domainMax() const { return mPoints.back().x; }
    const std::vector<ControlPoint>& points() const { return mPoints; }

    /// True when evaluate(x).a is 0 for every x in [lo, hi] (used to skip bricks). Exact with
    /// respect to evaluate(); false for a NaN or reversed range.
    bool zeroOpacityOn(double lo, double hi) const;
    /// True when the opacity is 0 everywhere.
    bool alwaysTransparent() const;

    /// A table of @p size >= 2 entries over [domainMin, domainMax] (for a single point, over
    /// [x, x + 1]): entry i is evaluate(x_i) rounded to float. Throws Error(Usage) if size < 2.
    Lut1D bake(uint32_t size) const;

    bool operator==(const TransferFunction1D&) const = default;

private:
    std::vector<ControlPoint> mPoints;
};

/// The GPU form of a TransferFunction2DTable: the same grid in float, value fastest. Sample it
/// as a 2D texture with normalised coordinates ((v - valueRange[0]) / (valueRange[1] -
/// valueRange[0]), likewise for |grad|), linear filtering and clamp-to-edge addressing.
struct Lut2D {
    std::array<double, 2> valueRange{0, 1}, gradientRange{0, 1};
    uint32_t sizeValue = 1, sizeGradient = 1;
    std::vector<float> rgba;  ///< sizeValue * sizeGradient * 4 floats, value fastest
};

/// A 2D table over (value, |gradient|) (Kniss et al.): a regular grid of nv x ng cells covering
/// valueRange x gradientRange; the RGBA of cell (i, j) holds at its centre, lookups are bilinear
/// between cell centres and clamped to the outer centres (a GPU texture's linear filter with
/// clamp-to-edge, in double). Default: one transparent cell over [0, 1] x [0, 1].
class TransferFunction2DTable {
public:
    /// Cells can be at most this many along an axis (Vulkan's guaranteed 2D image size).
    static constexpr uint32_t MAX_SIZE = 4096;

    TransferFunction2DTable() : mRgba(4, 0.0), mVisibleBefore(4, 0) {}
    /// @p rgba: sizeValue * sizeGradient * 4 numbers, value fastest. Throws Error(Usage) unless
    /// ranges are finite with lo < hi, sizes are in [1, MAX_SIZE], rgba has the right length
    /// and every component is finite and in [0, 1].
    TransferFunction2DTable(std::array<double, 2> valueRange, std::array<double, 2> gradientRange,
                            uint32_t sizeValue, uint32_t sizeGradient, std::vector<double> rgba);

    Rgba lookup(double value, double gradientMagnitude) const;
    /// The stored RGBA of cell (i, j) (i along value).
    Rgba cell(uint32_t i, uint32_t j) const;

    const std::array<double, 2>& valueRange() const { return mValueRange; }
    const std::array<double, 2>& gradientRange() const { return mGradientRange; }
    uint32_t sizeValue() const { return mSizeValue; }
    uint32_t sizeGradient() const { return mSizeGradient; }
    const std::vector<double>& rgba() const { return mRgba; }

    /// True when lookup(v, g).a is 0 for every v in [vLo, vHi] and g in [gLo, gHi]: every cell a
    /// lookup in the range can weight is transparent. @p marginCells more cells on each side are
    /// included (for GPU sampling, whose coordinate rounding differs). False for NaN or reversed
    /// ranges.
    bool zeroOpacityOn(double vLo, double vHi, double gLo, double gHi,
                       uint32_t marginCells = 0) const;

    Lut2D bake() const;

    bool operator==(const TransferFunction2DTable&) const = default;

private:
    std::array<double, 2> mValueRange{0, 1}, mGradientRange{0, 1};
    uint32_t mSizeValue = 1, mSizeGradient = 1;
    std::vector<double> mRgba;
    // Summed-area table of cells with non-zero opacity, (nv + 1) x (ng + 1): entry (i, j) counts
    // the visible cells (i' < i, j' < j), so zeroOpacityOn is O(1) for any range of cells.
    std::vector<uint32_t> mVisibleBefore;
};

/// The numeric values reach the shaders (specialization constants): append, never reorder.
enum class TfKind {
    Data1D = 0,
    Gradient1D = 1,
    Thresholded = 2,
    Weighted2D = 3,
    Table2D = 4,
    CurvatureWeighted2D = 5,
};

/// "data", "gradient", "thresholded", "2d-weighted", "2d-table", "curvature" (the JSON names).
const char* toString(TfKind kind);

/// Local illumination applied by the renderer to classified samples (gradient as the normal).
struct ShadingParams {
    enum class Model { None = 0, Phong = 1, BlinnPhong = 2 };  ///< values reach the shaders
    Model model = Model::Phong;
    double ambient = 0.2;   ///< [0, 1]
    double diffuse = 0.7;   ///< [0, 1]
    double specular = 0.3;  ///< [0, 1]
    double shininess = 32;  ///< [1, 1000]
    bool operator==(const ShadingParams&) const = default;
};

/// "none", "phong", "blinn-phong".
const char* toString(ShadingParams::Model model);

/// Eq. 7's parameters and the optional curvature map of eq. 8 (see the file comment).
struct CurvatureParams {
    double distance = 1.0;  ///< eq. 7's d, in voxels of the rendered level (> 0)
    /// Eq. 7's eps (units per mm, absolute in every domain): gradients well below it count as
    /// flat (see the file comment); unset: the median gradient magnitude of the rendered level.
    std::optional<double> flatBelow;
    /// When set, k' = map(k).a replaces k in eq. 8 (the map's colours are unused).
    std::optional<TransferFunction1D> map;
    bool operator==(const CurvatureParams&) const = default;
};

/// What the x of a data or gradient function's control points (and a thresholded function's
/// threshold) are measured in. Absolute: the scan's own units (HU, or units per mm for
/// gradient magnitudes). Normalized: [0, 1] over the store's value range [lo, hi] (data), or
/// fractions of (hi - lo) per mm (gradient: a scan with 16 times the values has 16 times the
/// gradients; the range is the observed one, so one outlying voxel moves every point).
/// Percentile: [0, 100], percentiles of the store's values (every voxel, from its 256-bin
/// histogram) or of its level-0 gradient magnitudes (the voxels that are not background). A
/// percentile range that holds a single value maps its points onto that value, a minimal
/// distance apart: a step. The last two make one
/// function portable across scans of different ranges (8-bit and 12-bit MR); a renderer binds
/// them to a store (resolveDomains) before classifying.
enum class FunctionDomain { Absolute, Normalized, Percentile };
/// "absolute", "normalized", "percentile" (the JSON names).
const char* toString(FunctionDomain d);

/// What FunctionDomain::Normalized and Percentile are relative to, for one store.
struct DomainScales {
    std::array<double, 2> valueRange{0, 1};
    std::vector<double> valuePercentiles;     ///< 0, 1, ..., 100 (101 values)
    std::vector<double> gradientPercentiles;  ///< 0, 1, ..., 100 (101 values), of level 0
};

/// The baked tables of a TransferFunction for the GPU (the scalar parameters stay in it).
struct BakedTransferFunction {
    Lut1D data, gradient;
    std::optional<Lut1D> curvatureMap;  ///< set when the function has a curvature map
    Lut2D table;
};

/// A complete classification: the kind, its parts and the shading. A plain value: the parts a
/// kind does not use keep their defaults after parsing and are ignored by classify. Weights are
/// meant to lie in [0, 100] (parseTransferFunction enforces it); classify clamps its opacity.
class TransferFunction {
public:
    TfKind kind = TfKind::Data1D;
    std::string description;      ///< free text from the JSON, round-tripped, otherwise unused
    /// The world length (mm) opacities are per; unset: the store's shortest level-0 voxel edge.
    std::optional<double> unitDistanceMm;
    TransferFunction1D data;      ///< T_d over the value
    TransferFunction1D gradient;  ///< T_g over the gradient magnitude (units per mm)
    FunctionDomain dataDomain = FunctionDomain::Absolute;      ///< of data and threshold
    FunctionDomain gradientDomain = FunctionDomain::Absolute;  ///< of gradient
    double threshold = 0;         ///< Thresholded: values below use T_g
    double wData = 1, wGradient = 1, wCurvature = 1;  ///< eq. 6 and 8's w_d, w_g, w_k
    TransferFunction2DTable table;
    CurvatureParams curvature;
    ShadingParams shading;

    /// Classification of one sample: @p value, @p gradientMagnitude (units/mm) and the
    /// @p curvature k of eq. 7 (ignored unless usesCurvature()). See the file comment for each
    /// kind. Opacity is in [0, 1]; colour in [0, 1].
    Rgba classify(double value, double gradientMagnitude, double curvature) const;

    /// True when every domain is absolute (classify, bake and transparentOver need that:
    /// resolveDomains makes it so).
    bool absolute() const {
        return dataDomain == FunctionDomain::Absolute && gradientDomain == FunctionDomain::Absolute;
    }

    /// Whether the kind has a data function T_d (Data1D, Thresholded and the weighted 2D kinds).
    bool hasDataFunction() const { return kind != TfKind::Gradient1D && kind != TfKind::Table2D; }
    /// Whether the kind has a gradient function T_g (all but Data1D and Table2D).
    bool hasGradientFunction() const { return kind != TfKind::Data1D && kind != TfKind::Table2D; }
    /// Whether classify depends on the gradient magnitude (not for Data1D, nor for Weighted2D
    /// and CurvatureWeighted2D with wGradient == 0).
    bool usesGradientMagnitude() const;
    /// Whether classify depends on the curvature (CurvatureWeighted2D only).
    bool usesCurvature() const;
    /// Whether the renderer shades samples (shading.model != None; needs the gradient vector).
    bool usesShading() const { return shading.model != ShadingParams::Model::None; }
    /// Whether a renderer needs the gradient at a sample at all (its magnitude, shading or
    /// curvature).
    bool usesGradient() const {
        return usesGradientMagnitude() || usesShading() || usesCurvature();
    }

    /// True when every sample whose value lies in [vLo, vHi] and gradient magnitude in
    /// [gLo, gHi] is fully transparent whatever its curvature; bricks with such ranges are never
    /// loaded. Conservative: never true when classify could give a non-zero opacity there (it
    /// is exact for the 1D and table parts; curvature only counts when it is 0 for every k or
    /// w_k = 0). With @p lutSize > 0 it is also conservative for bake(lutSize) sampled in float
    /// on the GPU: 1D ranges (and the threshold) are widened by two LUT entry spacings and the
    /// 2D table's cell range by one cell. False for NaN or reversed ranges.
    bool transparentOver(double vLo, double vHi, double gLo, double gHi,
                         uint32_t lutSize = 0) const;

    /// Baked tables for the GPU: the 1D functions (and curvature map) as Lut1D of @p lutSize
    /// entries over their own domains, the 2D table as is. Throws Error(Usage) if lutSize < 2.
    BakedTransferFunction bake(uint32_t lutSize) const;

    bool operator==(const TransferFunction&) const = default;
};

/// @p tf with every domain absolute: normalized and percentile control points (and the
/// threshold) mapped through @p scales (percentiles interpolated linearly between whole
/// percentiles). Points that map onto the same value (a percentile range holding one value)
/// are kept in order a minimal distance apart. Throws Error(Usage) when @p scales lacks
/// percentiles that @p tf needs.
TransferFunction resolveDomains(const TransferFunction& tf, const DomainScales& scales);

/// Parses the JSON form (see the file comment). Throws Error(Input) whose message starts with
/// @p sourceName and names the JSON path of the problem, e.g.
/// `bone.json: data.points[2].x: control points must increase (300 after 400)`; for bad syntax
/// it carries the parser's line and column.
TransferFunction parseTransferFunction(const std::string& jsonText, const std::string& sourceName);

/// Reads and parses @p file (its path names it in errors). Throws Error(Io) if it cannot be
/// read, Error(Input) as parseTransferFunction.
TransferFunction loadTransferFunction(const std::filesystem::path& file);

/// The JSON form of @p tf with only the parts its kind uses (and shading), numbers written to
/// round-trip exactly: parseTransferFunction(toJson(tf), ...) == tf for any parsed tf.
std::string toJson(const TransferFunction& tf);

}  // namespace volcast
