// dapple.js - the page of GET /: plain JavaScript, no framework, and every
// request goes to the page's own origin (relative URLs), JSON bodies as
// application/json. The scene list and its statistics; render parameters; an
// orbit camera (drag to turn, wheel to zoom) that re-renders small while it
// moves and full once it rests; full renders as async jobs with progress and
// cancel; ordinary and prefiltered side by side with their times and the RMSE
// between them; a scene description posted from a file.
'use strict';

const $ = (id) => document.getElementById(id);
const PREVIEW_DIVISOR = 4;   // a moving camera renders at a quarter of each side...
const PREVIEW_RAYS = 2;      // ...with few rays and one camera sample
const REST_MS = 250;         // the camera is still this long: render in full
const POLL_MS = 100;         // job polling period
const ORBIT_RAD_PER_PX = 0.01;
const MAX_ELEVATION = 85 * Math.PI / 180;

const st = {
  scene: null,        // the selected scene's summary
  cam: null,          // orbit state {look, r, az, el, fov}
  job: null,          // the full render in flight: {id, cancelled}
  previewBusy: false, // one preview at a time; moves during it ask for another
  previewAgain: false,
  restTimer: 0,
  drag: null,
};

function headers(extra) {
  const h = Object.assign({}, extra || {});
  const t = $('token').value.trim();
  if (t) h.Authorization = 'Bearer ' + t;
  return h;
}

// fetch on this origin; a non-2xx answer throws an Error with the API's code and message.
async function api(method, path, body, type, signal) {
  const opts = { method, headers: headers(), signal };
  if (body !== undefined) {
    opts.body = body;
    opts.headers['Content-Type'] = type || 'application/json';
  }
  const r = await fetch(path, opts);
  if (!r.ok) {
    let msg = String(r.status);
    try {
      const j = await r.json();
      msg = r.status + ' ' + j.error.code + ': ' + j.error.message;
    } catch (e) { /* not the API's error body */ }
    throw new Error(msg);
  }
  return r;
}

const sleep = (ms) => new Promise((res) => setTimeout(res, ms));

function say(id, text, isError) {
  const el = $(id);
  el.textContent = text;
  el.className = 'msg' + (isError ? ' err' : '');
}

// ---- scenes ----

function sceneRef(s) { return s.name || s.id; }

async function loadScenes() {
  let list;
  try {
    list = (await (await api('GET', '/v1/scenes')).json()).scenes;
  } catch (e) {
    say('scenemsg', 'scene list: ' + e.message, true);
    return [];
  }
  const tb = $('scenes').tBodies[0];
  tb.textContent = '';
  const sel = $('scene');
  const cur = sel.value;
  sel.textContent = '';
  for (const s of list) {
    const tr = tb.insertRow();
    tr.dataset.ref = sceneRef(s);
    const pf = s.prefilter || {};
    const cells = [s.name || s.id.slice(0, 12), s.state, s.triangles, s.bvh_nodes,
      s.bytes ? (s.bytes / 1048576).toFixed(1) : '', (s.effects || []).join(', '),
      pf.seconds !== undefined ? pf.seconds.toFixed(3) : ''];
    cells.forEach((v, i) => {
      const td = tr.insertCell();
      td.textContent = v === undefined || v === null ? '' : String(v);
      if (i >= 2 && i !== 5) td.className = 'n';
    });
    tr.title = s.id + (s.error ? '\n' + s.error : '');
    tr.onclick = () => { sel.value = tr.dataset.ref; selectScene(tr.dataset.ref); };
    const o = document.createElement('option');
    o.value = sceneRef(s);
    o.textContent = (s.name || s.id.slice(0, 12)) + (s.state === 'ready' ? '' : ' (' + s.state + ')');
    sel.appendChild(o);
  }
  if (list.some((s) => sceneRef(s) === cur)) sel.value = cur;
  else if (list.some((s) => s.name === 'default')) sel.value = 'default';
  markSelected();
  return list;
}

function markSelected() {
  for (const tr of $('scenes').tBodies[0].rows) tr.classList.toggle('sel', tr.dataset.ref === $('scene').value);
}

async function selectScene(ref) {
  markSelected();
  let s;
  try {
    s = await (await api('GET', '/v1/scenes/' + encodeURIComponent(ref))).json();
  } catch (e) {
    say('status', e.message, true);
    return;
  }
  st.scene = s;
  const light = $('light');
  light.textContent = '';
  (s.lights || []).forEach((l, i) => {
    const o = document.createElement('option');
    o.value = String(i);
    o.textContent = i + ': ' + l.type;
    light.appendChild(o);
  });
  resetCamera();
  if (s.state === 'ready') renderFull();
  else say('status', 'scene ' + ref + ' is ' + s.state, s.state === 'failed');
}

async function postSceneFile(file) {
  say('scenemsg', 'posting ' + file.name + ' ...');
  try {
    const text = await file.text();
    const j = await (await api('POST', '/v1/scenes', text, 'application/json')).json();
    say('scenemsg', file.name + ': ' + j.id.slice(0, 12) + ' ' + j.state);
    for (let i = 0; i < 600; i++) {
      const s = await (await api('GET', '/v1/scenes/' + j.id)).json();
      await loadScenes();
      if (s.state === 'ready' || s.state === 'failed') {
        say('scenemsg', (s.name || s.id.slice(0, 12)) + ' ' + s.state + (s.error ? ': ' + s.error : ''),
          s.state === 'failed');
        if (s.state === 'ready') {
          $('scene').value = sceneRef(s);
          selectScene(sceneRef(s));
        }
        return;
      }
      await sleep(300);
    }
  } catch (e) {
    say('scenemsg', file.name + ': ' + e.message, true);
  }
}

// ---- camera ----

function resetCamera() {
  const c = (st.scene && st.scene.camera) || { eye: [0, 3, 10], look_at: [0, 2, 0], fov_deg: 40 };
  const d = [c.eye[0] - c.look_at[0], c.eye[1] - c.look_at[1], c.eye[2] - c.look_at[2]];
  const r = Math.hypot(d[0], d[1], d[2]) || 1;
  st.cam = { look: c.look_at.slice(), r, az: Math.atan2(d[0], d[2]),
    el: Math.asin(Math.max(-1, Math.min(1, d[1] / r))), fov: c.fov_deg || 40 };
}

function cameraJSON() {
  const c = st.cam;
  const ce = Math.cos(c.el);
  return { eye: [c.look[0] + c.r * ce * Math.sin(c.az), c.look[1] + c.r * Math.sin(c.el),
    c.look[2] + c.r * ce * Math.cos(c.az)], look_at: c.look, up: [0, 1, 0], fov_deg: c.fov };
}

// ---- renders ----

function intField(id) { return Math.max(1, parseInt($(id).value, 10) || 1); }

function params() {
  const p = { scene: $('scene').value, mode: $('mode').value, output: $('output').value,
    width: intField('width'), height: intField('height'), spp: intField('spp'), rays: intField('rays'),
    light: parseInt($('light').value, 10) || 0, seed: parseInt($('seed').value, 10) || 0 };
  if ($('effect').value) p.effect = $('effect').value;
  if (st.cam) p.camera = cameraJSON();
  return p;
}

// Runs one async job to its end: POST, poll with onProgress(fraction, state),
// fetch the image. Returns {blob, stats, plan}; throws on failure or cancel.
async function runJob(body, onProgress, handle) {
  const j = await (await api('POST', '/v1/renders', JSON.stringify(Object.assign({}, body, { async: true })))).json();
  handle.id = j.job;
  for (;;) {
    if (handle.cancelled) throw new Error('cancelled');
    const s = await (await api('GET', '/v1/jobs/' + j.job)).json();
    onProgress(s.progress, s.state);
    if (s.state === 'done') {
      const r = await api('GET', '/v1/jobs/' + j.job + '/image');
      return { blob: await r.blob(), stats: s.stats, plan: r.headers.get('X-Dapple-Plan') };
    }
    if (s.state === 'failed' || s.state === 'cancelled')
      throw new Error(s.state + (s.error ? ': ' + s.error.message : ''));
    await sleep(POLL_MS);
  }
}

function cancelJob() {
  const h = st.job;
  if (!h) return;
  h.cancelled = true;
  if (h.id) api('DELETE', '/v1/jobs/' + h.id).catch(() => {});
  st.job = null;
  $('cancel').disabled = true;
}

// Shows an image at the full render's size w x h (a preview is stretched to it).
function showImage(blob, w, h) {
  const img = $('view');
  const old = img.src;
  img.src = URL.createObjectURL(blob);
  img.style.width = w + 'px';
  img.style.height = h + 'px';
  if (old.startsWith('blob:')) URL.revokeObjectURL(old);
}

async function renderFull() {
  if (!st.scene) return;
  clearTimeout(st.restTimer); // a click on Render replaces the render the camera's rest would start
  cancelJob();
  const handle = { id: null, cancelled: false };
  st.job = handle;
  $('cancel').disabled = false;
  const body = Object.assign(params(), { format: 'png' });
  const t0 = performance.now();
  $('progress').value = 0;
  say('status', 'rendering ' + body.width + 'x' + body.height + ' ...');
  try {
    const res = await runJob(body, (p, state) => {
      if (st.job !== handle) return;
      $('progress').value = p;
      say('status', state + ' ' + Math.round(100 * p) + '%');
    }, handle);
    if (st.job !== handle) return;
    showImage(res.blob, body.width, body.height);
    $('progress').value = 1;
    say('status', body.width + 'x' + body.height + ' ' + body.mode + ': ' +
      res.stats.render_seconds.toFixed(3) + ' s render, ' + Math.round(performance.now() - t0) + ' ms in all');
    $('stats').textContent = JSON.stringify(res.stats, null, 1);
    $('plan').textContent = res.plan || '';
  } catch (e) {
    if (!handle.cancelled) say('status', e.message, true);
    else say('status', 'cancelled');
  } finally {
    if (st.job === handle) {
      st.job = null;
      $('cancel').disabled = true;
    }
  }
}

// A small synchronous render while the camera moves; one at a time.
async function preview() {
  if (!st.scene || st.scene.state !== 'ready') return;
  if (st.previewBusy) {
    st.previewAgain = true;
    return;
  }
  st.previewBusy = true;
  const p = params();
  const body = Object.assign(p, { width: Math.max(8, Math.round(p.width / PREVIEW_DIVISOR)),
    height: Math.max(8, Math.round(p.height / PREVIEW_DIVISOR)), spp: 1,
    rays: Math.min(p.rays, PREVIEW_RAYS), format: 'png' });
  try {
    const r = await api('POST', '/v1/renders', JSON.stringify(body));
    showImage(await r.blob(), p.width, p.height);
  } catch (e) {
    say('status', 'preview: ' + e.message, true);
  } finally {
    st.previewBusy = false;
    if (st.previewAgain) {
      st.previewAgain = false;
      preview();
    }
  }
}

function cameraMoved() {
  cancelJob();
  preview();
  clearTimeout(st.restTimer);
  st.restTimer = setTimeout(renderFull, REST_MS);
}

function setupOrbit() {
  const vp = $('viewport');
  vp.addEventListener('pointerdown', (e) => {
    if (!st.cam) return;
    st.drag = { x: e.clientX, y: e.clientY };
    vp.setPointerCapture(e.pointerId);
    vp.classList.add('drag');
  });
  vp.addEventListener('pointermove', (e) => {
    if (!st.drag) return;
    const dx = e.clientX - st.drag.x, dy = e.clientY - st.drag.y;
    if (dx === 0 && dy === 0) return;
    st.drag = { x: e.clientX, y: e.clientY };
    st.cam.az -= dx * ORBIT_RAD_PER_PX;
    st.cam.el = Math.max(-MAX_ELEVATION, Math.min(MAX_ELEVATION, st.cam.el + dy * ORBIT_RAD_PER_PX));
    cameraMoved();
  });
  const end = () => { st.drag = null; vp.classList.remove('drag'); };
  vp.addEventListener('pointerup', end);
  vp.addEventListener('pointercancel', end);
  vp.addEventListener('wheel', (e) => {
    if (!st.cam) return;
    e.preventDefault();
    st.cam.r = Math.max(1e-3, st.cam.r * Math.exp(e.deltaY * 0.001));
    cameraMoved();
  }, { passive: false });
}

// ---- ordinary and prefiltered side by side ----

// A PFM (API.md's float format: "Pf" grey or "PF" RGB, rows bottom-up) as {w, h, c, px} top row first.
function parsePFM(buf) {
  const u8 = new Uint8Array(buf);
  let pos = 0;
  const space = (b) => b === 32 || b === 10 || b === 13 || b === 9;
  const token = () => {
    while (pos < u8.length && space(u8[pos])) pos++;
    let s = '';
    while (pos < u8.length && !space(u8[pos])) s += String.fromCharCode(u8[pos++]);
    return s;
  };
  const magic = token(), w = parseInt(token(), 10), h = parseInt(token(), 10), scale = parseFloat(token());
  pos++; // the one whitespace byte after the scale
  if ((magic !== 'Pf' && magic !== 'PF') || !(w > 0) || !(h > 0)) throw new Error('not a PFM image');
  const c = magic === 'PF' ? 3 : 1, le = scale < 0, row = w * c;
  const dv = new DataView(buf, pos);
  if (dv.byteLength < w * h * c * 4) throw new Error('PFM image truncated');
  const px = new Float32Array(w * h * c);
  for (let y = 0; y < h; y++)
    for (let x = 0; x < row; x++) px[(h - 1 - y) * row + x] = dv.getFloat32((y * row + x) * 4, le);
  return { w, h, c, px };
}

function srgb8(v) {
  v = Math.max(0, Math.min(1, v));
  return Math.round(255 * (v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055));
}

function drawFloat(canvas, im) {
  canvas.width = im.w;
  canvas.height = im.h;
  const ctx = canvas.getContext('2d');
  const data = ctx.createImageData(im.w, im.h);
  for (let i = 0; i < im.w * im.h; i++) {
    for (let k = 0; k < 3; k++) data.data[4 * i + k] = srgb8(im.px[i * im.c + (im.c === 3 ? k : 0)]);
    data.data[4 * i + 3] = 255;
  }
  ctx.putImageData(data, 0, 0);
}

async function compareModes() {
  if (!st.scene) return;
  clearTimeout(st.restTimer);
  cancelJob();
  const handle = { id: null, cancelled: false };
  st.job = handle;
  $('cancel').disabled = false;
  $('compare').disabled = true;
  $('cmp-rmse').textContent = '...';
  $('cmp-more').textContent = '';
  const base = Object.assign(params(), { format: 'pfm' });
  const out = {};
  try {
    for (const mode of ['ordinary', 'prefiltered']) {
      const res = await runJob(Object.assign({}, base, { mode }), (p, state) => {
        $('progress').value = p;
        say('status', mode + ': ' + state + ' ' + Math.round(100 * p) + '%');
      }, handle);
      const im = parsePFM(await res.blob.arrayBuffer());
      drawFloat($('cmp-' + mode), im);
      $('cmp-' + mode + '-time').textContent = res.stats.render_seconds.toFixed(3) + ' s, ' +
        (res.stats.rays_per_second / 1e6).toFixed(2) + ' Mrays/s';
      out[mode] = im;
      handle.id = null;
    }
    const a = out.prefiltered, b = out.ordinary;
    let s2 = 0, sb = 0, mx = 0;
    for (let i = 0; i < a.px.length; i++) {
      const d = a.px[i] - b.px[i];
      s2 += d * d;
      sb += d;
      mx = Math.max(mx, Math.abs(d));
    }
    const n = a.px.length;
    $('cmp-rmse').textContent = Math.sqrt(s2 / n).toPrecision(4);
    $('cmp-more').textContent = '(bias prefiltered - ordinary ' + (sb / n).toPrecision(3) + ', max ' +
      mx.toPrecision(3) + ', ' + a.w + 'x' + a.h + ', ' + base.rays + ' rays, seed ' + base.seed + ')';
    say('status', 'compared');
  } catch (e) {
    $('cmp-rmse').textContent = '\u2013';
    say('status', handle.cancelled ? 'cancelled' : e.message, !handle.cancelled);
  } finally {
    $('compare').disabled = false;
    if (st.job === handle) {
      st.job = null;
      $('cancel').disabled = true;
    }
  }
}

// ---- wiring ----

function init() {
  $('token').value = sessionStorage.getItem('dapple-token') || '';
  $('token').addEventListener('change', () => sessionStorage.setItem('dapple-token', $('token').value));
  $('params').addEventListener('submit', (e) => { e.preventDefault(); renderFull(); });
  $('cancel').addEventListener('click', () => { cancelJob(); say('status', 'cancelled'); });
  $('compare').addEventListener('click', compareModes);
  $('resetcam').addEventListener('click', () => { resetCamera(); renderFull(); });
  $('scene').addEventListener('change', () => selectScene($('scene').value));
  $('scenefile').addEventListener('change', (e) => { if (e.target.files[0]) postSceneFile(e.target.files[0]); });
  setupOrbit();
  loadScenes().then((list) => {
    if (list.length) selectScene($('scene').value);
  });
  setInterval(loadScenes, 5000);
}

init();
