#pragma once
/// @file Geometry.h
/// Small double-precision linear algebra for the renderers: affine maps and ray-box tests.

#include "render/Camera.h"

#include <array>
#include <cmath>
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

/// Eq. 7, regularised where gradients vanish (TransferFunction.h): the magnitude of the vector
/// of the cosines between (g(p + d e_a), eps) and (g(p - d e_a), eps) along each index axis a;
/// @p gradient(q) is the world gradient at index position q, @p eps a gradient magnitude
/// (units per mm). Plain eq. 7 for eps = 0, where a vanishing gradient counts as flat (1).
template <typename Gradient>
double curvatureEq7(const Gradient& gradient, const Vec3d& p, double d, double eps) {
    const double e2 = eps * eps;
    Vec3d k{};
    for (size_t a = 0; a < 3; ++a) {
        Vec3d hi = p, lo = p;
        hi[a] += d;
        lo[a] -= d;
        const Vec3d gh = gradient(hi), gl = gradient(lo);
        const double den = std::sqrt(dot(gh, gh) + e2) * std::sqrt(dot(gl, gl) + e2);
        k[a] = den > 0 ? (dot(gh, gl) + e2) / den : 1.0;
    }
    return std::sqrt(dot(k, k));
}

/// Eq. 3 with the least-squares normalisation at index position @p p: @p value(q) is the
/// reconstruction at index position q. Returns the gradient per index unit.
template <typename Value>
Vec3d sphericalGradient(const SphericalStencil& s, double radius, const Vec3d& p,
                        const Value& value) {
    Vec3d sum{};
    for (const Vec3d& dir : s.directions) {
        Vec3d hi, lo;
        for (size_t a = 0; a < 3; ++a) {
            hi[a] = p[a] + radius * dir[a];
            lo[a] = p[a] - radius * dir[a];
        }
        const double diff = value(hi) - value(lo);
        for (size_t a = 0; a < 3; ++a) sum[a] += diff * dir[a];
    }
    Vec3d g;
    for (size_t r = 0; r < 3; ++r)
        g[r] = s.inverse[r * 3] * sum[0] + s.inverse[r * 3 + 1] * sum[1] + s.inverse[r * 3 + 2] * sum[2];
    return g;
}

}  // namespace volcast
