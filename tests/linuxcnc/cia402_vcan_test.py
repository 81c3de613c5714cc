#!/usr/bin/env python3
"""The autoshaper_cia402 HAL driver under halrun, driving `autoshaper virtual-axis` over vcan.

    cia402_vcan_test.py MODULE_SO AUTOSHAPER RUN_IN_VM

On the host: installs MODULE_SO as /usr/lib/linuxcnc/modules/autoshaper_cia402.so (loadrt
loads only from there, and the VM sees the host's root read-only: it must be there before the
VM starts; needs root, as CI has), checks that a load on an interface that does not exist fails
with a message naming it (this host's kernel has no CAN at all), then runs itself in the VM
(tests/vcan/run-in-vm, vcan0 up) as `... guest AUTOSHAPER`.

In the VM: candump on vcan0; two `autoshaper virtual-axis` drives, nodes 5 and 6 (one mode,
20 Hz, zeta 0.7, 1000 counts per unit, stepping 4 ms per SYNC); halrun with a 4 ms thread and
autoshaper_cia402 nodes=5,6: per joint a limit3 (maxv 20 units/s, maxa 200 units/s^2) into
position-cmd, sampler/halsampler recording position-cmd, position-fb, enabled, fault and the
statusword every cycle (2500 cycles). A helper raises autoshaper_cia402.enable, waits for
autoshaper_cia402.ready, turns the sampler on and commands 10 then -5 units (joint 0), 3 then
8 (joint 1), 1.5 s apart. Then autoshaper_cia402 is unloaded.

Heartbeat 500 ms (lost after 1.5 s) and max_missing=250 (1 s): a drive starved longer than
that by the emulated guest is stopped, rightly, and the phase is run once more, saying so.

Checks, for each joint, per sampled cycle (no timing: without an RT kernel, in an emulated VM,
cycles come late; none is lost):
- every sample: enabled 1, fault 0, statusword operation enabled (0x6F bits = 0x27);
- position-fb follows position-cmd: every fb[k] lies within the range of cmd[k - 100..k] +-
  0.1 units (the TPDO's delay, usually 5-7 cycles but up to ~40 after a stall of the thread,
  and the 20 Hz mode's lag under the limit3 profile); at the best delay d (0..100 cycles), the
  RMS of fb[k] - cmd[k - d] is <= 0.3 units (loose: which cycle reads a TPDO jitters here,
  0.08 units a cycle at full speed);
  fb reaches both goals, and at the end, at rest, equals cmd within 2 counts;
- unload: on the bus after the last 0x000F to the node, controlword 0x0007 then 0x0006, then
  NMT stop of the node; its virtual axis, stopped afterwards, was not operation enabled.

Then, with a fresh virtual axis (heartbeat 200 ms, so lost after 600 ms; max_missing=1000 so
that the heartbeat, not the missing TPDOs, is what trips): enabled, SIGSTOP of the drive until
autoshaper_cia402.0.fault, SIGCONT, 2 s, enable low and high again. Every cycle sampled
(enable, enabled, fault, statusword): from the first fault to the next rising edge of enable,
enabled is 0 and fault stays 1 while enable is high (the driver never re-enables by itself,
though the drive is back); after the edge the drive is enabled again and fault is 0; the
output says "heartbeat lost".

Then host_node=127 (the driver's own heartbeat, 100 ms, watched by the drive with 1.5 s):
the bus shows the drive's 0x1016:01 written (node 127, 1500 ms) and heartbeats 0x77F about every
100 ms; rtapi_app stopped (SIGSTOP) for 3 s: a gap in those heartbeats, the drive's EMCY 0x8130
(its own reaction to a host that is gone); rtapi_app resumed: fault 1, enabled 0, statusword
fault.

Last, period_ns=2 ms in the 4 ms thread: autoshaper_cia402.period-error, a message naming both
periods, and enable brings nothing up (the drive got no SDO request).
"""
import fcntl
import os
import re
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from halrun_lib import fail, install_module, stop_processes, wait_for, work_dir  # noqa: E402

PERIOD_NS = 4_000_000
NODE = 5
SCALE = 1000.0  # counts per unit, the virtual axis' --counts-per-unit
SAMPLES = 2500  # 10 s at 4 ms
# In the emulated guest the servo thread and the virtual axis, neither realtime, stall at times;
# the feedback's delay in cycles then grows (a ctest run here: ~40 cycles where 5-7 is usual),
# and the drive, stepping by the SYNCs' receive times, overshot by 0.045 units once.
MAX_DELAY = 100  # cycles
TOLERANCE = 0.1  # units: 100 counts, 1 % of the 10-unit move


# The helpers' shell prologue: wait_pin PIN VALUE SECONDS, or fail saying which pin.
WAIT_PIN_SH = """set -e
wait_pin() {  # PIN VALUE SECONDS
  n=0
  until [ "$(halcmd getp $1)" = $2 ]; do
    n=$((n + 1)); [ $n -lt $(($3 * 10)) ] || { echo "helper: $1 not $2 within $3 s"; exit 1; }
    sleep 0.1
  done
}
"""


def run_halrun(work, hal_text, env, timeout_s):
    hal = os.path.join(work, "test.hal")
    with open(hal, "w") as f:
        f.write(hal_text)
    try:
        p = subprocess.run(["halrun", "-f", hal], cwd=work, env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as e:
        out = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        print(out)
        subprocess.run(["halrun", "-U"], env=env)
        fail(f"halrun did not finish in {timeout_s} s")
    return p.returncode, p.stdout


def host(module_so, autoshaper, run_in_vm):
    with open(os.path.join(tempfile.gettempdir(), "autoshaper-halrun.lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one HAL at a time on the host (halrun_test.py too)
        install_module(module_so, "autoshaper_cia402")
        work, env = work_dir("autoshaper-cia402-")
        rc, out = run_halrun(work, "loadrt autoshaper_cia402 can=nosuchcan0 nodes=5\n", env, 60)
        if rc == 0 or "autoshaper_cia402: can=nosuchcan0: cannot open the SocketCAN interface" not in out:
            print(out)
            fail(f"loadrt on a missing interface: exit {rc}, no message naming it")
        print("ok: loadrt on a missing interface fails, naming it")
        rc, out = run_halrun(work, "loadrt autoshaper_cia402 can=vcan0 nodes=5,200\n", env, 60)
        if rc == 0 or "nodes=5,200: '200' is not a node id 1..127" not in out:
            print(out)
            fail(f"loadrt with node 200: exit {rc}, no message naming it")
        print("ok: loadrt with a bad node id fails, naming it")
    p = subprocess.run([run_in_vm, "--", sys.executable, os.path.abspath(__file__), "guest",
                        autoshaper])
    sys.exit(p.returncode)


def start_virtual_axis(autoshaper, log, node=NODE):
    return subprocess.Popen([autoshaper, "virtual-axis", "--iface", "vcan0", "--node", str(node),
                             "--mode", "20,0.7", "--counts-per-unit", str(SCALE), "--cycle-period",
                             str(PERIOD_NS * 1e-9), "--duration", "300"],
                            stdout=open(log, "w"), stderr=subprocess.STDOUT)


def show_logs(*paths):
    for path in paths:
        with open(path) as f:
            lines = f.read().splitlines()
        print(f"--- {path} (last 30 lines)")
        print("\n".join(lines[-30:]))


def guest(autoshaper):
    if not follow(autoshaper, 0):
        follow(autoshaper, 1)
    heartbeat_fault(autoshaper)
    host_heartbeat(autoshaper)
    wrong_period(autoshaper)


def wrong_period(autoshaper):
    """period_ns=2 ms in a 4 ms thread: period-error, and enable brings nothing up (0x60C2 and
    the SYNC period would disagree): no SDO reaches the drive."""
    work, env = work_dir("autoshaper-cia402-")
    va_log = os.path.join(work, "va.txt")
    va = start_virtual_axis(autoshaper, va_log)
    try:
        wait_for(va_log, r"^virtual axis on", 60, "virtual-axis")
        rc, out = run_halrun(work, f"""
loadrt threads name1=servo-thread period1={PERIOD_NS}
loadrt autoshaper_cia402 can=vcan0 nodes={NODE} period_ns={PERIOD_NS // 2}
addf autoshaper_cia402.update servo-thread
start
loadusr -w sleep 0.5
setp autoshaper_cia402.enable 1
loadusr -w sleep 2
show pin autoshaper_cia402
""", env, 120)
        stop_processes(va)
        with open(va_log) as f:
            stopped = [l for l in f.read().splitlines() if l.startswith("stopped: ")]
        pins = {m.group(2): m.group(1) for m in
                re.finditer(r"bit\s+\S+\s+(TRUE|FALSE)\s+(autoshaper_cia402\.\S+)", out)}
        failures = []
        if rc != 0:
            failures.append(f"halrun exited {rc}")
        if pins.get("autoshaper_cia402.period-error") != "TRUE":
            failures.append("period-error is not TRUE")
        if pins.get("autoshaper_cia402.0.enabled") != "FALSE":
            failures.append("the drive was enabled")
        if f"period is {PERIOD_NS} ns, not period_ns={PERIOD_NS // 2}" not in out:
            failures.append("no message naming the two periods")
        if not stopped or " 0 SDO requests" not in stopped[-1]:
            failures.append(f"the drive was configured: {stopped}")
        if failures:
            print(out)
            show_logs(va_log)
            fail("wrong period: " + "; ".join(failures))
        print(f"ok: period_ns={PERIOD_NS // 2} in a {PERIOD_NS} ns thread: period-error, no "
              f"bring-up ({stopped[-1]})")
    finally:
        stop_processes(va)


# The follow phase: joint 0 is node 5 (goals 10, then -5 units), joint 1 node 6 (3, then 8).
FOLLOW_NODES = (NODE, NODE + 1)
GOALS = ((10.0, -5.0), (3.0, 8.0))


def follow(autoshaper, attempt):
    work, env = work_dir("autoshaper-cia402-")
    candump_log = os.path.join(work, "candump.log")
    va_logs = [os.path.join(work, f"va{node}.txt") for node in FOLLOW_NODES]
    dump = subprocess.Popen(["candump", "-L", "vcan0"], stdout=open(candump_log, "w"))
    vas = [start_virtual_axis(autoshaper, log, node) for log, node in zip(va_logs, FOLLOW_NODES)]

    def stop_all():
        stop_processes(*vas, dump)

    try:
        for log in va_logs:
            wait_for(log, r"^virtual axis on", 60, "virtual-axis")
        samples = os.path.join(work, "samples.txt")
        helper = os.path.join(work, "helper.sh")
        with open(helper, "w") as f:
            # All in the helper, halsampler too: a helper that gives up ends the run.
            f.write(f"""halcmd sets enable 1
n=0
until halcmd getp autoshaper_cia402.ready | grep -q TRUE; do
  n=$((n + 1)); [ $n -lt 600 ] || {{ echo "helper: the drives were not enabled within 60 s"; exit 1; }}
  sleep 0.1
done
halcmd setp sampler.0.enable 1
halsampler -t -n {SAMPLES} {samples} &
sleep 0.5
halcmd sets goal0 {GOALS[0][0]}
halcmd sets goal1 {GOALS[1][0]}
sleep 1.5
halcmd sets goal0 {GOALS[0][1]}
halcmd sets goal1 {GOALS[1][1]}
wait
echo helper: done
""")
        joints = ""
        for j in range(len(FOLLOW_NODES)):
            c = 5 * j
            joints += f"""addf limit3.{j} servo-thread
setp autoshaper_cia402.{j}.scale {SCALE}
setp limit3.{j}.min -1e6
setp limit3.{j}.max 1e6
setp limit3.{j}.maxv 20
setp limit3.{j}.maxa 200
net goal{j} limit3.{j}.in
net cmd{j} limit3.{j}.out autoshaper_cia402.{j}.position-cmd sampler.0.pin.{c}
net fb{j} autoshaper_cia402.{j}.position-fb sampler.0.pin.{c + 1}
net enabled{j} autoshaper_cia402.{j}.enabled sampler.0.pin.{c + 2}
net fault{j} autoshaper_cia402.{j}.fault sampler.0.pin.{c + 3}
net sw{j} autoshaper_cia402.{j}.statusword sampler.0.pin.{c + 4}
"""
        nodes = ",".join(str(n) for n in FOLLOW_NODES)
        rc, out = run_halrun(work, f"""
loadrt threads name1=servo-thread period1={PERIOD_NS}
loadrt autoshaper_cia402 can=vcan0 nodes={nodes} period_ns={PERIOD_NS} max_missing=250 heartbeat_ms=500
loadrt limit3 count={len(FOLLOW_NODES)}
loadrt sampler depth={SAMPLES} cfg={"ffbbu" * len(FOLLOW_NODES)}
addf autoshaper_cia402.update servo-thread
addf sampler.0 servo-thread
setp sampler.0.enable 0
net enable autoshaper_cia402.enable
{joints}start
loadusr -w /bin/sh {helper}
show pin autoshaper_cia402
show pin sampler
unload autoshaper_cia402
loadusr -w sleep 0.5
""", env, 240)
        time.sleep(0.5)
        stop_all()
        logs = lambda: show_logs(*va_logs, candump_log)
        # The guest is emulated and nothing in it is realtime: a drive starved for longer
        # than its heartbeat timeout (1.5 s) is stopped, rightly. Once, that is retried.
        starved = re.findall(r"autoshaper_cia402: (node \d+ \(axis \d\): (?:heartbeat lost|no "
                             r"TPDO1 for \d+ cycles))", out)
        if starved and attempt == 0:
            print(f"retrying the follow phase once: the guest starved a drive ({starved[0]})")
            return False
        if rc != 0 or "helper: done" not in out:
            print(out)
            logs()
            fail(f"halrun exited {rc}" + ("" if "helper: done" in out else ", the helper did not finish"))
        rows = []
        with open(samples) as f:
            for line in f:
                rows.append(line.split())
        if len(rows) != SAMPLES or [int(r[0]) - int(rows[0][0]) for r in rows] != list(range(SAMPLES)):
            fail(f"{len(rows)} samples, not {SAMPLES} consecutive ones: samples were lost")
        failures = []
        if not re.search(r"s32\s+I/O\s+0\s+sampler\.0\.overruns", out):
            failures.append("sampler.0.overruns is not 0")
        for j, node in enumerate(FOLLOW_NODES):
            c = 1 + 5 * j
            joint_rows = [(float(r[c]), float(r[c + 1]), r[c + 2] == "1", r[c + 3] == "1",
                           int(r[c + 4])) for r in rows]
            failures += [f"joint {j} (node {node}): {e}" for e in
                         check_joint(joint_rows, node, GOALS[j], candump_log, va_logs[j])]
        if failures:
            print(out)
            logs()
            fail("; ".join(failures[:10]))
        print(f"ok: autoshaper_cia402 brought nodes {nodes} up, each followed its command every "
              "sampled cycle, and was left disabled and NMT stopped at unload")
        return True
    finally:
        stop_all()


def check_joint(rows, node, goals, candump_log, va_log):
    """rows: (cmd, fb, enabled, fault, statusword) per cycle; the failures, as text."""
    failures = []
    cmd = [r[0] for r in rows]
    fb = [r[1] for r in rows]
    for k, r in enumerate(rows):
        if not r[2] or r[3] or (r[4] & 0x6F) != 0x27:
            failures.append(f"cycle {k}: enabled {r[2]}, fault {r[3]}, statusword 0x{r[4]:04X}")
            break
    best = None
    for d in range(MAX_DELAY + 1):
        errors = [fb[k] - cmd[k - d] for k in range(MAX_DELAY, len(rows))]
        rms = (sum(e * e for e in errors) / len(errors)) ** 0.5
        if best is None or rms < best[1]:
            best = (d, rms, max(abs(e) for e in errors))
    d, rms, worst = best
    # Per cycle: fb within what cmd was over the last MAX_DELAY cycles, +- TOLERANCE.
    band = []
    for k in range(MAX_DELAY, len(rows)):
        window = cmd[k - MAX_DELAY:k + 1]
        band.append(max(min(window) - fb[k], fb[k] - max(window), 0.0))
    outside = [k for k, e in enumerate(band, MAX_DELAY) if e > TOLERANCE]
    print(f"measured: node {node}: position-fb follows position-cmd {d} cycles late, RMS "
          f"{rms:.4f} units (worst {worst:.4f}); beyond the last {MAX_DELAY} cycles' commands by "
          f"up to {max(band):.4f} units; cmd range [{min(cmd):.3f}, {max(cmd):.3f}], "
          f"fb range [{min(fb):.3f}, {max(fb):.3f}]")
    if outside:
        k = outside[0]
        failures.append(f"{len(outside)} cycles where position-fb is more than {TOLERANCE} units "
                        f"outside the last {MAX_DELAY} cycles' position-cmd, first cycle {k}: fb "
                        f"{fb[k]}, cmd {cmd[k - MAX_DELAY]}..{cmd[k]}")
    if rms > 0.3:  # the TPDO's delay jitters by cycles here: 0.08 units per cycle at 20 units/s
        failures.append(f"position-fb does not follow position-cmd: best delay {d} cycles, RMS "
                        f"{rms:.4f} units (limit 0.3)")
    lo, hi = min(goals), max(goals)
    if max(fb) < hi - 0.002 or min(fb) > lo + 0.002:
        failures.append(f"position-fb never reached {hi} and {lo}: range [{min(fb)}, {max(fb)}]")
    last = range(len(rows) - 50, len(rows))
    tail = [abs(fb[k] - cmd[k]) for k in last]
    if max(tail) > 2 / SCALE or max(cmd[k] for k in last) != min(cmd[k] for k in last):
        failures.append(f"not at rest at the end: cmd {cmd[-50]}..{cmd[-1]}, |fb - cmd| up to "
                        f"{max(tail)} (limit 2 counts)")

    # The unload on the bus: after the last 0x000F to the node, 0x0007, 0x0006, NMT stop.
    events = []
    with open(candump_log) as f:
        for line in f:
            m = re.match(r"\(\S+\)\s+\S+\s+([0-9A-F]{3})#([0-9A-F]*)", line)
            if not m:
                continue
            cob, data = int(m.group(1), 16), m.group(2)
            if cob == 0x200 + node and len(data) >= 4:
                events.append(("cw", int(data[2:4] + data[0:2], 16)))
            elif cob == 0 and data.upper() == f"02{node:02X}":
                events.append(("nmt-stop", None))
    last_enable = max((i for i, e in enumerate(events) if e == ("cw", 0x000F)), default=None)
    if last_enable is None:
        failures.append("the candump never shows controlword 0x000F")
    else:
        after = []
        for e in events[last_enable + 1:]:
            if not after or after[-1] != e:
                after.append(e)
        print(f"measured: node {node}: on the bus after the last 0x000F: {after}")
        want = [("cw", 0x0007), ("cw", 0x0006), ("nmt-stop", None)]
        seq = [e for e in after if e in want]
        if seq[:3] != want or after[-1] != ("nmt-stop", None):
            failures.append(f"unload: after the last 0x000F the bus shows {after}, expected 0x0007, "
                            "0x0006, then NMT stop")
    with open(va_log) as f:
        stopped = [l for l in f.read().splitlines() if l.startswith("stopped: ")]
    print(f"measured: node {node}: virtual axis: {stopped}")
    if not stopped or "operation enabled" in stopped[-1]:
        failures.append(f"the virtual axis' end state: {stopped}")
    return failures


def heartbeat_fault(autoshaper):
    """A drive whose heartbeat stops (SIGSTOP of the virtual axis): fault latched, the axis
    never enabled again by the driver, even after the drive is back (SIGCONT); enable low then
    high again is a new bring-up that enables it, fault cleared."""
    work, env = work_dir("autoshaper-cia402-")
    va_log = os.path.join(work, "va.txt")
    va = start_virtual_axis(autoshaper, va_log)
    try:
        wait_for(va_log, r"^virtual axis on", 60, "virtual-axis")
        samples = os.path.join(work, "samples.txt")
        helper = os.path.join(work, "helper.sh")
        with open(helper, "w") as f:
            f.write(WAIT_PIN_SH + f"""halcmd sets enable 1
wait_pin autoshaper_cia402.0.enabled TRUE 60
sleep 0.3
kill -STOP {va.pid}
wait_pin autoshaper_cia402.0.fault TRUE 30
kill -CONT {va.pid}
sleep 2
halcmd sets enable 0
sleep 0.3
halcmd sets enable 1
wait_pin autoshaper_cia402.0.enabled TRUE 60
sleep 0.3
halsampler -t -n $(halcmd getp sampler.0.curr-depth) {samples}
echo helper: done
""")
        rc, out = run_halrun(work, f"""
loadrt threads name1=servo-thread period1={PERIOD_NS}
loadrt autoshaper_cia402 can=vcan0 nodes={NODE} period_ns={PERIOD_NS} max_missing=1000 heartbeat_ms=200
loadrt sampler depth=12000 cfg=bbbu
addf autoshaper_cia402.update servo-thread
addf sampler.0 servo-thread
setp autoshaper_cia402.0.scale {SCALE}
net enable autoshaper_cia402.enable sampler.0.pin.0
net enabled autoshaper_cia402.0.enabled sampler.0.pin.1
net fault autoshaper_cia402.0.fault sampler.0.pin.2
net sw autoshaper_cia402.0.statusword sampler.0.pin.3
start
loadusr -w /bin/sh {helper}
show pin sampler
""", env, 240)
        stop_processes(va)
        if rc != 0 or "helper: done" not in out:
            print(out)
            show_logs(va_log)
            fail(f"heartbeat fault: halrun exited {rc}")
        rows = []
        with open(samples) as f:
            for line in f:
                v = line.split()
                rows.append((int(v[0]), v[1] == "1", v[2] == "1", v[3] == "1", int(v[4])))
        failures = []
        if [r[0] - rows[0][0] for r in rows] != list(range(len(rows))):
            failures.append("samples are not consecutive")
        if not re.search(r"s32\s+I/O\s+0\s+sampler\.0\.overruns", out):
            failures.append("sampler.0.overruns is not 0")
        if "heartbeat lost" not in out:
            failures.append("no 'heartbeat lost' message")
        first_fault = next((k for k, r in enumerate(rows) if r[3]), None)
        if first_fault is None:
            failures.append("fault never set")
        else:
            # enable's next rising edge after the fault
            edge = next((k for k in range(first_fault + 1, len(rows))
                         if rows[k][1] and not rows[k - 1][1]), None)
            if edge is None:
                failures.append("no enable edge after the fault in the samples")
            else:
                latched = rows[first_fault:edge]
                enabled_again = [k for k in range(first_fault, edge) if rows[k][2]]
                if enabled_again:
                    failures.append(f"enabled again at cycle {enabled_again[0]} with no new enable "
                                    f"(fault at cycle {first_fault}, edge at {edge})")
                unlatched = [k for k in range(first_fault, edge) if rows[k][1] and not rows[k][3]]
                if unlatched:
                    failures.append(f"fault cleared at cycle {unlatched[0]} while enable was high")
                after = rows[edge:]
                back = next((k for k, r in enumerate(after) if r[2]), None)
                if back is None or any(r[3] for r in after):
                    failures.append("after the enable edge: not enabled again, or fault set")
                print(f"measured: heartbeat fault at sample {first_fault}, {len(latched)} cycles "
                      f"latched with the drive back and enabled 0 "
                      f"({sum(1 for r in latched if r[1])} of them with enable high), re-enabled "
                      f"{back} cycles after the enable edge")
        if failures:
            print(out)
            show_logs(va_log)
            fail("heartbeat fault: " + "; ".join(failures))
        print("ok: a lost heartbeat latches fault, the driver never re-enables by itself, a new "
              "enable edge brings the drive up again")
    finally:
        stop_processes(va)


HOST_NODE = 127
HOST_TIMEOUT_MS = 1500  # the emulated guest stalls the servo thread for hundreds of ms at times


def host_heartbeat(autoshaper):
    """host_node=127: the driver's own heartbeat, watched by the drive. On the bus: the drive's
    0x1016:01 written with node 127 and host_timeout_ms, heartbeats 0x77F (operational) from
    the servo thread. rtapi_app stopped (SIGSTOP) for twice the timeout: the drive faults
    (EMCY 0x8130, its own reaction); rtapi_app resumed: the driver latches fault and keeps the
    joint disabled."""
    work, env = work_dir("autoshaper-cia402-")
    va_log = os.path.join(work, "va.txt")
    candump_log = os.path.join(work, "candump.log")
    dump = subprocess.Popen(["candump", "-L", "vcan0"], stdout=open(candump_log, "w"))
    va = start_virtual_axis(autoshaper, va_log)
    try:
        wait_for(va_log, r"^virtual axis on", 60, "virtual-axis")
        helper = os.path.join(work, "helper.sh")
        with open(helper, "w") as f:
            f.write(WAIT_PIN_SH + f"""halcmd sets enable 1
wait_pin autoshaper_cia402.0.enabled TRUE 60
sleep 1
echo "helper: before the stop: fault $(halcmd getp autoshaper_cia402.0.fault)"
kill -STOP $(pgrep -x rtapi_app)
sleep {2 * HOST_TIMEOUT_MS / 1000}
kill -CONT $(pgrep -x rtapi_app)
wait_pin autoshaper_cia402.0.fault TRUE 30
sleep 1
echo "helper: after: enabled $(halcmd getp autoshaper_cia402.0.enabled) fault $(halcmd getp autoshaper_cia402.0.fault) statusword $(halcmd getp autoshaper_cia402.0.statusword)"
echo helper: done
""")
        rc, out = run_halrun(work, f"""
loadrt threads name1=servo-thread period1={PERIOD_NS}
loadrt autoshaper_cia402 can=vcan0 nodes={NODE} period_ns={PERIOD_NS} max_missing=1000 heartbeat_ms=500 host_node={HOST_NODE} host_heartbeat_ms=100 host_timeout_ms={HOST_TIMEOUT_MS}
addf autoshaper_cia402.update servo-thread
setp autoshaper_cia402.0.scale {SCALE}
net enable autoshaper_cia402.enable
start
loadusr -w /bin/sh {helper}
""", env, 240)
        time.sleep(0.3)
        stop_processes(va, dump)
        failures = []
        if rc != 0 or "helper: done" not in out:
            failures.append(f"halrun exited {rc}" + ("" if "helper: done" in out else
                                                    ", the helper did not finish"))
        if "helper: before the stop: fault FALSE" not in out:
            failures.append("the joint was faulted before rtapi_app was stopped")
        after = re.search(r"helper: after: enabled (\S+) fault (\S+) statusword (\S+)", out)
        if not after or after.group(1) != "FALSE" or after.group(2) != "TRUE" or \
                int(after.group(3), 0) & 0x4F != 0x08:
            failures.append(f"after rtapi_app resumed: {after.group(0) if after else 'no report'}, "
                            "expected enabled FALSE, fault TRUE, statusword fault (0x08)")
        frames = []
        with open(candump_log) as f:
            for line in f:
                m = re.match(r"\((\d+\.\d+)\)\s+\S+\s+([0-9A-F]{3})#([0-9A-F]*)", line)
                if m:
                    frames.append((float(m.group(1)), int(m.group(2), 16), m.group(3).upper()))
        value = (HOST_NODE << 16) | HOST_TIMEOUT_MS
        write = "23161001" + value.to_bytes(4, "little").hex().upper()
        if not any(c == 0x600 + NODE and d == write for _, c, d in frames):
            failures.append(f"no SDO write of 0x1016:01 = 0x{value:08X} to node {NODE} ({write})")
        beats = [t for t, c, d in frames if c == 0x700 + HOST_NODE and d == "05"]
        gaps = sorted(b - a for a, b in zip(beats, beats[1:]))
        emcy = [t for t, c, d in frames if c == 0x80 + NODE and d.startswith("3081")]
        print(f"measured: {len(beats)} host heartbeats 0x{0x700 + HOST_NODE:03X}, median gap "
              f"{gaps[len(gaps) // 2] * 1e3 if gaps else float('nan'):.0f} ms, longest "
              f"{gaps[-1] * 1e3 if gaps else float('nan'):.0f} ms; drive EMCY 0x8130: {len(emcy)}")
        if len(beats) < 10 or not (0.05 <= gaps[len(gaps) // 2] <= 0.2):
            failures.append(f"{len(beats)} host heartbeats, not one every ~100 ms")
        elif gaps[-1] < HOST_TIMEOUT_MS / 1000:
            failures.append("no gap in the host's heartbeat while rtapi_app was stopped")
        if not emcy:
            failures.append("the drive sent no EMCY 0x8130 (heartbeat consumer timeout)")
        if failures:
            print(out)
            show_logs(va_log, candump_log)
            fail("host heartbeat: " + "; ".join(failures))
        print(f"ok: host_node={HOST_NODE}: the drive watches the driver's heartbeat and faults "
              "when rtapi_app stops; the driver latches the fault")
    finally:
        stop_processes(va, dump)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "guest":
        guest(sys.argv[2])
    elif len(sys.argv) == 4:
        host(*sys.argv[1:])
    else:
        fail(__doc__)
