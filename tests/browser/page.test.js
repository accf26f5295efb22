// page.test.js URL SCENE.json SCREENSHOT.png - the page of GET / in headless
// Debian Chromium, driven by playwright-core over the DevTools protocol: it
// opens, lists the scenes, picks `default`, renders, and the image decodes at
// the requested size; the orbit camera re-renders small while dragged and full
// at rest; a big render is cancelled on the server; ordinary and prefiltered
// are compared side by side; a scene is posted from the file picker; every
// request stays on the page's origin and says its Content-Type. Prints one
// "ok NAME" / "FAIL NAME: why" line per check and saves a screenshot.
'use strict';
const { chromium } = require('playwright-core');

const [url, sceneFile, shot] = process.argv.slice(2);
let fails = 0;
const ok = (name) => console.log('ok ' + name);
const fail = (name, why) => { fails++; console.log('FAIL ' + name + ': ' + why); };
async function check(name, fn) {
  try {
    const r = await fn();
    if (r === false) fail(name, 'false');
    else ok(name);
  } catch (e) {
    fail(name, String(e && e.message ? e.message : e).split('\n')[0]);
  }
}
const T = 30000;

(async () => {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    // As root Chromium needs --no-sandbox; the rest keep it off the (closed) network.
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--disable-dev-shm-usage'],
  });
  const page = await browser.newPage({ viewport: { width: 1180, height: 820 } });
  const errors = [];
  const requests = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('request', (r) => requests.push({ method: r.method(), url: r.url(), headers: r.headers() }));
  try {
    await check('page_opens_with_its_inlined_script', async () => {
      const r = await page.goto(url + '/', { timeout: T });
      if (r.status() !== 200) throw new Error('status ' + r.status());
      await page.waitForFunction(() => typeof renderFull === 'function', null, { timeout: T });
    });
    await check('scene_list_shows_default_with_statistics', async () => {
      await page.waitForSelector('#scenes tbody tr[data-ref="default"]', { timeout: T });
      const cells = await page.$$eval('#scenes tbody tr[data-ref="default"] td', (tds) => tds.map((t) => t.textContent));
      if (cells[1] !== 'ready' || !(parseInt(cells[2], 10) > 0) || !(parseInt(cells[3], 10) > 0))
        throw new Error('row ' + JSON.stringify(cells));
    });
    await page.evaluate(() => {
      window.__loads = [];
      const img = document.getElementById('view');
      img.addEventListener('load', () => window.__loads.push([img.naturalWidth, img.naturalHeight]));
    });
    await page.fill('#width', '200');
    await page.fill('#height', '150');
    await page.selectOption('#scene', 'default');
    await check('render_of_default_decodes_at_requested_size', async () => {
      await page.waitForFunction(() => {
        const img = document.getElementById('view');
        return img.complete && img.naturalWidth === 200 && img.naturalHeight === 150 &&
          /^200x150 prefiltered: [0-9.]+ s render/.test(document.getElementById('status').textContent);
      }, null, { timeout: T });
    });
    await check('rendered_image_is_not_blank', async () => {
      const spread = await page.evaluate(() => {
        const img = document.getElementById('view');
        const c = document.createElement('canvas');
        c.width = img.naturalWidth;
        c.height = img.naturalHeight;
        const ctx = c.getContext('2d');
        ctx.drawImage(img, 0, 0);
        const d = ctx.getImageData(0, 0, c.width, c.height).data;
        let lo = 255, hi = 0;
        for (let i = 0; i < d.length; i += 4) { lo = Math.min(lo, d[i]); hi = Math.max(hi, d[i]); }
        return hi - lo;
      });
      if (spread < 40) throw new Error('pixel spread ' + spread);
    });
    await check('statistics_and_plan_shown', async () => {
      const stats = JSON.parse(await page.textContent('#stats'));
      const plan = await page.textContent('#plan');
      if (stats.camera_rays !== 200 * 150 * 2 || !/^ran: camera rays/.test(plan))
        throw new Error('camera_rays ' + stats.camera_rays + ', plan ' + plan);
    });
    await check('orbit_drag_renders_small_then_full', async () => {
      await page.evaluate(() => { window.__loads = []; });
      const box = await page.locator('#viewport').boundingBox();
      const x = box.x + box.width / 2, y = box.y + box.height / 2;
      await page.mouse.move(x, y);
      await page.mouse.down();
      for (let i = 1; i <= 6; i++) {
        await page.mouse.move(x + 12 * i, y + 3 * i);
        await page.waitForTimeout(40);
      }
      await page.mouse.up();
      await page.waitForFunction(() => {
        const l = window.__loads;
        return l.some((s) => s[0] === 50 && s[1] === 38) && l.length && l[l.length - 1][0] === 200 &&
          /^200x150 /.test(document.getElementById('status').textContent);
      }, null, { timeout: T });
    });
    await check('wheel_zoom_moves_the_camera_closer', async () => {
      const before = await page.evaluate(() => cameraJSON().eye);
      const box = await page.locator('#viewport').boundingBox();
      await page.mouse.move(box.x + 20, box.y + 20);
      await page.evaluate(() => { window.__loads = []; });
      await page.mouse.wheel(0, -300);
      await page.waitForFunction(() => {
        const l = window.__loads;
        return l.length && l[l.length - 1][0] === 200 && /^200x150 /.test(document.getElementById('status').textContent);
      }, null, { timeout: T });
      await page.waitForFunction((b) => {
        const e = cameraJSON().eye, l = cameraJSON().look_at;
        const d = (p) => Math.hypot(p[0] - l[0], p[1] - l[1], p[2] - l[2]);
        return d(e) < 0.9 * d(b);
      }, before, { timeout: T });
    });
    await check('async_render_cancel_cancels_server_job', async () => {
      // The zoom's full render at rest first: then the next one is the big one.
      await page.waitForFunction(() => /^200x150 /.test(document.getElementById('status').textContent) &&
        document.getElementById('cancel').disabled, null, { timeout: T });
      await page.fill('#width', '1600');
      await page.fill('#height', '1200');
      await page.fill('#rays', '64');
      await page.click('#render');
      await page.waitForFunction(() => /^running [0-9]+%/.test(document.getElementById('status').textContent) &&
        document.getElementById('progress').value > 0, null, { timeout: T });
      await page.click('#cancel');
      await page.waitForFunction(() => document.getElementById('status').textContent === 'cancelled', null, { timeout: T });
      const del = requests.filter((r) => r.method === 'DELETE' && /\/v1\/jobs\/[0-9a-f]+$/.test(r.url));
      if (!del.length) throw new Error('no DELETE /v1/jobs/{id}');
      const job = await (await fetch(del[del.length - 1].url)).json();
      if (job.state !== 'cancelled') throw new Error('job state ' + job.state);
    });
    await page.fill('#width', '160');
    await page.fill('#height', '120');
    await page.fill('#rays', '4');
    await check('side_by_side_compare_has_times_and_rmse', async () => {
      await page.click('#compare');
      await page.waitForFunction(() => /^[0-9][0-9.e+-]*$/.test(document.getElementById('cmp-rmse').textContent), null, { timeout: T });
      const r = await page.evaluate(() => ({
        rmse: parseFloat(document.getElementById('cmp-rmse').textContent),
        o: [document.getElementById('cmp-ordinary').width, document.getElementById('cmp-ordinary').height],
        p: [document.getElementById('cmp-prefiltered').width, document.getElementById('cmp-prefiltered').height],
        to: document.getElementById('cmp-ordinary-time').textContent,
        tp: document.getElementById('cmp-prefiltered-time').textContent,
      }));
      if (!(r.rmse > 0 && r.rmse < 0.5)) throw new Error('rmse ' + r.rmse);
      if (r.o.join('x') !== '160x120' || r.p.join('x') !== '160x120') throw new Error('canvases ' + r.o + ' ' + r.p);
      if (!/^[0-9.]+ s, [0-9.]+ Mrays\/s$/.test(r.to) || !/^[0-9.]+ s/.test(r.tp)) throw new Error('times ' + r.to + ' / ' + r.tp);
    });
    await check('view_shows_a_full_render_at_its_size', async () => {
      await page.fill('#width', '320');
      await page.fill('#height', '240');
      await page.fill('#rays', '8');
      await page.evaluate(() => { window.__loads = []; });
      await page.click('#render');
      await page.waitForFunction(() => {
        const img = document.getElementById('view'), l = window.__loads;
        return l.length && l[l.length - 1][0] === 320 && /^320x240 /.test(document.getElementById('status').textContent) &&
          Math.round(img.getBoundingClientRect().width) === 320;
      }, null, { timeout: T });
    });
    await page.screenshot({ path: shot, fullPage: true });
    await check('scene_posted_from_file_picker_becomes_ready', async () => {
      await page.setInputFiles('#scenefile', sceneFile);
      await page.waitForFunction(() => /^small ready$/.test(document.getElementById('scenemsg').textContent), null, { timeout: T });
      await page.waitForSelector('#scenes tbody tr[data-ref="small"]', { timeout: T });
      await page.waitForFunction(() => document.getElementById('scene').value === 'small', null, { timeout: T });
    });
    await check('requests_stay_on_the_page_origin', async () => {
      const away = requests.filter((r) => !r.url.startsWith(url + '/') && !r.url.startsWith('blob:') && !r.url.startsWith('data:'));
      if (away.length) throw new Error(away.map((r) => r.url).join(' '));
    });
    await check('posts_say_application_json', async () => {
      const posts = requests.filter((r) => r.method === 'POST');
      const bad = posts.filter((r) => r.headers['content-type'] !== 'application/json');
      if (posts.length < 4 || bad.length) throw new Error(posts.length + ' posts, bad: ' + bad.map((r) => r.url + ' ' + r.headers['content-type']).join(' '));
    });
    await check('no_script_errors', async () => {
      if (errors.length) throw new Error(errors.join(' | '));
    });
  } finally {
    await browser.close();
  }
  process.exit(fails ? 1 : 0);
})().catch((e) => { console.log('FAIL browser_test_ran: ' + e.message.split('\n')[0]); process.exit(1); });
