#!/usr/bin/env python3
"""Writes courtyard.gltf + courtyard.bin: the glTF 2.0 asset of scenes/gltf.

A tiled ground, a stone pedestal (metallic-roughness texture), a turntable node whose two
children (a gold orb and a glass orb, KHR_materials_transmission + KHR_materials_ior) turn
with it (a rotation animation, 2 s), an emissive lamp (KHR_materials_emissive_strength), a
camera, and KHR_lights_punctual sun and spot lights. Run from this directory; the output is
checked in, so the scene does not need Python.
"""
import json
import math
import struct

buffer = bytearray()
views, accessors = [], []


def add(data, fmt, count, kind, comp, target=None, minmax=None):
    while len(buffer) % 4:
        buffer.append(0)
    offset = len(buffer)
    buffer.extend(struct.pack("<" + fmt * (len(data)), *data))
    view = {"buffer": 0, "byteOffset": offset, "byteLength": len(buffer) - offset}
    if target:
        view["target"] = target
    views.append(view)
    acc = {"bufferView": len(views) - 1, "componentType": comp, "count": count, "type": kind}
    if minmax:
        acc["min"], acc["max"] = minmax
    accessors.append(acc)
    return len(accessors) - 1


def mesh(positions, normals, uvs, indices):
    xs, ys, zs = positions[0::3], positions[1::3], positions[2::3]
    n = len(positions) // 3
    return {
        "POSITION": add(positions, "f", n, "VEC3", 5126, 34962,
                        ([min(xs), min(ys), min(zs)], [max(xs), max(ys), max(zs)])),
        "NORMAL": add(normals, "f", n, "VEC3", 5126, 34962),
        "TEXCOORD_0": add(uvs, "f", n, "VEC2", 5126, 34962),
    }, add(indices, "H", len(indices), "SCALAR", 5123, 34963)


def plane(size, repeat):
    h = size / 2
    p = [-h, 0, -h, h, 0, -h, h, 0, h, -h, 0, h]
    return mesh(p, [0, 1, 0] * 4, [0, 0, repeat, 0, repeat, repeat, 0, repeat], [0, 2, 1, 0, 3, 2])


def box(sx, sy, sz):
    p, n, t, idx = [], [], [], []
    faces = [((1, 0, 0), (0, 0, -1), (0, 1, 0)), ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
             ((0, 1, 0), (1, 0, 0), (0, 0, -1)), ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
             ((0, 0, 1), (1, 0, 0), (0, 1, 0)), ((0, 0, -1), (-1, 0, 0), (0, 1, 0))]
    for normal, u, v in faces:
        base = len(p) // 3
        for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            c = [normal[i] + a * u[i] + b * v[i] for i in range(3)]
            p += [c[0] * sx / 2, c[1] * sy / 2, c[2] * sz / 2]
            n += list(normal)
            t += [(a + 1) / 2, (1 - b) / 2]
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return mesh(p, n, t, idx)


def sphere(radius, rings=24, segments=48):
    p, n, t, idx = [], [], [], []
    for r in range(rings + 1):
        theta = math.pi * r / rings
        for s in range(segments + 1):
            phi = 2 * math.pi * s / segments
            d = [math.sin(theta) * math.cos(phi), math.cos(theta), -math.sin(theta) * math.sin(phi)]
            p += [radius * x for x in d]
            n += d
            t += [s / segments, r / rings]
    for r in range(rings):
        for s in range(segments):
            a = r * (segments + 1) + s
            b = a + segments + 1
            idx += [a, b, a + 1, a + 1, b, b + 1]
    return mesh(p, n, t, idx)


def quat_y(degrees):
    a = math.radians(degrees) / 2
    return [0, math.sin(a), 0, math.cos(a)]


def look_rotation(eye, target):
    """Quaternion turning -z toward target with +y up (a glTF camera's orientation)."""
    f = [target[i] - eye[i] for i in range(3)]
    length = math.sqrt(sum(x * x for x in f))
    f = [x / length for x in f]
    r = [-f[2], 0, f[0]]  # f x up, up = +y
    length = math.sqrt(sum(x * x for x in r))
    r = [x / length for x in r]
    u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]]
    m = [[r[0], u[0], -f[0]], [r[1], u[1], -f[1]], [r[2], u[2], -f[2]]]  # columns r, u, -f
    w = math.sqrt(max(0, 1 + m[0][0] + m[1][1] + m[2][2])) / 2
    return [(m[2][1] - m[1][2]) / (4 * w), (m[0][2] - m[2][0]) / (4 * w),
            (m[1][0] - m[0][1]) / (4 * w), w]


meshes = []
for name, (attributes, indices), material in [
        ("ground", plane(10, 5), 0), ("pedestal", box(1.6, 0.5, 1.6), 1),
        ("orb", sphere(0.4), 2), ("glass_orb", sphere(0.35), 3), ("lamp", box(0.3, 0.3, 0.3), 4)]:
    meshes.append({"name": name, "primitives": [
        {"attributes": attributes, "indices": indices, "material": material}]})

times = add([0, 2 / 3, 4 / 3, 2], "f", 4, "SCALAR", 5126, None, ([0], [2]))
rotations = add(quat_y(0) + quat_y(120) + quat_y(240) + quat_y(360), "f", 4, "VEC4", 5126)

eye = [0.0, 2.2, 5.5]
gltf = {
    "asset": {"version": "2.0", "generator": "rendernode scenes/gltf/generate.py"},
    "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_transmission", "KHR_materials_ior",
                       "KHR_materials_emissive_strength"],
    "scene": 0,
    "scenes": [{"nodes": [0, 1, 2, 5, 6, 7, 8]}],
    "nodes": [
        {"name": "ground", "mesh": 0},
        {"name": "pedestal", "mesh": 1, "translation": [0, 0.25, 0]},
        {"name": "turntable", "translation": [0, 0.5, 0], "children": [3, 4]},
        {"name": "orb", "mesh": 2, "translation": [0.45, 0.4, 0]},
        {"name": "glass_orb", "mesh": 3, "translation": [-0.45, 0.35, 0]},
        {"name": "lamp", "mesh": 4, "translation": [1.8, 0.15, -1.2]},
        {"name": "shot", "camera": 0, "translation": eye,
         "rotation": look_rotation(eye, [0, 0.6, 0])},
        {"name": "sun", "rotation": [-0.3535534, 0.3535534, 0.1464466, 0.8535534],
         "extensions": {"KHR_lights_punctual": {"light": 0}}},
        {"name": "spot", "translation": [-2, 3, 1.5],
         "rotation": look_rotation([-2, 3, 1.5], [0, 0.5, 0]),
         "extensions": {"KHR_lights_punctual": {"light": 1}}},
    ],
    "cameras": [{"name": "shot", "type": "perspective",
                 "perspective": {"yfov": 0.62, "znear": 0.05, "aspectRatio": 1.7778}}],
    "extensions": {"KHR_lights_punctual": {"lights": [
        {"name": "sun", "type": "directional", "color": [1.0, 0.95, 0.85], "intensity": 1500},
        {"name": "spot", "type": "spot", "color": [0.8, 0.9, 1.0], "intensity": 1200,
         "spot": {"innerConeAngle": 0.25, "outerConeAngle": 0.45}}]}},
    "materials": [
        {"name": "tiles", "pbrMetallicRoughness": {
            "baseColorTexture": {"index": 0}, "metallicFactor": 0, "roughnessFactor": 0.9}},
        {"name": "stone", "pbrMetallicRoughness": {
            "baseColorFactor": [0.55, 0.52, 0.48, 1], "metallicFactor": 1,
            "roughnessFactor": 1, "metallicRoughnessTexture": {"index": 1}}},
        {"name": "gold", "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 0.78, 0.34, 1], "metallicFactor": 1, "roughnessFactor": 0.3}},
        {"name": "glass", "pbrMetallicRoughness": {
            "baseColorFactor": [0.9, 0.97, 1.0, 1], "metallicFactor": 0, "roughnessFactor": 0.05},
         "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1},
                        "KHR_materials_ior": {"ior": 1.5}}},
        {"name": "lamp", "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.1, 0.1, 1],
                                                   "metallicFactor": 0},
         "emissiveFactor": [1.0, 0.6, 0.3],
         "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 6}}},
    ],
    "textures": [{"source": 0, "sampler": 0}, {"source": 1, "sampler": 0}],
    "images": [{"uri": "tiles.png"}, {"uri": "stone_mr.png"}],
    "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}],
    "meshes": meshes,
    "animations": [{"name": "turn", "samplers": [
        {"input": times, "output": rotations, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}]}],
    "accessors": accessors,
    "bufferViews": views,
    "buffers": [{"uri": "courtyard.bin", "byteLength": len(buffer)}],
}
with open("courtyard.bin", "wb") as f:
    f.write(buffer)
with open("courtyard.gltf", "w") as f:
    json.dump(gltf, f, indent=1)
    f.write("\n")
