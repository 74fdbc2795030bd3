"""rendernode under OpenCue, end to end, with OpenCue's real node agent.

A rendernoded, the real RQD from PyPI (opencue-rqd) reporting to a small stand-in for Cuebot
that implements opencue-proto's RqdReportInterface, and the layers' frames launched on RQD with
RqdInterface.LaunchFrame as Cuebot launches them (its command tokens replaced as Cuebot does).
RQD's gRPC port comes from its config file, so it is a free port picked just before it starts;
everything else binds port 0. Needs PYTHONPATH with the built client (build/python),
tests/python and integrations/opencue; the CMake test sets it.
"""

import os
import pathlib
import queue
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import uuid
import xml.dom.minidom
from concurrent import futures

import grpc
from opencue_proto import report_pb2, report_pb2_grpc, rqd_pb2, rqd_pb2_grpc

from rendernode_client import Node, pb
from rendernoded_process import SOURCE, Daemon

TOKEN = "opencue-integration-token-42"
SCENE = str(SOURCE / "scenes" / "cornell-box" / "scene.json")
CLI = os.environ.get("RENDERNODE_CLI", str(SOURCE / "build" / "client" / "rendernode"))


class StandInCuebot(report_pb2_grpc.RqdReportInterfaceServicer):
    """What RQD reports to: its start-up, its status, and every frame's completion."""

    def __init__(self):
        self.startups = queue.Queue()
        self.statuses = queue.Queue()
        self.completions = {}  # frame_id -> FrameCompleteReport
        self.server = grpc.server(futures.ThreadPoolExecutor(4))
        report_pb2_grpc.add_RqdReportInterfaceServicer_to_server(self, self.server)
        self.port = self.server.add_insecure_port("127.0.0.1:0")
        self.server.start()

    def ReportRqdStartup(self, request, context):
        self.startups.put(request.boot_report)
        return report_pb2.RqdReportRqdStartupResponse()

    def ReportStatus(self, request, context):
        self.statuses.put(request.host_report)
        return report_pb2.RqdReportStatusResponse()

    def ReportRunningFrameCompletion(self, request, context):
        report = request.frame_complete_report
        self.completions[report.frame.frame_id] = report
        return report_pb2.RqdReportRunningFrameCompletionResponse()

    def completion(self, frame_id, timeout=180):
        deadline = time.time() + timeout
        while time.time() < deadline:
            if frame_id in self.completions:
                return self.completions[frame_id]
            time.sleep(0.1)
        raise AssertionError("RQD reported no completion of %s in %d s" % (frame_id, timeout))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cuebot_command(layer, first, last):
    """The layer's command as Cuebot hands it to RQD: its frame tokens replaced."""
    from rendernode_opencue.layer import command_line

    return (command_line(layer).replace("#FRAME_START#", str(first))
            .replace("#FRAME_END#", str(last)).replace("#IFRAME#", str(first)))


class OpenCueTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.tmp = pathlib.Path(tempfile.mkdtemp(prefix="rendernode-opencue-"))
        os.environ["HOME"] = str(cls.tmp)  # pyoutline keeps its sessions under $HOME
        cls.daemon = Daemon(token=TOKEN)
        cls.node = Node(cls.daemon.address, token=TOKEN)
        cls.cuebot = StandInCuebot()
        rqd_port = free_port()
        config = cls.tmp / "rqd.conf"
        config.write_text("[Override]\nRQD_GRPC_PORT=%d\nCUEBOT_GRPC_PORT=%d\n"
                          "OVERRIDE_CUEBOT=127.0.0.1\nOVERRIDE_HOSTNAME=127.0.0.1\n"
                          "OVERRIDE_NIMBY=False\nOVERRIDE_CORES=2\nRQD_BECOME_JOB_USER=False\n"
                          "DEFAULT_FACILITY=local\n" % (rqd_port, cls.cuebot.port))
        cls.rqd_log = open(cls.tmp / "rqd.log", "w")
        cls.rqd = subprocess.Popen([sys.executable, "-m", "rqd", "-c", str(config)],
                                   stdout=cls.rqd_log, stderr=subprocess.STDOUT,
                                   cwd=str(cls.tmp))
        cls.boot = cls.cuebot.startups.get(timeout=60)
        cls.rqd_stub = rqd_pb2_grpc.RqdInterfaceStub(
            grpc.insecure_channel("127.0.0.1:%d" % rqd_port))
        cls.env = {
            "RENDERNODE_NODE": cls.daemon.address,
            "RENDERNODE_TOKEN": TOKEN,
            "RENDERNODE_CLI": CLI,
            "PYTHONPATH": os.environ.get("PYTHONPATH", ""),
        }

    @classmethod
    def tearDownClass(cls):
        cls.rqd.terminate()
        try:
            cls.rqd.wait(timeout=30)
        except subprocess.TimeoutExpired:
            cls.rqd.kill()
        cls.rqd_log.close()
        cls.cuebot.server.stop(0)
        cls.node.close()
        cls.daemon.stop()

    def launch(self, command, name):
        """Launches `command` on RQD as Cuebot would; returns the frame id."""
        frame_id = str(uuid.uuid4())
        uid = os.getuid() if os.getuid() > 0 else 65534  # RQD will not run a frame as root
        run = rqd_pb2.RunFrame(
            resource_id=str(uuid.uuid4()), job_id="job-" + name, job_name="rendernode-test",
            frame_id=frame_id, frame_name=name, layer_id="layer-" + name, command=command,
            user_name="render", log_dir=str(self.tmp / "logs"), show="testing", shot="default",
            uid=uid, gid=uid, num_cores=50, ignore_nimby=True, environment=self.env)
        os.makedirs(self.tmp / "logs", exist_ok=True)
        deadline = time.time() + 120
        while True:
            try:
                self.rqd_stub.LaunchFrame(rqd_pb2.RqdStaticLaunchFrameRequest(run_frame=run))
                return frame_id
            except grpc.RpcError as e:
                # Cuebot books a host's idle cores only; here the frames wait for them.
                if "insufficient idle cores" not in (e.details() or "") or time.time() > deadline:
                    raise
                time.sleep(0.2)

    def frame_log(self, name):
        return (self.tmp / "logs" / ("rendernode-test.%s.rqlog" % name)).read_text()

    def test_a_chunked_layer_renders_its_frames_through_rqd(self):
        from rendernode_opencue import RenderNodeLayer

        out = self.tmp / "chunked"
        layer = RenderNodeLayer("beauty", SCENE, spp=8, resolution="32x24", out=str(out),
                                range="1-4", chunk=2, noise_threshold=0.2, min_spp=4)
        self.assertIn("--noise-threshold", layer.render_args)  # adaptive sampling, through RQD
        ids = [self.launch(cuebot_command(layer, a, b), "%04d-beauty" % a) for a, b in ((1, 2),
                                                                                        (3, 4))]
        for frame_id, first in zip(ids, (1, 3)):
            report = self.cuebot.completion(frame_id)
            self.assertEqual(report.exit_status, 0, self.frame_log("%04d-beauty" % first))
        for f in range(1, 5):
            self.assertTrue((out / ("cornell-box.%04d.exr" % f)).is_file(), f)
        log = self.frame_log("0001-beauty")
        self.assertIn("rendernode-opencue: frames 1-2 done", log)

    def test_a_frame_split_across_hosts_merges_and_balances(self):
        from rendernode_opencue import split_frame

        out = self.tmp / "split"
        regions, merges, estimate = split_frame(self.node, "hero", SCENE, 1, 3, str(out), spp=4,
                                                resolution="48x36")
        self.assertEqual(len(regions), 3)
        ids = [self.launch(cuebot_command(r, 1, 1), "0001-%s" % r.get_name()) for r in regions]
        for frame_id in ids:
            self.assertEqual(self.cuebot.completion(frame_id).exit_status, 0)
        # The merges run once every region is done (their layer-on-layer dependency).
        for m in merges:
            name = "0001-%s" % m.get_name()
            report = self.cuebot.completion(self.launch(cuebot_command(m, 1, 1), name))
            self.assertEqual(report.exit_status, 0, self.frame_log(name))
        log = self.frame_log("0001-%s" % merges[0].get_name())
        self.assertIn("merged 3 regions", log)
        self.assertIn("balance: the slowest region took", log)
        self.assertTrue((out / "cornell-box.0001.exr").is_file())
        self.assertTrue((out / "cornell-box.0001.pi.exr").is_file())

    def test_killing_a_frame_through_rqd_cancels_the_nodes_job(self):
        from rendernode_opencue import RenderNodeLayer

        layer = RenderNodeLayer("long", SCENE, spp=65536, resolution="64x64",
                                out=str(self.tmp / "long"), range="1")
        frame_id = self.launch(cuebot_command(layer, 1, 1), "0001-long")
        job = None
        deadline = time.time() + 60
        while job is None and time.time() < deadline:
            running = [j for j in self.node.jobs() if j.state == pb.JOB_STATE_RUNNING and
                       j.settings.samples_per_pixel == 65536]
            job = running[0] if running else None
            time.sleep(0.2)
        self.assertIsNotNone(job, "the frame's job never ran on the node")
        self.rqd_stub.KillRunningFrame(
            rqd_pb2.RqdStaticKillRunningFrameRequest(frame_id=frame_id, message="test kill"))
        report = self.cuebot.completion(frame_id)
        self.assertNotEqual(report.exit_status, 0)
        deadline = time.time() + 60
        while self.node.job(job.id).state != pb.JOB_STATE_CANCELLED and time.time() < deadline:
            time.sleep(0.2)
        self.assertEqual(self.node.job(job.id).state, pb.JOB_STATE_CANCELLED)

    def test_locking_the_host_through_rqd_is_reported(self):
        self.rqd_stub.Lock(rqd_pb2.RqdStaticLockRequest(cores=100))
        try:
            report = self.rqd_stub.ReportStatus(rqd_pb2.RqdStaticReportStatusRequest())
            self.assertEqual(report.host_report.core_info.locked_cores, 100)
            # And Cuebot hears it too, on RQD's next status report.
            deadline = time.time() + 90
            seen = None
            while time.time() < deadline:
                try:
                    seen = self.cuebot.statuses.get(timeout=5)
                except queue.Empty:
                    continue
                if seen.core_info.locked_cores == 100:
                    break
            self.assertIsNotNone(seen)
        finally:
            self.rqd_stub.UnlockAll(rqd_pb2.RqdStaticUnlockAllRequest())
        report = self.rqd_stub.ReportStatus(rqd_pb2.RqdStaticReportStatusRequest())
        self.assertEqual(report.host_report.core_info.locked_cores, 0)

    def test_a_drained_node_gives_the_frame_back_for_a_retry(self):
        from rendernode_opencue import frame as runner

        self.node.drain()
        env = dict(os.environ, **self.env)
        try:
            r = subprocess.run([sys.executable, "-m", "rendernode_opencue.frame", "render",
                                "--scene", SCENE, "--frames", "1-1", "--spp", "1",
                                "--resolution", "16x16", "--wait-seconds", "1",
                                "--retry-seconds", "0.3"],
                               env=env, capture_output=True, text=True, timeout=120)
        finally:
            self.node.resume()
        self.assertEqual(r.returncode, runner.EXIT_TEMPFAIL, r.stdout + r.stderr)
        self.assertIn("does not take work now", r.stdout)
        bad = subprocess.run([sys.executable, "-m", "rendernode_opencue.frame", "render",
                              "--scene", str(self.tmp / "missing.json"), "--frames", "1-1"],
                             env=env, capture_output=True, text=True, timeout=120)
        self.assertEqual(bad.returncode, runner.EXIT_USAGE, bad.stdout + bad.stderr)

    def test_the_job_serializes_to_opencue_job_xml(self):
        import outline
        import outline.cuerun
        from rendernode_opencue import RenderNodeLayer, split_frame

        ol = outline.Outline("shot010_render", frame_range="1-4")
        ol.add_layer(RenderNodeLayer("beauty", SCENE, spp=8, range="1-4", chunk=2))
        regions, merges, _ = split_frame(self.node, "hero", SCENE, 2, 2, str(self.tmp / "x"),
                                         spp=8, resolution="32x24")
        for layer in regions + merges:
            ol.add_layer(layer)
        spec = outline.cuerun.OutlineLauncher(ol, user="render").serialize(use_pycuerun=False)
        self.assertIn('<!DOCTYPE spec PUBLIC "SPI Cue  Specification Language"', spec)
        self.assertIn("cjsl-1.15.dtd", spec)
        doc = xml.dom.minidom.parseString(spec)
        layers = {l.getAttribute("name"): l for l in doc.getElementsByTagName("layer")}
        self.assertEqual(set(layers), {"beauty", "hero_region0", "hero_region1",
                                       "hero_merge_exr", "hero_merge_aovs_exr",
                                       "hero_merge_pi_exr"})

        def text(layer, tag):
            return layer.getElementsByTagName(tag)[0].firstChild.data

        self.assertIn("--frames #FRAME_START#-#FRAME_END#", text(layers["beauty"], "cmd"))
        self.assertEqual(text(layers["beauty"], "range"), "1-4")
        self.assertEqual(text(layers["beauty"], "chunk"), "2")
        self.assertIn("--region", text(layers["hero_region1"], "cmd"))
        self.assertEqual(text(layers["hero_region0"], "range"), "2")
        depends = [(d.getAttribute("type"), text(d, "deplayer"), text(d, "onlayer"))
                   for d in doc.getElementsByTagName("depend")]
        for merge in ("hero_merge_exr", "hero_merge_aovs_exr", "hero_merge_pi_exr"):
            for region in ("hero_region0", "hero_region1"):
                self.assertIn(("LAYER_ON_LAYER", merge, region), depends)


if __name__ == "__main__":
    unittest.main()
