// Mesh tiles: `/tiles/mesh/{z}/{x}/{y}.glb` (Draco) for the tiles on screen when `mesh tiles` is
// on; a 204 means the server has none there and the DEM tile stays. Coloured by depth like
// the DEM tiles, with the same material.

import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { DRACO_GLTF_CONFIG, DRACOLoader } from 'three/examples/jsm/loaders/DRACOLoader.js';

import { errorText, getTile } from './api';
import { depthColor, type HeightRange } from './dem';
import type { Tile } from './terrain_tiles';

export interface MeshTilesHost {
  /** the version a tile loads at when it has none of its own */
  version(): number;
  range(): HeightRange | null;
  /** whether the tile is still the cache's (not reset or dropped meanwhile) */
  isCurrent(t: Tile): boolean;
  requestUpdateSoon(): void;
}

export class MeshTiles {
  private loader: GLTFLoader | null = null;

  constructor(
    private readonly terrain: THREE.Group,
    private readonly material: THREE.Material,
    private readonly host: MeshTilesHost,
  ) {}

  /** With the renderer: the glTF build of the Draco decoder, from the three package (dist/assets/). */
  init(): void {
    const draco = new DRACOLoader();
    draco.setDecoderPath(DRACO_GLTF_CONFIG);
    this.loader = new GLTFLoader();
    this.loader.setDRACOLoader(draco);
  }

  async load(t: Tile): Promise<void> {
    if (!this.loader) return;
    t.meshState = 'loading';
    const version = t.version || this.host.version();
    try {
      const buf = await getTile(`tiles/mesh/${t.id.z}/${t.id.x}/${t.id.y}.glb?v=${version}`);
      if (!buf) {
        t.meshState = 'absent'; // 204: no mesh for this tile; the DEM tile stays
        return;
      }
      const gltf = await this.loader.parseAsync(buf, '');
      if (t.meshState !== 'loading' || !this.host.isCurrent(t)) return;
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
      this.colour(group);
      group.visible = false;
      this.terrain.add(group);
      t.glb = group;
      t.meshState = 'ready';
    } catch (e) {
      t.meshState = 'error';
      console.warn(`3D: mesh tile ${t.key}: ${errorText(e)}`);
    } finally {
      this.host.requestUpdateSoon();
    }
  }

  /** Forgets a tile's mesh (and a 204 or a failure: the next selection asks again). */
  drop(t: Tile): void {
    if (t.glb) {
      this.terrain.remove(t.glb);
      t.glb.traverse((o) => {
        if ((o as THREE.Mesh).isMesh) (o as THREE.Mesh).geometry.dispose();
      });
      t.glb = null;
    }
    t.meshState = 'none';
  }

  colour(obj: THREE.Object3D): void {
    const r = this.host.range() ?? { min: -30, max: 0 };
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
}
