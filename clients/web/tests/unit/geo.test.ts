// Tile math (src/geo.ts) against values computed independently: EPSG:3857 metres with the
// textbook ln(tan(pi/4 + lat/2)) form, tile numbers with the OSM wiki's ln(tan + sec) form
// (python, by hand), and WGS 84's meridian arc.
import { strict as assert } from 'node:assert';
import { test } from 'node:test';

import {
  children,
  EnuFrame,
  intersects,
  latOfMercY,
  lonLatToMerc,
  MERC_HALF_WORLD_M,
  mercToLonLat,
  mercX,
  mercY,
  parent,
  tileAt,
  tileBounds,
  tileKey,
  tilesCovering,
  type TileId,
} from '../../src/geo';
import { near } from './near';

const MAX_LAT = 85.0511287798066; // atan(sinh(pi)): the Web Mercator square's edge

test('lon/lat -> Web Mercator metres: the world edges and known points', () => {
  near(MERC_HALF_WORLD_M, 20037508.342789244, 1e-6, 'half world');
  const [xw, y0] = lonLatToMerc(-180, 0);
  near(xw, -20037508.342789244, 1e-6, 'x at 180 W');
  near(y0, 0, 1e-9, 'y at the equator');
  near(lonLatToMerc(180, 0)[0], 20037508.342789244, 1e-6, 'x at 180 E');
  near(lonLatToMerc(10, 0)[0], 1113194.9079327357, 1e-6, 'x at 10 E');
  near(lonLatToMerc(0, 45)[1], 5621521.486192066, 1e-6, 'y at 45 N');
  near(lonLatToMerc(0, -45)[1], -5621521.486192066, 1e-6, 'y at 45 S');
  near(lonLatToMerc(0, MAX_LAT)[1], 20037508.342789244, 1e-3, 'y at the top edge');
  // the textbook form, at an odd latitude
  const lat = 47.3769;
  near(lonLatToMerc(0, lat)[1], 6378137 * Math.log(Math.tan(Math.PI / 4 + (lat * Math.PI) / 360)), 1e-6, 'y at 47.3769 N');
});

test('Web Mercator metres -> lon/lat inverts lon/lat -> metres', () => {
  const [lon, lat] = mercToLonLat(-20037508.342789244, 20037508.342789244);
  near(lon, -180, 1e-12, 'lon of the west edge');
  near(lat, MAX_LAT, 1e-9, 'lat of the top edge');
  near(mercToLonLat(1113194.9079327357, 5621521.486192066)[0], 10, 1e-9, 'lon');
  near(mercToLonLat(1113194.9079327357, 5621521.486192066)[1], 45, 1e-9, 'lat');
  for (const [lo, la] of [[8.5417, 47.3769], [-122.4194, 37.7749], [151.2093, -33.8688], [0, 0]]) {
    const [x, y] = lonLatToMerc(lo, la);
    const back = mercToLonLat(x, y);
    near(back[0], lo, 1e-9, `lon ${lo}`);
    near(back[1], la, 1e-9, `lat ${la}`);
  }
});

test('normalised Mercator: 0 at the west and north edges, 1/2 at (0, 0)', () => {
  assert.equal(mercX(-180), 0);
  assert.equal(mercX(0), 0.5);
  assert.equal(mercX(180), 1);
  near(mercY(0), 0.5, 1e-15);
  near(mercY(MAX_LAT), 0, 1e-12);
  near(mercY(-MAX_LAT), 1, 1e-12);
  near(latOfMercY(0), MAX_LAT, 1e-9);
});

test('tile at a point', () => {
  assert.deepEqual(tileAt(0, 0, 0), { z: 0, x: 0, y: 0 });
  assert.deepEqual(tileAt(0, 0, 1), { z: 1, x: 1, y: 1 }); // (0, 0) is the SE quadrant's NW corner
  assert.deepEqual(tileAt(-0.0001, 0.0001, 1), { z: 1, x: 0, y: 0 });
  assert.deepEqual(tileAt(0.0001, -0.0001, 1), { z: 1, x: 1, y: 1 });
  assert.deepEqual(tileAt(8.5417, 47.3769, 10), { z: 10, x: 536, y: 358 }); // Zurich
  assert.deepEqual(tileAt(8.5417, 47.3769, 16), { z: 16, x: 34322, y: 22949 });
  assert.deepEqual(tileAt(151.2093, -33.8688, 12), { z: 12, x: 3768, y: 2457 }); // Sydney
  // beyond the square: the edge tiles
  assert.deepEqual(tileAt(180, 89, 2), { z: 2, x: 3, y: 0 });
  assert.deepEqual(tileAt(-180, -89, 2), { z: 2, x: 0, y: 3 });
});

test('tile bounds', () => {
  const [w, s, e, n] = tileBounds({ z: 0, x: 0, y: 0 });
  assert.equal(w, -180);
  assert.equal(e, 180);
  near(n, MAX_LAT, 1e-9);
  near(s, -MAX_LAT, 1e-9);
  const b = tileBounds({ z: 1, x: 1, y: 1 });
  assert.deepEqual([b[0], b[2], b[3]], [0, 180, 0]);
  near(b[1], -MAX_LAT, 1e-9);
  // a tile holds the points tileAt puts in it
  const t = tileAt(8.5417, 47.3769, 16);
  const tb = tileBounds(t);
  assert.ok(tb[0] <= 8.5417 && 8.5417 < tb[2] && tb[1] < 47.3769 && 47.3769 <= tb[3], `${tb}`);
  near(tb[2] - tb[0], 360 / 2 ** 16, 1e-12, 'width in degrees');
});

test('children and parents', () => {
  const t: TileId = { z: 1, x: 1, y: 0 };
  const kids = children(t);
  assert.deepEqual(kids, [
    { z: 2, x: 2, y: 0 },
    { z: 2, x: 3, y: 0 },
    { z: 2, x: 2, y: 1 },
    { z: 2, x: 3, y: 1 },
  ]);
  for (const k of kids) assert.deepEqual(parent(k), t);
  assert.equal(parent({ z: 0, x: 0, y: 0 }), null);
  assert.deepEqual(parent({ z: 16, x: 34322, y: 22949 }), { z: 15, x: 17161, y: 11474 });
  // the children tile the parent exactly
  const pb = tileBounds(t);
  const kb = kids.map(tileBounds);
  assert.equal(Math.min(...kb.map((b) => b[0])), pb[0]);
  assert.equal(Math.max(...kb.map((b) => b[2])), pb[2]);
  near(Math.min(...kb.map((b) => b[1])), pb[1], 1e-12);
  near(Math.max(...kb.map((b) => b[3])), pb[3], 1e-12);
  assert.equal(kb[0][1], kb[2][3]); // the shared edge: one latitude
});

test('tiles covering bounds, tile keys, intersection', () => {
  assert.deepEqual(tilesCovering([-1, -1, 1, 1], 1).map(tileKey), ['1/0/0', '1/1/0', '1/0/1', '1/1/1']);
  assert.deepEqual(tilesCovering([10, 10, 20, 20], 1).map(tileKey), ['1/1/0']);
  // rows from the north, west to east; the corner tiles from the ln(tan + sec) form
  const site: [number, number, number, number] = [8.535, 47.373, 8.545, 47.378];
  const z16 = tilesCovering(site, 16);
  assert.deepEqual(z16.map(tileKey), [
    '16/34321/22949',
    '16/34322/22949',
    '16/34323/22949',
    '16/34321/22950',
    '16/34322/22950',
    '16/34323/22950',
  ]);
  for (const t of z16) assert.ok(intersects(tileBounds(t), site), tileKey(t));
  assert.equal(intersects([0, 0, 1, 1], [1, 0, 2, 1]), false); // touching edges
  assert.equal(intersects([0, 0, 1, 1], [0.5, 0.5, 2, 2]), true);
});

test('ENU frame: the origin, a millidegree north and east at the equator', () => {
  const f = new EnuFrame(0, 0, 0);
  const o = f.toEnu(0, 0, 0);
  for (const v of o) near(v, 0, 1e-9);
  const [e, n, u] = f.toEnu(0.001, 0, 0);
  near(e, 0, 1e-9);
  near(n, 110.57427582159436, 1e-3, 'north: the meridian radius a (1 - e^2) times the angle');
  near(u, -0.00096, 5e-5, 'up: the ellipsoid falls away');
  near(f.toEnu(0, 0.001, 0)[0], 111.31949079327357, 1e-3, 'east: a times the angle');
  near(f.toEnu(0, 0, 12.5)[2], 12.5, 1e-9, 'up: the height');
  // the sin/cos form gives the same
  const g = new EnuFrame(45.1, 13.7, 3.5);
  const lat = 45.1012, lon = 13.6987, h = -20;
  const out = new Float64Array(3);
  const r = Math.PI / 180;
  g.toEnuSC(Math.sin(lat * r), Math.cos(lat * r), Math.sin(lon * r), Math.cos(lon * r), h, out);
  const ref = g.toEnu(lat, lon, h);
  for (let i = 0; i < 3; i++) near(out[i], ref[i], 1e-6, `toEnuSC[${i}]`);
});
