// Shared between GLSL (shaders/*.comp) and C++ (src/vk/, src/stream/): binding indices,
// workgroup size, page-table codes, cell and LUT sizes and the std140 parameter block.
// Compiles as both, like NanoVDB's PNanoVDB.h. Every struct member is a 16-byte vector so
// std140 and C++ layouts agree without padding rules; TestShaderLayout checks each offset.
#ifndef VOLCAST_SHADERS_SHARED_H
#define VOLCAST_SHADERS_SHARED_H

#ifdef __cplusplus
#include <cstdint>
namespace volcast::gpu {
struct vec4 { float x, y, z, w; };
struct ivec4 { int32_t x, y, z, w; };
struct uvec4 { uint32_t x, y, z, w; };
#define VC_CONST constexpr uint32_t
#else
#define VC_CONST const uint
#endif

VC_CONST WORKGROUP_SIZE_X = 8;
VC_CONST WORKGROUP_SIZE_Y = 8;  // raycast.comp's pixelOfInvocation() tiles 8x8 workgroups
#ifdef __cplusplus
static_assert(WORKGROUP_SIZE_X == 8 && WORKGROUP_SIZE_Y == 8, "pixelOfInvocation() assumes 8x8");
#endif

VC_CONST BINDING_PARAMS = 0;      // uniform RenderParams
VC_CONST BINDING_PAGE_TABLE = 1;  // uniform texel buffer r32ui: uint per brick of every level
VC_CONST BINDING_ATLAS = 2;       // sampler3D: density bricks with their aprons
VC_CONST BINDING_LUT = 3;         // sampler2D: row 0 data TF, row 1 gradient TF, row 2 curvature map
VC_CONST BINDING_TABLE2D = 4;     // sampler2D: 2D (value, |grad|) table
VC_CONST BINDING_OUTPUT = 5;      // image2D rgba32f
VC_CONST BINDING_COUNTERS = 6;    // storage buffer: Counters
VC_CONST BINDING_GRADIENT_ATLAS = 7;  // sampler3D rgba32f: precomputed gradients (index units)
VC_CONST BINDING_RAYS = 8;        // storage buffer: 2 vec4 per pixel (first sample, count; step)
VC_CONST BINDING_MARKS = 9;       // storage buffer: uint per page: requests, then last uses
VC_CONST BINDING_STATE = 10;      // storage buffer: RayState per pixel (resumable rays)
VC_CONST BINDING_SKIP_MAP = 11;   // usampler3D r8ui: per cell of the level, 0 or its distance to a visible one

// Page-table entries: bits 0-29 the atlas slot as x | y << 10 | z << 20 (slot coordinates, so
// the shader needs no division; PAGE_NO_SLOT: not resident), plus flags. Every sample reads
// only its own brick's slot (its apron covers the sample's whole stencil), so a brick that is
// constant (it and its 26 neighbours hold only background) or transparent under the TF is
// never resident; any other brick is streamed in when a ray asks for it.
VC_CONST PAGE_SLOT_MASK = 0x3FFFFFFFu;
VC_CONST PAGE_NO_SLOT = 0x3FFFFFFFu;
VC_CONST PAGE_SLOT_BITS = 10;           // per axis: slots 0..1022 (1023 everywhere is NO_SLOT)
VC_CONST PAGE_CONSTANT = 0x40000000u;  // every voxel it can be sampled at is the background
VC_CONST PAGE_SKIP = 0x80000000u;      // the TF makes every sample in it transparent

// TF kinds (TransferFunction.h's TfKind, in order).
VC_CONST TF_DATA = 0;
VC_CONST TF_GRADIENT = 1;
VC_CONST TF_THRESHOLDED = 2;
VC_CONST TF_WEIGHTED_2D = 3;
VC_CONST TF_TABLE_2D = 4;
VC_CONST TF_CURVATURE = 5;

// Gradient modes (RenderSettings.h's GradientMode, in order).
VC_CONST GRADIENT_PRECOMPUTED_CD6 = 0;
VC_CONST GRADIENT_PRECOMPUTED_CD27 = 1;
VC_CONST GRADIENT_DYNAMIC_CD6 = 2;
VC_CONST GRADIENT_SPHERICAL = 3;
VC_CONST GRADIENT_PRECOMPUTED_ADAPTIVE = 4;

VC_CONST SHADING_NONE = 0;
VC_CONST SHADING_PHONG = 1;
VC_CONST SHADING_BLINN_PHONG = 2;

VC_CONST MAX_SPHERE_SAMPLES = 1024;

// Texels per baked TF row (BINDING_LUT); the host decides transparency at the same resolution.
VC_CONST LUT_SIZE = 4096;

// Empty-space skipping inside bricks: cells of max(CELL_MIN_EDGE, brick / CELLS_PER_BRICK_EDGE)
// voxels a side, so a brick has at most 4^3 cells (one bit each in a 64-bit mask).
VC_CONST CELL_MIN_EDGE = 8;
VC_CONST CELLS_PER_BRICK_EDGE = 4;  // n of eq. 3; n / 2 directions are stored

// A ray's progress between passes: rays stop at a brick that is not resident, ask for it and
// resume there in the next pass, with the same samples composited in the same order.
struct RayState {
    vec4 acc;       // premultiplied colour and opacity so far
    ivec4 next;     // x: next sample index (-1 when finished); yzw: 0
};

struct Counters {
    uvec4 counts;   // x: samples classified (low 32 bits), z: their carries into the high
                    // 32 bits; y: rays waiting (for bricks, or paused); w: rays paused
                    // (their trips in this pass ran out)
};

struct RenderParams {
    vec4 eye;          // xyz: camera eye (world, mm); w: orthographic half width (0: perspective)
    vec4 forward;      // xyz: view direction; w: tan(fovY / 2)
    vec4 right;        // xyz; w: aspect (width / height)
    vec4 up;           // xyz
    vec4 indexToWorldT0, indexToWorldT1, indexToWorldT2;  // rows of inverse^T (gradients)
    vec4 dims;         // xyz: dims of the rendered level; w: 0 (the rays carry their steps)
    ivec4 bricks;      // xyz: bricks per axis; w: brick edge (voxels)
    ivec4 slots;       // xyz: slots per atlas axis; w: slot edge (brick + 2 * apron)
    vec4 atlasScale;   // xyz: 1 / atlas texels per axis; w: apron (voxels)
    vec4 background;   // straight RGBA under the volume
    vec4 tfDomain;     // x, y: data TF domain as (lo, 1 / (hi - lo)); z, w: gradient TF domain
    vec4 tfParams;     // x: threshold; y: w_d; z: w_g; w: w_k
    vec4 table2D;      // x, y: value range, z, w: gradient range of the 2D table, each as
                       // (lo, 1 / (hi - lo))
    vec4 curvature;    // x: d (voxels); y, z: curvature map domain (lo, 1 / (hi - lo)); w: has
                       // map (0/1)
    vec4 curvatureFlat;  // x: eq. 7's eps, the flat-gradient magnitude (units per mm); yzw: 0
    vec4 shading;      // ambient, diffuse, specular, shininess
    vec4 misc;         // x: ERT threshold; y: background density; z: gradient d; w: shading eps
    ivec4 modes;       // x: TF kind; y: gradient mode; z: shading model; w: sphere directions
    ivec4 image;       // x: width; y: height; z: LUT size; w: 0
    ivec4 stream;      // x: first page of this level; y: pass stamp; z: 1 on a frame's first
                       // pass; w: pages of all levels (the last-use marks follow the requests)
    vec4 sampling;     // x: sphere radius r; y: opacity-correction exponent (the step over
                       // the TF's unit distance); z, w: density = z + w * atlas texel (0, 1
                       // for r32f)
    vec4 sphereInverse0, sphereInverse1, sphereInverse2;  // rows of the LS normalisation
    vec4 sphereDirections[MAX_SPHERE_SAMPLES / 2];
};

#ifdef __cplusplus
}  // namespace volcast::gpu
#endif
#undef VC_CONST
#endif
