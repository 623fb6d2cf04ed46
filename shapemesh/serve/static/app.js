// The page of `shapemesh serve`: one session, the mesh in three.js, drag steps through the JSON API.
// Plain ES modules, no build step; three.js is vendored under /static/vendor/three.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const LO = 0.8, HI = 1.25;                       // the stretch legend's ends (constrain's max_stretch 1.25)

const state = { session: null, mesh: null, result: null, about: null, picked: null, busy: false,
                pending: null, explore: null };
window.shapemesh = state;                        // for scripts and the browser test

// -- the scene ------------------------------------------------------------------------------------------
const view = $('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xf4f4f2);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1e5);
camera.up.set(0, 0, 1);                          // the designer's up: z
const controls = new OrbitControls(camera, renderer.domElement);
controls.mouseButtons = { LEFT: null, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.ROTATE };
scene.add(new THREE.HemisphereLight(0xffffff, 0x888877, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(1, -2, 3);
scene.add(sun);

let surface, edges, points, handle, pins;
const geometry = new THREE.BufferGeometry();
const edgeGeometry = new THREE.BufferGeometry();
const pointGeometry = new THREE.BufferGeometry();

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);

function frame() { renderer.render(scene, camera); requestAnimationFrame(frame); }

// -- talking to the service -----------------------------------------------------------------------------
async function api(method, path, body) {
  const r = await fetch(path, { method, headers: body ? { 'Content-Type': 'application/json' } : {},
                                body: body ? JSON.stringify(body) : undefined });
  const data = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
  if (!r.ok) throw new Error(data.error || `HTTP ${r.status}`);
  return data;
}

function showError(e) {
  $('error').hidden = !e;
  $('error').textContent = e ? String(e.message || e) : '';
}

// -- drawing a result -------------------------------------------------------------------------------------
function stretchColour(s, c) {
  // blue below 1 (shorter), red above (longer), grey at 1; saturated at the legend's ends
  const t = s >= 1 ? Math.min((s - 1) / (HI - 1), 1) : -Math.min((1 - s) / (1 - LO), 1);
  if (t >= 0) c.setRGB(0.35 + 0.65 * t, 0.35 * (1 - t), 0.35 * (1 - t));
  else c.setRGB(0.35 * (1 + t), 0.35 * (1 + t), 0.35 - 0.65 * t);
  return c;
}

function drawLegend() {
  const g = $('legend').getContext('2d'), w = $('legend').width, c = new THREE.Color();
  for (let x = 0; x < w; x++) {
    const s = x < w / 2 ? LO + (1 - LO) * (x / (w / 2)) : 1 + (HI - 1) * ((x - w / 2) / (w / 2));
    stretchColour(s, c);
    g.fillStyle = `rgb(${255 * c.r},${255 * c.g},${255 * c.b})`;
    g.fillRect(x, 0, 1, 14);
  }
}

function buildMesh(mesh) {
  for (const o of [surface, edges, points, handle, pins]) if (o) scene.remove(o);
  const nv = mesh.vertices.length;
  geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * nv), 3));
  const tri = [];
  for (const [a, b, c, d] of mesh.faces) tri.push(a, b, c, a, c, d);
  geometry.setIndex(tri);
  surface = new THREE.Mesh(geometry, new THREE.MeshStandardMaterial({ color: 0xd8d2c4, side: THREE.DoubleSide,
    roughness: 0.8, polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1 }));
  edgeGeometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6 * mesh.edges.length), 3));
  edgeGeometry.setAttribute('color', new THREE.BufferAttribute(new Float32Array(6 * mesh.edges.length), 3));
  edges = new THREE.LineSegments(edgeGeometry, new THREE.LineBasicMaterial({ vertexColors: true }));
  pointGeometry.setAttribute('position', geometry.getAttribute('position'));
  points = new THREE.Points(pointGeometry, new THREE.PointsMaterial({ color: 0x333333, size: 5,
                                                                        sizeAttenuation: false }));
  const V = mesh.vertices.map((v) => new THREE.Vector3(...v));
  const box = new THREE.Box3().setFromPoints(V), size = box.getSize(new THREE.Vector3()).length();
  state.size = size;
  handle = new THREE.Mesh(new THREE.SphereGeometry(0.012 * size, 16, 12),
                          new THREE.MeshBasicMaterial({ color: 0xff8800 }));
  handle.visible = false;
  pins = new THREE.Group();
  scene.add(surface, edges, points, handle, pins);
  const centre = box.getCenter(new THREE.Vector3());
  controls.target.copy(centre);
  camera.position.copy(centre).add(new THREE.Vector3(0.9, -1.3, 0.8).multiplyScalar(size));
  camera.near = size / 100; camera.far = size * 100;
  camera.updateProjectionMatrix();
  controls.update();
}

function showResult(result) {
  state.result = result;
  const V = result.vertices, pos = geometry.getAttribute('position');
  for (let i = 0; i < V.length; i++) pos.setXYZ(i, V[i][0], V[i][1], V[i][2]);
  pos.needsUpdate = true;
  geometry.computeVertexNormals();
  geometry.computeBoundingSphere();
  const ep = edgeGeometry.getAttribute('position'), ec = edgeGeometry.getAttribute('color'), c = new THREE.Color();
  state.mesh.edges.forEach(([a, b], k) => {
    ep.setXYZ(2 * k, ...V[a]); ep.setXYZ(2 * k + 1, ...V[b]);
    stretchColour(result.stretch[k], c);
    ec.setXYZ(2 * k, c.r, c.g, c.b); ec.setXYZ(2 * k + 1, c.r, c.g, c.b);
  });
  ep.needsUpdate = ec.needsUpdate = true;
  pins.clear();
  const pinGeometry = new THREE.SphereGeometry(0.008 * state.size, 10, 8);
  const pinMaterial = new THREE.MeshBasicMaterial({ color: 0x1a7f37 });
  for (const e of result.constraints.constraints)
    if (e.kind === 'point' && e.vertices) for (const i of e.vertices) {
      const p = new THREE.Mesh(pinGeometry, pinMaterial); p.position.set(...V[i]); pins.add(p);
    }
  if (state.picked !== null) {
    handle.position.set(...V[state.picked]);
    $('picked').textContent = `picked vertex ${state.picked} (${V[state.picked].map((x) => x.toFixed(3)).join(', ')})`;
  }
  const st = $('status');
  st.textContent = result.status_line;
  st.dataset.status = result.status;
  $('undo').disabled = result.undo === 0;
  $('redo').disabled = result.redo === 0;
  $('doc').value = JSON.stringify(result.constraints, null, 1);
  syncToggles(result.constraints);
}

// -- picking and dragging ----------------------------------------------------------------------------------
const ray = new THREE.Raycaster(), mouse = new THREE.Vector2();
let drag = null;

function pointer(e) {
  const r = renderer.domElement.getBoundingClientRect();
  mouse.set(((e.clientX - r.left) / r.width) * 2 - 1, -((e.clientY - r.top) / r.height) * 2 + 1);
  ray.setFromCamera(mouse, camera);
}

function pick(e) {
  // the surface under the pointer, then the nearest corner of the quad hit
  pointer(e);
  const hit = ray.intersectObject(surface)[0];
  if (!hit) return null;
  const V = state.result.vertices, q = [hit.face.a, hit.face.b, hit.face.c];
  let best = null, d = Infinity;
  for (const i of q) {
    const di = hit.point.distanceTo(new THREE.Vector3(...V[i]));
    if (di < d) { d = di; best = i; }
  }
  return best;
}

function selection(i) {
  const mode = document.querySelector('input[name=pick]:checked').value, g = state.mesh.grid;
  if (mode === 'vertex') return { vertices: [i] };
  const lines = mode === 'row' ? g.rows : g.columns, k = lines.findIndex((l) => l.includes(i));
  return mode === 'row' ? { row: k } : { column: k };
}

renderer.domElement.addEventListener('pointerdown', (e) => {
  if (e.button !== 0 || !state.result) return;
  const i = pick(e);
  if (i === null) return;
  state.picked = i;
  const p = new THREE.Vector3(...state.result.vertices[i]);
  handle.position.copy(p); handle.visible = true;
  $('picked').textContent = `picked vertex ${i} (${p.toArray().map((x) => x.toFixed(3)).join(', ')})`;
  const normal = camera.getWorldDirection(new THREE.Vector3());
  drag = { i, start: p.clone(), sent: p.clone(), plane: new THREE.Plane().setFromNormalAndCoplanarPoint(normal, p),
           select: selection(i) };
  renderer.domElement.setPointerCapture(e.pointerId);
  syncToggles(state.result.constraints);
});

renderer.domElement.addEventListener('pointermove', (e) => {
  if (!drag) return;
  pointer(e);
  let p = new THREE.Vector3();
  if (e.shiftKey) {  // along the up axis only: the point of the vertical line nearest the pointer's ray
    const line = new THREE.Ray(drag.start.clone(), new THREE.Vector3(0, 0, 1));
    const onRay = new THREE.Vector3();
    ray.ray.distanceSqToSegment(drag.start.clone().addScaledVector(line.direction, -1e3 * state.size),
                                drag.start.clone().addScaledVector(line.direction, 1e3 * state.size), onRay, p);
  } else if (!ray.ray.intersectPlane(drag.plane, p)) return;
  handle.position.copy(p);
  queueMove(p.clone());
});

renderer.domElement.addEventListener('pointerup', () => {
  if (drag) { drag.done = true; state.pending = state.pending || { drag, p: null }; flush(); }
  drag = null;
});

function queueMove(p) {
  state.pending = { drag, p };
  flush();
}

async function flush() {
  // one request in flight; the newest target waits, older ones are dropped (the drag follows the solver)
  if (state.busy || !state.pending) return;
  const { drag: d, p } = state.pending;
  state.pending = null;
  state.busy = true;
  try {
    let result;
    if (p === null) {  // the drag ended: the last step solved fully
      result = await api('POST', `/api/sessions/${state.session}/settle`);
    } else {
      const body = d.select.vertices ? { vertices: d.select.vertices, to: p.toArray(), drag: true }
                                     : { ...d.select, by: p.clone().sub(d.sent).toArray(), drag: true };
      result = await api('POST', `/api/sessions/${state.session}/move`, body);
      d.sent.copy(p);
      if (d.done && !state.pending) state.pending = { drag: d, p: null };  // released meanwhile: settle next
    }
    showError(null);
    showResult(result);
  } catch (e) { showError(e); }
  state.busy = false;
  if (state.pending) flush();
}

// -- the side panel ---------------------------------------------------------------------------------------
function rowPlane(ids) {
  // the vertical plane through a row's end points (normal horizontal, across the row)
  const V = state.result.vertices, a = V[ids[0]], b = V[ids[ids.length - 1]];
  let n = [-(b[1] - a[1]), b[0] - a[0], 0];
  const l = Math.hypot(n[0], n[1]) || 1;
  n = [n[0] / l, n[1] / l, 0];
  return { normal: n, offset: n[0] * a[0] + n[1] * a[1] };
}

const TAGS = {  // each toggle's entries carry a tag in their selection, so a toggle finds its own entries
  ground: (doc) => {
    const g = state.mesh.grid, V = state.result.vertices, M = g.rows.length - 1;
    // the supports: the corners at the lowest level (to a millionth of the mesh's size), on that level
    const corners = [g.rows[0][0], g.rows[0][g.rows[0].length - 1], g.rows[M][0], g.rows[M][g.rows[M].length - 1]];
    const z = Math.min(...corners.map((i) => V[i][2]));
    const low = corners.filter((i) => V[i][2] - z <= 1e-6 * state.size);
    return [{ kind: 'plane', vertices: low, axis: 'z', offset: z }];
  },
  rowplanes: () => {
    const g = state.mesh.grid, M = g.rows.length - 1;
    return [0, M].map((r) => ({ kind: 'plane', row: r, ...rowPlane(g.rows[r]) }));
  },
  colplanes: () => {
    const g = state.mesh.grid, N = g.columns.length - 1;
    return [0, N].map((c) => ({ kind: 'plane', column: c, ...rowPlane(g.columns[c]) }));
  },
  pickedplane: () => {
    if (state.picked === null) return [];
    const g = state.mesh.grid, r = g.rows.findIndex((l) => l.includes(state.picked));
    return [{ kind: 'plane', row: r, ...rowPlane(g.rows[r]) }];
  },
  planar: () => [{ kind: 'planar', faces: 'all' }],
};
const owned = {};  // toggle -> its entries (JSON text), to find them in the document again

function syncToggles(doc) {
  const texts = new Set(doc.constraints.map((e) => JSON.stringify(e)));
  for (const id of Object.keys(TAGS)) {
    $(id).checked = !!owned[id] && owned[id].every((t) => texts.has(t));
    $(id).disabled = id === 'planar' ? !state.about.kinds.includes('planar') :
                     id === 'pickedplane' ? state.picked === null && !$(id).checked : false;
  }
}

async function putDocument(doc) {
  try {
    showResult(await api('PUT', `/api/sessions/${state.session}/constraints`, doc));
    showError(null);
  } catch (e) { showError(e); }
}

for (const id of Object.keys(TAGS)) {
  $(id).addEventListener('change', async (e) => {
    const doc = structuredClone(state.result.constraints);
    if (e.target.checked) {
      const entries = TAGS[id](doc);
      owned[id] = entries.map((x) => JSON.stringify(x));
      doc.constraints.push(...entries);
    } else {
      const mine = new Set(owned[id] || []);
      doc.constraints = doc.constraints.filter((x) => !mine.has(JSON.stringify(x)));
      delete owned[id];
    }
    await putDocument(doc);
  });
}

$('unpin').addEventListener('click', () => {
  const doc = structuredClone(state.result.constraints);
  doc.constraints = doc.constraints.filter((e) => e.kind !== 'point');
  putDocument(doc);
});
$('applydoc').addEventListener('click', () => {
  try { putDocument(JSON.parse($('doc').value)); } catch (e) { showError(e); }
});
for (const [id, verb] of [['undo', 'undo'], ['redo', 'redo']])
  $(id).addEventListener('click', async () => {
    try { showResult(await api('POST', `/api/sessions/${state.session}/${verb}`)); showError(null); }
    catch (e) { showError(e); }
  });
window.addEventListener('keydown', (e) => {
  if ((e.ctrlKey || e.metaKey) && e.key.toLowerCase() === 'z') $(e.shiftKey ? 'redo' : 'undo').click();
});

// -- the learned space's sliders ------------------------------------------------------------------------------
async function setupExplore() {
  if (!state.about.model) return;
  $('explore').hidden = false;
  try {
    const ex = await api('GET', `/api/sessions/${state.session}/explore?directions=4&steps=2`);
    state.explore = ex;
    const box = $('sliders');
    box.innerHTML = '';
    ex.vertices.forEach((_, k) => {
      const label = document.createElement('label');
      label.innerHTML = `direction ${k + 1} <input type="range" min="-2" max="2" step="0.05" value="0" data-k="${k}">`;
      box.appendChild(label);
    });
    box.querySelectorAll('input').forEach((s) => s.addEventListener('input', blendExplore));
  } catch (e) { showError(e); }
}

function blendExplore() {
  // each slider walks its direction through explore's meshes (linear between steps); several sliders add
  // their displacements from the design
  const ex = state.explore, S = (ex.t.length - 1) / 2, base = ex.vertices[0][S];
  const V = base.map((v) => v.slice());
  document.querySelectorAll('#sliders input').forEach((s) => {
    const k = +s.dataset.k, x = +s.value + S, j = Math.min(Math.floor(x), 2 * S - 1), f = x - j;
    const A = ex.vertices[k][j], B = ex.vertices[k][j + 1];
    for (let i = 0; i < V.length; i++) for (let c = 0; c < 3; c++)
      V[i][c] += (1 - f) * A[i][c] + f * B[i][c] - base[i][c];
  });
  const pos = geometry.getAttribute('position');
  V.forEach((v, i) => pos.setXYZ(i, ...v));
  pos.needsUpdate = true;
  geometry.computeVertexNormals();
  state.blended = V;
}

$('useshape').addEventListener('click', async () => {
  if (!state.blended) return;
  try {
    const s = await api('PUT', `/api/sessions/${state.session}/mesh`,
                        { vertices: state.blended, faces: state.mesh.faces, name: state.mesh.name,
                          keep_constraints: true });
    start(s);
    state.blended = null;
  } catch (e) { showError(e); }
});

// -- start -----------------------------------------------------------------------------------------------
function start(s) {
  state.session = s.session;
  state.mesh = s.mesh;
  $('meshname').textContent = `${s.mesh.name} · ${s.mesh.grid.label}`;
  const base = `/api/sessions/${s.session}`;
  $('saveobj').href = `${base}/mesh.obj`; $('save3dm').href = `${base}/mesh.3dm`;
  $('savedoc').href = `${base}/constraints.json`;
  buildMesh(s.mesh);
  showResult(s.result);
  setupExplore();
}

async function main() {
  resize();
  drawLegend();
  frame();
  state.about = await api('GET', '/api');
  try {
    start(await api('POST', '/api/sessions'));
  } catch (e) {
    $('status').textContent = 'no mesh: open the page of a service started with a mesh (shapemesh serve MESH.obj)';
    $('status').dataset.status = 'error';
    showError(e);
  }
  state.ready = true;
}

// for scripts and the browser test: where vertex i is on the screen, in page pixels
window.shapemeshScreen = (i) => {
  const v = new THREE.Vector3(...state.result.vertices[i]).project(camera);
  const r = renderer.domElement.getBoundingClientRect();
  return [r.left + (v.x + 1) / 2 * r.width, r.top + (1 - v.y) / 2 * r.height];
};

main();
