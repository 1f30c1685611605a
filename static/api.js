// The console's REST API with the tab's bearer token. Error answers share one body
// {detail, issues, violations} (app/api/errors.py); ApiError carries it.

export class ApiError extends Error {
  constructor(status, body) {
    super(body && body.detail ? body.detail : `HTTP ${status}`);
    this.status = status;
    this.issues = (body && body.issues) || [];
    this.violations = (body && body.violations) || [];
  }
}

export class Api {
  // onUnauthorized: called once a request comes back 401 (the token was refused).
  constructor(token, { onUnauthorized = () => {} } = {}) {
    this.token = token;
    this.onUnauthorized = onUnauthorized;
  }

  headers(extra = {}) {
    return { Authorization: `Bearer ${this.token}`, ...extra };
  }

  async request(method, path, { json, form, headers = {}, expect = "json" } = {}) {
    const init = { method, headers: this.headers(headers), cache: "no-store" };
    if (json !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(json);
    } else if (form !== undefined) {
      init.body = form;
    }
    let reply;
    try {
      reply = await fetch(path, init);
    } catch (error) {
      throw new ApiError(0, { detail: `the console is not reachable (${error.message})` });
    }
    if (!reply.ok) {
      const body = await reply.json().catch(() => null);
      if (reply.status === 401) this.onUnauthorized(body);
      throw new ApiError(reply.status, body);
    }
    if (reply.status === 204) return null;
    return expect === "blob" ? reply.blob() : reply.json();
  }

  get(path, options) {
    return this.request("GET", path, options);
  }

  post(path, json, options = {}) {
    return this.request("POST", path, { ...options, json });
  }

  put(path, json) {
    return this.request("PUT", path, { json });
  }

  delete(path) {
    return this.request("DELETE", path);
  }

  upload(path, file) {
    const form = new FormData();
    form.append("file", file, file.name);
    return this.request("POST", path, { form });
  }
}
