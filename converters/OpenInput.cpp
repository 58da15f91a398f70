#include "converters/OpenInput.h"

#include "core/Error.h"

namespace volcast {

std::unique_ptr<VolumeSource> openInput(const std::vector<std::string>& inputs,
                                        const InputOptions& options) {
    if (inputs.empty()) fail(ErrorCategory::Usage, "no input to open");
    bool dicom = inputs.size() > 1;
    for (const auto& i : inputs) dicom = dicom || looksLikeDicom(i);
    if (dicom) return openDicom(inputs, options.dicom);
    return openRawFamily(inputs[0], options.raw);
}

}  // namespace volcast
