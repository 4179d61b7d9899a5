"""Media: probing, frame-exact decoding and writing of videos (and their audio).

- :func:`probe_video` -> :class:`VideoProbe`: codec, size, rotation, exact per-frame PTS, frame
  rates, VFR and dropped frames, audio, Apple metadata (``caltennis probe``).
- :class:`VideoReader`: frames by index or timestamp, selected by PTS, two cross-checked backends.
- :func:`write_video` / :func:`read_audio`: encoding with exact PTS and iPhone-style metadata.
"""

from caltennis_data.media.writer import read_audio, write_video

__all__ = ["write_video", "read_audio"]
