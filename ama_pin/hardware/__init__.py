"""Hardware: the three MIT-mode joint motors over CAN behind the Backend protocol.

Modules, lowest first:

- :mod:`~ama_pin.hardware.mit_codec` — MIT-mode frames (command/reply packing, special frames,
  Damiao status codes);
- :mod:`~ama_pin.hardware.profiles`, :mod:`~ama_pin.hardware.motors` — motor profiles and the
  motors file (ids, ranges, limits, safety thresholds);
- :mod:`~ama_pin.hardware.transport` — the python-can bus (standard ids, bounded reads);
- :mod:`~ama_pin.hardware.routing` — which motor a received frame is from, decoded;
- :mod:`~ama_pin.hardware.safety` — the fault rules as a state machine, testable without a bus;
- :mod:`~ama_pin.hardware.timing` — absolute deadlines, loop statistics, SCHED_FIFO;
- :mod:`~ama_pin.hardware.can_backend` — :class:`CanBackend`: lifecycle and fixed-rate cycle;
- :mod:`~ama_pin.hardware.emulator` — motors answering on a virtual bus, fault injection;
- :mod:`~ama_pin.hardware.factory`, :mod:`~ama_pin.hardware.scan` — a backend from a motors
  file; a bus scan.

Importing the package imports none of its modules, and none of them imports python-can before a
bus is opened: the library works without it.
"""

__all__ = ["bus_timing", "buslock", "can_backend", "damiao_registers", "disable", "emulator",
           "factory", "mit_codec", "motors", "pose_stream", "profiles", "registers", "routing",
           "safety", "scan", "start", "start_config", "timing", "transport"]
