#include "classify/CurveEditor.h"

#include "core/Error.h"

#include <algorithm>
#include <cmath>

namespace volcast {

CurveEditor::CurveEditor(TransferFunction1D f, double lo, double hi)
    : mF(std::move(f)), mLo(lo), mHi(hi) {
    if (!(std::isfinite(lo) && std::isfinite(hi) && lo < hi))
        fail(ErrorCategory::Usage, "transfer-function editor: range [", lo, ", ", hi,
             "] must be finite and increasing");
    mLo = std::min(mLo, mF.domainMin());
    mHi = std::max(mHi, mF.domainMax());
    // Far above float round-off of the range, far below anything a mouse can resolve.
    mGap = (mHi - mLo) * 1e-6;
}

void CurveEditor::replace(std::vector<ControlPoint> points) {
    mF = TransferFunction1D(std::move(points));  // re-validates: an edit can never break it
}

size_t CurveEditor::insert(double x) {
    x = std::clamp(x, mLo, mHi);
    std::vector<ControlPoint> p = mF.points();
    for (size_t i = 0; i < p.size(); ++i)
        if (std::fabs(p[i].x - x) < mGap) return i;
    const auto at = std::find_if(p.begin(), p.end(), [&](const ControlPoint& c) { return c.x > x; });
    const size_t index = size_t(at - p.begin());
    p.insert(at, ControlPoint{x, mF.evaluate(x)});
    replace(std::move(p));
    return index;
}

bool CurveEditor::remove(size_t i) {
    if (i >= points().size() || points().size() == 1) return false;
    std::vector<ControlPoint> p = mF.points();
    p.erase(p.begin() + std::ptrdiff_t(i));
    replace(std::move(p));
    return true;
}

size_t CurveEditor::drag(size_t i, double x, double opacity) {
    std::vector<ControlPoint> p = mF.points();
    if (i >= p.size()) return NONE;
    const double left = i > 0 ? p[i - 1].x + mGap : mLo;
    const double right = i + 1 < p.size() ? p[i + 1].x - mGap : mHi;
    // Neighbours closer than two gaps (possible in a hand-written file) leave x where it is.
    if (std::isfinite(x) && left <= right) p[i].x = std::clamp(x, left, right);
    if (std::isfinite(opacity)) p[i].rgba.a = std::clamp(opacity, 0.0, 1.0);
    replace(std::move(p));
    return i;
}

void CurveEditor::setColour(size_t i, double r, double g, double b) {
    std::vector<ControlPoint> p = mF.points();
    if (i >= p.size()) return;
    auto unit = [](double v, double keep) { return std::isfinite(v) ? std::clamp(v, 0.0, 1.0) : keep; };
    p[i].rgba.r = unit(r, p[i].rgba.r);
    p[i].rgba.g = unit(g, p[i].rgba.g);
    p[i].rgba.b = unit(b, p[i].rgba.b);
    replace(std::move(p));
}

size_t CurveEditor::pick(double x, double opacity, double radius) const {
    size_t best = NONE;
    double bestDistance = radius;
    for (size_t i = 0; i < points().size(); ++i) {
        const double dx = (points()[i].x - x) / (mHi - mLo), dy = points()[i].rgba.a - opacity;
        const double d = std::hypot(dx, dy);
        if (d <= bestDistance) best = i, bestDistance = d;
    }
    return best;
}

}  // namespace volcast
