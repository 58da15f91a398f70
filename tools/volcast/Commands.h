#pragma once
#include "Cli.h"

#include "classify/TransferFunction.h"
#include "converters/Convert.h"
#include "render/RenderSettings.h"
#include "render/Renderer.h"
#include "store/Manifest.h"
#include "store/StoreReader.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <nlohmann/json.hpp>

namespace volcast::cli {
/// Every command of the volcast binary, in the order `volcast help` lists them.
const std::vector<CommandSpec>& commands();

// The input and conversion options `convert` and the Python module share.

/// "synthetic:shepp-logan[:N]" or "synthetic:marschner-lobb[:N]", else a scan that
/// converters/OpenInput.h opens with the raw and DICOM options of @p a.
std::unique_ptr<VolumeSource> openScan(const std::vector<std::string>& inputs, const Args& a);
/// The conversion options of @p a for @p source (whose background hint is the default).
ConvertOptions convertOptions(const Args& a, const VolumeSource& source);
/// The processes `convert` is split across: this one alone, unless main() found itself
/// started as a rank of an MPI job.
Collective& job();
void setJob(Collective& job);

// The scene options `render`, `view` and `bench render` share: the same options give the same
// image in each.

/// The render settings the scene options give for a store (camera default: the orbit view of
/// its world bounds).
RenderSettings renderSettings(const Args& a, const store::StoreManifest& m);
/// --gpu-budget and --host-budget.
vk::StreamingOptions streamingOptions(const Args& a);
/// The Vulkan device of --backend vulkan (the default), --device and --validation; null for
/// --backend reference. Throws Error(Usage) for another backend.
std::unique_ptr<vk::Context> sceneContext(const Args& a);
/// The renderer `render` uses: the Vulkan ray caster on @p context with the streaming
/// options of @p a, or the CPU reference where @p context is null.
std::unique_ptr<Renderer> sceneRenderer(const Args& a, vk::Context* context,
                                        store::StoreReader& reader, const TransferFunction& tf,
                                        const RenderSettings& s);
/// Adds what `render --stats` writes beside the frame's account: the step and opacity unit in
/// mm at the level rendered, the samples and the seconds.
void addSamplingJson(nlohmann::json& j, const RenderStats& st, const RenderSettings& s,
                     const store::StoreManifest& m, const TransferFunction& tf);
/// --tf, else the built-in CT TF.
TransferFunction sceneTransferFunction(const Args& a);
/// Whether to enable Vulkan validation: --validation, else VOLCAST_VALIDATION=1|0, else the
/// build's default (on in Debug builds).
bool validationWanted(const Args& a);
/// What `render --stats` writes of a frame's account.
nlohmann::json statsJson(const RenderStats& st, const RenderSettings& s);
}  // namespace volcast::cli
