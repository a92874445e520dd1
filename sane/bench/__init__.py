"""Benchmarks: each prints one JSON object as its last stdout line (keys in DESIGN.md)."""
