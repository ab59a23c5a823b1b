"""The simulated drives in another process (python -m cdlr_canopen.cia402_sim) on the loopback bus.

The frames go over UDP on 127.0.0.1 (cdlr_canopen.loopback_bus), never off the machine: python-can's
udp_multicast would send them to a multicast group on the network interface.
"""
import os
import socket
import subprocess
import sys
import time
from types import SimpleNamespace

import can
import numpy as np
import pytest

from cdlr_canopen.loopback_bus import LoopbackBus, decode_frame, encode_frame, free_ports
from cdlr_canopen.master import LENIENT_TIMING, CanopenBackend

pytestmark = pytest.mark.timeout(90)


def test_frames_cross_the_loopback_bus_unchanged():
    a_port, b_port = free_ports(2)
    a, b = LoopbackBus(a_port, b_port), LoopbackBus(b_port, a_port)
    try:
        sent = [can.Message(arbitration_id=0x181, data=[1, 2, 3], is_extended_id=False),
                can.Message(arbitration_id=0x1ABCDE, data=list(range(8)), is_extended_id=True),
                can.Message(arbitration_id=0x701, is_remote_frame=True, dlc=1, is_extended_id=False)]
        for m in sent:
            a.send(m)
        got = [b.recv(2.0) for _ in sent]
        for s, g in zip(sent, got):
            assert g is not None and g.arbitration_id == s.arbitration_id and g.is_extended_id == s.is_extended_id
            assert g.is_remote_frame == s.is_remote_frame and g.dlc == s.dlc and bytes(g.data) == bytes(s.data)
        assert a.recv(0.05) is None                  # no loop-back of its own frames
    finally:
        a.shutdown()
        b.shutdown()
    m = decode_frame(encode_frame(can.Message(arbitration_id=5, data=b'\x09', timestamp=1.5)))
    assert (m.arbitration_id, bytes(m.data), m.timestamp) == (5, b'\x09', 1.5)


def test_datagrams_from_elsewhere_never_reach_the_bus():
    """A stray datagram on the bus's port (a DDS discovery announcement once) is dropped by the kernel; one
    from the peer's port that is not a frame is counted and dropped; the frames after it still arrive."""
    a_port, b_port, stray_port = free_ports(3)
    a, b = LoopbackBus(a_port, b_port), LoopbackBus(b_port, a_port)
    stray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        stray.bind(('127.0.0.1', stray_port))
        stray.sendto(b'RTPS' + bytes(60), ('127.0.0.1', b_port))
        a._sock.send(b'short')
        a.send(can.Message(arbitration_id=0x181, data=[7], is_extended_id=False))
        got = [b.recv(1.0) for _ in range(2)]
        frames = [g for g in got if g is not None]
        assert [(f.arbitration_id, bytes(f.data)) for f in frames] == [(0x181, b'\x07')]
        assert b.foreign_datagrams == 1
    finally:
        stray.close()
        a.shutdown()
        b.shutdown()


def test_a_master_drives_the_simulated_drives_in_another_process():
    sim_port, master_port = free_ports(2)
    sim = subprocess.Popen([sys.executable, '-m', 'cdlr_canopen.cia402_sim', '--interface', 'loopback',
                            '--port', str(sim_port), '--peer-port', str(master_port), '--duration', '60'],
                           stdout=subprocess.PIPE, text=True, env={**os.environ, 'PYTHONUNBUFFERED': '1'})
    master = None
    try:
        assert 'cia402_sim: drives' in sim.stdout.readline()
        master = CanopenBackend(LoopbackBus(master_port, sim_port), timing=LENIENT_TIMING)
        master.start()
        hold = np.array([2.74, 2.86, 2.92, 2.75])
        assert master.release(hold), master.faults()
        started = time.monotonic()
        for _ in range(100):
            master.step(SimpleNamespace(torque=hold, velocity=None))
        assert master.faults() == [] and len(master.latencies) == 100
        assert master.read().tensions is not None and time.monotonic() - started < 30
    finally:
        if master is not None:
            master.close()
        sim.terminate()
        sim.wait(10)
