import { defineConfig } from "vite";

// The server serves web/dist at /; `npm run dev` proxies the API to a local server.
export default defineConfig({
  build: { outDir: "dist", emptyOutDir: true, chunkSizeWarningLimit: 1000 },
  server: { proxy: { "/api": { target: "http://127.0.0.1:8080", ws: true }, "/metrics": "http://127.0.0.1:8080" } },
});
