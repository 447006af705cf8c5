// Live updates of the 3D view over the WS (live.ts): a `version` message re-fetches, of the
// tiles it lists, only those that are loaded (the others load at the new version when they are
// needed); `resync` (the server dropped messages) fetches each missed version's `/changes`, or
// reloads everything when more than MAX_CATCH_UP were missed; a reconnect asks the site for
// its latest version and does the same. `pose` messages go to the vehicle layer.

import { api, errorText } from './api';
import type { Live, LiveMessage, PoseMessage, TileTriple } from './live';

/** More missed versions than this: reload every tile rather than fetch each version's changes. */
export const MAX_CATCH_UP = 50;

/** The DEM and mesh tiles of a version's `changed` (either changes the DEM tile's refresh). */
export const changedTiles = (changed: Record<string, TileTriple[]>): TileTriple[] => [...(changed.dem ?? []), ...(changed.mesh ?? [])];

/** The keys ("z/x/y") of tiles, each once, in their first order. */
export function uniqueTileKeys(tiles: TileTriple[]): string[] {
  const seen = new Set<string>();
  for (const [z, x, y] of tiles) seen.add(`${z}/${x}/${y}`);
  return [...seen];
}

/** What to do on learning of version latest at version current. */
export function catchUpPlan(current: number, latest: number): 'nothing' | 'changes' | 'reload' {
  if (latest <= current) return 'nothing';
  return latest - current > MAX_CATCH_UP ? 'reload' : 'changes';
}

/** What the live updates act on (the view answers). */
export interface LiveHost {
  hasSite(): boolean;
  /** whether the site has versions (bounds) */
  hasBounds(): boolean;
  version(): number;
  setVersion(v: number): void;
  /** re-fetches the tile when it is loaded (true), or again once it has loaded */
  refreshTile(key: string): boolean;
  reloadAll(): void;
  loadRange(): void;
  requestUpdate(): void;
  onPose(m: PoseMessage): void;
}

export class LiveUpdates {
  /** the keys of the tiles re-fetched for new versions, in order (the panel, tests) */
  readonly refreshed: string[] = [];

  constructor(
    live: Live,
    private readonly host: LiveHost,
  ) {
    live.on((m) => this.onMessage(m));
    live.onStatus((s, reopened) => {
      if (s === 'live' && reopened) void this.catchUp();
    });
  }

  private onMessage(m: LiveMessage): void {
    if (!this.host.hasSite()) return;
    if (m.type === 'version') {
      if (!this.host.hasBounds()) return; // main.ts refetches the site on the first version
      this.applyChanges(m.id, changedTiles(m.changed));
    } else if (m.type === 'resync') {
      void this.resync(m.version);
    } else if (m.type === 'pose') {
      this.host.onPose(m);
    }
  }

  /** Re-fetches, of the listed tiles, those that are loaded; the rest load at the new version when needed. */
  private applyChanges(version: number, changed: TileTriple[]): void {
    const h = this.host;
    if (version > h.version()) h.setVersion(version);
    for (const key of uniqueTileKeys(changed)) if (h.refreshTile(key)) this.refreshed.push(key);
    h.loadRange();
    h.requestUpdate();
  }

  /** After missed messages: the changes of each missed version, or everything when too many. */
  private async resync(latest: number): Promise<void> {
    const h = this.host;
    const plan = catchUpPlan(h.version(), latest);
    if (plan === 'nothing') return;
    if (plan === 'reload') {
      h.setVersion(latest);
      h.reloadAll();
      h.loadRange();
      return;
    }
    const from = h.version();
    try {
      const lists = await Promise.all(Array.from({ length: latest - from }, (_, i) => api.changes(from + 1 + i)));
      const all: TileTriple[] = [];
      for (const l of lists) all.push(...changedTiles(l.changed));
      this.applyChanges(latest, all);
    } catch (e) {
      console.warn(`3D: resync: ${errorText(e)}`);
      h.setVersion(latest);
      h.reloadAll();
    }
  }

  private async catchUp(): Promise<void> {
    try {
      const s = await api.site();
      if (s.latest_version > this.host.version() && this.host.hasBounds()) await this.resync(s.latest_version);
    } catch {
      /* the next reconnect tries again */
    }
  }
}
