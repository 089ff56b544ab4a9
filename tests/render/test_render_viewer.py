"""The HTML viewer in a real browser: Debian's chromium, headless, driven by playwright (no downloads)."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from animata.render import html as html_mod
from animata.render.html import ViewerNotBuilt, write_html
from render_fixture import make_world

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
ARGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def world():
    return make_world(3.0, water=True)


@pytest.fixture(scope="module")
def browser():
    """One headless chromium for the module (playwright's sync API allows one driver at a time)."""
    if CHROMIUM is None:
        pytest.skip("Debian chromium is not installed (apt-get install chromium)")
    if not html_mod.BUNDLE.is_file():
        pytest.fail(f"viewer bundle not built: {html_mod.BUNDLE} (npm ci && npm run build in animata/render/viewer)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def page(world, browser, tmp_path_factory):
    model, traj = world
    path = tmp_path_factory.mktemp("viewer") / "viewer.html"
    write_html(model, traj, path)
    pg = browser.new_page(viewport={"width": 800, "height": 600})
    log = []
    pg.on("console", lambda m: log.append(f"{m.type}: {m.text}"))
    pg.on("pageerror", lambda e: log.append(f"pageerror: {e}"))
    pg.on("request", lambda r: log.append(f"request: {r.url}") if not r.url.startswith(("file:", "data:", "blob:")) else None)
    pg.goto(path.as_uri())
    pg.wait_for_function("window.animata && (window.animata.ready || window.animata.error)", timeout=30000)
    yield pg, log
    pg.close()


def test_viewer_loads_offline_without_console_errors(page, world):
    pg, log = page
    _, traj = world
    assert pg.evaluate("window.animata.error") is None
    assert pg.evaluate("window.animata.ready") is True
    assert pg.evaluate("window.animata.duration") == pytest.approx(traj.time[-1] - traj.time[0], abs=1e-5)
    bad = [m for m in log if m.startswith(("error", "pageerror", "warning", "request"))]
    assert bad == []
    bodies = pg.evaluate("window.animata.bodies")
    assert {"c0/head", "c1/head", "obstacle/0", "obstacle/1", "light/0", "light/1"} <= set(bodies)
    # the controls are there: play/pause, timeline, speed, follow camera; and the facts panel
    for sel in ("#play", "#scrub", "#speed", "#follow", "#facts"):
        assert pg.locator(sel).count() == 1, sel
    assert "generation" in pg.inner_text("#facts") and "fixture" in pg.inner_text("#facts")
    assert "body lengths/s" in pg.inner_text("#facts")
    # the rows docs/render.md promises, with the numbers of animata.render.facts
    from animata.render import facts
    want = facts(*world)
    rows = dict(zip(pg.locator("#facts .k").all_inner_texts(), pg.locator("#facts .v").all_inner_texts()))
    assert rows["creature"] == "fixture-salamander"
    assert rows["speed"] == f"{want['speed_bl_s']:.3f} body lengths/s"
    duty = next(v for k, v in rows.items() if k.startswith("duty factor"))
    assert duty.split() == [x for f, d in want["duty_factor"].items() for x in (f.removeprefix("foot_"), f"{d:.2f}")]


def test_seeking_puts_bodies_where_the_simulation_had_them(page, world):
    pg, _ = page
    model, traj = world
    names = ["c0/head", "c0/tail_1", "c0/leg_hr", "c1/tail_0", "obstacle/1"]
    for i in (0, 37, 90, 151, len(traj.time) - 1):
        t = float(traj.time[i] - traj.time[0])
        pg.evaluate(f"window.animata.setTime({t})")
        for name in names:
            got = np.array(pg.evaluate(f"window.animata.bodyWorldPosition({name!r})"))
            want = traj.xpos[i, model.body(name).id]
            assert np.abs(got - want).max() < 1e-3, (name, i, got, want)
    # seeking backwards works too (the clip is clamped at its end, not finished for good)
    pg.evaluate("window.animata.setTime(0.5)")
    got = np.array(pg.evaluate("window.animata.bodyWorldPosition('c0/head')"))
    assert np.abs(got - traj.xpos[30, model.body("c0/head").id]).max() < 1e-3
    light = np.array(pg.evaluate("window.animata.bodyWorldPosition('light/0')"))
    assert light == pytest.approx(traj.lights[0]["pos"], abs=1e-3)


def test_screenshot_shows_a_scene(page, tmp_path):
    import imageio.v3 as iio

    pg, _ = page
    pg.evaluate("window.animata.setTime(1.0)")
    pg.wait_for_timeout(200)
    shot = tmp_path / "shot.png"
    pg.screenshot(path=str(shot))
    img = iio.imread(shot)[..., :3].astype(float)
    assert img.shape[:2] == (600, 800)
    assert img.std() > 20.0
    assert len(np.unique(img.reshape(-1, 3)[::7], axis=0)) > 200
    # the creature (orange) is drawn near the middle of the view
    mid = img[150:450, 200:600]
    orange = (mid[..., 0] > 150) & (mid[..., 1] > 70) & (mid[..., 1] < 190) & (mid[..., 2] < 120)
    assert orange.sum() > 100


def test_playing_advances_time(page):
    pg, _ = page
    pg.evaluate("window.animata.setTime(0); window.animata.play()")
    # software GL on a loaded machine may take longer than a frame per second: wait for the
    # animation loop to move the timeline (up to 20 s) rather than for a fixed 600 ms
    try:
        pg.wait_for_function("Number(document.querySelector('#scrub').value) > 0", timeout=20000)
    finally:
        t = pg.evaluate("Number(document.querySelector('#scrub').value)")
        pg.evaluate("window.animata.pause()")
    assert t > 0
    # paused, the timeline stays where it is
    pg.wait_for_timeout(300)
    held = pg.evaluate("Number(document.querySelector('#scrub').value)")
    pg.wait_for_timeout(300)
    assert pg.evaluate("Number(document.querySelector('#scrub').value)") == held


def test_missing_bundle_is_a_clear_error(world, tmp_path, monkeypatch):
    monkeypatch.setattr(html_mod, "BUNDLE", tmp_path / "dist" / "viewer.js")
    model, traj = world
    with pytest.raises(ViewerNotBuilt, match="npm ci && npm run build"):
        write_html(model, traj, tmp_path / "v.html", glb=b"")


# ---------------------------------------------------------------- every pattern, every creature, the skin
@pytest.fixture(scope="module")
def multi(browser, tmp_path_factory):
    """A viewer of two 'patterns' (two really simulated replays of the fixture world) with skins."""
    model, traj0 = make_world(2.0, seed=0)
    _, traj1 = make_world(2.5, seed=1)
    traj1.meta["pattern"] = 3
    traj1.meta["pattern_name"] = "other"
    traj0.meta["pattern_fitness"], traj1.meta["pattern_fitness"] = 1234.5, -678.25  # each pattern's own V * L
    path = tmp_path_factory.mktemp("viewer_multi") / "viewer.html"
    write_html(model, traj0, path, patterns=[(model, traj0), (model, traj1)], skin=True)
    import base64
    import json
    import re
    text = path.read_text()
    data = json.loads(re.search(r'<script id="animata-data" type="application/json">(.*?)</script>', text,
                                re.S).group(1).replace("<\\/", "</"))
    glbs = []
    for i, s in enumerate(data["scenes"]):
        glbs.append(path.parent / f"scene{i}.glb")
        glbs[-1].write_bytes(base64.b64decode(s["glb"]))
    pg = browser.new_page(viewport={"width": 800, "height": 600})
    log = []
    pg.on("console", lambda m: log.append(f"{m.type}: {m.text}"))
    pg.on("pageerror", lambda e: log.append(f"pageerror: {e}"))
    pg.goto(path.as_uri())
    pg.wait_for_function("window.animata && (window.animata.ready || window.animata.error)", timeout=60000)
    pg.evaluate("window.__same_page = 41")
    yield pg, log, model, (traj0, traj1), glbs, data
    pg.close()


def test_the_pattern_selector_switches_without_reloading(multi):
    pg, log, model, trajs, _, data = multi
    assert pg.evaluate("window.animata.error") is None
    assert [s["label"] for s in data["scenes"]] == ["pattern 1", "pattern 3 (other)"]
    assert pg.evaluate("window.animata.patterns") == ["pattern 1", "pattern 3 (other)"]
    assert pg.locator("#pattern option").count() == 2
    head = model.body("c0/head").id
    for i in (1, 0, 1):
        pg.select_option("#pattern", str(i))  # the user's way: the selector
        pg.wait_for_function(f"window.animata.pattern === {i}", timeout=30000)
        traj = trajs[i]
        assert pg.evaluate("window.animata.duration") == pytest.approx(traj.time[-1] - traj.time[0], abs=1e-5)
        for f in (0, 45, len(traj.time) - 1):
            pg.evaluate(f"window.animata.setTime({float(traj.time[f] - traj.time[0])})")
            got = np.array(pg.evaluate("window.animata.bodyWorldPosition('c0/head')"))
            assert np.abs(got - traj.xpos[f, head]).max() < 1e-3, (i, f)
        rows = dict(zip(pg.locator("#facts .k").all_inner_texts(), pg.locator("#facts .v").all_inner_texts()))
        assert rows["pattern"] == str(traj.meta["pattern"])
        # the panel shows the shown pattern's own fitness term (4 significant digits), not the run's total
        assert float(rows["pattern fitness"]) == pytest.approx(traj.meta["pattern_fitness"], rel=1e-3)
    # the two replays really differ where the check looks, and the page was never reloaded
    assert np.abs(trajs[0].xpos[45, head] - trajs[1].xpos[45, head]).max() > 1e-3
    assert pg.evaluate("window.__same_page") == 41
    assert [m for m in log if m.startswith(("error", "pageerror", "warning"))] == []


def test_the_creature_selector_follows_and_marks_the_picked_creature(multi):
    pg, _, model, trajs, _, data = multi
    pg.evaluate("window.animata.selectPattern(0)")
    pg.wait_for_function("window.animata.pattern === 0")
    assert pg.locator("#creature option").count() == 2
    traj = trajs[0]
    pg.select_option("#creature", "1")
    assert pg.evaluate("window.animata.creature") == 1
    assert pg.evaluate("window.animata.followed()") == "c1/head"
    pg.evaluate("window.animata.setTime(1.0)")
    ring = pg.evaluate("(() => { const r = window.animata.three.ring; return [r.visible, r.position.x, -r.position.z]; })()")
    mid = traj.xpos[60, [model.body(n).id for n in ("c1/head", "c1/tail_0")]].mean(0)
    assert ring[0] is True and np.hypot(ring[1] - mid[0], ring[2] - mid[1]) < 1e-3
    rows = dict(zip(pg.locator("#facts .k").all_inner_texts(), pg.locator("#facts .v").all_inner_texts()))
    want = next(c for c in data["scenes"][0]["creatures"] if c["k"] == 1)
    assert rows["c1 speed"] == f"{want['speed_bl_s']:.3f} body lengths/s"
    # the panel's creature-1 speed is its own, not creature 0's
    assert want["speed_bl_s"] != data["scenes"][0]["creatures"][0]["speed_bl_s"]
    pg.select_option("#creature", "0")
    assert pg.evaluate("window.animata.followed()") == "c0/head"


def test_the_skinned_body_is_shown_and_follows_the_bodies(multi):
    """three.js skins the mesh (its own copy of the GPU's sum); a vertex bound to one body, in its
    middle, lands where MuJoCo's trajectory puts it within 1 mm at three times, in both patterns."""
    from test_render_gltf_skin import expected_position, rigid_probe_vertices
    from animata.render import creature_bodies
    import pygltflib
    pg, log, model, trajs, glbs, _ = multi
    for i in (0, 1):
        pg.evaluate(f"window.animata.selectPattern({i})")
        pg.wait_for_function(f"window.animata.pattern === {i}")
        assert pg.evaluate("window.animata.body") == "skinned"
        assert sorted(pg.evaluate("window.animata.skinned")) == [0, 1]
        assert pg.evaluate("window.animata.visibleMeshes(0)") == {"rigid": 0, "skinned": 1}
        traj = trajs[i]
        g = pygltflib.GLTF2().load(str(glbs[i]))
        blob = g.binary_blob()
        node = next(n for n in g.nodes if n.name == "skinned_c0")
        acc = g.accessors[g.meshes[node.mesh].primitives[0].attributes.POSITION]
        view = g.bufferViews[acc.bufferView]
        bind = np.frombuffer(blob, np.float32, acc.count * 3, view.byteOffset or 0).reshape(-1, 3).astype(float)
        probes = rigid_probe_vertices(model, glbs[i], 0)
        assert len(probes) == len(creature_bodies(model, 0))
        for t_s in (0.3, 0.9, 1.6):
            f = int(round(t_s * traj.fps))
            pg.evaluate(f"window.animata.setTime({float(traj.time[f] - traj.time[0])})")
            got = np.array(pg.evaluate(f"Object.entries({json_probes(probes)}).map(([b, v]) => "
                                       "window.animata.skinnedVertex(0, v))"))
            for (b, v), p in zip(probes.items(), got):
                assert np.linalg.norm(p - expected_position(model, traj, b, f, bind[v])) < 1e-3, (i, f, b)
    # rigid on request: the geoms come back, the skin goes
    pg.select_option("#body", "rigid")
    vis = pg.evaluate("window.animata.visibleMeshes(0)")
    assert vis["skinned"] == 0 and vis["rigid"] >= 10
    pg.select_option("#body", "skinned")
    assert [m for m in log if m.startswith(("error", "pageerror", "warning"))] == []


def json_probes(probes: dict) -> str:
    import json
    return json.dumps({str(b): v for b, v in probes.items()})


def test_screenshot_of_the_skinned_creature(multi, tmp_path):
    import imageio.v3 as iio
    pg, *_ = multi
    pg.evaluate("window.animata.selectPattern(0)")
    pg.wait_for_function("window.animata.pattern === 0")
    pg.evaluate("window.animata.setBody('skinned'); window.animata.setTime(1.0)")
    pg.wait_for_timeout(300)
    shot = tmp_path / "skin.png"
    pg.screenshot(path=str(shot))
    img = iio.imread(shot)[..., :3].astype(float)
    mid = img[150:450, 200:600]
    orange = (mid[..., 0] > 150) & (mid[..., 1] > 70) & (mid[..., 1] < 190) & (mid[..., 2] < 120)
    assert orange.sum() > 100  # the fixture creature's orange skin is drawn in the middle of the view
