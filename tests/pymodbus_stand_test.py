#!/usr/bin/env python3
"""fogcal-sim's stand driven by an independent Modbus implementation (pymodbus, pinned 3.8.6).

Reads the magic and version, homes, commands a move, sees it in position, and gets ILLEGAL DATA
VALUE for a bad target. Usage: pymodbus_stand_test.py PATH/TO/fogcal-sim
"""
import json
import struct
import subprocess
import sys
import time

from pymodbus.client import ModbusTcpClient

UNIT = 1
BASE = 100 + 100 * 1  # inclination axis block
IN_POSITION, HOMED = 1 << 2, 1 << 3


def f32_words(value):  # ABCD: big-endian IEEE-754, high word first
    hi, lo = struct.unpack(">HH", struct.pack(">f", value))
    return [hi, lo]


def words_f32(words):
    return struct.unpack(">f", struct.pack(">HH", *words))[0]


def command(client, seq, mode, control, target=0.0):
    regs = f32_words(target) + [0, 0, 0, 0, 0, 0] + [mode, control, seq]
    return client.write_registers(BASE, regs, slave=UNIT)


def wait_status(client, bit, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rr = client.read_holding_registers(BASE + 12, count=1, slave=UNIT)
        if not rr.isError() and rr.registers[0] & bit:
            return True
        time.sleep(0.005)
    return False


def main():
    sim = subprocess.Popen([sys.argv[1], "--time-scale", "100", "--noise", "none"],
                           stdout=subprocess.PIPE, text=True)
    try:
        endpoints = json.loads(sim.stdout.readline())
        host, port = endpoints["modbus_tcp"].rsplit(":", 1)
        client = ModbusTcpClient(host, port=int(port), timeout=2)
        assert client.connect(), "cannot connect"
        rr = client.read_holding_registers(0, count=3, slave=UNIT)
        assert not rr.isError(), rr
        assert rr.registers == [0xF0CA, 1, 3], rr.registers
        assert not command(client, 1, 3, 0b11).isError()  # home: ENABLE|EXECUTE
        assert wait_status(client, HOMED), "not homed"
        assert not command(client, 2, 1, 0b11, 33.5).isError()
        assert client.read_holding_registers(BASE + 11, count=1, slave=UNIT).registers[0] == 2
        assert wait_status(client, IN_POSITION), "not in position"
        pos = words_f32(client.read_holding_registers(BASE + 14, count=2, slave=UNIT).registers)
        assert abs(pos - 33.5) < 30 / 3600, pos
        bad = command(client, 3, 1, 0b11, 720.0)
        assert bad.isError() and bad.exception_code == 3, bad  # ILLEGAL DATA VALUE
        bad = command(client, 3, 1, 0b11, float("nan"))
        assert bad.isError() and bad.exception_code == 3, bad
        assert client.read_holding_registers(BASE + 11, count=1, slave=UNIT).registers[0] == 2
        client.close()
        print("pymodbus %s: magic, version, home, move, in position, ILLEGAL DATA VALUE: ok"
              % __import__("pymodbus").__version__)
    finally:
        sim.terminate()
        try:
            sim.wait(timeout=5)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
