#!/usr/bin/env python3
"""What the autoshaper HAL function costs per joint per cycle, beside a bare passthrough.

    hal_bench.py BUILD_DIR [--cycles N] [--joints 1,3,6]

Needs root (it installs BUILD_DIR/linuxcnc/autoshaper.so into /usr/lib/linuxcnc/modules, the
only place `loadrt` looks, as the linuxcnc tests do) and LinuxCNC (scripts/install-deps
linuxcnc).

For each joint count J, one halrun with a 1 ms thread runs, side by side in the same thread:
- `autoshaper.update` with J joints, each in mode auto with a ZVD shaper (20 Hz, ζ 0.05: three
  impulses, 50 cycles of history), siggen's square wave (±1e5 counts, 2 Hz) into every target
  and each joint's shaped output closing its feedback (a fresh measurement every cycle, which
  the plugin hands to its identification worker);
- J instances of LinuxCNC's sum2 (out = in0 + in1, the same target in): the bare passthrough,
  one trivial HAL function per joint.
Each HAL function's `.time` pin is what the thread measured around its call, in CPU clocks
(rtapi_get_clocks, the TSC in uspace); sampler/halsampler record them every cycle. Printed:
medians and p99 over the cycles in ns (the TSC rate from bench_tsc_hz), and the figure the
issue asks for, (median of autoshaper.update − sum of the sum2 medians) / J.

Without an RT kernel the thread is not realtime: a cycle preempted inside a function shows up
in the tail (p99), not in the median; quote medians.
"""
import argparse
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tests", "linuxcnc"))
import halrun_test as hal  # noqa: E402  (install_module, prepare, run_halrun, read_samples)

PERIOD_NS = 1_000_000


def percentile(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def run(plugin_so, joints, cycles):
    work, plugin, env = hal.prepare(plugin_so)
    axes = ",\n".join(
        f'  {{"node_id": {n + 1}, "name": "j{n}", "mode": "auto", "initial_shaper": '
        '{"type": "zvd", "frequency_hz": 20, "damping_ratio": 0.05}}' for n in range(joints))
    config = hal.write_config(work, '{"axes": [\n' + axes + "]}\n")
    samples = os.path.join(work, "samples.txt")
    lines = [
        f"loadrt threads name1=servo-thread period1={PERIOD_NS}",
        "loadrt siggen",
        f"loadrt autoshaper plugin={plugin} config={config} period_ns={PERIOD_NS}",
        f"loadrt sum2 count={joints}",
        f"loadrt sampler depth={cycles + 1000} cfg={'s' * (joints + 1)}ff",
        "addf siggen.0.update servo-thread",
        "addf autoshaper.update servo-thread",
    ]
    lines += [f"addf sum2.{n} servo-thread" for n in range(joints)]
    lines += ["addf sampler.0 servo-thread",
              "setp siggen.0.amplitude 100000",
              "setp siggen.0.frequency 2",
              "net target siggen.0.square " +
              " ".join(f"autoshaper.{n}.target sum2.{n}.in0" for n in range(joints))]
    lines += [f"net shaped{n} autoshaper.{n}.shaped autoshaper.{n}.feedback" for n in range(joints)]
    lines += ["net t-update autoshaper.update.time sampler.0.pin.0"]
    lines += [f"net t-pass{n} sum2.{n}.time sampler.0.pin.{n + 1}" for n in range(joints)]
    lines += [f"net target0 sum2.0.out sampler.0.pin.{joints + 1}",
              f"net shaped0 sampler.0.pin.{joints + 2}"]
    # The first second: the plugin's worker starts, the first moves; then the record.
    lines += ["setp sampler.0.enable 0", "start", "loadusr -w sleep 1", "setp sampler.0.enable 1",
              f"loadusr -w halsampler -t -n {cycles} {samples}", "show pin sampler"]
    rc, out = hal.run_halrun(work, "\n".join(lines) + "\n", env, timeout_s=60 + cycles // 500)
    if rc != 0:
        print(out)
        hal.fail(f"halrun exited {rc} (work folder {work})")
    if hal.pins_of(out).get("sampler.0.overruns", -1) != 0:
        hal.fail("sampler overruns: cycles were not recorded")
    rows = hal.read_samples(samples, cycles)
    update = [int(r[1]) for r in rows]
    passes = [[int(r[2 + n]) for r in rows] for n in range(joints)]
    # What was timed shaped: joint 0's output lags the square wave's steps (a 25 ms ZVD).
    lagging = sum(1 for r in rows if abs(float(r[2 + joints]) - float(r[3 + joints])) > 1.0)
    if lagging < cycles // 50:
        hal.fail(f"joint 0's shaped output differs from its target in {lagging} of {cycles} "
                 "cycles: the module did not shape, so its time says nothing")
    return update, passes


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("build_dir")
    parser.add_argument("--cycles", type=int, default=10000, help="cycles recorded (default 10000)")
    parser.add_argument("--joints", default="1,3,6", help="joint counts (default 1,3,6)")
    args = parser.parse_args()
    build = os.path.abspath(args.build_dir)
    module = os.path.join(build, "linuxcnc", "autoshaper.so")
    plugin = os.path.join(build, "plugin", "libautoshaper_plugin.so")
    tsc = os.path.join(build, "bench", "bench_tsc_hz")
    for path in (module, plugin, tsc):
        if not os.path.exists(path):
            hal.fail(f"{path} missing: build the targets autoshaper_hal, autoshaper_plugin and "
                     "bench_tsc_hz first")
    hal.install_module(module)
    hz = float(subprocess.run([tsc], check=True, stdout=subprocess.PIPE, text=True).stdout)
    ns = 1e9 / hz
    print(f"TSC {hz / 1e6:.1f} MHz; {args.cycles} cycles of 1 ms per joint count")
    print("| joints | autoshaper.update median / p99 | passthrough (sum2 × J) median / p99 |"
          " added per joint (medians) |")
    print("|---|---|---|---|")
    for joints in (int(j) for j in args.joints.split(",")):
        update, passes = run(plugin, joints, args.cycles)
        total = [sum(p[k] for p in passes) for k in range(args.cycles)]
        u50, u99 = statistics.median(update) * ns, percentile(update, 0.99) * ns
        p50, p99 = statistics.median(total) * ns, percentile(total, 0.99) * ns
        print(f"| {joints} | {u50:.0f} / {u99:.0f} ns | {p50:.0f} / {p99:.0f} ns |"
              f" {(u50 - p50) / joints:.0f} ns |", flush=True)


if __name__ == "__main__":
    main()
