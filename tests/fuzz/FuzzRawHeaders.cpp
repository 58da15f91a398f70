// libFuzzer target: MetaImage, NRRD and NIfTI headers (with attached data), opened and read as
// the converter does. Any input must end in a volume or in volcast::Error, never a crash, a
// hang or an allocation beyond what the file can back. The first byte picks the format (its
// value modulo 3: MetaImage, NRRD, NIfTI).
#include "FuzzSupport.h"

#include "converters/raw/RawReader.h"
#include "core/Error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace volcast;
    if (size < 1) return 0;
    static const std::filesystem::path mha = fuzz::scratch("in.mha");
    static const std::filesystem::path nrrd = fuzz::scratch("in.nrrd");
    static const std::filesystem::path nii = fuzz::scratch("in.nii");
    const std::filesystem::path& path = data[0] % 3 == 2 ? nii : data[0] % 3 == 1 ? nrrd : mha;
    fuzz::writeFile(path, data + 1, size - 1);
    RawOptions options;
    options.volume = 0;  // a 4D NIfTI reads its first volume
    try {
        auto source = openRawFamily(path.string(), options);
        fuzz::readFirstPlanes(*source);
    } catch (const Error&) {
    }
    return 0;
}
