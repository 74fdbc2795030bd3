"""rendernode under OpenCue: pyoutline layers that render (and split and merge) frames through
the rendernode node on each host. See integrations/opencue/README.md."""

from rendernode_opencue.layer import RenderNodeLayer, RenderNodeMergeLayer, split_frame

__all__ = ["RenderNodeLayer", "RenderNodeMergeLayer", "split_frame"]
