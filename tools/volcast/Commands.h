#pragma once
#include "Cli.h"

#include "classify/TransferFunction.h"
#include "render/RenderSettings.h"
#include "render/Renderer.h"
#include "store/Manifest.h"
#include "vk/VkRenderer.h"

#include <nlohmann/json.hpp>

namespace volcast::cli {
/// Every command of the volcast binary, in the order `volcast help` lists them.
const std::vector<CommandSpec>& commands();

// The scene options `render`, `view` and `bench render` share: the same options give the same
// image in each.

/// The render settings the scene options give for a store (camera default: the orbit view of
/// its world bounds).
RenderSettings renderSettings(const Args& a, const store::StoreManifest& m);
/// --gpu-budget and --host-budget.
vk::StreamingOptions streamingOptions(const Args& a);
/// --tf, else the built-in CT TF.
TransferFunction sceneTransferFunction(const Args& a);
/// What `render --stats` writes of a frame's account.
nlohmann::json statsJson(const RenderStats& st, const RenderSettings& s);
}  // namespace volcast::cli
