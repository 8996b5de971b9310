"""Pose files and streams: the line format, replay by arrival time, bad lines named."""

import io
import time

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import PoseSource
from ama_pin.hardware.pose_stream import FilePoseSource, StreamPoseSource, parse_pose_line


def test_file_replays_by_arrival(tmp_path):
    """Lines arrive at t + latency (or their own arrival column), in order, once each."""
    path = tmp_path / "poses.csv"
    path.write_text("# t x y z qx qy qz qw\n0.00,0,0,1.5,0,0,0,1\n0.01 0 0.001 1.5 0 0 0 2\n"
                    "0.02,0,0,1.5,0,0,0,1,0.05\n")
    src = FilePoseSource(path, latency_s=0.005)
    assert isinstance(src, PoseSource)
    assert [s.t_s for s in src.poll(0.004)] == []
    got = src.poll(0.016)
    assert [s.t_s for s in got] == [0.0, 0.01]
    np.testing.assert_allclose(got[1].pose[3:], [0, 0, 0, 1])          # normalised quaternion
    assert src.poll(0.04) == [] and [s.t_s for s in src.poll(0.05)] == [0.02]
    src.reset()
    assert len(src.poll(1.0)) == 3


def test_bad_line_names_the_place(tmp_path):
    """A malformed line raises a ConfigError naming file and line."""
    path = tmp_path / "bad.csv"
    path.write_text("0.0,0,0,1.5,0,0,0\n")
    with pytest.raises(ConfigError, match="bad.csv:1"):
        FilePoseSource(path)
    with pytest.raises(ConfigError, match="zero quaternion"):
        parse_pose_line("0 0 0 0 0 0 0 0")


def test_stream_hands_out_what_arrived():
    """A live stream is read on its thread and stamped on arrival by the run clock."""
    src = StreamPoseSource(io.StringIO("0.0 0 0 1.5 0 0 0 1\n0.01 0 0 1.5 0 0 0 1\n"),
                           clock=lambda: 0.123)
    deadline = time.monotonic() + 5.0
    got = []
    while len(got) < 2 and time.monotonic() < deadline:
        got += src.poll(0.0)
        time.sleep(0.001)
    assert [s.t_s for s in got] == [0.0, 0.01] and all(s.t_arrival_s == 0.123 for s in got)
