// The API client of both tools. The annotation tool's paths are relative to its assignment's API root
// (cfg.api) and a worker sends its capability, staff their CSRF token; a path starting with "/" is used
// as it is (the review page's frame data and points).

export class NetworkError extends Error {}

// What the media requests accept: JSON first, so that with S3 the answer is the signed URL (see media()).
export const MEDIA_ACCEPT = "application/json, application/octet-stream;q=0.9";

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

  // A stored file (a frame's points, a camera image) as a fetch Response. The server answers with the bytes
  // (local storage) or, with S3, JSON {url, expires_in, etag, bytes}: a short-lived signed URL of the bucket,
  // fetched then with no credentials and no custom header (a simple CORS GET: nothing of ours goes there).
  async media(path) {
    let res;
    try {
      res = await fetch(this.url(path), { headers: { ...this.headers, Accept: MEDIA_ACCEPT }, credentials: "same-origin" });
      if (res.ok && (res.headers.get("Content-Type") || "").startsWith("application/json")) {
        const signed = await res.json();
        if (!signed || !signed.url) throw new ApiError(502, { detail: "the server gave no URL for the file" });
        res = await fetch(signed.url, { credentials: "omit" });
      }
    } catch (err) {
      if (err instanceof ApiError) throw err;
      throw new NetworkError(String(err && err.message || err));
    }
    if (!res.ok) throw new ApiError(res.status, null);
    return res;
  }

  // The frame's binary payload; returns {buffer, bytes}.
  async points(path) {
    const buffer = await (await this.media(path)).arrayBuffer();
    return { buffer, bytes: buffer.byteLength };
  }
}
