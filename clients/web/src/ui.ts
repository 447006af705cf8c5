// Small DOM and formatting helpers.

type Attrs = Record<string, string | number | boolean | undefined | ((ev: Event) => void)>;
type Child = Node | string | null | undefined | false;

export function el<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs: Attrs = {},
  ...kids: (Child | Child[])[]
): HTMLElementTagNameMap[K] {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === false) continue;
    if (typeof v === 'function') e.addEventListener(k.replace(/^on/, ''), v);
    else if (k === 'class') e.className = String(v);
    else if (k === 'text') e.textContent = String(v);
    else if (v === true) e.setAttribute(k, '');
    else e.setAttribute(k, String(v));
  }
  for (const c of kids.flat()) {
    if (c === null || c === undefined || c === false) continue;
    e.append(typeof c === 'string' ? document.createTextNode(c) : c);
  }
  return e;
}

const nf1 = new Intl.NumberFormat('en-US', { minimumFractionDigits: 1, maximumFractionDigits: 1 });
const nf2 = new Intl.NumberFormat('en-US', { minimumFractionDigits: 2, maximumFractionDigits: 2 });
const nf0 = new Intl.NumberFormat('en-US', { maximumFractionDigits: 0 });

/** Volumes and areas: one decimal, thousands separated ("1,234.5"). */
export const fmt1 = (v: number) => (Number.isFinite(v) ? nf1.format(v) : '–');
export const fmt2 = (v: number) => (Number.isFinite(v) ? nf2.format(v) : '–');
const nfc = new Intl.NumberFormat('en-US', { notation: 'compact', maximumFractionDigits: 1 });
/** Counts in little room: "760.2K". */
export const fmtCompact = (v: number) => (Number.isFinite(v) ? nfc.format(v) : '–');
export const fmtInt = (v: number) => (Number.isFinite(v) ? nf0.format(v) : '–');

/** UTC time of epoch seconds, "2026-12-14 05:36:12Z". */
export function fmtTime(s: number): string {
  if (!Number.isFinite(s) || s <= 0) return '–';
  return new Date(s * 1000).toISOString().replace('T', ' ').replace(/\.\d+Z$/, 'Z');
}

export function fmtDuration(s: number): string {
  if (!Number.isFinite(s) || s < 0) return '–';
  if (s < 120) return `${s.toFixed(0)} s`;
  if (s < 7200) return `${(s / 60).toFixed(1)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

export const shortHash = (h: string) => (h ? h.slice(0, 10) : '–');

/** A plain error box: the server's status, code and message as it sent them. */
export function errorBox(text: string): HTMLElement {
  return el('div', { class: 'error', role: 'alert' }, text);
}
