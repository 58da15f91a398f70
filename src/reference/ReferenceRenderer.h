#pragma once
/// @file ReferenceRenderer.h
/// The oracle: an independent double-precision CPU ray caster over the store's original
/// voxels (read through StoreReader, never through the atlas). It computes sample positions,
/// trilinear reconstruction, gradients, curvature, shading and compositing itself, sharing
/// only the transfer-function model and the contract of RenderSettings.h with the GPU path.
/// It favours clarity over speed (TBB over rows) and holds the rendered level in memory: small
/// volumes.

#include "classify/TransferFunction.h"
#include "render/Image.h"
#include "render/RenderSettings.h"
#include "render/Renderer.h"
#include "store/StoreReader.h"

#include <array>
#include <functional>

namespace volcast {

/// A known gradient field (units per mm) at a world position (mm).
using WorldGradient = std::function<std::array<double, 3>(const std::array<double, 3>& worldMm)>;

/// Renders the level that settings.lod picks (stream/Lod.h). Throws Error(Usage) when the
/// settings need a channel the store lacks (precomputed gradients without --store-gradient, or
/// of another estimator). With @p exactGradient, gradients (shading, magnitude, curvature) come
/// from it instead of any estimator: the ground truth of an analytic test volume, so that a
/// benchmark measures every estimator against the truth and not against one of them.
Image renderReference(store::StoreReader& store, const TransferFunction& tf,
                      const RenderSettings& settings, RenderStats* stats = nullptr,
                      const WorldGradient& exactGradient = {});

/// The reference as a Renderer: each frame reads the level it needs again (small volumes).
class ReferenceRenderer : public Renderer {
public:
    ReferenceRenderer(store::StoreReader& store, const TransferFunction& tf,
                      const RenderSettings& settings, WorldGradient exactGradient = {});
    Image render(const Camera& camera, RenderStats* stats = nullptr) override;

private:
    store::StoreReader& mStore;
    TransferFunction mTf;
    RenderSettings mSettings;
    WorldGradient mExact;
};

}  // namespace volcast
