"""A CAN bus between two processes on this machine: CAN frames in UDP datagrams on 127.0.0.1.

python-can's `virtual` bus is one process only, and its `udp_multicast` bus sends to a multicast group
on the machine's network interface (here: not loopback, which has no MULTICAST flag), so frames would
leave the machine. This bus stays on loopback: each side binds its own port and sends to its peer's,
as two CAN nodes on one cable would see each other (no loop-back of its own frames). The socket is
connected to the peer, so the kernel drops every datagram from elsewhere: a port in the kernel's
ephemeral range can be one that Fast DDS's discovery announces itself to (the loopback profile's
initial peers, 7400 + 250 domain + 10 + 2 id), and a stray announcement once stopped the bus.
A datagram that is not one frame is counted (`foreign_datagrams`) and dropped.
"""
from __future__ import annotations

import select
import socket
import struct
import time

import can

HOST = '127.0.0.1'
_FRAME = struct.Struct('<dIBBB8s')      # timestamp, arbitration id, flags, dlc, pad, data
_EXTENDED, _REMOTE, _ERROR = 1, 2, 4


def encode_frame(msg: can.Message) -> bytes:
    flags = (_EXTENDED if msg.is_extended_id else 0) | (_REMOTE if msg.is_remote_frame else 0) \
        | (_ERROR if msg.is_error_frame else 0)
    return _FRAME.pack(msg.timestamp or time.time(), msg.arbitration_id, flags, msg.dlc, 0,
                       bytes(msg.data).ljust(8, b'\x00'))


def decode_frame(data: bytes) -> can.Message:
    timestamp, arbitration_id, flags, dlc, _, payload = _FRAME.unpack(data)
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, is_extended_id=bool(flags & _EXTENDED),
                       is_remote_frame=bool(flags & _REMOTE), is_error_frame=bool(flags & _ERROR), dlc=dlc,
                       data=payload[:dlc] if not flags & _REMOTE else None)


def free_ports(n: int) -> list[int]:
    """n UDP ports on 127.0.0.1 that were free a moment ago (for --port / --peer-port)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind((HOST, 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


class LoopbackBus(can.BusABC):
    """One end of a two-node bus on loopback UDP: receives on `port`, sends to `peer_port`."""

    def __init__(self, port: int, peer_port: int, **kwargs):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((HOST, port))
        self._peer = (HOST, peer_port)
        self._sock.connect(self._peer)       # receive from the peer only
        self.foreign_datagrams = 0
        self.channel_info = f'loopback udp {HOST}:{port} -> {peer_port}'
        super().__init__(channel=f'{port}->{peer_port}', **kwargs)

    def send(self, msg: can.Message, timeout=None) -> None:
        try:
            self._sock.send(encode_frame(msg))
        except ConnectionRefusedError:       # the peer is not listening (yet): a frame on an empty bus
            pass
        except OSError as exc:
            raise can.CanOperationError(f'loopback bus: {exc}') from exc

    def _recv_internal(self, timeout):
        ready, _, _ = select.select([self._sock], [], [], timeout)
        if not ready:
            return None, False
        try:
            data = self._sock.recv(64)
        except ConnectionRefusedError:       # an earlier frame found the peer not listening (yet)
            return None, False
        if len(data) != _FRAME.size:
            self.foreign_datagrams += 1
            return None, False
        return decode_frame(data), False

    def shutdown(self) -> None:
        super().shutdown()
        self._sock.close()
