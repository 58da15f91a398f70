// libFuzzer target: one DICOM file, opened and read as the converter does (GDCM's parse plus
// volcast's tags, frames, mosaics, volume split and the CSA header), and the CSA header reader on
// its own. Any input must end in a volume or in volcast::Error, never a crash, an abort, a hang or
// an allocation beyond what the file can back. The first byte picks the target.
#include "FuzzSupport.h"

#include "converters/dicom/Csa.h"
#include "converters/dicom/DicomReader.h"
#include "core/Error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace volcast;
    if (size < 1) return 0;
    if (data[0] & 1) {
        // An exact-size copy, so that ASan sees any read past the header's bytes.
        const std::vector<char> csa(data + 1, data + size);
        (void)dicomdetail::readCsaHeader(csa.data(), csa.size());
        return 0;
    }
    static const std::filesystem::path path = fuzz::scratch("in.dcm");
    fuzz::writeFile(path, data + 1, size - 1);
    DicomOptions options;
    options.volume = 0;  // a multi-volume file reads its first volume
    try {
        auto source = openDicom({path.string()}, options);
        fuzz::readFirstPlanes(*source);
    } catch (const Error&) {
    }
    return 0;
}
