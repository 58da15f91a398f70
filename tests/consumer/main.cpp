// Uses the installed library through its public headers only: converts a phantom into a
// store, renders it on the first Vulkan device and with the CPU reference, checks that the two
// agree and that the image shows the phantom, and writes it as a PNG (the image module is
// found beside the installed libvolcast.so).
#include <volcast/volcast.h>

#include <cstdio>
#include <filesystem>

int main(int argc, char** argv) {
    using namespace volcast;
    if (argc != 2) {
        std::fprintf(stderr, "usage: consumer SCRATCH_DIR\n");
        return 2;
    }
    try {
        const std::filesystem::path dir = argv[1];
        std::filesystem::create_directories(dir);
        const auto store = dir / "phantom.volcast";
        std::filesystem::remove_all(store);
        ConvertOptions options;
        options.background = -1000.0;
        convertToStore(*synth::makeSheppLogan(48), store, options);

        store::StoreReader reader(store);
        const store::StoreManifest& m = reader.manifest();
        const TransferFunction tf = parseTransferFunction(R"({"type": "data", "data": {"points": [
            {"x": 0, "rgba": [1, 0.9, 0.8, 0]}, {"x": 1000, "rgba": [1, 0.9, 0.8, 0.6]}]},
            "shading": {"model": "none"}})",
                                                          "bone");
        RenderSettings s;
        s.width = s.height = 64;
        s.lod = 0;
        const auto& L = m.levels[0];
        const Vec3d lo = transformPoint(L.indexToWorld, {0, 0, 0});
        const Vec3d hi = transformPoint(L.indexToWorld,
                                        {double(L.layout.dims[0] - 1), double(L.layout.dims[1] - 1),
                                         double(L.layout.dims[2] - 1)});
        const Vec3d centre{(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
        s.camera =
            orbitCamera(centre, std::hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]), 30, 20, 1);

        vk::Context context(vk::DeviceChoice{}, /*validation=*/false);
        const Image gpu = vk::renderVulkan(context, reader, tf, s);
        const Image reference = renderReference(reader, tf, s);
        const ImageDifference d = compareImages(gpu, reference);
        double maxAlpha = 0;
        for (size_t i = 3; i < gpu.rgba.size(); i += 4)
            maxAlpha = std::max(maxAlpha, double(gpu.rgba[i]));
        writeImage(gpu, dir / "phantom.png", /*force=*/true);
        const Image back = readImage(dir / "phantom.png");
        std::printf(
            "volcast %s on %s: rmse %.3g, max abs %.3g against the reference, max alpha %.3f\n",
            version(), context.deviceName().c_str(), d.rmse, d.maxAbs, maxAlpha);
        if (d.maxAbs > /*maxAbsError=*/1e-3 || maxAlpha < 0.5 || back.width != gpu.width) {
            std::fprintf(stderr, "consumer: the rendered image is wrong\n");
            return 1;
        }
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "consumer: %s\n", e.what());
        return 1;
    }
}
