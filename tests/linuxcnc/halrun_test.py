#!/usr/bin/env python3
"""The autoshaper HAL module inside LinuxCNC's halrun, checked cycle by cycle.

    halrun_test.py shaping|adaptation MODULE_SO PLUGIN_SO

Both: install MODULE_SO as /usr/lib/linuxcnc/modules/autoshaper.so (the only place `loadrt` looks;
needs root, as CI has: without it the test fails, it does not skip), then run halrun with a
1 ms servo thread.

shaping: siggen's square wave into joint 0 (a typed ZVD shaper, ζ = 0.05, whose
impulses fall on the 1 ms grid), siggen's triangle into joint 1 (ZV, undamped, 12.5 Hz), and
sampler/halsampler recording targets, shaped outputs and bypass every cycle. A helper script
toggles joint 0's bypass and switches joint 1 to mode auto while it runs.

Checks, per sampled cycle (no timing: without an RT kernel cycles come late, none is lost):
- shaped = Σ A_i·target[k − d_i] with the configured shaper's amplitudes A_i and delays d_i
  (the continuous design's times, on the grid here, so the plugin's discretization keeps them),
  history before the first cycle filled with the first target (docs/plugin.md, data flow);
- bypass: the output fades to the target over bypass-fade-s (mix steps of T/fade_s), equals the
  target exactly while bypass-mix is 1, and returns the same way;
- status pins: shaper-duration-s is the configured shapers' duration (0.2 s and 0.04 s),
  tuning-state 1 (fixed) for joint 0 and 3 (auto, tracking) for joint 1 after the mode command,
  no process() errors, no sampler overrun; the event log has the command;
- a missing config= file makes loadrt fail with a message naming it; a period_ns that is not
  the thread's sets autoshaper.period-error and passes the target through, saying so.

adaptation: siggen's square wave (±1e5 counts, a step every 1.667 s) through the module, mode
auto and no initial shaper, into a flexible load built from HAL components (sum2, integ: a
5 Hz, ζ = 0.05 mass-spring, semi-implicit Euler) whose position, rounded to whole counts
(conv_float_s32 → conv_s32_float: the encoder), closes autoshaper.0.feedback. Checks that the
frequency and damping pins read the load's mode (the exact discrete-time poles of that
recurrence), that a new shaper was adopted, and that the peak residual vibration after a
step, ~100 % of the step at first, is ≤ 5 % by the last step (issue 13).
"""
import cmath
import fcntl
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile

MODULES_DIR = "/usr/lib/linuxcnc/modules"
PERIOD_NS = 1_000_000
T = PERIOD_NS * 1e-9
SAMPLES = 4000
AMPLITUDE = 1e6  # counts: halsampler prints %f, so 1e6 keeps 1e-12 of relative resolution
FADE_S = 0.05
RTAPI_UID = 65534  # rtapi_app refuses plain root; any non-zero uid (nobody)

# joint 0: ZVD with ζ = 0.05 and the damped half period 0.1 s (100 cycles); joint 1: ZV, ζ = 0,
# half period 0.04 s. Frequencies are the undamped ones the configuration takes.
ZETA0 = 0.05
F0_HZ = 5.0 / math.sqrt(1.0 - ZETA0 * ZETA0)
F1_HZ = 12.5


def fail(message):
    print(f"FAIL: {message}")
    sys.exit(1)


def zv_d_taps(frequency_hz, zeta, derivatives):
    """ZV (derivatives 0) or ZVD (1): amplitudes and delays in cycles of the closed form."""
    k = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    half_period_s = math.pi / (2 * math.pi * frequency_hz * math.sqrt(1.0 - zeta * zeta))
    n = derivatives + 1
    amplitudes = [math.comb(n, i) * k**i for i in range(n + 1)]
    total = sum(amplitudes)
    taps = []
    for i, a in enumerate(amplitudes):
        cycles = i * half_period_s / T
        if abs(cycles - round(cycles)) > 1e-9:
            fail(f"test setup: impulse {i} at {cycles} cycles is not on the grid")
        taps.append((round(cycles), a / total))
    return taps, n * half_period_s


def install_module(module_so):
    target = os.path.join(MODULES_DIR, "autoshaper.so")
    if not os.path.isdir(MODULES_DIR):
        fail(f"{MODULES_DIR} missing: LinuxCNC is not installed (scripts/install-deps linuxcnc)")
    try:
        with open(module_so, "rb") as a:
            new = a.read()
        if os.path.exists(target):
            with open(target, "rb") as b:
                if b.read() == new:
                    return target
        # A rename, so that an rtapi_app that has the old one mapped keeps it intact.
        tmp = target + f".tmp{os.getpid()}"
        with open(tmp, "wb") as out:
            out.write(new)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except OSError as e:
        fail(f"cannot install {module_so} as {target} ({e}); loadrt only loads from there: "
             "run as root (CI does)")
    return target


def run_halrun(work, hal_text, env, timeout_s=180):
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


def pins_of(output):
    """`show pin` lines: owner type dir value name [==> signal]."""
    pins = {}
    for line in output.splitlines():
        m = re.match(r"\s*\d+\s+(bit|float|s32|u32)\s+(IN|OUT|I/O)\s+(\S+)\s+(\S+)", line)
        if m:
            kind, value, name = m.group(1), m.group(3), m.group(4)
            if kind == "float":
                pins[name] = float(value)
            elif kind == "bit":
                pins[name] = value == "TRUE"
            else:
                pins[name] = int(value, 0)
    return pins


def prepare(plugin_so):
    """A work folder rtapi_app (running as RTAPI_UID) can use, the plugin in it, the env.

    rtapi_app reads the plugin and the configuration and writes the events and its socket
    (RTAPI_FIFO_PATH is the socket's path) there; the plugin is copied because the build tree
    may not be readable to that uid."""
    work = tempfile.mkdtemp(prefix="autoshaper-halrun-")
    os.chmod(work, 0o777)
    plugin = os.path.join(work, "libautoshaper_plugin.so")
    shutil.copyfile(plugin_so, plugin)
    os.chmod(plugin, 0o644)
    env = dict(os.environ, RTAPI_UID=str(RTAPI_UID), RTAPI_FIFO_PATH=os.path.join(work, "rtapi_fifo"))
    return work, plugin, env


def write_config(work, text):
    config = os.path.join(work, "shaper.json")
    with open(config, "w") as f:
        f.write(text)
    os.chmod(config, 0o644)
    return config


def read_samples(path, count):
    """halsampler -t lines: the sample number, then the values."""
    rows = []
    with open(path) as f:
        for line in f:
            rows.append(line.split())
    if len(rows) != count:
        fail(f"{len(rows)} samples, expected {count}")
    if [int(r[0]) for r in rows] != list(range(count)):
        fail("sample numbers are not 0..N-1: samples were lost")
    return rows


def shaping_test(plugin_so):
    taps0, duration0 = zv_d_taps(F0_HZ, ZETA0, 1)
    taps1, duration1 = zv_d_taps(F1_HZ, 0.0, 0)
    work, plugin, env = prepare(plugin_so)
    config = write_config(
        work, '{"axes": [\n'
        f'  {{"node_id": 1, "name": "x", "mode": "fixed", "initial_shaper": {{"type": "zvd", '
        f'"frequency_hz": {F0_HZ!r}, "damping_ratio": {ZETA0!r}}}}},\n'
        f'  {{"node_id": 2, "name": "y", "mode": "fixed", "initial_shaper": {{"type": "zv", '
        f'"frequency_hz": {F1_HZ!r}, "damping_ratio": 0}}}}]}}\n')
    events = os.path.join(work, "events.jsonl")
    samples = os.path.join(work, "samples.txt")
    helper = os.path.join(work, "commands.sh")
    with open(helper, "w") as f:
        f.write("sleep 1.0\nhalcmd sets bypass0 1\nsleep 1.0\nhalcmd sets bypass0 0\n"
                "halcmd setp autoshaper.1.mode 0\n")

    rc, out = run_halrun(work, f"""
loadrt threads name1=servo-thread period1={PERIOD_NS}
loadrt siggen
loadrt autoshaper plugin={plugin} config={config} events={events} period_ns={PERIOD_NS}
loadrt sampler depth={SAMPLES * 4} cfg=ffffbf
addf siggen.0.update servo-thread
addf autoshaper.update servo-thread
addf sampler.0 servo-thread
setp siggen.0.amplitude {AMPLITUDE}
setp siggen.0.frequency 2
setp autoshaper.bypass-fade-s {FADE_S}
net target0 siggen.0.square autoshaper.0.target sampler.0.pin.0
net shaped0 autoshaper.0.shaped sampler.0.pin.1
net target1 siggen.0.triangle autoshaper.1.target sampler.0.pin.2
net shaped1 autoshaper.1.shaped sampler.0.pin.3
net bypass0 autoshaper.0.bypass sampler.0.pin.4
net mix0 autoshaper.0.bypass-mix sampler.0.pin.5
start
loadusr /bin/sh {helper}
loadusr -w halsampler -t -n {SAMPLES} {samples}
loadusr -w sleep 0.2
show pin autoshaper
show pin sampler
""", env)
    if rc != 0:
        print(out)
        fail(f"halrun exited {rc} (work folder {work})")
    pins = pins_of(out)

    rows = [(int(v[0]), float(v[1]), float(v[2]), float(v[3]), float(v[4]), v[5] == "1",
             float(v[6])) for v in read_samples(samples, SAMPLES)]
    if pins.get("sampler.0.overruns", -1) != 0:
        fail(f"sampler.0.overruns = {pins.get('sampler.0.overruns')}")

    # halsampler prints floats with %f: 5e-7 of rounding on values up to 1e6 (1e-12 relative)
    tolerance = 1e-6
    failures = []

    def check(what, k, got, want):
        if abs(got - want) > tolerance and len(failures) < 10:
            failures.append(f"{what} cycle {k}: shaped {got!r}, expected {want!r}")
        return abs(got - want)

    def convolved(targets, taps, k):
        return sum(a * targets[max(k - d, 0)] for d, a in taps)

    # joint 1 (triangle, ZV): the convolution on every cycle.
    t1 = [r[3] for r in rows]
    err1 = max(check("joint 1", k, rows[k][4], convolved(t1, taps1, k)) for k in range(SAMPLES))

    # joint 0 (square, ZVD, bypass toggled): the convolution mixed with the target by the
    # sampled bypass-mix, and the mix a ramp of T/fade_s per cycle towards the bypass bit.
    t0 = [r[1] for r in rows]
    step = T / FADE_S
    err0 = 0.0
    mix_prev = 0.0
    bypass_cycles = fade_cycles = 0
    max_fade_share = 0.0  # the fade's own part of a cycle's step: |Δmix|·|target − shaped|
    for k, (_, target, got, _, _, bypass, mix) in enumerate(rows):
        s = convolved(t0, taps0, k)
        if mix >= 1.0:
            want = target
            bypass_cycles += 1
            if got != target and len(failures) < 10:
                failures.append(f"joint 0 cycle {k}: bypass-mix 1 but shaped {got!r} != target {target!r}")
        elif mix > 0.0:
            want = s + mix * (target - s)
            fade_cycles += 1
        else:
            want = s
        err0 = max(err0, check("joint 0", k, got, want))
        if k > 0:
            gap = abs(rows[k - 1][1] - convolved(t0, taps0, k - 1))
            max_fade_share = max(max_fade_share, abs(mix - mix_prev) * gap)
        dm = mix - mix_prev
        # the bit is sampled after the function ran: allow it to lead the mix by one cycle
        if not (abs(dm) < 1e-12 or abs(abs(dm) - step) < 1e-9 or mix in (0.0, 1.0)):
            failures.append(f"joint 0 cycle {k}: bypass-mix moved by {dm}, not ±{step}")
        mix_prev = mix
    on = [k for k, r in enumerate(rows) if r[6] >= 1.0]
    if not on:
        failures.append("bypass never reached 1 in the sampled cycles (the helper's toggle came late?)")
    elif on[-1] == SAMPLES - 1:
        failures.append("bypass did not return to 0 within the sampled cycles")
    fade_in = next((k for k, r in enumerate(rows) if r[6] > 0), None)

    # status pins, read after the run
    def pin_is(name, want, tol=1e-12):
        got = pins.get(name)
        if got is None or abs(got - want) > tol:
            failures.append(f"{name} = {got}, expected {want}")
    pin_is("autoshaper.0.shaper-duration-s", duration0)
    pin_is("autoshaper.1.shaper-duration-s", duration1)
    pin_is("autoshaper.0.tuning-state", 1, 0)  # fixed
    pin_is("autoshaper.1.tuning-state", 3, 0)  # auto, tracking (after the mode command)
    pin_is("autoshaper.0.process-errors", 0, 0)
    pin_is("autoshaper.1.process-errors", 0, 0)
    pin_is("autoshaper.period-error", 0, 0)
    with open(events) as f:
        log = f.read()
    if '"command":"set_mode"' not in log.replace(" ", "") or '"activated"' not in log:
        failures.append(f"events file lacks the activation or the set_mode command:\n{log[:2000]}")

    # A configuration that cannot be read: loadrt fails, saying which file.
    missing = os.path.join(work, "missing.json")
    rc2, out2 = run_halrun(work, f"loadrt autoshaper plugin={plugin} config={missing}\n", env, 60)
    if rc2 == 0 or f"config={missing}: cannot read" not in out2:
        failures.append(f"loadrt with a missing config: exit {rc2}, output:\n{out2}")

    # A servo thread whose period is not period_ns: no shaping, the pin says so.
    rc3, out3 = run_halrun(work, f"""
loadrt threads name1=servo-thread period1={PERIOD_NS}
loadrt autoshaper plugin={plugin} config={config} period_ns={PERIOD_NS // 2}
addf autoshaper.update servo-thread
setp autoshaper.0.target 5
start
loadusr -w sleep 0.3
show pin autoshaper
""", env, 60)
    pins3 = pins_of(out3)
    if (rc3 != 0 or pins3.get("autoshaper.period-error") is not True
            or pins3.get("autoshaper.0.shaped") != 5.0 or "load with period_ns=1000000" not in out3):
        failures.append(f"period_ns={PERIOD_NS // 2} in a {PERIOD_NS} ns thread: exit {rc3}, "
                        f"period-error {pins3.get('autoshaper.period-error')}, shaped "
                        f"{pins3.get('autoshaper.0.shaped')}, output:\n{out3[-2000:]}")

    print(f"joint 0 (ZVD {F0_HZ:.6f} Hz, zeta {ZETA0}, taps {taps0}): {SAMPLES} cycles, "
          f"max |shaped - expected| = {err0:.3g} (tolerance {tolerance:.3g}); "
          f"bypass fade from cycle {fade_in}, {fade_cycles} fading cycles, {bypass_cycles} cycles "
          f"with shaped == target exactly, largest step the fade added {max_fade_share:.6g} "
          f"(= T/fade_s x |target - shaped|, at most {step * 2 * AMPLITUDE:.6g})")
    print(f"joint 1 (ZV {F1_HZ} Hz, taps {taps1}): max |shaped - expected| = {err1:.3g}")
    print(f"status: shaper-duration-s {pins.get('autoshaper.0.shaper-duration-s')} / "
          f"{pins.get('autoshaper.1.shaper-duration-s')}, tuning-state "
          f"{pins.get('autoshaper.0.tuning-state')} / {pins.get('autoshaper.1.tuning-state')}")
    if failures:
        print("\n".join(failures))
        fail(f"{len(failures)} check(s) failed (work folder {work})")
    shutil.rmtree(work, ignore_errors=True)
    print("PASS")


def load_poles(f_hz, zeta):
    """Frequency and damping of the HAL load's recurrence, per cycle in this order:
    v' = v + T·(ω²(u − x) − 2ζω·v), x' = x + T·v' (sum2, sum2, integ, integ)."""
    w = 2 * math.pi * f_hz
    a, b = 1 - w * w * T * T, T * (1 - 2 * zeta * w * T)
    c, d = -w * w * T, 1 - 2 * zeta * w * T
    tr, det = a + d, a * d - b * c
    lam = (tr + cmath.sqrt(tr * tr - 4 * det)) / 2
    s = cmath.log(lam) / T
    return abs(s) / (2 * math.pi), -s.real / abs(s)


def adaptation_test(plugin_so):
    f_hz, zeta, amplitude, samples_n = 5.0, 0.05, 1e5, 16000
    want_f, want_zeta = load_poles(f_hz, zeta)
    w = 2 * math.pi * f_hz
    work, plugin, env = prepare(plugin_so)
    config = write_config(work, '{"axes": [{"node_id": 1, "name": "x", "mode": "auto"}]}\n')
    events = os.path.join(work, "events.jsonl")
    samples = os.path.join(work, "samples.txt")
    rc, out = run_halrun(work, f"""
loadrt threads name1=servo-thread period1={PERIOD_NS}
loadrt siggen
loadrt autoshaper plugin={plugin} config={config} events={events} period_ns={PERIOD_NS}
loadrt sum2 count=2
loadrt integ count=2
loadrt conv_float_s32
loadrt conv_s32_float
loadrt sampler depth={samples_n * 2} cfg=fff
addf siggen.0.update servo-thread
addf autoshaper.update servo-thread
addf sum2.0 servo-thread
addf sum2.1 servo-thread
addf integ.0 servo-thread
addf integ.1 servo-thread
addf conv-float-s32.0 servo-thread
addf conv-s32-float.0 servo-thread
addf sampler.0 servo-thread
setp siggen.0.amplitude {amplitude}
setp siggen.0.frequency 0.3
net target siggen.0.square autoshaper.0.target sampler.0.pin.0
net shaped autoshaper.0.shaped sum2.0.in0 sampler.0.pin.1
setp sum2.0.gain0 {w * w!r}
setp sum2.0.gain1 {-w * w!r}
net load-x integ.1.out sum2.0.in1 conv-float-s32.0.in
net spring sum2.0.out sum2.1.in0
net load-v integ.0.out sum2.1.in1 integ.1.in
setp sum2.1.gain1 {-2 * zeta * w!r}
net load-a sum2.1.out integ.0.in
net encoder conv-float-s32.0.out conv-s32-float.0.in
net feedback conv-s32-float.0.out autoshaper.0.feedback sampler.0.pin.2
start
loadusr -w halsampler -t -n {samples_n} {samples}
loadusr -w sleep 0.2
show pin autoshaper
""", env)
    if rc != 0:
        print(out)
        fail(f"halrun exited {rc} (work folder {work})")
    pins = pins_of(out)
    rows = [tuple(float(x) for x in v[1:]) for v in read_samples(samples, samples_n)]

    # Peak |feedback − target| after each step, from the shaped command's last change to the
    # next step, over the step.
    steps = [k for k in range(1, samples_n) if rows[k][0] != rows[k - 1][0]] + [samples_n]
    residuals = []
    for a, b in zip(steps, steps[1:]):
        last = max(k for k in range(a, b) if rows[k][1] != rows[k - 1][1])
        peak = max(abs(rows[k][2] - rows[a][0]) for k in range(last + 1, b))
        residuals.append(peak / abs(rows[a][0] - rows[a - 1][0]))
    failures = []
    f, f_std = pins.get("autoshaper.0.frequency-hz", 0), pins.get("autoshaper.0.frequency-std-hz", 0)
    z, z_std = pins.get("autoshaper.0.damping-ratio", 0), pins.get("autoshaper.0.damping-ratio-std", 0)
    if not abs(f - want_f) <= max(3 * f_std, 0.005 * want_f):
        failures.append(f"frequency-hz {f} ± {f_std}, the load's is {want_f}")
    if not abs(z - want_zeta) <= max(3 * z_std, 0.05 * want_zeta):
        failures.append(f"damping-ratio {z} ± {z_std}, the load's is {want_zeta}")
    if pins.get("autoshaper.0.shaper-id", 0) < 2 or pins.get("autoshaper.0.shaper-duration-s", 0) <= 0:
        failures.append(f"no new shaper in use: shaper-id {pins.get('autoshaper.0.shaper-id')}")
    if pins.get("autoshaper.0.tuning-state") not in (3, 5, 6):
        failures.append(f"tuning-state {pins.get('autoshaper.0.tuning-state')}, expected auto (3, 5, 6)")
    # One move per step of the target: the flat stretches of a step through a shaper are not
    # moves of their own (they were: 23 for 9 steps). The pins are read a little after the
    # last sample, so one more step may have been counted.
    edges = len(steps) - 1
    moves = pins.get("autoshaper.0.moves", -1)
    if not edges - 1 <= moves <= edges + 1:
        failures.append(f"moves {moves} for {edges} steps of the target")
    if len(residuals) < 6 or residuals[0] < 0.9 or residuals[-1] > 0.05:
        failures.append(f"residual vibration per step {residuals}: expected ~1 at first, <= 0.05 last")
    print(f"load: {want_f:.6f} Hz, zeta {want_zeta:.6f}; pins: frequency-hz {f} ± {f_std}, "
          f"damping-ratio {z} ± {z_std}, shaper-id {pins.get('autoshaper.0.shaper-id')}, "
          f"shaper-duration-s {pins.get('autoshaper.0.shaper-duration-s')}, tuning-state "
          f"{pins.get('autoshaper.0.tuning-state')}, moves {pins.get('autoshaper.0.moves')} "
          f"for {len(steps) - 1} steps")
    print("peak residual vibration per step (of the step): "
          + ", ".join(f"{100 * r:.2f} %" for r in residuals))
    if failures:
        print("\n".join(failures))
        fail(f"{len(failures)} check(s) failed (work folder {work})")
    shutil.rmtree(work, ignore_errors=True)
    print("PASS")


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("shaping", "adaptation"):
        print(__doc__)
        sys.exit(2)
    module_so, plugin_so = (os.path.abspath(a) for a in sys.argv[2:])
    for path in (module_so, plugin_so):
        if not os.path.isfile(path):
            fail(f"{path} does not exist")
    if shutil.which("halrun") is None:
        fail("halrun not found: LinuxCNC is not installed (scripts/install-deps linuxcnc)")
    # One HAL per machine: halrun sessions of two test runs (two build folders) must not meet.
    lock = open(os.path.join(tempfile.gettempdir(), "autoshaper-halrun.lock"), "w")
    fcntl.flock(lock, fcntl.LOCK_EX)
    install_module(module_so)
    if sys.argv[1] == "shaping":
        shaping_test(plugin_so)
    else:
        adaptation_test(plugin_so)


if __name__ == "__main__":
    main()
