#pragma once
/// @file OpenInput.h
/// Which reader opens a scan: DICOM for several inputs, folders, .dcm/.ima files, files with
/// the DICM preamble and (unless raw dims or dtype are given) files that start with DICOM
/// elements; otherwise the raw family (raw/RawReader.h: headerless raw,
/// MetaImage, NRRD, slice stacks), chosen from the path.

#include "converters/VolumeSource.h"
#include "converters/dicom/DicomReader.h"
#include "converters/raw/RawReader.h"

#include <memory>
#include <string>
#include <vector>

namespace volcast {

/// What a caller may say about an input, per family.
struct InputOptions {
    RawOptions raw;
    DicomOptions dicom;
};

/// Opens @p inputs (at least one path) with the reader that fits them. Errors name the file.
std::unique_ptr<VolumeSource> openInput(const std::vector<std::string>& inputs,
                                        const InputOptions& options);

}  // namespace volcast
