// The experimenter's dashboard: polls the studio's JSON API with the experimenter token (kept in this tab only).
"use strict";
let token = sessionStorage.getItem("dyadToken") || "";
let studyId = null;
const $ = (id) => document.getElementById(id);

function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "onclick") node.addEventListener("click", v); else node.setAttribute(k, v);
  }
  for (const c of children) node.append(c instanceof Node ? c : document.createTextNode(c == null ? "" : String(c)));
  return node;
}

async function api(path, options) {
  const response = await fetch(path, Object.assign({ headers: { Authorization: "Bearer " + token } }, options || {}));
  if (!response.ok) {
    let detail = response.statusText;
    try { const d = await response.json(); detail = typeof d.detail === "string" ? d.detail : JSON.stringify(d.detail); } catch (e) {}
    throw new Error(response.status + ": " + detail);
  }
  return response;
}
const json = async (path, options) => (await api(path, options)).json();

async function download(path, name) {
  const blob = await (await api(path)).blob();
  const link = el("a", { href: URL.createObjectURL(blob), download: name });
  document.body.append(link); link.click(); link.remove();
}

function fail(e) { $("error").textContent = e.message || String(e); }
function ok() { $("error").textContent = ""; }

async function control(id, action) {
  try { await json("/api/sessions/" + id + "/" + action, { method: "POST" }); refreshLive(); } catch (e) { fail(e); }
}

async function refreshLive() {
  const sessions = await json("/api/sessions");
  const body = $("live").querySelector("tbody");
  body.replaceChildren(...sessions.slice().reverse().map((s) => {
    const st = s.status, study = st.study || {};
    const buttons = el("span", {},
      el("button", { class: "quiet", onclick: () => control(s.id, "start") }, "start"), " ",
      el("button", { class: "quiet", onclick: () => control(s.id, "pause") }, "pause"), " ",
      el("button", { class: "quiet", onclick: () => control(s.id, "resume") }, "resume"), " ",
      el("button", { class: "danger", onclick: () => control(s.id, "stop") }, "stop"));
    const watch = el("a", { href: "/s/" + s.id + "?token=" + encodeURIComponent(token), target: "_blank" }, s.id);
    const who = el("td", {}, (s.protocol || s.scenario) + " · " + (s.participant || "free play"), study.pilot ? " " : "",
      study.pilot ? el("span", { class: "pill pilot", title: "the experimenter's own session: left out of reports" }, "pilot") : "");
    return el("tr", {}, el("td", {}, watch), who,
      el("td", {}, el("span", { class: "pill " + st.state }, st.state)),
      el("td", {}, study.episodes ? study.episode + " / " + study.episodes + " " + study.phase : ""),
      el("td", {}, study.db_status || ""), el("td", {}, st.inputs ? st.inputs.applied + " applied" : ""), el("td", {}, buttons));
  }));
}

async function refreshStudies() {
  const studies = await json("/api/studies");
  const body = $("studies").querySelector("tbody");
  const fmt = (counts) => Object.entries(counts).map(([k, v]) => v + " " + k).join(", ") || "none";
  body.replaceChildren(...studies.map((s) => el("tr", {},
    el("td", {}, s.id), el("td", {}, s.name), el("td", {}, s.protocol + " v" + s.protocol_version),
    el("td", {}, fmt(s.participants) + (s.pilots ? " (+ " + s.pilots + " pilot)" : "")), el("td", {}, fmt(s.sessions)),
    el("td", {}, s.join_path ? el("a", { href: s.join_path, target: "_blank" }, location.origin + s.join_path) : "closed"),
    el("td", {}, el("button", { class: "quiet", onclick: () => selectStudy(s) }, "open")))));
  if (studyId === null && studies.length) selectStudy(studies[studies.length - 1]);
}

function selectStudy(s) {
  studyId = s.id;
  $("study").hidden = false;
  $("study-title").textContent = "Study " + s.id + ": " + s.name;
  refreshStudy().catch(fail);
}

const COLOURS = ["#2f6fde", "#d9480f", "#1f8a4c", "#9c36b5", "#e67700", "#0b7285", "#c2255c", "#5c940d"];

let chart = null, chartShape = "";

function drawCurves(curves) {
  // uPlot (web/static/uPlot.iife.min.js, MIT): x the episode index, one series per session, its points marked.
  const box = $("curve");
  const n = Math.max(1, ...curves.map((c) => c.episodes.length ? c.episodes[c.episodes.length - 1].index + 1 : 0));
  const xs = Array.from({ length: n }, (_, i) => i);
  const ys = curves.map((c) => {
    const row = new Array(n).fill(null);
    for (const e of c.episodes) row[e.index] = e.reward;
    return row;
  });
  const rewards = curves.flatMap((c) => c.episodes.map((e) => e.reward));
  const shape = curves.map((c) => c.session).join(",") + "|" + box.clientWidth;
  if (chart === null || shape !== chartShape) {  // new sessions or a new width: a new chart, else new data
    if (chart !== null) chart.destroy();
    chart = new uPlot({
      width: box.clientWidth || 560, height: 260, legend: { show: curves.length > 0 },
      scales: { x: { time: false, range: (u, a, b) => (a === b ? [a - 0.5, b + 0.5] : [a, b]) },
        y: { range: (u, a, b) => [Math.min(0, a ?? 0), Math.max(1, b ?? 1)] } },  // 0..1 at least, as rewards are
      axes: [{ label: "episode", incrs: [1, 2, 5, 10, 20, 50, 100] }, { label: "reward" }],
      series: [{ label: "episode" }, ...curves.map((c, k) => ({
        label: c.participant + " s" + c.session, stroke: COLOURS[k % COLOURS.length], width: 2, spanGaps: true,
        points: { show: true, size: 7, fill: COLOURS[k % COLOURS.length] },
      }))],
    }, [xs, ...ys], box);
    chartShape = shape;
  }
  chart.setData([xs, ...ys]);
  box.dataset.points = String(rewards.length);
  box.dataset.series = String(curves.length);
}

async function refreshStudy() {
  if (studyId === null) return;
  const id = studyId;
  const [curves, people, decisions] = await Promise.all([json("/api/studies/" + id + "/curves"),
    json("/api/studies/" + id + "/participants"), json("/api/studies/" + id + "/assignments")]);
  drawCurves(curves);
  refreshTelemetry(id).catch(fail);
  $("participants").querySelector("tbody").replaceChildren(...people.map((p) => el("tr", {},
    el("td", {}, p.code, p.pilot ? " " : "", p.pilot ? el("span", { class: "pill pilot",
      title: "the experimenter's own session: no slot, no completion code, left out of reports" }, "pilot") : ""),
    el("td", {}, (p.pilot ? "slot " + (p.pilot_slot != null ? p.pilot_slot : "?") : p.role) + " · " + (p.group || "-")),
    el("td", {}, el("span", { class: "pill " + p.status }, p.status),
      p.enrollment && p.enrollment !== p.status ? " (link: " + p.enrollment + ")" : ""),
    el("td", {}, p.consent_version ? "v" + p.consent_version : "—"), el("td", {}, p.prolific_pid || "—"),
    el("td", {}, ...p.sessions.map((s) => s.recording
      ? el("span", {}, el("button", { class: "quiet", onclick: () => download("/api/studies/" + id + "/sessions/" + s.id
        + "/recording", "session" + s.id + ".mcap").catch(fail) }, "s" + s.id + " " + s.status), " ",
        el("a", { href: "/review/" + s.id + "?reviewer=experimenter&token=" + encodeURIComponent(token),
          target: "_blank", class: "review" }, "review"))
      : el("span", { class: "pill" }, "s" + s.id + " " + s.status))),
    el("td", {}, el("button", { class: "danger", onclick: () => withdraw(id, p) }, "withdraw")))));
  $("assignments").replaceChildren(...decisions.slice(-8).reverse().map((d) => el("div", {},
    d.at.slice(11, 19) + " · " + d.kind + (d.slot != null ? " slot " + d.slot : "") + (d.reason ? " · " + d.reason : "")
    + (d.group ? " · group " + d.group : ""))));
}

// Data quality per participant (GET /api/studies/{id}/telemetry): a table after the participants', made here.
function telemetryTable() {
  let table = $("telemetry");
  if (table) return table;
  const head = ["code", "round trip p50 / p95", "frames / s", "inputs / min", "idle", "tab hidden", "reloads", "flags"];
  table = el("table", { id: "telemetry" }, el("thead", {}, el("tr", {}, ...head.map((h) => el("th", {}, h)))), el("tbody", {}));
  $("participants").after(el("h3", { id: "telemetry-title" }, "Data quality (telemetry of the participant's page)"),
    el("p", { class: "small", id: "telemetry-thresholds" }), table);
  return table;
}

async function refreshTelemetry(id) {
  const data = await json("/api/studies/" + id + "/telemetry");
  const t = data.thresholds, table = telemetryTable();
  const pct = (f) => Math.round(100 * f) + " %";
  $("telemetry-thresholds").textContent = "Flags: round trip p95 > " + t.rtt_p95_ms + " ms, tab hidden > " + pct(t.hidden_fraction)
    + ", idle > " + pct(t.idle_fraction) + " of the visible time, < " + t.min_fps + " frames / s, < " + t.min_inputs + " input (DYAD_TELEMETRY_*).";
  const ms = (v) => v == null ? "—" : v + " ms";
  table.querySelector("tbody").replaceChildren(...data.participants.map((p) => el("tr", { "data-code": p.code, class: p.flags.length ? "flagged" : "" },
    el("td", {}, p.code), el("td", {}, ms(p.rtt_p50_ms) + " / " + ms(p.rtt_p95_ms)),
    el("td", {}, p.frames_per_s == null ? "—" : p.frames_per_s), el("td", {}, p.inputs_per_min),
    el("td", {}, p.idle_s + " s"), el("td", { class: "hidden-time" }, p.hidden_s + " s (" + pct(p.hidden_fraction) + ")"),
    el("td", {}, p.reloads),
    el("td", { class: "flags" }, ...(p.flags.length ? p.flags.map((f) => el("span", { class: "pill flag" }, f)) : ["ok"])))));
}

async function withdraw(id, p) {
  if (!window.confirm("Withdraw " + p.code + "? Every row and file of theirs is deleted.")) return;
  try { await json("/api/studies/" + id + "/participants/" + p.id, { method: "DELETE" }); refreshStudy(); } catch (e) { fail(e); }
}

async function start() {
  try {
    const protocols = await json("/api/protocols");
    $("protocol").replaceChildren(...protocols.map((p) => el("option", { value: p.name }, p.name + " (" + p.participants + (p.participants === 1 ? " participant)" : " participants)"))));
    $("whoami").textContent = "Signed in as the experimenter.";
    $("login").hidden = true; $("board").hidden = false; ok();
    await Promise.all([refreshLive(), refreshStudies()]);
    window.setInterval(() => Promise.all([refreshLive(), refreshStudy()]).then(ok, fail), 2000);
    window.setInterval(() => refreshStudies().catch(fail), 10000);
  } catch (e) { fail(e); }
}

$("login").addEventListener("submit", (event) => {
  event.preventDefault();
  token = $("token").value.trim();
  sessionStorage.setItem("dyadToken", token);
  start();
});
$("open").addEventListener("submit", async (event) => {
  event.preventDefault();
  const body = { protocol: $("protocol").value, participant: Number($("participant").value), paced: $("paced").checked, start: true };
  try {
    await json("/api/sessions", { method: "POST", headers: { Authorization: "Bearer " + token, "Content-Type": "application/json" },
      body: JSON.stringify(body) });
    refreshLive();
  } catch (e) { fail(e); }
});
const pilotsQuery = () => $("report-pilots").checked ? "?include_pilots=true" : "";  // pilots: left out by default
$("report-html").addEventListener("click", () => {
  $("report-note").textContent = "Building the report…";
  download("/api/studies/" + studyId + "/report" + pilotsQuery(), "report.html").then(() => { $("report-note").textContent = ""; },
    (e) => { $("report-note").textContent = e.message; });
});
$("report-zip").addEventListener("click", () => {
  $("report-note").textContent = "Building the report…";
  download("/api/studies/" + studyId + "/report.zip" + pilotsQuery(), "study" + studyId + "_report.zip").then(
    () => { $("report-note").textContent = ""; }, (e) => { $("report-note").textContent = e.message; });
});
for (const button of document.querySelectorAll("button.export")) button.addEventListener("click", () => {
  const fmt = button.dataset.format;  // the study's finished sessions, as `dyad export --format` writes them
  $("export-note").textContent = "Exporting (" + fmt + ")…";
  download("/api/studies/" + studyId + "/export/" + fmt, "study" + studyId + "_" + fmt + ".zip").then(
    () => { $("export-note").textContent = ""; }, (e) => { $("export-note").textContent = e.message; });
});
if (token) start();
