// Source-code backends of the shade-tree compiler: GLSL 4.50 for the rasteriser and C++ for the
// native backend, emitted by one structured emitter (the two languages share expression
// syntax; each gets a preamble of helper functions with the bytecode's exact semantics).
#ifndef RENDERNODE_RENDERER_SHADE_BACKENDS_EMIT_H_
#define RENDERNODE_RENDERER_SHADE_BACKENDS_EMIT_H_

#include <string>

#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

// GLSL 4.50 helpers + a function
//   void rn_material(vec2 in_uv, vec3 in_position, vec3 in_normal, vec3 in_view,
//                    float in_object_id, float in_footprint, vec3 in_tangent,
//                    vec3 in_bitangent,
//                    inout vec3 out_base_color, inout float out_roughness,
//                    inout float out_metallic, inout float out_ior, inout float out_transmission,
//                    inout vec3 out_emission, inout vec3 out_normal,
//                    inout float out_subsurface_depth);
// that assigns the outputs the graph drives. Texture k is `uniform sampler2D rn_texture<k>`
// (linear RGB, uv v up), sampled with textureLod at the level of the footprint.
std::string EmitGlsl(const ShadeProgram& program);

// A self-contained C++ translation unit defining
//   extern "C" void <symbol>(const float* in, float* out, const void* sampler,
//                            void (*texture)(const void* sampler, int index, float u, float v,
//                                            float width, float* rgb));
// with the packed inputs and outputs of shade_vm.h (only connected outputs are written).
std::string EmitCpp(const ShadeProgram& program, const std::string& symbol);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SHADE_BACKENDS_EMIT_H_
