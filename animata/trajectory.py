"""A replayed episode: everything the renderers and the gait analysis read.

Produced by `animata.run.replay` (the same simulation the fitness saw), saved as npz (no pickle).
Conventions: MuJoCo world frame, Z up, metres, seconds. Body arrays index MuJoCo body ids of
`model` (body 0 is the world). Creature k's bodies are named "c{k}/<body>"; lights are listed
in `lights` and appear in the model as sites "light/{j}"; obstacles are bodies "obstacle/{j}".
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np


@dataclasses.dataclass
class Trajectory:
    time: np.ndarray  # (T,) seconds, one frame per control period
    qpos: np.ndarray  # (T, nq)
    xpos: np.ndarray  # (T, nbody, 3) body frame origins
    xquat: np.ndarray  # (T, nbody, 4) body orientations, MuJoCo order w x y z
    ctrl: np.ndarray  # (T, nu) normalised controls in [-1, 1]
    cpg: np.ndarray  # (T, n_creatures, n_dof) CPG neuron outputs y_i
    joint_angle: np.ndarray  # (T, n_creatures, n_dof) CPG-driven hinge angles, rad
    sensors: np.ndarray  # (T, n_creatures, n_sensors, 3) S_L, S_I, S_P per sensor
    contacts: np.ndarray  # (T, n_creatures, n_feet) 1 where a foot touches the ground
    lights: list  # [{"pos": [x, y, z], "brightness": Br}] static lights of the scenario
    meta: dict  # scenario, pattern, generation, fitness, creature, fps, body names, ...
    # contacts of each creature with obstacles / with other creatures per frame (counts of contact pairs)
    obstacle_contacts: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))
    creature_contacts: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def fps(self) -> float:
        return float(self.meta.get("fps", 60.0))

    def save(self, path: str | Path) -> Path:
        """Write the npz atomically (temp file + rename; ".npz" is added as numpy would); returns the path."""
        import io

        from animata.storage import atomic_write
        arrays = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays,
                            lights=np.frombuffer(json.dumps(self.lights).encode(), dtype=np.uint8),
                            meta=np.frombuffer(json.dumps(self.meta).encode(), dtype=np.uint8))
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        atomic_write(path, buf.getvalue())
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Trajectory":
        with np.load(path, allow_pickle=False) as z:
            kw = {k: z[k] for k in z.files if k not in ("lights", "meta")}
            kw["lights"] = json.loads(z["lights"].tobytes().decode())
            kw["meta"] = json.loads(z["meta"].tobytes().decode())
        return cls(**kw)
