import { dirname, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { defineConfig } from "vite";

const here = dirname(fileURLToPath(import.meta.url));

// The server serves web/dist at /; `npm run dev` proxies the API to a local server.
export default defineConfig({
  // two pages: a rig's dashboard (index.html, also at /rigs/<rig>/) and the lab page (lab.html, a gateway's /)
  build: {
    outDir: "dist",
    emptyOutDir: true,
    chunkSizeWarningLimit: 1000,
    rollupOptions: { input: { main: resolve(here, "index.html"), lab: resolve(here, "lab.html") } },
  },
  server: { proxy: { "/api": { target: "http://127.0.0.1:8080", ws: true }, "/metrics": "http://127.0.0.1:8080" } },
});
