"""The closed loop's own arithmetic as Warp kernels: sensors (eq. 1-3), ANN (eq. 4-5), CPG (eq. 6-8)
with its torques, and the fitness terms (eq. 11-12). The same formulas as animata/sensors.py,
animata/control/ and animata/fitness.py, row for row, in float32 (MuJoCo Warp's precision).

Indexing: world w = individual * n_patterns + pattern (as the C engine's simulations); a
controller row is (world, creature), row = w * n_creatures + k. Every thread writes only its own
row or world and every sum runs in a fixed order, so a world's result does not depend on how many
worlds run beside it, and a device gives the same numbers on every run.
"""
from __future__ import annotations

import warp as wp


@wp.kernel
def sense(site_xpos: wp.array2d(dtype=wp.vec3), site_xmat: wp.array2d(dtype=wp.mat33),
          xpos: wp.array2d(dtype=wp.vec3), sensor_sites: wp.array2d(dtype=wp.int32),
          lights: wp.array3d(dtype=wp.float32), n_lights: int,
          other_roots: wp.array2d(dtype=wp.int32), n_others: int,
          perceive_br: wp.float32, perceive_r0: wp.float32,
          has_water: int, surface_z: wp.float32, rho_g: wp.float32, p_threshold: wp.float32,
          n_cre: int,
          reading: wp.array3d(dtype=wp.float32), pos0: wp.array2d(dtype=wp.vec3),
          axis0: wp.array2d(dtype=wp.vec3)):
    """One sensor of one creature of one world: S_L (eq. 1), S_I (eq. 2), S_P (eq. 3)."""
    w, k, s = wp.tid()
    row = w * n_cre + k
    sid = sensor_sites[k, s]
    p = site_xpos[w, sid]
    m = site_xmat[w, sid]
    ax = wp.vec3(m[0, 0], m[1, 0], m[2, 0])  # the site's x axis: the optical axis
    sl = wp.float32(0.0)
    for j in range(n_lights + n_others):
        q = wp.vec3(0.0, 0.0, 0.0)
        br = wp.float32(0.0)
        r0 = wp.float32(0.0)
        if j < n_lights:
            q = wp.vec3(lights[w, j, 0], lights[w, j, 1], lights[w, j, 2])
            br = lights[w, j, 3]
            r0 = lights[w, j, 4]
        else:  # another creature of the swarm: a negative light at its root body
            q = xpos[w, other_roots[k, j - n_lights]]
            br = perceive_br
            r0 = perceive_r0
        d = q - p
        r = wp.max(wp.length(d), wp.float32(1.0e-9))
        c = wp.dot(d, ax) / r
        scale = wp.float32(1.0)
        if r0 > wp.float32(0.0):
            scale = wp.min(wp.float32(1.0), (r0 / r) * (r0 / r))
        if c > wp.float32(0.0):
            sl += br * scale * c
    reading[row, s, 0] = wp.clamp(sl, wp.float32(-1.0), wp.float32(1.0))
    reading[row, s, 1] = m[2, 2]  # the site's z axis against world up
    sp = wp.float32(0.0)
    if has_water != 0:
        depth = wp.max(surface_z - p[2], wp.float32(0.0))
        if rho_g * depth > p_threshold:
            sp = wp.float32(1.0)
    reading[row, s, 2] = sp
    pos0[row, s] = p
    axis0[row, s] = ax


@wp.kernel
def ann_inputs(reading: wp.array3d(dtype=wp.float32), qpos: wp.array2d(dtype=wp.float32),
               qvel: wp.array2d(dtype=wp.float32), dof_qpos: wp.array2d(dtype=wp.int32),
               dof_qvel: wp.array2d(dtype=wp.int32), gain: wp.vec3, rest: wp.vec3, cos_rest: wp.float32,
               omega_max: wp.float32, n_sens: int, n_dof: int, n_cre: int,
               inputs: wp.array2d(dtype=wp.float32)):
    """Table 2's inputs of one row: S_L, S_I, S_P per sensor (gained, centred), cos(theta_A) and
    omega_A / omega_max per DOF, as animata.control.policy.Policy.act builds them."""
    row, j = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    v = wp.float32(0.0)
    if j < 3 * n_sens:
        s = j // 3
        c = j - 3 * s
        v = reading[row, s, c] * gain[c] - rest[c]
    elif j < 3 * n_sens + n_dof:
        i = j - 3 * n_sens
        v = wp.cos(qpos[w, dof_qpos[k, i]]) - cos_rest
    else:
        i = j - 3 * n_sens - n_dof
        v = wp.clamp(qvel[w, dof_qvel[k, i]] / omega_max, wp.float32(-1.0), wp.float32(1.0))
    inputs[row, j] = v


@wp.kernel
def light_skip(reading: wp.array3d(dtype=wp.float32), gain: wp.float32, col0: int,
               hidden: wp.array2d(dtype=wp.float32)):
    """ann.light_skip: each sensor's gained S_L beside the hidden outputs, read by the last layer."""
    row, s = wp.tid()
    hidden[row, col0 + s] = reading[row, s, 0] * gain


@wp.kernel
def dense(genomes: wp.array2d(dtype=wp.float32), rows_per_individual: int, offset: int, n_in: int,
          temperature: wp.float32, x: wp.array2d(dtype=wp.float32), y: wp.array2d(dtype=wp.float32)):
    """Eq. (4)-(5) for one neuron of one row: weights row by row from the genome, bias last."""
    row, o = wp.tid()
    ind = row // rows_per_individual
    base = offset + o * (n_in + 1)
    u = wp.float32(0.0)
    for j in range(n_in):
        u += genomes[ind, base + j] * x[row, j]
    u += genomes[ind, base + n_in]
    y[row, o] = wp.float32(1.0) / (wp.exp(-u / temperature) + wp.float32(1.0))


@wp.kernel
def cpg_torques(out: wp.array2d(dtype=wp.float32), genomes: wp.array2d(dtype=wp.float32),
                rows_per_individual: int, synapse0: int, synapse_kind: int,
                table: wp.array2d(dtype=wp.int32), n_inh: int,
                a: wp.float32, tr: wp.float32, ta: wp.float32, h: wp.float32, substeps: int,
                g_max: wp.float32, b_min: wp.float32, b_max: wp.float32, posture: wp.float32, has_posture: int,
                modulation: wp.float32, has_modulation: int,
                scale: wp.float32, quadrature_gain: wp.float32, n_dof: int, n_cre: int,
                reading: wp.array3d(dtype=wp.float32), n_sens: int,
                actuators: wp.array2d(dtype=wp.int32),
                x: wp.array2d(dtype=wp.float32), z: wp.array2d(dtype=wp.float32),
                y: wp.array2d(dtype=wp.float32), ctrl: wp.array2d(dtype=wp.float32)):
    """One row's CPG over one control period (eq. 6-8, explicit Euler substeps) and its torques.

    synapse_kind: 0 = no motor synapses, 1 = one motor synapse per DOF, 2 = phase synapses (c, s),
    3 = a land and a water set of them mixed by the row's mean S_P (cpg.medium_synapses).
    has_posture / has_modulation: 0 or 1, the ANN outputs' layout (animata.control.controller.Layout)."""
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    ind = row // rows_per_individual
    for _ in range(substeps):
        for i in range(n_dof):
            y[row, i] = wp.max(x[row, i], wp.float32(0.0))
        for i in range(n_dof):
            inh = wp.float32(0.0)
            for c in range(n_inh):
                inh += y[row, table[i, c]]
            inh = a * inh
            g = g_max * out[row, i]
            b = b_min + (b_max - b_min) * out[row, n_dof + i]
            xi = x[row, i]
            zi = z[row, i]
            dx = (-xi - inh - b * zi + g) / tr  # eq. (6)
            dz = (y[row, i] - zi) / ta  # eq. (7)
            x[row, i] = xi + h * dx
            z[row, i] = zi + h * dz
    p = wp.float32(0.0)  # the medium: mean S_P of the row's sensors (synapse_kind 3)
    if synapse_kind == 3:
        for j in range(n_sens):
            p += reading[row, j, 2]
        p = p / wp.float32(n_sens)
    for i in range(n_dof):
        u = wp.max(x[row, i], wp.float32(0.0)) - z[row, i]
        if synapse_kind >= 2:
            partner = (i + 1) % n_dof
            cm = genomes[ind, synapse0 + i]
            s = genomes[ind, synapse0 + n_dof + i]
            if synapse_kind == 3:
                cm = (wp.float32(1.0) - p) * cm + p * genomes[ind, synapse0 + 2 * n_dof + i]
                s = (wp.float32(1.0) - p) * s + p * genomes[ind, synapse0 + 3 * n_dof + i]
            if has_modulation != 0:  # cpg.phase_modulation: the ANN shifts the quadrature synapse
                s = s + modulation * (wp.float32(2.0) * out[row, (2 + has_posture) * n_dof + i] - wp.float32(1.0))
            u = cm * u + s * (quadrature_gain * (z[row, i] - z[row, partner]))
        u = u / scale
        if has_posture != 0:
            u = u + posture * (wp.float32(2.0) * out[row, 2 * n_dof + i] - wp.float32(1.0))
        torque = wp.tanh(u)
        if synapse_kind == 1:
            torque = torque * genomes[ind, synapse0 + i]
        ctrl[w, actuators[k, i]] = torque


@wp.kernel
def account(site_xpos: wp.array2d(dtype=wp.vec3), qpos: wp.array2d(dtype=wp.float32),
            sensor_sites: wp.array2d(dtype=wp.int32), n_sens: int, n_cre: int, nq: int,
            pos0: wp.array2d(dtype=wp.vec3), axis0: wp.array2d(dtype=wp.vec3),
            reading: wp.array3d(dtype=wp.float32), dt: wp.float32, speed_limit2: wp.float32,
            V: wp.array(dtype=wp.float64), L: wp.array(dtype=wp.float64), unstable: wp.array(dtype=wp.int32)):
    """One world's fitness terms of the control period just stepped (eq. 11-12), and its flags: a
    sensor faster than episode.max_speed, or a non-finite state, marks the world unstable."""
    w = wp.tid()
    jump = wp.float32(0.0)
    for k in range(n_cre):
        row = w * n_cre + k
        v = wp.float32(0.0)
        lt = wp.float32(0.0)
        for s in range(n_sens):
            d = site_xpos[w, sensor_sites[k, s]] - pos0[row, s]
            jump = wp.max(jump, wp.dot(d, d))
            v += wp.dot(d / dt, axis0[row, s])
            lt += reading[row, s, 0]
        V[row] = V[row] + wp.float64(v)
        L[row] = L[row] + wp.float64(lt)
    bad = jump > speed_limit2
    for q in range(nq):
        if not wp.isfinite(qpos[w, q]):
            bad = True
    if bad:
        unstable[w] = 1


@wp.kernel
def start(init_qpos: wp.array2d(dtype=wp.float32), n_patterns: int, x0: wp.array(dtype=wp.float32),
          n_cre: int, n_dof: int, nq: int, qpos: wp.array2d(dtype=wp.float32),
          x: wp.array2d(dtype=wp.float32), z: wp.array2d(dtype=wp.float32),
          V: wp.array(dtype=wp.float64), L: wp.array(dtype=wp.float64), unstable: wp.array(dtype=wp.int32)):
    """A world at the start of its episode: its pattern's pose, CPGs at their start state, sums 0."""
    w = wp.tid()
    p = w % n_patterns
    for q in range(nq):
        qpos[w, q] = init_qpos[p, q]
    for k in range(n_cre):
        row = w * n_cre + k
        for i in range(n_dof):
            x[row, i] = x0[i]
            z[row, i] = wp.float32(0.0)
        V[row] = wp.float64(0.0)
        L[row] = wp.float64(0.0)
    unstable[w] = 0
