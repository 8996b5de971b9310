"""Hardware: MIT-mode CAN codec, motors file, CanBackend on python-can, motor emulator.

Nothing here imports python-can at package import time.
"""
