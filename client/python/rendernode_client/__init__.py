"""Python client of rendernoded, the render-farm node daemon.

    from rendernode_client import Node, pb
    with Node("localhost:50651", token="...") as node:
        job = node.submit("/scenes/shot/scene.json", frames=(1, 24), spp=64)
        for event in node.watch(job.id):
            ...
        node.fetch_output(job.id, 1, "out/")

Messages and enums are the API's own (rendernode_client.pb); failures raise RenderNodeError.
"""

from rendernode_client._proto import render_node_pb2 as pb
from rendernode_client.node import Node, RenderNodeError

__all__ = ["Node", "RenderNodeError", "pb"]
