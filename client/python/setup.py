"""Builds the package, generating the gRPC code from the node's proto/ with grpcio-tools.

No generated code is kept in the repository: `pip install client/python` (or a build of a
wheel) runs protoc on proto/rendernode/v1/render_node.proto, found beside this package in the
repository or at $RENDERNODE_PROTO_DIR.
"""

import os
import pathlib
import shutil
import tempfile

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = pathlib.Path(__file__).resolve().parent
PROTO = "rendernode/v1/render_node.proto"


def proto_dir():
    candidates = [os.environ.get("RENDERNODE_PROTO_DIR"), HERE.parent.parent / "proto"]
    for c in candidates:
        if c and (pathlib.Path(c) / PROTO).is_file():
            return pathlib.Path(c)
    raise SystemExit(
        "rendernode-client: cannot find %s (set RENDERNODE_PROTO_DIR to the node's proto/)" % PROTO)


class BuildWithProtos(build_py):
    """Generates rendernode_client/_proto/render_node_pb2{,_grpc}.py(i) into the build."""

    def run(self):
        super().run()
        from grpc_tools import protoc  # a build requirement
        import grpc_tools

        out = pathlib.Path(self.build_lib)
        with tempfile.TemporaryDirectory() as tmp:
            # Placed under the package's own path, the generated modules import each other as
            # rendernode_client._proto.render_node_pb2: no sys.path tricks at run time.
            staged = pathlib.Path(tmp) / "rendernode_client" / "_proto" / "render_node.proto"
            staged.parent.mkdir(parents=True)
            shutil.copyfile(proto_dir() / PROTO, staged)
            includes = pathlib.Path(grpc_tools.__file__).parent / "_proto"
            code = protoc.main([
                "grpc_tools.protoc", "--proto_path=%s" % tmp, "--proto_path=%s" % includes,
                "--python_out=%s" % out, "--pyi_out=%s" % out, "--grpc_python_out=%s" % out,
                str(staged)
            ])
            if code != 0:
                raise SystemExit("rendernode-client: protoc failed on %s" % PROTO)


setup(packages=["rendernode_client", "rendernode_client._proto"],
      cmdclass={"build_py": BuildWithProtos})
