// The Strata HTTP API (README "Server API"), by relative URLs: the app is served by the same
// `strata serve` it talks to, under whatever host and path prefix that has.

export interface Site {
  name: string;
  origin: { lat_deg: number; lon_deg: number; h_m: number };
  frame: string;
  vertical_datum: string;
  water_level_m: number;
  projected_crs: string;
  tsdf: { voxel_m: number; truncation_m: number };
  latest_version: number;
  public_key_pem: string;
  /** [west, south, east, north] in degrees; null while the store has no versions */
  bounds: [number, number, number, number] | null;
  /** [min zoom, native zoom] when bounds is set */
  zooms?: [number, number];
}

export interface VersionSummary {
  id: number;
  parent: number;
  commit_time_s: number;
  data_time_s: [number, number];
  vehicle: string;
  log_name: string;
  log_sha256: string;
  counts: { pings: number; points: number; rejected: number; leaves: number };
  hash: string;
}

export interface VersionDetail extends VersionSummary {
  software: string;
  parameters: unknown;
  calibration: unknown;
  bbox_voxels: unknown;
  delta_hash: string;
  tiles_hash: string;
  signature_ed25519: string;
}

export interface VersionsPage {
  versions: VersionSummary[];
  latest: number;
  next_after: number | null;
}

export interface DiffStats {
  from: number;
  to: number;
  frame: string;
  cells: number;
  area_m2: number;
  cut_m3: number;
  fill_m3: number;
  cut_area_m2: number;
  fill_area_m2: number;
  net_m3: number;
  net_sigma_m3: number;
  max_lowering_m: number;
  max_raising_m: number;
  changed_tiles: [number, number, number][];
}

export interface VerifyReport {
  ok: boolean;
  versions_checked: number;
  first_bad: number | null;
  problem: string;
  checks: string[];
}

/** GET /api/v1/head: the signed head of the store's history, the latest version's id and hash
 * with the site's Ed25519 signature of that hash (made at commit), for auditors to keep and
 * check later (`strata verify --head`). 404 while the store has no versions. */
export interface Head {
  format: string;
  site: string;
  version: number;
  hash: string;
  commit_time_s: number;
  signature_ed25519: string;
}

export interface TileJson {
  tilejson: string;
  tiles: string[];
  minzoom: number;
  maxzoom: number;
  bounds?: [number, number, number, number];
  center?: [number, number, number];
  version: string;
}

/** A failed call: the server's JSON error body {"error":{"status","code","message"}} or a network failure. */
export class ApiError extends Error {
  constructor(
    readonly status: number,
    readonly code: string,
    message: string,
    readonly url: string,
  ) {
    super(message);
    this.name = 'ApiError';
  }
  /** One line for people: "GET /api/v1/diff: 404 not found: version 9 does not exist". */
  describe(): string {
    const path = this.url.replace(/^[a-z]+:\/\/[^/]+/i, '');
    return this.status
      ? `GET ${path}: ${this.status} ${this.code}: ${this.message}`
      : `GET ${path}: ${this.message}`;
  }
}

const TOKEN_KEY = 'strata.token';

export function getToken(): string {
  try {
    return localStorage.getItem(TOKEN_KEY) ?? '';
  } catch {
    return '';
  }
}

export function setToken(token: string): void {
  try {
    if (token) localStorage.setItem(TOKEN_KEY, token);
    else localStorage.removeItem(TOKEN_KEY);
  } catch {
    /* storage may be disabled: the token lasts for this page only */
  }
}

export function authHeaders(): Record<string, string> {
  const t = getToken();
  return t ? { Authorization: `Bearer ${t}` } : {};
}

/** An absolute URL for a server path given relative to the page ("api/v1/site"). */
export function apiUrl(path: string): string {
  return new URL(path.replace(/^\//, ''), document.baseURI).href;
}

async function errorOf(res: Response, url: string): Promise<ApiError> {
  let code = res.statusText || 'error';
  let message = `HTTP ${res.status}`;
  try {
    const text = await res.text();
    try {
      const j = JSON.parse(text);
      if (j && j.error) {
        return new ApiError(j.error.status ?? res.status, j.error.code ?? code, j.error.message ?? message, url);
      }
    } catch {
      if (text) message = text.slice(0, 300);
    }
  } catch {
    /* no body */
  }
  return new ApiError(res.status, code, message, url);
}

async function get(path: string, signal?: AbortSignal): Promise<Response> {
  const url = apiUrl(path);
  let res: Response;
  try {
    res = await fetch(url, { headers: authHeaders(), signal });
  } catch (e) {
    if ((e as Error).name === 'AbortError') throw e;
    throw new ApiError(0, 'network', `the server did not answer (${(e as Error).message})`, url);
  }
  if (!res.ok) throw await errorOf(res, url);
  return res;
}

export async function getJson<T>(path: string, signal?: AbortSignal): Promise<T> {
  const res = await get(path, signal);
  return (await res.json()) as T;
}

/** A tile's bytes, or null for 204 (outside the site / no such tile). */
export async function getTile(path: string, signal?: AbortSignal): Promise<ArrayBuffer | null> {
  const res = await get(path, signal);
  if (res.status === 204) return null;
  const buf = await res.arrayBuffer();
  return buf.byteLength ? buf : null;
}

export const getHead = (signal?: AbortSignal) => getJson<Head>('api/v1/head', signal);

export const api = {
  site: () => getJson<Site>('api/v1/site'),
  versionsPage: (after: number, limit = 500) =>
    getJson<VersionsPage>(`api/v1/versions?after=${after}&limit=${limit}`),
  async allVersions(): Promise<VersionSummary[]> {
    const out: VersionSummary[] = [];
    let after = 0;
    for (let page = 0; page < 1000; page++) {
      const p = await api.versionsPage(after);
      out.push(...p.versions);
      if (p.next_after == null || !p.versions.length) break;
      after = p.next_after;
    }
    return out;
  },
  version: (id: number) => getJson<VersionDetail>(`api/v1/versions/${id}`),
  changes: (id: number) =>
    getJson<{ id: number; changed: Record<string, [number, number, number][]> }>(`api/v1/versions/${id}/changes`),
  diff: (from: number, to: number, signal?: AbortSignal) =>
    getJson<DiffStats>(`api/v1/diff?from=${from}&to=${to}`, signal),
  verify: () => getJson<VerifyReport>('api/v1/verify'),
  head: getHead,
  demTileJson: (version?: number) =>
    getJson<TileJson>(`tiles/dem.json?encoding=terrarium${version ? `&v=${version}` : ''}`),
};

export function errorText(e: unknown): string {
  if (e instanceof ApiError) return e.describe();
  if (e instanceof Error) return e.message;
  return String(e);
}
