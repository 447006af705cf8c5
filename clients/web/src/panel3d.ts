// The 3D view's panel (DOM only): the settings (Vertical ×, Detail, Heights, mesh tiles, Reset
// view), the depth legend, the readout of a tap, the vehicles' list and the stats line; and
// the message over the view (an empty store).

import { depthGradientCss, type HeightRange } from './dem';
import { el, errorBox, fmt1 } from './ui';

export interface PanelActions {
  exaggeration(v: number): void;
  lodFactor(v: number): void;
  heightSource(v: string): void;
  meshTiles(on: boolean): void;
  resetView(): void;
}

/** What the stats line shows. */
export interface StatsLine {
  version: number;
  /** zoom of each tile shown */
  shownZooms: number[];
  cached: number;
  /** tiles loading (0: not shown) and queued */
  loading: number;
  queued: number;
  meshes: number;
  failures: number;
  refreshes: number;
}

/** "v3 · shown 12 (z17×4 z18×8) · cached 20 · loading 2 · ...": the parts that are not 0. */
export function statsText(s: StatsLine): string {
  const zs = new Map<number, number>();
  for (const z of s.shownZooms) zs.set(z, (zs.get(z) ?? 0) + 1);
  const zText = [...zs.entries()].sort((a, b) => a[0] - b[0]).map(([z, n]) => `z${z}×${n}`).join(' ');
  return (
    `v${s.version} · shown ${s.shownZooms.length} (${zText || '–'}) · cached ${s.cached}` +
    (s.loading ? ` · loading ${s.loading + s.queued}` : '') +
    (s.meshes ? ` · mesh tiles ${s.meshes}` : '') +
    (s.failures ? ` · failed ${s.failures}` : '') +
    (s.refreshes ? ` · live refreshes ${s.refreshes}` : '')
  );
}

export class Panel3D {
  readonly root: HTMLElement;
  readonly message = el('div', { class: 'view-message', hidden: true });
  /** the vehicles' list (vehicle_layer.ts fills it) */
  readonly vehicles = el('div', { class: 'vehicles' });
  private stats = el('div', { class: 'stats', id: 'stats3d' });
  private legend = el('div', { class: 'legend' });
  private readout = el('div', { class: 'readout muted', text: 'tap the terrain for its depth' });

  constructor(meshTilesOn: boolean, on: PanelActions) {
    const select = (label: string, id: string, options: [string, string][], value: string, set: (v: string) => void) =>
      el(
        'label',
        {},
        label,
        el(
          'select',
          { id, onchange: (ev: Event) => set((ev.target as HTMLSelectElement).value) },
          options.map(([v, t]) => el('option', { value: v, selected: v === value }, t)),
        ),
      );
    const mesh = el('input', { type: 'checkbox', id: 'mesh3d', checked: meshTilesOn }) as HTMLInputElement;
    mesh.addEventListener('change', () => on.meshTiles(mesh.checked));
    this.root = el(
      'div',
      { class: 'panel' },
      el(
        'div',
        { class: 'controls' },
        select('Vertical ×', 'exag3d', [['1', '1'], ['2', '2'], ['3', '3'], ['5', '5']], '1', (v) => on.exaggeration(Number(v))),
        select('Detail', 'lod3d', [['1', 'low'], ['2', 'medium'], ['3.5', 'high']], '2', (v) => on.lodFactor(Number(v))),
        select('Heights', 'src3d', [['png', 'Terrarium PNG'], ['f32', 'float32 (observed only)']], 'png', (v) => on.heightSource(v)),
        el('label', { title: 'Draco GLB mesh tiles where the server has them (a 204 keeps the DEM tile)' }, mesh, 'mesh tiles'),
        el('button', { onclick: () => on.resetView() }, 'Reset view'),
      ),
      this.legend,
      this.readout,
      this.vehicles,
      this.stats,
    );
  }

  showMessage(text: string | null, isError = false): void {
    this.message.hidden = !text;
    this.message.replaceChildren();
    if (text) this.message.append(isError ? errorBox(text) : el('p', {}, text));
  }

  setLegend(r: HeightRange | null): void {
    this.legend.replaceChildren(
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

  setReadout(text: string): void {
    this.readout.textContent = text;
  }

  setStats(s: StatsLine): void {
    this.stats.textContent = statsText(s);
  }
}
