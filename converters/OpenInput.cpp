#include "converters/OpenInput.h"

#include "core/Error.h"

namespace volcast {

std::unique_ptr<VolumeSource> openInput(const std::vector<std::string>& inputs,
                                        const InputOptions& options) {
    if (inputs.empty()) fail(ErrorCategory::Usage, "no input to open");
    bool dicom = inputs.size() > 1;
    for (const auto& i : inputs) dicom = dicom || looksLikeDicom(i);
    // A single file that starts with DICOM elements is DICOM by its content, unless the raw
    // options say how to read it as raw.
    const RawOptions& raw = options.raw;
    std::error_code ec;
    if (!dicom && !raw.dims && !raw.dtype && std::filesystem::is_regular_file(inputs[0], ec))
        dicom = startsWithDataSetElements(inputs[0]);
    if (dicom) return openDicom(inputs, options.dicom);
    return openRawFamily(inputs[0], options.raw);
}

}  // namespace volcast
