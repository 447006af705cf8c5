// Level of detail (src/tile_lod.ts): the split decision, the quadtree selection that shows
// children only once they have all loaded, load order, eviction, and a tile's footprint.
import { strict as assert } from 'node:assert';
import { test } from 'node:test';

import { EnuFrame, tileBounds, tileKey, type Bounds, type TileId } from '../../src/geo';
import {
  isSettled,
  selectLod,
  shouldSplit,
  sortForLoading,
  stillWanted,
  tileFootprint,
  tilesToEvict,
  type LodTile,
  type TileState,
} from '../../src/tile_lod';
import { near } from './near';

test('split: below the native zoom, on screen, nearer than lodFactor x the tile width', () => {
  // a 100 m tile at zoom 17 of 18, Detail "medium" (2): splits nearer than 200 m
  assert.equal(shouldSplit(17, 18, true, 199.9, 2, 100), true);
  assert.equal(shouldSplit(17, 18, true, 200, 2, 100), false);
  assert.equal(shouldSplit(17, 18, true, 0, 2, 100), true); // the camera over the tile
  assert.equal(shouldSplit(18, 18, true, 0, 2, 100), false); // native zoom: no finer tiles
  assert.equal(shouldSplit(17, 18, false, 10, 2, 100), false); // off screen
  // Detail "high" (3.5) splits farther out, "low" (1) nearer
  assert.equal(shouldSplit(17, 18, true, 300, 3.5, 100), true);
  assert.equal(shouldSplit(17, 18, true, 150, 1, 100), false);
  assert.equal(shouldSplit(17, 18, true, 99, 1, 100), true);
});

test('settled states: loaded with data, empty (204) or failed', () => {
  const states: TileState[] = ['idle', 'loading', 'ready', 'empty', 'error'];
  assert.deepEqual(states.filter(isSettled), ['ready', 'empty', 'error']);
});

interface Node {
  name: string;
  state: TileState;
  split: boolean;
  kids: Node[];
  touched: number;
}
const node = (name: string, state: TileState, split = false, kids: Node[] = []): Node => ({ name, state, split, kids, touched: 0 });
const tree = {
  touch: (n: Node) => void n.touched++,
  state: (n: Node) => n.state,
  split: (n: Node) => n.split,
  children: (n: Node) => n.kids,
  drawable: (n: Node) => n.state === 'ready',
};
const names = (ns: Node[]) => ns.map((n) => n.name);
const quad = (p: string, states: TileState[]) => states.map((s, i) => node(`${p}${i}`, s));

test('selection: a tile that should split shows its children only when all have settled', () => {
  // not splitting: the root alone
  assert.deepEqual(names(selectLod([node('r', 'ready', false, quad('c', ['ready', 'ready', 'ready', 'ready']))], tree)), ['r']);
  // splitting, all four children loaded: the children
  assert.deepEqual(names(selectLod([node('r', 'ready', true, quad('c', ['ready', 'ready', 'ready', 'ready']))], tree)), ['c0', 'c1', 'c2', 'c3']);
  // one child still loading: the parent stays (no hole), and every child is touched (queued)
  const kids = quad('c', ['ready', 'loading', 'idle', 'ready']);
  assert.deepEqual(names(selectLod([node('r', 'ready', true, kids)], tree)), ['r']);
  assert.deepEqual(kids.map((k) => k.touched), [1, 1, 1, 1]);
  // a child without data (204) or failed is settled: the others show, it stays empty
  assert.deepEqual(names(selectLod([node('r', 'ready', true, quad('c', ['ready', 'empty', 'error', 'ready']))], tree)), ['c0', 'c3']);
  // a parent that has not loaded itself: nothing to draw yet
  assert.deepEqual(names(selectLod([node('r', 'loading', true, quad('c', ['ready', 'idle', 'ready', 'ready']))], tree)), []);
});

test('selection: recursion down the levels, several roots', () => {
  const deep = node('c1', 'ready', true, quad('g', ['ready', 'ready', 'ready', 'ready']));
  const half = node('c2', 'ready', true, quad('h', ['ready', 'loading', 'ready', 'ready']));
  const root = node('r', 'ready', true, [node('c0', 'ready'), deep, half, node('c3', 'ready')]);
  const other = node('s', 'ready');
  assert.deepEqual(names(selectLod([root, other], tree)), ['c0', 'g0', 'g1', 'g2', 'g3', 'c2', 'c3', 's']);
  assert.ok(root.touched >= 1 && deep.kids.every((k) => k.touched >= 1) && half.kids.every((k) => k.touched === 1));
});

const lt = (z: number, state: TileState, lastUsed: number, x = 0): LodTile => ({ id: { z, x, y: 0 }, state, lastUsed });

test('the load queue: idle tiles used this frame or the last, coarsest then nearest first', () => {
  const q = [lt(18, 'idle', 10, 1), lt(17, 'idle', 9, 2), lt(17, 'idle', 8, 3), lt(17, 'loading', 10, 4), lt(18, 'idle', 10, 5)];
  const wanted = stillWanted(q, 10);
  assert.deepEqual(wanted.map((t) => t.id.x), [1, 2, 5]);
  const dist: Record<number, number> = { 1: 50, 2: 500, 5: 20 };
  assert.deepEqual(sortForLoading(wanted, (t) => dist[t.id.x]).map((t) => t.id.x), [2, 5, 1]);
});

test('eviction: least recently used beyond the limit, never a tile of this frame', () => {
  const cached = [5, 1, 3, 9, 2].map((u, i) => lt(18, 'ready', u, i));
  assert.deepEqual(tilesToEvict(cached, 3, 10).map((t) => t.lastUsed), [1, 2]);
  assert.deepEqual(tilesToEvict(cached, 5, 10), []);
  assert.deepEqual(tilesToEvict(cached, 1, 3).map((t) => t.lastUsed), [1, 2]); // 3 is this frame's
  assert.deepEqual(cached.map((t) => t.lastUsed), [5, 1, 3, 9, 2], 'the input is left as it was');
});

test("footprint: a tile's width, and its box clipped to the site", () => {
  const id: TileId = { z: 18, x: 131072, y: 131071 }; // the tile north-east of (0, 0)
  const tb = tileBounds(id);
  const f = new EnuFrame(0, 0, 0);
  // a site larger than the tile: the whole tile, 2 pi a / 2^18 wide at the equator
  const whole = tileFootprint(id, [-1, -1, 1, 1], f);
  near(whole.sizeM, 152.8740565703525, 0.01, 'sizeM');
  near(whole.min[0], 0, 1e-6, 'west edge at the origin');
  near(whole.max[1], 0, 1e-6, 'south edge at the origin (z = -north)');
  near(whole.max[0], 152.874, 0.01, 'east edge');
  assert.ok(whole.min[1] < -150 && whole.min[1] > -153, `north edge ${whole.min[1]}`);
  // a site over the tile's south-west quarter: the box is clipped, the width is not
  const site: Bounds = [-1, -1, (tb[0] + tb[2]) / 2, (tb[1] + tb[3]) / 2];
  const part = tileFootprint(id, site, f);
  assert.equal(part.sizeM, whole.sizeM);
  near(part.max[0], whole.max[0] / 2, 0.01, 'clipped east edge');
  near(part.min[1], whole.min[1] / 2, 0.01, 'clipped north edge');
  assert.equal(tileKey(id), '18/131072/131071');
});
