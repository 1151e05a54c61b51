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

function drawCurves(curves) {
  const svg = $("curve"), W = 560, H = 260, L = 44, R = 70, T = 14, B = 30;
  const points = curves.flatMap((c) => c.episodes.map((e) => e.reward));
  const n = Math.max(1, ...curves.map((c) => c.episodes.length ? c.episodes[c.episodes.length - 1].index + 1 : 0));
  let lo = Math.min(0, ...points), hi = Math.max(1, ...points);
  if (hi - lo < 1e-9) hi = lo + 1;
  const x = (i) => L + (W - L - R) * (n === 1 ? 0.5 : i / (n - 1));
  const y = (v) => T + (H - T - B) * (1 - (v - lo) / (hi - lo));
  const ns = "http://www.w3.org/2000/svg";
  const node = (tag, attrs, text) => {
    const e = document.createElementNS(ns, tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text != null) e.textContent = text;
    return e;
  };
  const parts = [node("line", { x1: L, y1: y(lo), x2: W - R, y2: y(lo), stroke: "#99a" }),
    node("line", { x1: L, y1: T, x2: L, y2: H - B, stroke: "#99a" }),
    node("text", { x: L - 6, y: y(hi) + 4, "text-anchor": "end", "font-size": 11 }, hi.toFixed(2)),
    node("text", { x: L - 6, y: y(lo) + 4, "text-anchor": "end", "font-size": 11 }, lo.toFixed(2)),
    node("text", { x: (W + L) / 2, y: H - 8, "text-anchor": "middle", "font-size": 11 }, "episode (of " + n + ")")];
  curves.forEach((c, k) => {
    const colour = COLOURS[k % COLOURS.length];
    const pts = c.episodes.map((e) => x(e.index) + "," + y(e.reward)).join(" ");
    if (c.episodes.length > 1) parts.push(node("polyline", { points: pts, fill: "none", stroke: colour, "stroke-width": 2 }));
    c.episodes.forEach((e) => parts.push(node("circle", { cx: x(e.index), cy: y(e.reward), r: 3.5, fill: colour },
      null)));
    if (c.episodes.length) {
      const last = c.episodes[c.episodes.length - 1];
      parts.push(node("text", { x: x(last.index) + 6, y: y(last.reward) - 6, "font-size": 11, fill: colour },
        c.participant + " s" + c.session));
    }
  });
  svg.replaceChildren(...parts);
  svg.dataset.points = String(points.length);
}

async function refreshStudy() {
  if (studyId === null) return;
  const id = studyId;
  const [curves, people, decisions] = await Promise.all([json("/api/studies/" + id + "/curves"),
    json("/api/studies/" + id + "/participants"), json("/api/studies/" + id + "/assignments")]);
  drawCurves(curves);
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
if (token) start();
