#pragma once
/// @file Image.h
/// Rendered images: linear float RGBA (premultiplied), written as PNG (8-bit sRGB, straight
/// alpha) or EXR (linear float, premultiplied) through OpenImageIO.

#include <filesystem>
#include <string>
#include <vector>

namespace volcast {

struct Image {
    int width = 0, height = 0;
    std::vector<float> rgba;  ///< width * height * 4, rows top to bottom, premultiplied
    float* pixel(int x, int y) { return rgba.data() + 4 * (size_t(y) * size_t(width) + size_t(x)); }
    const float* pixel(int x, int y) const {
        return rgba.data() + 4 * (size_t(y) * size_t(width) + size_t(x));
    }
};

/// Throws Error(Internal) naming the first pixel that holds NaN or Inf: no such value may
/// reach an output image.
void checkFinite(const Image& image, const std::string& what);

/// Writes @p image to @p path (format from the extension: .png, .exr) under a temporary name,
/// renamed on success. Refuses an existing file unless @p force.
void writeImage(const Image& image, const std::filesystem::path& path, bool force);

/// Reads a PNG/EXR back as linear premultiplied float RGBA (tests, image comparison). PNGs are
/// sRGB unless @p pngIsLinear (as VTK writes its windows); a PNG without alpha is opaque.
Image readImage(const std::filesystem::path& path, bool pngIsLinear = false);

/// The sRGB transfer function and its inverse on [0, 1] (linearToSrgb clamps its input).
float linearToSrgb(float linear);
float srgbToLinear(float srgb);

/// Differences of linear float images of equal size, over all four channels.
struct ImageDifference {
    double rmse = 0, maxAbs = 0;
    int worstX = 0, worstY = 0;
};
ImageDifference compareImages(const Image& a, const Image& b);

/// PSNR in dB for a peak of 1 (linear float images): 20 log10(1 / rmse), +inf when equal.
double psnr(const ImageDifference& d);

/// Mean structural similarity (Wang, Bovik, Sheikh & Simoncelli 2004: 11x11 Gaussian window of
/// sigma 1.5, C1 = (0.01 L)^2, C2 = (0.03 L)^2 with L = 1) over the four channels of linear
/// float images clamped to [0, 1]; windows are cut at the image border. 1 for equal images.
double structuralSimilarity(const Image& a, const Image& b);

}  // namespace volcast
