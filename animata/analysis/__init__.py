"""Gait analysis of replayed episodes (design.md section 4): `animata analyze`."""
