#include "synth/Phantom.h"

#include "core/Error.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace volcast::synth {
namespace {

class FunctionSource : public VolumeSource {
public:
    FunctionSource(VolumeInfo info, VoxelFunction f) : mInfo(std::move(info)), mF(std::move(f)) {}
    const VolumeInfo& info() const override { return mInfo; }
    int64_t nextPlane() const override { return mNext; }
    void rewind() override { mNext = 0; }
    void readPlanes(int64_t count, float* out) override {
        CHECK_LE(mNext + count, mInfo.dims[2]);
        const int64_t nx = mInfo.dims[0], ny = mInfo.dims[1];
        for (int64_t k = mNext; k < mNext + count; ++k)
            for (int64_t j = 0; j < ny; ++j)
                for (int64_t i = 0; i < nx; ++i) *out++ = quantise(mF(i, j, k));
        mNext += count;
    }

private:
    float quantise(double v) const {
        auto clampRound = [&](double lo, double hi) {
            return float(std::clamp(std::nearbyint(v), lo, hi));
        };
        switch (mInfo.dtype) {
        case DType::UInt8: return clampRound(0, 255);
        case DType::Int8: return clampRound(-128, 127);
        case DType::UInt16: return clampRound(0, 65535);
        case DType::Int16: return clampRound(-32768, 32767);
        case DType::UInt32: return clampRound(0, 4294967295.0);
        case DType::Int32: return clampRound(-2147483648.0, 2147483647.0);
        case DType::Float32:
        case DType::Float64: return float(v);
        }
        return float(v);
    }

    VolumeInfo mInfo;
    VoxelFunction mF;
    int64_t mNext = 0;
};

struct Ellipsoid {
    double cx, cy, cz, a, b, c, phiDeg, rho;
};

// Kak & Slaney, "Principles of Computerized Tomographic Imaging", table 3.2 (3D version).
constexpr Ellipsoid SHEPP_LOGAN[10] = {
    {0, 0, 0, 0.69, 0.92, 0.9, 0, 2.0},
    {0, 0, 0, 0.6624, 0.874, 0.88, 0, -0.98},
    {-0.22, 0, -0.25, 0.41, 0.16, 0.21, 108, -0.02},
    {0.22, 0, -0.25, 0.31, 0.11, 0.22, 72, -0.02},
    {0, 0.35, -0.25, 0.21, 0.25, 0.5, 0, 0.02},
    {0, 0.1, -0.25, 0.046, 0.046, 0.046, 0, 0.02},
    {-0.08, -0.65, -0.25, 0.046, 0.023, 0.02, 0, 0.01},
    {0.06, -0.65, -0.25, 0.046, 0.023, 0.02, 90, 0.01},
    {0.06, -0.105, 0.625, 0.056, 0.04, 0.1, 90, 0.02},
    {0, 0.1, 0.625, 0.056, 0.056, 0.1, 0, -0.02},
};

}  // namespace

std::unique_ptr<VolumeSource> makeFunctionSource(const std::array<int64_t, 3>& dims,
                                                 const std::array<double, 3>& spacingMm,
                                                 DType dtype, VoxelFunction f, std::string name) {
    VolumeInfo info;
    info.format = "synthetic";
    info.dims = dims;
    info.spacingMm = spacingMm;
    info.dtype = dtype;
    info.source = std::move(name);
    return makeFunctionSource(std::move(info), std::move(f));
}

std::unique_ptr<VolumeSource> makeFunctionSource(VolumeInfo info, VoxelFunction f) {
    if (info.format.empty()) info.format = "synthetic";
    return std::make_unique<FunctionSource>(std::move(info), std::move(f));
}

double sheppLoganHu(double x, double y, double z) {
    double rho = 0;
    for (const Ellipsoid& e : SHEPP_LOGAN) {
        const double phi = e.phiDeg * std::numbers::pi / 180;
        const double dx = x - e.cx, dy = y - e.cy, dz = z - e.cz;
        // Rotation about the z axis by phi.
        const double u = dx * std::cos(phi) + dy * std::sin(phi);
        const double v = -dx * std::sin(phi) + dy * std::cos(phi);
        if ((u * u) / (e.a * e.a) + (v * v) / (e.b * e.b) + (dz * dz) / (e.c * e.c) <= 1)
            rho += e.rho;
    }
    return 1000.0 * (rho - 1.0);
}

std::unique_ptr<VolumeSource> makeSheppLogan(int64_t n) {
    if (n < 2) fail(ErrorCategory::Usage, "Shepp-Logan phantom: size must be at least 2");
    const double h = 2.0 / double(n - 1);
    VolumeInfo info;
    info.dims = {n, n, n};
    info.spacingMm = {100 * h, 100 * h, 100 * h};
    info.originMm = {-100, -100, -100};
    info.dtype = DType::Int16;
    info.source = str("shepp-logan-", n);
    info.modality = "CT";
    info.units = "HU";
    info.backgroundHint = -1000.0;  // air: the sparse background
    return makeFunctionSource(std::move(info), [h](int64_t i, int64_t j, int64_t k) {
        // 2x2x2 samples per voxel: edges get the partial-volume blur of a real scanner instead
        // of staircases (which alias into rings when rendered). Index y runs down the image
        // (radiological rows): flipped so that the head is upright.
        double sum = 0;
        for (int s = 0; s < 8; ++s) {
            const double dx = (s & 1 ? 0.25 : -0.25) * h, dy = (s & 2 ? 0.25 : -0.25) * h,
                         dz = (s & 4 ? 0.25 : -0.25) * h;
            sum += sheppLoganHu(-1 + h * double(i) + dx, 1 - h * double(j) + dy,
                                -1 + h * double(k) + dz);
        }
        return sum / 8;
    });
}

std::unique_ptr<VolumeSource> makeSpheres(int64_t n) {
    if (n < 2) fail(ErrorCategory::Usage, "spheres phantom: size must be at least 2");
    const double h = 2.0 / double(n - 1);
    VolumeInfo info;
    info.dims = {n, n, n};
    info.spacingMm = {h, h, h};
    info.dtype = DType::Float32;
    info.source = str("spheres-", n);
    info.backgroundHint = 0.0;
    return makeFunctionSource(std::move(info), [h](int64_t i, int64_t j, int64_t k) {
        return spheres(-1 + h * double(i), -1 + h * double(j), -1 + h * double(k), h);
    });
}

namespace {
struct Ball {
    double x, y, z, r, v;
};
constexpr Ball BALLS[] = {{-0.35, -0.3, 0.0, 0.35, 0.25}, {0.35, 0.3, 0.1, 0.25, 0.5},
                          {0.1, -0.05, -0.45, 0.2, 0.75}, {-0.2, 0.45, 0.35, 0.15, 1.0}};
/// The ball whose profile is the maximum at (x, y, z), its value and its distance.
const Ball* strongestBall(double x, double y, double z, double h, double& value, double& d) {
    const Ball* best = nullptr;
    value = 0;
    for (const Ball& b : BALLS) {
        const double db = std::sqrt((x - b.x) * (x - b.x) + (y - b.y) * (y - b.y) + (z - b.z) * (z - b.z));
        // 0.5 erfc((d - r) / h): the edge spans about two voxels.
        const double v = b.v * 0.5 * std::erfc((db - b.r) / h);
        if (v > value) value = v, d = db, best = &b;
    }
    return value < 1e-6 ? nullptr : best;  // an exact zero background beyond the edges
}
}  // namespace

double spheres(double x, double y, double z, double h) {
    double v = 0, d = 0;
    return strongestBall(x, y, z, h, v, d) ? v : 0.0;
}

std::array<double, 3> spheresGradient(double x, double y, double z, double h) {
    double v = 0, d = 0;
    const Ball* b = strongestBall(x, y, z, h, v, d);
    if (!b || d <= 0) return {0, 0, 0};
    // d/dd of 0.5 erfc((d - r) / h) = -exp(-((d - r) / h)^2) / (sqrt(pi) h).
    const double t = (d - b->r) / h;
    const double dv = -b->v * std::exp(-t * t) / (std::sqrt(std::numbers::pi) * h);
    return {dv * (x - b->x) / d, dv * (y - b->y) / d, dv * (z - b->z) / d};
}

double marschnerLobb(double x, double y, double z, double fM, double alpha) {
    const double r = std::sqrt(x * x + y * y);
    const double rho = std::cos(2 * std::numbers::pi * fM * std::cos(std::numbers::pi * r / 2));
    return (1 - std::sin(std::numbers::pi * z / 2) + alpha * (1 + rho)) / (2 * (1 + alpha));
}

std::array<double, 3> marschnerLobbGradient(double x, double y, double z, double fM,
                                            double alpha) {
    const double pi = std::numbers::pi;
    const double r = std::sqrt(x * x + y * y);
    // d rho / d r = sin(2 pi fM cos(pi r / 2)) * 2 pi fM * sin(pi r / 2) * pi / 2
    const double dRho = std::sin(2 * pi * fM * std::cos(pi * r / 2)) * 2 * pi * fM *
                        std::sin(pi * r / 2) * pi / 2;
    const double k = alpha / (2 * (1 + alpha));
    const double gx = r > 0 ? k * dRho * x / r : 0.0;
    const double gy = r > 0 ? k * dRho * y / r : 0.0;
    const double gz = -std::cos(pi * z / 2) * (pi / 2) / (2 * (1 + alpha));
    return {gx, gy, gz};
}

std::unique_ptr<VolumeSource> makeMarschnerLobb(int64_t n, double fM, double alpha) {
    if (n < 2) fail(ErrorCategory::Usage, "Marschner-Lobb: size must be at least 2");
    const double h = 2.0 / double(n - 1);
    return makeFunctionSource(
        {n, n, n}, {h, h, h}, DType::Float32,
        [=](int64_t i, int64_t j, int64_t k) {
            return marschnerLobb(-1 + h * double(i), -1 + h * double(j), -1 + h * double(k), fM,
                                 alpha);
        },
        str("marschner-lobb-", n));
}

}  // namespace volcast::synth
