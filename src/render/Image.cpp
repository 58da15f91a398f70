#include "render/Image.h"

#include "core/Error.h"
#include "core/OutputPath.h"

#include "render/ImageCodec.h"

#include <dlfcn.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>

namespace volcast {

void checkFinite(const Image& image, const std::string& what) {
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x)
            for (int c = 0; c < 4; ++c)
                if (!std::isfinite(image.pixel(x, y)[c]))
                    fail(ErrorCategory::Internal, what, ": pixel (", x, ", ", y, ") channel ", c,
                         " is ", image.pixel(x, y)[c], " (a renderer bug; nothing was written)");
}

float linearToSrgb(float v) {
    v = std::clamp(v, 0.0f, 1.0f);
    return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1 / 2.4f) - 0.055f;
}
float srgbToLinear(float v) {
    return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

namespace {

/// The image-file module, loaded once on first use from volcast/ beside the shared object that
/// holds this code (libvolcast.so, in the build tree and installed alike).
struct ImageModule {
    decltype(&volcast_image_write) write = nullptr;
    decltype(&volcast_image_read) read = nullptr;
    std::string error;  ///< why it did not load
};

const ImageModule& imageModule() {
    static ImageModule module;
    static std::once_flag once;
    std::call_once(once, [] {
        std::vector<std::filesystem::path> candidates;
        Dl_info self{};
        if (dladdr(reinterpret_cast<void*>(&imageModule), &self) && self.dli_fname) {
            std::error_code ec;
            const auto lib = std::filesystem::canonical(self.dli_fname, ec);
            if (!ec) candidates.push_back(lib.parent_path() / "volcast" / "libvolcast_imageio.so");
        }
        std::string tried = candidates.empty() ? " the library's own path is unknown;" : "";
        for (const auto& c : candidates) {
            if (void* h = dlopen(c.c_str(), RTLD_NOW | RTLD_LOCAL)) {
                module.write = reinterpret_cast<decltype(module.write)>(dlsym(h, "volcast_image_write"));
                module.read = reinterpret_cast<decltype(module.read)>(dlsym(h, "volcast_image_read"));
                if (module.write && module.read) return;
                dlclose(h);
                tried += str(" ", c.string(), " (no image functions in it);");
            } else {
                tried += str(" ", dlerror(), ";");  // names the path
            }
        }
        module = {};
        module.error = "cannot load the image module:" + tried;
    });
    return module;
}

const ImageModule& requireImageModule(const std::filesystem::path& path) {
    const ImageModule& m = imageModule();
    if (!m.write) fail(ErrorCategory::Io, path.string(), ": ", m.error);
    return m;
}

std::string lowerExtension(const std::filesystem::path& p) {
    std::string e = p.extension().string();
    for (auto& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
    return e;
}
}  // namespace

void writeImage(const Image& image, const std::filesystem::path& path, bool force) {
    checkFinite(image, path.string());
    const std::string ext = lowerExtension(path);
    if (ext != ".png" && ext != ".exr")
        fail(ErrorCategory::Usage, path.string(), ": unknown image type (use .png or .exr)");
    OutputPath out(path, force);
    // The temporary keeps the extension so that OpenImageIO picks the right writer.
    const std::filesystem::path temp = out.temp().string() + ext;
    const bool png = ext == ".png";
    const ImageModule& codec = requireImageModule(path);
    std::vector<float> pixels = image.rgba;
    if (png) {
        // PNG holds straight alpha and sRGB colour.
        for (size_t i = 0; i < pixels.size(); i += 4) {
            const float a = pixels[i + 3];
            for (int c = 0; c < 3; ++c)
                pixels[i + size_t(c)] = linearToSrgb(a > 0 ? pixels[i + size_t(c)] / a : 0.0f);
        }
    }
    char error[512] = "";
    if (codec.write(temp.c_str(), image.width, image.height, pixels.data(), png ? 1 : 0,
                    png ? "sRGB" : "linear", error, sizeof error) != 0) {
        std::error_code ec;
        std::filesystem::remove(temp, ec);
        fail(ErrorCategory::Io, path.string(), ": cannot write image (", error, ")");
    }
    std::error_code ec;
    std::filesystem::rename(temp, out.temp(), ec);
    if (ec) fail(ErrorCategory::Io, path.string(), ": ", ec.message());
    out.commit();
}

Image readImage(const std::filesystem::path& path, bool pngIsLinear) {
    const ImageModule& codec = requireImageModule(path);
    struct Decoded {
        int width = 0, height = 0, channels = 0;
        std::vector<float> pixels;
    } d;
    char error[512] = "";
    const VolcastImageAlloc alloc = [](void* context, int w, int h, int c) {
        auto* out = static_cast<Decoded*>(context);
        *out = {w, h, c, std::vector<float>(size_t(w) * size_t(h) * size_t(c))};
        return out->pixels.data();
    };
    if (codec.read(path.c_str(), alloc, &d, error, sizeof error) != 0)
        fail(ErrorCategory::Io, path.string(), ": cannot read image (", error, ")");
    Image image;
    image.width = d.width;
    image.height = d.height;
    const bool png = lowerExtension(path) == ".png";
    image.rgba.assign(size_t(d.width) * size_t(d.height) * 4, 1.0f);
    for (size_t p = 0; p < size_t(d.width) * size_t(d.height); ++p) {
        float* dst = image.rgba.data() + 4 * p;
        for (int c = 0; c < std::min(4, d.channels); ++c)
            dst[c] = d.pixels[p * size_t(d.channels) + size_t(c)];
        if (png) {
            for (int c = 0; c < 3; ++c)
                dst[c] = (pngIsLinear ? dst[c] : srgbToLinear(dst[c])) * dst[3];
        }
    }
    return image;
}

ImageDifference compareImages(const Image& a, const Image& b) {
    if (a.width != b.width || a.height != b.height)
        fail(ErrorCategory::Usage, "images differ in size (", a.width, "x", a.height, " vs ",
             b.width, "x", b.height, ")");
    ImageDifference d;
    double sum = 0;
    for (int y = 0; y < a.height; ++y)
        for (int x = 0; x < a.width; ++x)
            for (int c = 0; c < 4; ++c) {
                const double e = std::fabs(double(a.pixel(x, y)[c]) - double(b.pixel(x, y)[c]));
                sum += e * e;
                if (e > d.maxAbs) d.maxAbs = e, d.worstX = x, d.worstY = y;
            }
    d.rmse = std::sqrt(sum / std::max<double>(1.0, double(a.rgba.size())));
    return d;
}

double psnr(const ImageDifference& d) {
    return d.rmse > 0 ? 20 * std::log10(1.0 / d.rmse) : std::numeric_limits<double>::infinity();
}

double structuralSimilarity(const Image& a, const Image& b) {
    compareImages(a, b);  // the size check
    const int w = a.width, h = a.height, R = 5;
    double kernel[2 * R + 1], ksum = 0;
    for (int i = -R; i <= R; ++i) ksum += kernel[i + R] = std::exp(-0.5 * i * i / (1.5 * 1.5));
    for (double& k : kernel) k /= ksum;
    constexpr double C1 = 0.01 * 0.01, C2 = 0.03 * 0.03;
    // Separable Gaussian moments per channel: mean a, mean b, a^2, b^2, ab.
    const size_t n = size_t(w) * size_t(h);
    std::vector<double> in(5 * n), tmp(5 * n), out(5 * n);
    double total = 0;
    for (int c = 0; c < 4; ++c) {
        for (size_t p = 0; p < n; ++p) {
            const double x = std::clamp(double(a.rgba[4 * p + size_t(c)]), 0.0, 1.0);
            const double y = std::clamp(double(b.rgba[4 * p + size_t(c)]), 0.0, 1.0);
            in[5 * p] = x, in[5 * p + 1] = y, in[5 * p + 2] = x * x, in[5 * p + 3] = y * y,
                   in[5 * p + 4] = x * y;
        }
        auto blur = [&](const std::vector<double>& src, std::vector<double>& dst, bool horizontal) {
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x) {
                    double acc[5] = {}, wsum = 0;
                    for (int t = -R; t <= R; ++t) {
                        const int xx = horizontal ? x + t : x, yy = horizontal ? y : y + t;
                        if (xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
                        const double k = kernel[t + R];
                        const size_t q = 5 * (size_t(yy) * size_t(w) + size_t(xx));
                        for (int m = 0; m < 5; ++m) acc[m] += k * src[q + size_t(m)];
                        wsum += k;
                    }
                    const size_t o = 5 * (size_t(y) * size_t(w) + size_t(x));
                    for (int m = 0; m < 5; ++m) dst[o + size_t(m)] = acc[m] / wsum;
                }
        };
        blur(in, tmp, true);
        blur(tmp, out, false);
        double sum = 0;
        for (size_t p = 0; p < n; ++p) {
            const double* m = &out[5 * p];
            const double va = std::max(0.0, m[2] - m[0] * m[0]), vb = std::max(0.0, m[3] - m[1] * m[1]);
            const double cov = m[4] - m[0] * m[1];
            sum += ((2 * m[0] * m[1] + C1) * (2 * cov + C2)) /
                   ((m[0] * m[0] + m[1] * m[1] + C1) * (va + vb + C2));
        }
        total += sum / double(std::max<size_t>(n, 1));
    }
    return total / 4;
}

}  // namespace volcast
