// 3D view: DEM terrain tiles as grid meshes (three.js), level of detail by camera distance,
// live refresh of the changed tiles, vehicle poses with trails, and Draco mesh tiles where the
// server has them (204 = none: the DEM tile stays).
//
// This file is the scene (renderer, lights, the render loop), the site and its version and
// height range, and the wiring of the parts:
//   terrain_tiles.ts  the tile cache: loading, each frame's selection, eviction
//     tile_lod.ts     which tiles to show, load and evict (pure)
//     terrain_mesh.ts a DEM tile's grid mesh with skirts (pure);
//                     terrain_geometry.ts makes it a three.js geometry and colours it
//     mesh_tiles.ts   the Draco GLB mesh tiles
//   live_updates.ts   WS version / resync messages -> re-fetch of the changed loaded tiles
//   vehicle_layer.ts  pose markers and trails
//   controls.ts       OrbitControls, framing, the height under a tap
//   panel3d.ts        the settings, legend, readout and stats (DOM)
//
// World frame: three.js is Y-up, so world = (east, up * exaggeration, -north) of the site's
// ENU map frame; the same mapping as the mesh tiles' glTF node matrix.

import * as THREE from 'three';

import { errorText, type Site } from './api';
import { CameraControls, pickText } from './controls';
import { heightRange, type HeightRange } from './dem';
import { EnuFrame, type Bounds } from './geo';
import type { Live, PoseMessage } from './live';
import { LiveUpdates } from './live_updates';
import { Panel3D } from './panel3d';
import { TerrainTiles, type HeightSource, type TileSettings } from './terrain_tiles';
import { el } from './ui';
import { VehicleLayer } from './vehicle_layer';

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
  private version = 0;
  private range: HeightRange | null = null;
  /** the range grows with the tiles' heights until the server's (heightRange) arrives */
  private provisionalRange = true;

  private renderer: THREE.WebGLRenderer | null = null;
  private scene = new THREE.Scene();
  private camera = new THREE.PerspectiveCamera(50, 1, 0.1, 10000);
  private controls: CameraControls | null = null;
  private terrain = new THREE.Group();
  private material = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  private readonly settings: TileSettings = { exaggeration: 1, lodFactor: 2, segments: 128, heightSource: 'png', meshTiles: false };
  private readonly tiles: TerrainTiles;
  private readonly vehicles: VehicleLayer;
  private readonly live: LiveUpdates;
  private readonly panel: Panel3D;
  private readonly canvasBox: HTMLElement;

  private active = false;
  private renderPending = false;
  private soonTimer = 0;
  private software = false;
  private idleWaiters: (() => void)[] = [];
  private idleFrames = 0;

  // counters (the panel, tests)
  perf = { frames: 0, selectMs: 0, renderMs: 0, buildMs: 0, builds: 0, decodeMs: 0 };

  constructor(root: HTMLElement, live: Live) {
    this.root = root;
    const s = this.settings;
    this.canvasBox = el('div', { class: 'canvas-box', id: 'canvas3d' });
    this.panel = new Panel3D(s.meshTiles, {
      exaggeration: (v) => {
        s.exaggeration = v;
        this.terrain.scale.y = v;
        this.vehicles.placeAll(v);
        this.requestUpdate();
      },
      lodFactor: (v) => {
        s.lodFactor = v;
        this.requestUpdate();
      },
      heightSource: (v) => {
        s.heightSource = v as HeightSource;
        this.tiles.reloadAll();
      },
      meshTiles: (on) => {
        s.meshTiles = on;
        if (!on) this.tiles.dropMeshes();
        this.requestUpdate();
      },
      resetView: () => this.resetCamera(),
    });
    this.tiles = new TerrainTiles(this.terrain, this.material, {
      settings: s,
      perf: this.perf,
      version: () => this.version,
      range: () => this.range,
      heightsSeen: (lo, hi) => {
        if (this.provisionalRange) this.widenRange(lo, hi);
      },
      requestUpdateSoon: () => this.requestUpdateSoon(),
    });
    this.vehicles = new VehicleLayer(this.panel.vehicles);
    root.append(this.canvasBox, this.panel.root, this.panel.message);
    this.live = new LiveUpdates(live, {
      hasSite: () => !!this.site,
      hasBounds: () => !!this.bounds,
      version: () => this.version,
      setVersion: (v) => (this.version = v),
      refreshTile: (key) => this.tiles.refresh(key),
      reloadAll: () => this.tiles.reloadAll(),
      loadRange: () => void this.loadRange(),
      requestUpdate: () => this.requestUpdate(),
      onPose: (m) => this.onPose(m),
    });
  }

  /** The keys of the tiles re-fetched for new versions (live_updates.ts). */
  get refreshed(): string[] {
    return this.live.refreshed;
  }

  // ---------------------------------------------------------------- lifecycle

  setSite(site: Site): void {
    this.site = site;
    this.version = site.latest_version;
    this.tiles.clear();
    if (!site.bounds || !site.zooms || site.latest_version < 1) {
      this.bounds = null;
      this.panel.showMessage('No versions yet: this store is empty. The view fills in when the first version is committed.');
      return;
    }
    this.panel.showMessage(null);
    this.bounds = site.bounds;
    const [minZoom, native] = site.zooms;
    this.frame = new EnuFrame(site.origin.lat_deg, site.origin.lon_deg, site.origin.h_m);
    this.tiles.reset(this.frame, this.bounds, minZoom, native);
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
    this.scene.add(this.terrain, this.vehicles.group);
    this.controls = new CameraControls(
      this.camera,
      r.domElement,
      () => this.requestUpdate(),
      (e) => this.pick(e), // tap / click: the depth under the pointer
    );
    new ResizeObserver(() => this.resize()).observe(this.canvasBox);
    this.tiles.meshes.init();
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
    this.controls.reset(this.bounds, this.frame, this.range, this.settings.exaggeration);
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
      this.tiles.select(this.camera);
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

  private updateStats(): void {
    this.panel.setStats({ version: this.version, ...this.tiles.counts(), failures: this.tiles.failures, refreshes: this.refreshed.length });
  }

  // ---------------------------------------------------------------- height range (colours)

  private recolourAll(): void {
    this.tiles.recolour();
    this.panel.setLegend(this.range);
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
        this.tiles.lowerBoxes(r.min);
        this.recolourAll();
        if (first && this.controls) this.controls.recentreHeight(r, this.settings.exaggeration);
      }
    } catch (e) {
      console.warn(`3D: height range: ${errorText(e)}`);
    }
    this.panel.setLegend(this.range);
  }

  // ---------------------------------------------------------------- vehicles, picking

  private onPose(m: PoseMessage): void {
    if (!this.renderer) return;
    const size = Math.max(0.5, (this.controls?.siteDiag ?? 100) / 60);
    if (this.vehicles.onPose(m, size, this.settings.exaggeration)) this.requestUpdate();
  }

  private pick(e: PointerEvent): void {
    if (!this.renderer) return;
    const t = this.tiles;
    this.panel.setReadout(pickText(e, this.renderer.domElement, this.camera, t.selected, (x) => t.objectOf(x), this.settings.exaggeration));
  }

  // ---------------------------------------------------------------- tests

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
    return this.tiles.quiet && (this.tiles.selected.length > 0 || !this.bounds);
  }

  /** Resolves when no tile is loading and the selection is stable. */
  idle(): Promise<void> {
    return new Promise((res) => {
      this.idleWaiters.push(res);
      this.requestUpdate();
    });
  }

  stats() {
    const t = this.tiles.stats();
    return {
      version: this.version,
      selected: t.selected,
      loaded: t.loaded,
      zooms: t.zooms,
      byState: t.byState,
      requests: this.tiles.requests,
      failures: this.tiles.failures,
      refreshed: [...this.refreshed],
      vehicles: this.vehicles.stats(),
      range: this.range,
      mesh: t.mesh,
      perf: { ...this.perf },
    };
  }

  /** Moves the camera (tests, links): distance in site diagonals from the target. */
  setCameraDistance(d: number): void {
    if (!this.controls) return;
    this.controls.setDistance(d);
    this.requestUpdate();
  }

  renderNow(): void {
    if (this.renderer) this.renderer.render(this.scene, this.camera);
  }
}
