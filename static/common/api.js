// The API client of both tools. The annotation tool's paths are relative to its assignment's API root
// (cfg.api) and a worker sends its capability, staff their CSRF token; a path starting with "/" is used
// as it is (the review page's frame data and points).

export class NetworkError extends Error {}

export class ApiError extends Error {
  constructor(status, body) {
    super((body && body.detail) || `HTTP ${status}`);
    this.status = status;
    this.body = body || {};
  }
}

export class Api {
  constructor(cfg = {}) {
    this.base = cfg.api || ""; // ends with "/"
    this.headers = {};
    if (cfg.capability) this.headers[cfg.capabilityHeader] = cfg.capability;
    if (cfg.csrfToken) this.headers["X-CSRFToken"] = cfg.csrfToken;
  }

  url(path) {
    return path.startsWith("/") ? path : this.base + path;
  }

  async request(method, path, body, { keepalive = false } = {}) {
    const headers = { ...this.headers, Accept: "application/json" };
    if (body !== undefined) headers["Content-Type"] = "application/json";
    let res;
    try {
      res = await fetch(this.url(path), {
        method, headers, keepalive, credentials: "same-origin",
        body: body === undefined ? undefined : JSON.stringify(body),
      });
    } catch (err) {
      throw new NetworkError(String(err && err.message || err));
    }
    let data = null;
    const text = await res.text();
    if (text) {
      try { data = JSON.parse(text); } catch { data = { detail: text.slice(0, 200) }; }
    }
    if (!res.ok) throw new ApiError(res.status, data);
    return data;
  }

  get(path) { return this.request("GET", path); }
  post(path, body, opts) { return this.request("POST", path, body === undefined ? {} : body, opts); }
  patch(path, body) { return this.request("PATCH", path, body); }

  // The frame's binary payload; returns {buffer, bytes}.
  async points(path) {
    let res;
    try {
      res = await fetch(this.url(path), { headers: this.headers, credentials: "same-origin" });
    } catch (err) {
      throw new NetworkError(String(err && err.message || err));
    }
    if (!res.ok) throw new ApiError(res.status, null);
    const buffer = await res.arrayBuffer();
    return { buffer, bytes: buffer.byteLength };
  }
}
