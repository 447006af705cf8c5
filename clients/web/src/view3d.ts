// 3D view: DEM terrain tiles as grid meshes (three.js), level of detail by camera distance,
// live refresh of the changed tiles, vehicle poses with trails, and Draco mesh tiles where the
// server has them (204 = none: the DEM tile stays).
//
// World frame: three.js is Y-up, so world = (east, up * exaggeration, -north) of the site's
// ENU map frame; the same mapping as the mesh tiles' glTF node matrix.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { DRACO_GLTF_CONFIG, DRACOLoader } from 'three/examples/jsm/loaders/DRACOLoader.js';

import { api, errorText, getTile, type Site } from './api';
import { decodeF32, decodeTerrarium, depthColor, depthGradientCss, heightRange, TILE_SIZE, type HeightRange } from './dem';
import { children, D2R, EnuFrame, intersects, latOfMercY, lonOfMercX, tileBounds, tileKey, tilesCovering, type Bounds, type TileId } from './geo';
import type { Live, LiveMessage, PoseMessage, TileTriple } from './live';
import { el, errorBox, fmt1 } from './ui';

type TileState = 'idle' | 'loading' | 'ready' | 'empty' | 'error';
type HeightSource = 'png' | 'f32';

interface Tile {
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

const MAX_INFLIGHT = 6;
const MAX_CACHED = 200;
const TRAIL_POINTS = 4000;
const VEHICLE_COLORS = [0xff7f0e, 0xe6194b, 0xf5f5f5, 0xffe119, 0x3cb44b, 0xf032e6];

class Vehicle {
  readonly marker: THREE.Group;
  readonly trail: THREE.Line;
  readonly enu = new Float64Array(TRAIL_POINTS * 3);
  count = 0;
  last: PoseMessage | null = null;

  constructor(readonly name: string, color: number, size: number) {
    // Body frame FRD: the cone points forward (+x body).
    const cone = new THREE.ConeGeometry(size * 0.35, size, 12);
    cone.rotateZ(-Math.PI / 2);
    const mat = new THREE.MeshLambertMaterial({ color, emissive: color, emissiveIntensity: 0.35 });
    const body = new THREE.Mesh(cone, mat);
    const mast = new THREE.Mesh(new THREE.CylinderGeometry(size * 0.04, size * 0.04, size * 0.6, 6), mat);
    mast.position.set(0, 0, -size * 0.3); // up in FRD is -z
    mast.rotateX(Math.PI / 2);
    this.marker = new THREE.Group();
    this.marker.add(body, mast);
    this.marker.name = `vehicle ${name}`;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(TRAIL_POINTS * 3), 3));
    g.setDrawRange(0, 0);
    this.trail = new THREE.Line(g, new THREE.LineBasicMaterial({ color }));
    this.trail.frustumCulled = false;
  }
}

/** Whether WebGL runs on the CPU here (no GPU: SwiftShader, llvmpipe, ...). */
function softwareGl(): boolean {
  try {
    const gl = document.createElement('canvas').getContext('webgl2');
    if (!gl) return false;
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    gl.getExtension('WEBGL_lose_context')?.loseContext();
    return /swiftshader|llvmpipe|softpipe|software/i.test(name);
  } catch {
    return false;
  }
}

export class View3D {
  readonly root: HTMLElement;
  private site: Site | null = null;
  private frame: EnuFrame | null = null;
  private bounds: Bounds | null = null;
  private minZoom = 0;
  private native = 0;
  private version = 0;
  private range: HeightRange | null = null;
  private provisionalRange = true;

  private renderer: THREE.WebGLRenderer | null = null;
  private scene = new THREE.Scene();
  private camera = new THREE.PerspectiveCamera(50, 1, 0.1, 10000);
  private controls: OrbitControls | null = null;
  private terrain = new THREE.Group();
  private vehicles = new Map<string, Vehicle>();
  private vehicleGroup = new THREE.Group();
  private material = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  private glbLoader: GLTFLoader | null = null;

  private tiles = new Map<string, Tile>();
  private roots: Tile[] = [];
  private queue = new Set<Tile>();
  private inflight = 0;
  private frameNo = 0;
  private frustum = new THREE.Frustum();
  private selected: Tile[] = [];
  private active = false;
  private renderPending = false;
  private soonTimer = 0;
  private software = false;
  private idleWaiters: (() => void)[] = [];

  // settings
  private exaggeration = 1;
  private lodFactor = 2;
  private segments = 128;
  private heightSource: HeightSource = 'png';
  // Off by default: mesh tiles hold only well-observed surface, the DEM covers the whole site.
  private meshTiles = false;

  // counters (the panel, tests)
  refreshed: string[] = [];
  perf = { frames: 0, selectMs: 0, renderMs: 0, buildMs: 0, builds: 0, decodeMs: 0 };
  private requests = 0;
  private failures = 0;
  private siteDiag = 100;

  // DOM
  private canvasBox: HTMLElement;
  private overlay: HTMLElement;
  private statsEl: HTMLElement;
  private legendEl: HTMLElement;
  private readoutEl: HTMLElement;
  private vehiclesEl: HTMLElement;
  private messageEl: HTMLElement;

  constructor(root: HTMLElement, live: Live) {
    this.root = root;
    this.canvasBox = el('div', { class: 'canvas-box', id: 'canvas3d' });
    this.messageEl = el('div', { class: 'view-message', hidden: true });
    this.statsEl = el('div', { class: 'stats', id: 'stats3d' });
    this.legendEl = el('div', { class: 'legend' });
    this.readoutEl = el('div', { class: 'readout muted', text: 'tap the terrain for its depth' });
    this.vehiclesEl = el('div', { class: 'vehicles' });
    this.overlay = this.buildPanel();
    root.append(this.canvasBox, this.overlay, this.messageEl);
    live.on((m) => this.onLive(m));
    live.onStatus((s, reopened) => {
      if (s === 'live' && reopened) void this.catchUp();
    });
  }

  // ---------------------------------------------------------------- lifecycle

  setSite(site: Site): void {
    this.site = site;
    this.version = site.latest_version;
    this.clearTiles();
    if (!site.bounds || !site.zooms || site.latest_version < 1) {
      this.bounds = null;
      this.showMessage('No versions yet: this store is empty. The view fills in when the first version is committed.');
      return;
    }
    this.showMessage(null);
    this.bounds = site.bounds;
    [this.minZoom, this.native] = site.zooms;
    this.frame = new EnuFrame(site.origin.lat_deg, site.origin.lon_deg, site.origin.h_m);
    for (const id of tilesCovering(this.bounds, this.minZoom)) this.roots.push(this.tile(id));
    this.range = null;
    this.provisionalRange = true;
    void this.loadRange();
    this.initGl();
    this.resetCamera();
    this.requestUpdate();
  }

  show(): void {
    this.active = true;
    this.resize();
    this.requestUpdate();
  }

  hide(): void {
    this.active = false;
  }

  // ---------------------------------------------------------------- panel

  private buildPanel(): HTMLElement {
    const select = (label: string, id: string, options: [string, string][], value: string, on: (v: string) => void) =>
      el(
        'label',
        {},
        label,
        el(
          'select',
          { id, onchange: (ev: Event) => on((ev.target as HTMLSelectElement).value) },
          options.map(([v, t]) => el('option', { value: v, selected: v === value }, t)),
        ),
      );
    const mesh = el('input', { type: 'checkbox', id: 'mesh3d', checked: this.meshTiles }) as HTMLInputElement;
    mesh.addEventListener('change', () => {
      this.meshTiles = mesh.checked;
      // Off: forget them (including the 204s and failures), so that on asks again.
      if (!this.meshTiles) for (const t of this.tiles.values()) this.dropGlb(t);
      this.requestUpdate();
    });
    return el(
      'div',
      { class: 'panel' },
      el(
        'div',
        { class: 'controls' },
        select('Vertical ×', 'exag3d', [['1', '1'], ['2', '2'], ['3', '3'], ['5', '5']], '1', (v) => {
          this.exaggeration = Number(v);
          this.terrain.scale.y = this.exaggeration;
          for (const veh of this.vehicles.values()) this.placeVehicle(veh);
          this.requestUpdate();
        }),
        select('Detail', 'lod3d', [['1', 'low'], ['2', 'medium'], ['3.5', 'high']], '2', (v) => {
          this.lodFactor = Number(v);
          this.requestUpdate();
        }),
        select('Heights', 'src3d', [['png', 'Terrarium PNG'], ['f32', 'float32 (observed only)']], 'png', (v) => {
          this.heightSource = v as HeightSource;
          this.reloadAll();
        }),
        el('label', { title: 'Draco GLB mesh tiles where the server has them (a 204 keeps the DEM tile)' }, mesh, 'mesh tiles'),
        el('button', { onclick: () => this.resetCamera() }, 'Reset view'),
      ),
      this.legendEl,
      this.readoutEl,
      this.vehiclesEl,
      this.statsEl,
    );
  }

  private showMessage(text: string | null, isError = false): void {
    this.messageEl.hidden = !text;
    this.messageEl.replaceChildren();
    if (text) this.messageEl.append(isError ? errorBox(text) : el('p', {}, text));
  }

  private updateLegend(): void {
    const r = this.range;
    this.legendEl.replaceChildren(
      el('div', { class: 'ramp', style: `background:${depthGradientCss()}` }),
      el(
        'div',
        { class: 'ramp-labels' },
        el('span', {}, r ? `${fmt1(r.min)} m` : ''),
        el('span', { class: 'muted' }, 'height above datum'),
        el('span', {}, r ? `${fmt1(r.max)} m` : ''),
      ),
    );
  }

  private updateStats(): void {
    let ready = 0, loading = 0, meshes = 0;
    for (const t of this.tiles.values()) {
      if (t.state === 'ready') ready++;
      if (t.state === 'loading') loading++;
      if (t.glb) meshes++;
    }
    const zs = new Map<number, number>();
    for (const t of this.selected) zs.set(t.id.z, (zs.get(t.id.z) ?? 0) + 1);
    const zText = [...zs.entries()].sort((a, b) => a[0] - b[0]).map(([z, n]) => `z${z}×${n}`).join(' ');
    this.statsEl.textContent =
      `v${this.version} · shown ${this.selected.length} (${zText || '–'}) · cached ${ready}` +
      (loading ? ` · loading ${loading + this.queue.size}` : '') +
      (meshes ? ` · mesh tiles ${meshes}` : '') +
      (this.failures ? ` · failed ${this.failures}` : '') +
      (this.refreshed.length ? ` · live refreshes ${this.refreshed.length}` : '');
  }

  // ---------------------------------------------------------------- three.js

  private initGl(): void {
    if (this.renderer) return;
    // Without a GPU (software WebGL: SwiftShader, llvmpipe) every pixel costs: no MSAA, 1:1 pixels.
    this.software = softwareGl();
    const r = new THREE.WebGLRenderer({ antialias: !this.software });
    r.setPixelRatio(this.software ? 1 : Math.min(window.devicePixelRatio || 1, 2));
    r.setClearColor(0x0b1d2a);
    this.renderer = r;
    this.canvasBox.append(r.domElement);
    this.scene.background = new THREE.Color(0x0b1d2a);
    this.scene.add(new THREE.HemisphereLight(0xcfe8ff, 0x203040, 1.1));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(-0.5, 1, 0.35);
    this.scene.add(sun);
    this.scene.add(this.terrain, this.vehicleGroup);
    const c = new OrbitControls(this.camera, r.domElement);
    c.enableDamping = true;
    c.dampingFactor = 0.12;
    c.maxPolarAngle = Math.PI * 0.495;
    c.addEventListener('change', () => this.requestUpdate());
    this.controls = c;
    new ResizeObserver(() => this.resize()).observe(this.canvasBox);
    // Tap / click: the depth under the pointer.
    let down: [number, number] | null = null;
    r.domElement.addEventListener('pointerdown', (e) => (down = [e.clientX, e.clientY]));
    r.domElement.addEventListener('pointerup', (e) => {
      if (down && Math.hypot(e.clientX - down[0], e.clientY - down[1]) < 5) this.pick(e);
      down = null;
    });
    // The glTF build of the Draco decoder, from the three package, bundled into dist/assets/.
    const draco = new DRACOLoader();
    draco.setDecoderPath(DRACO_GLTF_CONFIG);
    this.glbLoader = new GLTFLoader();
    this.glbLoader.setDRACOLoader(draco);
  }

  private resize(): void {
    if (!this.renderer) return;
    const w = this.canvasBox.clientWidth, h = this.canvasBox.clientHeight;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestUpdate();
  }

  resetCamera(): void {
    if (!this.bounds || !this.frame || !this.controls) return;
    const [w, s, e, n] = this.bounds;
    const sw = this.frame.toEnu(s, w, this.frame.h0), ne = this.frame.toEnu(n, e, this.frame.h0);
    const cx = (sw[0] + ne[0]) / 2, cy = (sw[1] + ne[1]) / 2;
    const diag = Math.hypot(ne[0] - sw[0], ne[1] - sw[1]);
    this.siteDiag = diag;
    const mid = this.range ? (this.range.min + this.range.max) / 2 : 0;
    const target = new THREE.Vector3(cx, mid * this.exaggeration, -cy);
    this.camera.near = Math.max(0.05, diag / 2000);
    this.camera.far = diag * 30;
    this.camera.position.set(cx + diag * 0.3, target.y + diag * 0.55, -cy + diag * 0.7);
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(target);
    this.controls.maxDistance = diag * 8;
    this.controls.update();
    this.requestUpdate();
  }

  /** A frame soon: coalesces the bursts of tile arrivals into a few frames. */
  private requestUpdateSoon(): void {
    if (this.soonTimer) return;
    this.soonTimer = window.setTimeout(() => {
      this.soonTimer = 0;
      this.requestUpdate();
    }, this.software ? 250 : 60);
  }

  private requestUpdate(): void {
    if (this.renderPending) return;
    this.renderPending = true;
    requestAnimationFrame(() => {
      this.renderPending = false;
      if (!this.active || !this.renderer || !this.bounds) return;
      this.controls?.update(); // damping: emits 'change' (another frame) while moving
      const t0 = performance.now();
      this.selectTiles();
      const t1 = performance.now();
      this.renderer.render(this.scene, this.camera);
      const t2 = performance.now();
      this.perf.frames++;
      this.perf.selectMs += t1 - t0;
      this.perf.renderMs += t2 - t1;
      this.updateStats();
      this.checkIdle();
    });
  }

  // ---------------------------------------------------------------- LOD

  private tile(id: TileId): Tile {
    const key = tileKey(id);
    let t = this.tiles.get(key);
    if (!t) {
      const b = tileBounds(id);
      const clip: Bounds = [
        Math.max(b[0], this.bounds![0]),
        Math.max(b[1], this.bounds![1]),
        Math.min(b[2], this.bounds![2]),
        Math.min(b[3], this.bounds![3]),
      ];
      const f = this.frame!;
      const p0 = f.toEnu(clip[1], clip[0], f.h0), p1 = f.toEnu(clip[3], clip[2], f.h0);
      const lo = this.range?.min ?? -50, hi = this.range?.max ?? 10;
      const box = new THREE.Box3(new THREE.Vector3(p0[0], lo, -p1[1]), new THREE.Vector3(p1[0], hi, -p0[1]));
      const full0 = f.toEnu(b[1], b[0], f.h0), full1 = f.toEnu(b[3], b[2], f.h0);
      t = {
        id,
        key,
        state: 'idle',
        dem: null,
        glb: null,
        meshState: 'none',
        version: 0,
        box,
        sizeM: Math.max(full1[0] - full0[0], full1[1] - full0[1]),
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
    out.min.y *= this.exaggeration;
    out.max.y *= this.exaggeration;
    return out;
  }

  private selectTiles(): void {
    this.frameNo++;
    this.camera.updateMatrixWorld();
    this.frustum.setFromProjectionMatrix(
      new THREE.Matrix4().multiplyMatrices(this.camera.projectionMatrix, this.camera.matrixWorldInverse),
    );
    const out: Tile[] = [];
    const box = new THREE.Box3();
    const visit = (t: Tile) => {
      t.lastUsed = this.frameNo;
      if (t.state === 'idle') this.queue.add(t);
      this.worldBox(t, box);
      const d = box.distanceToPoint(this.camera.position);
      const refine = t.id.z < this.native && this.frustum.intersectsBox(box) && d < this.lodFactor * t.sizeM;
      if (refine) {
        const kids = this.kids(t.id);
        let ready = true;
        for (const k of kids) {
          k.lastUsed = this.frameNo;
          if (k.state === 'idle') this.queue.add(k);
          if (k.state === 'idle' || k.state === 'loading') ready = false;
        }
        // Show the children once they are all there (no holes while they load).
        if (ready) {
          kids.forEach(visit);
          return;
        }
      }
      if (this.objectOf(t)) out.push(t);
    };
    this.roots.forEach(visit);
    for (const t of this.tiles.values()) {
      if (t.dem) t.dem.visible = false;
      if (t.glb) t.glb.visible = false;
    }
    for (const t of out) this.objectOf(t)!.visible = true;
    this.selected = out;
    if (this.meshTiles) for (const t of out) if (t.meshState === 'none') void this.loadGlb(t);
    this.pump();
    this.evict();
  }

  private objectOf(t: Tile): THREE.Object3D | null {
    return (this.meshTiles && t.glb) || t.dem;
  }

  private pump(): void {
    if (this.inflight >= MAX_INFLIGHT || !this.queue.size) return;
    const cam = this.camera.position;
    const box = new THREE.Box3();
    const wanted = [...this.queue].filter((t) => t.state === 'idle' && t.lastUsed >= this.frameNo - 1);
    this.queue = new Set(wanted);
    wanted.sort((a, b) => a.id.z - b.id.z || this.worldBox(a, box).distanceToPoint(cam) - this.worldBox(b, box).distanceToPoint(cam));
    for (const t of wanted) {
      if (this.inflight >= MAX_INFLIGHT) break;
      this.queue.delete(t);
      void this.load(t);
    }
  }

  private evict(): void {
    const cached = [...this.tiles.values()].filter((t) => t.state === 'ready' || t.state === 'empty');
    if (cached.length <= MAX_CACHED) return;
    cached.sort((a, b) => a.lastUsed - b.lastUsed);
    for (const t of cached.slice(0, cached.length - MAX_CACHED)) {
      if (t.lastUsed >= this.frameNo) break;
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
    this.dropGlb(t);
  }

  private dropGlb(t: Tile): void {
    if (t.glb) {
      this.terrain.remove(t.glb);
      t.glb.traverse((o) => {
        if ((o as THREE.Mesh).isMesh) (o as THREE.Mesh).geometry.dispose();
      });
      t.glb = null;
    }
    t.meshState = 'none';
  }

  private clearTiles(): void {
    for (const t of this.tiles.values()) this.disposeTile(t);
    this.tiles.clear();
    this.roots = [];
    this.queue.clear();
    this.selected = [];
  }

  private reloadAll(): void {
    for (const t of this.tiles.values()) {
      if (t.state === 'loading') t.stale = true;
      else if (t.state !== 'idle') void this.load(t, true);
    }
  }

  // ---------------------------------------------------------------- loading

  private async fetchHeights(t: TileId, version: number): Promise<Float32Array | null> {
    const base = `tiles/dem/${t.z}/${t.x}/${t.y}`;
    this.requests++;
    if (this.heightSource === 'f32') {
      const buf = await getTile(`${base}.f32?v=${version}`);
      return buf ? decodeF32(buf) : null;
    }
    const buf = await getTile(`${base}.png?encoding=terrarium&v=${version}`);
    return buf ? await decodeTerrarium(buf) : null;
  }

  /** Loads (or, with refresh, reloads in place) a tile's DEM at the current version. */
  private async load(t: Tile, refresh = false): Promise<void> {
    const version = this.version;
    const site = this.site;
    if (!refresh) t.state = 'loading';
    this.inflight++;
    try {
      const heights = await this.fetchHeights(t.id, version);
      if (this.site !== site || this.tiles.get(t.key) !== t) return; // the site was reset meanwhile
      if (!heights) {
        this.disposeTile(t);
        t.state = 'empty';
      } else {
        const tb = performance.now();
        const geom = this.buildGeometry(t, heights);
        this.perf.buildMs += performance.now() - tb;
        this.perf.builds++;
        if (t.dem) {
          t.dem.geometry.dispose();
          t.dem.geometry = geom;
        } else {
          t.dem = new THREE.Mesh(geom, this.material);
          t.dem.name = `dem ${t.key}`;
          t.dem.visible = false;
          this.terrain.add(t.dem);
        }
        t.state = 'ready';
        if (refresh && t.glb) {
          this.dropGlb(t); // a mesh tile of the old version: fetch again
        }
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
    this.requestUpdateSoon();
  }

  /** A (S+1)² vertex grid over the tile, clipped to the site bounds, with skirts against cracks. */
  private buildGeometry(t: Tile, heights: Float32Array): THREE.BufferGeometry {
    const S = this.segments, N = S + 1;
    const f = this.frame!, b = this.bounds!;
    const { z, x, y } = t.id;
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
    const sample = (px: number, py: number): number => {
      px = Math.min(TILE_SIZE - 1, Math.max(0, px));
      py = Math.min(TILE_SIZE - 1, Math.max(0, py));
      const i0 = Math.min(TILE_SIZE - 2, Math.floor(px)), j0 = Math.min(TILE_SIZE - 2, Math.floor(py));
      const fx = px - i0, fy = py - j0;
      const r0 = j0 * TILE_SIZE + i0, r1 = r0 + TILE_SIZE;
      const a = heights[r0], bb = heights[r0 + 1], c = heights[r1], d = heights[r1 + 1];
      return (a * (1 - fx) + bb * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy;
    };
    for (let j = 0; j < N; j++) {
      const lat = lats[j];
      const rowIn = lat >= b[1] - slackLat && lat <= b[3] + slackLat;
      for (let i = 0; i < N; i++) {
        const v = j * N + i;
        const lon = lons[i];
        const h = sample((i / S) * TILE_SIZE - 0.5, (j / S) * TILE_SIZE - 0.5);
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
    const idx: number[] = [];
    for (let j = 0; j < S; j++) {
      for (let i = 0; i < S; i++) {
        const a = j * N + i, bq = a + 1, c = a + N, d = c + 1;
        if (valid[a] && valid[c] && valid[bq]) idx.push(a, c, bq);
        if (valid[bq] && valid[c] && valid[d]) idx.push(bq, c, d);
      }
    }
    const surface = idx.length;
    // Skirts: walls hanging from the tile's edges hide cracks between neighbours and LODs.
    const depth = Math.max(0.3, t.sizeM * 0.05);
    let next = nv;
    // One skirt vertex below each edge vertex (at most 4 N).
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
    const used = next;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos.slice(0, used * 3), 3));
    g.setAttribute('color', new THREE.BufferAttribute(new Uint8Array(used * 3), 3, true));
    g.userData.h = hv.slice(0, used);
    g.setIndex(idx.slice(0, surface)); // normals from the surface alone
    g.computeVertexNormals();
    g.setIndex(idx);
    // Skirts shaded like the edge they hang from: the seams between tiles stay quiet.
    const nrm = g.getAttribute('normal') as THREE.BufferAttribute;
    const na = nrm.array as Float32Array;
    for (const [src, dst] of below) {
      na[dst * 3] = na[src * 3];
      na[dst * 3 + 1] = na[src * 3 + 1];
      na[dst * 3 + 2] = na[src * 3 + 2];
    }
    g.computeBoundingBox();
    g.computeBoundingSphere();
    if (hmin <= hmax) {
      t.box.min.y = hmin - depth;
      t.box.max.y = hmax;
      if (this.provisionalRange) this.widenRange(hmin, hmax);
    }
    this.colour(g);
    return g;
  }

  private colour(g: THREE.BufferGeometry): void {
    const r = this.range ?? { min: -30, max: 0 };
    const hv = g.userData.h as Float32Array;
    const col = g.getAttribute('color') as THREE.BufferAttribute;
    const arr = col.array as Uint8Array;
    for (let i = 0; i < hv.length; i++) {
      const c = depthColor(hv[i], r);
      arr[i * 3] = c[0];
      arr[i * 3 + 1] = c[1];
      arr[i * 3 + 2] = c[2];
    }
    col.needsUpdate = true;
  }

  private recolourAll(): void {
    for (const t of this.tiles.values()) {
      if (t.dem) this.colour(t.dem.geometry);
      if (t.glb) this.colourGlb(t.glb);
    }
    this.updateLegend();
    this.requestUpdate();
  }

  private widenRange(lo: number, hi: number): void {
    const r = this.range;
    if (r && lo >= r.min && hi <= r.max) return;
    this.range = { min: Math.min(lo, r?.min ?? lo), max: Math.max(hi, r?.max ?? hi) };
    this.recolourAll();
  }

  private async loadRange(): Promise<void> {
    if (!this.site) return;
    try {
      const r = await heightRange(this.site, this.version);
      if (r) {
        const first = this.provisionalRange;
        this.provisionalRange = false;
        this.range = r;
        for (const t of this.tiles.values()) {
          t.box.min.y = Math.min(t.box.min.y, r.min);
        }
        this.recolourAll();
        if (first) this.resetCameraHeight();
      }
    } catch (e) {
      console.warn(`3D: height range: ${errorText(e)}`);
    }
    this.updateLegend();
  }

  private resetCameraHeight(): void {
    if (!this.controls || !this.range) return;
    const mid = ((this.range.min + this.range.max) / 2) * this.exaggeration;
    const dy = mid - this.controls.target.y;
    this.controls.target.y += dy;
    this.camera.position.y += dy;
    this.controls.update();
  }

  // ---------------------------------------------------------------- mesh tiles (GLB)

  private async loadGlb(t: Tile): Promise<void> {
    if (!this.glbLoader) return;
    t.meshState = 'loading';
    const version = t.version || this.version;
    try {
      const buf = await getTile(`tiles/mesh/${t.id.z}/${t.id.x}/${t.id.y}.glb?v=${version}`);
      if (!buf) {
        t.meshState = 'absent'; // 204: no mesh for this tile; the DEM tile stays
        return;
      }
      const gltf = await this.glbLoader.parseAsync(buf, '');
      if (t.meshState !== 'loading' || this.tiles.get(t.key) !== t) return;
      const node = gltf.scene.children[0];
      const extras = (node?.userData ?? {}) as { origin_enu_m?: number[] };
      const o = extras.origin_enu_m ?? ((gltf.parser.json.asset?.extras ?? {}) as { origin_enu_m?: number[] }).origin_enu_m;
      if (!o || o.length !== 3) throw new Error('mesh tile without extras.origin_enu_m');
      const group = new THREE.Group();
      group.name = `mesh ${t.key}`;
      group.position.set(o[0], o[2], -o[1]);
      group.add(gltf.scene);
      gltf.scene.traverse((obj) => {
        const m = obj as THREE.Mesh;
        if (m.isMesh) {
          m.userData.originUp = o[2];
          m.material = this.material;
        }
      });
      this.colourGlb(group);
      group.visible = false;
      this.terrain.add(group);
      t.glb = group;
      t.meshState = 'ready';
    } catch (e) {
      t.meshState = 'error';
      console.warn(`3D: mesh tile ${t.key}: ${errorText(e)}`);
    } finally {
      this.requestUpdateSoon();
    }
  }

  private colourGlb(obj: THREE.Object3D): void {
    const r = this.range ?? { min: -30, max: 0 };
    obj.traverse((o) => {
      const m = o as THREE.Mesh;
      if (!m.isMesh) return;
      const p = m.geometry.getAttribute('position');
      let col = m.geometry.getAttribute('color') as THREE.BufferAttribute | undefined;
      if (!col) {
        col = new THREE.BufferAttribute(new Uint8Array(p.count * 3), 3, true);
        m.geometry.setAttribute('color', col);
      }
      const arr = col.array as Uint8Array;
      const up = (m.userData.originUp as number) ?? 0;
      for (let i = 0; i < p.count; i++) {
        const c = depthColor(p.getZ(i) + up, r); // tile-local ENU: z is up
        arr[i * 3] = c[0];
        arr[i * 3 + 1] = c[1];
        arr[i * 3 + 2] = c[2];
      }
      col.needsUpdate = true;
    });
  }

  // ---------------------------------------------------------------- live

  private onLive(m: LiveMessage): void {
    if (!this.site) return;
    if (m.type === 'version') {
      if (!this.bounds) return; // main.ts refetches the site on the first version
      this.applyChanges(m.id, [...(m.changed.dem ?? []), ...(m.changed.mesh ?? [])]);
    } else if (m.type === 'resync') {
      void this.resync(m.version);
    } else if (m.type === 'pose') {
      this.onPose(m);
    }
  }

  /** Re-fetches, of the listed tiles, those that are loaded; the rest load at the new version when needed. */
  private applyChanges(version: number, changed: TileTriple[]): void {
    if (version > this.version) this.version = version;
    const seen = new Set<string>();
    for (const [z, x, y] of changed) {
      const key = `${z}/${x}/${y}`;
      if (seen.has(key)) continue;
      seen.add(key);
      const t = this.tiles.get(key);
      if (!t) continue;
      if (t.state === 'loading') t.stale = true;
      else if (t.state === 'ready' || t.state === 'empty' || t.state === 'error') {
        this.refreshed.push(key);
        void this.load(t, true);
      }
    }
    void this.loadRange();
    this.requestUpdate();
  }

  /** After missed messages: the changes of each missed version, or everything when too many. */
  private async resync(latest: number): Promise<void> {
    if (latest <= this.version) return;
    if (latest - this.version > 50) {
      this.version = latest;
      this.reloadAll();
      void this.loadRange();
      return;
    }
    const from = this.version;
    try {
      const lists = await Promise.all(
        Array.from({ length: latest - from }, (_, i) => api.changes(from + 1 + i)),
      );
      const all: TileTriple[] = [];
      for (const l of lists) all.push(...(l.changed.dem ?? []), ...(l.changed.mesh ?? []));
      this.applyChanges(latest, all);
    } catch (e) {
      console.warn(`3D: resync: ${errorText(e)}`);
      this.version = latest;
      this.reloadAll();
    }
  }

  private async catchUp(): Promise<void> {
    try {
      const s = await api.site();
      if (s.latest_version > this.version && this.bounds) await this.resync(s.latest_version);
    } catch {
      /* the next reconnect tries again */
    }
  }

  private onPose(m: PoseMessage): void {
    const [e, n, u] = m.enu ?? [];
    if (e == null || n == null || u == null || !this.renderer) return;
    let v = this.vehicles.get(m.vehicle);
    if (!v) {
      const color = VEHICLE_COLORS[this.vehicles.size % VEHICLE_COLORS.length];
      v = new Vehicle(m.vehicle, color, Math.max(0.5, this.siteDiag / 60));
      this.vehicles.set(m.vehicle, v);
      this.vehicleGroup.add(v.marker, v.trail);
    }
    const k = v.count;
    const last = k ? [v.enu[(k - 1) * 3], v.enu[(k - 1) * 3 + 1], v.enu[(k - 1) * 3 + 2]] : null;
    if (!last || Math.hypot(e - last[0], n - last[1], u - last[2]) > 0.05) {
      if (v.count === TRAIL_POINTS) {
        v.enu.copyWithin(0, 3);
        v.count--;
      }
      v.enu.set([e, n, u], v.count * 3);
      v.count++;
    }
    v.last = m;
    this.placeVehicle(v);
    this.vehiclesEl.replaceChildren(
      ...[...this.vehicles.values()].map((veh) => {
        const p = veh.last!.enu;
        return el(
          'div',
          { class: 'vehicle' },
          el('b', {}, veh.name),
          ` E ${fmt1(p[0] ?? NaN)} N ${fmt1(p[1] ?? NaN)} h ${fmt1(p[2] ?? NaN)} m · trail ${veh.count}`,
        );
      }),
    );
    this.requestUpdate();
  }

  private placeVehicle(v: Vehicle): void {
    const m = v.last;
    if (!m) return;
    const ex = this.exaggeration;
    const [e, n, u] = m.enu as number[];
    v.marker.position.set(e, u * ex, -n);
    const q = m.q;
    if (q && q.every((c) => c != null)) {
      // body (FRD) -> map ENU is q; ENU -> world is a -90 deg turn about x.
      const qEnu = new THREE.Quaternion(q[0]!, q[1]!, q[2]!, q[3]!).normalize();
      const qWorld = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(1, 0, 0), -Math.PI / 2);
      v.marker.quaternion.copy(qWorld.multiply(qEnu));
    }
    const attr = v.trail.geometry.getAttribute('position') as THREE.BufferAttribute;
    const a = attr.array as Float32Array;
    for (let i = 0; i < v.count; i++) {
      a[i * 3] = v.enu[i * 3];
      a[i * 3 + 1] = v.enu[i * 3 + 2] * ex;
      a[i * 3 + 2] = -v.enu[i * 3 + 1];
    }
    attr.needsUpdate = true;
    v.trail.geometry.setDrawRange(0, v.count);
  }

  // ---------------------------------------------------------------- picking

  private pick(e: PointerEvent): void {
    if (!this.renderer) return;
    const rect = this.renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2(((e.clientX - rect.left) / rect.width) * 2 - 1, -((e.clientY - rect.top) / rect.height) * 2 + 1);
    const ray = new THREE.Raycaster();
    ray.setFromCamera(ndc, this.camera);
    const objs = this.selected.map((t) => this.objectOf(t)!).filter(Boolean);
    const hit = ray.intersectObjects(objs, true)[0];
    if (!hit) {
      this.readoutEl.textContent = 'no terrain there';
      return;
    }
    const p = hit.point;
    const tile = this.selected.find((t) => {
      let o: THREE.Object3D | null = hit.object;
      while (o && o !== this.objectOf(t)) o = o.parent;
      return !!o;
    });
    this.readoutEl.textContent =
      `E ${fmt1(p.x)} m, N ${fmt1(-p.z)} m, height ${fmt1(p.y / this.exaggeration)} m` +
      (tile ? ` (tile ${tile.key}${tile.glb ? ', mesh' : ''})` : '');
  }

  // ---------------------------------------------------------------- tests

  private idleFrames = 0;

  private checkIdle(): void {
    if (!this.isIdle()) {
      this.idleFrames = 0;
      return;
    }
    // Idle twice in a row: the selection no longer changes (no tile wanted, none loading).
    if (++this.idleFrames < 2) {
      this.requestUpdateSoon();
      return;
    }
    const w = this.idleWaiters;
    this.idleWaiters = [];
    w.forEach((f) => f());
  }

  private isIdle(): boolean {
    if (this.inflight || this.queue.size) return false;
    for (const t of this.tiles.values()) if (t.state === 'loading' || t.meshState === 'loading') return false;
    return this.selected.length > 0 || !this.bounds;
  }

  /** Resolves when no tile is loading and the selection is stable. */
  idle(): Promise<void> {
    return new Promise((res) => {
      this.idleWaiters.push(res);
      this.requestUpdate();
    });
  }

  stats() {
    const byState: Record<string, number> = {};
    for (const t of this.tiles.values()) byState[t.state] = (byState[t.state] ?? 0) + 1;
    return {
      version: this.version,
      selected: this.selected.map((t) => t.key),
      // what a `version` message re-fetches of its tiles: the loaded ones, shown or cached
      loaded: [...this.tiles.values()].filter((t) => t.state === 'ready' || t.state === 'empty' || t.state === 'error').map((t) => t.key),
      zooms: [...new Set(this.selected.map((t) => t.id.z))].sort(),
      byState,
      requests: this.requests,
      failures: this.failures,
      refreshed: [...this.refreshed],
      vehicles: [...this.vehicles.values()].map((v) => ({ name: v.name, trail: v.count })),
      range: this.range,
      mesh: {
        asked: [...this.tiles.values()].filter((t) => t.meshState !== 'none').length,
        shown: this.selected.filter((t) => this.meshTiles && t.glb).length,
        absent: [...this.tiles.values()].filter((t) => t.meshState === 'absent').length,
        errors: [...this.tiles.values()].filter((t) => t.meshState === 'error').length,
      },
      perf: { ...this.perf },
    };
  }

  /** Moves the camera (tests, links): distance in site diagonals from the target. */
  setCameraDistance(d: number): void {
    if (!this.controls) return;
    const dir = this.camera.position.clone().sub(this.controls.target).normalize();
    this.camera.position.copy(this.controls.target).addScaledVector(dir, d * this.siteDiag);
    this.controls.update();
    this.requestUpdate();
  }

  renderNow(): void {
    if (this.renderer) this.renderer.render(this.scene, this.camera);
  }
}
