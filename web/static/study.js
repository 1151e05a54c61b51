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
