"""animata: virtual creatures that learn to move in simulated worlds, rendered as animation."""

__version__ = "0.1.0"
