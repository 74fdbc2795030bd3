"""rendernode against Mitsuba 3 on the bundled Cornell box: same scene, same path length, same
machine, one process each, in the same run.

    .venv/bin/pip install -r bench/mitsuba/requirements.txt
    DRJIT_LIBLLVM_PATH=/path/to/libLLVM-19.so .venv/bin/python bench/mitsuba/compare.py \
        [--size 256] [--spp 64,512] [--depth 8] [--reference-spp 8192] [--runs 3]
        [--scene cornell|glass|heavy] [--rr-start-depth N] [--rr-survival-scale S] [--regions N]

Mitsuba's LLVM backend needs libLLVM 19 (Debian 12 has it as libllvm19: `apt-get download
libllvm19`, `dpkg -x` it, and point DRJIT_LIBLLVM_PATH at usr/lib/x86_64-linux-gnu/libLLVM-19.so.1).

For every sample count it prints, per renderer, the whole process's wall time (the median of
--runs; the two renderers take turns run by run, Mitsuba's JIT cache warm after a first run),
camera samples per second, the MSE against the renderer's own high-sample reference (each
measures its own noise; the mean over the runs, each with a seed of its own), the efficiency
1/(MSE x time), and the ratios: throughput as the median of the pairs' time ratios (with their
range), efficiency as that times the ratio of the MSEs. The mean RGB of the two references shows
the scenes agree.
--scene heavy replaces the box's two blocks by a bumpy rough-gold ball of 1,048,576 triangles, a smooth glass
ball (a mesh of 32,768) and a checker-textured floor (a 1024x1024 PNG), written once as OBJ and
PNG files that both renderers load; the peak RSS of each process is printed too. Its conductor
differs at grazing angles: rendernode uses Schlick's Fresnel on base_color, Mitsuba's
roughconductor a perfect reflector tinted by it (each measures against its own reference).
Path length: rendernode's --max-depth N counts bounces; Mitsuba's max_depth counts the emitter
hit too, so it gets N + 1. Both use a box pixel filter.
"""

import argparse
import json
import math
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes" / "cornell-box" / "scene.json"
OBJ = ROOT / "scenes" / "cornell-box" / "cornell_box.obj"
CLI = ROOT / "build" / "client" / "rendernode"

# The bundled scene's materials per OBJ group, and its light (scenes/cornell-box/scene.json).
ALBEDO = {"white": [0.725, 0.71, 0.68], "red": [0.63, 0.065, 0.05], "green": [0.14, 0.45, 0.091]}
GROUPS = {"floor": "white", "ceiling": "white", "back_wall": "white", "green_wall": "green",
          "red_wall": "red", "short_block": "white", "tall_block": "white"}
LIGHT_CORNER, LIGHT_U, LIGHT_V = [343.0, 548.7, 227.0], [0.0, 0.0, 105.0], [-130.0, 0.0, 0.0]
RADIANCE = [17, 12, 4]

# --scene glass: the same box with a smooth glass cube and a rough glass one (GGX alpha =
# roughness^2 = 0.09) standing 1 mm above the floor. (center, edge length) Resting on it, a
# cube's bottom face and the floor are coplanar: which of the two a ray meets there is
# decided by each renderer's own tie-breaking, and the two references then differed by 0.8%
# (0.1% once the smooth cube was lifted).
GLASS = [("glass_cube", [185.0, 83.5, 169.0], 165.0, 0.0),
         ("frosted_cube", [368.0, 83.5, 351.0], 165.0, 0.3)]


# --scene heavy: (name, OBJ file, rendernode material, Mitsuba bsdf)
HEAVY_MATERIALS = [
    {"name": "gold", "type": "conductor", "base_color": [1.0, 0.78, 0.34], "roughness": 0.3},
    {"name": "glass", "type": "dielectric", "ior": 1.5},
    {"name": "checker", "type": "diffuse", "base_color_texture": "checker.png"},
]


def sphere_obj(path, center, radius, rings, segments, bump):
    """A UV sphere with smooth vertex normals; `bump` displaces it with a few lobes. Faces are
    wound outward (counter-clockwise seen from outside)."""
    lines = []
    normals = []
    for i in range(rings + 1):
        theta = math.pi * i / rings
        for j in range(segments):
            phi = 2 * math.pi * j / segments
            d = (math.sin(theta) * math.cos(phi), math.cos(theta), math.sin(theta) * math.sin(phi))
            r = radius * (1 + bump * math.sin(7 * theta) * math.sin(5 * phi))
            lines.append("v %.5f %.5f %.5f\n" % tuple(c + r * x for c, x in zip(center, d)))
            normals.append(d)
    lines += ["vn %.5f %.5f %.5f\n" % n for n in normals]
    for i in range(rings):
        for j in range(segments):
            a = i * segments + j + 1
            b = i * segments + (j + 1) % segments + 1
            c, e = a + segments, b + segments
            lines.append("f %d//%d %d//%d %d//%d\n" % (a, a, b, b, e, e))
            lines.append("f %d//%d %d//%d %d//%d\n" % (a, a, e, e, c, c))
    path.write_text("".join(lines))
    return 2 * rings * segments


def heavy_assets(directory):
    """The heavy scene's meshes and texture (written once per run)."""
    directory.mkdir(exist_ok=True)
    # Where the two blocks stood (the heavy scene has none).
    triangles = sphere_obj(directory / "bumpy.obj", [370, 130, 360], 120, 512, 1024, 0.06)
    triangles += sphere_obj(directory / "glass_ball.obj", [175, 100, 170], 100, 128, 128, 0.0)
    # The floor, just above the box's, with uvs repeating the checker 6 times.
    (directory / "floor.obj").write_text(
        "v 0 0.5 0\nv 556 0.5 0\nv 556 0.5 560\nv 0 0.5 560\n"
        "vt 0 0\nvt 6 0\nvt 6 6\nvt 0 6\nvn 0 1 0\n"
        "f 1/1/1 4/4/1 3/3/1\nf 1/1/1 3/3/1 2/2/1\n")
    triangles += 2
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    cells = (np.add.outer(np.arange(1024) // 128, np.arange(1024) // 128) % 2).astype(np.uint8)
    rgb = np.stack([cells * 200 + 30, cells * 180 + 40, cells * 120 + 60], axis=-1).astype(np.uint8)
    mi.Bitmap(rgb, pixel_format=mi.Bitmap.PixelFormat.RGB).write(str(directory / "checker.png"))
    return triangles


HEAVY_OBJECTS = [("bumpy", "bumpy.obj", "gold"), ("glass_ball", "glass_ball.obj", "glass"),
                 ("checker_floor", "floor.obj", "checker")]


def heavy_bsdf(material, directory):
    if material == "gold":
        return {"type": "roughconductor", "material": "none", "distribution": "ggx",
                "alpha": 0.3 ** 2, "specular_reflectance": {"type": "rgb",
                                                            "value": [1.0, 0.78, 0.34]}}
    if material == "glass":
        return {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}
    return {"type": "diffuse", "reflectance": {"type": "bitmap",
                                               "filename": str(directory / "checker.png")}}


def split_obj(directory):
    """One OBJ per group (Mitsuba loads a file as one mesh)."""
    vertices, groups, current = [], {}, None
    for line in OBJ.read_text().splitlines():
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        if parts[0] == "v":
            vertices.append(parts[1:4])
        elif parts[0] == "o":
            current = parts[1]
            groups[current] = []
        elif parts[0] == "f":
            groups[current].append([int(p.split("/")[0]) for p in parts[1:]])
    paths = {}
    for name, faces in groups.items():
        used = sorted({i for f in faces for i in f})
        index = {v: k + 1 for k, v in enumerate(used)}
        text = "".join("v %s\n" % " ".join(vertices[i - 1]) for i in used)
        text += "".join("f %s\n" % " ".join(str(index[i]) for i in f) for f in faces)
        paths[name] = directory / ("%s.obj" % name)
        paths[name].write_text(text)
    return paths


def mitsuba_scene(mi, objs, size, depth, glass=False, heavy=None):
    scene = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": depth + 1},
        "sensor": {
            "type": "perspective", "fov": 39.3077, "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=[278, 273, -800],
                                                       target=[278, 273, -799], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": size, "height": size,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent"},
        },
    }
    for name, path in objs.items():
        if name not in GROUPS or (heavy and name.endswith("_block")):
            continue  # the OBJ's light group: the scene lights with the quad below instead
        scene[name] = {"type": "obj", "filename": str(path), "face_normals": True,
                       "bsdf": {"type": "diffuse",
                                "reflectance": {"type": "rgb", "value": ALBEDO[GROUPS[name]]}}}
    for name, center, edge, roughness in (GLASS if glass else []):
        bsdf = ({"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0} if roughness == 0 else
                {"type": "roughdielectric", "distribution": "ggx", "alpha": roughness ** 2,
                 "int_ior": 1.5, "ext_ior": 1.0})
        scene[name] = {"type": "cube", "bsdf": bsdf,
                       "to_world": mi.ScalarTransform4f().translate(center).scale(edge / 2)}
    for name, obj, material in (HEAVY_OBJECTS if heavy else []):
        scene[name] = {"type": "obj", "filename": str(heavy / obj),
                       "bsdf": heavy_bsdf(material, heavy)}
    # The quad light as a rectangle: Mitsuba's spans [-1, 1]^2 in xy, facing +z.
    c = np.array(LIGHT_CORNER) + 0.5 * (np.array(LIGHT_U) + np.array(LIGHT_V))
    u, v = 0.5 * np.array(LIGHT_U), 0.5 * np.array(LIGHT_V)
    n = np.cross(u, v)
    n = n / np.linalg.norm(n)
    if n[1] > 0:  # it faces down, into the box
        u, n = -u, -n
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = u, v, n, c
    scene["light"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f(m.tolist()),
                      "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0}},
                      "emitter": {"type": "area", "radiance": {"type": "rgb", "value": RADIANCE}}}
    return scene


def run_mitsuba_child(args):
    """The timed Mitsuba process: builds the scene, renders, writes the image as .npy."""
    import mitsuba as mi

    mi.set_variant(args.variant)
    with tempfile.TemporaryDirectory() as tmp:
        heavy = pathlib.Path(args.heavy_dir) if args.scene == "heavy" else None
        scene = mi.load_dict(mitsuba_scene(mi, split_obj(pathlib.Path(tmp)), args.size,
                                           args.depth, args.scene == "glass", heavy))
        image = mi.render(scene, spp=args.child_spp, seed=args.seed)
        np.save(args.output, np.array(image))


PEAK_RSS = {}  # renderer -> the largest peak RSS of its processes, MiB


def timed(command, who):
    """Wall seconds of one whole process; its peak RSS goes into PEAK_RSS[who]."""
    start = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit("%s failed: %s" % (who, " ".join(command)))
    PEAK_RSS[who] = max(PEAK_RSS.get(who, 0), usage.ru_maxrss / 1024)
    return seconds


def mitsuba(args, spp, output, seed=0):
    return timed([sys.executable, __file__, "--child", "--child-spp", str(spp), "--seed", str(seed),
                  "--size", str(args.size), "--depth", str(args.depth), "--variant", args.variant,
                  "--scene", args.scene, "--heavy-dir", str(args.heavy_dir),
                  "--output", str(output)], "mitsuba")


def rendernode_scene(args, work):
    """The bundled scene, or (--scene glass) a copy with the two glass cubes added, or (--scene
    heavy) one with the heavy scene's objects."""
    scene = json.loads(SCENE.read_text())
    for o in scene["objects"]:
        o["mesh"] = str(OBJ)
    if args.rr_start_depth:
        scene["render"]["rr_start_depth"] = args.rr_start_depth
    if args.rr_survival_scale:
        scene["render"]["rr_survival_scale"] = args.rr_survival_scale
    if args.scene == "cornell":
        path = work / "cornell" / "scene.json"
        path.parent.mkdir(exist_ok=True)
        path.write_text(json.dumps(scene))
        return path
    if args.scene == "heavy":
        scene["objects"] = [o for o in scene["objects"] if not o["name"].endswith("_block")]
        scene["materials"] += [dict(m) for m in HEAVY_MATERIALS]
        for m in scene["materials"]:
            if "base_color_texture" in m:
                m["base_color_texture"] = str(args.heavy_dir / m["base_color_texture"])
        for name, obj, material in HEAVY_OBJECTS:
            scene["objects"].append({"name": name, "mesh": str(args.heavy_dir / obj),
                                     "material": material})
        path = args.heavy_dir / "scene.json"
        path.write_text(json.dumps(scene))
        return path
    scene["materials"] += [
        {"name": "glass", "type": "dielectric", "ior": 1.5},
        {"name": "frosted", "type": "dielectric", "ior": 1.5, "roughness": 0.3}]
    for name, center, edge, roughness in GLASS:
        scene["objects"].append({"name": name, "primitive": {"type": "box", "size": 1},
                                 "material": "glass" if roughness == 0 else "frosted",
                                 "transform": {"scale": [edge, edge, edge], "translate": center}})
    path = work / "glass" / "scene.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(scene))
    return path


def rendernode(args, spp, directory, seed=0):
    return timed([str(CLI), "render", "--local", str(args.scene_path), "--spp", str(spp), "--resolution",
                     "%dx%d" % (args.size, args.size), "--max-depth", str(args.depth), "--seed",
                     str(seed), "--out", str(directory)], "rendernode")


def load_rendernode(directory):
    """rendernode's beauty EXR, read with Mitsuba's own image reader."""
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    exr = next(directory.glob("*.0001.exr"))
    return np.array(mi.Bitmap(str(exr)))[..., :3]


def region_mse(image, reference, n):
    h, w = reference.shape[:2]
    return [float(np.mean((image[y * h // n:(y + 1) * h // n, x * w // n:(x + 1) * w // n] -
                           reference[y * h // n:(y + 1) * h // n, x * w // n:(x + 1) * w // n]) ** 2))
            for y in range(n) for x in range(n)]


def region_interval(regions, draws=2000):
    """A 90% bootstrap interval of each region's MSE ratio: the runs of each renderer resampled
    with replacement. A region's MSE moves by tens of percent from seed to seed (a few bright
    paths weigh much), so a ratio from a handful of runs needs its interval beside it."""
    r, m = np.array(regions["rendernode"]), np.array(regions["mitsuba"])
    rng = np.random.default_rng(1)
    resampled = np.array([r[rng.integers(0, len(r), len(r))].mean(axis=0) /
                          m[rng.integers(0, len(m), len(m))].mean(axis=0) for _ in range(draws)])
    return np.percentile(resampled, 5, axis=0), np.percentile(resampled, 95, axis=0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--spp", default="64,512")
    p.add_argument("--depth", type=int, default=8)
    p.add_argument("--reference-spp", type=int, default=8192)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--variant", default="llvm_ad_rgb")
    p.add_argument("--scene", choices=["cornell", "glass", "heavy"], default="cornell")
    p.add_argument("--heavy-dir", default="", help=argparse.SUPPRESS)
    p.add_argument("--rr-start-depth", type=int, default=0,
                   help="rendernode's render.rr_start_depth (0: the scene's, 3)")
    p.add_argument("--rr-survival-scale", type=float, default=0,
                   help="rendernode's render.rr_survival_scale (0: the scene's, 1)")
    p.add_argument("--regions", type=int, default=4, help="per-region MSE ratios on an NxN grid")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--child-spp", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--output", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        return run_mitsuba_child(args)
    work = pathlib.Path(tempfile.mkdtemp(prefix="rendernode-vs-mitsuba-"))
    args.heavy_dir = work / "heavy"
    triangles = heavy_assets(args.heavy_dir) if args.scene == "heavy" else 0
    args.scene_path = rendernode_scene(args, work)
    # References, with seeds of their own; and one Mitsuba run to warm its JIT cache.
    mitsuba(args, 4, work / "warm.npy")
    mitsuba(args, args.reference_spp, work / "mi_ref.npy", seed=12345)
    rendernode(args, args.reference_spp, work / "rn_ref", seed=12345)
    mi_ref = np.load(work / "mi_ref.npy")[..., :3]
    rn_ref = load_rendernode(work / "rn_ref")
    what = {"cornell": "", "glass": " with a smooth and a rough glass cube",
            "heavy": " with %d triangles more in place of the blocks (rough gold, glass, a "
                     "textured floor)" % triangles}
    print("Cornell box%s %dx%d, max depth %d (Mitsuba max_depth %d), references at %d spp" %
          (what[args.scene], args.size, args.size, args.depth, args.depth + 1,
           args.reference_spp))
    print("mean RGB of the references: rendernode %s, Mitsuba %s" %
          (np.round(rn_ref.mean(axis=(0, 1)), 4), np.round(mi_ref.mean(axis=(0, 1)), 4)))
    print()
    print("| spp | renderer | wall s (median of %d) | M camera samples/s | MSE | "
          "efficiency 1/(MSE*s) |" % args.runs)
    print("|---|---|---|---|---|---|")
    ratios = []
    for spp in [int(s) for s in args.spp.split(",")]:
        # The two renderers take turns, run by run: this machine's speed drifts by +-20% over
        # minutes, and a ratio of two renders made seconds apart is what that drift leaves alone.
        seconds = {"rendernode": [], "mitsuba": []}
        errors = {"rendernode": [], "mitsuba": []}
        regions = {"rendernode": [], "mitsuba": []}
        for run in range(args.runs):
            for name in ("rendernode", "mitsuba"):
                # One image's MSE moves by +-20% from seed to seed here (a few bright paths weigh
                # much): every run has a seed of its own, and the MSE is their mean.
                reference = rn_ref if name == "rendernode" else mi_ref
                if name == "rendernode":
                    out = work / ("rn_%d_%d" % (spp, run))
                    seconds[name].append(rendernode(args, spp, out, seed=run + 1))
                    image = load_rendernode(out)
                else:
                    out = work / ("mi_%d_%d.npy" % (spp, run))
                    seconds[name].append(mitsuba(args, spp, out, seed=run + 1))
                    image = np.load(out)[..., :3]
                errors[name].append(float(np.mean((image - reference) ** 2)))
                regions[name].append(region_mse(image, reference, args.regions))
        rows = {}
        for name in ("rendernode", "mitsuba"):
            mse = statistics.mean(errors[name])
            s = statistics.median(seconds[name])
            rows[name] = (s, mse, np.mean(np.array(regions[name]), axis=0))
            print("| %d | %s | %.2f | %.2f | %.3g | %.3g |" %
                  (spp, name, s, args.size * args.size * spp / s / 1e6, mse, 1 / (mse * s)))
        (rs, rm, rr), (ms, mm, mr) = rows["rendernode"], rows["mitsuba"]
        # Throughput from the pairs: the median of Mitsuba's time over rendernode's, run by run.
        pairs = sorted(m / r for r, m in zip(seconds["rendernode"], seconds["mitsuba"]))
        speed = statistics.median(pairs)
        print("| %d | rendernode / Mitsuba | %.2fx time | %.2fx throughput (pairs %.2f-%.2f) | "
              "%.2fx MSE | %.2fx efficiency |" %
              (spp, 1 / speed, speed, pairs[0], pairs[-1], rm / mm, speed * mm / rm))
        ratios.append((spp, rr / mr, region_interval(regions)))
    print("\npeak RSS of one process: rendernode %.0f MiB, Mitsuba %.0f MiB" %
          (PEAK_RSS.get("rendernode", 0), PEAK_RSS.get("mitsuba", 0)))
    for spp, ratio, (low, high) in ratios:
        print("\nMSE ratio rendernode / Mitsuba per region at %d spp (%dx%d grid, top row first; "
              "in brackets a 90%% bootstrap interval over the runs):" %
              (spp, args.regions, args.regions))
        n = args.regions
        for y in range(n):
            print("  " + "  ".join("%.2f [%.2f-%.2f]" % (ratio[y * n + x], low[y * n + x],
                                                        high[y * n + x]) for x in range(n)))


if __name__ == "__main__":
    sys.exit(main())
