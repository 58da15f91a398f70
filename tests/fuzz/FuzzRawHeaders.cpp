// libFuzzer target: MetaImage, NRRD and NIfTI headers (with attached data), opened and read as
// the converter does. Any input must end in a volume or in volcast::Error, never a crash, a
// hang or an allocation beyond what the file can back. The first byte picks the format (its
// value modulo 3: MetaImage, NRRD, NIfTI).
#include "FuzzSupport.h"

#include "converters/raw/RawReader.h"
#include "core/Error.h"

#include <vector>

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
        const auto& dims = source->info().dims;
        // Read a few planes of small volumes (the size checks up front bound the rest).
        const int64_t plane = dims[0] * dims[1];
        if (plane > 0 && plane <= (int64_t(1) << 20)) {
            std::vector<float> buffer(static_cast<size_t>(plane));
            for (int64_t z = 0; z < std::min<int64_t>(dims[2], 4); ++z) source->readPlanes(1, buffer.data());
        }
    } catch (const Error&) {
    }
    return 0;
}
