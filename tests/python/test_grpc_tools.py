"""The node driven by the gRPC ecosystem's standard tools, as users drive it: grpcurl through
reflection, and grpc-health-probe as Kubernetes-style probes run it.

Both are Go programs (deploy/install-go-tools.sh installs them with `go install` into
.tools/bin). Where one is absent its tests are skipped, saying so.
"""

import json
import os
import pathlib
import shutil
import subprocess
import unittest

from rendernoded_process import SOURCE, Daemon

TOKEN = "grpc-tools-test-token-456789"
SEARCH = [SOURCE / ".tools" / "bin", pathlib.Path.home() / "go" / "bin"]


def find(tool):
    for d in SEARCH:
        if (d / tool).is_file() and os.access(d / tool, os.X_OK):
            return str(d / tool)
    return shutil.which(tool)


GRPCURL = find("grpcurl")
PROBE = find("grpc-health-probe")


class GrpcToolsTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.daemon = Daemon(token=TOKEN)

    @classmethod
    def tearDownClass(cls):
        cls.daemon.stop()

    def call(self, method, body=None):
        args = ["-d", json.dumps(body)] if body is not None else []
        r = subprocess.run([GRPCURL, "-plaintext", "-H", "authorization: Bearer " + TOKEN] + args +
                           [self.daemon.address, method],
                           capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 0, "grpcurl %s: %s%s" % (method, r.stdout, r.stderr))
        return json.loads(r.stdout) if r.stdout.strip() else {}

    def probe(self, service=None):
        command = [PROBE, "-addr", self.daemon.address]
        if service is not None:
            command += ["-service", service]
        return subprocess.run(command, capture_output=True, text=True, timeout=60)

    @unittest.skipIf(GRPCURL is None, "grpcurl not found (deploy/install-go-tools.sh)")
    def test_grpcurl_lists_describes_and_calls_through_reflection(self):
        listed = subprocess.run([GRPCURL, "-plaintext", self.daemon.address, "list"],
                                capture_output=True, text=True, timeout=60)
        self.assertEqual(listed.returncode, 0, listed.stderr)
        services = listed.stdout.split()
        self.assertIn("rendernode.v1.RenderNode", services)
        self.assertIn("grpc.health.v1.Health", services)
        described = subprocess.run(
            [GRPCURL, "-plaintext", self.daemon.address, "describe", "grpc.health.v1.Health"],
            capture_output=True, text=True, timeout=60)
        self.assertEqual(described.returncode, 0, described.stderr)
        self.assertIn("rpc Check", described.stdout)
        # The health service needs no token; the node's own RPCs do.
        self.assertEqual(self.call("grpc.health.v1.Health/Check"), {"status": "SERVING"})
        report = self.call("rendernode.v1.RenderNode/GetNodeReport")
        self.assertGreater(report["cores_total"], 0)
        refused = subprocess.run([GRPCURL, "-plaintext", self.daemon.address,
                                  "rendernode.v1.RenderNode/GetNodeReport"],
                                 capture_output=True, text=True, timeout=60)
        self.assertNotEqual(refused.returncode, 0)
        self.assertIn("Unauthenticated", refused.stdout + refused.stderr)

    @unittest.skipIf(PROBE is None, "grpc-health-probe not found (deploy/install-go-tools.sh)")
    def test_the_health_probe_sees_a_drained_node(self):
        for service in (None, "rendernode.v1.RenderNode"):
            r = self.probe(service)
            self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
            self.assertIn("SERVING", r.stdout + r.stderr)
        unknown = self.probe("no.such.Service")
        self.assertNotEqual(unknown.returncode, 0)
        if GRPCURL is None:
            self.skipTest("draining needs grpcurl")
        self.call("rendernode.v1.RenderNode/DrainNode", {"mode": "MODE_LAZY"})
        try:
            drained = self.probe("rendernode.v1.RenderNode")
            self.assertNotEqual(drained.returncode, 0)
            self.assertIn("NOT_SERVING", drained.stdout + drained.stderr)
        finally:
            self.call("rendernode.v1.RenderNode/ResumeNode", {})
        self.assertEqual(self.probe("rendernode.v1.RenderNode").returncode, 0)


if __name__ == "__main__":
    unittest.main()
