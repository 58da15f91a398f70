// libFuzzer target: a TIFF file opened and read as the converter does (libtiff's parse plus
// volcast's page checks, calibration parsing and strip/tile decoding). Any input must end in a
// volume or in volcast::Error, never a crash, a hang or an unbounded allocation.
#include "FuzzSupport.h"

#include "converters/tiff/TiffReader.h"
#include "core/Error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace volcast;
    static const std::filesystem::path path = fuzz::scratch("in.tif");
    fuzz::writeFile(path, data, size);
    try {
        auto source = openTiff({path.string()}, RawOptions{});
        fuzz::readFirstPlanes(*source);
    } catch (const Error&) {
    }
    return 0;
}
