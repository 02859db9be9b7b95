"""Benchmarks of spacebed: simulation speed and OCP build/solve times (``python -m benchmarks``)."""
