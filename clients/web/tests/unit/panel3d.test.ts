// The 3D panel's stats line (src/panel3d.ts).
import { strict as assert } from 'node:assert';
import { test } from 'node:test';

import { statsText } from '../../src/panel3d';

test('stats line: zooms counted in order, the parts that are 0 left out', () => {
  const base = { version: 3, shownZooms: [18, 17, 18], cached: 5, loading: 0, queued: 2, meshes: 0, failures: 0, refreshes: 0 };
  assert.equal(statsText(base), 'v3 · shown 3 (z17×1 z18×2) · cached 5');
  assert.equal(
    statsText({ ...base, loading: 1, meshes: 4, failures: 2, refreshes: 7 }),
    'v3 · shown 3 (z17×1 z18×2) · cached 5 · loading 3 · mesh tiles 4 · failed 2 · live refreshes 7',
  );
  assert.equal(statsText({ ...base, shownZooms: [] }), 'v3 · shown 0 (–) · cached 5');
});
