// The REST API client (the dashboard's only data source; see README.md for
// the routes). Errors become ApiError with the server's JSON error body:
// {"error": {"code", "status", "message", "field_violations": [{field, description}]}}.
// State-changing calls carry "Authorization: Bearer <token>" once a token is
// known; on 401 the user is asked for one and the call is retried.

export class ApiError extends Error {
  constructor(httpStatus, body, fallback) {
    const e = (body && body.error) || {};
    super(e.message || fallback || `HTTP ${httpStatus}`);
    this.httpStatus = httpStatus;
    this.status = e.status || '';
    this.violations = e.field_violations || [];
    this.body = body;
  }
}

// Whether the server answered the last request: listeners hear each change
// (false when a request cannot reach it at all, true when one is answered again).
let reachable = true;
const reachListeners = new Set();
export function onReachability(fn) { reachListeners.add(fn); }
function reached(ok) {
  if (ok === reachable) return;
  reachable = ok;
  for (const fn of reachListeners) fn(ok);
}

// fetch, with a request that reaches no server as an ApiError with
// httpStatus 0 and `unreachable` set.
export async function request(path, init) {
  let res;
  try {
    res = await fetch(path, init);
  } catch (e) {
    reached(false);
    const err = new ApiError(0, null, `the server cannot be reached (${e.message})`);
    err.unreachable = true;
    throw err;
  }
  reached(true);
  return res;
}

const TOKEN_KEY = 'gaga.token';
export function token() { return sessionStorage.getItem(TOKEN_KEY) || ''; }
export function setToken(t) { if (t) sessionStorage.setItem(TOKEN_KEY, t); else sessionStorage.removeItem(TOKEN_KEY); }

async function parse(res) {
  const text = await res.text();
  let body = null;
  try { body = text ? JSON.parse(text) : {}; } catch { body = null; }
  if (!res.ok) throw new ApiError(res.status, body, text.slice(0, 200) || res.statusText);
  if (body === null) throw new ApiError(res.status, null, 'the server sent a body that is not JSON');
  return body;
}

export async function get(path) {
  return parse(await request(path, { headers: { Accept: 'application/json' } }));
}

// Text of an export or any non-JSON resource.
export async function getText(path) {
  const res = await request(path);
  if (!res.ok) {
    let body = null;
    try { body = await res.json(); } catch { /* not JSON */ }
    throw new ApiError(res.status, body, res.statusText);
  }
  return res.text();
}

// POST/DELETE with the token; asks for a token on 401 (askToken resolves to
// the new token, or null when the user cancels).
let askToken = async () => null;
export function onTokenRequired(fn) { askToken = fn; }

export async function send(method, path, body = undefined, contentType = 'application/json') {
  for (let attempt = 0; ; attempt++) {
    const headers = { Accept: 'application/json' };
    if (body !== undefined) headers['Content-Type'] = contentType;
    if (token()) headers.Authorization = `Bearer ${token()}`;
    const res = await request(path, { method, headers, body: body === undefined ? undefined : body });
    if (res.status === 401 && attempt < 5) {
      const t = await askToken(attempt > 0 || Boolean(token()));
      if (t) { setToken(t); continue; }
    }
    return parse(res);
  }
}

export const jobsApi = {
  list: (q) => get(`/v1/jobs?${new URLSearchParams(q)}`),
  get: (id) => get(`/v1/jobs/${encodeURIComponent(id)}`),
  result: (id) => get(`/v1/jobs/${encodeURIComponent(id)}/result`),
  // An empty limit is left out: the server's default.
  space: (id, limit) => get(`/v1/jobs/${encodeURIComponent(id)}/space${limit === '' || limit === undefined ? '' : `?limit=${encodeURIComponent(limit)}`}`),
  exportUrl: (id, name) => `/v1/jobs/${encodeURIComponent(id)}/exports/${encodeURIComponent(name)}`,
  submit: (spec) => send('POST', '/v1/jobs', JSON.stringify(spec)),
  cancel: (id) => send('POST', `/v1/jobs/${encodeURIComponent(id)}:cancel`),
  remove: (id) => send('DELETE', `/v1/jobs/${encodeURIComponent(id)}`),
};

export const modelsApi = {
  list: () => get('/v1/models'),
  get: (name) => get(`/v1/models/${encodeURIComponent(name)}`),
  validate: (text, format) => send('POST', `/v1/models:validate?format=${encodeURIComponent(format)}`, text, 'text/plain'),
  upload: (text, format) => send('POST', `/v1/models?format=${encodeURIComponent(format)}`, text, 'text/plain'),
};
