"""The scenario's closed loop as two processes over LCM: the device (``satfault device``,
device.py), standing in for the arm, and the controller (``satfault control``, control.py),
each a half of the same diagram (``diagram.build_diagram(..., half=...)``); messages.py is the
contract between them, link.py what they share."""

from satfault_drake.device.control import CONTROL_FILES, run_control
from satfault_drake.device.device import DEVICE_FILES, run_device

__all__ = ["CONTROL_FILES", "DEVICE_FILES", "run_control", "run_device"]
