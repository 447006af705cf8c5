// The kept head (src/head_watch.ts): whether the server's history still reaches the head this
// browser saw last, the audit view's line for each answer, and where heads are kept.
import { strict as assert } from 'node:assert';
import { test } from 'node:test';

import type { Head } from '../../src/api';
import {
  compareHeads,
  emptyStoreMessage,
  hashStart,
  headKey,
  headMessage,
  KEEP_STATUSES,
  keepHead,
  keptHead,
  lastSiteKey,
  loadHead,
  parseHead,
  type HeadStorage,
} from '../../src/head_watch';

const H6 = '3e8286044388886ee0875bb280f40fc655f55c2016794d6eee8a6012f9555f29';
const H7 = '22a706ae67234e9fce89f07dead8e03e2c9d2e3a3eafa30c86fae1508074a672';
const H7B = 'cc422409a5abd72df4ff96f110383362fced442e9a2ac9ac9d01baaab106d5fe'; // another version 7
const H9 = '45e56db55964c2ea7d66590766543379f642ce975df6db1a730e5d88558ea6fa';
const S7 = 'afe5d892729af8e02a42e4d8523a15d55c419d26add97c0148e1285215504520b0d668b81a7ea839721accfcb8095749199e57309b4e799f5716bb7178b60e6e';
const S9 = '1e6b76a02da3306db2e073a46d418a133e5939af70cdf2f7174b7f95ca95966ce7824cb3635360957a4608782605ffc7e7c59a40c687c0c837151199b0088734';

const head = (version: number, hash: string, site = 'harbour-north', signature = S7): Head => ({
  format: 'strata-head/1',
  site,
  version,
  hash,
  commit_time_s: 1781150400 + version * 3600,
  signature_ed25519: signature,
});
const KEPT = head(7, H7);

/** The server's versions 1..n as GET /api/v1/versions lists them: id → hash. */
function server(hashes: Record<number, string>): { hashAt: (id: number) => string | undefined; asked: number[] } {
  const asked: number[] = [];
  return {
    asked,
    hashAt: (id) => {
      asked.push(id);
      return hashes[id];
    },
  };
}

test('compare: first-seen when nothing is kept, the server is not asked', () => {
  const s = server({ 7: H7 });
  assert.equal(compareHeads(null, KEPT, s.hashAt), 'first-seen');
  assert.deepEqual(s.asked, []);
});

test('compare: same version and hash is same (hex case aside)', () => {
  const s = server({ 7: H7 });
  assert.equal(compareHeads(KEPT, head(7, H7), s.hashAt), 'same');
  assert.equal(compareHeads(KEPT, head(7, H7.toUpperCase()), s.hashAt), 'same');
  assert.deepEqual(s.asked, []);
});

test('compare: advanced when later versions sit on the kept one', () => {
  const s = server({ 6: H6, 7: H7, 8: H7B, 9: H9 });
  assert.equal(compareHeads(KEPT, head(9, H9, 'harbour-north', S9), s.hashAt), 'advanced');
  assert.deepEqual(s.asked, [7]);
});

test('compare: rolled-back when the latest version is older than the kept one', () => {
  const s = server({ 6: H6 });
  assert.equal(compareHeads(KEPT, head(6, H6), s.hashAt), 'rolled-back');
  assert.equal(compareHeads(head(9, H9), head(7, H7), s.hashAt), 'rolled-back');
  assert.deepEqual(s.asked, []);
});

test('compare: rewritten when the kept version has another hash, or is gone under later ones', () => {
  // Same version number, another hash.
  assert.equal(compareHeads(KEPT, head(7, H7B), server({ 7: H7B }).hashAt), 'rewritten');
  // Later versions, on another version 7.
  const s = server({ 6: H6, 7: H7B, 9: H9 });
  assert.equal(compareHeads(KEPT, head(9, H9), s.hashAt), 'rewritten');
  assert.deepEqual(s.asked, [7]);
  // Later versions, no version 7 at all (GET /api/v1/versions/7: 404).
  assert.equal(compareHeads(KEPT, head(9, H9), server({ 6: H6, 9: H9 }).hashAt), 'rewritten');
});

test('compare: other-site before anything else, even with the same version and hash', () => {
  assert.equal(compareHeads(KEPT, head(7, H7, 'quarry-east'), server({ 7: H7 }).hashAt), 'other-site');
  assert.equal(compareHeads(KEPT, head(3, H6, 'quarry-east'), server({}).hashAt), 'other-site');
});

test('keep: only first-seen, same and advanced replace the kept head', () => {
  assert.deepEqual([...KEEP_STATUSES], ['first-seen', 'same', 'advanced']);
});

test('messages: a neutral line when fine, the versions and hashes when not', () => {
  assert.equal(hashStart(H7), '22a706ae67…');
  const none = server({}).hashAt;
  const fine = 'head: version 9, hash 45e56db559… (kept in this browser)';
  assert.equal(headMessage('first-seen', null, head(9, H9), none), fine);
  assert.equal(headMessage('advanced', KEPT, head(9, H9), server({ 7: H7 }).hashAt), fine);
  assert.equal(headMessage('same', KEPT, KEPT, none), 'head: version 7, hash 22a706ae67… (kept in this browser)');
  assert.equal(
    headMessage('rolled-back', KEPT, head(6, H6), none),
    "The server's history went back: it reached version 7 (hash 22a706ae67…) when last seen here, now its latest is version 6.",
  );
  assert.equal(
    headMessage('rewritten', KEPT, head(7, H7B), none),
    "The server's history was rewritten: version 7 had hash 22a706ae67… when last seen here, now it has hash cc422409a5….",
  );
  assert.equal(
    headMessage('rewritten', KEPT, head(9, H9), server({ 7: H7B }).hashAt),
    "The server's history was rewritten: version 7 had hash 22a706ae67… when last seen here, now it has hash cc422409a5… (its latest is version 9).",
  );
  assert.equal(
    headMessage('rewritten', KEPT, head(9, H9), none),
    "The server's history was rewritten: version 7 had hash 22a706ae67… when last seen here, now the server has no version 7 (its latest is version 9).",
  );
  assert.equal(
    headMessage('other-site', KEPT, head(3, H6, 'quarry-east'), none),
    'This server now serves site "quarry-east" (latest version 3, hash 3e82860443…), not site "harbour-north", which it served when last seen here (version 7, hash 22a706ae67…).',
  );
  assert.equal(
    emptyStoreMessage(KEPT),
    "The server's history went back: it reached version 7 (hash 22a706ae67…) when last seen here, now it has no versions.",
  );
});

test('parse: a strata-head/1 head, only its own fields; anything else is null', () => {
  const served = JSON.parse(
    `{"format":"strata-head/1","site":"harbour-north","version":9,"hash":"${H9}","commit_time_s":1781182800.25,"signature_ed25519":"${S9}"}`,
  );
  assert.deepEqual(parseHead({ ...served, extra: 1 }), {
    format: 'strata-head/1',
    site: 'harbour-north',
    version: 9,
    hash: H9,
    commit_time_s: 1781182800.25,
    signature_ed25519: S9,
  });
  assert.equal(parseHead(null), null);
  assert.equal(parseHead('head'), null);
  assert.equal(parseHead([]), null);
  assert.equal(parseHead({ ...served, format: 'strata-head/2' }), null);
  assert.equal(parseHead({ ...served, site: 7 }), null);
  assert.equal(parseHead({ ...served, version: 0 }), null);
  assert.equal(parseHead({ ...served, version: 9.5 }), null);
  assert.equal(parseHead({ ...served, version: '9' }), null);
  assert.equal(parseHead({ ...served, hash: H9.slice(1) }), null);
  assert.equal(parseHead({ ...served, hash: `${H9.slice(1)}g` }), null);
  assert.equal(parseHead({ ...served, signature_ed25519: H9 }), null);
  assert.equal(parseHead({ ...served, commit_time_s: null }), null);
});

/** A Map-backed Storage; `failing` makes setItem throw as a full or disabled one does. */
class FakeStorage implements HeadStorage {
  readonly items = new Map<string, string>();
  failing = false;
  getItem(key: string): string | null {
    return this.items.get(key) ?? null;
  }
  setItem(key: string, value: string): void {
    if (this.failing) throw new Error('QuotaExceededError');
    this.items.set(key, String(value));
  }
}

const ORIGIN = 'https://survey.example.org:8443';

test('storage: keys by origin and site name', () => {
  assert.equal(headKey(ORIGIN, 'harbour-north'), 'strata.head.https://survey.example.org:8443.harbour-north');
  assert.equal(lastSiteKey(ORIGIN), 'strata.head-site.https://survey.example.org:8443');
});

test('storage: keep then load round-trips the head as served', () => {
  const st = new FakeStorage();
  assert.equal(loadHead(st, ORIGIN, 'harbour-north'), null);
  assert.equal(keepHead(st, ORIGIN, KEPT), true);
  assert.equal(
    st.items.get('strata.head.https://survey.example.org:8443.harbour-north'),
    `{"format":"strata-head/1","site":"harbour-north","version":7,"hash":"${H7}","commit_time_s":1781175600,"signature_ed25519":"${S7}"}`,
  );
  assert.equal(st.items.get('strata.head-site.https://survey.example.org:8443'), 'harbour-north');
  assert.deepEqual(loadHead(st, ORIGIN, 'harbour-north'), KEPT);
  assert.equal(loadHead(st, 'http://localhost:8080', 'harbour-north'), null);
  // A later head replaces it.
  assert.equal(keepHead(st, ORIGIN, head(9, H9, 'harbour-north', S9)), true);
  assert.equal(loadHead(st, ORIGIN, 'harbour-north')?.version, 9);
  assert.equal(st.items.size, 2);
});

test('storage: bad stored JSON or a non-head is nothing kept', () => {
  const st = new FakeStorage();
  const key = headKey(ORIGIN, 'harbour-north');
  for (const bad of ['', '{', 'null', '42', '"strata-head/1"', '{"format":"strata-head/1","site":"harbour-north","version":7}']) {
    st.items.set(key, bad);
    assert.equal(loadHead(st, ORIGIN, 'harbour-north'), null, bad);
    assert.equal(keptHead(st, ORIGIN, 'harbour-north'), null, bad);
  }
});

test('storage: disabled or failing storage keeps nothing and throws nothing', () => {
  assert.equal(loadHead(null, ORIGIN, 'harbour-north'), null);
  assert.equal(keepHead(null, ORIGIN, KEPT), false);
  const throwing: HeadStorage = {
    getItem: () => {
      throw new Error('SecurityError');
    },
    setItem: () => {
      throw new Error('SecurityError');
    },
  };
  assert.equal(loadHead(throwing, ORIGIN, 'harbour-north'), null);
  assert.equal(keptHead(throwing, ORIGIN, 'harbour-north'), null);
  assert.equal(keepHead(throwing, ORIGIN, KEPT), false);
  const full = new FakeStorage();
  full.failing = true;
  assert.equal(keepHead(full, ORIGIN, KEPT), false);
  assert.equal(full.items.size, 0);
});

test('storage: a site not seen at this origin is compared with the one seen last (other-site)', () => {
  const st = new FakeStorage();
  keepHead(st, ORIGIN, KEPT);
  const other = head(3, H6, 'quarry-east');
  const kept = keptHead(st, ORIGIN, 'quarry-east');
  assert.deepEqual(kept, KEPT);
  assert.equal(compareHeads(kept, other, () => undefined), 'other-site');
  // Accepting it keeps it; from then on each site is compared with its own head.
  keepHead(st, ORIGIN, other);
  assert.deepEqual(keptHead(st, ORIGIN, 'quarry-east'), other);
  assert.deepEqual(keptHead(st, ORIGIN, 'harbour-north'), KEPT);
  assert.equal(compareHeads(keptHead(st, ORIGIN, 'harbour-north'), KEPT, () => undefined), 'same');
  // Another origin has nothing kept.
  assert.equal(keptHead(st, 'http://localhost:8080', 'quarry-east'), null);
});
