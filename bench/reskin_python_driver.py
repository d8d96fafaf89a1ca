#!/usr/bin/env python3
"""Peer for bench_sensor_parse: the ReSkin Python driver's packet algorithm.

Written from the firmware's description (SENSOR.md): read 82-byte chunks;
a chunk that does not end in CR LF is followed by a read up to the next
CR LF, and the next chunk is tried; a chunk that does is unpacked as 20
little-endian float32 and its temperatures (indices 0, 4, 8, 12, 16)
dropped, leaving the 15 fluxes. The port is a byte buffer with pyserial's
read(n) and read_until() semantics, so only the parsing is timed. (The
driver's "flush when more than 4,000 bytes wait" rule only discards data
and costs no parse time; it is left out.)

  reskin_python_driver.py BYTES_FILE [REPEAT]
prints "packets N" and, on the last line, the median seconds of one pass.
Run with Debian's /usr/bin/python3.
"""
import statistics
import struct
import sys
import time

PACKET = 82
UNPACK = struct.Struct("<20f").unpack_from
KEEP = [i for i in range(20) if i % 4 != 0]  # drop the temperatures


class BufferPort:
    """pyserial's read(n) / read_until(b"\\r\\n") over a bytes object."""

    def __init__(self, data):
        self.data = data
        self.pos = 0

    def read(self, n):
        chunk = self.data[self.pos:self.pos + n]
        self.pos += len(chunk)
        return chunk

    def read_until(self, expected=b"\r\n"):
        end = self.data.find(expected, self.pos)
        end = len(self.data) if end < 0 else end + len(expected)
        chunk = self.data[self.pos:end]
        self.pos = end
        return chunk


def parse(data):
    port = BufferPort(data)
    readings = []
    while True:
        chunk = port.read(PACKET)
        if len(chunk) < PACKET:
            break
        if chunk[-2:] != b"\r\n":
            port.read_until(b"\r\n")  # resynchronise on the next CR LF
            continue
        values = UNPACK(chunk)
        readings.append([values[i] for i in KEEP])
    return readings


def main():
    path, repeat = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 5
    with open(path, "rb") as f:
        data = f.read()
    n = len(parse(data))  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        parse(data)
        times.append(time.perf_counter() - t0)
    print("packets", n)
    print(statistics.median(times))


if __name__ == "__main__":
    main()
