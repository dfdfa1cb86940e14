// Requests to the local inkproof server (docs/viewer.md, Endpoints).
//
// Every request carries the run's token as the X-Inkproof-Token header. The token is read once
// from the page's own URL (?token=…); the server's cookie covers what cannot set headers (module
// imports, <img>), the header covers everything this module sends.

const TOKEN = new URLSearchParams(location.search).get('token') ?? '';

/** Headers for a request: the token plus `extra`. */
export function authHeaders(extra = {}) {
  return { 'X-Inkproof-Token': TOKEN, ...extra };
}

/** An Error for a non-2xx answer, with the server's one-line reason. */
async function failure(method, url, response) {
  let reason = '';
  try { reason = (await response.text()).trim().split('\n')[0]; } catch { /* body unreadable */ }
  const error = new Error(`${method} ${url}: ${response.status} ${reason || response.statusText}`);
  error.status = response.status;
  return error;
}

/** fetch with the token; resolves to the Response, rejects on a non-2xx status. */
export async function request(url, { method = 'GET', headers = {}, body } = {}) {
  const response = await fetch(url, { method, headers: authHeaders(headers), body, cache: 'no-store' });
  if (!response.ok) throw await failure(method, url, response);
  return response;
}

export async function fetchBinary(url) {
  return (await request(url)).arrayBuffer();
}

export async function fetchText(url) {
  return (await request(url)).text();
}

export async function getJSON(url) {
  return (await request(url)).json();
}

export async function postJSON(url, value) {
  const response = await request(url, {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(value),
  });
  return response.json();
}

/** POST raw bytes (a Blob, ArrayBuffer or typed array); resolves to the Response. */
export async function postBytes(url, body, headers = {}) {
  return request(url, {
    method: 'POST', headers: { 'Content-Type': 'application/octet-stream', ...headers }, body,
  });
}

/**
 * An environment cube from the server (GET /api/environment/<preset> or POST /api/environment):
 * { cube: ArrayBuffer (float16 6×n×n×4), light: {direction, rgb_linear, solid_angle_sr} }.
 */
export async function environmentFrom(response) {
  const light = JSON.parse(response.headers.get('X-Inkproof-Light') ?? 'null');
  return { cube: await response.arrayBuffer(), light };
}
