#pragma once
/// @file Geometry.h
/// Small double-precision linear algebra for the renderers: affine maps and ray-box tests.

#include "render/Camera.h"

#include <array>
#include <vector>

namespace volcast {

/// Row-major 4x4 affine map (last row 0 0 0 1).
using Affine = std::array<double, 16>;

Affine inverseAffine(const Affine& m);
Vec3d transformPoint(const Affine& m, const Vec3d& p);
Vec3d transformVector(const Affine& m, const Vec3d& v);
/// Transpose of the linear part applied to @p v (for covectors: world gradient = this with
/// the inverse map applied to the index-space gradient).
Vec3d transformCovector(const Affine& inverse, const Vec3d& g);

/// Slab intersection of the ray o + t d with the box [lo, hi]; false when missed. t0 may be
/// negative when o is inside.
bool intersectBox(const Vec3d& o, const Vec3d& d, const Vec3d& lo, const Vec3d& hi, double& t0,
                  double& t1);

/// Spherical estimator directions of eq. 3 (n / 2 of them) and the inverse of the
/// least-squares normal matrix 2 r sum(pos pos^T), so that for a linear field the estimate
/// (inverse * sum((V(p + r pos) - V(p - r pos)) pos)) is its exact gradient. Degenerate sets
/// (n = 2: one direction) are regularised and say so in @p rankDeficient.
struct SphericalStencil {
    std::vector<Vec3d> directions;
    std::array<double, 9> inverse{};  ///< row-major
    bool rankDeficient = false;
};
SphericalStencil makeSphericalStencil(int n, double radius);

}  // namespace volcast
