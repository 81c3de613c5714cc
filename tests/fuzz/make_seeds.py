#!/usr/bin/env python3
"""Writes the seed corpora of fuzz_canopen, fuzz_cia402 and fuzz_identify (tests/fuzz/corpus/).

The byte layouts follow the targets' readers (FuzzInput: little-endian, front to back). Seeds
are small and meaningful: real CANopen frames, a bring-up with moves, decays that identify.
    tests/fuzz/make_seeds.py            (rewrites the three corpus folders' generated seeds)
"""
import os
import random
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def u8(v): return struct.pack("<B", v & 0xFF)
def u16(v): return struct.pack("<H", v & 0xFFFF)
def u32(v): return struct.pack("<I", v & 0xFFFFFFFF)


def write(target, name, data):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# ---- fuzz_canopen: records of frame + codec parameters -------------------------------------
BASES = [0x000, 0x080, 0x180, 0x200, 0x280, 0x300, 0x580, 0x600, 0x700]


def frame(base, node, payload, flags=0, fd_len=None):
    sel = BASES.index(base)
    length = len(payload) if fd_len is None else fd_len
    data = bytes(payload) + bytes(max(8, length) - len(payload))
    return u8(flags) + u8(sel) + u8(node) + u8(length) + data


def record(fr, pdo_entries=((0x6041, 0, 16), (0x6064, 0, 32)), pdo_cob=0x183):
    bits_sel = {8: 0, 16: 1, 32: 2}
    out = fr
    out += u16(0x080) + u16(0x2310) + u8(3)                       # sync id, EMCY code, SDO node
    out += u8(2) + u16(0x6061) + u8(0) + u32(0x08) + u8(0)        # SDO round trip
    out += u8(0) + u16(pdo_cob) + u8(len(pdo_entries)) + u8(0)    # PDO config
    entries = list(pdo_entries) + [(0, 0, 8)] * (8 - len(pdo_entries))
    for index, sub, bits in entries:
        out += u16(index) + u8(sub) + u8(bits_sel[bits])
    out += b"".join(u32(0x1234567 * (k + 1)) for k in range(len(pdo_entries)))
    out += u32(0x80000001) + u8(9) + u8(13)                       # sign_extend, DLC, FD length
    return out


def canopen_seeds():
    write("canopen", "nmt_start_node3", record(frame(0x000, 0, [0x01, 3])))
    write("canopen", "sync_and_counter",
          record(frame(0x080, 0, [])) + record(frame(0x080, 0, [7])))
    write("canopen", "emcy_overcurrent_node3",
          record(frame(0x080, 3, [0x10, 0x23, 0x03, 0, 0, 0, 0, 0])))
    write("canopen", "heartbeat_boot_and_operational",
          record(frame(0x700, 3, [0x00])) + record(frame(0x700, 3, [0x85])))
    write("canopen", "sdo_upload_reply_and_abort",
          record(frame(0x580, 3, [0x4F, 0x61, 0x60, 0, 8, 0, 0, 0])) +
          record(frame(0x580, 3, [0x80, 0x60, 0x60, 0, 0x30, 0, 0x09, 0x06])))
    write("canopen", "sdo_download_request",
          record(frame(0x600, 3, [0x2F, 0x60, 0x60, 0, 8, 0, 0, 0])) +
          record(frame(0x600, 3, [0x2B, 0x17, 0x10, 0, 100, 0, 0, 0])))
    write("canopen", "tpdo1_and_wrong_length",
          record(frame(0x180, 3, [0x37, 0x16, 0x10, 0x27, 0, 0])) +
          record(frame(0x180, 3, [0x37, 0x16, 0x10, 0x27, 0])))
    write("canopen", "rpdo1_node5",
          record(frame(0x200, 5, [0x0F, 0, 0xE8, 0x03, 0, 0]),
                 ((0x6040, 0, 16), (0x607A, 0, 32)), 0x205))
    write("canopen", "fd_extended_error_rtr",
          record(frame(0x180, 3, list(range(12)), flags=0x04 | 0x10, fd_len=12)) +
          record(frame(0x080, 3, [0] * 8, flags=0x01)) +
          record(frame(0x700, 3, [0x05], flags=0x08)) +
          record(frame(0x580, 3, [], flags=0x02)))


# ---- fuzz_cia402: master + drives program, or a lone SDO client -----------------------------
def cycles(n, late=False):
    return b"".join(u8(0) + (u8(0xF0) + u16(5000) if late else u8(0)) for _ in range(n))


def master_header(nodes, capacity=16, reset=True):
    out = u8(1)                                   # master
    out += u8(1 if reset else 0) + u8(3) + u8(capacity - 1) + u8(2) + u8(49)
    out += u8(len(nodes) - 1)
    for n in nodes:
        out += u8(n - 1) + u8(0)                  # node, heartbeat 100 ms
    for n in nodes:
        out += u8(1) + u8(1) + u8(0) + u32(1000 * n)   # drive: heartbeat, confirms mode, position
    return out


def set_target(axis, value):
    return u8(7) + u8(axis) + u32(value)


def cia402_seeds():
    moves = b"".join(set_target(0, 1000 + 10 * k) + cycles(1) for k in range(100))
    write("cia402", "one_axis_bring_up_and_moves", master_header([3]) + cycles(40) + moves)
    emcy = u8(5) + u8(0) + u8(0) + u8(1) + u8(8) + bytes([0x10, 0x23, 3, 0, 0, 0, 0, 0]) + u8(1) + u8(1)
    write("cia402", "two_axes_emcy_and_recover",
          master_header([1, 2]) + cycles(40) + emcy + cycles(3) + u8(10) + u8(7) +
          u8(8) + u8(0) + u8(2) + cycles(20))
    silent = u8(15) + u8(0) + u8(0)
    write("cia402", "heartbeat_lost", master_header([4], reset=False) + cycles(40) + silent +
          cycles(5, late=True) + u8(10) + u8(7))
    bad_tpdo = u8(5) + u8(0) + u8(0) + u8(2) + u8(3) + bytes([0x37, 0x16, 0x10, 0, 0, 0, 0, 0]) + u8(1) + u8(1)
    write("cia402", "wrong_length_tpdo_and_bus_off",
          master_header([7], capacity=2) + cycles(40) + bad_tpdo * 4 + u8(9) + u8(1) + cycles(5))
    sdo = u8(0) + u8(2) + u8(9) + u8(1)                        # SDO client, node 3, 10 ms, 1 retry
    sdo += u8(0) + u16(0x6061) + u8(0)                          # read 0x6061
    sdo += u8(2) + u8(0) + u8(6) + u8(8) + bytes([0x4F, 0x61, 0x60, 0, 8, 0, 0, 0])
    sdo += u8(1) + u16(0x6060) + u8(0) + u32(8) + u8(0)         # write 0x6060 = 8
    sdo += u8(3) + u16(2000) + u8(3) + u16(2000)                 # timeouts
    sdo += u8(4) + u8(1) + u16(0x1017) + u8(0) + u32(100) + u8(1)
    sdo += u8(2) + u8(0) + u8(6) + u8(8) + bytes([0x80, 0x17, 0x10, 0, 0x30, 0, 0x09, 0x06])
    write("cia402", "sdo_client_read_write_abort", sdo)


# ---- fuzz_identify: a window, a recording, a tracker -----------------------------------------
def oscillation(freq_hz, zeta, noise=10, period_exp=10, quantum=None):
    out = u16(int((freq_hz - 0.5) / 100.0 * 65535)) + u8(int(zeta / 0.6 * 255))
    out += u8(99) + u8(20)                        # amplitude 100
    out += u8(40) + u8(noise) + u8(period_exp)
    out += u8(1) + u8(quantum) if quantum is not None else u8(0)
    return out


def noise_bytes(n, seed):
    rng = random.Random(seed)
    return bytes(rng.randrange(256) for _ in range(n))


def identify_seeds():
    def window(n, freq, zeta, corruptions=b"\x00", **kw):
        return (u8(0) + u8(0) + u8(0) + u8(0) + u16(n) + u8(0) + oscillation(freq, zeta, **kw) +
                u16(10) + noise_bytes(n, n) + corruptions)
    write("identify", "window_7hz_zeta003", window(2000, 7.3, 0.03))
    write("identify", "window_20hz_quantized", window(1500, 20.4, 0.01, quantum=200))
    write("identify", "window_nan_value", window(1000, 5.0, 0.05, corruptions=u8(1) + u16(300) + u8(0)))
    write("identify", "window_time_back", window(1000, 5.0, 0.05, corruptions=u8(1) + u16(300) + u8(7)))
    write("identify", "window_undamped_noiseless", window(500, 5.0, 0.0, noise=0))
    raw = b"".join(struct.pack("<dd", 0.001 * k, float("nan") if k == 7 else 1.0) for k in range(64))
    write("identify", "window_raw_doubles", u8(0) + u8(0) + u8(0) + u8(0) + u16(64) + u8(1) +
          struct.pack("<dd", 0.0, 0.0) + raw)
    moves = u8(1) + u8(0) + u8(0) + u8(0) + u8(0) + oscillation(6.0, 0.04) + u8(2) + u16(900)
    moves += b"".join(u16(1000 * (k + 1)) + noise_bytes(916, k) for k in range(3)) + u8(0) + u8(0)
    write("identify", "recording_three_moves", moves)
    write("identify", "recording_raw", u8(1) + u8(0) + u8(0) + u8(0) + u8(1) + u16(8) +
          b"".join(struct.pack("<dddd", k, k, k, float("inf")) for k in range(8)))
    est = u16(30) + u8(20) + u16(3000) + u8(0) + u16(300) + u8(0) + u16(500) + u16(7) + u8(200) + u8(1) + u8(200)
    write("identify", "tracker_two_modes", u8(2) + u8(2) + u8(9) +
          b"".join(u8(2) + est + est.replace(u8(20), u8(22), 1) for _ in range(6)) + u8(0) * 3)


if __name__ == "__main__":
    canopen_seeds()
    cia402_seeds()
    identify_seeds()
