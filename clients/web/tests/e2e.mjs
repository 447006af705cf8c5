#!/usr/bin/env node
// Browser tests of the web client against a running `strata serve --web clients/web/dist`.
//
//   STRATA_URL=http://127.0.0.1:8080 node clients/web/tests/e2e.mjs
//
// Env: STRATA_URL (server base URL, default http://127.0.0.1:8080), STRATA_ARTIFACTS
// (screenshot directory, default build/e2e of the repository), CHROMIUM (browser binary,
// default /usr/bin/chromium: Debian's; playwright-core downloads no browser),
// STRATA_INGEST_TOKEN (a token with the ingest role) and STRATA_INGEST_LOG (a second survey
// of the site, POSTed to /api/v1/ingest by the live refresh check; tests/e2e/run.sh sets both).
// Needs a store with at least one version. Prints one line per check and
// "N passed, N failed"; exits 1 if any check failed.

import { mkdirSync, readFileSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = dirname(fileURLToPath(import.meta.url));
const base = (process.env.STRATA_URL ?? 'http://127.0.0.1:8080').replace(/\/*$/, '/');
const artifacts = resolve(process.env.STRATA_ARTIFACTS ?? join(here, '..', '..', '..', 'build', 'e2e'));
const executablePath = process.env.CHROMIUM ?? '/usr/bin/chromium';
const ingestToken = process.env.STRATA_INGEST_TOKEN ?? '';
const ingestLog = process.env.STRATA_INGEST_LOG ?? '';
mkdirSync(artifacts, { recursive: true });

const t0 = Date.now();
const results = [];
const consoleErrors = [];

async function api(path) {
  const res = await fetch(new URL(path, base));
  if (!res.ok) throw new Error(`GET ${path}: ${res.status} ${await res.text()}`);
  return res.json();
}

async function check(name, fn) {
  const start = Date.now();
  try {
    const note = await fn();
    results.push({ name, ok: true, ms: Date.now() - start, note });
    console.log(`PASS ${name} (${((Date.now() - start) / 1000).toFixed(1)} s)${note ? `: ${note}` : ''}`);
  } catch (e) {
    results.push({ name, ok: false, ms: Date.now() - start, note: e.message });
    console.log(`FAIL ${name} (${((Date.now() - start) / 1000).toFixed(1)} s): ${e.message}`);
  }
}

function assert(cond, msg) {
  if (!cond) throw new Error(msg);
}

/** Distinct colours and the share of pixels unlike the top-left one, of a PNG screenshot. */
async function analyse(page, png) {
  return page.evaluate(async (b64) => {
    const blob = await (await fetch(`data:image/png;base64,${b64}`)).blob();
    const bmp = await createImageBitmap(blob);
    const c = new OffscreenCanvas(bmp.width, bmp.height);
    const ctx = c.getContext('2d');
    ctx.drawImage(bmp, 0, 0);
    const d = ctx.getImageData(0, 0, bmp.width, bmp.height).data;
    const colours = new Set();
    let differ = 0;
    for (let i = 0; i < d.length; i += 4) {
      colours.add(((d[i] >> 3) << 10) | ((d[i + 1] >> 3) << 5) | (d[i + 2] >> 3));
      if (Math.abs(d[i] - d[0]) + Math.abs(d[i + 1] - d[1]) + Math.abs(d[i + 2] - d[2]) > 24) differ++;
    }
    return { colours: colours.size, differ: differ / (d.length / 4), w: bmp.width, h: bmp.height };
  }, png.toString('base64'));
}

async function withTimeout(p, ms, what) {
  let timer;
  const t = new Promise((_, rej) => (timer = setTimeout(() => rej(new Error(`timed out after ${ms / 1000} s: ${what}`)), ms)));
  try {
    return await Promise.race([p, t]);
  } finally {
    clearTimeout(timer);
  }
}

const browser = await chromium.launch({
  executablePath,
  headless: true,
  // Software WebGL (no GPU here or in CI).
  args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
});
const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
const page = await context.newPage();
page.on('console', (m) => {
  if (m.type() === 'error') consoleErrors.push(`console: ${m.text()} (${m.location()?.url ?? ''})`);
});
page.on('pageerror', (e) => consoleErrors.push(`page error: ${e.message}`));
const tileResponses = [];
page.on('response', (r) => {
  const u = r.url();
  if (u.includes('/tiles/')) tileResponses.push({ url: u, status: r.status(), type: r.headers()['content-type'] ?? '' });
});

const site = await api('api/v1/site');
let versions = (await api('api/v1/versions?limit=500')).versions; // re-read after the ingest
console.log(`e2e: ${base} site ${site.name}, ${versions.length} versions, artifacts in ${artifacts}`);

async function emptyStoreChecks() {
  for (const tab of ['3d', 'map', 'audit']) {
    await check(`empty store: ${tab} view says there are no versions yet`, async () => {
      await page.goto(`${base}#${tab}`);
      await page.waitForFunction(() => window.strata?.site, null, { timeout: 15000, polling: 250 });
      const text = page.locator(`#view-${tab} .view-message`);
      await text.waitFor({ state: 'visible', timeout: 10000 });
      const t = await text.textContent();
      assert(/no versions yet/i.test(t), `message: ${t}`);
      await page.screenshot({ path: join(artifacts, `empty-${tab}.png`) });
      return t.trim();
    });
  }
}

async function errorCheck() {
  // Last: it provokes a 500 on purpose (its console line would fail the check above).
  await check('server errors are shown plainly (status, code, message)', async () => {
    await page.setViewportSize({ width: 1280, height: 800 });
    await page.route('**/api/v1/diff?*', (route) =>
      route.fulfill({ status: 500, contentType: 'application/json', body: JSON.stringify({ error: { status: 500, code: 'internal error', message: 'e2e: simulated failure' } }) }),
    );
    await page.click('#tab-audit');
    await page.click('#diff-run');
    const box = page.locator('#diff-stats .error');
    await box.waitFor({ timeout: 10000 });
    const t = await box.textContent();
    assert(t.includes('500') && t.includes('internal error') && t.includes('e2e: simulated failure'), `error box: ${t}`);
    await page.screenshot({ path: join(artifacts, 'audit-error.png') });
    await page.unroute('**/api/v1/diff?*');
    return t;
  });
}

try {
  if (!versions.length) {
    await emptyStoreChecks();
    await check('no console errors', async () => {
      assert(consoleErrors.length === 0, consoleErrors.join('\n'));
      return '';
    });
    throw new Error('__done__');
  }
  await check('3d view loads DEM tiles and renders terrain', async () => {
    await page.goto(`${base}#3d`);
    await page.waitForFunction(() => window.strata?.site?.bounds, null, { timeout: 15000, polling: 250 });
    const view = await page.evaluateHandle(() => window.strata.views['3d']);
    await withTimeout(page.evaluate((v) => v.idle(), view), 30000, '3D tiles');
    const s = await page.evaluate((v) => v.stats(), view);
    assert(s.selected.length > 0, 'no tile shown');
    assert(s.failures === 0, `${s.failures} tile requests failed`);
    await page.waitForTimeout(300); // a frame after the last tile
    const shot = await page.locator('#canvas3d').screenshot({ path: join(artifacts, '3d.png') });
    const a = await analyse(page, shot);
    assert(a.colours > 50 && a.differ > 0.15, `canvas looks empty: ${a.colours} colours, ${(a.differ * 100).toFixed(0)}% non-background`);
    return `${s.selected.length} tiles shown (z ${s.zooms.join(',')}), ${s.requests} tile requests, ${a.colours} colours, ${(a.differ * 100).toFixed(0)}% terrain`;
  });

  await check('3d live refresh: a real ingest re-fetches only the changed loaded tiles; poses draw', async () => {
    assert(ingestToken && ingestLog, 'STRATA_INGEST_TOKEN and STRATA_INGEST_LOG are not set (tests/e2e/run.sh sets them)');
    const view = await page.evaluateHandle(() => window.strata.views['3d']);
    await page.waitForFunction(() => window.strata.live.status === 'live', null, { timeout: 10000, polling: 100 });
    await withTimeout(page.evaluate((v) => v.idle(), view), 15000, '3D idle before the ingest');
    const before = await page.evaluate((v) => v.stats(), view);
    const seen = tileResponses.length;
    const res = await fetch(new URL('api/v1/ingest', base), {
      method: 'POST',
      headers: { Authorization: `Bearer ${ingestToken}`, 'Content-Type': 'application/octet-stream' },
      body: readFileSync(ingestLog),
    });
    const body = await res.text();
    assert(res.status === 201, `POST api/v1/ingest: ${res.status} ${body}`);
    const ids = JSON.parse(body).versions;
    assert(ids.length > 0 && ids.every((id) => id > site.latest_version), `new versions ${JSON.stringify(ids)}`);
    await page.waitForFunction((want) => want.every((id) => window.strata.live.versionIds.includes(id)), ids, { timeout: 15000, polling: 100 });
    await withTimeout(page.evaluate((v) => v.idle(), view), 30000, '3D refresh');
    const after = await page.evaluate((v) => v.stats(), view);
    const latest = Math.max(...ids);
    assert(after.version === latest, `3D view at v${after.version}, not v${latest}`);
    // What the new versions changed (the view re-fetches a tile whose DEM or mesh changed).
    const changed = new Set();
    let demChanged = 0;
    for (const id of ids) {
      const c = (await api(`api/v1/versions/${id}/changes`)).changed;
      demChanged += (c.dem ?? []).length;
      for (const [z, x, y] of [...(c.dem ?? []), ...(c.mesh ?? [])]) changed.add(`${z}/${x}/${y}`);
    }
    const want = before.loaded.filter((k) => changed.has(k)).sort();
    const shown = before.selected.filter((k) => changed.has(k));
    assert(shown.length > 0, `the ingest changed none of the ${before.selected.length} shown tiles`);
    assert(changed.size > want.length, 'every changed tile was loaded: nothing shows that the others are not fetched');
    const refreshed = after.refreshed.slice(before.refreshed.length).sort();
    assert(JSON.stringify(refreshed) === JSON.stringify(want), `refreshed ${refreshed} != ${want}`);
    assert(after.requests - before.requests === want.length, `${after.requests - before.requests} requests for ${want.length} tiles`);
    // On the network too: since the ingest, exactly those DEM tiles, at the new version.
    const fetched = tileResponses.slice(seen).filter((t) => /\/tiles\/dem\/\d+\/\d+\/\d+\.png\?/.test(t.url));
    const keys = fetched.map((t) => new URL(t.url).pathname.replace(/^.*\/tiles\/dem\/|\.png$/g, '')).sort();
    assert(JSON.stringify(keys) === JSON.stringify(want), `fetched ${keys} != ${want}`);
    const bad = fetched.filter((t) => t.status !== 200 || new URL(t.url).searchParams.get('v') !== String(latest));
    assert(bad.length === 0, `tile responses ${bad.map((t) => `${t.status} ${t.url}`).join(', ')}`);
    // Poses: a vehicle moving across the site at mid depth.
    const mid = after.range ? (after.range.min + after.range.max) / 2 : -10;
    for (let i = 0; i < 20; i++) {
      const a = (i / 19) * Math.PI;
      await page.evaluate(
        (m) => window.strata.live.inject(m),
        { type: 'pose', vehicle: 'e2e-rov', t: 1e9 + i, lon: site.origin.lon_deg, lat: site.origin.lat_deg, h: mid, enu: [-30 + 3 * i, 10 * Math.sin(a), mid], q: [0, 0, Math.sin(0.3), Math.cos(0.3)] },
      );
    }
    const s = await page.evaluate((v) => v.stats(), view);
    assert(s.vehicles.length === 1 && s.vehicles[0].trail === 20, `vehicles ${JSON.stringify(s.vehicles)}`);
    await page.waitForTimeout(300);
    await page.locator('#canvas3d').screenshot({ path: join(artifacts, '3d-poses.png') });
    return (
      `v${ids.join(',v')} changed ${demChanged} DEM tiles (${changed.size} in all); re-fetched the ${want.length} loaded ` +
      `(${shown.length} of ${before.selected.length} shown), not the ${changed.size - want.length} others; pose trail of ${s.vehicles[0].trail} points`
    );
  });

  await check('3d mesh tiles: GLB (Draco) where the server has them, 204 skipped', async () => {
    const view = await page.evaluateHandle(() => window.strata.views['3d']);
    const seen = tileResponses.length;
    await page.locator('#mesh3d').check();
    await withTimeout(page.evaluate((v) => v.idle(), view), 20000, 'mesh tiles');
    const s = await page.evaluate((v) => v.stats(), view);
    const glb = tileResponses.slice(seen).filter((t) => t.url.includes('/tiles/mesh/'));
    const ok = glb.filter((t) => t.status === 200).length, none = glb.filter((t) => t.status === 204).length;
    assert(glb.length > 0 && ok + none === glb.length, `mesh responses ${JSON.stringify(glb.map((t) => t.status))}`);
    assert(s.mesh.errors === 0, `${s.mesh.errors} mesh tiles failed to decode`);
    assert(s.mesh.shown <= ok, `shown ${s.mesh.shown} of ${ok}`);
    await page.waitForTimeout(300);
    await page.locator('#canvas3d').screenshot({ path: join(artifacts, '3d-mesh.png') });
    await page.locator('#mesh3d').uncheck();
    await withTimeout(page.evaluate((v) => v.idle(), view), 10000, 'mesh off');
    return `${glb.length} mesh requests: ${ok} GLB decoded, ${none} x 204 (DEM kept); ${s.mesh.shown} shown`;
  });

  await check('map view: raster-dem source loads, map idle, no error events', async () => {
    await page.click('#tab-map');
    await page.waitForFunction(() => window.strata.views.map.sm, null, { timeout: 10000, polling: 250 });
    const r = await withTimeout(
      page.evaluate(async () => {
        const sm = window.strata.views.map.sm;
        await sm.ready;
        await new Promise((res) => (sm.map.loaded() && sm.map.areTilesLoaded() ? res() : sm.map.once('idle', res)));
        return { dem: sm.map.isSourceLoaded('dem'), relief: sm.map.isSourceLoaded('relief'), errors: sm.errors, zoom: sm.map.getZoom(), tiles: sm.map.style.sourceCaches.dem.getIds().length };
      }),
      30000,
      'map idle',
    );
    assert(r.dem && r.relief, `sources not loaded: ${JSON.stringify(r)}`);
    assert(r.errors.length === 0, `map errors: ${r.errors.join('; ')}`);
    assert(r.tiles > 0, 'no raster-dem tile');
    const shot = await page.locator('#map2d').screenshot({ path: join(artifacts, 'map.png') });
    const a = await analyse(page, shot);
    assert(a.colours > 50 && a.differ > 0.1, `map looks empty: ${a.colours} colours`);
    const pngs = tileResponses.filter((t) => t.url.includes('/tiles/dem/') && t.url.includes('.png') && t.status === 200).length;
    return `zoom ${r.zoom.toFixed(1)}, ${r.tiles} raster-dem tiles, ${pngs} Terrarium PNGs fetched so far, ${a.colours} colours`;
  });

  await check('audit view lists the versions with their verification status', async () => {
    await page.click('#tab-audit');
    await page.waitForFunction(() => window.strata.views.audit, null, { timeout: 10000, polling: 250 });
    await withTimeout(page.evaluate(() => window.strata.views.audit.loaded()), 30000, 'versions and verify');
    // The live ingest added versions: the view lists them a second after its WS message.
    versions = (await api('api/v1/versions?limit=500')).versions;
    await page
      .waitForFunction(
        (n) => document.querySelectorAll('#versions-table tbody tr').length === n && !/not checked yet/.test(document.querySelector('#versions-table tbody')?.textContent ?? ''),
        versions.length,
        { timeout: 30000, polling: 250 },
      )
      .catch(() => {}); // the assertions below say what is wrong
    const rows = await page.locator('#versions-table tbody tr').count();
    assert(rows === versions.length, `${rows} rows for ${versions.length} versions`);
    const ids = await page.locator('#versions-table tbody tr').evaluateAll((trs) => trs.map((tr) => Number(tr.dataset.version)));
    assert(JSON.stringify(ids.slice().sort((a, b) => a - b)) === JSON.stringify(versions.map((v) => v.id)), `ids ${ids}`);
    const verify = await api('api/v1/verify');
    const status = await page.locator('#versions-table tbody td.verified').allTextContents();
    if (verify.ok) assert(status.every((s) => s.includes('verified')), `status ${status}`);
    const hash = await page.locator(`#versions-table tr[data-version="${versions[0].id}"] td.hash`).textContent();
    assert(versions[0].hash.startsWith(hash), `short hash ${hash}`);
    await page.screenshot({ path: join(artifacts, 'audit-versions.png') });
    return `${rows} versions, verify ok=${verify.ok}`;
  });

  await check('audit head: kept in this browser; a rolled-back head warns until accepted', async () => {
    await page.waitForFunction(() => window.strata.views.audit.head.status, null, { timeout: 10000, polling: 250 }).catch(() => {});
    const line = (await page.locator('#head-watch').textContent()).trim();
    assert(/^head: version \d+, hash [0-9a-f]{10}… \(kept in this browser\)$/.test(line), `head line: ${line}`);
    const head = await api('api/v1/head');
    const key = await page.evaluate((s) => `strata.head.${location.origin}.${s}`, head.site);
    const keptNow = () => page.evaluate((k) => JSON.parse(localStorage.getItem(k) ?? 'null'), key);
    const kept = await keptNow();
    assert(kept && kept.site === head.site && kept.hash === (await api(`api/v1/versions/${kept.version}`)).hash, `kept ${JSON.stringify(kept)}`);
    // The server's head as if its newest versions had been deleted: back at the first version.
    const first = await api(`api/v1/versions/${versions[0].id}`);
    const old = { format: 'strata-head/1', site: head.site, version: first.id, hash: first.hash, commit_time_s: first.commit_time_s, signature_ed25519: first.signature_ed25519 };
    assert(old.version < kept.version, `kept version ${kept.version} is the first`);
    await page.route('**/api/v1/head', (route) => route.fulfill({ status: 200, contentType: 'application/json', body: JSON.stringify(old) }));
    try {
      await page.evaluate(() => window.strata.views.audit.head.check([]));
      const warning = await page.locator('#head-watch.warn').textContent({ timeout: 5000 });
      assert(warning.includes(`The server's history went back: it reached version ${kept.version} (hash ${kept.hash.slice(0, 10)}…)`) && warning.includes(`now its latest is version ${old.version}.`), `warning: ${warning}`);
      assert((await keptNow()).version === kept.version, 'the kept head was replaced on a rollback');
      await page.screenshot({ path: join(artifacts, 'audit-head-rollback.png') });
      await page.click('#head-accept');
      assert((await keptNow()).version === old.version, 'accept this history did not keep the server head');
    } finally {
      await page.unroute('**/api/v1/head');
    }
    // The real head again: later versions on top of the accepted one.
    await page.evaluate(() => window.strata.views.audit.head.check([]));
    const status = await page.evaluate(() => window.strata.views.audit.head.status);
    assert(status === 'advanced', `status after the real head: ${status}`);
    return `${line}; simulated rollback to version ${old.version} warned`;
  });

  await check('audit diff: overlay of two versions, cut volume equals /api/v1/diff', async () => {
    const from = versions[0].id, to = versions[versions.length - 1].id;
    await page.locator(`input[name="diff-from"][value="${from}"]`).check();
    await page.locator(`input[name="diff-to"][value="${to}"]`).check();
    await page.click('#diff-run');
    const cell = page.locator('[data-stat="cut_m3"]');
    await cell.waitFor({ timeout: 45000 });
    const shown = Number(await cell.getAttribute('data-value'));
    const text = await cell.textContent();
    const d = await api(`api/v1/diff?from=${from}&to=${to}`);
    assert(shown === d.cut_m3, `UI cut ${shown} != API ${d.cut_m3}`);
    const expected = new Intl.NumberFormat('en-US', { minimumFractionDigits: 1, maximumFractionDigits: 1 }).format(d.cut_m3);
    assert(text.includes(expected), `cut text "${text}" lacks ${expected}`);
    const area = Number(await page.locator('[data-stat="area_m2"]').getAttribute('data-value'));
    assert(area === d.area_m2, `area ${area} != ${d.area_m2}`);
    const r = await withTimeout(
      page.evaluate(async () => {
        const sm = window.strata.views.audit.sm;
        await sm.ready;
        await new Promise((res) => (sm.map.loaded() && sm.map.areTilesLoaded() ? res() : sm.map.once('idle', res)));
        return { diff: !!sm.map.getLayer('diff') && sm.map.isSourceLoaded('diff'), errors: sm.errors };
      }),
      30000,
      'audit map idle',
    );
    assert(r.diff, 'diff overlay not loaded');
    assert(r.errors.length === 0, `map errors: ${r.errors.join('; ')}`);
    const diffTiles = tileResponses.filter((t) => t.url.includes('/tiles/diff/') && t.status === 200 && t.type.startsWith('image/png'));
    assert(diffTiles.length > 0, 'no diff tile fetched');
    assert(await page.locator('#diff-legend').isVisible(), 'no legend');
    await page.screenshot({ path: join(artifacts, 'audit.png') });
    return `${from} -> ${to}: cut ${expected} m3 (API ${d.cut_m3}), ${diffTiles.length} diff tiles`;
  });

  await check('tablet width: audit stacks without horizontal overflow', async () => {
    await page.setViewportSize({ width: 820, height: 1180 });
    await page.waitForTimeout(400);
    const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    assert(overflow <= 0, `page is ${overflow}px wider than the viewport`);
    await page.screenshot({ path: join(artifacts, 'audit-tablet.png') });
    await page.click('#tab-3d');
    await page.waitForTimeout(500);
    await page.screenshot({ path: join(artifacts, '3d-tablet.png') });
    return 'ok';
  });

  await check('no console errors', async () => {
    assert(consoleErrors.length === 0, consoleErrors.join('\n'));
    return '';
  });
  await errorCheck();
} catch (e) {
  if (e.message !== '__done__') throw e;
} finally {
  await browser.close();
}

const failed = results.filter((r) => !r.ok).length;
console.log(`e2e: ${((Date.now() - t0) / 1000).toFixed(1)} s, screenshots in ${artifacts}`);
console.log(`${results.length - failed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
