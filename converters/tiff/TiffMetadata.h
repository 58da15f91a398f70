#pragma once
/// @file TiffMetadata.h
/// What a TIFF's ImageDescription says of its grid: OME-XML (`<Pixels PhysicalSizeX=... >`,
/// OME's default unit µm) or ImageJ's `key=value` lines (`unit=`, `spacing=`, with x and y
/// from the resolution tags in pixels per unit). Plain string parsing, no libtiff.

#include <array>
#include <cstdint>
#include <optional>
#include <string>

namespace volcast::tiff {

struct TiffCalibration {
    /// Voxel size per axis in mm, where the description states it.
    std::array<std::optional<double>, 3> spacingMm;
    std::string from;  ///< "OME-XML", "ImageJ" or "" (nothing stated)
    /// Channels and time points of a hyperstack (OME SizeC/SizeT, ImageJ channels=/frames=):
    /// volcast reads one greyscale volume, so more than one of either is refused.
    int64_t channels = 1, frames = 1;
    /// ImageJ's images= (the stack's image count), to catch stacks that hold more images than
    /// pages (ImageJ's over-4-GiB stacks without BigTIFF).
    std::optional<int64_t> images;
};

/// Millimetres per @p unit ("nm", "µm", "um", "micron", "mm", "cm", "m", "inch", ...);
/// nullopt for "pixel", empty or unknown units.
std::optional<double> unitToMm(const std::string& unit);

/// Parses @p description (the first page's ImageDescription). @p xResolution and
/// @p yResolution are the first page's XResolution and YResolution (pixels per unit, 0 when
/// absent): ImageJ keeps the x and y calibration there. Errors name @p file.
TiffCalibration parseTiffDescription(const std::string& description, double xResolution,
                                     double yResolution, const std::string& file);

}  // namespace volcast::tiff
