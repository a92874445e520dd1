"""Benchmarks: each prints one JSON object as its last stdout line (keys in
docs/architecture.md, "Evaluation protocol")."""
