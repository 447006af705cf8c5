// Map view: the latest DEM in MapLibre (standard raster-dem + hillshade, colour relief),
// vehicle poses, the depth at a tapped point. Proves the tiles in a standard client.

import type { Site } from './api';
import { depthGradientCss, heightRange } from './dem';
import type { Live } from './live';
import { addPose, createSiteMap, heightAt, setMapVersion, type SiteMap } from './maps';
import { el, errorBox, fmt1, fmt2 } from './ui';

export class MapView {
  private site: Site | null = null;
  sm: SiteMap | null = null;
  private mapBox = el('div', { class: 'map-box', id: 'map2d' });
  private legend = el('div', { class: 'legend' });
  private readout = el('div', { class: 'readout muted', text: 'tap the map for the depth there' });
  private errorsEl = el('div', { class: 'errors' });
  private message = el('div', { class: 'view-message', hidden: true });
  private active = false;
  private version = 0;

  constructor(root: HTMLElement, live: Live) {
    root.append(
      this.mapBox,
      el('div', { class: 'panel' }, this.legend, this.readout, this.errorsEl),
      this.message,
    );
    live.on((m) => {
      if (!this.sm || !this.site) return;
      if (m.type === 'pose') addPose(this.sm, m);
      else if ((m.type === 'version' || m.type === 'resync') && this.site.bounds) {
        const v = m.type === 'version' ? m.id : m.version;
        if (v <= this.version) return;
        this.version = v;
        this.site = { ...this.site, latest_version: v };
        // New tiles at the new version: the TileJSON and tile URLs change with ?v=.
        setMapVersion(this.sm, this.site, v);
      }
    });
  }

  setSite(site: Site): void {
    this.site = site;
    this.version = site.latest_version;
    if (this.sm) {
      this.sm.map.remove();
      this.sm = null;
    }
    if (!site.bounds || !site.zooms || site.latest_version < 1) {
      this.message.hidden = false;
      this.message.replaceChildren(el('p', {}, 'No versions yet: this store is empty.'));
      return;
    }
    this.message.hidden = true;
    if (this.active) this.create();
  }

  private create(): void {
    const site = this.site!;
    // Pinned to the version: immutable tile URLs, refreshed on each new version.
    this.sm = createSiteMap(this.mapBox, site, this.version);
    this.sm.map.on('error', () => this.showErrors());
    this.sm.map.on('click', async (e) => {
      const h = await heightAt(site, e.lngLat.lng, e.lngLat.lat, this.version);
      this.readout.textContent =
        `lat ${e.lngLat.lat.toFixed(6)}, lon ${e.lngLat.lng.toFixed(6)} · ` +
        (Number.isNaN(h) ? 'not observed' : `height ${fmt2(h)} m above datum (depth ${fmt1(site.water_level_m - h)} m)`);
    });
    void heightRange(site, site.latest_version).then((r) => {
      this.legend.replaceChildren(
        el('div', { class: 'ramp', style: `background:${depthGradientCss()}` }),
        el(
          'div',
          { class: 'ramp-labels' },
          el('span', {}, r ? `${fmt1(r.min)} m` : ''),
          el('span', { class: 'muted' }, `height above datum, v${this.version}`),
          el('span', {}, r ? `${fmt1(r.max)} m` : ''),
        ),
      );
    }).catch(() => {});
  }

  private showErrors(): void {
    const errs = this.sm?.errors ?? [];
    this.errorsEl.replaceChildren(...errs.slice(-3).map((e) => errorBox(`map: ${e}`)));
  }

  show(): void {
    this.active = true;
    if (!this.sm && this.site?.bounds) this.create();
    this.sm?.map.resize();
  }

  hide(): void {
    this.active = false;
  }
}
