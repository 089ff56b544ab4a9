// animata viewer: plays an animata .glb (embedded as base64 in the page) with three.js.
// Works from file:// with no network. Data: <script id="animata-data" type="application/json">
// {glb: base64, facts: {...}, lights: [{name, pos, brightness, rgb}], follow: body name,
//  far_light_m: number}. Test hook: window.animata (see README in docs/render.md).
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

window.animata = { ready: false, error: null };

function decodeBase64(b64) {
  const bin = atob(b64);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out.buffer;
}

// glTF Y-up world -> MuJoCo Z-up world (the root node maps MuJoCo (x, y, z) to (x, z, -y)).
const toMuJoCo = (v) => [v.x, -v.z, v.y];
const fromMuJoCo = (p) => new THREE.Vector3(p[0], p[2], -p[1]);

function el(tag, attrs = {}, text = '') {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text) e.textContent = text;
  return e;
}

function buildUI(facts) {
  const panel = el('div', { id: 'facts' });
  const rows = [
    ['scenario', facts.scenario], ['pattern', facts.pattern], ['generation', facts.generation],
    ['fitness', typeof facts.fitness === 'number' ? facts.fitness.toPrecision(4) : facts.fitness],
    ['creature', facts.creature], ['duration', facts.duration_s !== undefined ? `${facts.duration_s} s` : undefined],
    ['speed', facts.speed_bl_s !== undefined ? `${facts.speed_bl_s.toFixed(3)} body lengths/s` : undefined],
    [facts.duty_from_s ? `duty factor (t ≥ ${facts.duty_from_s} s)` : 'duty factor', facts.duty_factor
      ? Object.entries(facts.duty_factor).map(([k, v]) => `${k.replace(/^foot_/, '')} ${v.toFixed(2)}`).join('  ')
      : undefined],
  ];
  for (const [k, v] of rows) {
    if (v === undefined || v === null) continue;
    const r = el('div', { class: 'row' });
    r.append(el('span', { class: 'k' }, k), el('span', { class: 'v' }, String(v)));
    const def = (facts.definitions || {})[k === 'speed' ? 'speed_bl_s' : k.startsWith('duty') ? 'duty_factor' : ''];
    if (def) r.title = def;
    panel.append(r);
  }
  const bar = el('div', { id: 'controls' });
  const play = el('button', { id: 'play', title: 'play / pause (space)' }, 'pause');
  const scrub = el('input', { id: 'scrub', type: 'range', min: '0', max: '1000', value: '0', step: '1' });
  const time = el('span', { id: 'time' }, '0.00 s');
  const speed = el('select', { id: 'speed', title: 'playback speed' });
  for (const s of [0.1, 0.25, 0.5, 1, 2, 4]) {
    const o = el('option', { value: String(s) }, `${s}x`);
    if (s === 1) o.selected = true;
    speed.append(o);
  }
  const followLabel = el('label', { title: 'camera follows the creature' });
  const follow = el('input', { id: 'follow', type: 'checkbox' });
  follow.checked = true;
  followLabel.append(follow, document.createTextNode(' follow'));
  bar.append(play, scrub, time, speed, followLabel);
  document.body.append(panel, bar);
  return { play, scrub, time, speed, follow };
}

// A floor grid made of thin quads, not GL lines: software rasterisers drop long lines that leave
// the viewport, so line grids vanish in headless browsers.
function makeGrid(size, step, width) {
  const pos = [];
  const h = size / 2;
  const w = width / 2;
  for (let v = -h; v <= h + 1e-9; v += step) {
    pos.push(v - w, 0, -h, v + w, 0, -h, v + w, 0, h, v - w, 0, -h, v + w, 0, h, v - w, 0, h);
    pos.push(-h, 0, v - w, -h, 0, v + w, h, 0, v + w, -h, 0, v - w, h, 0, v + w, h, 0, v - w);
  }
  const geo = new THREE.BufferGeometry();
  geo.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  const mat = new THREE.MeshBasicMaterial({ color: 0x222222, transparent: true, opacity: 0.35, side: THREE.DoubleSide,
    depthWrite: false });
  return new THREE.Mesh(geo, mat);
}

function start() {
  const data = JSON.parse(document.getElementById('animata-data').textContent);
  const facts = data.facts || {};
  const farM = data.far_light_m || 4.0;
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(window.innerWidth, window.innerHeight);
  document.body.append(renderer.domElement);

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xbfd4e6);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x445566, 1.1));
  const sun = new THREE.DirectionalLight(0xffffff, 1.4);
  sun.position.set(3, 8, 4);
  scene.add(sun);
  scene.add(sun.target);

  const L = facts.body_length_m || 0.5;
  const camera = new THREE.PerspectiveCamera(45, window.innerWidth / window.innerHeight, 0.03, 3000);
  const controls = new OrbitControls(camera, renderer.domElement);
  const ui = buildUI(facts);

  new GLTFLoader().parse(decodeBase64(data.glb), '', (gltf) => {
    scene.add(gltf.scene);
    const byName = new Map(); // MuJoCo body / light-site name -> object (three.js strips "/" from names)
    gltf.scene.traverse((o) => {
      const n = o.userData && (o.userData.mujoco_body || o.userData.mujoco_site);
      if (n && !byName.has(n)) byName.set(n, o);
    });
    gltf.scene.traverse((o) => { // planes sit under the grid and the water: push them back in depth
      if (o.isMesh && o.userData.plane) {
        o.material.polygonOffset = true;
        o.material.polygonOffsetFactor = 2;
        o.material.polygonOffsetUnits = 2;
      }
    });
    const mixer = new THREE.AnimationMixer(gltf.scene);
    const clip = gltf.animations[0];
    const action = clip ? mixer.clipAction(clip) : null;
    if (action) {
      action.setLoop(THREE.LoopOnce, 1);
      action.clampWhenFinished = true;
      action.play();
    }
    const duration = clip ? clip.duration : 0;
    const target = byName.get(data.follow) || gltf.scene;

    // Grid on the floor for a sense of motion (0.5 m cells), a little above the floor quad.
    const grid = makeGrid(40, 0.5, 0.012);
    scene.add(grid);

    // Direction cues for lights (far ones are ~100 m away): an arrow from the creature towards each
    // light and, beyond far_light_m, a translucent ghost marker at that clamped distance.
    const cues = (data.lights || []).map((lt) => {
      const color = new THREE.Color(...lt.rgb);
      const arrow = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), Math.max(0.4, 1.2 * L),
        color, 0.12 * Math.max(0.4, 1.2 * L), 0.06 * Math.max(0.4, 1.2 * L));
      const ghost = new THREE.Mesh(new THREE.SphereGeometry(0.08, 16, 8),
        new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.45 }));
      scene.add(arrow, ghost);
      return { lt, pos: fromMuJoCo(lt.pos), arrow, ghost };
    });


    let t = 0;
    let playing = true;
    const here = new THREE.Vector3();
    const smooth = new THREE.Vector3();
    const lastTarget = new THREE.Vector3();

    function apply(time) {
      t = Math.min(Math.max(time, 0), duration);
      if (action) {
        action.enabled = true;
        action.paused = false;
        action.time = t;
        mixer.update(0);
      }
      gltf.scene.updateMatrixWorld(true);
      target.getWorldPosition(here);
      grid.position.set(Math.round(here.x / 0.5) * 0.5, 0.002, Math.round(here.z / 0.5) * 0.5); // world-fixed lines
      for (const c of cues) {
        const dir = c.pos.clone().sub(here);
        const dist = dir.length();
        const flat = new THREE.Vector3(dir.x, 0, dir.z).normalize();
        c.arrow.position.copy(here).add(new THREE.Vector3(0, 0.05 + 0.2 * L, 0));
        c.arrow.setDirection(flat);
        c.ghost.visible = dist > farM;
        c.ghost.position.copy(here).addScaledVector(dir.normalize(), farM);
      }
      ui.scrub.value = String(duration > 0 ? Math.round((1000 * t) / duration) : 0);
      ui.time.textContent = `${t.toFixed(2)} / ${duration.toFixed(2)} s`;
    }

    // initial camera: behind and above the creature
    apply(0);
    smooth.copy(here);
    lastTarget.copy(here);
    const dist = Math.max(1.2, 2.8 * L);
    camera.position.copy(here).add(new THREE.Vector3(-0.8 * dist, 0.55 * dist, 0.8 * dist));
    controls.target.copy(here);
    controls.update();

    ui.play.onclick = () => { playing = !playing; if (playing && t >= duration) apply(0); ui.play.textContent = playing ? 'pause' : 'play'; };
    ui.scrub.oninput = () => { apply((Number(ui.scrub.value) / 1000) * duration); };
    window.addEventListener('keydown', (e) => { if (e.code === 'Space') { ui.play.onclick(); e.preventDefault(); } });
    window.addEventListener('resize', () => {
      camera.aspect = window.innerWidth / window.innerHeight;
      camera.updateProjectionMatrix();
      renderer.setSize(window.innerWidth, window.innerHeight);
    });

    let last = performance.now();
    function frame(now) {
      const dt = Math.min(0.1, (now - last) / 1000);
      last = now;
      if (playing && duration > 0) {
        let nt = t + dt * Number(ui.speed.value);
        if (nt > duration) nt = 0; // loop
        apply(nt);
      }
      if (ui.follow.checked) {
        smooth.lerp(here, 1 - Math.exp(-dt / 0.4));
        const delta = smooth.clone().sub(lastTarget);
        camera.position.add(delta);
        controls.target.add(delta);
        lastTarget.copy(smooth);
      } else {
        lastTarget.copy(smooth);
      }
      controls.update();
      renderer.render(scene, camera);
      requestAnimationFrame(frame);
    }
    requestAnimationFrame(frame);

    Object.assign(window.animata, {
      ready: true,
      duration,
      facts,
      bodies: [...byName.keys()],
      three: { scene, camera, renderer, controls, grid },
      setTime(time) { playing = false; ui.play.textContent = 'play'; apply(time); renderer.render(scene, camera); return t; },
      play() { playing = true; ui.play.textContent = 'pause'; },
      pause() { playing = false; ui.play.textContent = 'play'; },
      bodyWorldPosition(name) {
        const o = byName.get(name);
        if (!o) throw new Error(`no body named ${name}`);
        gltf.scene.updateMatrixWorld(true);
        return toMuJoCo(o.getWorldPosition(new THREE.Vector3()));
      },
    });
  }, (err) => {
    window.animata.error = String(err && err.message ? err.message : err);
    console.error('animata viewer: cannot load the glTF:', err);
  });
}

if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', start);
else start();
