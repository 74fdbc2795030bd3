"""The Python client against a real rendernoded, started here on port 0.

Environment: RENDERNODE_DAEMON (the daemon binary), RENDERNODE_SOURCE_DIR (the repository, for
its scenes) and PYTHONPATH (the built client and tests/python); the CMake test sets them.
"""

import os
import pathlib
import shutil
import tempfile
import unittest

import grpc

from rendernode_client import Node, RenderNodeError, pb
from rendernoded_process import SOURCE, Daemon

TOKEN = "python-client-test-token-0123"


class ClientTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.daemon = Daemon(token=TOKEN)
        cls.node = Node(cls.daemon.address, token=TOKEN)

    @classmethod
    def tearDownClass(cls):
        cls.node.close()
        cls.daemon.stop()

    def scene(self, name="cornell-box"):
        return str(SOURCE / "scenes" / name / "scene.json")

    def test_a_job_submitted_watched_and_fetched(self):
        job = self.node.submit(self.scene(), frames=(1, 2), resolution=(32, 32), spp=2,
                               name="from python")
        self.assertEqual(job.frames_total, 2)
        self.assertEqual(job.settings.name, "from python")
        self.assertEqual(job.settings.samples_per_pixel, 2)
        events = list(self.node.watch(job.id))
        self.assertTrue(events, "the watch stream sent nothing")
        done = self.node.job(job.id)
        self.assertEqual(done.state, pb.JOB_STATE_SUCCEEDED)
        self.assertIn(job.id, [j.id for j in self.node.jobs()])
        with tempfile.TemporaryDirectory() as out:
            exr = self.node.fetch_output(job.id, 2, out)
            self.assertTrue(exr.name.endswith(".exr"), exr)
            self.assertEqual(exr.read_bytes()[:4], b"\x76\x2f\x31\x01")  # OpenEXR magic
            png = self.node.fetch_output(job.id, 1, pathlib.Path(out) / "one.png",
                                         kind=pb.OUTPUT_KIND_BEAUTY_PNG)
            self.assertEqual(png.read_bytes()[:8], b"\x89PNG\r\n\x1a\n")
            self.assertFalse(list(pathlib.Path(out).glob("*.part")))

    def test_adaptive_sampling_is_submitted_and_reported(self):
        job = self.node.submit(self.scene(), resolution=(32, 32), spp=64, seed=3, has_seed=True,
                               has_noise_threshold=True, noise_threshold=0.1, min_spp=8)
        self.assertAlmostEqual(job.settings.noise_threshold, 0.1)
        self.assertEqual(job.settings.min_spp, 8)
        done = self.node.wait(job.id)
        self.assertEqual(done.state, pb.JOB_STATE_SUCCEEDED)
        samples = done.frames[0].samples
        self.assertGreaterEqual(samples, 32 * 32 * 8)  # no pixel below the minimum
        self.assertLess(samples, 32 * 32 * 64)         # and some stopped before the most
        with self.assertRaises(RenderNodeError) as e:  # above spp: refused, naming the field
            self.node.submit(self.scene(), spp=8, has_noise_threshold=True, noise_threshold=0.1,
                             min_spp=9)
        self.assertEqual(e.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("min_spp", e.exception.details)

    def test_errors_carry_the_status_and_the_nodes_message(self):
        with self.assertRaises(RenderNodeError) as e:
            self.node.submit(str(SOURCE / "scenes" / "no-such-scene.json"))
        self.assertIn(e.exception.code, (grpc.StatusCode.NOT_FOUND,
                                         grpc.StatusCode.INVALID_ARGUMENT))
        self.assertIn("no-such-scene.json", e.exception.details)
        self.assertFalse(e.exception.retryable)
        with self.assertRaises(RenderNodeError) as e:
            self.node.job("0123456789ab")
        self.assertEqual(e.exception.code, grpc.StatusCode.NOT_FOUND)

    def test_a_wrong_or_missing_token_is_refused(self):
        for token in ("not-the-token-at-all", None):
            with Node(self.daemon.address, token=token) as stranger:
                with self.assertRaises(RenderNodeError) as e:
                    stranger.report()
                self.assertEqual(e.exception.code, grpc.StatusCode.UNAUTHENTICATED)

    def test_estimate_splits_a_frame_into_equal_cost_regions(self):
        estimate = self.node.estimate(self.scene(), frame=1, resolution=(64, 64), spp=4, split=3)
        self.assertGreater(estimate.predicted_seconds, 0)
        self.assertEqual(len(estimate.regions), 3)
        area = sum((r.region.x1 - r.region.x0) * (r.region.y1 - r.region.y0)
                   for r in estimate.regions)
        self.assertEqual(area, 64 * 64)  # they tile the frame
        costs = [r.predicted_seconds for r in estimate.regions]
        self.assertAlmostEqual(sum(costs), estimate.predicted_seconds, delta=1e-6 + 1e-3 * sum(costs))

    def test_a_bundle_directory_is_uploaded_and_rendered(self):
        with tempfile.TemporaryDirectory() as tmp:
            bundle = pathlib.Path(tmp) / "box"
            shutil.copytree(SOURCE / "scenes" / "cornell-box", bundle)
            uploaded = self.node.upload(bundle)
            self.assertTrue(uploaded.bundle_id)
            self.assertTrue(self.node.upload(bundle).already_present)
            job = self.node.submit(bundle_id=uploaded.bundle_id, resolution=(16, 16), spp=1)
            self.assertEqual(self.node.wait(job.id).state, pb.JOB_STATE_SUCCEEDED)
            os.symlink("/etc/passwd", bundle / "link")
            with self.assertRaises(ValueError):
                self.node.upload(bundle)

    def test_drain_resume_lock_and_unlock(self):
        report = self.node.drain()
        self.assertIn(report.state, (pb.NODE_STATE_DRAINING, pb.NODE_STATE_DRAINED))
        with self.assertRaises(RenderNodeError) as e:
            self.node.submit(self.scene(), resolution=(16, 16), spp=1)
        self.assertEqual(e.exception.code, grpc.StatusCode.UNAVAILABLE)
        self.assertTrue(e.exception.retryable)
        self.node.resume()
        locked = self.node.lock(cores=1)
        self.assertEqual(locked.cores_locked, 1)
        self.assertEqual(self.node.unlock(all=True).cores_locked, 0)
        self.assertGreater(self.node.report().cores_total, 0)


if __name__ == "__main__":
    unittest.main()
