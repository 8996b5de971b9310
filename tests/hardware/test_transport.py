"""The CAN transport on the virtual bus: standard ids only, bounded reads, counted frames, a
shutdown that never raises, and python-can imported only when a bus is opened."""

from __future__ import annotations

import subprocess
import sys
import time

import can
import pytest

from ama_pin.core.errors import RunFailed
from ama_pin.hardware.transport import MAX_STANDARD_ID, CanTransport


@pytest.fixture
def pair(motors_file):
    """An open transport and a listener on the same fresh virtual channel."""
    _, channel = motors_file()
    transport = CanTransport("virtual", channel, 1_000_000, send_timeout_s=0.01)
    transport.open()
    listener = can.Bus(interface="virtual", channel=channel)
    yield transport, listener
    transport.shutdown()
    listener.shutdown()


def test_frames_are_standard_11_bit(pair):
    """A frame goes out with is_extended_id False; an id above 0x7FF is refused, nothing sent."""
    transport, listener = pair
    transport.send(0x7FF, bytes(8))
    msg = listener.recv(timeout=0.5)
    assert msg.arbitration_id == MAX_STANDARD_ID and not msg.is_extended_id
    with pytest.raises(ValueError, match="11-bit"):
        transport.send(0x800, bytes(8))
    assert listener.recv(timeout=0.02) is None and transport.frames_sent == 1


def test_recv_is_bounded_and_counted(pair):
    """recv returns None after its timeout (a negative one polls); received frames are counted."""
    transport, listener = pair
    t0 = time.perf_counter()
    assert transport.recv(0.02) is None
    assert time.perf_counter() - t0 >= 0.02 - 1e-3  # it waited (a monotonic lower bound)
    assert transport.recv(-1.0) is None
    listener.send(can.Message(arbitration_id=0x11, data=bytes(8), is_extended_id=False))
    assert transport.recv(0.5).arbitration_id == 0x11 and transport.frames_received == 1


def test_shutdown_is_idempotent(pair):
    """shutdown closes the bus once; a second call does nothing."""
    transport, _ = pair
    assert transport.is_open
    transport.shutdown()
    transport.shutdown()
    assert not transport.is_open


def test_open_failure_is_run_failed():
    """An interface python-can does not know: RunFailed naming the bus and the set-up command."""
    transport = CanTransport("no-such-interface", "can9", 1_000_000, send_timeout_s=0.01)
    with pytest.raises(RunFailed, match=r"cannot open CAN bus no-such-interface:can9 .*ip link"):
        transport.open()
    assert not transport.is_open


def test_hardware_imports_without_python_can():
    """Importing the package and every module of ama_pin.hardware does not import python-can."""
    import ama_pin.hardware as hw

    code = ("import sys, importlib, ama_pin.hardware as hw\n"
            "for name in hw.__all__: importlib.import_module(f'ama_pin.hardware.{name}')\n"
            "print('can' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False" and len(hw.__all__) >= 10


def test_udp_multicast_bus_never_leaves_this_host():
    """A udp_multicast transport sends with an IPv4 multicast time to live of 0: the kernel
    loops such frames back to this host's sockets and never puts them on a network interface
    (python-can's default of 1 would send every frame onto the local network)."""
    import socket

    pytest.importorskip("msgpack")
    t = CanTransport("udp_multicast", "239.74.163.7", 1_000_000, 0.01)
    t.open()
    try:
        sock = t._bus._multicast._socket  # python-can's socket: the option as the kernel has it
        ttl = sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL)
        assert ttl == 0
    finally:
        t.shutdown()
