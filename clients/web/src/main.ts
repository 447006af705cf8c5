// Strata web client: three tabs (3D, Map, Audit) over one server, same origin.

import './style.css';

import { api, errorText, getToken, setToken, type Site } from './api';
import { AuditView } from './audit';
import { Live } from './live';
import { MapView } from './mapview';
import { View3D } from './view3d';

type Tab = '3d' | 'map' | 'audit';
const TABS: Tab[] = ['3d', 'map', 'audit'];

const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;

const live = new Live(['dem', 'mesh']);
const views = {
  '3d': new View3D($('view-3d'), live),
  map: new MapView($('view-map'), live),
  audit: new AuditView($('view-audit'), live),
};
let site: Site | null = null;
let current: Tab | null = null;

function banner(text: string | null, retry?: () => void): void {
  const b = $('banner');
  b.hidden = !text;
  b.replaceChildren();
  if (!text) return;
  b.append(text);
  if (retry) {
    const btn = document.createElement('button');
    btn.textContent = 'retry';
    btn.className = 'link';
    btn.onclick = retry;
    b.append(' ', btn);
  }
}

function showSite(s: Site): void {
  site = s;
  $('site-name').textContent = s.name;
  $('site-version').textContent = s.latest_version ? `v${s.latest_version}` : 'no versions yet';
  for (const v of Object.values(views)) v.setSite(s);
  if (current) views[current].show();
}

async function loadSite(): Promise<void> {
  try {
    const s = await api.site();
    banner(null);
    showSite(s);
  } catch (e) {
    banner(`Cannot load the site: ${errorText(e)}`, () => void loadSite());
  }
}

function selectTab(tab: Tab): void {
  if (current === tab) return;
  if (current) views[current].hide();
  current = tab;
  for (const t of TABS) {
    const on = t === tab;
    $(`view-${t}`).hidden = !on;
    $(`tab-${t}`).setAttribute('aria-selected', String(on));
  }
  views[tab].show();
}

function tabFromHash(): Tab {
  const h = location.hash.replace('#', '') as Tab;
  return TABS.includes(h) ? h : '3d';
}

for (const t of TABS) $(`tab-${t}`).addEventListener('click', () => (location.hash = t));
window.addEventListener('hashchange', () => selectTab(tabFromHash()));

live.onStatus((s) => {
  const e = $('live');
  e.textContent = s;
  e.className = `live ${s}`;
});
live.on((m) => {
  if (m.type !== 'version' && m.type !== 'resync') return;
  const id = m.type === 'version' ? m.id : m.version;
  if (!site) return;
  if (!site.bounds) {
    void loadSite(); // the first version of an empty store: the site has bounds now
    return;
  }
  if (id > site.latest_version) {
    site = { ...site, latest_version: id };
    $('site-version').textContent = `v${id}`;
  }
});

$('token-btn').addEventListener('click', () => {
  const t = window.prompt('Access token for this server (empty: none). Kept in this browser only.', getToken());
  if (t === null) return;
  setToken(t.trim());
  location.reload();
});

selectTab(tabFromHash());
void loadSite();
live.connect();

// For tests and the console.
(window as unknown as { strata: unknown }).strata = {
  views,
  live,
  get site() {
    return site;
  },
  selectTab,
};
