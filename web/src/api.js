// REST calls to the server: the bearer token (when the page was opened with ?token=) and the
// WebSocket's client id (X-Client-Id, for calls only the driver may make). No DOM, no socket.
//
//   const api = new Api({token, clientId: () => model.clientId});
//   const takes = await api.get("/api/takes");

export class ApiError extends Error {
  constructor(status, detail, path) {
    super(`${path}: ${status} ${detail}`);
    this.status = status;
    this.detail = detail;
  }
}

function detailOf(body) {
  if (body && typeof body === "object" && "detail" in body) {
    const d = body.detail;
    if (typeof d === "string") return d;
    if (Array.isArray(d)) return d.map((e) => e.msg ?? JSON.stringify(e)).join("; ");
    return JSON.stringify(d);
  }
  return typeof body === "string" ? body.slice(0, 200) : "";
}

export class Api {
  /** @param {{token: string|null, clientId: () => string|null}} opts */
  constructor({token, clientId}) {
    this.token = token;
    this.clientId = clientId;
  }

  headers(json) {
    const h = {};
    if (this.token) h.Authorization = `Bearer ${this.token}`;
    const cid = this.clientId();
    if (cid) h["X-Client-Id"] = cid;
    if (json) h["Content-Type"] = "application/json";
    return h;
  }

  /** A URL that carries the token itself (downloads by a plain link cannot send headers). */
  link(path) {
    if (!this.token) return path;
    return `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(this.token)}`;
  }

  async request(method, path, body) {
    const init = {method, headers: this.headers(body !== undefined)};
    if (body !== undefined) init.body = JSON.stringify(body);
    const res = await fetch(path, init);
    const type = res.headers.get("content-type") || "";
    const data = type.includes("json") ? await res.json().catch(() => null) : await res.text();
    if (!res.ok) throw new ApiError(res.status, detailOf(data) || res.statusText, path);
    return data;
  }

  get(path) { return this.request("GET", path); }
  post(path, body = {}) { return this.request("POST", path, body); }
  patch(path, body) { return this.request("PATCH", path, body); }
  del(path) { return this.request("DELETE", path); }
}
