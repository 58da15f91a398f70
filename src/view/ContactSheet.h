#pragma once
/// @file ContactSheet.h
/// Several renders side by side in one image, each with a caption: the demo's overview of the
/// transfer-function kinds. Captions use Dear ImGui's embedded font (ProggyClean, 13 px),
/// rasterised on the host, so no font file is needed.

#include "render/Image.h"

#include <array>
#include <string>
#include <vector>

namespace volcast::view {

struct Panel {
    std::string caption;
    Image image;  ///< linear, premultiplied; every panel of a sheet has the same size
};

/// The panels in rows of @p columns (left to right, top to bottom) over an opaque @p background
/// (linear RGB), each caption in white at its panel's top left. Throws Error(Usage) when the
/// panels differ in size or there are none.
Image contactSheet(const std::vector<Panel>& panels, int columns,
                   const std::array<float, 3>& background = {0.02f, 0.02f, 0.03f});

/// Draws @p text (ASCII) in @p colour (linear RGB, opaque) with its top left at (@p x, @p y),
/// clipped to the image, over a one-pixel dark shadow so that it reads on any render.
void drawText(Image& image, int x, int y, const std::string& text,
              const std::array<float, 3>& colour = {1, 1, 1});

}  // namespace volcast::view
