#version 450
// The ray caster: one invocation per pixel, front-to-back over one pyramid level through the
// page table and the brick atlas, resumable across passes (out-of-core streaming). It follows the sampling contract of src/render/RenderSettings.h, so that
// it takes the same samples as the CPU reference (src/reference/), which checks every image.
#extension GL_GOOGLE_include_directive : require
#include "include/Shared.h"

layout(local_size_x = WORKGROUP_SIZE_X, local_size_y = WORKGROUP_SIZE_Y) in;

layout(std140, binding = BINDING_PARAMS) uniform Params { RenderParams P; };
// Read through texel buffers, not storage buffers: lavapipe loads a storage buffer at a per-lane
// index one lane at a time, a texel fetch with one vector gather.
layout(binding = BINDING_PAGE_TABLE) uniform usamplerBuffer pages;
// Empty-space skipping: per cell of CELL^3 voxels of this level, 0 where a sample may be
// visible (or its brick is not resident yet), else the chessboard distance in cells to the
// nearest such cell (src/render/SkipMap.h): the cube of cells within distance - 1 is empty.
layout(binding = BINDING_SKIP_MAP) uniform usampler3D skipMap;
layout(binding = BINDING_ATLAS) uniform sampler3D atlas;
layout(binding = BINDING_LUT) uniform sampler2D lut;
layout(binding = BINDING_TABLE2D) uniform sampler2D table2D;
layout(binding = BINDING_OUTPUT, rgba32f) uniform writeonly image2D outImage;
layout(binding = BINDING_GRADIENT_ATLAS) uniform sampler3D gradientAtlas;
// Per pixel, set up on the host in double, two vec4: the index-space position of the ray's first
// sample (xyz) and its sample count (w), then the index-space step between samples (xyz: a
// world step of stepMm, so its index length depends on the direction). A camera or a volume
// far from the origin would lose the sample positions to float round-off if the shader
// intersected the box itself.
layout(std430, binding = BINDING_RAYS) readonly buffer Rays { vec4 rays[]; };

// Features a scene does not use are compiled out (specialization constants).
layout(constant_id = 0) const uint TF_KIND = TF_DATA;
layout(constant_id = 1) const uint GRADIENT_MODE = GRADIENT_DYNAMIC_CD6;
layout(constant_id = 2) const uint SHADING_MODEL = SHADING_NONE;
layout(constant_id = 3) const bool NEEDS_GRADIENT = false;
layout(constant_id = 4) const bool FILTER_IN_SHADER = true;
// A constant, so that the divisions by it below compile to multiplications and shifts.
layout(constant_id = 5) const int BRICK_SIZE = 32;
// The density is the gradient atlas's w (instead of the magnitude, which the TF does not read).
layout(constant_id = 6) const bool PACKED = false;
const int CELL = BRICK_SIZE / int(CELLS_PER_BRICK_EDGE) > int(CELL_MIN_EDGE)
                     ? BRICK_SIZE / int(CELLS_PER_BRICK_EDGE) : int(CELL_MIN_EDGE);  // stream::cellEdge

const bool TF_KIND_READS_GMAG = TF_KIND == TF_GRADIENT || TF_KIND == TF_THRESHOLDED ||
                                TF_KIND == TF_WEIGHTED_2D || TF_KIND == TF_TABLE_2D ||
                                TF_KIND == TF_CURVATURE;
// NEEDS_GRADIENT is the host's decision (a weighted 2D TF with w_g = 0 and no shading reads no
// gradient: its gradient atlas and apron are not there). A select, not &&: written with &&,
// lavapipe's SPIR-V front end rejected the shader ("wrong kind of value").
// Packed, the TF reads no magnitude (the host packs only then; a weighted 2D TF with w_g = 0
// classifies with a magnitude of 0, which its zero weight cancels).
const bool USES_GMAG = NEEDS_GRADIENT ? (PACKED ? false : TF_KIND_READS_GMAG) : false;
const bool PRECOMPUTED = GRADIENT_MODE == GRADIENT_PRECOMPUTED_CD6 ||
                         GRADIENT_MODE == GRADIENT_PRECOMPUTED_CD27 ||
                         GRADIENT_MODE == GRADIENT_PRECOMPUTED_ADAPTIVE;

// The brick being sampled: every sample reads only the slot of the brick that holds it, whose
// apron (atlasScale.w voxels) covers the sample's whole stencil (trilinear, gradient and
// curvature offsets), so one page lookup serves all its fetches. gOffset maps a voxel index
// to its atlas texel in that slot.
ivec3 gOffset = ivec3(0);
bool gResident = false;

// Index positions are clamped to [0, dims - 1] before interpolating: trilinear interpolation
// over edge-clamped voxels is constant beyond that box, so this is exact. w = q - floor(q) is
// exact in float, so the weights do not depend on the brick size or slot.
// Trilinear reconstruction at an atlas position: by the texture unit, or in the shader from
// eight texel fetches with float weights (exact weights, the same whatever the bricking;
// texture units may quantise the weights, e.g. to 8 bits).
vec4 sampleAtlas(sampler3D s, vec3 q) {
    q = clamp(q, vec3(0.0), P.dims.xyz - 1.0);
    vec3 f = floor(q);
    vec3 w = q - f;
    ivec3 i = ivec3(f) + gOffset;
    if (!FILTER_IN_SHADER)
        return textureLod(s, (vec3(i) + w + 0.5) * P.atlasScale.xyz, 0.0);
    vec4 c000 = texelFetch(s, i, 0), c100 = texelFetch(s, i + ivec3(1, 0, 0), 0);
    vec4 c010 = texelFetch(s, i + ivec3(0, 1, 0), 0), c110 = texelFetch(s, i + ivec3(1, 1, 0), 0);
    vec4 c001 = texelFetch(s, i + ivec3(0, 0, 1), 0), c101 = texelFetch(s, i + ivec3(1, 0, 1), 0);
    vec4 c011 = texelFetch(s, i + ivec3(0, 1, 1), 0), c111 = texelFetch(s, i + ivec3(1, 1, 1), 0);
    vec4 c00 = c000 + w.x * (c100 - c000), c10 = c010 + w.x * (c110 - c010);
    vec4 c01 = c001 + w.x * (c101 - c001), c11 = c011 + w.x * (c111 - c011);
    vec4 c0 = c00 + w.y * (c10 - c00), c1 = c01 + w.y * (c11 - c01);
    return c0 + w.z * (c1 - c0);
}

// A brick that is not resident while being sampled is constant: every voxel its stencils
// reach is the background, and so its gradients vanish.
float density(vec3 p) {
    // Packed, there is no density atlas (no caller reaches this then; kept for safety).
    if (PACKED) return gResident ? sampleAtlas(gradientAtlas, p).w : P.misc.y;
    // Narrow atlas formats hold (v - lo) / (hi - lo): map back (exact for r32f: 0 + 1 * t).
    return gResident ? P.sampling.z + P.sampling.w * sampleAtlas(atlas, p).r : P.misc.y;
}

// Index-space gradient at p by the chosen estimator.
vec3 gradientIndex(vec3 p) {
    if (PRECOMPUTED) {
        return gResident ? sampleAtlas(gradientAtlas, p).xyz : vec3(0.0);
    } else if (GRADIENT_MODE == GRADIENT_SPHERICAL) {
        vec3 sum = vec3(0.0);
        float r = P.sampling.x;
        for (int i = 0; i < P.modes.w; ++i) {
            vec3 d = P.sphereDirections[i].xyz;
            sum += (density(p + r * d) - density(p - r * d)) * d;
        }
        return vec3(dot(P.sphereInverse0.xyz, sum), dot(P.sphereInverse1.xyz, sum),
                    dot(P.sphereInverse2.xyz, sum));
    }
    float d = P.misc.z;  // eq. 2 on the trilinear reconstruction
    return vec3(density(p + vec3(d, 0, 0)) - density(p - vec3(d, 0, 0)),
                density(p + vec3(0, d, 0)) - density(p - vec3(0, d, 0)),
                density(p + vec3(0, 0, d)) - density(p - vec3(0, 0, d))) / (2.0 * d);
}

vec3 toWorldGradient(vec3 gi) {
    return vec3(dot(P.indexToWorldT0.xyz, gi), dot(P.indexToWorldT1.xyz, gi),
                dot(P.indexToWorldT2.xyz, gi));
}

// A length that neither overflows (|g| ~ 1e30: |g|^2 is Inf in float) nor underflows
// (|g| ~ 1e-30: |g|^2 is 0): the vector is scaled by its largest component first.
float safeLength(vec3 g) {
    float m = max(max(abs(g.x), abs(g.y)), abs(g.z));
    return m > 0.0 ? m * length(g / m) : 0.0;
}

// Domains come as (lo, 1 / (hi - lo)), the reciprocal formed on the host in double, so that
// value ranges near 1e-30 or 1e30 map exactly as well as float allows.
vec4 lut1D(float x, vec2 domain, int row) {
    float n = float(P.image.z);
    float f = clamp((x - domain.x) * domain.y, 0.0, 1.0);
    return textureLod(lut, vec2((0.5 + f * (n - 1.0)) / n, (float(row) + 0.5) / 3.0), 0.0);
}

// Eq. 6 as TransferFunction.h reads it: opacity-weighted colour, summed clamped opacity.
vec4 weighted(vec4 d, vec4 g) {
    float ad = P.tfParams.y * d.a, ag = P.tfParams.z * g.a;
    float a = ad + ag;
    vec3 c = a > 0.0 ? (ad * d.rgb + ag * g.rgb) / a : vec3(0.0);
    return vec4(c, clamp(a, 0.0, 1.0));
}

// Eq. 7, regularised where gradients vanish (TransferFunction.h, Geometry.h's curvatureEq7):
// per axis, the cosine between (gh, eps) and (gl, eps). Each 4-vector is divided by its own
// largest component first, so that nothing overflows (|g| ~ 1e30) and neither length underflows
// (gradients of very different magnitudes, eps = 0).
float curvatureAt(vec3 p) {
    float d = P.curvature.x;
    float eps = P.curvatureFlat.x;
    vec3 k;
    for (int a = 0; a < 3; ++a) {
        vec3 o = vec3(0.0);
        o[a] = d;
        vec3 gh = toWorldGradient(gradientIndex(p + o));
        vec3 gl = toWorldGradient(gradientIndex(p - o));
        vec3 mh = abs(gh), ml = abs(gl);
        float sh = max(max(max(mh.x, mh.y), mh.z), eps), sl = max(max(max(ml.x, ml.y), ml.z), eps);
        if (sh <= 0.0 || sl <= 0.0) {  // a vanishing gradient and eps = 0: flat
            k[a] = 1.0;
            continue;
        }
        vec3 h = gh / sh, l = gl / sl;
        float eh = eps / sh, el = eps / sl;  // each 4-vector's largest component is 1
        k[a] = (dot(h, l) + eh * el) / (sqrt(dot(h, h) + eh * eh) * sqrt(dot(l, l) + el * el));
    }
    return length(k);
}

// The world gradient at p and its magnitude (the stored one for precomputed gradients: one
// reconstruction gives the index-space gradient in xyz and the world magnitude in w; a brick
// that is not resident is constant).
void gradientAt(vec3 p, out vec3 gw, out float gmag) {
    if (PRECOMPUTED) {
        vec4 g = gResident ? sampleAtlas(gradientAtlas, p) : vec4(0.0);
        gw = toWorldGradient(g.xyz);
        gmag = PACKED ? 0.0 : g.w;  // packed, w is the density
    } else {
        gw = toWorldGradient(gradientIndex(p));
        gmag = USES_GMAG ? safeLength(gw) : 0.0;
    }
}

vec4 classify(float v, float gmag, vec3 p) {
    vec4 d = lut1D(v, P.tfDomain.xy, 0);
    if (TF_KIND == TF_DATA) return d;
    vec4 g = lut1D(gmag, P.tfDomain.zw, 1);
    if (TF_KIND == TF_GRADIENT) return g;
    if (TF_KIND == TF_THRESHOLDED) return v < P.tfParams.x ? g : d;
    if (TF_KIND == TF_WEIGHTED_2D) return weighted(d, g);
    if (TF_KIND == TF_TABLE_2D) {
        vec2 f = vec2((v - P.table2D.x) * P.table2D.y, (gmag - P.table2D.z) * P.table2D.w);
        // Cell centres at lo + (i + 0.5) (hi - lo) / n: the normalised coordinate is f itself,
        // clamp-to-edge holding the outer centres.
        return textureLod(table2D, clamp(f, 0.0, 1.0), 0.0);
    }
    // TF_CURVATURE, eq. 8: w_k * k' * (w_d a_d + w_g a_g), clamped once at the end.
    float ad = P.tfParams.y * d.a, ag = P.tfParams.z * g.a;
    vec3 c = ad + ag > 0.0 ? (ad * d.rgb + ag * g.rgb) / (ad + ag) : vec3(0.0);
    float k = curvatureAt(p);
    float kk = P.curvature.w > 0.5 ? lut1D(k, P.curvature.yz, 2).a : k;
    return vec4(c, clamp(P.tfParams.w * kk * (ad + ag), 0.0, 1.0));
}

vec4 shade(vec4 c, vec3 gWorld, vec3 viewDir) {
    if (SHADING_MODEL == SHADING_NONE || c.a <= 0.0) return c;
    float gl = safeLength(gWorld);
    if (gl <= 0.0) return c;
    // Fades to unshaded where the gradient vanishes: w = gl^2 / (gl^2 + eps^2), in a form
    // that stays finite for any gl and eps.
    float r = P.misc.w / gl;
    float w = 1.0 / (1.0 + r * r);
    if (w <= 0.0) return c;
    vec3 n = gWorld / gl;
    vec3 v = -viewDir;
    if (dot(n, v) < 0.0) n = -n;
    float diffuse = max(dot(n, v), 0.0);
    float spec = SHADING_MODEL == SHADING_PHONG
                     ? pow(max(2.0 * diffuse * diffuse - 1.0, 0.0), P.shading.w)
                     : pow(diffuse, P.shading.w);
    vec3 lit = c.rgb * (P.shading.x + P.shading.y * diffuse) + P.shading.z * spec;
    return vec4(w * lit + (1.0 - w) * c.rgb, c.a);
}

// Opacity correction 1 - (1 - a)^y as -expm1(y log1p(-a)), with short series where the
// arguments are small: written plainly in float, (1 - a)^y rounds near 1 and takes a small
// result with it (faint TFs at small steps: a 3% bias at a = 1e-4, step 1/64).
float correctedAlpha(float a, float y) {
    if (a >= 1.0) return 1.0;
    float l = a < 0.01 ? -a * (1.0 + a * (0.5 + a * (1.0 / 3.0 + a * 0.25))) : log(1.0 - a);
    float z = y * l;  // <= 0
    return z > -0.01 ? -z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0)))) : 1.0 - exp(z);
}

// Sample k's index-space position. precise: no fused multiply-add here and a separate one
// there, so every place that computes it gets the same bits (the skipping loop's box test must
// agree with the membership of the sample it classifies).
vec3 samplePosition(vec3 first, vec3 sd, int k) {
    precise vec3 p = first + float(k) * sd;
    return p;
}

// The pixel of this invocation: the workgroup's 8x8 tile in 4x2 blocks of 8 consecutive
// invocations. lavapipe runs 8 consecutive invocations as one SIMD vector until its last ray
// ends, and the rays of a compact block end closer together than those of a row: on two real
// CTs the vectors' trips fall by 6-13% (docs/benchmarks/renderer.md). A GPU's warp of 32 still
// gets an 8x4 block.
ivec2 pixelOfInvocation() {
    uint i = gl_LocalInvocationIndex;
    uvec2 inTile = uvec2(((i >> 3u) & 1u) * 4u + (i & 3u), (i >> 4u) * 2u + ((i >> 2u) & 1u));
    return ivec2(gl_WorkGroupID.xy * uvec2(WORKGROUP_SIZE_X, WORKGROUP_SIZE_Y) + inTile);
}

layout(std430, binding = BINDING_MARKS) buffer Marks { uint marks[]; };
layout(std430, binding = BINDING_STATE) buffer States { RayState states[]; };
layout(std430, binding = BINDING_COUNTERS) buffer CounterBlock { Counters counters; };

// Samples at first + k * sd for k in [0, count). A ray stops at a brick that is needed
// but not resident, records a request for it (marks[page] = pass stamp) and saves its state;
// the host uploads requested bricks and dispatches again until no ray waits. A straight ray
// crosses each (convex) brick in one run of samples, so a brick it has left is never needed
// by it again: evicting it cannot stall the ray, and each pass makes progress.
void main() {
    ivec2 px = pixelOfInvocation();
    if (px.x >= P.image.x || px.y >= P.image.y) return;
    uint pixel = uint(px.y * P.image.x + px.x);
    vec4 acc = vec4(0.0);
    int k0 = 0;
    if (P.stream.z == 0) {
        k0 = states[pixel].next.x;
        if (k0 < 0) return;  // finished in an earlier pass: its pixel is written
        acc = states[pixel].acc;
    }
    float u = 2.0 * (float(px.x) + 0.5) / float(P.image.x) - 1.0;
    float v = 1.0 - 2.0 * (float(px.y) + 0.5) / float(P.image.y);
    // World direction of the pixel's ray (only directions are formed here: no positions).
    vec3 dir;
    if (P.eye.w > 0.0) {
        dir = P.forward.xyz;
    } else {
        float t = P.forward.w;
        dir = normalize(P.forward.xyz + u * t * P.right.w * P.right.xyz + v * t * P.up.xyz);
    }
    vec4 ray = rays[2u * pixel];
    vec3 first = ray.xyz;
    int count = int(ray.w);
    vec3 sd = rays[2u * pixel + 1u].xyz;
    int taken = 0;
    int next = -1;  // where to resume; -1: finished
    int current = -1;  // page index of the brick being sampled
    int used = -1;     // the last brick marked as used in this pass
    uint page = 0u;
    const uint m = (1u << PAGE_SLOT_BITS) - 1u;
    // llvmpipe cuts a shader's loops short after 65535 trips, whatever their conditions
    // (Streaming.RaysLongerThanALoopOfTheDriverFinish: rays of 131073 samples came out neither
    // finished nor waiting; with a budget of 32768 trips of the skipping loop they still did,
    // the two loops' trips counting together): a ray pauses after MAX_PASS_TRIPS trips of the
    // skipping loop in one pass and resumes in the next. That loop runs at least once per
    // sample, so the two loops make at most twice as many trips.
    const int MAX_PASS_TRIPS = 16384;
    int trips = 0;
    bool paused = false;
    for (int k = k0; k < count; ++k) {
        // On to the next sample to classify, over empty cells: one skip-map fetch per jump
        // and no texels, so the lanes of a SIMD group that skip catch up cheaply and then
        // classify together (a skip in the outer loop would cost every lane a whole sample).
        // Lean on purpose: lavapipe runs every branch of a loop body for all lanes (masked),
        // so anything in here is paid by every jump.
        vec3 p;
        ivec3 q;
        for (;;) {
            if (++trips > MAX_PASS_TRIPS) {
                paused = true;
                break;
            }
            p = samplePosition(first, sd, k);
            q = ivec3(clamp(p, vec3(0.0), P.dims.xyz - 1.0));
            ivec3 c = q / CELL;
            int dist = int(texelFetch(skipMap, c, 0).r);
            if (dist == 0) break;
            // The empty cube around cell c. Faces at the volume's faces do not bound it:
            // clamped positions never cross them, so rays in the half voxel beyond jump too.
            ivec3 l = (c - (dist - 1)) * CELL, h = (c + dist) * CELL;
            vec3 lo = mix(vec3(-1e30), vec3(l), greaterThan(l, ivec3(0)));
            vec3 hi = mix(vec3(1e30), vec3(h), lessThan(h, ivec3(P.dims.xyz)));
            float exitK = 1e30;
            for (int a = 0; a < 3; ++a) {
                if (sd[a] > 0.0) exitK = min(exitK, (hi[a] - first[a]) / sd[a]);
                else if (sd[a] < 0.0) exitK = min(exitK, (lo[a] - first[a]) / sd[a]);
            }
            // To the first sample past the exit. Round-off in exitK could put that one sample
            // too far, so the sample before it must still lie in the box: the samples of a
            // straight ray in a convex box are consecutive (computed positions are monotonic
            // in k), and a sample belongs to the box whose integer bounds hold its clamped
            // position, as q above, so this test is exact, also for rays in the half voxel
            // beyond the faces. Where it fails, round-off put the landing one too far (a sample
            // on the exit face), so the sample before that is tested too; where both fail (a
            // grazing ray whose positions hover at a face), the ray advances by one sample
            // only, which is always right. Tests, not a loop walking back: a loop body runs
            // at least once for every lane on lavapipe.
            int kn = int(clamp(ceil(exitK), float(k + 1), float(count)));
            vec3 pp = clamp(samplePosition(first, sd, kn - 1), vec3(0.0), P.dims.xyz - 1.0);
            if (!(all(greaterThanEqual(pp, lo)) && all(lessThan(pp, hi)))) {
                // Sample k lies in the box, so a failed kn - 1 is past it: kn - 2 >= k.
                vec3 pq = clamp(samplePosition(first, sd, kn - 2), vec3(0.0), P.dims.xyz - 1.0);
                kn = all(greaterThanEqual(pq, lo)) && all(lessThan(pq, hi)) ? kn - 1 : k + 1;
            }
            k = kn;
            if (k >= count) break;
        }
        if (paused) {  // sample k is not classified yet: the next pass starts there
            next = k;
            break;
        }
        if (k >= count) break;
        // The brick of the sample: its page says where its voxels are, or that it is constant
        // (never uploaded), or that the ray must wait for it.
        ivec3 b = min(q / BRICK_SIZE, P.bricks.xyz - 1);
        int index = (b.z * P.bricks.y + b.y) * P.bricks.x + b.x;
        if (index != current) {
            current = index;
            page = texelFetch(pages, P.stream.x + index).r;
            uint slotBits = page & PAGE_SLOT_MASK;
            gResident = (page & PAGE_CONSTANT) == 0u && slotBits != PAGE_NO_SLOT;
            if ((page & (PAGE_SKIP | PAGE_CONSTANT)) == 0u && !gResident) {
                marks[P.stream.x + index] = uint(P.stream.y);
                next = k;
                break;
            }
            if (gResident) {
                ivec3 slot = ivec3(slotBits & m, (slotBits >> PAGE_SLOT_BITS) & m,
                                   (slotBits >> (2u * PAGE_SLOT_BITS)) & m);
                gOffset = slot * P.slots.w - b * BRICK_SIZE + int(P.atlasScale.w);
            }
        }
        // A brick the ray only jumped through is not marked as used: it is the first to go
        // when the atlas is full.
        if (gResident && current != used) {
            marks[P.stream.w + P.stream.x + current] = uint(P.stream.y);
            used = current;
        }
        ++taken;
        float value;
        vec3 gw = vec3(0.0);
        float gmag = 0.0;
        if (PACKED) {
            // One reconstruction: index-space gradient in xyz, density in w.
            vec4 g = gResident ? sampleAtlas(gradientAtlas, p) : vec4(0.0, 0.0, 0.0, P.misc.y);
            value = g.w;
            gw = toWorldGradient(g.xyz);
        } else {
            value = density(p);
            // A TF that reads the magnitude needs the gradient to classify; otherwise only
            // shading needs it, and only where the sample is not transparent.
            if (USES_GMAG) gradientAt(p, gw, gmag);
        }
        vec4 c = classify(value, gmag, p);
        if (c.a <= 0.0) continue;
        if (NEEDS_GRADIENT && !USES_GMAG && !PACKED) gradientAt(p, gw, gmag);
        c = shade(c, gw, dir);
        float a = correctedAlpha(c.a, P.sampling.y);
        float w = (1.0 - acc.a) * a;
        acc += vec4(w * c.rgb, w);
        if (acc.a >= P.misc.x) break;
    }
    // A 64-bit sum from 32-bit atomics: a pass may classify more than 2^32 samples.
    uint before = atomicAdd(counters.counts.x, uint(taken));
    if (before + uint(taken) < before) atomicAdd(counters.counts.z, 1u);
    if (next >= 0) atomicAdd(counters.counts.y, 1u);
    if (paused) atomicAdd(counters.counts.w, 1u);
    states[pixel].acc = acc;
    states[pixel].next = ivec4(next, 0, 0, 0);
    // Written every pass: a waiting ray shows its partial composite (progressive preview).
    vec4 bg = P.background;
    float rest = 1.0 - acc.a;
    imageStore(outImage, px, vec4(acc.rgb + rest * bg.rgb * bg.a, acc.a + rest * bg.a));
}
