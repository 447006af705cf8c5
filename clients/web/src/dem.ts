// DEM tile decoding (README "DEM tiles"): Terrarium PNG, h = R*256 + G + B/256 - 32768 m (what
// the app asks for; decodeRgba also reads Mapbox Terrain-RGB, h = -10000 + (R*65536 + G*256 +
// B) * 0.1), and raw float32 little-endian with NaN for unobserved cells; and the depth colour
// ramp shared by the 3D view, the map's colour relief and the legends. All pure but the PNG
// decoding's canvas and heightRange's fetch (tests/unit/dem.test.ts).

import { getTile, type Site } from './api';
import { tilesCovering, type Bounds } from './geo';

export const TILE_SIZE = 256;

let scratch: { canvas: OffscreenCanvas | HTMLCanvasElement; ctx: CanvasRenderingContext2D | OffscreenCanvasRenderingContext2D } | null = null;

function scratchContext() {
  if (!scratch) {
    const canvas: OffscreenCanvas | HTMLCanvasElement =
      typeof OffscreenCanvas !== 'undefined'
        ? new OffscreenCanvas(TILE_SIZE, TILE_SIZE)
        : Object.assign(document.createElement('canvas'), { width: TILE_SIZE, height: TILE_SIZE });
    const ctx = canvas.getContext('2d', { willReadFrequently: true }) as
      | CanvasRenderingContext2D
      | OffscreenCanvasRenderingContext2D
      | null;
    if (!ctx) throw new Error('no 2D canvas to decode PNG tiles');
    scratch = { canvas, ctx };
  }
  return scratch;
}

/** Heights (m above the site datum), row-major from the north-west cell, of a Terrarium PNG. */
export async function decodeTerrarium(png: ArrayBuffer): Promise<Float32Array> {
  // No colour management or premultiplication: the bytes are numbers, not colours.
  const bmp = await createImageBitmap(new Blob([png], { type: 'image/png' }), {
    colorSpaceConversion: 'none',
    premultiplyAlpha: 'none',
  });
  const { ctx } = scratchContext();
  const w = bmp.width, h = bmp.height;
  if (w !== TILE_SIZE || h !== TILE_SIZE) {
    bmp.close();
    throw new Error(`DEM tile is ${w}x${h}, expected ${TILE_SIZE}x${TILE_SIZE}`);
  }
  ctx.clearRect(0, 0, w, h);
  ctx.drawImage(bmp, 0, 0);
  bmp.close();
  return decodeRgba(ctx.getImageData(0, 0, w, h).data, 'terrarium');
}

export type RgbEncoding = 'terrarium' | 'mapbox';

/** The height (m) of a Terrarium pixel. */
export const terrariumHeight = (r: number, g: number, b: number) => r * 256 + g + b / 256 - 32768;
/** The height (m) of a Mapbox Terrain-RGB pixel. */
export const mapboxHeight = (r: number, g: number, b: number) => -10000 + (r * 65536 + g * 256 + b) * 0.1;

/** Heights of RGBA pixels (4 bytes each, row-major; alpha ignored) in an encoding. */
export function decodeRgba(px: ArrayLike<number>, encoding: RgbEncoding): Float32Array {
  const height = encoding === 'mapbox' ? mapboxHeight : terrariumHeight;
  const out = new Float32Array(Math.floor(px.length / 4));
  for (let i = 0, p = 0; i < out.length; i++, p += 4) out[i] = height(px[p], px[p + 1], px[p + 2]);
  return out;
}

/** Heights of a raw float32 LE tile; NaN = unobserved. */
export function decodeF32(buf: ArrayBuffer): Float32Array {
  const n = TILE_SIZE * TILE_SIZE;
  if (buf.byteLength !== n * 4) throw new Error(`float32 DEM tile has ${buf.byteLength} bytes, expected ${n * 4}`);
  const dv = new DataView(buf);
  const out = new Float32Array(n);
  for (let i = 0; i < n; i++) out[i] = dv.getFloat32(i * 4, true);
  return out;
}

export interface HeightRange {
  min: number;
  max: number;
}

const rangeCache = new Map<string, Promise<HeightRange | null>>();

/**
 * The observed height range of the site at a version, from the float32 tiles of the site's
 * coarsest zoom (one to a few tiles). Null when nothing is observed.
 */
export function heightRange(site: Site, version: number): Promise<HeightRange | null> {
  if (!site.bounds || !site.zooms) return Promise.resolve(null);
  const key = `${site.name}@${version}`;
  let p = rangeCache.get(key);
  if (!p) {
    const bounds = site.bounds as Bounds;
    const tiles = tilesCovering(bounds, site.zooms[0]);
    p = Promise.all(
      tiles.map((t) => getTile(`tiles/dem/${t.z}/${t.x}/${t.y}.f32?v=${version}`)),
    ).then((bufs) => observedRange(bufs.filter((b): b is ArrayBuffer => !!b).map(decodeF32)));
    p.catch(() => rangeCache.delete(key));
    rangeCache.set(key, p);
  }
  return p;
}

/** The range of the observed (not NaN) heights, at least 1 m wide (about its middle); null when none. */
export function observedRange(tiles: ArrayLike<number>[]): HeightRange | null {
  let min = Infinity, max = -Infinity;
  for (const h of tiles) {
    for (let i = 0; i < h.length; i++) {
      const v = h[i];
      if (v === v) {
        if (v < min) min = v;
        if (v > max) max = v;
      }
    }
  }
  if (!(min <= max)) return null;
  if (max - min < 1) {
    const c = (min + max) / 2;
    return { min: c - 0.5, max: c + 0.5 };
  }
  return { min, max };
}

// Depth ramp, deep to shallow.
const STOPS: [number, [number, number, number]][] = [
  [0.0, [36, 14, 82]],
  [0.2, [33, 60, 150]],
  [0.42, [30, 124, 184]],
  [0.62, [43, 178, 170]],
  [0.82, [150, 214, 120]],
  [1.0, [246, 232, 168]],
];

/** RGB 0..255 of a height within range (deep = dark violet, shallow = sand). */
export function depthColor(h: number, r: HeightRange): [number, number, number] {
  let t = (h - r.min) / (r.max - r.min);
  if (!(t >= 0)) t = 0;
  if (t > 1) t = 1;
  for (let i = 1; i < STOPS.length; i++) {
    const [t1, c1] = STOPS[i];
    if (t <= t1) {
      const [t0, c0] = STOPS[i - 1];
      const f = (t - t0) / (t1 - t0);
      return [c0[0] + (c1[0] - c0[0]) * f, c0[1] + (c1[1] - c0[1]) * f, c0[2] + (c1[2] - c0[2]) * f];
    }
  }
  return STOPS[STOPS.length - 1][1];
}

/** A CSS gradient of the depth ramp, deep on the left. */
export function depthGradientCss(): string {
  return `linear-gradient(to right, ${STOPS.map(([t, c]) => `rgb(${c.join(',')}) ${t * 100}%`).join(', ')})`;
}
