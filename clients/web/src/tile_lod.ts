// Level of detail of the 3D view's DEM tiles, as pure functions (no DOM, no three.js; the
// tile cache in terrain_tiles.ts applies them each frame; tests/unit/tile_lod.test.ts):
// which tiles of the quadtree to show, which to load first, which to evict.
//
// A tile splits into its children when it is not at the native zoom yet, on screen, and nearer
// to the camera than `lodFactor` × its width (the Detail setting), and is replaced by them only
// once none of them is still to load, so that no hole opens while they load.

import { tileBounds, type Bounds, type EnuFrame, type TileId } from './geo';

export type TileState = 'idle' | 'loading' | 'ready' | 'empty' | 'error';

/** DEM tile requests at a time. */
export const MAX_INFLIGHT = 6;
/** Loaded tiles kept (shown or not) before the least recently used are dropped. */
export const MAX_CACHED = 200;

/** A tile's footprint in the world frame (x east, z = -north; m) and its width. */
export interface Footprint {
  /** the tile clipped to the site: [x, z] of its corners, min and max */
  min: [number, number];
  max: [number, number];
  /** the larger of the whole tile's east and north extents (m), the scale of its split distance */
  sizeM: number;
}

export function tileFootprint(id: TileId, site: Bounds, f: EnuFrame): Footprint {
  const b = tileBounds(id);
  const clip: Bounds = [Math.max(b[0], site[0]), Math.max(b[1], site[1]), Math.min(b[2], site[2]), Math.min(b[3], site[3])];
  const p0 = f.toEnu(clip[1], clip[0], f.h0), p1 = f.toEnu(clip[3], clip[2], f.h0);
  const full0 = f.toEnu(b[1], b[0], f.h0), full1 = f.toEnu(b[3], b[2], f.h0);
  return { min: [p0[0], -p1[1]], max: [p1[0], -p0[1]], sizeM: Math.max(full1[0] - full0[0], full1[1] - full0[1]) };
}

/** Whether a tile is drawn as its children rather than itself (when they are there). */
export function shouldSplit(z: number, nativeZoom: number, onScreen: boolean, distanceM: number, lodFactor: number, sizeM: number): boolean {
  return z < nativeZoom && onScreen && distanceM < lodFactor * sizeM;
}

/** Loaded, with or without data (a 204 or a failure is final too): nothing more to wait for. */
export const isSettled = (s: TileState) => s !== 'idle' && s !== 'loading';

/** What the selection needs to know of the quadtree (the tile cache answers). */
export interface LodTree<T> {
  /** Marks a tile used this frame (and queues it for loading when it is idle). */
  touch(t: T): void;
  state(t: T): TileState;
  split(t: T): boolean;
  /** The children that overlap the site. */
  children(t: T): T[];
  /** Whether the tile has something to draw. */
  drawable(t: T): boolean;
}

/**
 * The tiles to draw this frame, walking down from the roots: a tile that should split is drawn
 * as its children once every one of them has settled, and as itself until then (its children
 * are touched, so they load). Tiles with nothing to draw are left out.
 */
export function selectLod<T>(roots: readonly T[], tree: LodTree<T>): T[] {
  const out: T[] = [];
  const visit = (t: T) => {
    tree.touch(t);
    if (tree.split(t)) {
      const kids = tree.children(t);
      let ready = true;
      for (const k of kids) {
        tree.touch(k);
        if (!isSettled(tree.state(k))) ready = false;
      }
      if (ready) {
        kids.forEach(visit);
        return;
      }
    }
    if (tree.drawable(t)) out.push(t);
  };
  roots.forEach(visit);
  return out;
}

export interface LodTile {
  id: TileId;
  state: TileState;
  /** the frame that last used the tile */
  lastUsed: number;
}

/** Of the queued tiles, those still to load: idle, and used in this frame or the one before. */
export function stillWanted<T extends LodTile>(queued: Iterable<T>, frameNo: number): T[] {
  return [...queued].filter((t) => t.state === 'idle' && t.lastUsed >= frameNo - 1);
}

/** Sorts tiles into load order, in place: coarsest zoom first, then nearest first. */
export function sortForLoading<T extends LodTile>(tiles: T[], distance: (t: T) => number): T[] {
  return tiles.sort((a, b) => a.id.z - b.id.z || distance(a) - distance(b));
}

/**
 * Of the cached tiles, those to drop to keep at most max: least recently used first, never
 * one used in this frame.
 */
export function tilesToEvict<T extends LodTile>(cached: T[], max: number, frameNo: number): T[] {
  if (cached.length <= max) return [];
  const lru = [...cached].sort((a, b) => a.lastUsed - b.lastUsed);
  const out: T[] = [];
  for (const t of lru.slice(0, lru.length - max)) {
    if (t.lastUsed >= frameNo) break;
    out.push(t);
  }
  return out;
}
