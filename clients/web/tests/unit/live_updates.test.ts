// Live updates (src/live_updates.ts): which tiles a version's changes name, and when a resync
// fetches each missed version's changes rather than reloading everything.
import { strict as assert } from 'node:assert';
import { test } from 'node:test';

import { catchUpPlan, changedTiles, MAX_CATCH_UP, uniqueTileKeys } from '../../src/live_updates';

test('changed tiles: DEM and mesh, each key once, in order', () => {
  const changed = { dem: [[18, 5, 7], [18, 5, 8]] as [number, number, number][], mesh: [[18, 5, 7], [17, 2, 3]] as [number, number, number][] };
  assert.deepEqual(changedTiles(changed), [[18, 5, 7], [18, 5, 8], [18, 5, 7], [17, 2, 3]]);
  assert.deepEqual(uniqueTileKeys(changedTiles(changed)), ['18/5/7', '18/5/8', '17/2/3']);
  assert.deepEqual(changedTiles({ dem: [[1, 0, 0]] }), [[1, 0, 0]]);
  assert.deepEqual(changedTiles({}), []);
});

test('catch-up: nothing when current, the changes up to MAX_CATCH_UP versions, a reload beyond', () => {
  assert.equal(MAX_CATCH_UP, 50);
  assert.equal(catchUpPlan(10, 10), 'nothing');
  assert.equal(catchUpPlan(10, 9), 'nothing');
  assert.equal(catchUpPlan(10, 11), 'changes');
  assert.equal(catchUpPlan(10, 60), 'changes');
  assert.equal(catchUpPlan(10, 61), 'reload');
});
