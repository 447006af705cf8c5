// The 3D view's tile cache: the quadtree of DEM tiles over the site, each frame's selection
// (tile_lod.ts) applied to the scene, the load queue (MAX_INFLIGHT requests at a time), the DEM
// fetch and its grid mesh (terrain_mesh.ts), reloads in place for new versions, and eviction
// of the least recently used. Mesh tiles (GLB) ride along on the same tiles (mesh_tiles.ts).

import * as THREE from 'three';

import { errorText, getTile } from './api';
import { decodeF32, decodeTerrarium, type HeightRange } from './dem';
import { children, intersects, tileBounds, tileKey, tilesCovering, type Bounds, type EnuFrame, type TileId } from './geo';
import { MeshTiles } from './mesh_tiles';
import { colourTerrain, terrainGeometry } from './terrain_geometry';
import { buildTerrainGrid } from './terrain_mesh';
import { isSettled, MAX_CACHED, MAX_INFLIGHT, selectLod, shouldSplit, sortForLoading, stillWanted, tileFootprint, tilesToEvict, type TileState } from './tile_lod';

export type HeightSource = 'png' | 'f32';

export interface Tile {
  id: TileId;
  key: string;
  state: TileState;
  /** the DEM grid mesh */
  dem: THREE.Mesh | null;
  /** the mesh tile (GLB), when the server has one */
  glb: THREE.Object3D | null;
  meshState: 'none' | 'loading' | 'absent' | 'ready' | 'error';
  version: number;
  /** box in terrain-group coordinates (y = height, unexaggerated) */
  box: THREE.Box3;
  sizeM: number;
  lastUsed: number;
  /** a newer version changed this tile while it was loading: load again */
  stale: boolean;
  error?: string;
}

/** The panel's settings that the tiles follow (the view's object, changed in place). */
export interface TileSettings {
  exaggeration: number;
  lodFactor: number;
  segments: number;
  heightSource: HeightSource;
  /** Off by default: mesh tiles hold only well-observed surface, the DEM covers the whole site. */
  meshTiles: boolean;
}

export interface TilesHost {
  readonly settings: TileSettings;
  readonly perf: { buildMs: number; builds: number };
  /** the version new loads ask for */
  version(): number;
  range(): HeightRange | null;
  /** a tile's heights, for the colour range while it is provisional */
  heightsSeen(lo: number, hi: number): void;
  requestUpdateSoon(): void;
}

export class TerrainTiles {
  readonly meshes: MeshTiles;
  /** the tiles drawn this frame */
  selected: Tile[] = [];
  /** DEM tile requests made, and those that failed */
  requests = 0;
  failures = 0;
  private tiles = new Map<string, Tile>();
  private roots: Tile[] = [];
  private queue = new Set<Tile>();
  private inflight = 0;
  private frameNo = 0;
  private frustum = new THREE.Frustum();
  /** bumped by clear(): a load that started before it is dropped */
  private generation = 0;
  private frame: EnuFrame | null = null;
  private bounds: Bounds | null = null;
  private native = 0;

  constructor(
    private readonly terrain: THREE.Group,
    private readonly material: THREE.Material,
    private readonly host: TilesHost,
  ) {
    this.meshes = new MeshTiles(terrain, material, {
      version: () => host.version(),
      range: () => host.range(),
      isCurrent: (t) => this.tiles.get(t.key) === t,
      requestUpdateSoon: () => host.requestUpdateSoon(),
    });
  }

  /** The site's quadtree: its roots are the tiles of the coarsest zoom that cover it. */
  reset(frame: EnuFrame, bounds: Bounds, minZoom: number, native: number): void {
    this.frame = frame;
    this.bounds = bounds;
    this.native = native;
    for (const id of tilesCovering(bounds, minZoom)) this.roots.push(this.tile(id));
  }

  clear(): void {
    for (const t of this.tiles.values()) this.disposeTile(t);
    this.tiles.clear();
    this.roots = [];
    this.queue.clear();
    this.selected = [];
    this.generation++;
  }

  /** What the panel's stats line shows of the tiles. */
  counts(): { shownZooms: number[]; cached: number; loading: number; queued: number; meshes: number } {
    let cached = 0, loading = 0, meshes = 0;
    for (const t of this.tiles.values()) {
      if (t.state === 'ready') cached++;
      if (t.state === 'loading') loading++;
      if (t.glb) meshes++;
    }
    return { shownZooms: this.selected.map((t) => t.id.z), cached, loading, queued: this.queue.size, meshes };
  }

  /** The tiles' part of View3D.stats() (tests, the console). */
  stats() {
    const all = [...this.tiles.values()];
    const byState: Record<string, number> = {};
    for (const t of all) byState[t.state] = (byState[t.state] ?? 0) + 1;
    return {
      selected: this.selected.map((t) => t.key),
      // what a `version` message re-fetches of its tiles: the loaded ones, shown or cached
      loaded: all.filter((t) => isSettled(t.state)).map((t) => t.key),
      zooms: [...new Set(this.selected.map((t) => t.id.z))].sort(),
      byState,
      mesh: {
        asked: all.filter((t) => t.meshState !== 'none').length,
        shown: this.selected.filter((t) => this.host.settings.meshTiles && t.glb).length,
        absent: all.filter((t) => t.meshState === 'absent').length,
        errors: all.filter((t) => t.meshState === 'error').length,
      },
    };
  }

  /** Whether nothing is loading or waiting to. */
  get quiet(): boolean {
    if (this.inflight || this.queue.size) return false;
    for (const t of this.tiles.values()) if (t.state === 'loading' || t.meshState === 'loading') return false;
    return true;
  }

  objectOf(t: Tile): THREE.Object3D | null {
    return (this.host.settings.meshTiles && t.glb) || t.dem;
  }

  // ---------------------------------------------------------------- the quadtree

  private tile(id: TileId): Tile {
    const key = tileKey(id);
    let t = this.tiles.get(key);
    if (!t) {
      const fp = tileFootprint(id, this.bounds!, this.frame!);
      const range = this.host.range();
      const lo = range?.min ?? -50, hi = range?.max ?? 10;
      const box = new THREE.Box3(new THREE.Vector3(fp.min[0], lo, fp.min[1]), new THREE.Vector3(fp.max[0], hi, fp.max[1]));
      t = {
        id,
        key,
        state: 'idle',
        dem: null,
        glb: null,
        meshState: 'none',
        version: 0,
        box,
        sizeM: fp.sizeM,
        lastUsed: 0,
        stale: false,
      };
      this.tiles.set(key, t);
    }
    return t;
  }

  private kids(t: TileId): Tile[] {
    return children(t)
      .filter((c) => intersects(tileBounds(c), this.bounds!))
      .map((c) => this.tile(c));
  }

  private worldBox(t: Tile, out: THREE.Box3): THREE.Box3 {
    out.copy(t.box);
    out.min.y *= this.host.settings.exaggeration;
    out.max.y *= this.host.settings.exaggeration;
    return out;
  }

  /** This frame's tiles: shows them, hides the rest, and starts the loads they need. */
  select(camera: THREE.PerspectiveCamera): void {
    this.frameNo++;
    camera.updateMatrixWorld();
    this.frustum.setFromProjectionMatrix(new THREE.Matrix4().multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse));
    const box = new THREE.Box3();
    const settings = this.host.settings;
    const out = selectLod(this.roots, {
      touch: (t) => {
        t.lastUsed = this.frameNo;
        if (t.state === 'idle') this.queue.add(t);
      },
      state: (t) => t.state,
      split: (t) => {
        this.worldBox(t, box);
        const d = box.distanceToPoint(camera.position);
        return shouldSplit(t.id.z, this.native, this.frustum.intersectsBox(box), d, settings.lodFactor, t.sizeM);
      },
      children: (t) => this.kids(t.id),
      drawable: (t) => !!this.objectOf(t),
    });
    for (const t of this.tiles.values()) {
      if (t.dem) t.dem.visible = false;
      if (t.glb) t.glb.visible = false;
    }
    for (const t of out) this.objectOf(t)!.visible = true;
    this.selected = out;
    if (settings.meshTiles) for (const t of out) if (t.meshState === 'none') void this.meshes.load(t);
    this.pump(camera.position);
    this.evict();
  }

  private pump(cam: THREE.Vector3): void {
    if (this.inflight >= MAX_INFLIGHT || !this.queue.size) return;
    const box = new THREE.Box3();
    const wanted = stillWanted(this.queue, this.frameNo);
    this.queue = new Set(wanted);
    sortForLoading(wanted, (t) => this.worldBox(t, box).distanceToPoint(cam));
    for (const t of wanted) {
      if (this.inflight >= MAX_INFLIGHT) break;
      this.queue.delete(t);
      void this.load(t);
    }
  }

  private evict(): void {
    const cached = [...this.tiles.values()].filter((t) => t.state === 'ready' || t.state === 'empty');
    for (const t of tilesToEvict(cached, MAX_CACHED, this.frameNo)) {
      this.disposeTile(t);
      t.state = 'idle';
    }
  }

  private disposeTile(t: Tile): void {
    if (t.dem) {
      this.terrain.remove(t.dem);
      t.dem.geometry.dispose();
      t.dem = null;
    }
    this.meshes.drop(t);
  }

  /** Mesh tiles off: forget them (including the 204s and failures), so that on asks again. */
  dropMeshes(): void {
    for (const t of this.tiles.values()) this.meshes.drop(t);
  }

  // ---------------------------------------------------------------- loading

  /** A newer version changed the tile: reloads it when loaded (true), or once it has loaded. */
  refresh(key: string): boolean {
    const t = this.tiles.get(key);
    if (!t) return false;
    if (t.state === 'loading') t.stale = true;
    else if (isSettled(t.state)) {
      void this.load(t, true);
      return true;
    }
    return false;
  }

  /** Every tile that has loaded, again (a new height source, a version too far ahead). */
  reloadAll(): void {
    for (const t of this.tiles.values()) {
      if (t.state === 'loading') t.stale = true;
      else if (t.state !== 'idle') void this.load(t, true);
    }
  }

  /** Colours every tile again (a new height range). */
  recolour(): void {
    for (const t of this.tiles.values()) {
      if (t.dem) colourTerrain(t.dem.geometry, this.host.range());
      if (t.glb) this.meshes.colour(t.glb);
    }
  }

  /** Lowers the tiles' boxes' floors to a height range's bottom, where that is lower. */
  lowerBoxes(min: number): void {
    for (const t of this.tiles.values()) t.box.min.y = Math.min(t.box.min.y, min);
  }

  private async fetchHeights(t: TileId, version: number): Promise<Float32Array | null> {
    const base = `tiles/dem/${t.z}/${t.x}/${t.y}`;
    this.requests++;
    if (this.host.settings.heightSource === 'f32') {
      const buf = await getTile(`${base}.f32?v=${version}`);
      return buf ? decodeF32(buf) : null;
    }
    const buf = await getTile(`${base}.png?encoding=terrarium&v=${version}`);
    return buf ? await decodeTerrarium(buf) : null;
  }

  /** Loads (or, with refresh, reloads in place) a tile's DEM at the current version. */
  private async load(t: Tile, refresh = false): Promise<void> {
    const version = this.host.version();
    const generation = this.generation;
    if (!refresh) t.state = 'loading';
    this.inflight++;
    try {
      const heights = await this.fetchHeights(t.id, version);
      if (this.generation !== generation || this.tiles.get(t.key) !== t) return; // the site was reset meanwhile
      if (!heights) {
        this.disposeTile(t);
        t.state = 'empty';
      } else {
        this.setHeights(t, heights);
        t.state = 'ready';
        if (refresh && t.glb) this.meshes.drop(t); // a mesh tile of the old version: fetch again
      }
      t.version = version;
      t.error = undefined;
    } catch (e) {
      this.failures++;
      t.error = errorText(e);
      t.state = t.dem ? 'ready' : 'error';
      console.warn(`3D: tile ${t.key}: ${t.error}`);
    } finally {
      this.inflight--;
    }
    if (t.stale) {
      t.stale = false;
      void this.load(t, true);
    }
    this.host.requestUpdateSoon();
  }

  /** The tile's DEM mesh from its heights (a new mesh, or the old one's geometry replaced). */
  private setHeights(t: Tile, heights: Float32Array): void {
    const tb = performance.now();
    const grid = buildTerrainGrid(t.id, heights, this.bounds!, this.frame!, this.host.settings.segments, t.sizeM);
    const geom = terrainGeometry(grid);
    if (grid.hmin <= grid.hmax) {
      t.box.min.y = grid.hmin - grid.skirtDepth;
      t.box.max.y = grid.hmax;
      this.host.heightsSeen(grid.hmin, grid.hmax);
    }
    colourTerrain(geom, this.host.range());
    this.host.perf.buildMs += performance.now() - tb;
    this.host.perf.builds++;
    if (t.dem) {
      t.dem.geometry.dispose();
      t.dem.geometry = geom;
    } else {
      t.dem = new THREE.Mesh(geom, this.material);
      t.dem.name = `dem ${t.key}`;
      t.dem.visible = false;
      this.terrain.add(t.dem);
    }
  }
}
