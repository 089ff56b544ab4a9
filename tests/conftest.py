"""Test-wide settings: videos rendered by `animata render`/`evolve` in the tests are 640x480
(the product's default is 1280x720; this machine's software renderer makes that slow)."""
import os

os.environ.setdefault("ANIMATA_RESOLUTION", "640x480")
