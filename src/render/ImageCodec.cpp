// The image-file module (see ImageCodec.h): OpenImageIO behind a C interface.
#include "render/ImageCodec.h"

#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <string>

namespace {
int failWith(const std::string& message, char* error, size_t errorSize) {
    std::snprintf(error, errorSize, "%s", message.c_str());
    return -1;
}
}  // namespace

extern "C" {

__attribute__((visibility("default"))) int volcast_image_write(const char* path, int width,
                                                                int height, const float* rgba,
                                                                int eightBit, const char* colorSpace,
                                                                char* error, size_t errorSize) {
    try {  // no exception crosses the C interface
        OIIO::ImageSpec spec(width, height, 4, eightBit ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT);
        spec.attribute("oiio:ColorSpace", colorSpace);
        auto writer = OIIO::ImageOutput::create(path);
        if (!writer) return failWith(OIIO::geterror(), error, errorSize);
        if (!writer->open(path, spec) || !writer->write_image(OIIO::TypeDesc::FLOAT, rgba) ||
            !writer->close())
            return failWith(writer->geterror(), error, errorSize);
        return 0;
    } catch (const std::exception& e) {
        return failWith(e.what(), error, errorSize);
    }
}

__attribute__((visibility("default"))) int volcast_image_read(const char* path,
                                                               VolcastImageAlloc alloc,
                                                               void* context, char* error,
                                                               size_t errorSize) {
    try {  // no exception crosses the C interface (a hostile header can make alloc throw)
        auto in = OIIO::ImageInput::open(path);
        if (!in) return failWith(OIIO::geterror(), error, errorSize);
        const OIIO::ImageSpec& spec = in->spec();
        float* pixels = alloc(context, spec.width, spec.height, spec.nchannels);
        if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, pixels))
            return failWith(in->geterror(), error, errorSize);
        return 0;
    } catch (const std::exception& e) {
        return failWith(e.what(), error, errorSize);
    }
}
}
