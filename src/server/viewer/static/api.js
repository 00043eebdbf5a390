// Calls to the service's public API. Every call carries the key the user gave (kept in session
// storage, so it lives only as long as the tab); a 401 asks for a key and retries the call.

const KEY_STORE = "mapmae.apiKey";

export class ApiFailure extends Error {
  constructor(status, body) {
    const message = body && body.error ? body.error : `HTTP ${status}`;
    super(message);
    this.status = status;
    this.kind = body && body.error_type ? body.error_type : "http";
  }
}

export function storedKey() {
  return sessionStorage.getItem(KEY_STORE) || "";
}

export function storeKey(key) {
  if (key) sessionStorage.setItem(KEY_STORE, key);
  else sessionStorage.removeItem(KEY_STORE);
}

// Set by the page: resolves with a key typed by the user, or null when they cancel.
let askForKey = async () => null;

export function onKeyNeeded(fn) {
  askForKey = fn;
}

// The headers the service times requests with, shown as they came.
const TIMING_HEADERS = ["x-queue-time", "x-inference-time", "x-total-time"];

async function readBody(resp) {
  const text = await resp.text();
  try {
    return JSON.parse(text);
  } catch {
    return { error: text.slice(0, 300) || `HTTP ${resp.status}`, error_type: "http" };
  }
}

// POSTs JSON; returns {body, timings}. Throws ApiFailure with the server's own message.
export async function post(path, payload) {
  for (let attempt = 0; ; attempt++) {
    const headers = { "content-type": "application/json" };
    const key = storedKey();
    if (key) headers["x-api-key"] = key;
    const resp = await fetch(path, { method: "POST", headers, body: JSON.stringify(payload) });
    const body = await readBody(resp);
    if (resp.status === 401 && attempt < 5) {
      const reason = key ? "The key was refused; check it and try again." : body.error || "";
      const typed = await askForKey(reason);
      if (typed === null) throw new ApiFailure(resp.status, body);
      storeKey(typed);
      continue;
    }
    if (!resp.ok) throw new ApiFailure(resp.status, body);
    const timings = {};
    for (const h of TIMING_HEADERS) {
      const v = resp.headers.get(h);
      if (v !== null) timings[h] = v;
    }
    return { body, timings };
  }
}

export async function getJson(path) {
  const resp = await fetch(path, { headers: { accept: "application/json" } });
  const body = await readBody(resp);
  if (!resp.ok) throw new ApiFailure(resp.status, body);
  return body;
}

// Every `enum` value reachable from a schema through $ref, oneOf/anyOf/allOf and items.
function enumValues(doc, schema, seen = new Set()) {
  if (!schema || typeof schema !== "object") return [];
  if (schema.$ref) {
    if (seen.has(schema.$ref)) return [];
    seen.add(schema.$ref);
    const name = schema.$ref.split("/").pop();
    return enumValues(doc, doc.components?.schemas?.[name], seen);
  }
  const out = [...(schema.enum || [])].filter((v) => typeof v === "string");
  for (const k of ["oneOf", "anyOf", "allOf"]) {
    for (const s of schema[k] || []) out.push(...enumValues(doc, s, seen));
  }
  if (schema.items) out.push(...enumValues(doc, schema.items, seen));
  return [...new Set(out)];
}

// What the served OpenAPI document says a request schema's property may hold: the choices
// the page offers follow the running server, not a list written into the page.
export function propertyChoices(doc, schemaName, property) {
  const schema = doc?.components?.schemas?.[schemaName];
  if (!schema) return [];
  const props = [schema, ...(schema.allOf || [])].map((s) => s.properties?.[property]);
  return [...new Set(props.flatMap((p) => (p ? enumValues(doc, p) : [])))];
}

// The values a query parameter of an operation may take (empty when it has none).
export function parameterChoices(doc, path, name) {
  const params = doc?.paths?.[path]?.post?.parameters || [];
  const p = params.find((q) => q.name === name && q.in === "query");
  return p ? enumValues(doc, p.schema) : [];
}

export function hasParameter(doc, path, name) {
  const params = doc?.paths?.[path]?.post?.parameters || [];
  return params.some((q) => q.name === name && q.in === "query");
}

export function schemaChoices(doc, schemaName) {
  return enumValues(doc, { $ref: `#/components/schemas/${schemaName}` });
}
