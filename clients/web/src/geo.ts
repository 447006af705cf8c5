// WebMercatorQuad tile math (XYZ, y from the north) and the site's local ENU frame
// (DESIGN.md section 2: x east, y north, z up about the site origin, WGS 84).

export type Bounds = [number, number, number, number]; // west, south, east, north (deg)

export interface TileId {
  z: number;
  x: number;
  y: number;
}

export const tileKey = (t: TileId) => `${t.z}/${t.x}/${t.y}`;

export const D2R = Math.PI / 180;

// WGS 84
const A = 6378137.0;
const F = 1 / 298.257223563;
const E2 = F * (2 - F);

/** Half the Web Mercator world's width (m): x runs from minus this at 180 W to this at 180 E. */
export const MERC_HALF_WORLD_M = Math.PI * A;

/** Normalised Mercator x in [0, 1) from longitude. */
export const mercX = (lon: number) => (lon + 180) / 360;
/** Normalised Mercator y in [0, 1), 0 at the north edge. */
export const mercY = (lat: number) => (1 - Math.asinh(Math.tan(lat * D2R)) / Math.PI) / 2;
export const lonOfMercX = (mx: number) => mx * 360 - 180;
export const latOfMercY = (my: number) => Math.atan(Math.sinh(Math.PI * (1 - 2 * my))) / D2R;

/** Web Mercator (EPSG:3857) metres [x, y] of a longitude and latitude (deg). */
export function lonLatToMerc(lon: number, lat: number): [number, number] {
  return [lon * D2R * A, Math.asinh(Math.tan(lat * D2R)) * A];
}

/** Longitude and latitude (deg) of Web Mercator metres. */
export function mercToLonLat(x: number, y: number): [number, number] {
  return [x / A / D2R, Math.atan(Math.sinh(y / A)) / D2R];
}

/** The tile of zoom z that holds a point (the edge tile for points beyond the world's edges). */
export function tileAt(lon: number, lat: number, z: number): TileId {
  const n = 2 ** z;
  const clamp = (v: number) => Math.min(n - 1, Math.max(0, Math.floor(v)));
  return { z, x: clamp(mercX(lon) * n), y: clamp(mercY(lat) * n) };
}

export function tileBounds(t: TileId): Bounds {
  const n = 2 ** t.z;
  return [lonOfMercX(t.x / n), latOfMercY((t.y + 1) / n), lonOfMercX((t.x + 1) / n), latOfMercY(t.y / n)];
}

/** The tiles of zoom z that intersect bounds b. */
export function tilesCovering(b: Bounds, z: number): TileId[] {
  const nw = tileAt(b[0], b[3], z), se = tileAt(b[2], b[1], z);
  const out: TileId[] = [];
  for (let y = nw.y; y <= se.y; y++) for (let x = nw.x; x <= se.x; x++) out.push({ z, x, y });
  return out;
}

export function intersects(a: Bounds, b: Bounds): boolean {
  return a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
}

export function children(t: TileId): TileId[] {
  const z = t.z + 1, x = t.x * 2, y = t.y * 2;
  return [
    { z, x, y },
    { z, x: x + 1, y },
    { z, x, y: y + 1 },
    { z, x: x + 1, y: y + 1 },
  ];
}

/** The tile one zoom out that holds t; null at zoom 0. */
export function parent(t: TileId): TileId | null {
  return t.z > 0 ? { z: t.z - 1, x: Math.floor(t.x / 2), y: Math.floor(t.y / 2) } : null;
}

/** Geodetic <-> local ENU at an origin (the same as GeographicLib's LocalCartesian). */
export class EnuFrame {
  private readonly x0: number;
  private readonly y0: number;
  private readonly z0: number;
  private readonly sl: number;
  private readonly cl: number;
  private readonly sp: number;
  private readonly cp: number;

  constructor(
    readonly lat0: number,
    readonly lon0: number,
    readonly h0: number,
  ) {
    [this.x0, this.y0, this.z0] = ecef(lat0, lon0, h0);
    this.sp = Math.sin(lat0 * D2R);
    this.cp = Math.cos(lat0 * D2R);
    this.sl = Math.sin(lon0 * D2R);
    this.cl = Math.cos(lon0 * D2R);
  }

  /** [east, north, up] metres of (lat, lon, ellipsoidal height). */
  toEnu(lat: number, lon: number, h: number): [number, number, number] {
    const [x, y, z] = ecef(lat, lon, h);
    const dx = x - this.x0, dy = y - this.y0, dz = z - this.z0;
    const e = -this.sl * dx + this.cl * dy;
    const n = -this.sp * this.cl * dx - this.sp * this.sl * dy + this.cp * dz;
    const u = this.cp * this.cl * dx + this.cp * this.sl * dy + this.sp * dz;
    return [e, n, u];
  }

  /**
   * The same from precomputed sin/cos of latitude and longitude (a tile's grid has one
   * latitude per row and one longitude per column). Writes [e, n, u] into out at o.
   */
  toEnuSC(sp: number, cp: number, sl: number, cl: number, h: number, out: Float64Array | number[], o = 0): void {
    const nu = A / Math.sqrt(1 - E2 * sp * sp);
    const dx = (nu + h) * cp * cl - this.x0;
    const dy = (nu + h) * cp * sl - this.y0;
    const dz = (nu * (1 - E2) + h) * sp - this.z0;
    out[o] = -this.sl * dx + this.cl * dy;
    out[o + 1] = -this.sp * this.cl * dx - this.sp * this.sl * dy + this.cp * dz;
    out[o + 2] = this.cp * this.cl * dx + this.cp * this.sl * dy + this.sp * dz;
  }
}

function ecef(lat: number, lon: number, h: number): [number, number, number] {
  const sp = Math.sin(lat * D2R), cp = Math.cos(lat * D2R);
  const sl = Math.sin(lon * D2R), cl = Math.cos(lon * D2R);
  const nu = A / Math.sqrt(1 - E2 * sp * sp);
  return [(nu + h) * cp * cl, (nu + h) * cp * sl, (nu * (1 - E2) + h) * sp];
}
