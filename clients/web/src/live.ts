// WS /ws, subprotocol "strata.v1" (README "WebSocket"): committed versions with their changed
// tiles, resync after an overflow, live vehicle poses. Reconnects with backoff.

import { getToken } from './api';

export type TileTriple = [number, number, number];

export interface VersionMessage {
  type: 'version';
  id: number;
  changed: Record<string, TileTriple[]>;
}
export interface ResyncMessage {
  type: 'resync';
  version: number;
}
export interface PoseMessage {
  type: 'pose';
  vehicle: string;
  t: number;
  lon: number | null;
  lat: number | null;
  h: number | null;
  enu: [number | null, number | null, number | null];
  q: [number | null, number | null, number | null, number | null];
}
export type LiveMessage = VersionMessage | ResyncMessage | PoseMessage;

export type LiveStatus = 'connecting' | 'live' | 'offline';

type Handler = (m: LiveMessage) => void;

export class Live {
  status: LiveStatus = 'offline';
  /** how many times the socket opened (a reopen means messages may have been missed) */
  opens = 0;
  /** ids of the last `version` messages the server sent, oldest first (at most 100; tests, diagnostics) */
  readonly versionIds: number[] = [];
  private ws: WebSocket | null = null;
  private handlers = new Set<Handler>();
  private statusHandlers = new Set<(s: LiveStatus, reopened: boolean) => void>();
  private backoffMs = 1000;
  private pingTimer = 0;
  private retryTimer = 0;
  private stopped = false;

  constructor(private readonly layers: string[] = ['dem', 'mesh']) {}

  on(h: Handler): () => void {
    this.handlers.add(h);
    return () => this.handlers.delete(h);
  }

  onStatus(h: (s: LiveStatus, reopened: boolean) => void): void {
    this.statusHandlers.add(h);
  }

  /** Delivers a message as if the server had sent it (tests, demos). */
  inject(m: LiveMessage): void {
    this.dispatch(m);
  }

  connect(): void {
    this.stopped = false;
    const url = new URL('ws', document.baseURI);
    url.protocol = url.protocol === 'https:' ? 'wss:' : 'ws:';
    const protocols = ['strata.v1'];
    const token = getToken();
    // Browsers cannot set headers on a WebSocket: the token travels as a subprotocol.
    if (token) protocols.push(`bearer.${token}`);
    this.setStatus('connecting', false);
    let ws: WebSocket;
    try {
      ws = new WebSocket(url.href, protocols);
    } catch {
      this.scheduleRetry();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.backoffMs = 1000;
      this.opens++;
      ws.send(JSON.stringify({ type: 'subscribe', layers: this.layers }));
      // The server drops idle sockets: a ping now and then keeps this one.
      this.pingTimer = window.setInterval(() => {
        if (ws.readyState === WebSocket.OPEN) ws.send('{"type":"ping"}');
      }, 60_000);
      this.setStatus('live', this.opens > 1);
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data !== 'string') return;
      let m: unknown;
      try {
        m = JSON.parse(ev.data);
      } catch {
        return;
      }
      if (!m || typeof m !== 'object' || !('type' in m)) return;
      const msg = m as LiveMessage;
      if (msg.type === 'version') {
        this.versionIds.push(msg.id);
        if (this.versionIds.length > 100) this.versionIds.shift();
      }
      this.dispatch(msg);
    };
    ws.onclose = () => {
      window.clearInterval(this.pingTimer);
      if (this.ws === ws) this.ws = null;
      this.setStatus('offline', false);
      if (!this.stopped) this.scheduleRetry();
    };
    ws.onerror = () => {
      /* onclose follows */
    };
  }

  close(): void {
    this.stopped = true;
    window.clearTimeout(this.retryTimer);
    this.ws?.close();
  }

  private scheduleRetry(): void {
    window.clearTimeout(this.retryTimer);
    this.retryTimer = window.setTimeout(() => this.connect(), this.backoffMs);
    this.backoffMs = Math.min(30_000, this.backoffMs * 2);
  }

  private setStatus(s: LiveStatus, reopened: boolean): void {
    this.status = s;
    for (const h of this.statusHandlers) h(s, reopened);
  }

  private dispatch(m: LiveMessage): void {
    for (const h of this.handlers) {
      try {
        h(m);
      } catch (e) {
        console.warn('live message handler failed', e);
      }
    }
  }
}
