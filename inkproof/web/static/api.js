// Requests to the local inkproof server (docs/viewer.md, Endpoints).
//
// The page lives at /t/<token>/ and every URL here is relative ('api/scene'), so each request
// carries the run's token in its path, as the module imports and the stylesheet do. No cookie,
// no header: a cookie would reach every server on 127.0.0.1 (cookies ignore ports).

/** An Error for a non-2xx answer, with the server's one-line reason. */
async function failure(method, url, response) {
  let reason = '';
  try { reason = (await response.text()).trim().split('\n')[0]; } catch { /* body unreadable */ }
  const error = new Error(`${method} ${url}: ${response.status} ${reason || response.statusText}`);
  error.status = response.status;
  return error;
}

/** fetch (relative to the page: the token is in its path); resolves to the Response, rejects on a non-2xx status. */
export async function request(url, { method = 'GET', headers = {}, body } = {}) {
  const response = await fetch(url, { method, headers, body, cache: 'no-store', credentials: 'omit' });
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
