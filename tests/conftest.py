"""Shared pytest fixtures. Factories live in caltennis_data.testing so users can reuse them."""
