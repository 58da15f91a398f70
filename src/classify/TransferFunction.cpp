#include "classify/TransferFunction.h"

#include "core/Error.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <set>
#include <sstream>
#include <string_view>

namespace volcast {

namespace {

double clamp01(double v) {
    return !(v > 0) ? 0.0 : v < 1 ? v : 1.0;
}  // NaN -> 0

double lerp(double a, double b, double t) {
    return a + t * (b - a);
}  // exact at t = 0

Rgba lerp(const Rgba& a, const Rgba& b, double t) {
    return {clamp01(lerp(a.r, b.r, t)), clamp01(lerp(a.g, b.g, t)), clamp01(lerp(a.b, b.b, t)),
            clamp01(lerp(a.a, b.a, t))};
}

/// Shortest text that reads back as @p v (for messages).
std::string num(double v) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

bool finite(double v) {
    return std::isfinite(v);
}

/// Eq. 6 as documented in the header: opacity-weighted colour, unclamped summed opacity.
Rgba weightedSum(const Rgba& d, double wd, const Rgba& g, double wg, double& opacity) {
    const double pd = wd * d.a, pg = wg * g.a;
    opacity = pd + pg;
    if (!(opacity > 0)) return {0, 0, 0, 0};
    // A lone part keeps its colour exactly; otherwise a lerp by the gradient part's share.
    if (pg == 0) return {d.r, d.g, d.b, 0};
    if (pd == 0) return {g.r, g.g, g.b, 0};
    const double t = pg / opacity;
    return {clamp01(lerp(d.r, g.r, t)), clamp01(lerp(d.g, g.g, t)), clamp01(lerp(d.b, g.b, t)), 0};
}

}  // namespace

// --- Lut1D -------------------------------------------------------------------------------------

Rgba Lut1D::sample(double x) const {
    const uint32_t n = size();
    auto entry = [&](uint32_t i) {
        return Rgba{rgba[4 * i], rgba[4 * i + 1], rgba[4 * i + 2], rgba[4 * i + 3]};
    };
    if (n == 0) return {};
    if (n == 1) return entry(0);
    const double u = clamp01((x - domainMin) / (domainMax - domainMin));
    const double f = u * double(n - 1);
    const uint32_t i = std::min(uint32_t(f), n - 2);
    return lerp(entry(i), entry(i + 1), f - double(i));
}

// --- TransferFunction1D ------------------------------------------------------------------------

TransferFunction1D::TransferFunction1D(std::vector<ControlPoint> points)
    : mPoints(std::move(points)) {
    if (mPoints.empty()) fail(ErrorCategory::Usage, "transfer function: no control points");
    for (size_t i = 0; i < mPoints.size(); ++i) {
        const ControlPoint& p = mPoints[i];
        if (!finite(p.x))
            fail(ErrorCategory::Usage, "transfer function: point ", i, ": x is ", p.x);
        for (double c : {p.rgba.r, p.rgba.g, p.rgba.b, p.rgba.a})
            if (!(c >= 0 && c <= 1))
                fail(ErrorCategory::Usage, "transfer function: point ", i,
                     ": rgba components must be in [0, 1] (got ", num(c), ")");
        if (i > 0 && !(p.x > mPoints[i - 1].x))
            fail(ErrorCategory::Usage, "transfer function: point ", i,
                 ": control points must increase (", num(p.x), " after ", num(mPoints[i - 1].x),
                 ")");
    }
}

Rgba TransferFunction1D::evaluate(double x) const {
    if (!(x > mPoints.front().x)) return mPoints.front().rgba;  // NaN too
    if (x >= mPoints.back().x) return mPoints.back().rgba;
    // The first point beyond x; it has a predecessor since x > front.x.
    const auto hi = std::upper_bound(mPoints.begin(), mPoints.end(), x,
                                     [](double v, const ControlPoint& p) { return v < p.x; });
    const ControlPoint& a = *(hi - 1);
    const ControlPoint& b = *hi;
    return lerp(a.rgba, b.rgba, (x - a.x) / (b.x - a.x));
}

bool TransferFunction1D::zeroOpacityOn(double lo, double hi) const {
    if (!(lo <= hi)) return false;
    // Within a segment the computed opacity is monotone in x (every rounding step is), so its
    // maximum over [lo, hi] is at lo, hi or a control point between them.
    if (evaluate(lo).a != 0 || evaluate(hi).a != 0) return false;
    for (const ControlPoint& p : mPoints)
        if (p.x > lo && p.x < hi && p.rgba.a != 0) return false;
    return true;
}

bool TransferFunction1D::alwaysTransparent() const {
    return std::all_of(mPoints.begin(), mPoints.end(),
                       [](const ControlPoint& p) { return p.rgba.a == 0; });
}

Lut1D TransferFunction1D::bake(uint32_t size) const {
    if (size < 2)
        fail(ErrorCategory::Usage, "transfer function: LUT size must be >= 2, got ", size);
    Lut1D lut;
    lut.domainMin = domainMin();
    lut.domainMax = mPoints.size() > 1
                        ? domainMax()
                        : std::max(domainMin() + 1,
                                   std::nextafter(domainMin(), std::numeric_limits<double>::max()));
    lut.rgba.resize(size_t(size) * 4);
    for (uint32_t i = 0; i < size; ++i) {
        const double s = double(i) / double(size - 1);
        // (1 - s) lo + s hi: no overflow for wide domains, exact at both ends.
        const double x =
            i + 1 == size ? lut.domainMax : (1 - s) * lut.domainMin + s * lut.domainMax;
        const Rgba c = evaluate(x);
        lut.rgba[4 * i] = float(c.r);
        lut.rgba[4 * i + 1] = float(c.g);
        lut.rgba[4 * i + 2] = float(c.b);
        lut.rgba[4 * i + 3] = float(c.a);
    }
    return lut;
}

// --- TransferFunction2DTable -------------------------------------------------------------------

namespace {

/// Bilinear coordinate along one table axis: cells i0, i1 and the weight t of i1.
struct AxisPos {
    uint32_t i0, i1;
    double t;
};

double cellCoordinate(double x, const std::array<double, 2>& range, uint32_t n) {
    return (x - range[0]) / (range[1] - range[0]) * double(n) - 0.5;
}

AxisPos axisPos(double x, const std::array<double, 2>& range, uint32_t n) {
    const double f = cellCoordinate(x, range, n);
    if (!(f > 0)) return {0, 0, 0};  // NaN too
    if (f >= double(n - 1)) return {n - 1, n - 1, 0};
    const auto i = uint32_t(f);
    return {i, i + 1, f - double(i)};
}

/// The cells a lookup anywhere in [lo, hi] can weight (given lo <= hi), widened by margin.
std::pair<uint32_t, uint32_t> cellSpan(double lo, double hi, const std::array<double, 2>& range,
                                       uint32_t n, uint32_t margin) {
    // cellCoordinate is monotone in x, so samples in [lo, hi] fall between the two ends' cells.
    const AxisPos a = axisPos(lo, range, n), b = axisPos(hi, range, n);
    const uint32_t first = a.i0 > margin ? a.i0 - margin : 0;
    const uint32_t last = std::min<uint64_t>(uint64_t(b.i1) + margin, n - 1);
    return {first, last};
}

}  // namespace

TransferFunction2DTable::TransferFunction2DTable(std::array<double, 2> valueRange,
                                                 std::array<double, 2> gradientRange,
                                                 uint32_t sizeValue, uint32_t sizeGradient,
                                                 std::vector<double> rgba)
    : mValueRange(valueRange),
      mGradientRange(gradientRange),
      mSizeValue(sizeValue),
      mSizeGradient(sizeGradient),
      mRgba(std::move(rgba)) {
    for (const auto& r : {mValueRange, mGradientRange})
        if (!finite(r[0]) || !finite(r[1]) || !(r[0] < r[1]))
            fail(ErrorCategory::Usage, "2D transfer function table: range [", num(r[0]), ", ",
                 num(r[1]), "] must be finite with lo < hi");
    if (mSizeValue < 1 || mSizeValue > MAX_SIZE || mSizeGradient < 1 || mSizeGradient > MAX_SIZE)
        fail(ErrorCategory::Usage, "2D transfer function table: size ", mSizeValue, " x ",
             mSizeGradient, " must be within 1..", MAX_SIZE);
    const size_t cells = size_t(mSizeValue) * mSizeGradient;
    if (mRgba.size() != cells * 4)
        fail(ErrorCategory::Usage, "2D transfer function table: ", mRgba.size(), " numbers for ",
             cells, " cells (need ", cells * 4, ")");
    for (double c : mRgba)
        if (!(c >= 0 && c <= 1))
            fail(ErrorCategory::Usage,
                 "2D transfer function table: components must be in [0, 1]"
                 " (got ",
                 num(c), ")");
    const size_t w = size_t(mSizeValue) + 1;
    mVisibleBefore.assign(w * (size_t(mSizeGradient) + 1), 0);
    for (uint32_t j = 0; j < mSizeGradient; ++j)
        for (uint32_t i = 0; i < mSizeValue; ++i)
            mVisibleBefore[(j + 1) * w + i + 1] =
                (mRgba[4 * (j * size_t(mSizeValue) + i) + 3] != 0 ? 1 : 0) +
                mVisibleBefore[j * w + i + 1] + mVisibleBefore[(j + 1) * w + i] -
                mVisibleBefore[j * w + i];
}

Rgba TransferFunction2DTable::cell(uint32_t i, uint32_t j) const {
    const double* c = &mRgba[4 * (size_t(j) * mSizeValue + i)];
    return {c[0], c[1], c[2], c[3]};
}

Rgba TransferFunction2DTable::lookup(double value, double gradientMagnitude) const {
    const AxisPos v = axisPos(value, mValueRange, mSizeValue);
    const AxisPos g = axisPos(gradientMagnitude, mGradientRange, mSizeGradient);
    return lerp(lerp(cell(v.i0, g.i0), cell(v.i1, g.i0), v.t),
                lerp(cell(v.i0, g.i1), cell(v.i1, g.i1), v.t), g.t);
}

bool TransferFunction2DTable::zeroOpacityOn(double vLo, double vHi, double gLo, double gHi,
                                            uint32_t marginCells) const {
    if (!(vLo <= vHi) || !(gLo <= gHi)) return false;
    const auto [i0, i1] = cellSpan(vLo, vHi, mValueRange, mSizeValue, marginCells);
    const auto [j0, j1] = cellSpan(gLo, gHi, mGradientRange, mSizeGradient, marginCells);
    const size_t w = size_t(mSizeValue) + 1;
    // Bilinear weights are non-negative, so all-transparent cells give exactly 0.
    const uint64_t visible = uint64_t(mVisibleBefore[(j1 + 1) * w + i1 + 1]) -
                             mVisibleBefore[j0 * w + i1 + 1] - mVisibleBefore[(j1 + 1) * w + i0] +
                             mVisibleBefore[j0 * w + i0];
    return visible == 0;
}

Lut2D TransferFunction2DTable::bake() const {
    Lut2D lut;
    lut.valueRange = mValueRange;
    lut.gradientRange = mGradientRange;
    lut.sizeValue = mSizeValue;
    lut.sizeGradient = mSizeGradient;
    lut.rgba.assign(mRgba.begin(), mRgba.end());
    return lut;
}

// --- TransferFunction --------------------------------------------------------------------------

const char* toString(FunctionDomain d) {
    switch (d) {
    case FunctionDomain::Absolute: return "absolute";
    case FunctionDomain::Normalized: return "normalized";
    case FunctionDomain::Percentile: return "percentile";
    }
    return "?";
}

namespace {
/// x of @p domain in the scan's units: over @p range, or through the 101 percentiles @p q.
double resolveX(double x, FunctionDomain domain, const std::array<double, 2>& range,
                const std::vector<double>& q) {
    if (domain == FunctionDomain::Normalized) return range[0] + x * (range[1] - range[0]);
    if (domain == FunctionDomain::Absolute) return x;
    const double p = std::clamp(x, 0.0, 100.0);
    const size_t lo = std::min(size_t(p), size_t(99));
    return q[lo] + (p - double(lo)) * (q[lo + 1] - q[lo]);
}

TransferFunction1D resolveFunction(const TransferFunction1D& f, FunctionDomain domain,
                                   const std::array<double, 2>& range, const std::vector<double>& q) {
    std::vector<ControlPoint> points = f.points();
    for (size_t i = 0; i < points.size(); ++i) {
        points[i].x = resolveX(points[i].x, domain, range, q);
        // A percentile range of one value maps distinct points onto it: keep their order.
        if (i > 0 && !(points[i].x > points[i - 1].x))
            points[i].x = std::nextafter(points[i - 1].x, INFINITY);
    }
    return TransferFunction1D(std::move(points));
}
}  // namespace

TransferFunction resolveDomains(const TransferFunction& tf, const DomainScales& scales) {
    if (tf.absolute()) return tf;
    if (tf.dataDomain == FunctionDomain::Percentile && scales.valuePercentiles.size() != 101)
        fail(ErrorCategory::Usage, "a percentile data function needs the store's value percentiles");
    if (tf.gradientDomain == FunctionDomain::Percentile && scales.gradientPercentiles.size() != 101)
        fail(ErrorCategory::Usage, "a percentile gradient function needs the store's gradient-magnitude "
                                   "percentiles (stores converted before they were recorded lack them: "
                                   "convert it again)");
    TransferFunction r = tf;
    r.data = resolveFunction(tf.data, tf.dataDomain, scales.valueRange, scales.valuePercentiles);
    r.threshold = resolveX(tf.threshold, tf.dataDomain, scales.valueRange, scales.valuePercentiles);
    const double width = scales.valueRange[1] - scales.valueRange[0];  // gradients: per mm
    r.gradient = resolveFunction(tf.gradient, tf.gradientDomain, {0, width}, scales.gradientPercentiles);
    r.dataDomain = r.gradientDomain = FunctionDomain::Absolute;
    return r;
}

const char* toString(TfKind kind) {
    switch (kind) {
        case TfKind::Data1D:
            return "data";
        case TfKind::Gradient1D:
            return "gradient";
        case TfKind::Thresholded:
            return "thresholded";
        case TfKind::Weighted2D:
            return "2d-weighted";
        case TfKind::Table2D:
            return "2d-table";
        case TfKind::CurvatureWeighted2D:
            return "curvature";
    }
    return "?";
}

const char* toString(ShadingParams::Model model) {
    switch (model) {
        case ShadingParams::Model::None:
            return "none";
        case ShadingParams::Model::Phong:
            return "phong";
        case ShadingParams::Model::BlinnPhong:
            return "blinn-phong";
    }
    return "?";
}

Rgba TransferFunction::classify(double value, double gradientMagnitude, double k) const {
    switch (kind) {
        case TfKind::Data1D:
            return data.evaluate(value);
        case TfKind::Gradient1D:
            return gradient.evaluate(gradientMagnitude);
        case TfKind::Thresholded:
            return value < threshold ? gradient.evaluate(gradientMagnitude) : data.evaluate(value);
        case TfKind::Table2D:
            return table.lookup(value, gradientMagnitude);
        case TfKind::Weighted2D:
        case TfKind::CurvatureWeighted2D: {
            double opacity = 0;
            Rgba c = weightedSum(data.evaluate(value), wData, gradient.evaluate(gradientMagnitude),
                                 wGradient, opacity);
            if (kind == TfKind::CurvatureWeighted2D) {
                const double kPrime = curvature.map ? curvature.map->evaluate(k).a : k;
                opacity = wCurvature * kPrime * opacity;
            }
            c.a = clamp01(opacity);
            return c;
        }
    }
    return {};
}

bool TransferFunction::usesGradientMagnitude() const {
    switch (kind) {
        case TfKind::Data1D:
            return false;
        case TfKind::Weighted2D:
        case TfKind::CurvatureWeighted2D:
            return wGradient != 0;
        default:
            return true;
    }
}

bool TransferFunction::usesCurvature() const {
    return kind == TfKind::CurvatureWeighted2D;
}

bool TransferFunction::transparentOver(double vLo, double vHi, double gLo, double gHi,
                                       uint32_t lutSize) const {
    CHECK(absolute());
    if (!(vLo <= vHi) || !(gLo <= gHi)) return false;
    // Two entry spacings cover the pair of entries a GPU sample interpolates, plus its rounding.
    auto margin = [&](const TransferFunction1D& f) {
        if (lutSize == 0 || f.points().size() < 2) return 0.0;
        return 2 * (f.domainMax() - f.domainMin()) / double(std::max<uint32_t>(lutSize - 1, 1));
    };
    auto zero = [&](const TransferFunction1D& f, double lo, double hi) {
        const double m = margin(f);
        return f.zeroOpacityOn(lo - m, hi + m);
    };
    switch (kind) {
        case TfKind::Data1D:
            return zero(data, vLo, vHi);
        case TfKind::Gradient1D:
            return zero(gradient, gLo, gHi);
        case TfKind::Thresholded: {
            // The GPU compares in float: a value within float rounding of the threshold may go
            // either way.
            const double m = lutSize > 0 ? 1e-6 * std::max(1.0, std::abs(threshold)) : 0.0;
            if (vLo < threshold + m && !zero(gradient, gLo, gHi)) return false;
            if (vHi >= threshold - m && !zero(data, std::max(vLo, threshold - m), vHi))
                return false;
            return true;
        }
        case TfKind::Table2D:
            return table.zeroOpacityOn(vLo, vHi, gLo, gHi, lutSize > 0 ? 1 : 0);
        case TfKind::Weighted2D:
        case TfKind::CurvatureWeighted2D: {
            const bool dataZero = wData == 0 || zero(data, vLo, vHi);
            const bool gradientZero = wGradient == 0 || zero(gradient, gLo, gHi);
            if (dataZero && gradientZero) return true;
            if (kind == TfKind::CurvatureWeighted2D)
                return wCurvature == 0 || (curvature.map && curvature.map->alwaysTransparent());
            return false;
        }
    }
    return false;
}

BakedTransferFunction TransferFunction::bake(uint32_t lutSize) const {
    CHECK(absolute());  // relative domains are bound to a store first (resolveDomains)
    BakedTransferFunction baked;
    baked.data = data.bake(lutSize);
    baked.gradient = gradient.bake(lutSize);
    if (curvature.map) baked.curvatureMap = curvature.map->bake(lutSize);
    baked.table = table.bake();
    return baked;
}

// --- JSON --------------------------------------------------------------------------------------

namespace {

using nlohmann::json;

constexpr const char* TYPE_NAMES =
    "data, gradient, thresholded, 2d-weighted, 2d-table or curvature";

std::string child(const std::string& path, std::string_view key) {
    return path.empty() ? std::string(key) : path + "." + std::string(key);
}
std::string element(const std::string& path, size_t i) {
    return str(path, "[", i, "]");
}

/// Validation with messages `<source>: <json path>: <problem>`.
class Parser {
public:
    explicit Parser(std::string source) : mSource(std::move(source)) {}

    template <typename... Args>
    [[noreturn]] void bad(const std::string& path, const Args&... args) const {
        if (path.empty()) fail(ErrorCategory::Input, mSource, ": ", args...);
        fail(ErrorCategory::Input, mSource, ": ", path, ": ", args...);
    }

    /// @p j must be an object with only @p allowed keys.
    void object(const json& j, const std::string& path,
                std::initializer_list<std::string_view> allowed) const {
        if (!j.is_object())
            bad(path, "expected an object, got ", path.empty() ? "a JSON " : "", j.type_name());
        for (const auto& [key, value] : j.items()) {
            (void)value;
            if (std::find(allowed.begin(), allowed.end(), key) != allowed.end()) continue;
            std::string list;
            for (std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
            bad(child(path, key), "unknown key (allowed: ", list, ")");
        }
    }

    const json* find(const json& j, std::string_view key) const {
        const auto it = j.find(key);
        return it == j.end() ? nullptr : &*it;
    }

    const json& require(const json& j, const std::string& path, std::string_view key) const {
        const json* v = find(j, key);
        if (!v) bad(child(path, key), "missing (required)");
        return *v;
    }

    double number(const json& j, const std::string& path) const {
        if (!j.is_number()) bad(path, "expected a number, got ", j.type_name());
        const double v = j.get<double>();
        if (!finite(v)) bad(path, "must be finite (got ", num(v), ")");
        return v;
    }

    double numberIn(const json& j, const std::string& path, double lo, double hi) const {
        const double v = number(j, path);
        if (!(v >= lo && v <= hi))
            bad(path, "must be in [", num(lo), ", ", num(hi), "] (got ", num(v), ")");
        return v;
    }

    uint32_t integerIn(const json& j, const std::string& path, uint32_t lo, uint32_t hi) const {
        if (!j.is_number_integer()) bad(path, "expected an integer, got ", j.type_name());
        const bool neg = j.is_number_unsigned() ? false : j.get<int64_t>() < 0;
        const uint64_t v = neg ? 0 : j.get<uint64_t>();
        if (neg || v < lo || v > hi)
            bad(path, "must be an integer in [", lo, ", ", hi, "] (got ", j.dump(), ")");
        return uint32_t(v);
    }

    const json& array(const json& j, const std::string& path) const {
        if (!j.is_array()) bad(path, "expected an array, got ", j.type_name());
        return j;
    }

    const json& arrayOf(const json& j, const std::string& path, size_t n) const {
        array(j, path);
        if (j.size() != n) bad(path, "expected ", n, " elements, got ", j.size());
        return j;
    }

    /// A data or gradient function with its domain: x within [0, 1] or [0, 100] for the
    /// relative domains.
    TransferFunction1D function1D(const json& j, const std::string& path, FunctionDomain& domain) const {
        object(j, path, {"domain", "points"});
        domain = FunctionDomain::Absolute;
        if (const json* d = find(j, "domain")) {
            const std::string dp = child(path, "domain");
            if (!d->is_string()) bad(dp, "expected a string, got ", d->type_name());
            const std::string name = d->get<std::string>();
            if (name == "normalized") domain = FunctionDomain::Normalized;
            else if (name == "percentile") domain = FunctionDomain::Percentile;
            else if (name != "absolute")
                bad(dp, "unknown domain '", name, "' (expected absolute, normalized or percentile)");
        }
        TransferFunction1D f = points1D(j, path);
        const double top = domain == FunctionDomain::Normalized ? 1 : 100;
        if (domain != FunctionDomain::Absolute)
            for (size_t i = 0; i < f.points().size(); ++i)
                if (!(f.points()[i].x >= 0 && f.points()[i].x <= top))
                    bad(element(child(path, "points"), i) + ".x", "must be in [0, ", num(top), "] for domain '",
                        toString(domain), "' (got ", num(f.points()[i].x), ")");
        return f;
    }

    /// A function without a domain (the curvature map).
    TransferFunction1D function1D(const json& j, const std::string& path) const {
        object(j, path, {"points"});
        return points1D(j, path);
    }

    TransferFunction1D points1D(const json& j, const std::string& path) const {
        const std::string pointsPath = child(path, "points");
        const json& points = array(require(j, path, "points"), pointsPath);
        if (points.empty()) bad(pointsPath, "needs at least one control point");
        std::vector<ControlPoint> out;
        for (size_t i = 0; i < points.size(); ++i) {
            const std::string p = element(pointsPath, i);
            object(points[i], p, {"x", "rgba"});
            ControlPoint cp;
            cp.x = number(require(points[i], p, "x"), child(p, "x"));
            if (i > 0 && !(cp.x > out.back().x))
                bad(child(p, "x"), "control points must increase (", num(cp.x), " after ",
                    num(out.back().x), ")");
            cp.rgba = rgba(require(points[i], p, "rgba"), child(p, "rgba"));
            out.push_back(cp);
        }
        return TransferFunction1D(std::move(out));
    }

    Rgba rgba(const json& j, const std::string& path) const {
        arrayOf(j, path, 4);
        double c[4];
        for (size_t i = 0; i < 4; ++i) c[i] = numberIn(j[i], element(path, i), 0, 1);
        return {c[0], c[1], c[2], c[3]};
    }

    std::array<double, 2> range(const json& j, const std::string& path) const {
        arrayOf(j, path, 2);
        const double lo = number(j[0], element(path, 0)), hi = number(j[1], element(path, 1));
        if (!(lo < hi))
            bad(path, "must be [lo, hi] with lo < hi (got [", num(lo), ", ", num(hi), "])");
        return {lo, hi};
    }

    TransferFunction2DTable table(const json& j, const std::string& path) const {
        object(j, path, {"valueRange", "gradientRange", "size", "rgba"});
        const auto valueRange = range(require(j, path, "valueRange"), child(path, "valueRange"));
        const auto gradientRange =
            range(require(j, path, "gradientRange"), child(path, "gradientRange"));
        const std::string sizePath = child(path, "size");
        const json& size = arrayOf(require(j, path, "size"), sizePath, 2);
        const uint32_t nv =
            integerIn(size[0], element(sizePath, 0), 1, TransferFunction2DTable::MAX_SIZE);
        const uint32_t ng =
            integerIn(size[1], element(sizePath, 1), 1, TransferFunction2DTable::MAX_SIZE);
        const std::string rgbaPath = child(path, "rgba");
        const json& rgba = array(require(j, path, "rgba"), rgbaPath);
        const size_t n = size_t(nv) * ng * 4;
        if (rgba.size() != n)
            bad(rgbaPath, "needs ", nv, " x ", ng, " x 4 = ", n, " numbers (got ", rgba.size(),
                ")");
        std::vector<double> values(n);
        for (size_t i = 0; i < n; ++i) values[i] = numberIn(rgba[i], element(rgbaPath, i), 0, 1);
        return TransferFunction2DTable(valueRange, gradientRange, nv, ng, std::move(values));
    }

    ShadingParams shading(const json& j, const std::string& path) const {
        object(j, path, {"model", "ambient", "diffuse", "specular", "shininess"});
        ShadingParams s;
        if (const json* m = find(j, "model")) {
            const std::string mp = child(path, "model");
            if (!m->is_string()) bad(mp, "expected a string, got ", m->type_name());
            const std::string name = m->get<std::string>();
            if (name == "none")
                s.model = ShadingParams::Model::None;
            else if (name == "phong")
                s.model = ShadingParams::Model::Phong;
            else if (name == "blinn-phong")
                s.model = ShadingParams::Model::BlinnPhong;
            else
                bad(mp, "unknown shading model '", name, "' (expected none, phong or blinn-phong)");
        }
        if (const json* v = find(j, "ambient"))
            s.ambient = numberIn(*v, child(path, "ambient"), 0, 1);
        if (const json* v = find(j, "diffuse"))
            s.diffuse = numberIn(*v, child(path, "diffuse"), 0, 1);
        if (const json* v = find(j, "specular"))
            s.specular = numberIn(*v, child(path, "specular"), 0, 1);
        if (const json* v = find(j, "shininess"))
            s.shininess = numberIn(*v, child(path, "shininess"), 1, 1000);
        return s;
    }

    CurvatureParams curvature(const json& j, const std::string& path) const {
        object(j, path, {"distance", "flatBelow", "map"});
        CurvatureParams c;
        if (const json* d = find(j, "distance")) {
            c.distance = number(*d, child(path, "distance"));
            if (!(c.distance > 0))
                bad(child(path, "distance"), "must be > 0 voxels (got ", num(c.distance), ")");
        }
        if (const json* f = find(j, "flatBelow")) {
            // Within float's range: the shader squares eps / |g| terms, the reference eps itself.
            c.flatBelow = numberIn(*f, child(path, "flatBelow"), 0, 1e30);
        }
        if (const json* m = find(j, "map")) c.map = function1D(*m, child(path, "map"));
        return c;
    }

    TransferFunction transferFunction(const json& root) const {
        if (!root.is_object())
            bad("", "expected a JSON object at the top level, got ", root.type_name());
        object(root, "",
               {"type", "description", "unitDistanceMm", "data", "gradient", "threshold",
                "weights", "table", "curvature", "shading"});
        const json& type = require(root, "", "type");
        if (!type.is_string()) bad("type", "expected a string, got ", type.type_name());
        const std::string typeName = type.get<std::string>();
        TransferFunction tf;
        std::vector<std::string_view> needs;
        std::vector<std::string_view> uses;
        if (typeName == "data") {
            tf.kind = TfKind::Data1D;
            needs = {"data"};
        } else if (typeName == "gradient") {
            tf.kind = TfKind::Gradient1D;
            needs = {"gradient"};
        } else if (typeName == "thresholded") {
            tf.kind = TfKind::Thresholded;
            needs = {"data", "gradient", "threshold"};
        } else if (typeName == "2d-weighted") {
            tf.kind = TfKind::Weighted2D;
            needs = {"data", "gradient"};
            uses = {"weights"};
        } else if (typeName == "2d-table") {
            tf.kind = TfKind::Table2D;
            needs = {"table"};
        } else if (typeName == "curvature") {
            tf.kind = TfKind::CurvatureWeighted2D;
            needs = {"data", "gradient"};
            uses = {"weights", "curvature"};
        } else {
            bad("type", "unknown type '", typeName, "' (expected ", TYPE_NAMES, ")");
        }
        for (const auto& [key, value] : root.items()) {
            (void)value;
            if (key == "type" || key == "description" || key == "unitDistanceMm" ||
                key == "shading")
                continue;
            if (std::find(needs.begin(), needs.end(), key) == needs.end() &&
                std::find(uses.begin(), uses.end(), key) == uses.end())
                bad(key, "not used by type '", typeName, "' (remove it)");
        }
        for (std::string_view key : needs) {
            if (find(root, key)) continue;
            std::string list;
            for (size_t i = 0; i < needs.size(); ++i)
                list += (i == 0                  ? ""
                         : i + 1 == needs.size() ? " and "
                                                 : ", ") +
                        std::string(needs[i]);
            bad(std::string(key), "missing (type '", typeName, "' needs ", list, ")");
        }

        if (const json* d = find(root, "description")) {
            if (!d->is_string()) bad("description", "expected a string, got ", d->type_name());
            tf.description = d->get<std::string>();
        }
        if (const json* u = find(root, "unitDistanceMm")) {
            const double mm = number(*u, "unitDistanceMm");
            if (!(mm > 0)) bad("unitDistanceMm", "must be a length > 0 mm (got ", num(mm), ")");
            tf.unitDistanceMm = mm;
        }
        if (const json* d = find(root, "data")) tf.data = function1D(*d, "data", tf.dataDomain);
        if (const json* g = find(root, "gradient"))
            tf.gradient = function1D(*g, "gradient", tf.gradientDomain);
        if (const json* t = find(root, "threshold")) {
            tf.threshold = number(*t, "threshold");
            const double top = tf.dataDomain == FunctionDomain::Normalized ? 1 : 100;
            if (tf.dataDomain != FunctionDomain::Absolute && !(tf.threshold >= 0 && tf.threshold <= top))
                bad("threshold", "must be in [0, ", num(top), "] for the data domain '",
                    toString(tf.dataDomain), "' (got ", num(tf.threshold), ")");
        }
        if (const json* w = find(root, "weights")) {
            const bool curv = tf.kind == TfKind::CurvatureWeighted2D;
            object(*w, "weights", {"data", "gradient", "curvature"});
            if (!curv && find(*w, "curvature"))
                bad("weights.curvature", "not used by type '", typeName, "' (remove it)");
            constexpr double MAX_WEIGHT = 100;
            if (const json* v = find(*w, "data"))
                tf.wData = numberIn(*v, "weights.data", 0, MAX_WEIGHT);
            if (const json* v = find(*w, "gradient"))
                tf.wGradient = numberIn(*v, "weights.gradient", 0, MAX_WEIGHT);
            if (const json* v = find(*w, "curvature"))
                tf.wCurvature = numberIn(*v, "weights.curvature", 0, MAX_WEIGHT);
        }
        if (const json* t = find(root, "table")) tf.table = table(*t, "table");
        if (const json* c = find(root, "curvature")) tf.curvature = curvature(*c, "curvature");
        if (const json* s = find(root, "shading")) tf.shading = shading(*s, "shading");
        return tf;
    }

private:
    std::string mSource;
};

/// Parses strictly: nlohmann keeps the last of duplicate keys silently, so a parse callback
/// tracks the keys of each open object (and the JSON path, for the message).
json parseStrict(const std::string& text, const std::string& source) {
    struct Frame {
        bool isObject;
        std::set<std::string> keys;
        std::string key;  // objects: the current key
        long index = -1;  // arrays: the current element
    };
    std::vector<Frame> frames;
    auto pathOf = [&](const std::string& key) {
        std::string p;
        for (const Frame& f : frames) {
            if (&f == &frames.back()) break;
            p = f.isObject ? child(p, f.key) : element(p, size_t(f.index));
        }
        return child(p, key);
    };
    auto elementStarts = [&] {
        if (!frames.empty() && !frames.back().isObject) ++frames.back().index;
    };
    const json::parser_callback_t callback = [&](int, json::parse_event_t event, json& parsed) {
        switch (event) {
            case json::parse_event_t::object_start:
                elementStarts();
                frames.push_back({true, {}, {}, -1});
                break;
            case json::parse_event_t::array_start:
                elementStarts();
                frames.push_back({false, {}, {}, -1});
                break;
            case json::parse_event_t::object_end:
            case json::parse_event_t::array_end:
                frames.pop_back();
                break;
            case json::parse_event_t::key: {
                const std::string key = parsed.get<std::string>();
                if (!frames.back().keys.insert(key).second)
                    fail(ErrorCategory::Input, source, ": ", pathOf(key), ": duplicate key");
                frames.back().key = key;
                break;
            }
            case json::parse_event_t::value:
                elementStarts();
                break;
        }
        return true;
    };
    try {
        return json::parse(text, callback);
    } catch (const json::exception& e) {
        // Drop nlohmann's "[json.exception.parse_error.101] " tag; keep line, column and reason.
        std::string what = e.what();
        if (const auto close = what.find("] ");
            what.rfind("[json.exception.", 0) == 0 && close != std::string::npos)
            what = what.substr(close + 2);
        fail(ErrorCategory::Input, source, ": not valid JSON: ", what);
    }
}

using OrderedJson = nlohmann::ordered_json;  // toJson writes keys in the documented order

OrderedJson toJson(const TransferFunction1D& f) {
    OrderedJson points = OrderedJson::array();
    for (const ControlPoint& p : f.points()) {
        OrderedJson point = OrderedJson::object();
        point["x"] = p.x;
        point["rgba"] = OrderedJson::array({p.rgba.r, p.rgba.g, p.rgba.b, p.rgba.a});
        points.push_back(std::move(point));
    }
    OrderedJson j = OrderedJson::object();
    j["points"] = std::move(points);
    return j;
}

/// A data or gradient function with its domain (written only when not absolute, first).
OrderedJson toJson(const TransferFunction1D& f, FunctionDomain domain) {
    OrderedJson j = OrderedJson::object();
    if (domain != FunctionDomain::Absolute) j["domain"] = toString(domain);
    j["points"] = toJson(f)["points"];
    return j;
}


/// A scalar's text; invalid UTF-8 in a hand-set description is replaced, not thrown.
std::string scalar(const OrderedJson& j) {
    return j.dump(-1, ' ', false, OrderedJson::error_handler_t::replace);
}

bool isFlat(const OrderedJson& j) {  // a scalar or an array of scalars
    if (!j.is_array()) return !j.is_object();
    return std::all_of(j.begin(), j.end(), [](const OrderedJson& e) { return e.is_primitive(); });
}

/// Pretty-prints like dump(2), but keeps arrays of numbers and small objects of such values on
/// one line (a control point per line), and long number arrays (tables) at one RGBA per line.
void write(std::string& out, const OrderedJson& j, int indent) {
    const std::string pad(size_t(indent) + 2, ' '), closePad(size_t(indent), ' ');
    if (j.is_array() && isFlat(j) && j.size() > 8) {
        out += "[\n";
        for (size_t i = 0; i < j.size(); ++i) {
            if (i % 4 == 0) out += pad;
            out += scalar(j[i]);
            out += i + 1 == j.size() ? "\n" : i % 4 == 3 ? ",\n" : ", ";
        }
        out += closePad + "]";
        return;
    }
    if (isFlat(j)) {
        if (!j.is_array()) {
            out += scalar(j);
            return;
        }
        out += "[";
        for (size_t i = 0; i < j.size(); ++i) out += (i ? ", " : "") + scalar(j[i]);
        out += "]";
        return;
    }
    if (j.is_object() && std::all_of(j.begin(), j.end(), isFlat)) {
        std::string line = "{";
        for (auto it = j.begin(); it != j.end(); ++it) {
            line += (it == j.begin() ? "" : ", ") + OrderedJson(it.key()).dump() + ": ";
            write(line, it.value(), indent);
        }
        line += "}";
        if (line.size() + size_t(indent) <= 96) {
            out += line;
            return;
        }
    }
    const bool object = j.is_object();
    out += object ? "{\n" : "[\n";
    for (auto it = j.begin(); it != j.end(); ++it) {
        out += pad;
        if (object) out += OrderedJson(it.key()).dump() + ": ";
        write(out, it.value(), indent + 2);
        out += std::next(it) == j.end() ? "\n" : ",\n";
    }
    out += closePad + (object ? "}" : "]");
}

}  // namespace

TransferFunction parseTransferFunction(const std::string& jsonText, const std::string& sourceName) {
    return Parser(sourceName).transferFunction(parseStrict(jsonText, sourceName));
}

TransferFunction loadTransferFunction(const std::filesystem::path& file) {
    std::ifstream in(file, std::ios::binary);
    if (!in) fail(ErrorCategory::Io, file.string(), ": cannot open the transfer function");
    std::ostringstream text;
    text << in.rdbuf();
    if (in.bad()) fail(ErrorCategory::Io, file.string(), ": cannot read the transfer function");
    return parseTransferFunction(text.str(), file.string());
}

std::string toJson(const TransferFunction& tf) {
    OrderedJson j = OrderedJson::object();
    j["type"] = toString(tf.kind);
    if (!tf.description.empty()) j["description"] = tf.description;
    if (tf.unitDistanceMm) j["unitDistanceMm"] = *tf.unitDistanceMm;
    const TfKind k = tf.kind;
    if (tf.hasDataFunction()) j["data"] = toJson(tf.data, tf.dataDomain);
    if (tf.hasGradientFunction()) j["gradient"] = toJson(tf.gradient, tf.gradientDomain);
    if (k == TfKind::Thresholded) j["threshold"] = tf.threshold;
    if (k == TfKind::Weighted2D || k == TfKind::CurvatureWeighted2D) {
        OrderedJson w = OrderedJson::object();
        w["data"] = tf.wData;
        w["gradient"] = tf.wGradient;
        if (k == TfKind::CurvatureWeighted2D) w["curvature"] = tf.wCurvature;
        j["weights"] = std::move(w);
    }
    if (k == TfKind::Table2D) {
        const TransferFunction2DTable& t = tf.table;
        OrderedJson table = OrderedJson::object();
        table["valueRange"] = OrderedJson::array({t.valueRange()[0], t.valueRange()[1]});
        table["gradientRange"] = OrderedJson::array({t.gradientRange()[0], t.gradientRange()[1]});
        table["size"] = OrderedJson::array({t.sizeValue(), t.sizeGradient()});
        table["rgba"] = t.rgba();
        j["table"] = std::move(table);
    }
    if (k == TfKind::CurvatureWeighted2D) {
        OrderedJson c = OrderedJson::object();
        c["distance"] = tf.curvature.distance;
        if (tf.curvature.flatBelow) c["flatBelow"] = *tf.curvature.flatBelow;
        if (tf.curvature.map) c["map"] = toJson(*tf.curvature.map);
        j["curvature"] = std::move(c);
    }
    OrderedJson s = OrderedJson::object();
    s["model"] = toString(tf.shading.model);
    s["ambient"] = tf.shading.ambient;
    s["diffuse"] = tf.shading.diffuse;
    s["specular"] = tf.shading.specular;
    s["shininess"] = tf.shading.shininess;
    j["shading"] = std::move(s);
    std::string out;
    write(out, j, 0);
    return out + "\n";
}

}  // namespace volcast
