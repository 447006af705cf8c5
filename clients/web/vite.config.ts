import { defineConfig } from 'vite';

// The Draco decoder (mesh tiles are Draco GLB) needs no copy step and no CDN: three's
// DRACOLoader names its decoder files with new URL('../libs/draco/...', import.meta.url),
// so vite copies them from the three package into dist/assets/ and the app loads them
// from the same server.

// `npm run dev` proxies the API to a running `strata serve` (STRATA_URL, default :8080).
const target = process.env.STRATA_URL ?? 'http://127.0.0.1:8080';

export default defineConfig({
  base: './', // relative asset URLs: the app works under any path prefix of the server
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    target: 'es2020',
    chunkSizeWarningLimit: 2000, // three + maplibre; served from the local server
    assetsInlineLimit: 0, // keep the Draco decoder as files (wasm must not become a data: URL)
  },
  server: {
    proxy: {
      '/api': target,
      '/tiles': target,
      '/healthz': target,
      '/ws': { target: target.replace(/^http/, 'ws'), ws: true },
    },
  },
});
