// The grid mesh of one decoded DEM tile, as plain arrays (no three.js; terrain_tiles.ts turns it
// into a BufferGeometry): an (S+1)² vertex grid over the tile in world coordinates, triangles
// where the heights are observed and inside the site, and skirts against cracks.
//
// World frame (three.js is Y-up): world = (east, up, -north) of the site's ENU map frame;
// vertical exaggeration is the terrain group's scale, not in the vertices.

import { TILE_SIZE } from './dem';
import { D2R, latOfMercY, lonOfMercX, type Bounds, type EnuFrame, type TileId } from './geo';

export interface TerrainGrid {
  /** x, y, z per vertex (world frame): the grid's (S+1)² vertices, then the skirts' */
  pos: Float32Array;
  /** height above the datum per vertex (NaN cells: 0); a skirt vertex has its edge vertex's */
  h: Float32Array;
  /** triangles: the surface's first, then the skirts' */
  index: number[];
  /** how many of index are the surface's */
  surface: number;
  /** grid vertex -> the skirt vertex below it */
  skirts: Map<number, number>;
  /** height range of the vertices in triangles (hmin > hmax when there are none) */
  hmin: number;
  hmax: number;
  /** how far the skirts hang below the edges (m) */
  skirtDepth: number;
}

/** A height between the cells' centres (bilinear; clamped to the tile). */
export function sampleHeights(heights: ArrayLike<number>, px: number, py: number): number {
  px = Math.min(TILE_SIZE - 1, Math.max(0, px));
  py = Math.min(TILE_SIZE - 1, Math.max(0, py));
  const i0 = Math.min(TILE_SIZE - 2, Math.floor(px)), j0 = Math.min(TILE_SIZE - 2, Math.floor(py));
  const fx = px - i0, fy = py - j0;
  const r0 = j0 * TILE_SIZE + i0, r1 = r0 + TILE_SIZE;
  const a = heights[r0], b = heights[r0 + 1], c = heights[r1], d = heights[r1 + 1];
  return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy;
}

/** Skirt depth of a tile (m): 5 % of its width, at least 0.3 m. */
export const skirtDepth = (sizeM: number) => Math.max(0.3, sizeM * 0.05);

interface Vertices {
  pos: Float32Array;
  h: Float32Array;
  valid: Uint8Array;
  hmin: number;
  hmax: number;
}

/** The grid's vertices (room is left for the skirts), and which are inside the site and observed. */
function gridVertices(id: TileId, heights: ArrayLike<number>, b: Bounds, f: EnuFrame, S: number): Vertices {
  const N = S + 1;
  const { z, x, y } = id;
  const n = 2 ** z;
  // Half a vertex step of slack so the grid reaches the site's edge.
  const slackLon = (360 / n / S) * 0.5;
  const latSpan = latOfMercY(y / n) - latOfMercY((y + 1) / n);
  const slackLat = (latSpan / S) * 0.5;
  const lons = new Float64Array(N), lats = new Float64Array(N);
  const sl = new Float64Array(N), cl = new Float64Array(N), sp = new Float64Array(N), cp = new Float64Array(N);
  for (let i = 0; i < N; i++) {
    lons[i] = lonOfMercX((x + i / S) / n);
    lats[i] = latOfMercY((y + i / S) / n);
    sl[i] = Math.sin(lons[i] * D2R);
    cl[i] = Math.cos(lons[i] * D2R);
    sp[i] = Math.sin(lats[i] * D2R);
    cp[i] = Math.cos(lats[i] * D2R);
  }
  const nv = N * N;
  const skirtMax = 4 * N;
  const pos = new Float32Array((nv + skirtMax) * 3);
  const hv = new Float32Array(nv + skirtMax);
  const valid = new Uint8Array(nv);
  const enu = new Float64Array(3);
  let hmin = Infinity, hmax = -Infinity;
  for (let j = 0; j < N; j++) {
    const lat = lats[j];
    const rowIn = lat >= b[1] - slackLat && lat <= b[3] + slackLat;
    for (let i = 0; i < N; i++) {
      const v = j * N + i;
      const lon = lons[i];
      const h = sampleHeights(heights, (i / S) * TILE_SIZE - 0.5, (j / S) * TILE_SIZE - 0.5);
      const ok = rowIn && lon >= b[0] - slackLon && lon <= b[2] + slackLon && h === h;
      const hh = h === h ? h : 0;
      f.toEnuSC(sp[j], cp[j], sl[i], cl[i], f.h0 + hh, enu);
      pos[v * 3] = enu[0];
      pos[v * 3 + 1] = enu[2];
      pos[v * 3 + 2] = -enu[1];
      hv[v] = hh;
      if (ok) {
        valid[v] = 1;
        if (hh < hmin) hmin = hh;
        if (hh > hmax) hmax = hh;
      }
    }
  }
  return { pos, h: hv, valid, hmin, hmax };
}

/** Two triangles per grid cell, less those with a corner outside the site or unobserved. */
function surfaceTriangles(valid: Uint8Array, S: number): number[] {
  const N = S + 1;
  const idx: number[] = [];
  for (let j = 0; j < S; j++) {
    for (let i = 0; i < S; i++) {
      const a = j * N + i, bq = a + 1, c = a + N, d = c + 1;
      if (valid[a] && valid[c] && valid[bq]) idx.push(a, c, bq);
      if (valid[bq] && valid[c] && valid[d]) idx.push(bq, c, d);
    }
  }
  return idx;
}

/**
 * Skirts: walls hanging `depth` below the tile's four edges (where the edge is drawn), which
 * hide the cracks between neighbours and between zooms. Adds one vertex below each edge vertex
 * (at most 4 (S+1), after the grid's) and their triangles to idx; returns the vertices' map and
 * the number of vertices in use.
 */
function addSkirts(v: Vertices, idx: number[], S: number, depth: number): { below: Map<number, number>; used: number } {
  const N = S + 1;
  const { pos, h: hv, valid } = v;
  let next = N * N;
  const below = new Map<number, number>();
  const skirt = (src: number) => {
    let dst = below.get(src);
    if (dst === undefined) {
      dst = next++;
      pos[dst * 3] = pos[src * 3];
      pos[dst * 3 + 1] = pos[src * 3 + 1] - depth;
      pos[dst * 3 + 2] = pos[src * 3 + 2];
      hv[dst] = hv[src];
      below.set(src, dst);
    }
    return dst;
  };
  const edge = (verts: number[]) => {
    for (let k = 0; k + 1 < verts.length; k++) {
      const p = verts[k], q = verts[k + 1];
      if (!valid[p] || !valid[q]) continue;
      const p2 = skirt(p), q2 = skirt(q);
      idx.push(p, p2, q, q, p2, q2);
    }
  };
  const row = (j: number) => Array.from({ length: N }, (_, i) => j * N + i);
  const col = (i: number) => Array.from({ length: N }, (_, j) => j * N + i);
  edge(row(0));
  edge(row(S));
  edge(col(0));
  edge(col(S));
  return { below, used: next };
}

/**
 * The mesh of a tile's heights (TILE_SIZE² cells, row-major from the north-west; NaN =
 * unobserved) with `segments` grid cells a side, clipped to the site bounds.
 */
export function buildTerrainGrid(
  id: TileId,
  heights: ArrayLike<number>,
  bounds: Bounds,
  frame: EnuFrame,
  segments: number,
  sizeM: number,
): TerrainGrid {
  const v = gridVertices(id, heights, bounds, frame, segments);
  const index = surfaceTriangles(v.valid, segments);
  const surface = index.length;
  const depth = skirtDepth(sizeM);
  const { below, used } = addSkirts(v, index, segments, depth);
  return {
    pos: v.pos.slice(0, used * 3),
    h: v.h.slice(0, used),
    index,
    surface,
    skirts: below,
    hmin: v.hmin,
    hmax: v.hmax,
    skirtDepth: depth,
  };
}
