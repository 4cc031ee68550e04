// The camera view: the newest frame with the detected markers, polled a few
// times a second as a JPEG and shown from a blob: URL (the page's CSP
// allows images from this server and blob: only).

import { api } from "../api";
import { byId } from "../dom";
import type { Reply } from "../types";

/** Milliseconds between frames, and before asking again after a refusal or a failure. */
const PERIOD_MS = 250;
const RETRY_MS = 1000;
const OFFLINE_MS = 2000;

export class CameraView {
  private readonly img = byId<HTMLImageElement>("camera-img");
  private readonly note = byId("camera-note");

  start(): void {
    void this.poll();
  }

  private async poll(): Promise<void> {
    let r: Response;
    try {
      r = await fetch(api("camera.jpg"));
    } catch {
      setTimeout(() => this.poll(), OFFLINE_MS);
      return;
    }
    if (r.ok) {
      const url = URL.createObjectURL(await r.blob());
      const old = this.img.src;
      this.img.src = url;
      this.img.hidden = false;
      this.note.textContent = "";
      if (old.startsWith("blob:")) URL.revokeObjectURL(old);
      setTimeout(() => this.poll(), PERIOD_MS);
      return;
    }
    const body = (await r.json().catch(() => ({}))) as Partial<Reply>;
    this.img.hidden = true;
    this.note.textContent = body.message ?? `camera: ${r.status}`;
    // no camera configured: stop asking
    if (body.code !== "camera.none") setTimeout(() => this.poll(), RETRY_MS);
  }
}
