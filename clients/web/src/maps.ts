// MapLibre maps of the site, offline (no basemap): the server's DEM as a raster-dem source
// (TileJSON /tiles/dem.json, Terrarium) drawn as a hillshade over a colour relief of the
// observed cells (float32 tiles coloured here, through a custom protocol; MapLibre 4 has no
// color-relief layer), an optional diff overlay (/tiles/diff PNG) and vehicle poses.

import maplibregl, { type Map as MlMap, type StyleSpecification } from 'maplibre-gl';
import 'maplibre-gl/dist/maplibre-gl.css';

import { apiUrl, authHeaders, errorText, getTile, getToken, type Site } from './api';
import { decodeF32, depthColor, heightRange, TILE_SIZE } from './dem';
import type { PoseMessage } from './live';

const RELIEF = 'strata-relief';
let reliefSite: Site | null = null;
let transparent: Promise<ImageBitmap> | null = null;

/** The colour relief: float32 DEM tile -> RGBA by depth, transparent where unobserved. */
function registerRelief(): void {
  if (registerRelief.done) return;
  registerRelief.done = true;
  maplibregl.addProtocol(RELIEF, async (params, abort) => {
    const m = params.url.match(/^strata-relief:\/\/(\d+)\/(\d+)\/(\d+)(?:\?v=(\d+))?$/);
    if (!m || !reliefSite) throw new Error(`bad relief tile URL ${params.url}`);
    const [, z, x, y, v] = m;
    const buf = await getTile(`tiles/dem/${z}/${x}/${y}.f32${v ? `?v=${v}` : ''}`, abort.signal);
    if (!buf) {
      transparent ??= createImageBitmap(new ImageData(1, 1));
      return { data: await transparent };
    }
    const h = decodeF32(buf);
    // One colour scale for every version (the latest's range), so versions compare by eye.
    const range = (await heightRange(reliefSite, reliefSite.latest_version)) ?? { min: -30, max: 0 };
    const img = new ImageData(TILE_SIZE, TILE_SIZE);
    const px = img.data;
    for (let i = 0; i < h.length; i++) {
      const hv = h[i];
      if (hv !== hv) continue; // NaN: unobserved, transparent
      const c = depthColor(hv, range);
      px[i * 4] = c[0];
      px[i * 4 + 1] = c[1];
      px[i * 4 + 2] = c[2];
      px[i * 4 + 3] = 255;
    }
    return { data: await createImageBitmap(img) };
  });
}
registerRelief.done = false;

/** The server's base URL, for templates whose {z}/{x}/{y} must stay unescaped. */
const base = () => new URL('.', document.baseURI).href;

export interface SiteMap {
  map: MlMap;
  /** every 'error' event's message, in order */
  errors: string[];
  ready: Promise<void>;
}

function style(site: Site, version?: number): StyleSpecification {
  const b = site.bounds!;
  const [minzoom, maxzoom] = site.zooms!;
  const v = version ? `&v=${version}` : '';
  return {
    version: 8,
    sources: {
      dem: {
        type: 'raster-dem',
        url: apiUrl(`tiles/dem.json?encoding=terrarium${v}`),
        encoding: 'terrarium',
        tileSize: 256,
      },
      relief: {
        type: 'raster',
        tiles: [`${RELIEF}://{z}/{x}/{y}${version ? `?v=${version}` : ''}`],
        tileSize: 256,
        bounds: b,
        minzoom,
        maxzoom,
      },
    },
    layers: [
      { id: 'background', type: 'background', paint: { 'background-color': '#0b1d2a' } },
      { id: 'relief', type: 'raster', source: 'relief', paint: { 'raster-opacity': 0.95, 'raster-fade-duration': 0 } },
      {
        id: 'hillshade',
        type: 'hillshade',
        source: 'dem',
        paint: {
          'hillshade-exaggeration': 0.65,
          'hillshade-shadow-color': 'rgba(0, 0, 0, 0.75)',
          'hillshade-highlight-color': 'rgba(255, 255, 255, 0.45)',
          'hillshade-accent-color': 'rgba(0, 0, 0, 0.5)',
          'hillshade-illumination-direction': 315,
        },
      },
    ],
  };
}

export function createSiteMap(container: HTMLElement, site: Site, version?: number): SiteMap {
  registerRelief();
  reliefSite = site;
  const errors: string[] = [];
  const origin = new URL(document.baseURI).origin;
  const map = new maplibregl.Map({
    container,
    style: style(site, version),
    bounds: site.bounds as [number, number, number, number],
    fitBoundsOptions: { padding: 24 },
    maxZoom: 24,
    minZoom: Math.max(0, (site.zooms?.[0] ?? 0) - 2),
    attributionControl: { compact: true, customAttribution: 'Strata' },
    // Tokens travel only to this server.
    transformRequest: (url) =>
      getToken() && url.startsWith(origin) ? { url, headers: authHeaders() } : { url },
  });
  map.addControl(new maplibregl.NavigationControl({ visualizePitch: true }), 'top-right');
  map.addControl(new maplibregl.ScaleControl({ unit: 'metric' }), 'bottom-left');
  map.on('error', (e) => {
    const msg = errorText((e as unknown as { error?: unknown }).error ?? e);
    errors.push(msg);
    console.warn(`map: ${msg}`);
  });
  const ready = new Promise<void>((res) => map.once('load', () => res()));
  void ready.then(() => {
    addPoseLayers(map);
  });
  return { map, errors, ready };
}

/** Shows the site at `version` (undefined = latest) without rebuilding the map. */
export function setMapVersion(m: SiteMap, site: Site, version?: number): void {
  const map = m.map;
  const s = style(site, version);
  const before = map.getLayer('diff') ? 'diff' : map.getLayer('trails') ? 'trails' : undefined;
  for (const id of ['hillshade', 'relief']) if (map.getLayer(id)) map.removeLayer(id);
  for (const id of ['dem', 'relief']) if (map.getSource(id)) map.removeSource(id);
  map.addSource('dem', s.sources.dem);
  map.addSource('relief', s.sources.relief);
  map.addLayer(s.layers[1] as maplibregl.LayerSpecification, before);
  map.addLayer(s.layers[2] as maplibregl.LayerSpecification, before);
}

/** The diff overlay between two versions (null: none). */
export function setDiffOverlay(m: SiteMap, site: Site, diff: { from: number; to: number } | null, opacity = 0.9): void {
  const map = m.map;
  if (map.getLayer('diff')) map.removeLayer('diff');
  if (map.getSource('diff')) map.removeSource('diff');
  if (!diff) return;
  const [minzoom, maxzoom] = site.zooms!;
  map.addSource('diff', {
    type: 'raster',
    tiles: [`${base()}tiles/diff/{z}/{x}/{y}.png?from=${diff.from}&to=${diff.to}`],
    tileSize: 256,
    bounds: site.bounds!,
    minzoom,
    maxzoom,
  });
  map.addLayer(
    { id: 'diff', type: 'raster', source: 'diff', paint: { 'raster-opacity': opacity, 'raster-fade-duration': 0, 'raster-resampling': 'nearest' } },
    map.getLayer('trails') ? 'trails' : undefined,
  );
}

// ---------------------------------------------------------------- poses

const trails = new Map<MlMap, Map<string, [number, number][]>>();

function addPoseLayers(map: MlMap): void {
  const empty = { type: 'FeatureCollection' as const, features: [] };
  map.addSource('trails', { type: 'geojson', data: empty });
  map.addSource('vehicles', { type: 'geojson', data: empty });
  map.addLayer({ id: 'trails', type: 'line', source: 'trails', paint: { 'line-color': '#ff7f0e', 'line-width': 2 } });
  map.addLayer({
    id: 'vehicles',
    type: 'circle',
    source: 'vehicles',
    paint: { 'circle-radius': 6, 'circle-color': '#ff7f0e', 'circle-stroke-color': '#fff', 'circle-stroke-width': 2 },
  });
}

export function addPose(m: SiteMap, p: PoseMessage): void {
  if (p.lon == null || p.lat == null) return;
  const map = m.map;
  let byVehicle = trails.get(map);
  if (!byVehicle) trails.set(map, (byVehicle = new Map()));
  const t = byVehicle.get(p.vehicle) ?? [];
  t.push([p.lon, p.lat]);
  if (t.length > 4000) t.shift();
  byVehicle.set(p.vehicle, t);
  const ts = map.getSource('trails') as maplibregl.GeoJSONSource | undefined;
  const vs = map.getSource('vehicles') as maplibregl.GeoJSONSource | undefined;
  if (!ts || !vs) return;
  ts.setData({
    type: 'FeatureCollection',
    features: [...byVehicle.entries()].map(([name, coords]) => ({
      type: 'Feature',
      properties: { vehicle: name },
      geometry: { type: 'LineString', coordinates: coords },
    })),
  });
  vs.setData({
    type: 'FeatureCollection',
    features: [...byVehicle.entries()].map(([name, coords]) => ({
      type: 'Feature',
      properties: { vehicle: name },
      geometry: { type: 'Point', coordinates: coords[coords.length - 1] },
    })),
  });
}

// ---------------------------------------------------------------- depth under a point

const pointCache = new Map<string, Promise<Float32Array | null>>();

/** The observed height at (lon, lat) at a version from the native float32 tile; NaN if unobserved. */
export async function heightAt(site: Site, lon: number, lat: number, version?: number): Promise<number> {
  if (!site.zooms) return NaN;
  const z = site.zooms[1];
  const n = 2 ** z;
  const fx = ((lon + 180) / 360) * n;
  const fy = ((1 - Math.asinh(Math.tan((lat * Math.PI) / 180)) / Math.PI) / 2) * n;
  const x = Math.floor(fx), y = Math.floor(fy);
  const v = version ?? site.latest_version;
  const key = `${z}/${x}/${y}@${v}`;
  let p = pointCache.get(key);
  if (!p) {
    p = getTile(`tiles/dem/${z}/${x}/${y}.f32?v=${v}`).then((b) => (b ? decodeF32(b) : null));
    p.catch(() => pointCache.delete(key));
    pointCache.set(key, p);
    if (pointCache.size > 64) pointCache.delete(pointCache.keys().next().value as string);
  }
  const h = await p;
  if (!h) return NaN;
  const i = Math.min(TILE_SIZE - 1, Math.floor((fx - x) * TILE_SIZE));
  const j = Math.min(TILE_SIZE - 1, Math.floor((fy - y) * TILE_SIZE));
  return h[j * TILE_SIZE + i];
}

/** Resolves at the map's next 'idle' (all tiles loaded, no transition). */
export function whenIdle(map: MlMap): Promise<void> {
  return new Promise((res) => {
    if (map.loaded() && map.areTilesLoaded()) {
      res();
      return;
    }
    map.once('idle', () => res());
  });
}
