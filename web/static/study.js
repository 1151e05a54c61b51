// The participant's pages: post a small JSON body to the studio, then go where it says.
async function studyPost(url, body) {
  const response = await fetch(url, {
    method: "POST", credentials: "same-origin",
    headers: { "Content-Type": "application/json" }, body: JSON.stringify(body || {}),
  });
  let data = {};
  try { data = await response.json(); } catch (e) { data = { detail: response.statusText }; }
  if (!response.ok) {
    const detail = typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail);
    throw new Error(detail || ("error " + response.status));
  }
  return data;
}

function showError(error) {
  const box = document.getElementById("error");
  if (box) box.textContent = error.message || String(error);
}

function withdrawButton(study) {
  const button = document.getElementById("withdraw");
  if (!button) return;
  button.addEventListener("click", async () => {
    if (!window.confirm("Withdraw from the study? Everything recorded about you will be deleted.")) return;
    try {
      const data = await studyPost("/study/" + study + "/withdraw", { confirm: true });
      window.location.assign(data.next);
    } catch (e) { showError(e); }
  });
}

// The participant's live session page (/s/{session}): report data quality to the studio
// (server/routes/telemetry.py). Pings every PING_MS and measures the round trip; every REPORT_MS, and
// at once when the tab is hidden or left, posts what it counted since its previous report: inputs
// (pointer presses, key presses, wheel turns at most 4 a second), idle time (visible, no pointer or key
// activity for IDLE_AFTER_MS or more), hidden time (document.visibilityState), round-trip samples.
// Each page load has a random id: the studio counts a load after a session's first as a reload.
function studyTelemetry(session) {
  const PING_MS = 2000, REPORT_MS = 5000, IDLE_AFTER_MS = 5000, TICK_MS = 500, MAX_RTT = 60;
  const token = new URLSearchParams(window.location.search).get("token") || "";
  const base = "/s/" + encodeURIComponent(session) + "/telemetry";
  const query = "?token=" + encodeURIComponent(token);
  const bytes = new Uint8Array(16);
  crypto.getRandomValues(bytes);
  const load = Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
  const now = () => performance.now();
  let seq = 0, inputs = 0, idleMs = 0, hiddenMs = 0, rtt = [], lastWheel = -1e9;
  let lastActive = now(), lastReport = now(), lastTick = now();
  let hiddenSince = document.visibilityState === "hidden" ? now() : null;
  const state = { load: load, sent: 0, failed: 0 };  // for the browser tests
  window.dyadTelemetry = state;

  const active = () => { lastActive = now(); };
  const input = () => { inputs += 1; active(); };
  window.addEventListener("pointerdown", input, true);
  window.addEventListener("keydown", input, true);
  window.addEventListener("pointermove", active, true);
  window.addEventListener("wheel", () => { const t = now(); active(); if (t - lastWheel >= 250) { lastWheel = t; inputs += 1; } }, true);

  function tick() {  // idle time: visible and nothing done for IDLE_AFTER_MS
    const t = now(), dt = t - lastTick;
    lastTick = t;
    if (hiddenSince === null) idleMs += Math.max(0, Math.min(dt, t - (lastActive + IDLE_AFTER_MS)));
  }

  function report(leaving) {
    tick();
    const t = now();
    if (hiddenSince !== null) { hiddenMs += t - hiddenSince; hiddenSince = t; }
    const body = {
      load: load, seq: seq, interval_ms: Math.round(t - lastReport), inputs: inputs,
      idle_ms: Math.round(idleMs), hidden_ms: Math.round(hiddenMs), rtt_ms: rtt.slice(-MAX_RTT),
      hidden: document.visibilityState === "hidden",
    };
    seq += 1; inputs = 0; idleMs = 0; hiddenMs = 0; rtt = []; lastReport = t;
    return fetch(base + query, {
      method: "POST", credentials: "same-origin", keepalive: !!leaving,
      headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    }).then((r) => { if (r.ok) state.sent += 1; else state.failed += 1; }, () => { state.failed += 1; });
  }

  async function ping() {
    if (document.visibilityState === "hidden") return;  // a hidden tab's timers are throttled: no fair sample
    const t0 = now();
    try {
      const r = await fetch(base + "/ping" + query, { cache: "no-store", credentials: "same-origin" });
      if (r.ok) rtt.push(Math.round((now() - t0) * 10) / 10);
    } catch (e) { /* the next ping tries again */ }
  }

  document.addEventListener("visibilitychange", () => {
    const t = now();
    if (document.visibilityState === "hidden") { tick(); hiddenSince = t; report(true); }
    else { if (hiddenSince !== null) hiddenMs += t - hiddenSince; hiddenSince = null; lastTick = t; active(); report(false); }
  });
  window.addEventListener("pagehide", () => report(true));
  setInterval(tick, TICK_MS);
  setInterval(ping, PING_MS);
  setInterval(() => report(false), REPORT_MS);
  ping();
  return state;
}
