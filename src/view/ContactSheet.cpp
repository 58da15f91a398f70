#include "view/ContactSheet.h"

#include "core/Error.h"

#include <imgui.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace volcast::view {
namespace {

/// ImGui's default font as an 8-bit coverage atlas, built once.
struct FontAtlas {
    ImFontAtlas atlas;
    ImFont* font = nullptr;
    unsigned char* pixels = nullptr;
    int width = 0, height = 0;
    FontAtlas() {
        font = atlas.AddFontDefault();
        atlas.GetTexDataAsAlpha8(&pixels, &width, &height);
    }
};

const FontAtlas& fontAtlas() {
    static const auto font = std::make_unique<FontAtlas>();
    return *font;
}

/// Composites coverage @p a of colour @p c over pixel (x, y) of @p image, when inside it.
void blend(Image& image, int x, int y, float a, const std::array<float, 3>& c) {
    if (x < 0 || y < 0 || x >= image.width || y >= image.height || a <= 0) return;
    float* p = &image.rgba[(size_t(y) * size_t(image.width) + size_t(x)) * 4];
    for (int k = 0; k < 3; ++k) p[k] = a * c[size_t(k)] + (1 - a) * p[k];
    p[3] = a + (1 - a) * p[3];
}

void drawGlyphs(Image& image, int x, int y, const std::string& text,
                const std::array<float, 3>& c) {
    const FontAtlas& f = fontAtlas();
    float pen = float(x);
    for (char ch : text) {
        const ImFontGlyph* g = f.font->FindGlyph(ImWchar(static_cast<unsigned char>(ch)));
        if (!g) continue;
        if (g->Visible) {
            const int u0 = int(std::lround(g->U0 * float(f.width)));
            const int v0 = int(std::lround(g->V0 * float(f.height)));
            const int w = int(std::lround((g->U1 - g->U0) * float(f.width)));
            const int h = int(std::lround((g->V1 - g->V0) * float(f.height)));
            const int gx = int(std::lround(pen + g->X0)), gy = y + int(std::lround(g->Y0));
            for (int j = 0; j < h; ++j)
                for (int i = 0; i < w; ++i)
                    blend(
                        image, gx + i, gy + j,
                        float(f.pixels[size_t(v0 + j) * size_t(f.width) + size_t(u0 + i)]) / 255.0f,
                        c);
        }
        pen += g->AdvanceX;
    }
}

}  // namespace

void drawText(Image& image, int x, int y, const std::string& text,
              const std::array<float, 3>& colour) {
    drawGlyphs(image, x + 1, y + 1, text, {0, 0, 0});
    drawGlyphs(image, x, y, text, colour);
}

Image contactSheet(const std::vector<Panel>& panels, int columns,
                   const std::array<float, 3>& background) {
    if (panels.empty() || columns < 1)
        fail(ErrorCategory::Usage, "a contact sheet needs panels and columns");
    const int w = panels[0].image.width, h = panels[0].image.height;
    for (const Panel& p : panels)
        if (p.image.width != w || p.image.height != h)
            fail(ErrorCategory::Usage, "contact sheet: panel '", p.caption, "' is ", p.image.width,
                 "x", p.image.height, ", not ", w, "x", h);
    const int cols = std::min(columns, int(panels.size()));
    const int rows = (int(panels.size()) + cols - 1) / cols;
    Image sheet;
    sheet.width = cols * w;
    sheet.height = rows * h;
    sheet.rgba.assign(size_t(sheet.width) * size_t(sheet.height) * 4, 1.0f);
    for (size_t i = 0; i < sheet.rgba.size(); i += 4)
        for (int k = 0; k < 3; ++k) sheet.rgba[i + size_t(k)] = background[size_t(k)];
    for (size_t n = 0; n < panels.size(); ++n) {
        const int ox = int(n) % cols * w, oy = int(n) / cols * h;
        const Image& img = panels[n].image;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) {
                const float* s = &img.rgba[(size_t(y) * size_t(w) + size_t(x)) * 4];
                float* d = &sheet.rgba[(size_t(oy + y) * size_t(sheet.width) + size_t(ox + x)) * 4];
                // Premultiplied over the opaque background.
                for (int k = 0; k < 3; ++k) d[k] = s[k] + (1 - s[3]) * d[k];
            }
        drawText(sheet, ox + 6, oy + 5, panels[n].caption);
    }
    return sheet;
}

}  // namespace volcast::view
