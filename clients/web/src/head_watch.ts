// The signed head of the server's history (GET /api/v1/head) as this browser keeps it: whether
// the server's history still reaches the head seen here last, what to tell the auditor, and
// where the head is kept (localStorage, by the page's origin and the site's name). Verification
// alone cannot see a rollback (a store whose newest versions were deleted still has a valid
// chain); a kept head can. No DOM here: tests/unit/head_watch.test.ts.

import type { Head } from './api';

/**
 * first-seen: nothing kept here yet; same: the kept head; advanced: later versions on top of the
 * kept one; rolled-back: the latest version is older than the kept one; rewritten: the kept
 * version has another hash now (or is gone under later versions); other-site: another site.
 */
export type HeadStatus = 'first-seen' | 'same' | 'advanced' | 'rolled-back' | 'rewritten' | 'other-site';

/** The statuses after which the server's head replaces the kept one by itself. */
export const KEEP_STATUSES: readonly HeadStatus[] = ['first-seen', 'same', 'advanced'];

const sameHash = (a: string, b: string) => a.toLowerCase() === b.toLowerCase();

/**
 * `current` (the server's head now) against `kept` (the head last seen here). `versionHashAt`
 * gives the hash of the server's version `id` now, undefined where it has none; it is asked
 * only for kept.version, and only when the server's latest version is a later one.
 */
export function compareHeads(
  kept: Head | null,
  current: Head,
  versionHashAt: (id: number) => string | undefined,
): HeadStatus {
  if (!kept) return 'first-seen';
  if (kept.site !== current.site) return 'other-site';
  if (current.version < kept.version) return 'rolled-back';
  if (current.version === kept.version) return sameHash(current.hash, kept.hash) ? 'same' : 'rewritten';
  const h = versionHashAt(kept.version);
  return h !== undefined && sameHash(h, kept.hash) ? 'advanced' : 'rewritten';
}

/** "3f9a0c12de…": the start of a hash, for people. */
export const hashStart = (h: string) => `${h.slice(0, 10)}…`;

/** The line the audit view shows for `status` (compareHeads' answer for the same arguments). */
export function headMessage(
  status: HeadStatus,
  kept: Head | null,
  current: Head,
  versionHashAt: (id: number) => string | undefined,
): string {
  const fine = `head: version ${current.version}, hash ${hashStart(current.hash)} (kept in this browser)`;
  if (!kept || status === 'first-seen' || status === 'same' || status === 'advanced') return fine;
  const k = kept.version;
  switch (status) {
    case 'rolled-back':
      return `The server's history went back: it reached version ${k} (hash ${hashStart(kept.hash)}) when last seen here, now its latest is version ${current.version}.`;
    case 'rewritten': {
      const now = current.version === k ? current.hash : versionHashAt(k);
      const latest = current.version === k ? '' : ` (its latest is version ${current.version})`;
      return `The server's history was rewritten: version ${k} had hash ${hashStart(kept.hash)} when last seen here, now ${now === undefined ? `the server has no version ${k}` : `it has hash ${hashStart(now)}`}${latest}.`;
    }
    case 'other-site':
      return `This server now serves site "${current.site}" (latest version ${current.version}, hash ${hashStart(current.hash)}), not site "${kept.site}", which it served when last seen here (version ${k}, hash ${hashStart(kept.hash)}).`;
  }
}

/** The line for a server whose store has no versions (GET /api/v1/head: 404) where a head was kept. */
export function emptyStoreMessage(kept: Head): string {
  return `The server's history went back: it reached version ${kept.version} (hash ${hashStart(kept.hash)}) when last seen here, now it has no versions.`;
}

/** A head as served or kept (strata-head/1), or null for anything else. Only its own fields, in order. */
export function parseHead(v: unknown): Head | null {
  if (!v || typeof v !== 'object') return null;
  const o = v as Record<string, unknown>;
  const hex = (x: unknown, n: number) => typeof x === 'string' && x.length === n && /^[0-9a-f]+$/i.test(x);
  if (o.format !== 'strata-head/1' || typeof o.site !== 'string') return null;
  if (typeof o.version !== 'number' || !Number.isSafeInteger(o.version) || o.version < 1) return null;
  if (!hex(o.hash, 64) || !hex(o.signature_ed25519, 128)) return null;
  if (typeof o.commit_time_s !== 'number' || !Number.isFinite(o.commit_time_s)) return null;
  return {
    format: o.format,
    site: o.site,
    version: o.version,
    hash: o.hash as string,
    commit_time_s: o.commit_time_s,
    signature_ed25519: o.signature_ed25519 as string,
  };
}

/** What the storage helpers need of localStorage (tests pass a Map-backed one). */
export type HeadStorage = Pick<Storage, 'getItem' | 'setItem'>;

/** Where the head of `site` served at `origin` is kept. */
export const headKey = (origin: string, site: string) => `strata.head.${origin}.${site}`;
/** Where the name of the site whose head was kept last at `origin` is kept. */
export const lastSiteKey = (origin: string) => `strata.head-site.${origin}`;

function read(storage: HeadStorage | null, key: string): string | null {
  try {
    return storage?.getItem(key) ?? null;
  } catch {
    return null; // storage disabled: nothing kept
  }
}

/** The head kept for `site` at `origin`; null when none, or when what is kept is not a head. */
export function loadHead(storage: HeadStorage | null, origin: string, site: string): Head | null {
  const text = read(storage, headKey(origin, site));
  if (text === null) return null;
  try {
    return parseHead(JSON.parse(text));
  } catch {
    return null;
  }
}

/**
 * The head to compare the server's with: the one kept for `site`, else (a site not seen at this
 * origin before) the head of the site seen here last, so that compareHeads says other-site.
 */
export function keptHead(storage: HeadStorage | null, origin: string, site: string): Head | null {
  const own = loadHead(storage, origin, site);
  if (own) return own;
  const last = read(storage, lastSiteKey(origin));
  return last !== null && last !== site ? loadHead(storage, origin, last) : null;
}

/** Keeps `head` as the one last seen at `origin`; false where storage is disabled or full. */
export function keepHead(storage: HeadStorage | null, origin: string, head: Head): boolean {
  if (!storage) return false;
  try {
    storage.setItem(headKey(origin, head.site), JSON.stringify(head));
    storage.setItem(lastSiteKey(origin), head.site);
    return true;
  } catch {
    return false;
  }
}
