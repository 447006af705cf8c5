// The three.js side of a DEM tile's grid mesh (terrain_mesh.ts): its BufferGeometry, with
// normals from the surface alone and the skirts shaded like the edge they hang from, and its
// vertex colours by height (the depth ramp of dem.ts).

import * as THREE from 'three';

import { depthColor, type HeightRange } from './dem';
import type { TerrainGrid } from './terrain_mesh';

/** The BufferGeometry of a tile's grid: normals from the surface alone, skirts shaded like their edge. */
export function terrainGeometry(grid: TerrainGrid): THREE.BufferGeometry {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(grid.pos, 3));
  g.setAttribute('color', new THREE.BufferAttribute(new Uint8Array(grid.h.length * 3), 3, true));
  g.userData.h = grid.h;
  g.setIndex(grid.index.slice(0, grid.surface));
  g.computeVertexNormals();
  g.setIndex(grid.index);
  // Skirts shaded like the edge they hang from: the seams between tiles stay quiet.
  const na = (g.getAttribute('normal') as THREE.BufferAttribute).array as Float32Array;
  for (const [src, dst] of grid.skirts) {
    na[dst * 3] = na[src * 3];
    na[dst * 3 + 1] = na[src * 3 + 1];
    na[dst * 3 + 2] = na[src * 3 + 2];
  }
  g.computeBoundingBox();
  g.computeBoundingSphere();
  return g;
}

/** Vertex colours of a DEM tile's geometry by height (the range, or -30..0 m before there is one). */
export function colourTerrain(g: THREE.BufferGeometry, range: HeightRange | null): void {
  const r = range ?? { min: -30, max: 0 };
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
