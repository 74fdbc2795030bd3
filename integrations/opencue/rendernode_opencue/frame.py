"""What an OpenCue frame of a rendernode layer runs on its host.

    python -m rendernode_opencue.frame render --scene S --frames A-B [--region x0,y0,x1,y1]
                                              [--spp N] [--resolution WxH] [--out DIR]
                                              [--noise-threshold T] [--min-spp N]
    python -m rendernode_opencue.frame merge --out FRAME.exr REGION.exr...

`render` runs the rendernode CLI against the node on the same host (RENDERNODE_NODE, else
localhost:50651; RENDERNODE_TOKEN and the TLS variables pass through), following the job to
its end. Its progress goes to stdout one line at a time, flushed, as OpenCue's log viewers
show a frame's log. `merge` assembles the regions of a split frame and logs each region's time.

Exit codes, as OpenCue reads them (non-zero is a failed attempt, which Cuebot retries up to the
layer's retries, then marks dead):
    0   the frames rendered (or the merge was written)
    1   the job failed or was cancelled on the node: a failed frame is a failed frame
    2   bad usage or a request the node refused (fix the job, not the host)
    75  the node was drained, shutting down or unreachable for longer than --wait-seconds
        (EX_TEMPFAIL): nothing is wrong with the frame; Cuebot retries it, on another host
        if this one stays unavailable.
While the node is drained the frame waits (a drained node's own jobs continue when it
resumes), printing that it waits, for up to --wait-seconds (default 600) before exiting 75.

A frame OpenCue kills (RQD's KillRunningFrame sends SIGKILL to the frame's process group) cannot
say so itself: `render` starts a guard in a session of its own that, when the frame's process
dies before the job ended, cancels the job on the node.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_TEMPFAIL = 75  # sysexits.h: try again later

# The CLI's exit codes (rendernode --help).
CLI_OK, CLI_JOB_FAILED, CLI_USAGE, CLI_UNAVAILABLE = 0, 1, 2, 3


# RQD reads a frame's output one line per poll of the pipe and stops reading when the process
# exits: lines that reach the pipe together wait in its reader's buffer for the next write, and
# the last ones are lost at exit. Each line is written on its own, with a moment for RQD to take
# it, and the runner lingers briefly before it exits.
_LINE_GAP_SECONDS = 0.02
_EXIT_LINGER_SECONDS = 0.5


def emit(text):
    print(text, flush=True)
    time.sleep(_LINE_GAP_SECONDS)


def log(message):
    emit("rendernode-opencue: %s" % message)


def cli():
    path = os.environ.get("RENDERNODE_CLI") or shutil.which("rendernode")
    if not path:
        log("no rendernode CLI: set RENDERNODE_CLI or put rendernode on PATH")
        sys.exit(EXIT_USAGE)
    return path


def node_args():
    return [cli(), "--node", os.environ.get("RENDERNODE_NODE", "localhost:50651")]


def run_cli(args, on_line=None):
    """Runs the CLI, copying its output line by line; returns its exit code."""
    command = node_args() + args
    log("running %s" % " ".join(command))
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, bufsize=1)
    for line in process.stdout:
        # The progress bar redraws with carriage returns; one line per update for log viewers.
        for part in line.replace("\r", "\n").splitlines():
            if part.strip():
                emit(part)
                if on_line:
                    on_line(part)
    return process.wait()


class Guard:
    """Cancels the frame's job on the node if the frame's process is killed before it ends."""

    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix="rendernode-opencue-")
        self.job_file = os.path.join(self.dir, "job")
        self.done_file = os.path.join(self.dir, "done")
        subprocess.Popen([sys.executable, "-m", "rendernode_opencue.frame", "guard", "--pid",
                          str(os.getpid()), "--dir", self.dir],
                         start_new_session=True, stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def job(self, line):
        m = re.search(r"submitted job ([0-9a-f]+)", line)
        if m:
            with open(self.job_file + ".tmp", "w") as f:
                f.write(m.group(1))
            os.replace(self.job_file + ".tmp", self.job_file)

    def done(self):
        open(self.done_file, "w").close()


def guard(options):
    """Waits for --pid to end; if it ended without saying it was done, cancels its job."""
    job_file, done_file = os.path.join(options.dir, "job"), os.path.join(options.dir, "done")
    while True:
        try:
            os.kill(options.pid, 0)
        except ProcessLookupError:
            break
        except PermissionError:
            pass
        time.sleep(0.2)
    try:
        if not os.path.exists(done_file) and os.path.exists(job_file):
            with open(job_file) as f:
                job = f.read().strip()
            subprocess.run(node_args() + ["cancel", job], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, timeout=60)
    finally:
        shutil.rmtree(options.dir, ignore_errors=True)
    return EXIT_OK


def render(options):
    args = ["render", options.scene, "--frames", options.frames]
    for flag in ("region", "spp", "resolution", "out", "technique", "min_spp"):
        value = getattr(options, flag)
        if value:
            args += ["--" + flag.replace("_", "-"), str(value)]
    if options.noise_threshold is not None:
        args += ["--noise-threshold", str(options.noise_threshold)]
    guard_ = Guard()
    try:
        return render_until_done(options, args, guard_)
    finally:
        guard_.done()


def render_until_done(options, args, guard_):
    waited_since = None
    while True:
        code = run_cli(args, on_line=guard_.job)
        if code == CLI_OK:
            log("frames %s done" % options.frames)
            return EXIT_OK
        if code == CLI_JOB_FAILED:
            log("frames %s failed on the node" % options.frames)
            return EXIT_FAILED
        if code == CLI_USAGE:
            log("the node refused the job (see above)")
            return EXIT_USAGE
        # Unreachable, drained or shutting down: wait for it, within bounds.
        waited_since = waited_since or time.time()
        if time.time() - waited_since >= options.wait_seconds:
            log("the node has not taken work for %.0f s: giving the frame back to OpenCue" %
                (time.time() - waited_since))
            return EXIT_TEMPFAIL
        log("the node does not take work now (drained, shutting down or unreachable); "
            "trying again in %.0f s" % options.retry_seconds)
        time.sleep(options.retry_seconds)


def merge(options):
    code = run_cli(["merge", options.out] + options.regions)
    return {CLI_OK: EXIT_OK, CLI_USAGE: EXIT_USAGE}.get(code, EXIT_FAILED)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m rendernode_opencue.frame")
    commands = parser.add_subparsers(dest="command", required=True)
    r = commands.add_parser("render", help="render frames (or a region) on this host's node")
    r.add_argument("--scene", required=True)
    r.add_argument("--frames", required=True, help="A-B, as OpenCue's #FRAME_START#-#FRAME_END#")
    r.add_argument("--region", help="x0,y0,x1,y1: one region of a split frame")
    r.add_argument("--spp", type=int)
    r.add_argument("--resolution", help="WxH")
    r.add_argument("--technique")
    r.add_argument("--noise-threshold", type=float, help="adaptive sampling (0: off)")
    r.add_argument("--min-spp", type=int, help="adaptive sampling: the fewest samples a pixel takes")
    r.add_argument("--out", help="output directory")
    r.add_argument("--wait-seconds", type=float, default=600)
    r.add_argument("--retry-seconds", type=float, default=10)
    m = commands.add_parser("merge", help="assemble a split frame from its regions' EXRs")
    m.add_argument("--out", required=True)
    m.add_argument("regions", nargs="+")
    g = commands.add_parser("guard", help=argparse.SUPPRESS)
    g.add_argument("--pid", type=int, required=True)
    g.add_argument("--dir", required=True)
    options = parser.parse_args(argv)
    return {"render": render, "merge": merge, "guard": guard}[options.command](options)


if __name__ == "__main__":
    code = main()
    time.sleep(_EXIT_LINGER_SECONDS)
    sys.exit(code)
