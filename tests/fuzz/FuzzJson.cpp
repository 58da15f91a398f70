// libFuzzer target: the JSON readers a user feeds by hand: transfer functions (parsed, baked
// and queried for transparency as the renderer does), cameras and store manifests. The first
// byte picks the reader. Bad input must give volcast::Error, nothing else.
#include "FuzzSupport.h"

#include "classify/TransferFunction.h"
#include "core/Error.h"
#include "render/Camera.h"
#include "store/Manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace volcast;
    if (size < 1) return 0;
    const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
    try {
        switch (data[0] % 3) {
        case 0: {
            const TransferFunction tf = parseTransferFunction(text, "fuzz");
            tf.bake(64);
            tf.transparentOver(-1e3, 1e3, 0, 1e3, 64);
            break;
        }
        case 1:
            parseCamera(text, "fuzz");
            break;
        default: {
            static const std::filesystem::path manifest = fuzz::scratch("manifest.json");
            fuzz::writeFile(manifest, data + 1, size - 1);
            store::readManifest(manifest);
            break;
        }
        }
    } catch (const Error&) {
    }
    return 0;
}
