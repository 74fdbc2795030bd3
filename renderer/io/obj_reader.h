// A fast reader for the OBJ files meshes are usually exported as, giving exactly what
// tinyobjloader gives (triangulated), in a fraction of its time.
//
// tinyobjloader takes about a second for a million triangles: it reads the text a character at a
// time through a stream and allocates a vector per face. This reader walks the bytes in place.
// It knows the statements exporters write (v, vn, vt, f with three or four corners, o, g, s,
// usemtl, mtllib, comments) and treats them as tinyobjloader does, down to the rounding of
// numbers and the split of quads along their shorter diagonal, so a scene renders the same
// whichever reader read it. Anything else (polygons of five corners or more, lines, points,
// tags, vertex colours, indices out of range, numbers it does not read whole) makes it decline,
// and the caller falls back to tinyobjloader, which also gives the errors.
#ifndef RENDERNODE_RENDERER_IO_OBJ_READER_H_
#define RENDERNODE_RENDERER_IO_OBJ_READER_H_

#include <tiny_obj_loader.h>

#include <string_view>
#include <vector>

namespace rendernode::renderer {

// Fills `attrib` (positions, normals, uvs), `shapes` (names, corner indices, a material per
// triangle) and `materials` (from `mtllib`, read through `mtl`) as
// tinyobj::LoadObj(..., triangulate = true, default_vcols_fallback = false) does. Returns false,
// leaving the outputs in any state, when the text needs tinyobjloader; `mtl` may then have been
// called for some of its material libraries.
bool ReadObjFast(std::string_view text,
                 tinyobj::MaterialReader& mtl,
                 tinyobj::attrib_t* attrib,
                 std::vector<tinyobj::shape_t>* shapes,
                 std::vector<tinyobj::material_t>* materials);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_OBJ_READER_H_
