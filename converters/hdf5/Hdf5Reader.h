#pragma once
/// @file Hdf5Reader.h
/// HDF5 input through the HDF5 library: one 3D dataset, named `FILE.h5:/path/to/dataset`, or
/// found by default: `/exchange/data` (the Data Exchange layout of synchrotron tomography) when
/// present, else the file's only 3D dataset, else an error listing the candidates. Any integer
/// or float type (64-bit integers are read as float64), chunked or contiguous, any filter the
/// installed library decodes; read by hyperslabs one z-plane at a time (the slowest HDF5
/// dimension is z), with a chunk cache that holds one layer of chunks. The spacing comes from
/// the dataset's `element_size_um` attribute (z, y, x in micrometres, as Fiji and ilastik write
/// it), else --spacing, else 1 mm.

#include "converters/VolumeSource.h"
#include "converters/raw/RawReader.h"

#include <memory>
#include <string>

namespace volcast {

/// Whether @p input names HDF5 input: a file with the HDF5 signature, optionally followed by
/// ":/dataset".
bool isHdf5Input(const std::string& input);

/// Opens HDF5 input @p input (see isHdf5Input). options.spacingMm applies where the dataset
/// states no spacing; options.modality names the modality. Errors name the file and dataset.
std::unique_ptr<VolumeSource> openHdf5(const std::string& input, const RawOptions& options);

}  // namespace volcast
