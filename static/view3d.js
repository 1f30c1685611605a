// The 3D view (viser, through the console's /view/ proxy: app/view_proxy.py) in a frame beside
// the charts. The token never goes into the frame's URL: a fetch of /view/ with the bearer
// header makes the proxy set its HttpOnly cookie (Path=/view), which the frame's page and its
// WebSocket then carry. Hiding the view unloads it (software WebGL costs a CPU core).

import { $ } from "./dom.js";

const SHOW_KEY = "centrifuge.show-view";

export class View3D {
  constructor(app, { onDocument }) {
    this.app = app;
    this.frame = $("#view");
    this.toggle = $("#view-toggle");
    this.onDocument = onDocument;
    this.toggle.checked = localStorage.getItem(SHOW_KEY) !== "no";
    this.toggle.addEventListener("change", () => {
      localStorage.setItem(SHOW_KEY, this.toggle.checked ? "yes" : "no");
      this.apply();
    });
    // Same origin: keys pressed while the view has the focus reach the page's handlers too.
    this.frame.addEventListener("load", () => {
      if (this.frame.contentWindow && this.frame.src.endsWith("/view/")) {
        this.onDocument(this.frame.contentWindow);
      }
    });
  }

  // The view shares this page's main thread (same origin): when the page draws slowly with the
  // view shown, say so next to the switch. `fps` null: the page keeps up.
  advise(fps) {
    const hint = $("#view-hint");
    const slow = fps !== null && this.toggle.checked;
    hint.hidden = !slow;
    if (slow) {
      hint.textContent = `This page draws at ${fps.toFixed(0)} frames/s; the 3D view shares its ` +
        "processor time: hide it if the charts lag.";
    }
  }

  async apply() {
    if (!this.toggle.checked) {
      this.frame.hidden = true;
      this.frame.removeAttribute("src");
      return;
    }
    try {
      const reply = await fetch("/view/", { headers: this.app.api.headers(), credentials: "same-origin" });
      if (!reply.ok) throw new Error(`HTTP ${reply.status}`);
    } catch (error) {
      this.frame.hidden = true;
      this.toggle.title = `The 3D view is not available: ${error.message}`;
      return;
    }
    this.frame.hidden = false;
    this.frame.src = "/view/";
  }
}
