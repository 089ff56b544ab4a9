"""Gait analysis of replayed episodes (docs/scenarios.md, "Analysis"): `animata analyze`."""
