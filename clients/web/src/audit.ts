// Auditor view: every version with its provenance and verification status, the map at any
// version, the difference of two versions as a colour overlay with cut/fill volumes in the
// site's metric frame, what to download, and (at the top) whether the server's history still
// reaches the signed head this browser saw last (src/audit_head.ts).

import { api, errorText, type DiffStats, type Site, type VerifyReport, type VersionDetail, type VersionSummary } from './api';
import { HeadBanner } from './audit_head';
import { downloads, statsTable, verifyState } from './audit_parts';
import type { Live } from './live';
import { createSiteMap, setDiffOverlay, setMapVersion, type SiteMap } from './maps';
import { el, errorBox, fmtCompact, fmtDuration, fmtInt, fmtTime, shortHash } from './ui';

export class AuditView {
  private site: Site | null = null;
  private versions: VersionSummary[] = [];
  private verify: VerifyReport | null = null;
  private verifyError = '';
  private viewVersion = 0;
  private from = 0;
  private to = 0;
  sm: SiteMap | null = null;
  diff: DiffStats | null = null;
  private diffAbort: AbortController | null = null;
  private active = false;
  private loading: Promise<void> | null = null;
  private refreshTimer = 0;

  private verifyEl = el('div', { class: 'verify', id: 'verify' });
  private tableEl = el('div', { class: 'table-box' });
  private detailEl = el('div', { class: 'detail' });
  private mapBox = el('div', { class: 'map-box audit-map', id: 'map-audit' });
  private mapTitle = el('div', { class: 'map-title' });
  private diffEl = el('div', { class: 'diff', id: 'diff' });
  private downloadsEl = el('div', { class: 'downloads' });
  private message = el('div', { class: 'view-message', hidden: true });
  private errorEl = el('div', {});
  readonly head = new HeadBanner();

  constructor(private readonly root: HTMLElement, live: Live) {
    root.append(
      el(
        'div',
        { class: 'audit' },
        this.head.el,
        el(
          'div',
          { class: 'audit-left' },
          this.errorEl,
          this.verifyEl,
          el('h2', {}, 'Versions'),
          this.tableEl,
          this.detailEl,
        ),
        el('div', { class: 'audit-right' }, this.mapTitle, this.mapBox, this.diffEl, this.downloadsEl),
      ),
      this.message,
    );
    live.on((m) => {
      if ((m.type !== 'version' && m.type !== 'resync') || !this.site?.bounds) return;
      // A burst of versions (an ingest committing often): one refresh, one verification.
      window.clearTimeout(this.refreshTimer);
      this.refreshTimer = window.setTimeout(() => void this.refreshList(), 1000);
    });
  }

  setSite(site: Site): void {
    this.site = site;
    if (this.sm) {
      this.sm.map.remove();
      this.sm = null;
    }
    if (!site.bounds || !site.zooms || site.latest_version < 1) {
      this.versions = [];
      this.message.hidden = false;
      this.message.replaceChildren(
        el(
          'div',
          {},
          el('p', {}, 'No versions yet: this store is empty. Versions appear here as they are committed.'),
          this.head.emptyWarning(site.name),
        ),
      );
      this.root.querySelector('.audit')?.setAttribute('hidden', '');
      return;
    }
    this.message.hidden = true;
    this.root.querySelector('.audit')?.removeAttribute('hidden');
    this.viewVersion = site.latest_version;
    this.loading = this.load();
    if (this.active) this.createMap();
  }

  show(): void {
    this.active = true;
    if (!this.sm && this.site?.bounds) this.createMap();
    this.sm?.map.resize();
  }

  hide(): void {
    this.active = false;
  }

  /** Resolves when the version list and verification have loaded (tests). */
  loaded(): Promise<void> {
    return this.loading ?? Promise.resolve();
  }

  private createMap(): void {
    this.sm = createSiteMap(this.mapBox, this.site!, this.viewVersion);
    void this.sm.ready.then(() => {
      if (this.from && this.to && this.diffShown) setDiffOverlay(this.sm!, this.site!, { from: this.from, to: this.to });
    });
    this.sm.map.on('error', () => {
      const errs = this.sm?.errors ?? [];
      this.errorEl.replaceChildren(...errs.slice(-2).map((e) => errorBox(`map: ${e}`)));
    });
    this.updateMapTitle();
  }

  private diffShown = false;

  private async load(): Promise<void> {
    this.errorEl.replaceChildren();
    try {
      this.versions = await api.allVersions();
    } catch (e) {
      this.errorEl.replaceChildren(errorBox(errorText(e)));
      return;
    }
    if (this.versions.length) {
      this.to = this.versions[this.versions.length - 1].id;
      this.from = this.versions.length > 1 ? this.versions[this.versions.length - 2].id : this.to;
    }
    this.renderTable();
    this.renderDiff();
    this.renderDownloads();
    void this.showDetail(this.viewVersion);
    await Promise.all([this.runVerify(), this.head.check(this.versions)]);
  }

  private async refreshList(): Promise<void> {
    try {
      const last = this.versions.length ? this.versions[this.versions.length - 1].id : 0;
      let after = last;
      for (;;) {
        const p = await api.versionsPage(after);
        this.versions.push(...p.versions.filter((v) => v.id > last));
        if (p.next_after == null || !p.versions.length) break;
        after = p.next_after;
      }
      if (this.site) this.site = { ...this.site, latest_version: this.versions[this.versions.length - 1]?.id ?? 0 };
      this.renderTable();
      this.renderDiff();
      await Promise.all([this.runVerify(), this.head.check(this.versions)]);
    } catch (e) {
      this.errorEl.replaceChildren(errorBox(errorText(e)));
    }
  }

  private async runVerify(): Promise<void> {
    this.verifyEl.replaceChildren(el('span', { class: 'muted' }, 'verifying the hash chain and signatures…'));
    try {
      this.verify = await api.verify();
      this.verifyError = '';
    } catch (e) {
      this.verify = null;
      this.verifyError = errorText(e);
    }
    this.renderVerify();
    this.renderTable();
  }

  private renderVerify(): void {
    const r = this.verify;
    const again = el('button', { class: 'link', onclick: () => void this.runVerify() }, 'verify again');
    if (!r) {
      this.verifyEl.replaceChildren(errorBox(`verification unavailable: ${this.verifyError}`), again);
      return;
    }
    const checks = r.checks?.length ? ` (${r.checks.join(', ')})` : '';
    this.verifyEl.className = `verify ${r.ok ? 'ok' : 'bad'}`;
    this.verifyEl.replaceChildren(
      r.ok
        ? el('span', {}, `✔ History verified: ${r.versions_checked} version${r.versions_checked === 1 ? '' : 's'} checked${checks}. `)
        : el('span', {}, `✘ History does NOT verify: first bad version ${r.first_bad ?? '?'}: ${r.problem}. `),
      again,
    );
  }

  private renderTable(): void {
    const radio = (name: 'from' | 'to', id: number) => {
      const r = el('input', { type: 'radio', name: `diff-${name}`, value: String(id), 'aria-label': `${name} version ${id}`, checked: (name === 'from' ? this.from : this.to) === id }) as HTMLInputElement;
      r.addEventListener('click', (ev) => ev.stopPropagation());
      r.addEventListener('change', () => {
        if (name === 'from') this.from = id;
        else this.to = id;
        this.renderDiff();
      });
      return r;
    };
    const rows = this.versions
      .slice()
      .reverse()
      .map((v) => {
        const vs = verifyState(this.verify, this.verifyError, v.id);
        const [day, clock] = fmtTime(v.commit_time_s).split(' ');
        const tr = el(
          'tr',
          { 'data-version': v.id, class: v.id === this.viewVersion ? 'selected' : '', title: 'show this version on the map' },
          el('td', { class: 'num' }, String(v.id)),
          el('td', { title: fmtTime(v.commit_time_s) }, day, el('br'), el('span', { class: 'muted' }, clock ?? '')),
          el('td', { title: `data ${fmtTime(v.data_time_s[0])} – ${fmtTime(v.data_time_s[1])}` }, fmtDuration(v.data_time_s[1] - v.data_time_s[0])),
          el('td', {}, v.vehicle || '–'),
          el('td', { class: 'log', title: `${v.log_name}\nSHA-256 ${v.log_sha256}` }, v.log_name || '–'),
          el('td', { class: 'num', title: fmtInt(v.counts.pings) }, fmtCompact(v.counts.pings)),
          el('td', { class: 'num', title: fmtInt(v.counts.points) }, fmtCompact(v.counts.points)),
          el('td', { class: 'num', title: fmtInt(v.counts.rejected) }, fmtCompact(v.counts.rejected)),
          el('td', { class: 'num', title: fmtInt(v.counts.leaves) }, fmtCompact(v.counts.leaves)),
          el('td', { class: 'hash', title: v.hash }, shortHash(v.hash)),
          el('td', { class: `verified ${vs.cls}`, title: vs.title }, vs.text),
          el('td', { class: 'pick' }, radio('from', v.id)),
          el('td', { class: 'pick' }, radio('to', v.id)),
        );
        tr.addEventListener('click', () => this.selectVersion(v.id));
        return tr;
      });
    const th = (t: string, title?: string) => el('th', { title }, t);
    this.tableEl.replaceChildren(
      el(
        'table',
        { class: 'versions', id: 'versions-table' },
        el(
          'thead',
          {},
          el(
            'tr',
            {},
            th('#'),
            th('committed', 'commit time, UTC'),
            th('data', 'time span of the data (hover a cell for the times)'),
            th('vehicle'),
            th('log', 'log file name; hover for its SHA-256'),
            th('pings'),
            th('points'),
            th('rej.', 'rejected measurements'),
            th('leaves', 'changed TSDF leaf nodes'),
            th('hash', 'version hash (hover for all of it)'),
            th('status', 'GET /api/v1/verify'),
            th('from', 'diff from'),
            th('to', 'diff to'),
          ),
        ),
        el('tbody', {}, rows),
      ),
    );
  }

  private selectVersion(id: number): void {
    this.viewVersion = id;
    for (const tr of this.tableEl.querySelectorAll('tr[data-version]'))
      tr.classList.toggle('selected', Number((tr as HTMLElement).dataset.version) === id);
    if (this.sm && this.site) {
      const apply = () => setMapVersion(this.sm!, this.site!, id);
      if (this.sm.map.isStyleLoaded()) apply();
      else void this.sm.ready.then(apply);
    }
    this.updateMapTitle();
    this.renderDownloads();
    void this.showDetail(id);
  }

  private updateMapTitle(): void {
    this.mapTitle.replaceChildren(
      el('b', {}, `Version ${this.viewVersion}`),
      this.diffShown ? el('span', {}, ` · overlay: difference ${this.from} → ${this.to}`) : el('span', { class: 'muted' }, ' · pick a row to see another version'),
    );
  }

  private async showDetail(id: number): Promise<void> {
    this.detailEl.replaceChildren(el('p', { class: 'muted' }, `loading version ${id}…`));
    let d: VersionDetail;
    try {
      d = await api.version(id);
    } catch (e) {
      this.detailEl.replaceChildren(errorBox(errorText(e)));
      return;
    }
    if (this.viewVersion !== id) return;
    const row = (k: string, v: string | HTMLElement) => el('tr', {}, el('th', {}, k), el('td', {}, v));
    const pre = (v: unknown) => el('pre', {}, typeof v === 'string' ? v : JSON.stringify(v, null, 2));
    this.detailEl.replaceChildren(
      el('h3', {}, `Version ${d.id} provenance`),
      el(
        'table',
        { class: 'kv' },
        row('parent', String(d.parent)),
        row('committed', fmtTime(d.commit_time_s)),
        row('data', `${fmtTime(d.data_time_s[0])} – ${fmtTime(d.data_time_s[1])}`),
        row('vehicle', d.vehicle),
        row('log', `${d.log_name} (SHA-256 ${d.log_sha256})`),
        row('software', d.software),
        row('hash', el('code', {}, d.hash)),
        row('delta hash', el('code', {}, d.delta_hash)),
        row('tiles hash', el('code', {}, d.tiles_hash)),
        row('signature (Ed25519)', el('code', { class: 'wrap' }, d.signature_ed25519)),
      ),
      el('details', {}, el('summary', {}, 'processing parameters'), pre(d.parameters)),
      el('details', {}, el('summary', {}, 'calibration'), pre(d.calibration)),
    );
  }

  private renderDiff(): void {
    const legend = el(
      'div',
      { class: 'diff-legend', id: 'diff-legend' },
      el('div', { class: 'ramp-row' }, el('span', { class: 'lbl' }, 'cut (lowered)'), el('span', { class: 'ramp cut' }), el('span', { class: 'end' }, '≥ 2 m')),
      el('div', { class: 'ramp-row' }, el('span', { class: 'lbl' }, 'fill (raised)'), el('span', { class: 'ramp fill' }), el('span', { class: 'end' }, '≥ 2 m')),
      el('div', { class: 'muted small' }, 'from 0.05 m; transparent below 0.05 m or where either version is unobserved'),
    );
    const button = el('button', { id: 'diff-run', class: 'primary', onclick: () => void this.runDiff() }, `Compare ${this.from} → ${this.to}`);
    const hide = el('button', { class: 'link', onclick: () => this.hideDiff(), hidden: !this.diffShown }, 'hide overlay');
    this.diffEl.replaceChildren(
      el('h2', {}, 'Difference'),
      el('p', { class: 'muted small' }, 'Pick “from” and “to” in the table. Volumes are in the site’s metric frame over cells observed in both versions.'),
      el('div', { class: 'diff-actions' }, button, hide),
      el('div', { class: 'diff-stats', id: 'diff-stats' }, this.diff && this.diff.from === this.from && this.diff.to === this.to ? statsTable(this.diff) : ''),
      legend,
    );
  }

  private hideDiff(): void {
    this.diffShown = false;
    if (this.sm) setDiffOverlay(this.sm, this.site!, null);
    this.updateMapTitle();
    this.renderDiff();
  }

  private async runDiff(): Promise<void> {
    const { from, to } = this;
    if (!from || !to || !this.site) return;
    this.diffShown = true;
    if (this.sm) {
      const apply = () => setDiffOverlay(this.sm!, this.site!, { from, to });
      if (this.sm.map.isStyleLoaded()) apply();
      else void this.sm.ready.then(apply);
    }
    this.updateMapTitle();
    this.renderDiff();
    this.renderDownloads();
    const stats = this.diffEl.querySelector('#diff-stats')!;
    stats.replaceChildren(el('p', { class: 'muted', id: 'diff-busy' }, `computing ${from} → ${to} (the first time can take several seconds)…`));
    this.diffAbort?.abort();
    const abort = new AbortController();
    this.diffAbort = abort;
    try {
      const d = await api.diff(from, to, abort.signal);
      if (abort.signal.aborted) return;
      this.diff = d;
      stats.replaceChildren(statsTable(d));
    } catch (e) {
      if ((e as Error).name === 'AbortError') return;
      stats.replaceChildren(errorBox(errorText(e)));
    }
  }

  private renderDownloads(): void {
    this.downloadsEl.replaceChildren(...downloads(this.site, this.viewVersion, this.diffShown ? { from: this.from, to: this.to } : null));
  }
}
