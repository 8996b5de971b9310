"""The loop's feed to the live viewer: records round-trip, a full pipe drops instead of
blocking, the reader sees the writer's end."""

import os
import signal

import numpy as np

from ama_pin.core.protocols import Measurement
from ama_pin.viz.live_feed import RECORD_BYTES, FeedReader, FeedWriter


def _meas(k, wrist=True):
    q = np.array([0.1, 0.2, 0.3]) + k
    truth = {"q_rad": q, "wrist_m": q * 2} if wrist else {}
    return Measurement(0.01 * k, q + 1e-3, q, np.zeros(3), truth)


def test_records_round_trip_in_order():
    """Step records come out as written (true angles, wrist, torque); hardware (no truth) gives
    the measured angles and a NaN wrist; the end record and the end of file are seen."""
    r, w = os.pipe()
    writer, reader = FeedWriter(w), FeedReader(r)
    for k in range(5):
        writer(k, _meas(k), np.array([k, -k, 0.5]))
    writer(5, _meas(5, wrist=False), np.zeros(3))
    writer.end(6, completed=False)
    writer.close()
    rec = reader.read()
    assert rec.k.tolist() == list(range(6))
    np.testing.assert_array_equal(rec.t_s, 0.01 * np.arange(6))
    np.testing.assert_array_equal(rec.q_rad[:5], [_meas(k).truth["q_rad"] for k in range(5)])
    np.testing.assert_array_equal(rec.q_rad[5], _meas(5).q_rad)
    np.testing.assert_array_equal(rec.wrist_m[2], _meas(2).truth["wrist_m"])
    assert np.all(np.isnan(rec.wrist_m[5]))
    np.testing.assert_array_equal(rec.tau_sent_nm[3], [3, -3, 0.5])
    assert reader.end == (6, False) and reader.closed
    os.close(r)


def test_a_full_pipe_drops_records_and_never_blocks():
    """With nobody reading, the writer fills the pipe, then drops and counts every further
    record (an alarm would end a blocked write); the reader later gets whole records only."""
    r, w = os.pipe()
    writer = FeedWriter(w)
    previous = signal.signal(signal.SIGALRM, signal.default_int_handler)
    signal.alarm(10)
    try:
        n = 5000  # > 64 KiB / 96 B
        for k in range(n):
            writer(k, _meas(k), np.zeros(3))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert writer.dropped > 0 and writer.sent + writer.dropped == n
    rec = FeedReader(r).read()
    assert rec.k.tolist() == list(range(writer.sent))  # the first ones, none cut in half
    assert writer.sent * RECORD_BYTES <= 1 << 20
    writer.close()
    os.close(r)
