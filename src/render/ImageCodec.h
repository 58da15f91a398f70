#pragma once
/// @file ImageCodec.h
/// The C interface of the image-file module (libvolcast_imageio.so, OpenImageIO behind it).
/// OpenImageIO links some 260 shared libraries (codecs, OpenCV, FFmpeg): resolving their
/// symbols cost every volcast process about 0.2 s at start-up, as long as all of dcm2niix's
/// conversion of a CT series. Image.cpp loads the module on the first image read or write.

#include <cstddef>

extern "C" {

/// Allocates room for @p width x @p height x @p channels floats for a decoded image.
using VolcastImageAlloc = float* (*)(void* context, int width, int height, int channels);

/// Writes @p rgba (@p width x @p height x 4 floats, the file's colour encoding already
/// applied) to @p path as 8-bit (@p eightBit) or float pixels, with the colour-space tag
/// @p colorSpace. Returns 0, or -1 with a message in @p error.
int volcast_image_write(const char* path, int width, int height, const float* rgba, int eightBit,
                        const char* colorSpace, char* error, size_t errorSize);

/// Reads @p path into float pixels from @p alloc. Returns 0, or -1 with a message in @p error.
int volcast_image_read(const char* path, VolcastImageAlloc alloc, void* context, char* error,
                       size_t errorSize);
}
