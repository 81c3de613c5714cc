#!/usr/bin/env python3
"""The sample machine (linuxcnc/config/xyz-cia402) under a headless `linuxcnc`, over vcan.

    machine_vcan_test.py SHAPER_SO CIA402_SO PLUGIN_SO AUTOSHAPER RUN_IN_VM CONFIG_DIR

On the host: installs SHAPER_SO and CIA402_SO as /usr/lib/linuxcnc/modules/autoshaper.so and
autoshaper_cia402.so (loadrt loads only from there; the VM sees the host's root read-only, so
before it boots; needs root, as CI has), then runs itself in the VM (tests/vcan/run-in-vm,
vcan0 up) as `... guest ...`.

In the VM: a copy of CONFIG_DIR's machine.ini in a work folder, changed only where the test
must: [DISPLAY]DISPLAY = a script (below, run by /usr/bin/python3: the `linuxcnc` module is
only there), SERVO_PERIOD 4 ms (the emulated guest), the plugin and its configuration (the
sample's autoshaper.json) from the work folder, CAN = vcan0, HOST_TIMEOUT_MS 2000, HEARTBEAT_MS 500 and MAX_MISSING
250 (1 s: the guest starves processes at times, see cia402_vcan_test.py), and a second HAL
file: autoshaper.2.bypass 1 (Z is the unshaped reference) and a sampler of enable, each
joint's enabled and joint 0's fault. Three `autoshaper virtual-axis` drives, nodes 1-3, each
one mode 5 Hz, zeta 0.03, 1000 counts/mm, stepping exactly 4 ms per SYNC
(--sync-steps-one-cycle: the servo thread's cycles come late here, and the shaper's clock is
one period per cycle), that mode dropping 30 % at
move 4 (--drift -30%@move4, a payload change), residual vibration measured 0.8-1.8 s after
each move's start. Then `linuxcnc -r machine.ini`; the script: E-stop reset, machine on,
waits for autoshaper_cia402.ready, homes all joints (HOME_SEARCH_VEL 0: where they stand),
MDI `G0 X10 Y10 Z10` and back, 9 moves, each sent once the three drives printed the last
one's residual (paced by the drives' own time, not the wall clock). Then it starts the
sampler, SIGSTOPs drive 1 (X) until LinuxCNC is out of machine on, SIGCONTs it, and watches
3 s more; then it exits, which ends linuxcnc.

Checks (per move and per cycle, never timing: no RT kernel, an emulated VM):
- every move done in machine on, no LinuxCNC error before the fault phase;
- adaptation: X's and Y's residual vibration (RMS) in % of Z's, unshaped, in the same move:
  ~100 % at move 1 (no initial shaper), and after the mode change (move 4) <= 5 % by move 7
  at the latest and from then on; the drift happened (the virtual axis printed 3.5 Hz);
  autoshaper.0/1's frequency-hz within 5 % of 3.5 Hz and shaper-id >= 2 at the end, and the
  events file has an `adopted` event of axes x and y after move 4;
- the killed drive: LinuxCNC leaves machine on and reports joint 0's amplifier fault (its
  error channel); per sampled cycle, from the first with joint 0's fault: fault stays 1,
  joint 0 is never enabled again (the drive is back after SIGCONT), enable never rises again
  (nobody turned the machine on), and all three joints end disabled.

A run that cannot do this (linuxcnc does not start, a move or the drives' bring-up does not
finish) fails, saying where; nothing is skipped.
"""
import json
import os
import re
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from halrun_lib import fail, install_module, stop_processes, wait_for, work_dir  # noqa: E402

PERIOD_NS = 4_000_000
NODES = (1, 2, 3)
MOVES = 9
DRIFT_MOVE = 4
MODE_HZ, ZETA = 5.0, 0.03
DRIFTED_HZ = MODE_HZ * 0.7
ADAPT_BY = DRIFT_MOVE + 3  # residual <= LIMIT from this move on
LIMIT = 0.05
DISTANCE_MM = 10.0

DISPLAY = r'''#!/usr/bin/python3
"""The machine test's DISPLAY: drives MDI through the linuxcnc module (machine_vcan_test.py)."""
import json, os, re, signal, subprocess, sys, time
import linuxcnc

work = os.environ["MACHINE_TEST_WORK"]
va_pids = [int(p) for p in os.environ["MACHINE_TEST_VA_PIDS"].split(",")]
va_logs = os.environ["MACHINE_TEST_VA_LOGS"].split(",")
moves, distance = int(os.environ["MACHINE_TEST_MOVES"]), float(os.environ["MACHINE_TEST_DISTANCE"])
log = open(os.path.join(work, "display.log"), "a")
result = {"errors": [], "phase": "start", "state_on": linuxcnc.STATE_ON}
s, c, e = linuxcnc.stat(), linuxcnc.command(), linuxcnc.error_channel()

def say(*a):
    print(time.strftime("%H:%M:%S"), *a, file=log, flush=True)

def save():
    with open(os.path.join(work, "result.json"), "w") as f:
        json.dump(result, f, indent=1)

def poll():
    s.poll()
    while True:
        m = e.poll()
        if not m:
            break
        say("error channel:", m)
        result["errors"].append({"phase": result["phase"], "kind": m[0], "text": m[1]})

def halcmd(*args):
    return subprocess.run(["halcmd", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True).stdout

class GaveUp(Exception):
    pass

def wait(cond, seconds, what):
    # A limit for giving up only; nothing is judged by time.
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        poll()
        if cond():
            return
        time.sleep(0.05)
    raise GaveUp(f"{what} within {seconds} s")

def residuals_printed(k):
    for path in va_logs:
        with open(path) as f:
            if not re.search(rf"move {k} residual", f.read()):
                return False
    return True

try:
    poll()
    result["phase"] = "machine on"
    c.state(linuxcnc.STATE_ESTOP_RESET); c.wait_complete(30)
    c.state(linuxcnc.STATE_ON); c.wait_complete(30)
    wait(lambda: s.task_state == linuxcnc.STATE_ON, 60, "machine on")
    wait(lambda: "TRUE" in halcmd("getp", "autoshaper_cia402.ready"), 120, "autoshaper_cia402.ready")
    say("machine on, drives ready")
    result["phase"] = "home"
    c.mode(linuxcnc.MODE_MANUAL); c.wait_complete(30)
    c.teleop_enable(0); c.wait_complete(30)
    c.home(-1); c.wait_complete(30)
    wait(lambda: all(s.homed[j] for j in range(3)), 120, "all joints homed")
    c.mode(linuxcnc.MODE_MDI); c.wait_complete(30)
    wait(lambda: s.task_mode == linuxcnc.MODE_MDI, 60, "MDI mode")
    say("homed, MDI")
    result["phase"] = "moves"
    result["moves_done"] = 0
    for k in range(1, moves + 1):
        p = distance if k % 2 else 0.0
        c.mdi(f"G0 X{p} Y{p} Z{p}")
        c.wait_complete(120)
        wait(lambda: s.interp_state == linuxcnc.INTERP_IDLE and s.queue == 0 and s.inpos, 300,
             f"move {k} done")
        if s.task_state != linuxcnc.STATE_ON:
            raise GaveUp(f"machine not on after move {k} (task_state {s.task_state})")
        wait(lambda: residuals_printed(k), 300, f"the drives' residual of move {k}")
        result["moves_done"] = k
        say(f"move {k} to {p} done, position {s.actual_position[:3]}")
        save()
    result["pins_after_moves"] = halcmd("show", "pin", "autoshaper")
    result["phase"] = "fault"
    halcmd("setp", "sampler.0.enable", "1")
    time.sleep(0.3)
    os.kill(va_pids[0], signal.SIGSTOP)
    say("drive 1 stopped")
    wait(lambda: s.task_state != linuxcnc.STATE_ON, 120, "machine on left after the drive stopped")
    result["task_state_after_fault"] = s.task_state
    os.kill(va_pids[0], signal.SIGCONT)
    say(f"machine left on (task_state {s.task_state}), drive 1 continued")
    time.sleep(3)
    poll()
    result["task_state_end"] = s.task_state
    depth = halcmd("getp", "sampler.0.curr-depth").strip()
    subprocess.run(["halsampler", "-t", "-n", depth, os.path.join(work, "samples.txt")], check=True)
    result["pins_end"] = halcmd("show", "pin", "autoshaper_cia402")
    result["phase"] = "done"
except Exception as x:
    result["gave_up"] = f"{result['phase']}: {x}"
    say("gave up:", result["gave_up"])
poll()
save()
say("exit")
'''

TEST_HAL = """# machine_vcan_test.py: Z unshaped (the reference), and what the fault phase samples.
setp autoshaper.2.bypass 1
loadrt sampler depth=20000 cfg=bbbbb
addf sampler.0 servo-thread
setp sampler.0.enable 0
net machine-on sampler.0.pin.0
net x-fault sampler.0.pin.1
net x-enabled autoshaper_cia402.0.enabled sampler.0.pin.2
net y-enabled autoshaper_cia402.1.enabled sampler.0.pin.3
net z-enabled autoshaper_cia402.2.enabled sampler.0.pin.4
"""


def host(shaper_so, cia402_so, plugin_so, autoshaper, run_in_vm, config_dir):
    install_module(shaper_so, "autoshaper")
    install_module(cia402_so, "autoshaper_cia402")
    for f in ("machine.ini", "machine.hal", "autoshaper.json", "machine.tbl"):
        if not os.path.isfile(os.path.join(config_dir, f)):
            fail(f"{config_dir}/{f} missing")
    p = subprocess.run([run_in_vm, "--timeout", "800", "--", sys.executable,
                        os.path.abspath(__file__), "guest", plugin_so, autoshaper, config_dir])
    sys.exit(p.returncode)


def set_ini(text, section, key, value):
    """KEY's value in [SECTION] of an INI text; fails if the sample has no such line."""
    pattern = re.compile(rf"(^\[{re.escape(section)}\][^\[]*?^{re.escape(key)}[ \t]*=)[^\n]*", re.M | re.S)
    new, n = pattern.subn(lambda m: m.group(1) + " " + value, text, count=1)
    if n != 1:
        fail(f"the sample machine.ini has no {key} in [{section}]")
    return new


def test_config(config_dir, work, plugin_so):
    plugin = os.path.join(work, "libautoshaper_plugin.so")
    shutil.copyfile(plugin_so, plugin)  # the build tree may not be readable to RTAPI_UID
    os.chmod(plugin, 0o644)
    for f in ("machine.hal", "autoshaper.json", "machine.tbl"):
        shutil.copyfile(os.path.join(config_dir, f), os.path.join(work, f))
        os.chmod(os.path.join(work, f), 0o644)
    with open(os.path.join(work, "display.py"), "w") as f:
        f.write(DISPLAY)
    os.chmod(os.path.join(work, "display.py"), 0o755)
    with open(os.path.join(work, "test.hal"), "w") as f:
        f.write(TEST_HAL)
    with open(os.path.join(config_dir, "machine.ini")) as f:
        ini = f.read()
    for section, key, value in (("DISPLAY", "DISPLAY", os.path.join(work, "display.py")),
                                ("EMCMOT", "SERVO_PERIOD", str(PERIOD_NS)),
                                ("AUTOSHAPER", "PLUGIN", plugin),
                                ("AUTOSHAPER", "CONFIG", os.path.join(work, "autoshaper.json")),
                                ("AUTOSHAPER", "EVENTS", os.path.join(work, "events.jsonl")),
                                ("CIA402", "CAN", "vcan0"),
                                ("CIA402", "NODES", ",".join(map(str, NODES))),
                                ("CIA402", "HEARTBEAT_MS", "500"),
                                ("CIA402", "MAX_MISSING", "250"),
                                ("CIA402", "HOST_TIMEOUT_MS", "2000"),
                                ("HAL", "HALFILE", "machine.hal\nHALFILE = test.hal")):
        ini = set_ini(ini, section, key, value)
    with open(os.path.join(work, "machine.ini"), "w") as f:
        f.write(ini)


def tail(path, n=40):
    if os.path.exists(path):
        with open(path, errors="replace") as f:
            lines = f.read().splitlines()
        print(f"--- {path} (last {n} lines)")
        print("\n".join(lines[-n:]))


def guest(plugin_so, autoshaper, config_dir):
    work, env = work_dir("autoshaper-machine-")
    test_config(config_dir, work, plugin_so)
    va_logs = [os.path.join(work, f"va{n}.txt") for n in NODES]
    # --sync-steps-one-cycle: the servo thread's cycles come late here (no RT kernel, QEMU
    # TCG on a loaded host: stalls every ~0.1 s); a load moving in real time would then not be
    # where the shaper's clock, one period per cycle, puts it (the tuning refused every window
    # for "spikes"; stamped with the SYNCs' real times, for uneven sampling).
    vas = [subprocess.Popen([autoshaper, "virtual-axis", "--sync-steps-one-cycle", "--iface", "vcan0", "--node", str(n),
                             "--mode", f"{MODE_HZ},{ZETA}", f"--drift=-30%@move{DRIFT_MOVE}",
                             "--counts-per-unit", "1000", "--cycle-period", str(PERIOD_NS * 1e-9),
                             "--residual-window", "0.8", "1.0", "--duration", "700"],
                            stdout=open(log, "w"), stderr=subprocess.STDOUT)
           for n, log in zip(NODES, va_logs)]
    out_path = os.path.join(work, "linuxcnc.txt")
    try:
        for log in va_logs:
            wait_for(log, r"^virtual axis on", 60, "virtual-axis")
        env.update(HOME=work, MACHINE_TEST_WORK=work,
                   MACHINE_TEST_VA_PIDS=",".join(str(p.pid) for p in vas),
                   MACHINE_TEST_VA_LOGS=",".join(va_logs), MACHINE_TEST_MOVES=str(MOVES),
                   MACHINE_TEST_DISTANCE=str(DISTANCE_MM))
        env.pop("DISPLAY", None)
        with open(out_path, "w") as out:
            try:
                rc = subprocess.run(["linuxcnc", "-r", os.path.join(work, "machine.ini")], cwd=work,
                                    env=env, stdin=subprocess.DEVNULL, stdout=out,
                                    stderr=subprocess.STDOUT, timeout=600).returncode
            except subprocess.TimeoutExpired:
                rc = "timeout (600 s)"
    finally:
        stop_processes(*vas)
    logs = [out_path, os.path.join(work, "display.log"), *va_logs]
    result_path = os.path.join(work, "result.json")
    if not os.path.exists(result_path):
        for path in logs:
            tail(path)
        fail(f"linuxcnc exited {rc} and the DISPLAY script left no result: it did not run")
    with open(result_path) as f:
        result = json.load(f)
    failures = check(result, work, va_logs)
    print(f"linuxcnc exited {rc}")
    if failures:
        for path in logs:
            tail(path)
        fail("; ".join(failures[:12]))
    print("PASS")


def residuals(va_log):
    """{move: RMS} from 'node N: move K residual vibration rms R units' lines."""
    with open(va_log) as f:
        return {int(m.group(1)): float(m.group(2)) for m in
                re.finditer(r"move (\d+) residual vibration rms (\S+) units", f.read())}


def check(result, work, va_logs):
    failures = []
    if "gave_up" in result:
        failures.append(f"the DISPLAY script gave up: {result['gave_up']}")
    # autoshaper_cia402's own messages (rtapi_print) come through the error channel too.
    early = [e["text"] for e in result["errors"]
             if e["phase"] != "fault" and not e["text"].startswith("autoshaper")]
    if early:
        failures.append(f"LinuxCNC errors before the fault phase: {early}")
    res = [residuals(log) for log in va_logs]
    ref = res[2]  # Z, bypassed: unshaped
    for j, name in ((0, "X"), (1, "Y")):
        pct = {k: res[j][k] / ref[k] for k in sorted(res[j]) if k in ref and ref[k] > 0}
        print(f"measured: {name} residual vibration in % of Z's (unshaped) per move: "
              + ", ".join(f"{k}: {100 * v:.2f} %" for k, v in pct.items()))
        print(f"measured: {name} RMS mm per move: " + ", ".join(f"{k}: {v:.5f}" for k, v in sorted(res[j].items()))
              + f"; Z: " + ", ".join(f"{k}: {v:.5f}" for k, v in sorted(ref.items())))
        if len(pct) < MOVES:
            failures.append(f"{name}: residuals for {len(pct)} of {MOVES} moves")
            continue
        if pct[1] < 0.9:
            failures.append(f"{name}: move 1 at {100 * pct[1]:.1f} % of the unshaped, not ~100 % (no initial shaper)")
        late = {k: v for k, v in pct.items() if k >= ADAPT_BY and v > LIMIT}
        if late:
            failures.append(f"{name}: residual above {100 * LIMIT:.0f} % from move {ADAPT_BY} on: "
                            + ", ".join(f"move {k} {100 * v:.2f} %" for k, v in late.items()))
    for log in va_logs:
        with open(log) as f:
            if f"{DRIFTED_HZ:.4f} Hz" not in f.read():
                failures.append(f"{log}: no drift to {DRIFTED_HZ:.4f} Hz printed")
    pins = {}
    for line in result.get("pins_after_moves", "").splitlines():
        m = re.match(r"\s*\d+\s+(?:bit|float|s32|u32)\s+(?:IN|OUT|I/O)\s+(\S+)\s+(\S+)", line)
        if m:
            pins[m.group(2)] = m.group(1)
    for j in (0, 1):
        f_hz = float(pins.get(f"autoshaper.{j}.frequency-hz", "nan"))
        sid = int(pins.get(f"autoshaper.{j}.shaper-id", "0"), 0)
        print(f"measured: autoshaper.{j}: frequency-hz {f_hz}, damping-ratio "
              f"{pins.get(f'autoshaper.{j}.damping-ratio')}, shaper-id {sid}, tuning-state "
              f"{pins.get(f'autoshaper.{j}.tuning-state')}, moves {pins.get(f'autoshaper.{j}.moves')}")
        if not abs(f_hz - DRIFTED_HZ) <= 0.05 * DRIFTED_HZ:
            failures.append(f"autoshaper.{j}.frequency-hz {f_hz}, not within 5 % of {DRIFTED_HZ}")
        if sid < 2:
            failures.append(f"autoshaper.{j}.shaper-id {sid}: no redesigned shaper in use")
    adopted = {}
    events = os.path.join(work, "events.jsonl")
    if os.path.exists(events):
        move_of = {}
        with open(events) as f:
            for line in f:
                ev = json.loads(line)
                if ev.get("event") == "move":
                    move_of[ev["name"]] = ev["move"]
                elif ev.get("event") == "adopted":
                    adopted.setdefault(ev["name"], []).append((move_of.get(ev["name"], 0), ev["shaper_id"]))
    print(f"measured: adopted shapers (after move, id): {adopted}")
    if failures and os.path.exists(events):
        print(f"--- {events}, axis x")
        with open(events) as f:
            for line in f:
                if '"name":"x"' in line.replace(" ", ""):
                    print(line.rstrip()[:400])
    for name in ("x", "y"):
        if not any(m >= DRIFT_MOVE for m, _ in adopted.get(name, [])):
            failures.append(f"events: no shaper adopted for axis {name} after move {DRIFT_MOVE}")

    # The fault phase.
    fault_errors = [e["text"] for e in result["errors"] if e["phase"] == "fault"]
    print(f"measured: LinuxCNC errors after drive 1 stopped: {fault_errors}; task_state "
          f"{result.get('task_state_after_fault')} then {result.get('task_state_end')}")
    if not any(re.search(r"[Jj]oint 0 amplifier fault", t) for t in fault_errors):
        failures.append(f"no 'joint 0 amplifier fault' from LinuxCNC: {fault_errors}")
    if result.get("task_state_end", result["state_on"]) == result["state_on"]:
        failures.append(f"machine still on at the end (task_state {result.get('task_state_end')})")
    samples = os.path.join(work, "samples.txt")
    rows = []
    if os.path.exists(samples):
        with open(samples) as f:
            rows = [[int(v) for v in line.split()] for line in f if line.strip()]
    if not rows:
        failures.append("no samples of the fault phase")
    else:
        if [r[0] - rows[0][0] for r in rows] != list(range(len(rows))):
            failures.append("fault phase: samples are not consecutive")
        first = next((k for k, r in enumerate(rows) if r[2]), None)
        if first is None:
            failures.append("joint 0's fault never set in the samples")
        else:
            after = rows[first:]
            if not all(r[2] for r in after):
                failures.append("joint 0's fault cleared after it was set")
            if any(r[3] for r in after):
                failures.append("joint 0 enabled again after its fault")
            rises = [k for k in range(first + 1, len(rows)) if rows[k][1] and not rows[k - 1][1]]
            if rises:
                failures.append(f"enable rose again at sample {rises[0]} (fault at {first})")
            if any(rows[-1][3:6]):
                failures.append(f"joints still enabled at the end: {rows[-1][3:6]}")
            off = next((k for k in range(first, len(rows)) if not rows[k][1]), None)
            print(f"measured: {len(rows)} cycles sampled; joint 0's fault at sample {first}, "
                  f"enable low {None if off is None else off - first} cycles later, "
                  f"{len(rows) - first} cycles latched, joint 0 never enabled again")
    return failures


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "guest":
        guest(*sys.argv[2:])
    elif len(sys.argv) == 7:
        host(*sys.argv[1:])
    else:
        fail(__doc__)
