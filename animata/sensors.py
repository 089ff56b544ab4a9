"""The paper's sensors, eq. (1)-(3) and Table 2, vectorised over any leading batch axes.

Each sensor is a site: its x axis is the optical axis, its z axis is its "up".
Lights are rows (x, y, z, Br, falloff). Several lights add up and the sum is clipped to [-1, 1]
(docs/paper.md). falloff = 0 keeps eq. (1) exactly (no distance term, as in the paper); a positive
falloff r0 scales Br by min(1, (r0 / r)^2): used for nearby things such as other creatures.
"""
from __future__ import annotations

import numpy as np


def _per_light(site_pos: np.ndarray, site_axis: np.ndarray, lights: np.ndarray, behind: bool = False) -> np.ndarray:
    """(..., n_lights): each light's term of eq. (1), Br cos(theta_L) (times the falloff), 0 behind
    (behind=True: the cosine over the full circle, for light_cosine)."""
    d = lights[..., :3] - site_pos[..., None, :]
    r = np.sqrt(np.einsum("...k,...k->...", d, d))
    cos = np.einsum("...k,...k->...", d, site_axis[..., None, :]) / np.maximum(r, 1e-9)
    br = lights[..., 3]
    r0 = lights[..., 4]
    scale = np.where(r0 > 0, np.minimum(1.0, (r0 / np.maximum(r, 1e-9)) ** 2), 1.0)
    term = br * scale * cos
    return term if behind else np.where(cos > 0.0, term, 0.0)


def light_cosine(site_pos: np.ndarray, site_axis: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Br cos(theta_L) (times the falloff) summed over the lights and clipped to [-1, 1], over the
    full circle: eq. (1) without its cut at 90 deg, so a light behind reads -Br cos of its angle
    from behind. Not a sensor: the fitness.facing = "cosine" reading of eq. (12)'s L. Returns (...)."""
    return np.clip(_per_light(site_pos, site_axis, lights, behind=True).sum(axis=-1), -1.0, 1.0)


def light_strength(site_pos: np.ndarray, site_axis: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Eq. (1): S_L = Br cos(theta_L) for |theta_L| < 90 deg, else 0; summed over lights, clipped.

    site_pos, site_axis: (..., 3); lights: (..., n_lights, 5) broadcastable against the sites.
    Returns (...).
    """
    return np.clip(_per_light(site_pos, site_axis, lights).sum(axis=-1), -1.0, 1.0)


def light_strengths(site_pos: np.ndarray, site_axis: np.ndarray, lights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S_L, S_L-): eq. (1) over all lights as light_strength gives it, and over the negative lights
    alone (obstacles, other creatures), clipped to [-1, 0]. The second is the input of
    ann.negative_light_input: with one summed number an eye cannot tell "the destination is
    ahead" from "fewer others are ahead" (docs/paper.md, "A second optical channel")."""
    s = _per_light(site_pos, site_axis, lights)
    negative = np.where(lights[..., 3] < 0.0, s, 0.0)
    return np.clip(s.sum(axis=-1), -1.0, 1.0), np.clip(negative.sum(axis=-1), -1.0, 0.0)


def inclination(site_up: np.ndarray) -> np.ndarray:
    """Eq. (2): S_I = cos(theta_I), theta_I the angle between the sensor's up axis and world up."""
    return site_up[..., 2]


def pressure_signal(gauge_pressure: np.ndarray, threshold: float) -> np.ndarray:
    """Eq. (3): S_P = 1 where the environmental (gauge) pressure exceeds the threshold, else 0."""
    return (gauge_pressure > threshold).astype(np.float64)


def joint_inputs(angle: np.ndarray, omega: np.ndarray, omega_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Table 2, from each actuator DOF: cos(theta_A) and omega_A / omega_Amax clipped to [-1, 1]."""
    return np.cos(angle), np.clip(omega / omega_max, -1.0, 1.0)
