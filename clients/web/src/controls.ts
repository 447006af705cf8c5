// The 3D view's camera and pointer: OrbitControls (mouse and touch, damped), the framing of
// the site (Reset view), re-centring on the height range, the camera distance for tests and
// links, and the height under a tap. Vertical exaggeration is the terrain group's y scale:
// world heights here are divided by it.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

import type { HeightRange } from './dem';
import type { Bounds, EnuFrame } from './geo';
import type { Tile } from './terrain_tiles';
import { fmt1 } from './ui';

/** A click or tap rather than a drag: the pointer moved less than 5 px between down and up. */
export const isTap = (down: [number, number], up: [number, number]) => Math.hypot(up[0] - down[0], up[1] - down[1]) < 5;

export class CameraControls {
  readonly orbit: OrbitControls;
  /** the site's diagonal (m): the scale of the camera's distances and of the vehicle markers */
  siteDiag = 100;

  constructor(
    private readonly camera: THREE.PerspectiveCamera,
    dom: HTMLElement,
    onChange: () => void,
    onTap: (e: PointerEvent) => void,
  ) {
    const c = new OrbitControls(camera, dom);
    c.enableDamping = true;
    c.dampingFactor = 0.12;
    c.maxPolarAngle = Math.PI * 0.495;
    c.addEventListener('change', onChange);
    this.orbit = c;
    let down: [number, number] | null = null;
    dom.addEventListener('pointerdown', (e) => (down = [e.clientX, e.clientY]));
    dom.addEventListener('pointerup', (e) => {
      if (down && isTap(down, [e.clientX, e.clientY])) onTap(e);
      down = null;
    });
  }

  /** Damping: emits 'change' (another frame) while moving. */
  update(): void {
    this.orbit.update();
  }

  /** Frames the whole site from the south-east, above the middle of the height range. */
  reset(bounds: Bounds, frame: EnuFrame, range: HeightRange | null, exaggeration: number): void {
    const [w, s, e, n] = bounds;
    const sw = frame.toEnu(s, w, frame.h0), ne = frame.toEnu(n, e, frame.h0);
    const cx = (sw[0] + ne[0]) / 2, cy = (sw[1] + ne[1]) / 2;
    const diag = Math.hypot(ne[0] - sw[0], ne[1] - sw[1]);
    this.siteDiag = diag;
    const mid = range ? (range.min + range.max) / 2 : 0;
    const target = new THREE.Vector3(cx, mid * exaggeration, -cy);
    const cam = this.camera;
    cam.near = Math.max(0.05, diag / 2000);
    cam.far = diag * 30;
    cam.position.set(cx + diag * 0.3, target.y + diag * 0.55, -cy + diag * 0.7);
    cam.updateProjectionMatrix();
    this.orbit.target.copy(target);
    this.orbit.maxDistance = diag * 8;
    this.orbit.update();
  }

  /** Moves target and camera up or down to the middle of the height range. */
  recentreHeight(range: HeightRange, exaggeration: number): void {
    const mid = ((range.min + range.max) / 2) * exaggeration;
    const dy = mid - this.orbit.target.y;
    this.orbit.target.y += dy;
    this.camera.position.y += dy;
    this.orbit.update();
  }

  /** The camera at d site diagonals from the target, in the same direction. */
  setDistance(d: number): void {
    const dir = this.camera.position.clone().sub(this.orbit.target).normalize();
    this.camera.position.copy(this.orbit.target).addScaledVector(dir, d * this.siteDiag);
    this.orbit.update();
  }
}

/** The readout of a tap: the map position and height of the terrain under it, and its tile. */
export function pickText(
  e: PointerEvent,
  dom: HTMLElement,
  camera: THREE.Camera,
  shown: Tile[],
  objectOf: (t: Tile) => THREE.Object3D | null,
  exaggeration: number,
): string {
  const rect = dom.getBoundingClientRect();
  const ndc = new THREE.Vector2(((e.clientX - rect.left) / rect.width) * 2 - 1, -((e.clientY - rect.top) / rect.height) * 2 + 1);
  const ray = new THREE.Raycaster();
  ray.setFromCamera(ndc, camera);
  const objs = shown.map((t) => objectOf(t)!).filter(Boolean);
  const hit = ray.intersectObjects(objs, true)[0];
  if (!hit) return 'no terrain there';
  const p = hit.point;
  const tile = shown.find((t) => {
    let o: THREE.Object3D | null = hit.object;
    while (o && o !== objectOf(t)) o = o.parent;
    return !!o;
  });
  return (
    `E ${fmt1(p.x)} m, N ${fmt1(-p.z)} m, height ${fmt1(p.y / exaggeration)} m` +
    (tile ? ` (tile ${tile.key}${tile.glb ? ', mesh' : ''})` : '')
  );
}
