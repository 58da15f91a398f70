#include "render/Geometry.h"

#include "core/Error.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace volcast {

Affine inverseAffine(const Affine& m) {
    const double a = m[0], b = m[1], c = m[2], d = m[4], e = m[5], f = m[6], g = m[8],
                 h = m[9], i = m[10];
    const double det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
    if (!(std::fabs(det) > 0) || !std::isfinite(det))
        fail(ErrorCategory::Format, "index-to-world transform is singular");
    const double s = 1.0 / det;
    Affine r{};
    r[0] = (e * i - f * h) * s;
    r[1] = (c * h - b * i) * s;
    r[2] = (b * f - c * e) * s;
    r[4] = (f * g - d * i) * s;
    r[5] = (a * i - c * g) * s;
    r[6] = (c * d - a * f) * s;
    r[8] = (d * h - e * g) * s;
    r[9] = (b * g - a * h) * s;
    r[10] = (a * e - b * d) * s;
    for (int row = 0; row < 3; ++row)
        r[row * 4 + 3] = -(r[row * 4] * m[3] + r[row * 4 + 1] * m[7] + r[row * 4 + 2] * m[11]);
    r[15] = 1;
    return r;
}

Vec3d transformPoint(const Affine& m, const Vec3d& p) {
    return {m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
            m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
            m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11]};
}

Vec3d transformVector(const Affine& m, const Vec3d& v) {
    return {m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[4] * v[0] + m[5] * v[1] + m[6] * v[2],
            m[8] * v[0] + m[9] * v[1] + m[10] * v[2]};
}

Vec3d transformCovector(const Affine& inv, const Vec3d& g) {
    return {inv[0] * g[0] + inv[4] * g[1] + inv[8] * g[2],
            inv[1] * g[0] + inv[5] * g[1] + inv[9] * g[2],
            inv[2] * g[0] + inv[6] * g[1] + inv[10] * g[2]};
}

bool intersectBox(const Vec3d& o, const Vec3d& d, const Vec3d& lo, const Vec3d& hi, double& t0,
                  double& t1) {
    t0 = -std::numeric_limits<double>::infinity();
    t1 = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
        if (d[a] == 0) {
            if (o[a] < lo[a] || o[a] > hi[a]) return false;
            continue;
        }
        double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
    }
    return t0 <= t1;
}

SphericalStencil makeSphericalStencil(int n, double radius) {
    if (n < 2 || n % 2 != 0)
        fail(ErrorCategory::Usage, optionName("sphere-samples"), " ", n,
             ": must be an even number >= 2");
    if (!(radius > 0)) fail(ErrorCategory::Usage, optionName("sphere-radius"), " must be positive");
    SphericalStencil s;
    const double pi = std::numbers::pi, q = std::sqrt(2.0 / n);
    double m[9] = {0};
    for (int i = 0; i < n / 2; ++i) {
        const Vec3d p{std::cos(i * pi * q / 2) * std::sin(2 * i * pi * q),
                      std::sin(i * pi * q / 2) * std::sin(2 * i * pi * q),
                      std::cos(2 * i * pi * q)};
        s.directions.push_back(p);
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) m[r * 3 + c] += 2 * radius * p[size_t(r)] * p[size_t(c)];
    }
    // Tikhonov regularisation only when the directions do not span 3D (tiny n).
    auto det3 = [](const double* a) {
        return a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) +
               a[2] * (a[3] * a[7] - a[4] * a[6]);
    };
    const double scale = m[0] + m[4] + m[8];
    if (std::fabs(det3(m)) < 1e-9 * scale * scale * scale) {
        s.rankDeficient = true;
        for (int d = 0; d < 3; ++d) m[d * 4] += 1e-6 * scale;
    }
    const double det = det3(m);
    const double inv = 1.0 / det;
    s.inverse = {(m[4] * m[8] - m[5] * m[7]) * inv, (m[2] * m[7] - m[1] * m[8]) * inv,
                 (m[1] * m[5] - m[2] * m[4]) * inv, (m[5] * m[6] - m[3] * m[8]) * inv,
                 (m[0] * m[8] - m[2] * m[6]) * inv, (m[2] * m[3] - m[0] * m[5]) * inv,
                 (m[3] * m[7] - m[4] * m[6]) * inv, (m[1] * m[6] - m[0] * m[7]) * inv,
                 (m[0] * m[4] - m[1] * m[3]) * inv};
    return s;
}

}  // namespace volcast
