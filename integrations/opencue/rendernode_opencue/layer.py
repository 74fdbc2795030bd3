"""pyoutline layers that render through rendernode.

RenderNodeLayer renders a scene's frame range, chunked as OpenCue chunks frames (`chunk`), each
task running `python -m rendernode_opencue.frame render` on its host against the node there.
split_frame() asks one node for a K-way equal-cost split of one frame (EstimateFrame) and
returns a layer per region plus a merge layer that depends on all of them: OpenCue spreads the
regions over K hosts, and the merge assembles the frame (`rendernode merge`).

The layers carry their command (serialize with use_pycuerun=False, or cuerun's simple mode);
with pycuerun they run the same code in _execute.
"""

import os
import shlex
import sys

import outline.layer
from outline.modules.shell import Shell

FRAME_TOKENS = "#FRAME_START#-#FRAME_END#"


def _runner():
    return [os.environ.get("RENDERNODE_OPENCUE_PYTHON", sys.executable), "-m",
            "rendernode_opencue.frame"]


def _options(spp=None, resolution=None, technique=None, out=None, region=None,
             noise_threshold=None, min_spp=None):
    args = []
    for flag, value in (("--spp", spp), ("--resolution", resolution), ("--technique", technique),
                        ("--out", out), ("--region", region), ("--min-spp", min_spp)):
        if value:
            args += [flag, str(value)]
    if noise_threshold is not None:  # 0 turns a scene's adaptive sampling off
        args += ["--noise-threshold", str(noise_threshold)]
    return args


class RenderNodeLayer(Shell):
    """Renders `scene` (a path every host's node can read) over the layer's range.

    Arguments, besides pyoutline's (range, chunk, cores, memory, tags, service, ...):
    scene (required), spp, resolution ("WxH"), technique, out (output directory on shared
    storage), region ("x0,y0,x1,y1", for one region of a split frame), noise_threshold and
    min_spp (adaptive sampling; docs/adaptive-sampling.md).
    """

    def __init__(self, name, scene, spp=None, resolution=None, technique=None, out=None,
                 region=None, noise_threshold=None, min_spp=None, **args):
        self.render_args = ["render", "--scene", scene, "--frames", FRAME_TOKENS] + _options(
            spp, resolution, technique, out, region, noise_threshold, min_spp)
        args["command"] = _runner() + self.render_args
        super().__init__(name, **args)
        self.set_arg("scene", scene)
        self.set_env("RENDERNODE_OPENCUE", "1")

    def _execute(self, frames):
        """pycuerun: the frames of this task, rendered by the same runner."""
        from rendernode_opencue import frame as runner

        first, last = min(frames), max(frames)
        args = [a.replace(FRAME_TOKENS, "%d-%d" % (first, last)) for a in self.render_args]
        code = runner.main(args)
        if code != 0:
            raise SystemExit(code)


class RenderNodeMergeLayer(Shell):
    """Assembles a split frame: `rendernode merge OUT REGION...` once its regions are done."""

    def __init__(self, name, out, regions, **args):
        args["command"] = _runner() + ["merge", "--out", out] + list(regions)
        args.setdefault("range", "1")
        super().__init__(name, **args)


def split_frame(node, name, scene, frame, k, out_dir, spp=None, resolution=None,
                technique=None, **args):
    """One frame across K hosts: a RenderNodeLayer per equal-cost region, and a merge layer.

    node: a rendernode_client.Node to ask for the split. out_dir: shared storage; region i
    renders into out_dir/<name>.region<i>/ and the merge writes out_dir/<stem>.<frame>.exr,
    .aovs.exr and .pi.exr (one merge task each). Returns (region_layers, merge_layers,
    estimate).
    """
    width = height = 0
    if resolution:
        width, height = (int(v) for v in str(resolution).lower().split("x"))
    estimate = node.estimate(scene, frame=frame, resolution=(width, height) if width else None,
                             spp=spp or 0, split=k)
    stem = _output_stem(scene)
    regions, outputs = [], {"exr": [], "aovs.exr": [], "pi.exr": []}
    for i, r in enumerate(estimate.regions):
        box = "%d,%d,%d,%d" % (r.region.x0, r.region.y0, r.region.x1, r.region.y1)
        directory = os.path.join(out_dir, "%s.region%d" % (name, i))
        regions.append(RenderNodeLayer("%s_region%d" % (name, i), scene, spp=spp,
                                       resolution=resolution, technique=technique,
                                       out=directory, region=box, range=str(frame), **args))
        for kind in outputs:
            outputs[kind].append(os.path.join(directory, "%s.%04d.%s" % (stem, frame, kind)))
    merges = []
    for kind, files in outputs.items():
        target = os.path.join(out_dir, "%s.%04d.%s" % (stem, frame, kind))
        merge = RenderNodeMergeLayer("%s_merge_%s" % (name, kind.replace(".", "_")), target,
                                     files, range=str(frame))
        for layer in regions:
            merge.depend_all(layer)
        merges.append(merge)
    return regions, merges, estimate


def _output_stem(scene):
    """The node's output stem: the scene file's name, or its directory's for scene.json."""
    base = os.path.basename(scene)
    stem = os.path.splitext(base)[0]
    return os.path.basename(os.path.dirname(os.path.abspath(scene))) if base == "scene.json" else stem


def command_line(layer):
    """The layer's command as a shell line (what OpenCue's job spec carries)."""
    return " ".join(shlex.quote(a) for a in layer.get_arg("command"))
