"""The MuJoCo Warp engine (run.engine = "warp"): the whole closed loop as Warp kernels on one
device, a GPU or Warp's CPU device. Optional: `pip install 'animata[warp]'`."""
from __future__ import annotations

from animata.errors import UserError

INSTALL = "pip install 'animata[warp]'"


def require() -> None:
    """UserError in one line when MuJoCo Warp is not installed."""
    try:
        import mujoco_warp  # noqa: F401
        import warp  # noqa: F401
    except ImportError as e:
        raise UserError(f"--engine warp needs MuJoCo Warp, which is not installed ({e.name} is missing): "
                        f"{INSTALL}") from None
