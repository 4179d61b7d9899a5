"""The capture protocol: layouts and thresholds (:mod:`.spec`), and the recording checker."""

from caltennis_data.protocol.spec import CameraPlacement, Layout, Protocol, load_protocol

__all__ = ["CameraPlacement", "Layout", "Protocol", "load_protocol"]
