// The sessions page: the live sessions, and a new-session form built from the API's schema
// with the article's presets.

import { api, pageUrl } from "./api.js";
import { h, $, replace } from "./dom.js";
import { fixed } from "./format.js";
import { SchemaForm } from "./schemaform.js";
import { PRESETS } from "./presets.js";

const list = $("#session-list");
const listStatus = $("#list-status");
const createStatus = $("#create-status");
const json = $("#body-json");
let form = null;

async function refresh() {
  try {
    const { sessions, max_sessions: max } = await api.listSessions();
    if (!sessions.length) {
      replace(list, h("tr", {}, h("td", { colspan: 5, class: "muted" }, "No sessions yet: create one.")));
    } else {
      replace(list, ...sessions.map(row));
    }
    listStatus.textContent = `${sessions.length} of at most ${max} sessions`;
    listStatus.className = "status muted";
  } catch (e) {
    listStatus.textContent = `Could not list the sessions: ${e.message}`;
    listStatus.className = "status error";
  }
}

function row(s) {
  const label = s.name || s.id.slice(0, 8);
  const st = s.state;
  const del = h("button", { type: "button", class: "small danger", "aria-label": `delete ${label}` }, "delete");
  del.addEventListener("click", async () => {
    if (del.dataset.armed !== "1") {
      del.dataset.armed = "1";
      del.textContent = "confirm delete";
      setTimeout(() => {
        del.dataset.armed = "";
        del.textContent = "delete";
      }, 4000);
      return;
    }
    try {
      await api.deleteSession(s.id);
    } catch (e) {
      listStatus.textContent = `Could not delete: ${e.message}`;
      listStatus.className = "status error";
    }
    refresh();
  });
  return h(
    "tr",
    { "data-session-id": s.id },
    h("td", {}, h("a", { href: pageUrl(`sessions/${s.id}`) }, label)),
    h("td", {}, s.controller.type),
    h("td", { class: "num" }, fixed(st.t, 2)),
    h("td", {}, st.running ? `yes (×${st.rate})` : "no"),
    h("td", {}, del),
  );
}

function showJson() {
  if (form) json.value = JSON.stringify(form.get(), null, 2);
}

async function setupForm() {
  const doc = await api.openapi();
  const sf = new SchemaForm(doc);
  form = sf.field({ $ref: "#/components/schemas/CreateSession" }, "session", { required: true });
  // The legacy `input` field duplicates `controller`; leave it out of the form.
  const host = $("#schema-form");
  replace(host, form.el);
  for (const fs of host.querySelectorAll('[data-path$="input?"]')) fs.closest(".sf-optional").hidden = true;
  form.el.addEventListener("input", showJson);
  form.el.addEventListener("change", showJson);
  usePreset(PRESETS[0], false);
}

function usePreset(p, announce = true) {
  form.set(p.body);
  showJson();
  if (announce) $("#preset-about").textContent = `${p.title}: ${p.about}`;
}

function setupPresets() {
  const host = $("#presets");
  for (const p of PRESETS) {
    host.append(
      h(
        "button",
        {
          type: "button",
          "data-testid": `preset-${p.key}`,
          title: p.about,
          onclick: () => usePreset(p),
        },
        p.title,
      ),
    );
  }
}

async function create(ev) {
  ev.preventDefault();
  const body = form.get();
  createStatus.className = "status";
  createStatus.textContent = "Creating…";
  try {
    const s = await api.createSession(body);
    if ($("#run-after").checked) await api.run(s.id, { rate: 1 });
    const link = h("a", { href: pageUrl(`sessions/${s.id}`), "data-testid": "created-link" }, s.name || s.id);
    replace(createStatus, "Created ", link, s.warnings.length ? ` (warnings: ${s.warnings.join("; ")})` : "");
    createStatus.className = "status ok";
    createStatus.dataset.sessionId = s.id;
    await refresh();
    if ($("#open-after").checked) location.href = link.href;
  } catch (e) {
    createStatus.className = "status error";
    createStatus.textContent = `Not created: ${e.message}`;
  }
}

$("#load-json").addEventListener("click", () => {
  try {
    form.set(JSON.parse(json.value));
    createStatus.textContent = "";
  } catch (e) {
    createStatus.className = "status error";
    createStatus.textContent = `That is not JSON: ${e.message}`;
  }
});
$("#new-session").addEventListener("submit", create);

setupPresets();
setupForm().catch((e) => {
  replace($("#schema-form"), h("p", { class: "status error" }, `Could not load the API schema: ${e.message}`));
});
refresh();
setInterval(() => {
  if (document.visibilityState === "visible") refresh();
}, 2000);
