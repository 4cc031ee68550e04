// Who this page is and who holds control: logging in with a token (kept for
// the tab only), read-only mode without an operator token, the lease
// holder, and taking the control lease.

import { api, command, getJson, setToken, token } from "../api";
import type { App } from "../app";
import { byId, setText } from "../dom";
import { showReply } from "../replies";
import type { SessionInfo, StateMsg } from "../types";

export class SessionView {
  constructor(private app: App) {
    byId("login").addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const input = byId<HTMLInputElement>("token");
      const t = input.value.trim();
      setToken(t || null);
      input.value = "";
      await this.load();
    });
    byId("logout-btn").addEventListener("click", async () => {
      setToken(null);
      await this.load();
    });
    byId("take").addEventListener("click", async () => {
      // an admin takes control over; so may anyone on a rig without tokens
      const mayTake = app.session?.role === "admin" || app.session?.tokens_required === false;
      showReply("run", await command("lease", JSON.stringify({ schema: 1, action: mayTake ? "take" : "acquire" })));
    });
    app.onSession((s) => this.show(s));
    app.onState((s) => this.lease(s));
  }

  /** Asks the server who this page is. */
  async load(): Promise<void> {
    this.app.setSession(await getJson<SessionInfo>(api("session")));
  }

  private show(s: SessionInfo): void {
    const writable = s.can_write;
    document.body.classList.toggle("readonly", !writable);
    document
      .querySelectorAll<HTMLInputElement | HTMLButtonElement | HTMLSelectElement>(".writes input, .writes button, .writes select, #estop")
      .forEach((e) => (e.disabled = !writable));
    const who = s.role ? `${s.description} (${s.role})` : s.refusal === "auth.bad_token" ? "token refused" : "viewer";
    setText("role", writable ? `operating as ${who}` : `read-only: ${who}`);
    const loggedIn = !!token();
    byId("logout-btn").hidden = !loggedIn;
    byId("token").hidden = loggedIn;
    byId("login-btn").hidden = loggedIn;
  }

  private lease(s: StateMsg): void {
    const l = s.lease;
    setText("lease", l ? `control: ${l.description} (${l.role}, ${Math.round(l.expires_in_s)} s)` : "control: free");
  }
}
