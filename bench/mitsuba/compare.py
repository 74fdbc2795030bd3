"""rendernode against Mitsuba 3 on the bundled Cornell box: same scene, same path length, same
machine, one process each, in the same run.

    .venv/bin/pip install -r bench/mitsuba/requirements.txt
    DRJIT_LIBLLVM_PATH=/path/to/libLLVM-19.so .venv/bin/python bench/mitsuba/compare.py \
        [--size 256] [--spp 64,512] [--depth 8] [--reference-spp 8192] [--runs 3]

Mitsuba's LLVM backend needs libLLVM 19 (Debian 12 has it as libllvm19: `apt-get download
libllvm19`, `dpkg -x` it, and point DRJIT_LIBLLVM_PATH at usr/lib/x86_64-linux-gnu/libLLVM-19.so.1).

For every sample count it prints, per renderer, the whole process's wall time (the median of
--runs, Mitsuba's JIT cache warm after a first run), camera samples per second, the MSE against
the renderer's own high-sample reference (each measures its own noise; the mean over the runs,
each with a seed of its own), the efficiency
1/(MSE x time), and the ratios. The mean RGB of the two references shows the scenes agree.
Path length: rendernode's --max-depth N counts bounces; Mitsuba's max_depth counts the emitter
hit too, so it gets N + 1. Both use a box pixel filter.
"""

import argparse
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
# roughness^2 = 0.09) standing on the floor. (center, edge length)
GLASS = [("glass_cube", [185.0, 82.5, 169.0], 165.0, 0.0),
         ("frosted_cube", [368.0, 82.5, 351.0], 165.0, 0.3)]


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


def mitsuba_scene(mi, objs, size, depth, glass=False):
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
        if name not in GROUPS:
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
        scene = mi.load_dict(mitsuba_scene(mi, split_obj(pathlib.Path(tmp)), args.size,
                                           args.depth, args.scene == "glass"))
        image = mi.render(scene, spp=args.child_spp, seed=args.seed)
        np.save(args.output, np.array(image))


def timed(command, env=None):
    start = time.perf_counter()
    subprocess.run(command, check=True, env=env, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def mitsuba(args, spp, output, seed=0):
    return timed([sys.executable, __file__, "--child", "--child-spp", str(spp), "--seed", str(seed),
                  "--size", str(args.size), "--depth", str(args.depth), "--variant", args.variant,
                  "--scene", args.scene, "--output", str(output)])


def rendernode_scene(args, work):
    """The bundled scene, or (--scene glass) a copy with the two glass cubes added."""
    if args.scene != "glass":
        return SCENE
    import json

    scene = json.loads(SCENE.read_text())
    for o in scene["objects"]:
        o["mesh"] = str(OBJ)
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
                     str(seed), "--out", str(directory)])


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


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--spp", default="64,512")
    p.add_argument("--depth", type=int, default=8)
    p.add_argument("--reference-spp", type=int, default=8192)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--variant", default="llvm_ad_rgb")
    p.add_argument("--scene", choices=["cornell", "glass"], default="cornell")
    p.add_argument("--regions", type=int, default=4, help="per-region MSE ratios on an NxN grid")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--child-spp", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--output", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        return run_mitsuba_child(args)
    work = pathlib.Path(tempfile.mkdtemp(prefix="rendernode-vs-mitsuba-"))
    args.scene_path = rendernode_scene(args, work)
    # References, with seeds of their own; and one Mitsuba run to warm its JIT cache.
    mitsuba(args, 4, work / "warm.npy")
    mitsuba(args, args.reference_spp, work / "mi_ref.npy", seed=12345)
    rendernode(args, args.reference_spp, work / "rn_ref", seed=12345)
    mi_ref = np.load(work / "mi_ref.npy")[..., :3]
    rn_ref = load_rendernode(work / "rn_ref")
    print("Cornell box%s %dx%d, max depth %d (Mitsuba max_depth %d), references at %d spp" %
          (" with a smooth and a rough glass cube" if args.scene == "glass" else "", args.size,
           args.size, args.depth, args.depth + 1, args.reference_spp))
    print("mean RGB of the references: rendernode %s, Mitsuba %s" %
          (np.round(rn_ref.mean(axis=(0, 1)), 4), np.round(mi_ref.mean(axis=(0, 1)), 4)))
    print()
    print("| spp | renderer | wall s (median of %d) | M camera samples/s | MSE | "
          "efficiency 1/(MSE*s) |" % args.runs)
    print("|---|---|---|---|---|---|")
    ratios = []
    for spp in [int(s) for s in args.spp.split(",")]:
        rows = {}
        for name in ("rendernode", "mitsuba"):
            # One image's MSE moves by +-20% from seed to seed here (a few bright paths weigh
            # much): every run has a seed of its own, and the MSE is their mean.
            seconds, errors, regions = [], [], []
            reference = rn_ref if name == "rendernode" else mi_ref
            for run in range(args.runs):
                if name == "rendernode":
                    out = work / ("rn_%d_%d" % (spp, run))
                    seconds.append(rendernode(args, spp, out, seed=run + 1))
                    image = load_rendernode(out)
                else:
                    out = work / ("mi_%d_%d.npy" % (spp, run))
                    seconds.append(mitsuba(args, spp, out, seed=run + 1))
                    image = np.load(out)[..., :3]
                errors.append(float(np.mean((image - reference) ** 2)))
                regions.append(region_mse(image, reference, args.regions))
            mse = statistics.mean(errors)
            s = statistics.median(seconds)
            rows[name] = (s, mse, np.mean(np.array(regions), axis=0))
            print("| %d | %s | %.2f | %.2f | %.3g | %.3g |" %
                  (spp, name, s, args.size * args.size * spp / s / 1e6, mse, 1 / (mse * s)))
        (rs, rm, rr), (ms, mm, mr) = rows["rendernode"], rows["mitsuba"]
        print("| %d | rendernode / Mitsuba | %.2fx time | %.2fx throughput | %.2fx MSE | "
              "%.2fx efficiency |" % (spp, rs / ms, ms / rs, rm / mm, (mm * ms) / (rm * rs)))
        ratios.append((spp, rr / mr))
    for spp, ratio in ratios:
        print("\nMSE ratio rendernode / Mitsuba per region at %d spp (%dx%d grid, top row first):" %
              (spp, args.regions, args.regions))
        for row in ratio.reshape(args.regions, args.regions):
            print("  " + "  ".join("%.2f" % v for v in row))


if __name__ == "__main__":
    sys.exit(main())
