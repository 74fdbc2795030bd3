"""A thin, typed wrapper over the node's gRPC API (proto/rendernode/v1/render_node.proto).

Every call returns the API's own messages (their types are in rendernode_client.pb, with
.pyi stubs) and raises RenderNodeError on failure, carrying the gRPC status code and the
node's message. Connection options are the CLI's: a bearer token, TLS with the system's or a
given CA, and a client certificate for mutual TLS.
"""

from __future__ import annotations

import os
import pathlib
import zipfile
from typing import Iterable, Iterator, Optional, Sequence, Union

import grpc

from rendernode_client._proto import render_node_pb2 as pb
from rendernode_client._proto import render_node_pb2_grpc as pb_grpc

_CHUNK = 1 << 20  # bytes per UploadScene message
_MAX_RECEIVE = 80 << 20  # performance images come inline

PathLike = Union[str, os.PathLike]


class RenderNodeError(Exception):
    """A call the node refused or could not answer.

    `code` is the grpc.StatusCode, `details` the node's message (it names the file, field and
    value at fault), `call` the RPC's name.
    """

    def __init__(self, call: str, code: grpc.StatusCode, details: str):
        super().__init__("%s: %s: %s" % (call, code.name, details))
        self.call = call
        self.code = code
        self.details = details

    @property
    def retryable(self) -> bool:
        """Whether the same call may succeed later unchanged (a drained or busy node)."""
        return self.code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.RESOURCE_EXHAUSTED)


def _read(path: Optional[PathLike]) -> Optional[bytes]:
    return pathlib.Path(path).read_bytes() if path else None


class Node:
    """One rendernoded node.

    address: "host:port". token: the bearer token of nodes that require one. tls: connect with
    TLS (implied by ca, cert or key); ca: a PEM CA certificate to trust instead of the system's;
    cert, key: a PEM client certificate and its key for mutual TLS. timeout: seconds for each
    unary call (None: no limit; streams have none).
    """

    def __init__(self,
                 address: str = "localhost:50651",
                 token: Optional[str] = None,
                 tls: bool = False,
                 ca: Optional[PathLike] = None,
                 cert: Optional[PathLike] = None,
                 key: Optional[PathLike] = None,
                 timeout: Optional[float] = 60.0):
        self.address = address
        self.timeout = timeout
        self._metadata = (("authorization", "Bearer " + token),) if token else ()
        options = [("grpc.max_receive_message_length", _MAX_RECEIVE)]
        if bool(cert) != bool(key):
            raise ValueError("a client certificate needs its key, and a key its certificate")
        if tls or ca or cert:
            credentials = grpc.ssl_channel_credentials(root_certificates=_read(ca),
                                                       private_key=_read(key),
                                                       certificate_chain=_read(cert))
            self._channel = grpc.secure_channel(address, credentials, options)
        else:
            self._channel = grpc.insecure_channel(address, options)
        self._stub = pb_grpc.RenderNodeStub(self._channel)

    @classmethod
    def from_environment(cls, **overrides) -> "Node":
        """A node as the CLI finds it: RENDERNODE_NODE, _TOKEN, _CA, _CERT and _KEY."""
        env = os.environ
        kwargs = dict(address=env.get("RENDERNODE_NODE", "localhost:50651"),
                      token=env.get("RENDERNODE_TOKEN") or None,
                      ca=env.get("RENDERNODE_CA") or None,
                      cert=env.get("RENDERNODE_CERT") or None,
                      key=env.get("RENDERNODE_KEY") or None)
        kwargs.update(overrides)
        return cls(**kwargs)

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Node":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- calls -------------------------------------------------------------------------------

    def _unary(self, name: str, request):
        try:
            return getattr(self._stub, name)(request, timeout=self.timeout,
                                             metadata=self._metadata)
        except grpc.RpcError as e:
            raise RenderNodeError(name, e.code(), e.details()) from None

    def submit(self,
               scene: Optional[str] = None,
               frames: Optional[Sequence[int]] = None,
               resolution: Optional[Sequence[int]] = None,
               spp: int = 0,
               bundle_id: str = "",
               **fields) -> pb.Job:
        """Queues a job and returns it. scene: a path as the node sees it (or bundle_id from
        upload()); frames: (first, last); resolution: (width, height); other SubmitJobRequest
        fields by name (priority, deadline, technique, output_dir, allow_idle_tests, ...)."""
        request = pb.SubmitJobRequest(scene_path=scene or "", bundle_id=bundle_id,
                                      samples_per_pixel=spp, **fields)
        if frames:
            request.frame_start, request.frame_end = frames[0], frames[-1]
        if resolution:
            request.width, request.height = resolution
        return self._unary("SubmitJob", request).job

    def job(self, job_id: str) -> pb.Job:
        return self._unary("GetJob", pb.GetJobRequest(job_id=job_id))

    def jobs(self, **fields) -> Sequence[pb.Job]:
        return list(self._unary("ListJobs", pb.ListJobsRequest(**fields)).jobs)

    def cancel(self, job_id: str) -> pb.Job:
        return self._unary("CancelJob", pb.CancelJobRequest(job_id=job_id))

    def watch(self, job_id: str) -> Iterator[pb.JobEvent]:
        """The job's events as they happen (progress, frames, the end), ending with the job."""
        try:
            for event in self._stub.WatchJob(pb.WatchJobRequest(job_id=job_id),
                                             metadata=self._metadata):
                yield event
        except grpc.RpcError as e:
            raise RenderNodeError("WatchJob", e.code(), e.details()) from None

    def wait(self, job_id: str) -> pb.Job:
        """Follows the job to its end and returns it as it ended."""
        for _ in self.watch(job_id):
            pass
        return self.job(job_id)

    def estimate(self,
                 scene: str,
                 frame: int = 0,
                 resolution: Optional[Sequence[int]] = None,
                 spp: int = 0,
                 split: int = 0,
                 **fields) -> pb.FrameEstimate:
        """The predicted cost of a frame; with split=K, also K regions of equal cost."""
        request = pb.EstimateFrameRequest(scene_path=scene, frame=frame, samples_per_pixel=spp,
                                          split=split, **fields)
        if resolution:
            request.width, request.height = resolution
        return self._unary("EstimateFrame", request)

    def upload(self, bundle: PathLike) -> pb.SceneBundle:
        """Uploads a scene bundle: a .zip, or a directory holding scene.json and its assets
        (zipped here, refusing symbolic links as the node does). Render it with
        submit(bundle_id=...)."""
        path = pathlib.Path(bundle)
        data = path.read_bytes() if path.is_file() else _zip_directory(path)

        def chunks() -> Iterable[pb.SceneChunk]:
            for i in range(0, max(len(data), 1), _CHUNK):
                yield pb.SceneChunk(data=data[i:i + _CHUNK])

        try:
            return self._stub.UploadScene(chunks(), metadata=self._metadata)
        except grpc.RpcError as e:
            raise RenderNodeError("UploadScene", e.code(), e.details()) from None

    def fetch_output(self,
                     job_id: str,
                     frame: int,
                     destination: PathLike,
                     kind: int = pb.OUTPUT_KIND_BEAUTY_EXR) -> pathlib.Path:
        """Downloads one of a frame's files (kind: pb.OUTPUT_KIND_*). destination: a directory
        (the node's file name is kept) or a file path. Returns the path written."""
        request = pb.FetchOutputRequest(job_id=job_id, frame=frame, kind=kind)
        destination = pathlib.Path(destination)
        target = None
        partial = None
        try:
            for chunk in self._stub.FetchOutput(request, metadata=self._metadata):
                if target is None:
                    name = pathlib.Path(chunk.file_name).name or "output"
                    target = destination / name if destination.is_dir() else destination
                    partial = target.with_name(target.name + ".part")
                    out = partial.open("wb")
                out.seek(chunk.offset)
                out.write(chunk.data)
        except grpc.RpcError as e:
            if partial is not None:
                out.close()
                partial.unlink(missing_ok=True)
            raise RenderNodeError("FetchOutput", e.code(), e.details()) from None
        if target is None:
            raise RenderNodeError("FetchOutput", grpc.StatusCode.NOT_FOUND, "the node sent no data")
        out.close()
        partial.replace(target)  # whole or not at all
        return target

    def report(self) -> pb.NodeReport:
        """What the node is, has and does: hardware, state, queue, locked cores."""
        return self._unary("GetNodeReport", pb.GetNodeReportRequest())

    def status(self) -> pb.NodeStatus:
        return self._unary("GetNodeStatus", pb.GetNodeStatusRequest())

    def drain(self, immediate: bool = False) -> pb.NodeReport:
        """Stops taking work: the running frame finishes (or, immediate, checkpoints at its
        next sample pass); SubmitJob answers UNAVAILABLE until resume()."""
        mode = pb.DrainNodeRequest.MODE_IMMEDIATE if immediate else pb.DrainNodeRequest.MODE_LAZY
        return self._unary("DrainNode", pb.DrainNodeRequest(mode=mode))

    def resume(self) -> pb.NodeReport:
        return self._unary("ResumeNode", pb.ResumeNodeRequest())

    def lock(self, cores: int = 0, all: bool = False) -> pb.NodeReport:  # noqa: A002 (the field)
        """Keeps `cores` more cores (or all) away from jobs."""
        return self._unary("LockCores", pb.LockCoresRequest(cores=cores, all=all))

    def unlock(self, cores: int = 0, all: bool = False) -> pb.NodeReport:  # noqa: A002
        return self._unary("UnlockCores", pb.UnlockCoresRequest(cores=cores, all=all))


def _zip_directory(root: pathlib.Path) -> bytes:
    import io

    if not (root / "scene.json").is_file():
        raise ValueError("%s: a bundle directory needs a scene.json" % root)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(root.rglob("*")):
            if path.is_symlink():
                raise ValueError("%s is a symbolic link; a bundle holds only regular files and "
                                 "directories" % path)
            if path.is_file():
                z.write(path, path.relative_to(root).as_posix())
    return buffer.getvalue()
