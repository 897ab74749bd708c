// A form built from the service's OpenAPI schemas, so the "free form" shows exactly the fields
// the API takes, with their descriptions, ranges and defaults, and stays right when the API
// grows. Supported shapes (all the create request uses): objects, tagged unions (`oneOf` of
// objects told apart by `type`), optional values (`oneOf [X, null]` or `type: [T, "null"]`),
// string enums, numbers and integers with ranges, booleans, strings, [theta, phi] pairs (arrays
// of two numbers) and lists of objects (waypoints, samples).
//
// Each field is {el, get(), set(value)}: get() gives the JSON value or undefined (leave it
// out, so the server's default applies); set(value) fills it from JSON (a preset).

import { h, uid } from "./dom.js";

export class SchemaForm {
  /** @param {object} doc the OpenAPI document (for $ref) */
  constructor(doc) {
    this.doc = doc;
  }

  resolve(s) {
    let guard = 0;
    while (s && s.$ref && guard++ < 20) {
      const name = s.$ref.replace("#/components/schemas/", "");
      s = { ...this.doc.components.schemas[name], ...without(s, "$ref") };
    }
    return s || {};
  }

  /** A field for `schema`, labelled `name`; `required` fields never offer "leave out". */
  field(schema, name, { required = false, path = name } = {}) {
    const s = this.resolve(schema);
    const description = s.description;
    // Optional value: oneOf [X, null] / anyOf, or type [T, "null"].
    const alts = s.oneOf || s.anyOf;
    if (alts && alts.some((a) => a.type === "null")) {
      const inner = alts.find((a) => a.type !== "null");
      const merged = { ...this.resolve(inner), description: inner.description || description };
      return this.optional(merged, name, path);
    }
    if (Array.isArray(s.type) && s.type.includes("null")) {
      const t = s.type.filter((x) => x !== "null");
      return this.optional({ ...s, type: t.length === 1 ? t[0] : t }, name, path);
    }
    if (alts && alts.every((a) => this.tag(a))) return this.union(s, alts, name, path);
    if (s.enum && (s.type === "string" || !s.type)) return this.choice(s, name, required);
    if (s.type === "object" || s.properties) return this.object(s, name, path);
    if (s.type === "array" && s.minItems === 2 && s.maxItems === 2 && isNumber(this.resolve(s.items))) {
      return this.pair(s, name, required);
    }
    if (s.type === "array") return this.list(s, name, path);
    if (s.type === "boolean") return this.bool(s, name);
    if (isNumber(s)) return this.number(s, name, required);
    return this.text(s, name, required);
  }

  /** The `type` tag of a union variant, if it has one. */
  tag(variant) {
    const v = this.resolve(variant);
    const t = v.properties && v.properties.type;
    return t && t.enum && t.enum.length === 1 ? t.enum[0] : null;
  }

  optional(s, name, path) {
    // A number, string or pair left empty is simply left out: no switch needed.
    const plain = (isNumber(s) || s.type === "string" || (s.type === "array" && s.maxItems === 2)) && !s.enum;
    if (plain) return this.field(s, name, { required: false, path });
    const inner = this.field({ ...s, description: undefined }, name, { required: true, path });
    const id = uid("opt");
    const box = h("input", { type: "checkbox", id, "data-path": `${path}?` });
    const wrap = h(
      "div",
      { class: "sf-optional" },
      h("div", { class: "sf-optional-head" }, box, h("label", { for: id }, `${name} `, h("span", { class: "muted" }, "(set)"))),
    );
    if (s.description) wrap.append(h("small", { class: "sf-help" }, s.description));
    const body = h("div", { class: "sf-optional-body" }, inner.el);
    wrap.append(body);
    const sync = () => {
      body.hidden = !box.checked;
    };
    box.addEventListener("change", () => {
      sync();
      wrap.dispatchEvent(new Event("input", { bubbles: true }));
    });
    sync();
    return {
      el: wrap,
      get: () => (box.checked ? inner.get() : undefined),
      set: (v) => {
        box.checked = v !== undefined && v !== null;
        if (box.checked) inner.set(v);
        sync();
      },
    };
  }

  union(s, alts, name, path) {
    const id = uid("sel");
    const variants = alts.map((a) => {
      const v = this.resolve(a);
      return { tag: this.tag(a), schema: v, title: v.title || this.tag(a) };
    });
    const select = h(
      "select",
      { id, "data-path": `${path}.type` },
      variants.map((v) => h("option", { value: v.tag, title: v.schema.description || "" }, v.tag)),
    );
    const body = h("div", { class: "sf-union-body" });
    const fields = new Map();
    const show = () => {
      const v = variants.find((x) => x.tag === select.value);
      if (!fields.has(v.tag)) {
        const props = { ...v.schema, properties: without(v.schema.properties || {}, "type") };
        fields.set(v.tag, this.object(props, null, path));
      }
      body.replaceChildren(fields.get(v.tag).el);
      help.textContent = v.schema.description || "";
    };
    const help = h("small", { class: "sf-help" });
    select.addEventListener("change", show);
    const el = h(
      "fieldset",
      { class: "sf-union" },
      h("legend", {}, name),
      s.description ? h("small", { class: "sf-help" }, s.description) : null,
      h("div", { class: "sf-row" }, h("label", { for: id }, "type"), select),
      help,
      body,
    );
    show();
    return {
      el,
      get: () => ({ type: select.value, ...fields.get(select.value).get() }),
      set: (v) => {
        if (!v || !v.type) return;
        select.value = v.type;
        show();
        fields.get(v.type).set(without(v, "type"));
      },
    };
  }

  object(s, name, path) {
    const required = new Set(s.required || []);
    const children = [];
    const el = name
      ? h("fieldset", { class: "sf-object" }, h("legend", {}, name))
      : h("div", { class: "sf-object sf-bare" });
    if (name && s.description) el.append(h("small", { class: "sf-help" }, s.description));
    const props = Object.entries(s.properties || {});
    // Known fields in a reading order, then required ones, then the rest.
    const rank = (k) => (ORDER.includes(k) ? ORDER.indexOf(k) : ORDER.length + (required.has(k) ? 0 : 1));
    props.sort((a, b) => rank(a[0]) - rank(b[0]));
    for (const [key, sub] of props) {
      const f = this.field(sub, key, { required: required.has(key), path: path ? `${path}.${key}` : key });
      children.push([key, f]);
      el.append(f.el);
    }
    return {
      el,
      get: () => {
        const out = {};
        for (const [k, f] of children) {
          const v = f.get();
          if (v !== undefined) out[k] = v;
        }
        return out;
      },
      set: (v) => {
        for (const [k, f] of children) f.set(v ? v[k] : undefined);
      },
    };
  }

  number(s, name, required) {
    const id = uid("num");
    const input = h("input", {
      id,
      type: "number",
      step: "any",
      inputmode: "decimal",
      min: s.minimum ?? s.exclusiveMinimum,
      max: s.maximum ?? s.exclusiveMaximum,
      required: required || null,
      "data-name": name,
      placeholder: s.default !== undefined ? String(s.default) : required ? "" : "default",
    });
    return {
      el: row(id, name, input, s),
      get: () => {
        if (input.value.trim() === "") return undefined;
        const x = Number(input.value);
        return s.type === "integer" ? Math.round(x) : x;
      },
      set: (v) => {
        input.value = v === undefined || v === null ? "" : String(v);
      },
    };
  }

  pair(s, name, required) {
    const item = this.resolve(s.items);
    const ids = [uid("pt"), uid("pp")];
    const inputs = ["θ", "φ"].map((axis, k) =>
      h("input", {
        id: ids[k],
        type: "number",
        step: "any",
        inputmode: "decimal",
        min: item.minimum ?? item.exclusiveMinimum,
        max: item.maximum,
        "aria-label": `${name} ${axis === "θ" ? "theta" : "phi"}`,
        required: required || null,
        placeholder: required ? "" : "default",
      }),
    );
    const el = h(
      "div",
      { class: "sf-row sf-pair" },
      h("label", { for: ids[0] }, name),
      h("span", { class: "sf-pair-inputs" }, h("span", {}, "θ"), inputs[0], h("span", {}, "φ"), inputs[1]),
      s.description ? h("small", { class: "sf-help" }, s.description) : null,
    );
    return {
      el,
      get: () => {
        if (inputs.every((i) => i.value.trim() === "")) return undefined;
        return inputs.map((i) => Number(i.value || 0));
      },
      set: (v) => {
        inputs.forEach((i, k) => {
          i.value = Array.isArray(v) ? String(v[k]) : "";
        });
      },
    };
  }

  list(s, name, path) {
    const itemSchema = this.resolve(s.items);
    const items = [];
    const body = h("div", { class: "sf-list-body" });
    const add = (value) => {
      const f = this.object(itemSchema, null, `${path}[]`);
      const remove = h("button", { type: "button", class: "small", "aria-label": `remove this ${name} item` }, "remove");
      const li = h("div", { class: "sf-list-item" }, f.el, remove);
      const entry = { f, li };
      remove.addEventListener("click", () => {
        items.splice(items.indexOf(entry), 1);
        li.remove();
        body.dispatchEvent(new Event("input", { bubbles: true }));
      });
      items.push(entry);
      body.append(li);
      if (value) f.set(value);
    };
    const el = h(
      "fieldset",
      { class: "sf-list" },
      h("legend", {}, name),
      s.description ? h("small", { class: "sf-help" }, s.description) : null,
      body,
      h("button", { type: "button", class: "small", onclick: () => add() }, `add ${name} item`),
    );
    if ((s.minItems || 0) > 0) add();
    return {
      el,
      get: () => items.map((i) => i.f.get()),
      set: (v) => {
        items.splice(0).forEach((i) => i.li.remove());
        for (const x of Array.isArray(v) ? v : []) add(x);
        if (!items.length && (s.minItems || 0) > 0) add();
      },
    };
  }

  bool(s, name) {
    const id = uid("chk");
    const input = h("input", { id, type: "checkbox", "data-name": name });
    return {
      el: h("div", { class: "sf-row sf-bool" }, input, h("label", { for: id }, name), help(s)),
      get: () => (input.checked ? true : undefined),
      set: (v) => {
        input.checked = v === true;
      },
    };
  }

  choice(s, name, required) {
    const id = uid("enum");
    const select = h(
      "select",
      { id, "data-name": name },
      required ? null : h("option", { value: "" }, "(default)"),
      s.enum.map((v) => h("option", { value: v }, v)),
    );
    return {
      el: row(id, name, select, s),
      get: () => (select.value === "" ? undefined : select.value),
      set: (v) => {
        select.value = v ?? (required ? s.enum[0] : "");
      },
    };
  }

  text(s, name, required) {
    const id = uid("txt");
    const input = h("input", { id, type: "text", maxlength: s.maxLength, required: required || null, "data-name": name });
    return {
      el: row(id, name, input, s),
      get: () => (input.value === "" ? undefined : input.value),
      set: (v) => {
        input.value = v ?? "";
      },
    };
  }
}

/** The order fields are shown in where the schema (alphabetical) would scatter them. */
const ORDER = [
  "name", "inertia", "initial", "integrator", "controller", "reference", "plant",
  "iz", "jx", "jy", "jz", "method", "dt", "rtol", "atol",
  "theta", "phi", "theta_dot", "phi_dot", "hold", "t",
  "kp", "ki", "kd", "k", "beta", "alpha", "unwrapped", "derivative", "integral_limit",
  "center", "amplitude", "frequency_hz", "phase", "azimuth", "elevation", "points",
  "torque_limit", "friction", "disturbance", "sensor",
];

function row(id, name, input, s) {
  const range = rangeText(s);
  return h(
    "div",
    { class: "sf-row" },
    h("label", { for: id }, name),
    input,
    s.description || range ? h("small", { class: "sf-help" }, [s.description, range].filter(Boolean).join(" ")) : null,
  );
}

function help(s) {
  return s.description ? h("small", { class: "sf-help" }, s.description) : null;
}

function rangeText(s) {
  const lo = s.minimum ?? s.exclusiveMinimum;
  const hi = s.maximum ?? s.exclusiveMaximum;
  if (lo === undefined && hi === undefined) return "";
  return `[${lo ?? "−∞"}, ${hi ?? "∞"}]`;
}

function isNumber(s) {
  return s && (s.type === "number" || s.type === "integer");
}

function without(o, key) {
  const c = { ...o };
  delete c[key];
  return c;
}
