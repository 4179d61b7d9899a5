"""Temporal synchronization of the cameras (see docs/sync.md)."""
