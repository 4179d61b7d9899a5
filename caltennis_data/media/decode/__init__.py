"""Frame-exact decoding: :class:`VideoReader` over the PyAV and decord backends, and a bounded cache."""

from caltennis_data.media.decode.base import DecoderBackend, FrameBackend, resize_frame
from caltennis_data.media.decode.cache import ReaderCache, get_reader
from caltennis_data.media.decode.reader import VideoReader

__all__ = ["DecoderBackend", "FrameBackend", "VideoReader", "ReaderCache", "get_reader", "resize_frame"]
