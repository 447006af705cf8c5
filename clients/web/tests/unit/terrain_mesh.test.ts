// A DEM tile's grid mesh (src/terrain_mesh.ts): bilinear sampling, the grid's vertices and
// triangles, clipping to the site, unobserved cells, and the skirts.
import { strict as assert } from 'node:assert';
import { test } from 'node:test';

import { TILE_SIZE } from '../../src/dem';
import { EnuFrame, tileBounds, type Bounds, type TileId } from '../../src/geo';
import { buildTerrainGrid, sampleHeights, skirtDepth } from '../../src/terrain_mesh';
import { near } from './near';

/** heights[j * TILE_SIZE + i] = f(i, j) */
const tileOf = (f: (i: number, j: number) => number) => {
  const h = new Float32Array(TILE_SIZE * TILE_SIZE);
  for (let j = 0; j < TILE_SIZE; j++) for (let i = 0; i < TILE_SIZE; i++) h[j * TILE_SIZE + i] = f(i, j);
  return h;
};

test('bilinear sampling between cell centres, clamped to the tile', () => {
  const ramp = tileOf((i, j) => i + 1000 * j);
  assert.equal(sampleHeights(ramp, 0, 0), 0);
  assert.equal(sampleHeights(ramp, 10.25, 0), 10.25);
  assert.equal(sampleHeights(ramp, 10, 2.5), 2510);
  assert.equal(sampleHeights(ramp, 255, 255), 255255); // the last cell
  assert.equal(sampleHeights(ramp, -0.5, -3), 0); // clamped
  assert.equal(sampleHeights(ramp, 300, 0), 255);
  const nan = tileOf((i) => (i === 11 ? NaN : -5));
  assert.equal(sampleHeights(nan, 3, 3), -5);
  assert.ok(Number.isNaN(sampleHeights(nan, 10.5, 3)), 'a NaN corner makes the sample NaN');
});

// the tile north-east of (0, 0) at zoom 18, about 153 m a side
const ID: TileId = { z: 18, x: 131072, y: 131071 };
const TB = tileBounds(ID);
const FRAME = new EnuFrame(0, 0, 0);
const SIZE = 152.87;
const ALL: Bounds = [-1, -1, 1, 1];

test('a flat, fully observed tile inside the site: (S+1)^2 vertices, 2 S^2 triangles, skirts all round', () => {
  const S = 4;
  const g = buildTerrainGrid(ID, tileOf(() => -10), ALL, FRAME, S, SIZE);
  const N = S + 1;
  const edgeVerts = 4 * N - 4; // each corner hangs one skirt vertex
  assert.equal(g.h.length, N * N + edgeVerts);
  assert.equal(g.pos.length, 3 * g.h.length);
  assert.equal(g.surface, 2 * S * S * 3);
  assert.equal(g.index.length - g.surface, 4 * S * 2 * 3); // two triangles per edge segment
  assert.equal(g.skirts.size, edgeVerts);
  assert.equal(g.hmin, -10);
  assert.equal(g.hmax, -10);
  assert.equal(g.skirtDepth, skirtDepth(SIZE));
  near(g.skirtDepth, SIZE * 0.05, 1e-12);
  assert.ok(g.h.every((h) => h === -10), 'skirt vertices carry their edge height');
  for (const [src, dst] of g.skirts) {
    assert.equal(g.pos[dst * 3], g.pos[src * 3]);
    near(g.pos[dst * 3 + 1], g.pos[src * 3 + 1] - g.skirtDepth, 1e-4);
    assert.equal(g.pos[dst * 3 + 2], g.pos[src * 3 + 2]);
  }
  // vertex 0 is the north-west corner, in world (east, up, -north) coordinates
  const [e, n, u] = FRAME.toEnu(TB[3], TB[0], -10);
  near(g.pos[0], e, 1e-4);
  near(g.pos[1], u, 1e-4);
  near(g.pos[2], -n, 1e-4);
  // the last grid vertex is the south-east corner
  const se = FRAME.toEnu(TB[1], TB[2], -10);
  const v = (N * N - 1) * 3;
  near(g.pos[v], se[0], 1e-4);
  near(g.pos[v + 2], -se[1], 1e-4);
  // triangles wind (a, c, b): north-west, south-west, north-east
  assert.deepEqual(g.index.slice(0, 6), [0, N, 1, 1, N, N + 1]);
});

test('heights: the vertices follow the cells (a north-south ramp)', () => {
  const g = buildTerrainGrid(ID, tileOf((_, j) => 0 - j / 10), ALL, FRAME, 2, SIZE);
  // rows at j = 0, 1/2, 1 of the tile sample cells -0.5 (clamped to 0), 127.5, 255.5 (clamped)
  assert.deepEqual(Array.from(g.h.slice(0, 9)), [0, 0, 0, -12.75, -12.75, -12.75, -25.5, -25.5, -25.5].map(Math.fround));
  assert.equal(g.hmin, Math.fround(-25.5));
  assert.equal(g.hmax, 0);
});

test('unobserved cells and the site edge leave no triangles', () => {
  const none = buildTerrainGrid(ID, tileOf(() => NaN), ALL, FRAME, 4, SIZE);
  assert.equal(none.index.length, 0);
  assert.equal(none.skirts.size, 0);
  assert.ok(none.hmin > none.hmax, 'no height range');
  assert.equal(none.h.length, 25, 'NaN vertices are kept (at height 0) but unused');
  assert.ok(none.h.every((h) => h === 0));
  // a site over the tile's west half: the grid columns 0..2 of 4 are in (half a step of slack)
  const mid = (TB[0] + TB[2]) / 2;
  const west = buildTerrainGrid(ID, tileOf(() => -10), [-1, -1, mid, 1], FRAME, 4, SIZE);
  assert.equal(west.surface, 2 * 4 * 2 * 3); // 2 columns x 4 rows of cells
  for (const k of west.index) assert.ok(k % 5 <= 2 || k >= 25, `vertex ${k} is east of the site`);
  // skirts on the north, south and west edges only (the east edge is inside the tile)
  assert.equal(west.index.length - west.surface, (2 + 2 + 4) * 2 * 3);
});
