// Stateless pieces of the audit view (src/audit.ts): a version's verification status, the
// difference statistics table and the downloads list.

import { apiUrl, type DiffStats, type Site, type VerifyReport } from './api';
import { el, fmt1, fmt2, fmtInt } from './ui';

export type VerifyState = { text: string; cls: string; title: string };

/** Version `id`'s cell in the status column, from the last GET /api/v1/verify (null: none yet, or `error`). */
export function verifyState(r: VerifyReport | null, error: string, id: number): VerifyState {
  if (!r) return { text: '?', cls: 'muted', title: error || 'not verified yet' };
  if (!r.ok && r.first_bad != null) {
    if (id < r.first_bad) return { text: '✔ verified', cls: 'ok', title: 'hash chain and signature check out' };
    if (id === r.first_bad) return { text: '✘ bad', cls: 'bad', title: r.problem };
    return { text: '✘ after bad', cls: 'bad', title: `follows version ${r.first_bad}, which does not verify` };
  }
  if (!r.ok) return { text: '✘', cls: 'bad', title: r.problem };
  if (id > r.versions_checked) return { text: 'not checked yet', cls: 'muted', title: 'committed after the last verification' };
  return { text: '✔ verified', cls: 'ok', title: 'hash chain and signature check out' };
}

export function statsTable(d: DiffStats): HTMLElement {
  const row = (k: string, key: keyof DiffStats, text: string) =>
    el('tr', {}, el('th', {}, k), el('td', { 'data-stat': key, 'data-value': String(d[key]) }, text));
  return el(
    'table',
    { class: 'kv' },
    row('cut', 'cut_m3', `${fmt1(d.cut_m3)} m³`),
    row('fill', 'fill_m3', `${fmt1(d.fill_m3)} m³`),
    row('net (fill − cut)', 'net_m3', `${fmt1(d.net_m3)} ± ${fmt1(d.net_sigma_m3)} m³`),
    row('observed area (both)', 'area_m2', `${fmt1(d.area_m2)} m² (${fmtInt(d.cells)} cells)`),
    row('cut area', 'cut_area_m2', `${fmt1(d.cut_area_m2)} m²`),
    row('fill area', 'fill_area_m2', `${fmt1(d.fill_area_m2)} m²`),
    row('max lowering', 'max_lowering_m', `${fmt2(d.max_lowering_m)} m`),
    row('max raising', 'max_raising_m', `${fmt2(d.max_raising_m)} m`),
    el('tr', {}, el('th', {}, 'changed tiles'), el('td', {}, fmtInt(d.changed_tiles.length))),
  );
}

/** The downloads of version `v` (and of the difference `diff` when its overlay is shown). */
export function downloads(site: Site | null, v: number, diff: { from: number; to: number } | null): HTMLElement[] {
  const link = (href: string, text: string, file: string) => el('a', { href: apiUrl(href), download: file }, text);
  const pem = site?.public_key_pem
    ? el('a', { href: URL.createObjectURL(new Blob([site.public_key_pem], { type: 'application/x-pem-file' })), download: 'site-public-key.pem' }, 'site public key (PEM, Ed25519)')
    : null;
  const cmd = `strata export dem --store DIR --version ${v} --out site-v${v}.tif`;
  const copy = el('button', { class: 'link', onclick: () => void navigator.clipboard?.writeText(cmd).catch(() => {}) }, 'copy');
  return [
    el('h2', {}, 'Downloads'),
    el(
      'ul',
      {},
      el('li', {}, link(`api/v1/versions/${v}`, `version ${v} provenance (JSON)`, `version-${v}.json`)),
      el('li', {}, link(`api/v1/versions/${v}/changes`, `version ${v} changed tiles (JSON)`, `version-${v}-changes.json`)),
      diff ? el('li', {}, link(`api/v1/diff?from=${diff.from}&to=${diff.to}`, `difference ${diff.from} → ${diff.to} (JSON)`, `diff-${diff.from}-${diff.to}.json`)) : null,
      el('li', {}, link(`tiles/dem.json?encoding=terrarium&v=${v}`, `DEM TileJSON at version ${v}`, `dem-v${v}.json`)),
      el('li', {}, link('api/v1/verify', 'verification report (JSON)', 'verify.json')),
      el(
        'li',
        {},
        link('api/v1/head', 'signed head of the history (JSON)', 'head.json'),
        ': keep it; on the server, ',
        el('code', {}, 'strata verify --store DIR --head head.json'),
        ' fails if the history no longer reaches it',
      ),
      pem ? el('li', {}, pem) : null,
    ),
    el('p', { class: 'small' }, 'Whole-site DEM as a Cloud Optimized GeoTIFF (site CRS ', site?.projected_crs ?? '', '), on the server:'),
    el('div', { class: 'cmd' }, el('code', {}, cmd), copy),
  ];
}
