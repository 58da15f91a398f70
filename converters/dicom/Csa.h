#pragma once
/// @file Csa.h
/// Siemens' CSA header (the private element (0029,xx10) of creator "SIEMENS CSA HEADER"), read
/// with volcast's own bounds-checked reader instead of GDCM's, whose assertions abort the
/// process on damaged bytes. The format, as nibabel (nibabel.nicom.csareader) and dcm2niix
/// document it: an optional "SV10" + 4 bytes signature (CSA2; without it CSA1), a uint32 count
/// of elements and a uint32 check; per element a 64-byte name, int32 VM, 4-byte VR, int32
/// SyngoDT, int32 item count and int32 check; per item four int32 (the length is the second
/// in CSA2, the first minus the first element's item count in CSA1) and the item's bytes,
/// padded to 4. Little-endian throughout.

#include <cstddef>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace volcast::dicomdetail {

/// The elements' names and their non-empty items (as text, trailing NULs and spaces removed),
/// or nothing when the bytes are not a consistent CSA header: a count out of range, an item
/// or element running past @p size. Never reads outside [data, data + size).
std::optional<std::map<std::string, std::vector<std::string>>> readCsaHeader(const char* data,
                                                                             size_t size);

}  // namespace volcast::dicomdetail
