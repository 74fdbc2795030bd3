"""The sbatch --array template against a single-host Slurm (slurmctld + slurmd, with munge)
started here on loopback, and a real rendernoded.

Slurm's ports come from its config file: free ports picked just before it starts. Skipped,
saying why, without Slurm and munge (Debian slurm-wlm, munge) or without root (slurmd runs jobs
as their users).
"""

import os
import pathlib
import shutil
import socket
import subprocess
import tempfile
import time
import unittest

from rendernoded_process import SOURCE, Daemon

TEMPLATE = SOURCE / "integrations" / "slurm" / "rendernode-array.sbatch"
SCENE = str(SOURCE / "scenes" / "cornell-box" / "scene.json")
CLI = os.environ.get("RENDERNODE_CLI", str(SOURCE / "build" / "client" / "rendernode"))
TOOLS = ["munged", "slurmctld", "slurmd", "sbatch", "sinfo"]
MISSING = [t for t in TOOLS if not (shutil.which(t) or os.path.exists("/usr/sbin/" + t))]


def tool(name):
    return shutil.which(name) or "/usr/sbin/" + name


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@unittest.skipIf(MISSING, "Slurm is not installed (missing %s)" % ", ".join(MISSING))
@unittest.skipIf(os.geteuid() != 0, "a single-host slurmd needs root")
class SlurmTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.dir = pathlib.Path(tempfile.mkdtemp(prefix="rendernode-slurm-"))
        d = cls.dir
        for sub in ("state", "spool", "munge", "out"):
            (d / sub).mkdir()
        key = d / "munge" / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        cls.socket = d / "munge" / "munge.sock"
        subprocess.run([tool("munged"), "--key-file", str(key), "--socket", str(cls.socket),
                        "--pid-file", str(d / "munge" / "munged.pid"),
                        "--log-file", str(d / "munge" / "munged.log"),
                        "--seed-file", str(d / "munge" / "seed"), "--force"],
                       check=True, timeout=30)
        cls.conf = d / "slurm.conf"
        cls.conf.write_text("\n".join([
            "ClusterName=rendernode", "SlurmctldHost=localhost(127.0.0.1)",
            "SlurmctldPort=%d" % free_port(), "SlurmdPort=%d" % free_port(),
            "AuthType=auth/munge", "AuthInfo=socket=%s" % cls.socket, "CredType=cred/munge",
            "StateSaveLocation=%s" % (d / "state"), "SlurmdSpoolDir=%s" % (d / "spool"),
            "SlurmctldPidFile=%s" % (d / "ctld.pid"), "SlurmdPidFile=%s" % (d / "slurmd.pid"),
            "SlurmctldLogFile=%s" % (d / "ctld.log"), "SlurmdLogFile=%s" % (d / "slurmd.log"),
            "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none",
            "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core", "ReturnToService=2",
            "SlurmUser=root", "SlurmdUser=root", "MpiDefault=none", "RequeueExit=75",
            "JobAcctGatherType=jobacct_gather/none", "AccountingStorageType=accounting_storage/none",
            "NodeName=localhost NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN",
            "PartitionName=render Nodes=localhost Default=YES MaxTime=INFINITE State=UP", ""]))
        cls.env = dict(os.environ, SLURM_CONF=str(cls.conf))
        cls.daemons = [
            subprocess.Popen([tool("slurmctld"), "-D", "-f", str(cls.conf)], env=cls.env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
            subprocess.Popen([tool("slurmd"), "-D", "-N", "localhost", "-f", str(cls.conf)],
                             env=cls.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
        deadline = time.time() + 60
        while time.time() < deadline:
            r = subprocess.run([tool("sinfo"), "-h", "-o", "%T"], env=cls.env,
                               capture_output=True, text=True)
            if r.returncode == 0 and r.stdout.strip() == "idle":
                break
            time.sleep(0.5)
        else:
            cls.tearDownClass()
            raise RuntimeError("Slurm did not come up:\n" + (d / "ctld.log").read_text())
        cls.node = Daemon()

    @classmethod
    def tearDownClass(cls):
        for p in getattr(cls, "daemons", []):
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        pid = cls.dir / "munge" / "munged.pid"
        if pid.exists():
            try:
                os.kill(int(pid.read_text().strip()), 15)
            except (ProcessLookupError, ValueError):
                pass
        if getattr(cls, "node", None):
            cls.node.stop()
        shutil.rmtree(cls.dir, ignore_errors=True)

    def sbatch(self, *args, **env):
        environment = dict(self.env, RENDERNODE_NODE=self.node.address, RENDERNODE_CLI=CLI, **env)
        return subprocess.run([tool("sbatch"), "--wait", "--chdir", str(self.dir / "out")] +
                              list(args), env=environment, capture_output=True, text=True,
                              timeout=300)

    def test_an_array_job_renders_a_shot_in_chunks(self):
        out = self.dir / "out" / "frames"
        r = self.sbatch("--array=1-5:2", "--export=ALL,RENDERNODE_CHUNK=2,RENDERNODE_LAST_FRAME=5",
                        str(TEMPLATE), SCENE, "--spp", "2", "--resolution", "32x24",
                        "--out", str(out))
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        for f in range(1, 6):
            self.assertTrue((out / ("cornell-box.%04d.exr" % f)).is_file(), f)
        logs = "".join(p.read_text() for p in (self.dir / "out").glob("rendernode-*.log"))
        self.assertIn("frames 5-5", logs)  # the last chunk stops at the shot's end
        self.assertIn("succeeded", logs)

    def test_a_job_the_node_refuses_fails_its_tasks(self):
        r = self.sbatch("--array=1-1", str(TEMPLATE), str(self.dir / "missing.json"))
        self.assertNotEqual(r.returncode, 0)


if __name__ == "__main__":
    unittest.main()
