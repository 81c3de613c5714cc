"""Helpers the LinuxCNC tests share: failing loudly, installing a HAL module where loadrt
looks, the environment rtapi_app needs when the test runs as root, waiting for a line of a
log, and stopping the drives a test started."""
import os
import re
import signal
import subprocess
import sys
import tempfile
import time

MODULES_DIR = "/usr/lib/linuxcnc/modules"
RTAPI_UID = 65534  # rtapi_app refuses plain root; any non-zero uid (nobody)


def fail(message):
    print(f"FAIL: {message}")
    sys.exit(1)


def install_module(module_so, name):
    """Copies MODULE_SO to MODULES_DIR/NAME.so (loadrt loads only from there; a VM that sees
    the host's root read-only needs it there before it boots). Needs root, as CI has."""
    target = os.path.join(MODULES_DIR, f"{name}.so")
    if not os.path.isdir(MODULES_DIR):
        fail(f"{MODULES_DIR} missing: LinuxCNC is not installed (scripts/install-deps linuxcnc)")
    try:
        with open(module_so, "rb") as a:
            new = a.read()
        tmp = target + f".tmp{os.getpid()}"
        with open(tmp, "wb") as out:
            out.write(new)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)  # a rename: an rtapi_app that has the old one mapped keeps it
    except OSError as e:
        fail(f"cannot install {module_so} as {target} ({e}); loadrt only loads from there: "
             "run as root (CI does)")
    return target


def work_dir(prefix):
    """A folder rtapi_app (running as RTAPI_UID) can write, and the environment for halrun or
    linuxcnc: RTAPI_UID, and RTAPI_FIFO_PATH, the path of rtapi_app's socket itself."""
    work = tempfile.mkdtemp(prefix=prefix)
    os.chmod(work, 0o777)
    env = dict(os.environ, RTAPI_UID=str(RTAPI_UID),
               RTAPI_FIFO_PATH=os.path.join(work, "rtapi_fifo"))
    return work, env


def wait_for(path, regex, seconds, what):
    """Until a line of PATH matches REGEX (the file may not exist yet), or fail naming WHAT."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if os.path.exists(path):
            with open(path) as f:
                if re.search(regex, f.read(), re.M):
                    return
        time.sleep(0.05)
    fail(f"{what}: no line matching {regex!r} in {path} within {seconds} s")


def stop_processes(*processes):
    """SIGCONT (a test may have stopped one), SIGINT, 10 s, then SIGKILL."""
    for p in processes:
        if p.poll() is None:
            p.send_signal(signal.SIGCONT)
            p.send_signal(signal.SIGINT)
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
