"""The closed loop's own arithmetic as Warp kernels: sensors (eq. 1-3), ANN (eq. 4-5), CPG (eq. 6-8)
with its torques, and the stability flags. The same formulas as animata/sensors.py and
animata/control/, row for row, in float32 (MuJoCo Warp's precision). The fitness terms are in
animata/evaluate/warp/terms.py.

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
    """One sensor of one creature of one world: S_L (eq. 1), S_I (eq. 2), S_P (eq. 3), and S_L-
    (eq. 1 over the negative lights alone, clipped to [-1, 0]: sensors.light_strengths)."""
    w, k, s = wp.tid()
    row = w * n_cre + k
    sid = sensor_sites[k, s]
    p = site_xpos[w, sid]
    m = site_xmat[w, sid]
    ax = wp.vec3(m[0, 0], m[1, 0], m[2, 0])  # the site's x axis: the optical axis
    sl = wp.float32(0.0)
    sn = wp.float32(0.0)  # the negative lights' share alone (S_L-, ann.negative_light_input)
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
            if br < wp.float32(0.0):
                sn += br * scale * c
    reading[row, s, 0] = wp.clamp(sl, wp.float32(-1.0), wp.float32(1.0))
    reading[row, s, 3] = wp.clamp(sn, wp.float32(-1.0), wp.float32(0.0))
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
    omega_A / omega_max per DOF, then with ann.negative_light_input S_L- per sensor at the light's
    gain, as animata.control.policy.Policy.act builds them."""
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
    elif j < 3 * n_sens + 2 * n_dof:
        i = j - 3 * n_sens - n_dof
        v = wp.clamp(qvel[w, dof_qvel[k, i]] / omega_max, wp.float32(-1.0), wp.float32(1.0))
    else:
        v = reading[row, j - 3 * n_sens - 2 * n_dof, 3] * gain[0]
    inputs[row, j] = v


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
def body_medium(xpos: wp.array2d(dtype=wp.vec3), creature_bodies: wp.array2d(dtype=wp.int32), n_bodies: int,
                n_cre: int, surface_z: wp.float32, rho_g: wp.float32, p_threshold: wp.float32,
                medium: wp.array(dtype=wp.float32)):
    """sensors.medium_sensing = body: the share of one row's bodies in water by eq. (3)'s test on
    each body's origin (animata.control.policy.body_medium); called only where there is water."""
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    n = wp.float32(0.0)
    for b in range(n_bodies):
        depth = wp.max(surface_z - xpos[w, creature_bodies[k, b]][2], wp.float32(0.0))
        if rho_g * depth > p_threshold:
            n += wp.float32(1.0)
    medium[row] = n / wp.float32(n_bodies)


@wp.kernel
def cpg_torques(out: wp.array2d(dtype=wp.float32), genomes: wp.array2d(dtype=wp.float32),
                rows_per_individual: int, synapse0: int, synapse_kind: int,
                table: wp.array2d(dtype=wp.int32), n_inh: int,
                a: wp.float32, tr: wp.float32, ta: wp.float32, h: wp.float32, substeps: int,
                g_max: wp.float32, b_min: wp.float32, b_max: wp.float32, posture: wp.float32, has_posture: int,
                scale: wp.float32, quadrature_gain: wp.float32, n_dof: int, n_cre: int,
                reading: wp.array3d(dtype=wp.float32), n_sens: int,
                reads_body: int, medium: wp.array(dtype=wp.float32),
                steer0: int, steering: wp.float32, side: wp.array(dtype=wp.float32),
                fade: wp.float32, last_d: wp.array(dtype=wp.float32),
                actuators: wp.array2d(dtype=wp.int32),
                x: wp.array2d(dtype=wp.float32), z: wp.array2d(dtype=wp.float32),
                y: wp.array2d(dtype=wp.float32), ctrl: wp.array2d(dtype=wp.float32)):
    """One row's CPG over one control period (eq. 6-8, explicit Euler substeps) and its torques.

    synapse_kind: 0 = no motor synapses, 1 = one motor synapse per DOF, 2 = phase synapses (c, s),
    3 = a land and a water set of them mixed by the row's mean S_P (cpg.medium_synapses), or with
    reads_body by medium[row], the share of its bodies in water (sensors.medium_sensing = body).
    has_posture: 0 or 1, the ANN outputs' layout (animata.control.controller.Layout).
    steer0: the first steering synapse's gene (cpg.steering), or -1 without them; side: each
    sensor's side, +1 left, -1 right, 0 midline (animata.control.policy.eye_difference); fade > 0:
    cpg.steering_memory, the row's last D (last_d) faded by it where no sensor sees a light."""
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
        if reads_body != 0:
            p = medium[row]
        else:
            for j in range(n_sens):
                p += reading[row, j, 2]
            p = p / wp.float32(n_sens)
    d = wp.float32(0.0)  # the eyes' left-right difference D (steer0 >= 0)
    if steer0 >= 0:
        seen = int(0)
        for j in range(n_sens):
            d += side[j] * reading[row, j, 0]
            if reading[row, j, 0] != wp.float32(0.0):
                seen = 1
        if fade > wp.float32(0.0):
            if seen == 0:
                d = last_d[row] * fade
            last_d[row] = d
    for i in range(n_dof):
        u = wp.max(x[row, i], wp.float32(0.0)) - z[row, i]
        if synapse_kind >= 2:
            partner = (i + 1) % n_dof
            cm = genomes[ind, synapse0 + i]
            s = genomes[ind, synapse0 + n_dof + i]
            if synapse_kind == 3:
                cm = (wp.float32(1.0) - p) * cm + p * genomes[ind, synapse0 + 2 * n_dof + i]
                s = (wp.float32(1.0) - p) * s + p * genomes[ind, synapse0 + 3 * n_dof + i]
            u = cm * u + s * (quadrature_gain * (z[row, i] - z[row, partner]))
        u = u / scale
        if has_posture != 0:
            u = u + posture * (wp.float32(2.0) * out[row, 2 * n_dof + i] - wp.float32(1.0))
        if steer0 >= 0:
            u = u + steering * genomes[ind, steer0 + i] * d
        torque = wp.tanh(u)
        if synapse_kind == 1:
            torque = torque * genomes[ind, synapse0 + i]
        ctrl[w, actuators[k, i]] = torque


@wp.kernel
def watch(site_xpos: wp.array2d(dtype=wp.vec3), qpos: wp.array2d(dtype=wp.float32),
          sensor_sites: wp.array2d(dtype=wp.int32), n_sens: int, n_cre: int, nq: int,
          pos0: wp.array2d(dtype=wp.vec3), speed_limit2: wp.float32, unstable: wp.array(dtype=wp.int32)):
    """One world's flags of the control period just stepped: a sensor faster than
    episode.max_speed, or a non-finite state, marks it unstable."""
    w = wp.tid()
    jump = wp.float32(0.0)
    for k in range(n_cre):
        row = w * n_cre + k
        for s in range(n_sens):
            d = site_xpos[w, sensor_sites[k, s]] - pos0[row, s]
            jump = wp.max(jump, wp.dot(d, d))
    bad = jump > speed_limit2
    for q in range(nq):
        if not wp.isfinite(qpos[w, q]):
            bad = True
    if bad:
        unstable[w] = 1


@wp.kernel
def start(init_qpos: wp.array2d(dtype=wp.float32), n_patterns: int, x0: wp.array(dtype=wp.float32),
          n_cre: int, n_dof: int, nq: int, qpos: wp.array2d(dtype=wp.float32),
          x: wp.array2d(dtype=wp.float32), z: wp.array2d(dtype=wp.float32), unstable: wp.array(dtype=wp.int32)):
    """A world at the start of its episode: its pattern's pose, CPGs at their start state."""
    w = wp.tid()
    p = w % n_patterns
    for q in range(nq):
        qpos[w, q] = init_qpos[p, q]
    for k in range(n_cre):
        row = w * n_cre + k
        for i in range(n_dof):
            x[row, i] = x0[i]
            z[row, i] = wp.float32(0.0)
    unstable[w] = 0
