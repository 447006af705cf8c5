// Vehicles in the 3D view: each WS `pose` message moves its vehicle's marker (a cone pointing
// forward, with a mast) and extends its trail (the last TRAIL_POINTS positions that are more
// than 5 cm apart); the panel lists each vehicle's position.

import * as THREE from 'three';

import type { PoseMessage } from './live';
import { el, fmt1 } from './ui';

export const TRAIL_POINTS = 4000;
const VEHICLE_COLORS = [0xff7f0e, 0xe6194b, 0xf5f5f5, 0xffe119, 0x3cb44b, 0xf032e6];

/**
 * Appends [e, n, u] to a trail of count points (3 numbers each) unless it is within 5 cm of
 * the last; a full trail drops its oldest point. Returns the new count.
 */
export function pushTrailPoint(trail: Float64Array, count: number, e: number, n: number, u: number, capacity = TRAIL_POINTS): number {
  const k = count;
  const last = k ? [trail[(k - 1) * 3], trail[(k - 1) * 3 + 1], trail[(k - 1) * 3 + 2]] : null;
  if (last && !(Math.hypot(e - last[0], n - last[1], u - last[2]) > 0.05)) return count;
  if (count === capacity) {
    trail.copyWithin(0, 3);
    count--;
  }
  trail.set([e, n, u], count * 3);
  return count + 1;
}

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

  /** Marker and trail in the world frame, heights times the exaggeration. */
  place(ex: number): void {
    const m = this.last;
    if (!m) return;
    const [e, n, u] = m.enu as number[];
    this.marker.position.set(e, u * ex, -n);
    const q = m.q;
    if (q && q.every((c) => c != null)) {
      // body (FRD) -> map ENU is q; ENU -> world is a -90 deg turn about x.
      const qEnu = new THREE.Quaternion(q[0]!, q[1]!, q[2]!, q[3]!).normalize();
      const qWorld = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(1, 0, 0), -Math.PI / 2);
      this.marker.quaternion.copy(qWorld.multiply(qEnu));
    }
    const attr = this.trail.geometry.getAttribute('position') as THREE.BufferAttribute;
    const a = attr.array as Float32Array;
    for (let i = 0; i < this.count; i++) {
      a[i * 3] = this.enu[i * 3];
      a[i * 3 + 1] = this.enu[i * 3 + 2] * ex;
      a[i * 3 + 2] = -this.enu[i * 3 + 1];
    }
    attr.needsUpdate = true;
    this.trail.geometry.setDrawRange(0, this.count);
  }
}

export class VehicleLayer {
  readonly group = new THREE.Group();
  private vehicles = new Map<string, Vehicle>();

  /** listEl: the panel's list of vehicles */
  constructor(private readonly listEl: HTMLElement) {}

  /** A pose: false when it has no map position. markerSize (m) is for a new vehicle's marker. */
  onPose(m: PoseMessage, markerSize: number, exaggeration: number): boolean {
    const [e, n, u] = m.enu ?? [];
    if (e == null || n == null || u == null) return false;
    let v = this.vehicles.get(m.vehicle);
    if (!v) {
      const color = VEHICLE_COLORS[this.vehicles.size % VEHICLE_COLORS.length];
      v = new Vehicle(m.vehicle, color, markerSize);
      this.vehicles.set(m.vehicle, v);
      this.group.add(v.marker, v.trail);
    }
    v.count = pushTrailPoint(v.enu, v.count, e, n, u);
    v.last = m;
    v.place(exaggeration);
    this.listEl.replaceChildren(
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
    return true;
  }

  /** A new exaggeration. */
  placeAll(exaggeration: number): void {
    for (const v of this.vehicles.values()) v.place(exaggeration);
  }

  stats(): { name: string; trail: number }[] {
    return [...this.vehicles.values()].map((v) => ({ name: v.name, trail: v.count }));
  }
}
