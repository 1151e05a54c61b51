// The dashboard's questionnaire answers (GET /api/studies/{id}/answers): one row per participant and block,
// with the ready blocks' scores (Godspeed per sub-scale, NASA-TLX's raw TLX). Uses dashboard.js's globals.
"use strict";
function answerText(entry) {
  const scores = Object.entries(entry.scores || {});
  if (scores.length) return scores.map(([k, v]) => k + " " + (Math.round(v * 100) / 100)).join(" · ");
  return Object.entries(entry.answers).map(([k, v]) => k + ": " + (Array.isArray(v) ? v.join("; ") : v)).join(" · ");
}
async function refreshAnswers() {
  if (studyId === null) return;
  const answers = await json("/api/studies/" + studyId + "/answers");
  $("answers-none").hidden = answers.length > 0;
  $("answers").hidden = answers.length === 0;  // no empty table for a study that asks nothing
  $("answers").querySelector("tbody").replaceChildren(...answers.map((a) => el("tr",
    { "data-code": a.participant, "data-questionnaire": a.questionnaire },
    el("td", {}, a.participant), el("td", {}, a.questionnaire + (a.block ? " (" + a.block + ")" : "")),
    el("td", {}, el("span", { class: "pill " + (a.complete ? "completed" : "consented") }, a.complete ? "submitted" : "draft")),
    el("td", {}, Object.keys(a.answers).length), el("td", { class: "small" }, answerText(a)),
    el("td", { class: "small" }, a.answered_at.slice(0, 19).replace("T", " ")))));
}
window.setInterval(() => { if (token && studyId !== null) refreshAnswers().catch(fail); }, 2000);
