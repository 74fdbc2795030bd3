"""rendernoded as the Python tests start it: a real daemon on port 0.

Environment: RENDERNODE_DAEMON (the binary; default build/server/rendernoded) and
RENDERNODE_SOURCE_DIR (the repository).
"""

import os
import pathlib
import re
import shutil
import subprocess
import tempfile
import threading
import time

SOURCE = pathlib.Path(os.environ.get("RENDERNODE_SOURCE_DIR", pathlib.Path(__file__).parents[2]))
DAEMON = os.environ.get("RENDERNODE_DAEMON", str(SOURCE / "build" / "server" / "rendernoded"))


class Daemon:
    """rendernoded on 127.0.0.1:0 with a state directory of its own and, given them, a bearer
    token and more [security] settings; stop() ends it and removes its state."""

    def __init__(self, token=None, security=""):
        self.dir = pathlib.Path(tempfile.mkdtemp(prefix="rendernode-py-"))
        config = self.dir / "node.toml"
        lines = ['tokens = ["%s"]' % token] if token else []
        if security:
            lines.append(security)  # more [security] keys (TLS)
        config.write_text("[security]\n" + "\n".join(lines) + "\n" if lines else "")
        self.process = subprocess.Popen(
            [DAEMON, "--listen", "127.0.0.1:0", "--state-dir", str(self.dir / "state"),
             "--threads", "2", "--config", str(config)],
            stderr=subprocess.PIPE, text=True)
        self.log = []
        self.port = None
        deadline = time.time() + 60
        for line in self.process.stderr:
            self.log.append(line)
            m = re.search(r"listening on port (\d+)", line)
            if m:
                self.port = int(m.group(1))
                break
            if time.time() > deadline:
                break
        if self.port is None:
            self.stop()
            raise RuntimeError("rendernoded did not start:\n" + "".join(self.log))
        # Keep reading its log so it never blocks on a full pipe.
        threading.Thread(target=lambda: [self.log.append(l) for l in self.process.stderr],
                         daemon=True).start()

    @property
    def address(self):
        return "127.0.0.1:%d" % self.port

    def stop(self):
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
        shutil.rmtree(self.dir, ignore_errors=True)
