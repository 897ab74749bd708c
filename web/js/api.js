// Every request the viewer makes goes through this module: the REST calls, the websocket
// stream URL and the OpenAPI document. When the service requires credentials, they are added
// here (see `credentials` below) and nowhere else.
//
// URLs are relative to the service root that the page names in <meta name="gimbald-root">, so
// the viewer also works behind a reverse proxy that serves gimbald under a path prefix.

const rootMeta = document.querySelector('meta[name="gimbald-root"]');
const root = new URL(rootMeta ? rootMeta.content : "/", location.href);
// This build's assets, among them a compressed, cached copy of the OpenAPI document.
const staticMeta = document.querySelector('meta[name="gimbald-static"]');
const assets = staticMeta ? new URL(staticMeta.content.replace(/\/?$/, "/"), location.href) : null;

/**
 * Credentials for the service, applied to every request: the bearer token, if the service asks
 * for one (the default), and for streams a single-use ticket fetched with it before each
 * connection (browsers cannot set headers on a websocket).
 */
const credentials = {
  /** Extra headers of every REST request (e.g. {authorization: "Bearer ..."}). */
  headers: {},
  /** Extra query parameters of the stream URL (browsers cannot set websocket headers). */
  streamQuery: {},
};

/** Set the credentials (used by a sign-in flow once the service has one). */
export function setCredentials({ headers = {}, streamQuery = {} } = {}) {
  credentials.headers = { ...headers };
  credentials.streamQuery = { ...streamQuery };
}

const TOKEN_KEY = "gimbald-token";

/** The token to use: one passed once in the page's fragment (#token=...), else the one kept. */
function loadToken() {
  const m = location.hash.match(/(?:^#|&)token=([^&]+)/);
  if (m) {
    localStorage.setItem(TOKEN_KEY, decodeURIComponent(m[1]));
    history.replaceState(null, "", location.pathname + location.search);
  }
  return localStorage.getItem(TOKEN_KEY);
}

function useToken(token) {
  credentials.headers = token ? { authorization: `Bearer ${token}` } : {};
}

useToken(loadToken());

/** Ask for a token (once per page) after a 401; whether one was given. */
let asked = false;
function signIn() {
  if (asked) return false;
  asked = true;
  const t = window.prompt(
    "This gimbald asks for an API token (the admin token is in the data directory's " +
      "admin-token file; others come from `gimbald token create`).",
  );
  if (!t) return false;
  localStorage.setItem(TOKEN_KEY, t.trim());
  useToken(t.trim());
  return true;
}

/** Absolute URL of a path under the service root ("v1/sessions" or "/v1/sessions"). */
export function url(path) {
  return new URL(path.replace(/^\//, ""), root);
}

/** A failed request: the RFC 9457 problem the server answered with. */
export class ApiError extends Error {
  constructor(status, problem) {
    super(problem?.detail || problem?.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
  }
}

async function request(method, path, body, opts = {}) {
  try {
    return await requestOnce(method, path, body, opts);
  } catch (e) {
    if (e instanceof ApiError && e.status === 401 && signIn()) {
      return requestOnce(method, path, body, opts);
    }
    throw e;
  }
}

async function requestOnce(method, path, body, { signal, target, cache = "no-store" } = {}) {
  const headers = { accept: "application/json", ...credentials.headers };
  const init = { method, headers, signal, cache };
  if (body !== undefined) {
    headers["content-type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const r = await fetch(target || url(path), init);
  if (r.status === 204) return null;
  const text = await r.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = { detail: text };
  }
  if (!r.ok) throw new ApiError(r.status, data);
  return data;
}

const enc = encodeURIComponent;

export const api = {
  listSessions: (opts) => request("GET", "v1/sessions", undefined, opts),
  getSession: (id, opts) => request("GET", `v1/sessions/${enc(id)}`, undefined, opts),
  createSession: (body) => request("POST", "v1/sessions", body),
  deleteSession: (id) => request("DELETE", `v1/sessions/${enc(id)}`),
  getState: (id, opts) => request("GET", `v1/sessions/${enc(id)}/state`, undefined, opts),
  /** Samples with t > since (all kept samples without `since`). */
  trajectory: (id, since, opts) =>
    request(
      "GET",
      `v1/sessions/${enc(id)}/trajectory` + (since === undefined ? "" : `?since=${since}`),
      undefined,
      opts,
    ),
  trajectoryCsvUrl: (id) => url(`v1/sessions/${enc(id)}/trajectory?format=csv`).href,
  step: (id, body) => request("POST", `v1/sessions/${enc(id)}/step`, body),
  run: (id, body) => request("POST", `v1/sessions/${enc(id)}/run`, body),
  pause: (id) => request("POST", `v1/sessions/${enc(id)}/pause`),
  putController: (id, controller) =>
    request("PUT", `v1/sessions/${enc(id)}/controller`, controller),
  putReference: (id, reference) => request("PUT", `v1/sessions/${enc(id)}/reference`, reference),
  distance: (body, opts) => request("POST", "v1/geometry/distance", body, opts),
  cutLocus: (body, opts) => request("POST", "v1/geometry/cut-locus", body, opts),
  injectivityRadius: (body, opts) => request("POST", "v1/geometry/injectivity-radius", body, opts),
  curvature: (body, opts) => request("POST", "v1/geometry/curvature", body, opts),
  listSweeps: () => request("GET", "v1/sweeps"),
  getSweep: (id) => request("GET", `v1/sweeps/${enc(id)}`),
  createSweep: (spec) => request("POST", "v1/sweeps", spec),
  cancelSweep: (id) => request("POST", `v1/sweeps/${enc(id)}/cancel`),
  /** The sweep's picture (a PNG blob; fetched with the credentials, which an <img> cannot send). */
  sweepMap: async (id, query) => {
    const r = await fetch(url(`v1/sweeps/${enc(id)}/map.png?${query}`), {
      headers: { accept: "image/png", ...credentials.headers },
      cache: "no-store",
    });
    if (!r.ok) {
      let problem = null;
      try {
        problem = await r.json();
      } catch {
        problem = null;
      }
      throw new ApiError(r.status, problem);
    }
    return r.blob();
  },
  /** The OpenAPI document: this build's cached copy, or the service's own. */
  openapi: () =>
    assets
      ? request("GET", null, undefined, { target: new URL("openapi.json", assets), cache: "default" })
      : request("GET", "openapi.json"),
};

/**
 * The websocket URL of a session's stream at `hz` frames per second; with a token, carrying a
 * fresh single-use ticket (so no long-lived secret is in a URL).
 */
export async function streamUrl(id, hz) {
  const u = url(`v1/sessions/${enc(id)}/stream`);
  u.protocol = u.protocol === "https:" ? "wss:" : "ws:";
  u.searchParams.set("hz", String(hz));
  for (const [k, v] of Object.entries(credentials.streamQuery)) u.searchParams.set(k, v);
  if (credentials.headers.authorization) {
    const t = await request("POST", "v1/stream-tickets");
    u.searchParams.set("ticket", t.ticket);
  }
  return u.href;
}

/** The service-root-relative link of a page ("sessions/ID", "geometry", ""). */
export function pageUrl(path) {
  return url(path).href;
}
