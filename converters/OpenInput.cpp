#include "converters/OpenInput.h"

#include "core/Error.h"

#include <filesystem>

namespace fs = std::filesystem;

namespace volcast {
namespace {

/// Whether folder @p dir holds a DICOM file (by its name or preamble) beside its TIFF files.
bool holdsDicom(const std::string& dir) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec))
        if (e.is_regular_file(ec) && !isTiffFile(e.path().string()) &&
            looksLikeDicom(e.path().string()))
            return true;
    return false;
}

}  // namespace

InputKind inputKind(const std::vector<std::string>& inputs, const RawOptions& raw) {
    if (inputs.empty()) fail(ErrorCategory::Usage, "no input to open");
    std::error_code ec;
    if (inputs.size() == 1 && isHdf5Input(inputs[0])) return InputKind::Hdf5;
    const bool folder = inputs.size() == 1 && fs::is_directory(inputs[0], ec);
    if (isTiffInput(inputs) && !(folder && holdsDicom(inputs[0]))) return InputKind::Tiff;
    bool dicom = inputs.size() > 1;
    for (const auto& i : inputs) dicom = dicom || looksLikeDicom(i);
    // A single file that starts with DICOM elements is DICOM by its content, unless the raw
    // options say how to read it as raw.
    if (!dicom && !raw.dims && !raw.dtype && fs::is_regular_file(inputs[0], ec))
        dicom = startsWithDataSetElements(inputs[0]);
    return dicom ? InputKind::Dicom : InputKind::RawFamily;
}

std::unique_ptr<VolumeSource> openInput(const std::vector<std::string>& inputs,
                                        const InputOptions& options) {
    switch (inputKind(inputs, options.raw)) {
        case InputKind::Hdf5:
            return openHdf5(inputs[0], options.raw);
        case InputKind::Tiff:
            return openTiff(inputs, options.raw);
        case InputKind::Dicom:
            return openDicom(inputs, options.dicom);
        case InputKind::RawFamily:
            break;
    }
    return openRawFamily(inputs[0], options.raw);
}

}  // namespace volcast
