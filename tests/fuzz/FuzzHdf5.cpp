// libFuzzer target: an HDF5 file opened and read as the converter does (the library's parse
// plus volcast's dataset choice, type and filter checks, spacing attribute and hyperslab
// reads). Any input must end in a volume or in volcast::Error, never a crash, a hang or an
// unbounded allocation. With FUZZ_HDF5_SEEDS=DIR it writes seed files into DIR and exits
// (tools/fuzz.sh: no HDF5 file is in the shared data).
#include "FuzzSupport.h"
#include "Hdf5Fixture.h"

#include "converters/hdf5/Hdf5Reader.h"
#include "core/Error.h"

#include <cstdlib>

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    if (const char* dir = std::getenv("FUZZ_HDF5_SEEDS")) {
        using volcast::test::writeHdf5;
        const std::filesystem::path d = dir;
        const double um[3] = {2, 0.5, 0.5};
        const std::vector<double> size(um, um + 3);
        writeHdf5<double>(
            d / "u16.h5",
            {{"/exchange/data", H5T_STD_U16LE, {4, 6, 8}, {}, 0, size, H5T_NATIVE_DOUBLE}});
        writeHdf5<double>(
            d / "f32-chunked.h5",
            {{"/volume", H5T_IEEE_F32LE, {4, 6, 8}, {2, 3, 4}, 4, {}, H5T_NATIVE_DOUBLE}});
        writeHdf5<double>(
            d / "i16be-chunked.h5",
            {{"/group/scan", H5T_STD_I16BE, {4, 6, 8}, {2, 2, 8}, 1, size, H5T_NATIVE_DOUBLE}});
        std::exit(0);
    }
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace volcast;
    static const std::filesystem::path path = fuzz::scratch("in.h5");
    fuzz::writeFile(path, data, size);
    try {
        auto source = openHdf5(path.string(), RawOptions{});
        fuzz::readFirstPlanes(*source);
    } catch (const Error&) {
    }
    return 0;
}
