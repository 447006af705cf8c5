// The head line at the top of the audit view: the server's signed head (GET /api/v1/head)
// against the one this browser kept (src/head_watch.ts decides and words it), a warning that
// stays until accepted when the server's history went back or was rewritten.

import { api, ApiError, errorText, type Head, type VersionSummary } from './api';
import {
  compareHeads,
  emptyStoreMessage,
  headMessage,
  KEEP_STATUSES,
  keepHead,
  keptHead,
  loadHead,
  parseHead,
  type HeadStatus,
  type HeadStorage,
} from './head_watch';
import { el, errorBox, fmtTime } from './ui';

function browserStorage(): HeadStorage | null {
  try {
    return window.localStorage;
  } catch {
    return null; // storage disabled: nothing is kept
  }
}

/** The hash of the server's version `id` now: GET api/v1/versions/{id} (404: it has none), else the loaded list's. */
async function hashOnServer(id: number, versions: VersionSummary[]): Promise<string | undefined> {
  try {
    return (await api.version(id)).hash;
  } catch (e) {
    if (e instanceof ApiError && e.status === 404) return undefined;
    const v = versions.find((x) => x.id === id);
    if (v) return v.hash;
    throw e;
  }
}

export class HeadBanner {
  readonly el = el('div', { class: 'head-watch', id: 'head-watch' });
  /** The last check's answer (tests), null before one or when it failed. */
  status: HeadStatus | null = null;
  private readonly storage = browserStorage();
  private readonly origin = window.location.origin;
  private checks = 0;
  private keptUrl = '';

  /** Compares the server's head with the kept one and keeps it unless the history went back or was rewritten. */
  async check(versions: VersionSummary[]): Promise<void> {
    const n = ++this.checks;
    let current: Head;
    let kept: Head | null;
    let hashAt: (id: number) => string | undefined;
    try {
      const served = parseHead(await api.head());
      if (!served) throw new Error('GET /api/v1/head: not a strata-head/1 head');
      current = served;
      kept = keptHead(this.storage, this.origin, current.site);
      // Only an apparent advance needs the server's hash of the kept version.
      const k = kept && kept.site === current.site && kept.version < current.version ? kept.version : 0;
      const h = k ? await hashOnServer(k, versions) : undefined;
      hashAt = (id) => (id === k ? h : undefined);
    } catch (e) {
      if (n !== this.checks) return;
      this.status = null;
      this.el.className = 'head-watch';
      this.el.replaceChildren(errorBox(`head check unavailable: ${errorText(e)}`));
      return;
    }
    if (n !== this.checks) return; // a later check is on its way
    const status = compareHeads(kept, current, hashAt);
    const stored = KEEP_STATUSES.includes(status) && keepHead(this.storage, this.origin, current);
    this.render(status, kept, current, hashAt, stored);
  }

  /** For a store with no versions: the warning when a head of `site` was kept here, else null. */
  emptyWarning(site: string): HTMLElement | null {
    const kept = loadHead(this.storage, this.origin, site);
    this.status = kept ? 'rolled-back' : null;
    return kept ? el('div', { class: 'head-watch warn', role: 'alert' }, `⚠ ${emptyStoreMessage(kept)}`) : null;
  }

  private render(status: HeadStatus, kept: Head | null, current: Head, hashAt: (id: number) => string | undefined, stored: boolean): void {
    this.status = status;
    this.el.dataset.status = status;
    if (this.keptUrl) URL.revokeObjectURL(this.keptUrl);
    this.keptUrl = '';
    const text = headMessage(status, kept, current, hashAt);
    if (KEEP_STATUSES.includes(status)) {
      this.el.className = 'head-watch';
      const title = `The signed head of the server's history (version ${current.version} committed ${fmtTime(current.commit_time_s)}, hash ${current.hash}). This browser warns if the server's history later goes back or is rewritten.`;
      const note = stored ? '' : ' — not kept: this browser’s storage is disabled';
      this.el.replaceChildren(el('span', { class: 'muted', title }, text, note));
      return;
    }
    this.keptUrl = kept ? URL.createObjectURL(new Blob([JSON.stringify(kept)], { type: 'application/json' })) : '';
    const accept = () => {
      const ok = keepHead(this.storage, this.origin, current);
      this.render('same', current, current, hashAt, ok);
    };
    this.el.className = 'head-watch warn';
    const keptLink = this.keptUrl
      ? el('a', { href: this.keptUrl, download: 'kept-head.json', title: 'check it on the server: strata verify --store DIR --head kept-head.json' }, 'kept head (JSON)')
      : '';
    this.el.replaceChildren(
      el('span', { role: 'alert' }, `⚠ ${text} `),
      keptLink,
      ' ',
      el('button', { class: 'link', id: 'head-accept', onclick: accept, title: 'keep the server’s head as the one seen here' }, 'accept this history'),
    );
  }
}
