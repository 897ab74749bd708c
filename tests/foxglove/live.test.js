// gimbald's Foxglove endpoint through Foxglove's own client (@foxglove/ws-protocol's
// FoxgloveClient) against the real server, with the messages checked against Foxglove's own
// schema definitions (@foxglove/schemas) and the schemas the server advertises.
//
// Environment (scripts/foxglove_test.sh sets it): GIMBALD_URL (http://host:port), GIMBALD_TOKEN
// (tenant alice), GIMBALD_OTHER_TOKEN (tenant bob).
"use strict";

const test = require("node:test");
const assert = require("node:assert/strict");
const WebSocket = require("ws");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const foxgloveSchemas = require("@foxglove/schemas/jsonschema");
const Ajv = require("ajv");
const Ajv2020 = require("ajv/dist/2020");

const BASE = process.env.GIMBALD_URL;
const TOKEN = process.env.GIMBALD_TOKEN;
const OTHER = process.env.GIMBALD_OTHER_TOKEN;
assert.ok(BASE && TOKEN && OTHER, "GIMBALD_URL, GIMBALD_TOKEN and GIMBALD_OTHER_TOKEN are needed");
const WS_URL = BASE.replace(/^http/, "ws") + "/v1/foxglove";
const dec = new TextDecoder();
const enc = new TextEncoder();

async function rest(method, path, body, token = TOKEN) {
  const r = await fetch(BASE + path, {
    method,
    headers: { authorization: `Bearer ${token}`, "content-type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await r.text();
  const data = text ? JSON.parse(text) : null;
  if (!r.ok) throw new Error(`${method} ${path}: ${r.status} ${text}`);
  return data;
}

const PID = {
  inertia: { iz: 2, jx: 1, jy: 4, jz: 2 },
  integrator: { method: "rk4", dt: 0.01 },
  controller: { type: "pid", kp: [4, 4], ki: [0.5, 0.5], kd: [4, 4], integral_limit: [1, 1] },
  reference: { type: "setpoint", theta: 1.0, phi: 0.5 },
};

// A FoxgloveClient on a fresh socket, with every event it emits queued for `next`.
function connect(query = "", token = TOKEN) {
  const ws = new WebSocket(WS_URL + query, [FoxgloveClient.SUPPORTED_SUBPROTOCOL], {
    headers: { authorization: `Bearer ${token}` },
  });
  const client = new FoxgloveClient({ ws });
  const seen = [];
  const waiters = [];
  const names = ["serverInfo", "status", "advertise", "unadvertise", "advertiseServices",
    "message", "time", "serviceCallResponse", "serviceCallFailure", "error", "close"];
  for (const name of names) {
    client.on(name, (payload) => {
      seen.push({ name, payload });
      for (const w of [...waiters]) w();
    });
  }
  // The next event (from `from` on) matching `pred`, within `ms`.
  const next = (pred, ms = 5000, label = "an event") =>
    new Promise((resolve, reject) => {
      let i = 0;
      const look = () => {
        for (; i < seen.length; i++) {
          if (pred(seen[i])) {
            const hit = seen[i];
            waiters.splice(waiters.indexOf(look), 1);
            clearTimeout(timer);
            resolve(hit);
            return;
          }
        }
      };
      const timer = setTimeout(() => {
        waiters.splice(waiters.indexOf(look), 1);
        reject(new Error(`timed out waiting for ${label}`));
      }, ms);
      waiters.push(look);
      look();
    });
  return { ws, client, seen, next };
}

function channelsOf(seen, sessionId) {
  const out = {};
  for (const e of seen) {
    if (e.name !== "advertise") continue;
    for (const c of e.payload) {
      if (c.topic.startsWith(`/sessions/${sessionId}/`)) out[c.topic.split("/")[3]] = c;
    }
  }
  return out;
}

const ajv = new Ajv({ strict: false, allErrors: true });
const ajv2020 = new Ajv2020({ strict: false, allErrors: true, logger: false });
const officialTf = ajv.compile(foxgloveSchemas.FrameTransforms);
const officialScene = ajv.compile(foxgloveSchemas.SceneUpdate);

function wrap(a) {
  return ((a % (2 * Math.PI)) + 2 * Math.PI) % (2 * Math.PI);
}
function angleClose(a, b, tol) {
  const d = Math.abs(wrap(a) - wrap(b));
  return Math.min(d, 2 * Math.PI - d) < tol;
}

test("the subprotocol is required: anything else is a 400 before the upgrade", async () => {
  const ws = new WebSocket(WS_URL, ["something.else"], {
    headers: { authorization: `Bearer ${TOKEN}` },
  });
  const status = await new Promise((resolve, reject) => {
    ws.on("unexpected-response", (_req, res) => resolve(res.statusCode));
    ws.on("open", () => reject(new Error("upgraded without the subprotocol")));
    ws.on("error", () => {});
  });
  assert.equal(status, 400);
});

test("serverInfo, then the caller's sessions advertised as they come and go", async () => {
  const mine = await rest("POST", "/v1/sessions", PID);
  const theirs = await rest("POST", "/v1/sessions", PID, OTHER);
  const fx = connect();
  try {
    const info = (await fx.next((e) => e.name === "serverInfo", 5000, "serverInfo")).payload;
    for (const cap of ["time", "services", "clientPublish"]) assert.ok(info.capabilities.includes(cap), cap);
    assert.deepEqual(info.supportedEncodings, ["json"]);
    await fx.next((e) => e.name === "advertise" && e.payload.some((c) => c.topic.includes(mine.id)),
      5000, "the existing session's channels");
    const chans = channelsOf(fx.seen, mine.id);
    assert.deepEqual(Object.keys(chans).sort(), ["events", "scene", "state", "tf"]);
    assert.equal(chans.tf.schemaName, "foxglove.FrameTransforms");
    assert.equal(chans.scene.schemaName, "foxglove.SceneUpdate");
    for (const c of Object.values(chans)) {
      assert.equal(c.encoding, "json");
      assert.equal(c.schemaEncoding, "jsonschema");
      assert.equal(JSON.parse(c.schema).type, "object");
    }
    assert.ok(!fx.seen.some((e) => e.name === "advertise" && e.payload.some((c) => c.topic.includes(theirs.id))),
      "another tenant's session is not advertised");

    const created = await rest("POST", "/v1/sessions", PID);
    await fx.next((e) => e.name === "advertise" && e.payload.some((c) => c.topic.includes(created.id)),
      5000, "the new session's channels");
    const ids = Object.values(channelsOf(fx.seen, created.id)).map((c) => c.id).sort();
    assert.equal(ids.length, 4);
    await rest("DELETE", `/v1/sessions/${created.id}`);
    const gone = await fx.next((e) => e.name === "unadvertise" && e.payload.includes(ids[0]), 5000, "unadvertise");
    assert.deepEqual([...gone.payload].sort(), ids);
  } finally {
    fx.client.close();
    await rest("DELETE", `/v1/sessions/${mine.id}`);
    await rest("DELETE", `/v1/sessions/${theirs.id}`, undefined, OTHER);
  }
});

test("state and tf of a running session: at its rate, matching REST and Foxglove's schemas", async () => {
  const s = await rest("POST", "/v1/sessions", PID);
  const fx = connect();
  try {
    await fx.next((e) => e.name === "advertise" && e.payload.some((c) => c.topic.includes(s.id)), 5000, "advertise");
    const chans = channelsOf(fx.seen, s.id);
    const stateSchema = ajv2020.compile(JSON.parse(chans.state.schema));
    const tfSchema = ajv2020.compile(JSON.parse(chans.tf.schema));
    const stateSub = fx.client.subscribe(chans.state.id);
    const tfSub = fx.client.subscribe(chans.tf.id);
    await rest("POST", `/v1/sessions/${s.id}/run`, { rate: 1.0 });
    const from = fx.seen.length;
    await new Promise((r) => setTimeout(r, 2000));
    const states = fx.seen.slice(from).filter((e) => e.name === "message" && e.payload.subscriptionId === stateSub);
    // The runner publishes every 10 ms (100 per second) while the session runs.
    assert.ok(states.length >= 120 && states.length <= 220, `${states.length} state messages in 2 s`);
    await rest("POST", `/v1/sessions/${s.id}/pause`);
    await new Promise((r) => setTimeout(r, 300));
    const rs = await rest("GET", `/v1/sessions/${s.id}/state`);

    const decoded = (e) => JSON.parse(dec.decode(e.payload.data));
    const msgs = fx.seen.filter((e) => e.name === "message");
    const tfs = new Map();
    for (const e of msgs.filter((e) => e.payload.subscriptionId === tfSub)) {
      const m = decoded(e);
      assert.ok(officialTf(m), JSON.stringify(officialTf.errors));
      assert.ok(tfSchema(m), JSON.stringify(tfSchema.errors));
      tfs.set(e.payload.timestamp, m);
    }
    let paired = 0;
    let last = null;
    for (const e of msgs.filter((e) => e.payload.subscriptionId === stateSub)) {
      const m = decoded(e);
      assert.ok(stateSchema(m), JSON.stringify(stateSchema.errors));
      // Stamped with simulated time in nanoseconds.
      assert.equal(e.payload.timestamp, BigInt(Math.round(m.t * 1e9)));
      const tf = tfs.get(e.payload.timestamp);
      if (tf) {
        const [outer, inner, payload] = tf.transforms;
        assert.deepEqual([outer.parent_frame_id, outer.child_frame_id, inner.child_frame_id, payload.child_frame_id],
          ["world", "outer_gimbal", "inner_gimbal", "payload"]);
        // Outer: theta about world z; inner: -phi about the outer gimbal's y.
        const r1 = outer.rotation;
        const r2 = inner.rotation;
        assert.ok(Math.abs(r1.x) + Math.abs(r1.y) < 1e-15 && Math.abs(r2.x) + Math.abs(r2.z) < 1e-15);
        assert.ok(angleClose(2 * Math.atan2(r1.z, r1.w), m.theta, 1e-12), "outer rotation is theta");
        assert.ok(angleClose(-2 * Math.atan2(r2.y, r2.w), m.phi, 1e-12), "inner rotation is phi");
        paired++;
      }
      last = m;
    }
    assert.ok(paired >= 100, `${paired} state/tf pairs`);
    // The last message (sent when the pause was published) is the REST state.
    assert.equal(last.t, rs.t);
    for (const k of ["theta", "phi", "theta_dot", "phi_dot", "theta_unwrapped", "phi_unwrapped"]) {
      assert.ok(Math.abs(last[k] - rs[k]) <= 1e-12, `${k}: ${last[k]} vs ${rs[k]}`);
    }
    assert.ok(Math.abs(last.reference.theta - 1.0) < 1e-15);
    // Time messages follow simulated time.
    const times = fx.seen.filter((e) => e.name === "time").map((e) => e.payload.timestamp);
    assert.ok(times.length > 100);
    for (let i = 1; i < times.length; i++) assert.ok(times[i] >= times[i - 1]);
    assert.equal(times[times.length - 1], BigInt(Math.round(rs.t * 1e9)));
  } finally {
    fx.client.close();
    await rest("DELETE", `/v1/sessions/${s.id}`);
  }
});

test("services and published references change the session; errors are status messages", async () => {
  const s = await rest("POST", "/v1/sessions", PID);
  const fx = connect(`?session=${s.id}`);
  try {
    const services = (await fx.next((e) => e.name === "advertiseServices", 5000, "services")).payload;
    const byName = Object.fromEntries(services.map((x) => [x.name, x]));
    for (const n of ["set_reference", "set_controller", "run", "pause", "step"]) {
      assert.ok(byName[n], n);
      assert.equal(byName[n].request.encoding, "json");
      assert.equal(JSON.parse(byName[n].request.schema).type, "object");
    }
    await fx.next((e) => e.name === "advertise" && e.payload.length > 0, 5000, "advertise");
    const chans = channelsOf(fx.seen, s.id);
    const stateSub = fx.client.subscribe(chans.state.id);
    const eventsSub = fx.client.subscribe(chans.events.id);
    const sceneSub = fx.client.subscribe(chans.scene.id);
    const decoded = (e) => JSON.parse(dec.decode(e.payload.data));
    const call = (name, body, callId) =>
      fx.client.sendServiceCallRequest({
        serviceId: byName[name].id, callId, encoding: "json", data: enc.encode(JSON.stringify(body)),
      });

    // The scene: rings locked to the gimbals, the line of sight, and the target LOS(1.0, 0.5).
    const scene = decoded(await fx.next((e) => e.name === "message" && e.payload.subscriptionId === sceneSub,
      5000, "a scene"));
    assert.ok(officialScene(scene), JSON.stringify(officialScene.errors));
    const ents = Object.fromEntries(scene.entities.map((x) => [x.id, x]));
    assert.equal(ents.outer_ring.frame_id, "outer_gimbal");
    assert.equal(ents.inner_ring.frame_id, "inner_gimbal");
    assert.equal(ents.line_of_sight.frame_id, "payload");
    const q = ents.target.arrows[0].pose.orientation;
    // +x rotated by q: the first column of its rotation matrix.
    const dir = [1 - 2 * (q.y * q.y + q.z * q.z), 2 * (q.x * q.y + q.w * q.z), 2 * (q.x * q.z - q.w * q.y)];
    const want = [Math.cos(0.5) * Math.cos(1.0), Math.cos(0.5) * Math.sin(1.0), Math.sin(0.5)];
    for (let k = 0; k < 3; k++) assert.ok(Math.abs(dir[k] - want[k]) < 1e-12, `target ${dir} vs ${want}`);

    call("set_reference", { session: s.id, reference: { type: "setpoint", theta: -0.75, phi: 0.25 } }, 1);
    const resp = await fx.next((e) => e.name === "serviceCallResponse" && e.payload.callId === 1, 5000, "a response");
    const body = JSON.parse(dec.decode(resp.payload.data));
    assert.equal(body.session, s.id);
    await fx.next((e) => e.name === "message" && e.payload.subscriptionId === stateSub &&
      Math.abs(decoded(e).reference.theta + 0.75) < 1e-15, 5000, "the new reference in the state");
    const ev = decoded(await fx.next((e) => e.name === "message" && e.payload.subscriptionId === eventsSub,
      5000, "an event"));
    assert.equal(ev.kind, "reference");
    assert.equal(ev.value.theta, -0.75);

    call("step", { session: s.id, duration: 0.5 }, 2);
    const stepped = await fx.next((e) => e.name === "serviceCallResponse" && e.payload.callId === 2, 5000, "step");
    assert.ok(Math.abs(JSON.parse(dec.decode(stepped.payload.data)).t - 0.5) < 1e-12);

    // A reference published on /sessions/{id}/reference.
    const ch = fx.client.advertise({ topic: `/sessions/${s.id}/reference`, encoding: "json", schemaName: "gimbald.Reference" });
    fx.client.sendMessage(ch, enc.encode(JSON.stringify({ type: "direction", azimuth: 0.3, elevation: 0.2 })));
    await fx.next((e) => e.name === "message" && e.payload.subscriptionId === eventsSub &&
      decoded(e).value && decoded(e).value.type === "direction", 5000, "the published reference's event");

    // Errors: a failed call, then malformed messages; the subscriptions keep going.
    call("run", { session: "00000000-0000-0000-0000-000000000000" }, 3);
    const failure = await fx.next((e) => e.name === "serviceCallFailure" && e.payload.callId === 3, 5000, "a failure");
    assert.match(failure.payload.message, /no session/);
    call("set_reference", { session: s.id, reference: { type: "setpoint", theta: "x" } }, 4);
    await fx.next((e) => e.name === "serviceCallFailure" && e.payload.callId === 4, 5000, "an invalid reference");
    await fx.next((e) => e.name === "status" && e.payload.level === 2, 5000, "an error status");
    const before = fx.seen.length;
    fx.ws.send("this is not JSON");
    fx.ws.send(JSON.stringify({ op: "subscribe", subscriptions: [{ id: 99, channelId: 123456 }] }));
    await fx.next((e, i) => e.name === "status" && e.payload.level === 2 && /unreadable/.test(e.payload.message),
      5000, "a status for the malformed message");
    await fx.next((e) => e.name === "status" && /no channel 123456/.test(e.payload.message), 5000, "unknown channel");
    call("step", { session: s.id, duration: 0.1 }, 5);
    await fx.next((e) => e.name === "message" && e.payload.subscriptionId === stateSub &&
      fx.seen.indexOf(e) > before && Math.abs(decoded(e).t - 0.6) < 1e-9, 5000, "state after the errors");
  } finally {
    fx.client.close();
    await rest("DELETE", `/v1/sessions/${s.id}`);
  }
});
