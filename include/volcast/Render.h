#pragma once
/// @file volcast/Render.h
/// Rendering a store: the camera, the render settings and their units, the Vulkan ray caster
/// streaming bricks through an atlas, the double-precision CPU reference, and images.
#include "reference/ReferenceRenderer.h"
#include "render/Camera.h"
#include "render/Image.h"
#include "render/RenderSettings.h"
#include "render/Renderer.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"
