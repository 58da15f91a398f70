#pragma once
/// @file CurveEditor.h
/// The model behind the viewer's transfer-function panel: one 1D function's control
/// points inserted, removed, dragged and recoloured, each edit leaving a function the parser
/// would accept (at least one point, x strictly increasing, components in [0, 1]). It holds
/// no window state, so it is unit-tested on its own; the viewer draws points() and forwards
/// mouse events in the function's own units (x along the axis, opacity up).

#include "classify/TransferFunction.h"

#include <cstddef>

namespace volcast {

class CurveEditor {
public:
    static constexpr size_t NONE = size_t(-1);

    /// Edits @p f within the x range [@p lo, @p hi] (the histogram's range, say), which is
    /// widened to hold f's points. Throws Error(Usage) unless lo < hi, both finite.
    CurveEditor(TransferFunction1D f, double lo, double hi);

    const TransferFunction1D& function() const { return mF; }
    const std::vector<ControlPoint>& points() const { return mF.points(); }
    double lo() const { return mLo; }
    double hi() const { return mHi; }
    /// Points closer than this in x are merged: the smallest step of a drag.
    double minGap() const { return mGap; }

    /// Adds a point at @p x (clamped into [lo, hi]) with the colour the curve has there, so
    /// the function does not change; returns its index. A point within minGap() of @p x is
    /// returned instead of adding another.
    size_t insert(double x);
    /// Removes point @p i; false (and nothing changes) for the last remaining point or an
    /// index out of range.
    bool remove(size_t i);
    /// Moves point @p i to @p x, kept strictly between its neighbours (minGap() from each) and
    /// within [lo, hi], with opacity @p opacity clamped to [0, 1]. Returns the index (points
    /// never swap places) or NONE for an index out of range.
    size_t drag(size_t i, double x, double opacity);
    /// Sets point @p i's colour (components clamped to [0, 1]; the opacity is kept).
    void setColour(size_t i, double r, double g, double b);
    /// The point nearest to (@p x, @p opacity) within @p radius, distances measured with x
    /// scaled to [0, 1] over [lo, hi]; NONE if none is that close.
    size_t pick(double x, double opacity, double radius) const;

private:
    void replace(std::vector<ControlPoint> points);

    TransferFunction1D mF;
    double mLo, mHi, mGap;
};

}  // namespace volcast
