"""The HTML viewer in a real browser: Debian's chromium, headless, driven by playwright (no downloads)."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from animata.render import html as html_mod
from animata.render.html import ViewerNotBuilt, write_html
from render_fixture import make_world

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
ARGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def world():
    return make_world(3.0, water=True)


@pytest.fixture(scope="module")
def page(world, tmp_path_factory):
    if CHROMIUM is None:
        pytest.skip("Debian chromium is not installed (apt-get install chromium)")
    if not html_mod.BUNDLE.is_file():
        pytest.fail(f"viewer bundle not built: {html_mod.BUNDLE} (npm ci && npm run build in animata/render/viewer)")
    sync_api = pytest.importorskip("playwright.sync_api")
    model, traj = world
    path = tmp_path_factory.mktemp("viewer") / "viewer.html"
    write_html(model, traj, path)
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        pg = browser.new_page(viewport={"width": 800, "height": 600})
        log = []
        pg.on("console", lambda m: log.append(f"{m.type}: {m.text}"))
        pg.on("pageerror", lambda e: log.append(f"pageerror: {e}"))
        pg.on("request", lambda r: log.append(f"request: {r.url}") if not r.url.startswith(("file:", "data:", "blob:")) else None)
        pg.goto(path.as_uri())
        pg.wait_for_function("window.animata && (window.animata.ready || window.animata.error)", timeout=30000)
        yield pg, log
        browser.close()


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
    pg.wait_for_timeout(600)
    t = pg.evaluate("Number(document.querySelector('#scrub').value)")
    pg.evaluate("window.animata.pause()")
    assert t > 0


def test_missing_bundle_is_a_clear_error(world, tmp_path, monkeypatch):
    monkeypatch.setattr(html_mod, "BUNDLE", tmp_path / "dist" / "viewer.js")
    model, traj = world
    with pytest.raises(ViewerNotBuilt, match="npm ci && npm run build"):
        write_html(model, traj, tmp_path / "v.html", glb=b"")
