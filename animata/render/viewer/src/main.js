// animata viewer: plays animata .glb files (embedded as base64 in the page) with three.js.
// Works from file:// with no network. Data: <script id="animata-data" type="application/json">
// {scenes: [{label, pattern, glb: base64, facts, lights: [{name, pos, brightness, rgb}],
//   creatures: [{k, root, rgb, speed_bl_s, distance_m}], water_surface_z}], initial: index,
//  far_light_m: number}. One scene per start pattern: the pattern selector switches between them
// without reloading the page (each glb is parsed once, when first shown). A world of several
// creatures gets a creature selector (the follow camera follows the one picked, a ring marks it,
// the panel gives its speed). A glb with skinned creatures shows them by default ("body:
// skinned"; "rigid" shows the rigid geoms instead). Test hook: window.animata (docs/render.md).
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

function fillFacts(panel, facts, creature) {
  panel.replaceChildren();
  const rows = [
    ['scenario', facts.scenario], ['pattern', facts.pattern], ['generation', facts.generation],
    ['fitness', typeof facts.fitness === 'number' ? facts.fitness.toPrecision(4) : facts.fitness],
    ['pattern fitness', typeof facts.pattern_fitness === 'number' ? facts.pattern_fitness.toPrecision(4) : undefined],
    ['creature', facts.creature], ['duration', facts.duration_s !== undefined ? `${facts.duration_s} s` : undefined],
    ['speed', facts.speed_bl_s !== undefined ? `${facts.speed_bl_s.toFixed(3)} body lengths/s` : undefined],
    [facts.duty_from_s ? `duty factor (t ≥ ${facts.duty_from_s} s)` : 'duty factor', facts.duty_factor
      ? Object.entries(facts.duty_factor).map(([k, v]) => `${k.replace(/^foot_/, '')} ${v.toFixed(2)}`).join('  ')
      : undefined],
  ];
  if (creature) {
    rows.push([`c${creature.k} speed`, creature.speed_bl_s !== null && creature.speed_bl_s !== undefined
      ? `${creature.speed_bl_s.toFixed(3)} body lengths/s` : undefined]);
    rows.push([`c${creature.k} distance`, creature.distance_m !== undefined ? `${creature.distance_m.toFixed(3)} m` : undefined]);
  }
  for (const [k, v] of rows) {
    if (v === undefined || v === null) continue;
    const r = el('div', { class: 'row' });
    r.append(el('span', { class: 'k' }, k), el('span', { class: 'v' }, String(v)));
    const def = (facts.definitions || {})[k === 'speed' ? 'speed_bl_s' : k.startsWith('duty') ? 'duty_factor' : ''];
    if (def) r.title = def;
    panel.append(r);
  }
}

function select(id, title, options) {
  const s = el('select', { id, title });
  for (const [value, label] of options) s.append(el('option', { value: String(value) }, label));
  return s;
}

function buildUI(data) {
  const panel = el('div', { id: 'facts' });
  const bar = el('div', { id: 'controls' });
  const play = el('button', { id: 'play', title: 'play / pause (space)' }, 'pause');
  const scrub = el('input', { id: 'scrub', type: 'range', min: '0', max: '1000', value: '0', step: '1' });
  const time = el('span', { id: 'time' }, '0.00 s');
  const speed = select('speed', 'playback speed', [0.1, 0.25, 0.5, 1, 2, 4].map((s) => [s, `${s}x`]));
  speed.value = '1';
  const followLabel = el('label', { title: 'camera follows the creature' });
  const follow = el('input', { id: 'follow', type: 'checkbox' });
  follow.checked = true;
  followLabel.append(follow, document.createTextNode(' follow'));
  bar.append(play, scrub, time, speed, followLabel);
  const ui = { panel, play, scrub, time, speed, follow };
  const scenes = data.scenes;
  if (scenes.length > 1) {
    ui.pattern = select('pattern', 'start pattern (switches without reloading)', scenes.map((s, i) => [i, s.label]));
    bar.append(ui.pattern);
  }
  const nCreatures = Math.max(...scenes.map((s) => (s.creatures || []).length));
  if (nCreatures > 1) {
    ui.creature = select('creature', 'the creature to follow and mark',
      scenes[data.initial].creatures.map((c) => [c.k, `creature ${c.k}`]));
    bar.append(ui.creature);
  }
  ui.body = select('body', 'skinned body or rigid geoms', [['skinned', 'body: skinned'], ['rigid', 'body: rigid']]);
  ui.body.style.display = 'none';
  bar.append(ui.body);
  document.body.append(panel, bar);
  return ui;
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
  if (!data.scenes) data.scenes = [{ label: 'pattern', glb: data.glb, facts: data.facts, lights: data.lights,
    creatures: [], follow: data.follow }];
  data.initial = data.initial || 0;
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

  const L = (data.scenes[data.initial].facts || {}).body_length_m || 0.5;
  const camera = new THREE.PerspectiveCamera(45, window.innerWidth / window.innerHeight, 0.03, 3000);
  const controls = new OrbitControls(camera, renderer.domElement);
  const ui = buildUI(data);
  const grid = makeGrid(40, 0.5, 0.012); // a 0.5 m grid on the floor, a little above the floor quad
  scene.add(grid);
  const ring = new THREE.Mesh(new THREE.RingGeometry(0.42 * L, 0.5 * L, 48),
    new THREE.MeshBasicMaterial({ color: 0xffffff, side: THREE.DoubleSide, transparent: true, opacity: 0.85,
      depthWrite: false }));
  ring.rotation.x = -Math.PI / 2;
  ring.visible = false;
  scene.add(ring);

  const parsed = new Map(); // scene index -> Promise of its prepared glTF (parsed once)
  let cur = null; // the scene on show
  let sceneIndex = data.initial;
  let creatureK = 0;
  let body = 'skinned';
  let t = 0;
  let playing = true;
  const here = new THREE.Vector3();
  const smooth = new THREE.Vector3();
  const lastTarget = new THREE.Vector3();

  function prepare(i) {
    if (!parsed.has(i)) {
      parsed.set(i, new Promise((resolve, reject) => {
        new GLTFLoader().parse(decodeBase64(data.scenes[i].glb), '', (gltf) => {
          const byName = new Map(); // MuJoCo body / light-site name -> object (three.js strips "/" from names)
          const rigid = new Map(); // creature k -> its rigid geom meshes
          const skins = new Map(); // creature k -> its skinned mesh
          const members = new Map(); // creature k -> its body objects
          gltf.scene.traverse((o) => {
            const u = o.userData || {};
            const n = u.mujoco_body || u.mujoco_site;
            if (n && !byName.has(n)) byName.set(n, o);
            if (u.kind === 'creature') {
              if (!members.has(u.creature)) members.set(u.creature, []);
              members.get(u.creature).push(o);
              o.traverse((c) => { if (c.isMesh) { if (!rigid.has(u.creature)) rigid.set(u.creature, []); rigid.get(u.creature).push(c); } });
            }
            if (u.kind === 'skinned' && o.isSkinnedMesh) {
              o.frustumCulled = false; // its bounds are the bind pose's; the creature walks away from it
              skins.set(u.creature, o);
            }
            if (o.isMesh && u.plane) { // planes sit under the grid and the water: push them back in depth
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
          // direction cues for lights (far ones are ~100 m away): an arrow from the creature towards
          // each light and, beyond far_light_m, a translucent ghost marker at that clamped distance
          const cues = (data.scenes[i].lights || []).map((lt) => {
            const color = new THREE.Color(...lt.rgb);
            const len = Math.max(0.4, 1.2 * L);
            const arrow = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), len, color,
              0.12 * len, 0.06 * len);
            const ghost = new THREE.Mesh(new THREE.SphereGeometry(0.08, 16, 8),
              new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.45 }));
            return { lt, pos: fromMuJoCo(lt.pos), arrow, ghost };
          });
          resolve({ index: i, info: data.scenes[i], gltf, byName, rigid, skins, members, mixer, action, cues,
            duration: clip ? clip.duration : 0 });
        }, (err) => reject(err));
      }));
    }
    return parsed.get(i);
  }

  function creatureInfo() {
    return cur ? (cur.info.creatures || []).find((c) => c.k === creatureK) : undefined;
  }

  function target() {
    const c = creatureInfo();
    return (c && cur.byName.get(c.root)) || cur.byName.get(cur.info.follow) || cur.gltf.scene;
  }

  function applyBody() {
    const skinned = body === 'skinned';
    for (const [k, meshes] of cur.rigid) {
      const hasSkin = cur.skins.has(k);
      for (const m of meshes) m.visible = !(skinned && hasSkin);
    }
    for (const m of cur.skins.values()) m.visible = skinned;
  }

  function apply(time) {
    if (!cur) return;
    t = Math.min(Math.max(time, 0), cur.duration);
    if (cur.action) {
      cur.action.enabled = true;
      cur.action.paused = false;
      cur.action.time = t;
      cur.mixer.update(0);
    }
    cur.gltf.scene.updateMatrixWorld(true);
    target().getWorldPosition(here);
    grid.position.set(Math.round(here.x / 0.5) * 0.5, 0.002, Math.round(here.z / 0.5) * 0.5); // world-fixed lines
    for (const c of cur.cues) {
      const dir = c.pos.clone().sub(here);
      const dist = dir.length();
      const flat = new THREE.Vector3(dir.x, 0, dir.z).normalize();
      c.arrow.position.copy(here).add(new THREE.Vector3(0, 0.05 + 0.2 * L, 0));
      c.arrow.setDirection(flat);
      c.ghost.visible = dist > farM;
      c.ghost.position.copy(here).addScaledVector(dir.normalize(), farM);
    }
    const many = (cur.info.creatures || []).length > 1;
    ring.visible = many;
    if (many) { // the picked creature's ring: around the middle of its bodies, just above the floor
      const mid = new THREE.Vector3();
      const parts = cur.members.get(creatureK) || [];
      const v = new THREE.Vector3();
      for (const o of parts) mid.add(o.getWorldPosition(v));
      if (parts.length) mid.divideScalar(parts.length);
      ring.position.set(mid.x, 0.004, mid.z);
    }
    ui.scrub.value = String(cur.duration > 0 ? Math.round((1000 * t) / cur.duration) : 0);
    ui.time.textContent = `${t.toFixed(2)} / ${cur.duration.toFixed(2)} s`;
  }

  function show(prepared) {
    if (cur) {
      scene.remove(cur.gltf.scene);
      for (const c of cur.cues) scene.remove(c.arrow, c.ghost);
    }
    cur = prepared;
    sceneIndex = cur.index;
    scene.add(cur.gltf.scene);
    for (const c of cur.cues) scene.add(c.arrow, c.ghost);
    const ks = (cur.info.creatures || []).map((c) => c.k);
    if (ks.length && !ks.includes(creatureK)) creatureK = ks[0];
    const c = creatureInfo();
    if (c) ring.material.color.setRGB(...c.rgb);
    ui.body.style.display = cur.skins.size ? '' : 'none';
    ui.body.value = body;
    applyBody();
    if (ui.pattern) ui.pattern.value = String(sceneIndex);
    if (ui.creature) ui.creature.value = String(creatureK);
    fillFacts(ui.panel, cur.info.facts || {}, ks.length > 1 ? c : undefined);
    apply(t);
  }

  async function selectPattern(i) {
    const prepared = await prepare(Number(i));
    show(prepared);
    renderer.render(scene, camera);
    return sceneIndex;
  }

  function selectCreature(k) {
    creatureK = Number(k);
    const c = creatureInfo();
    if (c) ring.material.color.setRGB(...c.rgb);
    fillFacts(ui.panel, cur.info.facts || {}, c);
    if (ui.creature) ui.creature.value = String(creatureK);
    apply(t);
    renderer.render(scene, camera);
    return creatureK;
  }

  function setBody(kind) {
    body = kind === 'rigid' ? 'rigid' : 'skinned';
    ui.body.value = body;
    applyBody();
    renderer.render(scene, camera);
    return body;
  }

  prepare(data.initial).then((first) => {
    show(first);
    // initial camera: behind and above the creature
    apply(0);
    smooth.copy(here);
    lastTarget.copy(here);
    const dist = Math.max(1.2, 2.8 * L);
    camera.position.copy(here).add(new THREE.Vector3(-0.8 * dist, 0.55 * dist, 0.8 * dist));
    controls.target.copy(here);
    controls.update();

    ui.play.onclick = () => {
      playing = !playing;
      if (playing && t >= cur.duration) apply(0);
      ui.play.textContent = playing ? 'pause' : 'play';
    };
    ui.scrub.oninput = () => { apply((Number(ui.scrub.value) / 1000) * cur.duration); };
    if (ui.pattern) ui.pattern.onchange = () => { selectPattern(ui.pattern.value); };
    if (ui.creature) ui.creature.onchange = () => { selectCreature(ui.creature.value); };
    ui.body.onchange = () => { setBody(ui.body.value); };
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
      if (playing && cur.duration > 0) {
        let nt = t + dt * Number(ui.speed.value);
        if (nt > cur.duration) nt = 0; // loop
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

    const hook = {
      ready: true,
      get duration() { return cur.duration; },
      get facts() { return cur.info.facts; },
      get bodies() { return [...cur.byName.keys()]; },
      get pattern() { return sceneIndex; },
      get creature() { return creatureK; },
      get body() { return body; },
      get skinned() { return [...cur.skins.keys()]; },
      patterns: data.scenes.map((s) => s.label),
      three: { scene, camera, renderer, controls, grid, ring },
      setTime(time) { playing = false; ui.play.textContent = 'play'; apply(time); renderer.render(scene, camera); return t; },
      play() { playing = true; ui.play.textContent = 'pause'; },
      pause() { playing = false; ui.play.textContent = 'play'; },
      selectPattern,
      selectCreature,
      setBody,
      followed() { const c = creatureInfo(); return c ? c.root : cur.info.follow; },
      bodyWorldPosition(name) {
        const o = cur.byName.get(name);
        if (!o) throw new Error(`no body named ${name}`);
        cur.gltf.scene.updateMatrixWorld(true);
        return toMuJoCo(o.getWorldPosition(new THREE.Vector3()));
      },
      // vertex i of creature k's skinned mesh as three.js skins it (CPU copy of the GPU's sum), MuJoCo world
      skinnedVertex(k, i) {
        const m = cur.skins.get(k);
        if (!m) throw new Error(`no skinned creature ${k}`);
        cur.gltf.scene.updateMatrixWorld(true);
        const v = m.getVertexPosition(i, new THREE.Vector3());
        return toMuJoCo(m.localToWorld(v));
      },
      visibleMeshes(k) {
        const rigid = (cur.rigid.get(k) || []).filter((m) => m.visible).length;
        const skin = cur.skins.has(k) && cur.skins.get(k).visible ? 1 : 0;
        return { rigid, skinned: skin };
      },
    };
    Object.defineProperties(window.animata, Object.getOwnPropertyDescriptors(hook)); // keeps the getters live
  }).catch((err) => {
    window.animata.error = String(err && err.message ? err.message : err);
    console.error('animata viewer: cannot load the glTF:', err);
  });
}

if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', start);
else start();
