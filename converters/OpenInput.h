#pragma once
/// @file OpenInput.h
/// Which reader opens a scan: HDF5 for files with the HDF5 signature (optionally named
/// "FILE:/dataset"); TIFF for TIFF files (by their signature), several of them,
/// folders holding .tif/.tiff files and no DICOM file, and printf patterns of .tif/.tiff
/// names; DICOM for other folders, several inputs, .dcm/.ima files, files with the DICM
/// preamble and (unless raw dims or dtype are given) files that start with DICOM elements;
/// otherwise the raw family (raw/RawReader.h: headerless raw, MetaImage, NRRD, NIfTI, slice
/// stacks), chosen from the path.

#include "converters/VolumeSource.h"
#include "converters/dicom/DicomReader.h"
#include "converters/hdf5/Hdf5Reader.h"
#include "converters/raw/RawReader.h"
#include "converters/tiff/TiffReader.h"

#include <memory>
#include <string>
#include <vector>

namespace volcast {

/// What a caller may say about an input, per family.
struct InputOptions {
    RawOptions raw;
    DicomOptions dicom;
};

enum class InputKind { Hdf5, Tiff, Dicom, RawFamily };
/// The reader @p inputs need (see the file comment); @p raw says whether raw options were given.
InputKind inputKind(const std::vector<std::string>& inputs, const RawOptions& raw);

/// Opens @p inputs (at least one path) with the reader that fits them. Errors name the file.
std::unique_ptr<VolumeSource> openInput(const std::vector<std::string>& inputs,
                                        const InputOptions& options);

}  // namespace volcast
