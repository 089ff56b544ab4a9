"""Runs inside Blender (``blender --background --factory-startup --python THIS -- JOB.json``).

Blender's own Python runs this file, not animata's: it uses only the standard library, numpy
and ``bpy``, and reads everything from the job file that :mod:`animata.render.blender` writes:

* ``glb``: the animata glTF to import; ``fps``: its keyframe rate (60);
* ``follow``: [[frame, x, y, z], ...] the smoothed middle of creature 0 (MuJoCo = Blender
  coordinates: Blender's importer turns glTF's Y-up back into Z-up, cancelling the file's root);
* ``camera_offset`` [dx, dy, dz] from that point, ``fov_deg`` (vertical), ``body_length_m``;
* ``blend`` (save the scene there), ``still`` + ``still_frame``, ``frames_dir`` + ``frame_step``,
  ``size`` [w, h], ``engine`` (BLENDER_WORKBENCH, BLENDER_EEVEE, CYCLES);
* ``probe_body`` + ``probe_frames``: report that object's world position at those frames;
* ``skin_probe``: [{creature, frame, point}]: report the distance from each point to the nearest
  vertex of that creature's skinned mesh, deformed by its armature at that frame;
* ``report``: where to write what was done (JSON).

Debian's Blender 3.4.1 needs two workarounds (docs/render.md): its glTF importer imports numpy,
which the Debian package does not pull in (python3-numpy), and then uses ``numpy.bool``, an
alias numpy 1.24 removed; ``numpy.bool = bool`` restores it before the importer runs. And
importing an animation does not set the scene's frame range or frame rate, so both are set
here: the rate before the import (the importer turns keyframe seconds into frames with it), the
range from the imported keyframes afterwards.
"""
import json
import math
import sys

try:
    import numpy
except ImportError:  # the importer needs it; say so in one line instead of its traceback
    print("animata-blender: error: Blender's Python has no numpy (Debian/Ubuntu: apt-get install python3-numpy)",
          file=sys.stderr)
    sys.exit(3)
if not hasattr(numpy, "bool"):
    numpy.bool = bool  # Blender 3.4's glTF importer still uses the alias numpy 1.24 removed

import bpy  # noqa: E402


def _keys(points):
    return [k.co[0] for k in points]


def floor_grid(sc, pts, L: float):
    """Grid lines on the floor around the creature's path, as the video draws them (every 0.25 m,
    0.5 m for creatures over 0.5 m): a flat floor of one colour gives no sense of ground or motion,
    in Workbench least of all. One mesh of thin quads 1 mm above z = 0, darker than the floor."""
    floor = next((o for o in bpy.data.objects if o.type == "MESH" and "floor" in o.name), None)
    if floor is None or not pts:
        return None
    step = 0.25 if L < 0.5 else 0.5
    w = 0.004 if L < 0.5 else 0.007
    xy = numpy.array([p[1:3] for p in pts], float)
    margin = max(3.0, 5.0 * L)
    lo = numpy.floor((xy.min(0) - margin) / step) * step
    hi = numpy.ceil((xy.max(0) + margin) / step) * step
    z = float(floor.matrix_world.translation[2]) + 0.001
    verts, faces = [], []
    for axis in (0, 1):
        other = 1 - axis
        for v in numpy.arange(lo[axis], hi[axis] + step / 2, step):
            a, b = lo[other], hi[other]
            quad = []
            for (s, t) in ((v - w, a), (v + w, a), (v + w, b), (v - w, b)):
                pt = [0.0, 0.0, z]
                pt[axis], pt[other] = float(s), float(t)
                quad.append(pt)
            faces.append(tuple(range(len(verts), len(verts) + 4)))
            verts += quad
    me = bpy.data.meshes.new("animata_grid")
    me.from_pydata(verts, [], faces)
    me.update()
    grid = bpy.data.objects.new("animata_grid", me)
    sc.collection.objects.link(grid)
    mat = bpy.data.materials.new("animata_grid")
    base = floor.active_material.diffuse_color if floor.active_material else (0.62, 0.66, 0.68, 1.0)
    mat.diffuse_color = (0.6 * base[0], 0.6 * base[1], 0.6 * base[2], 1.0)
    grid.data.materials.append(mat)
    return {"lines": len(faces), "step_m": step}


def main(job_path: str) -> None:
    with open(job_path) as f:
        job = json.load(f)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    fps = float(job["fps"])
    # Blender's frame rate is fps / fps_base with an integer fps
    sc.render.fps = max(1, int(round(fps)))
    sc.render.fps_base = sc.render.fps / fps
    bpy.ops.import_scene.gltf(filepath=job["glb"])
    keys = [x for a in bpy.data.actions for fc in a.fcurves for x in _keys(fc.keyframe_points)]
    if keys:
        sc.frame_start, sc.frame_end = int(math.floor(min(keys))), int(math.ceil(max(keys)))
    sc.frame_current = sc.frame_start

    # the follow target: an empty keyframed along the creature's smoothed middle
    follow = bpy.data.objects.new("animata_follow", None)
    sc.collection.objects.link(follow)
    pts = job.get("follow") or []
    if pts:
        follow.location = pts[0][1:]
        follow.animation_data_create()
        act = bpy.data.actions.new("animata_follow")
        follow.animation_data.action = act
        for axis in range(3):
            fc = act.fcurves.new("location", index=axis)
            fc.keyframe_points.add(len(pts))
            flat = []
            for p in pts:
                flat += [float(p[0]), float(p[1 + axis])]
            fc.keyframe_points.foreach_set("co", flat)
            for k in fc.keyframe_points:
                k.interpolation = "LINEAR"
            fc.update()

    cam_data = bpy.data.cameras.new("animata_camera")
    cam_data.sensor_fit = "VERTICAL"
    cam_data.angle_y = math.radians(float(job.get("fov_deg", 45.0)))
    L = float(job.get("body_length_m", 1.0))
    cam_data.clip_start = max(0.01, 0.02 * L)
    cam_data.clip_end = 1000.0
    cam = bpy.data.objects.new("animata_camera", cam_data)
    sc.collection.objects.link(cam)
    cam.location = job["camera_offset"]
    c = cam.constraints.new("COPY_LOCATION")
    c.target = follow
    c.use_offset = True
    t = cam.constraints.new("TRACK_TO")
    t.target = follow
    t.track_axis = "TRACK_NEGATIVE_Z"
    t.up_axis = "UP_Y"
    sc.camera = cam

    sun_data = bpy.data.lights.new("animata_sun", "SUN")
    sun_data.energy = 3.0
    sun_data.angle = math.radians(5.0)
    sun = bpy.data.objects.new("animata_sun", sun_data)
    sun.rotation_euler = (math.radians(35.0), math.radians(-20.0), math.radians(30.0))
    sc.collection.objects.link(sun)
    world = bpy.data.worlds.new("animata_world")
    world.color = (0.75, 0.83, 0.9)  # the viewer's sky
    sc.world = world

    # Workbench draws a material's viewport colour, which the importer leaves at the default grey:
    # give it the glTF base colour (the Principled BSDF's), as EEVEE and Cycles show it
    for mat in bpy.data.materials:
        bsdf = mat.node_tree.nodes.get("Principled BSDF") if mat.use_nodes and mat.node_tree else None
        if bsdf is not None:
            mat.diffuse_color = tuple(bsdf.inputs["Base Color"].default_value)
    # skinned creatures (glTF nodes skinned_c{k}, kind "skinned"): the importer makes an armature
    # of each skeleton; their rigid geoms stay in the file but are hidden, so the still shows the
    # continuous body (unhide the objects of the collection "animata_rigid" to see them)
    skinned = {int(o["creature"]): o for o in bpy.data.objects
               if o.type == "MESH" and o.get("kind") == "skinned" and "creature" in o}
    hidden = 0
    if skinned:
        coll = bpy.data.collections.new("animata_rigid")
        sc.collection.children.link(coll)
        for o in bpy.data.objects:
            p = o.parent
            if o.type == "MESH" and "mujoco_geom" in o and p is not None and p.get("kind") == "creature" \
                    and int(p.get("creature", -1)) in skinned:
                o.hide_render = True
                o.hide_set(True)
                coll.objects.link(o)
                hidden += 1
    grid = floor_grid(sc, pts, L)
    sc.render.engine = job.get("engine", "BLENDER_WORKBENCH")
    if sc.render.engine == "BLENDER_WORKBENCH":
        sh = sc.display.shading
        sh.light = "STUDIO"
        sh.studio_light = "outdoor.sl"
        sh.color_type = "MATERIAL"
        sh.show_shadows = True
        sh.shadow_intensity = 0.8  # the default 0.5 is barely seen on a grey floor: the creature floats
        sh.show_cavity = False
    elif sc.render.engine == "CYCLES":
        sc.cycles.samples = int(job.get("samples", 32))
        sc.cycles.device = "CPU"
    sc.view_settings.view_transform = "Standard"  # colours as in the video and the viewer (not Filmic)
    sc.render.resolution_x, sc.render.resolution_y = job.get("size", [640, 480])
    sc.render.resolution_percentage = 100
    sc.render.image_settings.file_format = "PNG"

    report = {"blender": bpy.app.version_string, "fps": sc.render.fps / sc.render.fps_base,
              "frame_start": sc.frame_start, "frame_end": sc.frame_end,
              "key_min": min(keys) if keys else None, "key_max": max(keys) if keys else None,
              "objects": len(bpy.data.objects), "actions": len(bpy.data.actions),
              "keys_per_action": max((len(fc.keyframe_points) for a in bpy.data.actions for fc in a.fcurves),
                                     default=0)}
    report["armatures"] = {o.name: len(o.data.bones) for o in bpy.data.objects if o.type == "ARMATURE"}
    report["skinned"] = {str(k): {"object": o.name, "vertices": len(o.data.vertices),
                                  "armature": next((m.object.name for m in o.modifiers
                                                    if m.type == "ARMATURE" and m.object), None),
                                  "vertex_groups": len(o.vertex_groups)} for k, o in skinned.items()}
    report["rigid_hidden"] = hidden
    report["grid"] = grid
    if job.get("skin_probe"):
        dg = bpy.context.evaluated_depsgraph_get()
        report["skin_probe"] = []
        for p in job["skin_probe"]:
            o = skinned.get(int(p["creature"]))
            if o is None:
                report["skin_probe"].append(None)
                continue
            sc.frame_set(int(p["frame"]))
            dg = bpy.context.evaluated_depsgraph_get()
            ev = o.evaluated_get(dg)
            me = ev.to_mesh()
            co = numpy.empty(len(me.vertices) * 3)
            me.vertices.foreach_get("co", co)
            co = co.reshape(-1, 3)
            M = numpy.array(ev.matrix_world)
            w = co @ M[:3, :3].T + M[:3, 3]
            ev.to_mesh_clear()
            d = numpy.linalg.norm(w - numpy.array(p["point"]), axis=1)
            report["skin_probe"].append({"creature": int(p["creature"]), "frame": int(p["frame"]),
                                         "nearest_m": float(d.min())})
    probe = job.get("probe_body")
    if probe:
        obj = next((o for o in bpy.data.objects if o.get("mujoco_body") == probe), None)
        report["probe"] = {}
        if obj is not None:
            for f in job.get("probe_frames", []):
                sc.frame_set(int(f))
                report["probe"][str(int(f))] = list(obj.matrix_world.translation)
    if job.get("blend"):
        sc.frame_set(sc.frame_start)
        bpy.ops.wm.save_as_mainfile(filepath=job["blend"])
        report["blend"] = job["blend"]
    if job.get("still"):
        sc.frame_set(int(job.get("still_frame", sc.frame_start)))
        sc.render.filepath = job["still"]
        bpy.ops.render.render(write_still=True)
        report["still"] = job["still"]
        report["still_frame"] = sc.frame_current
    if job.get("frames_dir"):
        sc.frame_step = max(1, int(job.get("frame_step", 1)))
        sc.render.filepath = job["frames_dir"].rstrip("/") + "/frame_"
        bpy.ops.render.render(animation=True)
        report["frames_dir"] = job["frames_dir"]
    with open(job["report"], "w") as f:
        json.dump(report, f)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1])
