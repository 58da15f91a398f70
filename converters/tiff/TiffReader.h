#pragma once
/// @file TiffReader.h
/// TIFF input through libtiff: one multi-page file (classic TIFF or BigTIFF), whose pages are
/// the z-planes, or a stack of single-page files given as a folder, as several files or as a
/// printf pattern ("slice_%04d.tif"). Greyscale only: 8-, 16-, 32-bit integers (signed or not)
/// and 32- or 64-bit floats, stripped or tiled, any compression libtiff decodes. Pages are
/// decoded one at a time, so memory holds one plane whatever the file's size. Spacing comes
/// from OME-XML or ImageJ metadata (TiffMetadata.h), else from --spacing, else 1 mm.

#include "converters/VolumeSource.h"
#include "converters/raw/RawReader.h"

#include <memory>
#include <string>
#include <vector>

namespace volcast {

/// Whether @p path is a file that starts with a TIFF or BigTIFF signature.
bool isTiffFile(const std::string& path);

/// Whether @p inputs are TIFF input: one TIFF file, several (all TIFF), a folder holding
/// .tif/.tiff files, or a printf pattern whose files end in .tif/.tiff.
bool isTiffInput(const std::vector<std::string>& inputs);

/// Natural order of names: runs of digits compare as numbers ("slice_2" before "slice_10").
bool naturalLess(const std::string& a, const std::string& b);

/// Opens TIFF input @p inputs (see isTiffInput). Files of a folder or a list are taken in
/// natural order; a pattern's run from 0 or 1 up to the first missing file, or
/// options.sliceRange. options.spacingMm applies where the files state no spacing;
/// options.modality names the modality. Every page is checked at open: a page or file whose
/// size, sample type or layout differs from the first, a colour or palette image, a missing
/// file or a damaged one is an Error(Input) naming the file (and page).
std::unique_ptr<VolumeSource> openTiff(const std::vector<std::string>& inputs,
                                       const RawOptions& options);

}  // namespace volcast
