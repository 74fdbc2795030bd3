#!/usr/bin/env python3
"""Checks that every source file includes only what its folder's layer may use.

  deploy/check_layering.py

The layers (docs/architecture.md) as the CMake targets declare them: a file in folder F may
include project headers of F itself and of the folders F depends on (transitively), and system
headers that are not forbidden for it (no gRPC, protobuf or SQLite in the renderer; no renderer
in the store; the CLI reaches the node only through the proto, and the renderer only from its
local-render unit). Prints every violation as file:line and exits 1 if there is one.
"""
import os
import re
import sys

# Direct dependencies between project folders (renderer/<x>, server/<x>, and top-level ones).
DEPENDS = {
    "common": [],
    "renderer/core": ["common"],
    "renderer/gl": ["common"],
    "renderer/camera": ["renderer/core"],
    "renderer/scene": ["renderer/camera"],
    "renderer/geometry": ["renderer/scene"],
    "renderer/lights": ["renderer/scene"],
    "renderer/shade": ["renderer/scene", "renderer/gl"],
    "renderer/film": ["renderer/scene"],
    "renderer/materials": ["renderer/film", "renderer/geometry", "renderer/shade"],
    "renderer/io": ["renderer/film", "renderer/lights", "renderer/shade"],
    "renderer/techniques": ["renderer/lights", "renderer/materials"],
    "renderer/frame": ["renderer/techniques"],
    "renderer/cost": ["renderer/film", "renderer/shade", "renderer/gl"],
    "renderer/glraster": ["renderer/techniques", "renderer/gl"],
    "db": ["common"],
    "server/node": ["common"],
    "server/bundles": ["server/node"],
    "server/prediction": ["server/bundles", "db", "renderer"],
    "server/jobs": ["server/prediction"],
    "server/idle": ["server/jobs"],
    "server/api": ["server/idle", "proto"],
    "server/app": ["server/api"],
    "client": ["proto", "common"],
    "proto": [],
}
RENDERER = [k for k in DEPENDS if k.startswith("renderer/")]
# Files allowed one more dependency, with why.
EXCEPTIONS = {
    "client/local_render.cc": ["renderer"],  # rendernode render --local
    "client/commands/merge.cc": ["renderer"],  # rendernode merge reads and writes EXRs
}
FORBIDDEN_SYSTEM = {
    "renderer": [r"grpc", r"google/protobuf", r"sqlite3", r"rendernode/v1/"],
    "db": [r"grpc", r"google/protobuf", r"embree", r"OpenImageIO", r"opencv"],
    "common": [r"grpc", r"google/protobuf", r"sqlite3", r"embree", r"OpenImageIO"],
}


def closure(folder):
    seen, todo = set(), [folder]
    while todo:
        f = todo.pop()
        for d in (RENDERER if f == "renderer" else DEPENDS.get(f, [])):
            if d not in seen:
                seen.add(d)
                todo.append(d)
    return seen | {folder}


def folder_of(path):
    if path.startswith("grpc/health/v1/"):
        return "proto"  # generated from proto/grpc/health/v1/health.proto
    parts = path.split("/")
    if parts[0] in ("renderer", "server") and len(parts) > 2:
        return "/".join(parts[:2])
    return parts[0]


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    include = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]')
    errors = []
    for top in ("common", "renderer", "db", "server", "client"):
        for base, _, files in os.walk(os.path.join(root, top)):
            for name in files:
                if not name.endswith((".cc", ".h")):
                    continue
                path = os.path.relpath(os.path.join(base, name), root)
                folder = folder_of(path)
                allowed = closure(folder)
                for extra in EXCEPTIONS.get(path, []):
                    allowed |= closure(extra)
                forbidden = FORBIDDEN_SYSTEM.get(path.split("/")[0], [])
                for number, line in enumerate(open(os.path.join(root, path)), 1):
                    m = include.match(line)
                    if not m:
                        continue
                    kind, header = m.groups()
                    if header.startswith("rendernode/v1/"):
                        target = "proto"
                    elif kind == '"':
                        target = folder_of(header)
                    else:
                        target = None
                    if target is not None and target not in allowed and target != "tests":
                        errors.append(f"{path}:{number}: {folder} may not include {header}")
                    if kind == "<" and any(re.search(f, header) for f in forbidden):
                        errors.append(f"{path}:{number}: {folder} may not include <{header}>")
    for e in errors:
        print(e)
    print(f"layering: {len(errors)} violation(s)")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
