// DEM decoding (src/dem.ts) with pixel values worked out by hand from the README's formulas:
// Terrarium h = R*256 + G + B/256 - 32768, Mapbox h = -10000 + (R*65536 + G*256 + B) * 0.1,
// and the float32 tiles (little-endian, NaN = unobserved).
import { strict as assert } from 'node:assert';
import { test } from 'node:test';

import { decodeF32, decodeRgba, depthColor, mapboxHeight, observedRange, terrariumHeight, TILE_SIZE } from '../../src/dem';
import { near } from './near';

test('Terrarium pixels', () => {
  assert.equal(terrariumHeight(128, 0, 0), 0); // 128*256 = 32768
  assert.equal(terrariumHeight(0, 0, 0), -32768);
  assert.equal(terrariumHeight(127, 246, 128), -9.5); // 32512 + 246 + 0.5 - 32768
  assert.equal(terrariumHeight(128, 10, 64), 10.25); // 32768 + 10 + 0.25 - 32768
  assert.equal(terrariumHeight(127, 255, 255), -1 / 256); // 32512 + 255 + 255/256 - 32768
  assert.equal(terrariumHeight(255, 255, 255), 32767 + 255 / 256);
});

test('Mapbox Terrain-RGB pixels', () => {
  assert.equal(mapboxHeight(0, 0, 0), -10000);
  near(mapboxHeight(1, 134, 160), 0, 1e-9); // 65536 + 34304 + 160 = 100000 -> 10000
  near(mapboxHeight(1, 134, 170), 1, 1e-9); // 100010
  near(mapboxHeight(1, 134, 60), -10, 1e-9); // 99900
  near(mapboxHeight(1, 122, 86), -314.6, 1e-9); // 65536 + 31232 + 86 = 96854 -> 9685.4
  near(mapboxHeight(255, 255, 255), 1667721.5, 1e-6); // (16777215) * 0.1 - 10000
});

test('RGBA pixels decode in either encoding; alpha is ignored', () => {
  const px = new Uint8ClampedArray([128, 0, 0, 255, 127, 246, 128, 255, 128, 10, 64, 0]);
  assert.deepEqual(Array.from(decodeRgba(px, 'terrarium')), [0, -9.5, 10.25]);
  const mb = decodeRgba([1, 134, 160, 255, 1, 134, 170, 7, 1, 134, 60, 255], 'mapbox');
  assert.ok(mb instanceof Float32Array);
  assert.deepEqual(Array.from(mb), [0, 1, -10]);
  // float32 like the tiles: 10000 + 0.1 m steps round to the nearest float32
  assert.equal(decodeRgba([1, 122, 86, 255], 'mapbox')[0], Math.fround(-314.6));
  assert.equal(decodeRgba(new Uint8Array(4 * TILE_SIZE * TILE_SIZE), 'terrarium').length, TILE_SIZE * TILE_SIZE);
});

function f32Tile(cells: Record<number, number>, littleEndian = true): ArrayBuffer {
  const buf = new ArrayBuffer(TILE_SIZE * TILE_SIZE * 4);
  const dv = new DataView(buf);
  for (const [i, v] of Object.entries(cells)) dv.setFloat32(Number(i) * 4, v, littleEndian);
  return buf;
}

test('float32 tiles: little-endian, row-major, NaN = unobserved', () => {
  const last = TILE_SIZE * TILE_SIZE - 1;
  const h = decodeF32(f32Tile({ 0: -12.25, 1: 1.5, [TILE_SIZE]: NaN, [last]: -3000.5 }));
  assert.equal(h.length, TILE_SIZE * TILE_SIZE);
  assert.equal(h[0], -12.25);
  assert.equal(h[1], 1.5);
  assert.ok(Number.isNaN(h[TILE_SIZE]), 'row 1, column 0 is unobserved');
  assert.equal(h[last], -3000.5);
  assert.equal(h[2], 0);
  // the bytes of 1.0 (00 00 80 3f) read big-endian are not 1.0
  assert.notEqual(decodeF32(f32Tile({ 0: 1 }, false))[0], 1);
  // hand-made bytes: 0xc1440000 = -12.25 little-endian
  const raw = new Uint8Array(TILE_SIZE * TILE_SIZE * 4);
  raw.set([0x00, 0x00, 0x44, 0xc1], 0);
  raw.set([0x00, 0x00, 0xc0, 0x7f], 4); // a quiet NaN
  const r = decodeF32(raw.buffer);
  assert.equal(r[0], -12.25);
  assert.ok(Number.isNaN(r[1]));
});

test('float32 tiles of the wrong size are refused', () => {
  assert.throws(() => decodeF32(new ArrayBuffer(TILE_SIZE * TILE_SIZE * 4 - 4)), /expected 262144/);
  assert.throws(() => decodeF32(new ArrayBuffer(0)), /has 0 bytes/);
});

test('observed height range: NaN left out, at least 1 m wide, null when nothing is observed', () => {
  assert.deepEqual(observedRange([new Float32Array([NaN, -5, -2, NaN])]), { min: -5, max: -2 });
  assert.deepEqual(observedRange([new Float32Array([-7, NaN]), new Float32Array([NaN, 4])]), { min: -7, max: 4 });
  assert.equal(observedRange([new Float32Array([NaN, NaN])]), null);
  assert.equal(observedRange([]), null);
  const flat = observedRange([[-3, -3.2]])!;
  near(flat.min, -3.6, 1e-12);
  near(flat.max, -2.6, 1e-12);
});

test('depth colours: the ramp ends, clamping, NaN, a point between stops', () => {
  const r = { min: -30, max: -10 };
  assert.deepEqual(depthColor(-30, r), [36, 14, 82]);
  assert.deepEqual(depthColor(-10, r), [246, 232, 168]);
  assert.deepEqual(depthColor(-100, r), [36, 14, 82]);
  assert.deepEqual(depthColor(5, r), [246, 232, 168]);
  assert.deepEqual(depthColor(NaN, r), [36, 14, 82]);
  // t = 0.1: halfway between the stops at 0 (36, 14, 82) and 0.2 (33, 60, 150)
  const c = depthColor(-28, r);
  near(c[0], 34.5, 1e-9);
  near(c[1], 37, 1e-9);
  near(c[2], 116, 1e-9);
});
