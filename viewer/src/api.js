// The REST API, and nothing else: every call sends the token kept in sessionStorage.
const KEY = 'tetrapacs-token';

export const token = {
  get: () => sessionStorage.getItem(KEY) || '',
  set: (t) => sessionStorage.setItem(KEY, t),
  clear: () => sessionStorage.removeItem(KEY),
};

export class ApiError extends Error {
  constructor(status, body) {
    super((body && body.error && body.error.message) || `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

function headers(extra) {
  const h = Object.assign({}, extra || {});
  const t = token.get();
  if (t) h.Authorization = `Bearer ${t}`;
  return h;
}

// JSON of a route: {status, body}; a status >= 400 throws ApiError (202 is returned).
export async function api(path, opts = {}) {
  const r = await fetch(`/api/v1${path}`, {
    method: opts.method || 'GET',
    headers: headers(opts.body ? { 'Content-Type': 'application/json' } : {}),
    body: opts.body ? JSON.stringify(opts.body) : undefined,
  });
  const text = await r.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = { text }; }
  if (r.status >= 400) throw new ApiError(r.status, body);
  return { status: r.status, body };
}

// A result file (mask, mesh, volume): {status: 200, data: ArrayBuffer} or {status: 202, body}.
export async function apiFile(path) {
  const r = await fetch(`/api/v1${path}`, { headers: headers() });
  if (r.status === 200) return { status: 200, data: await r.arrayBuffer() };
  const text = await r.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = { text }; }
  if (r.status >= 400) throw new ApiError(r.status, body);
  return { status: r.status, body };
}
