// The gateway's API over its WebSocket (/api): one braccio.v1.ClientMessage or ServerMessage
// per binary WebSocket message, the same messages as the TCP API. The types are static code,
// vendor/api.js, made by scripts/web-deps with protobufjs-cli's pbjs from
// proto/braccio/v1/api.proto (the one source), on protobuf.js's minimal runtime: no eval, which
// the page's Content-Security-Policy refuses (protobuf.js's reflection makes its coders with it).
// What static code leaves out, the .proto's options, comes from vendor/api.json (pbjs's JSON
// descriptor of the same file), read as plain data.

const PROTOCOL_VERSION = 1;  // Hello.protocol_version: the version of api.proto this page speaks

export async function loadApiTypes() {
  let api;
  let descriptor;
  try {
    api = await import('../vendor/api.js');
  } catch (e) {
    throw new Error(`vendor/api.js: ${e.message} (run scripts/web-deps to make it)`);
  }
  try {
    const r = await fetch(new URL('../vendor/api.json', import.meta.url));
    if (!r.ok) throw new Error(`HTTP ${r.status}`);
    descriptor = await r.json();
  } catch (e) {
    throw new Error(`vendor/api.json: ${e.message} (run scripts/web-deps to make it)`);
  }
  return {
    ClientMessage: api.braccio.v1.ClientMessage,
    ServerMessage: api.braccio.v1.ServerMessage,
    roles: requestRoles(descriptor.nested.braccio.nested.v1.nested),
  };
}

// {needs: {submit_job: 'ROLE_OPERATOR', ...}, rank: {ROLE_OBSERVER: 1, ...}}: the role each
// request (a member of ClientMessage.body) needs, its needs_role in api.proto, and the Role
// enum's numbers, which rank the roles (api.proto says so; the gateway's tests hold it).
function requestRoles(v1) {
  const {fields, oneofs} = v1.ClientMessage;
  const needs = {};
  for (const request of oneofs.body.oneof) {
    // pbjs keys an option as the .proto spells it: (needs_role) or (braccio.v1.needs_role).
    const options = fields[request].options ?? {};
    const key = Object.keys(options).find((k) => /^\((braccio\.v1\.)?needs_role\)$/.test(k));
    if (!key) throw new Error(`api.proto: ClientMessage.${request} has no needs_role`);
    needs[request] = options[key];
  }
  return {needs, rank: v1.Role.values};
}

// Plain objects: enums by name, 64-bit integers as numbers (ids and counters stay far below
// 2^53), every field present with its default, and `body` naming the oneof that is set.
const TO_OBJECT = {
  enums: String,
  longs: Number,
  defaults: true,
  arrays: true,
  oneofs: true
};

// Events: "welcome" (Welcome), "telemetry", "job_event", "goodbye" (Goodbye), "error" (a pushed
// Error), "state" ({connected, reason}).
export class GatewayConnection extends EventTarget {
  constructor(types, clientName) {
    super();
    this.types = types;
    this.clientName = clientName;
    this.nextRequestId = 1;
    this.pending = new Map();
    this.socket = null;
    this.welcome = null;
  }

  get connected() {
    return this.welcome !== null && this.socket?.readyState === WebSocket.OPEN;
  }

  // Opens the WebSocket and says Hello; resolves with the Welcome.
  connect(url, token = '') {
    return new Promise((resolve, reject) => {
      const socket = new WebSocket(url);
      socket.binaryType = 'arraybuffer';
      this.socket = socket;
      let goodbye = null;
      socket.onopen = () => {
        this.request(
                {hello: {client_name: this.clientName, token, protocol_version: PROTOCOL_VERSION}})
            .then((reply) => {
              if (reply.body !== 'welcome') {
                reject(new Error(`Hello refused: ${reply.error?.message ?? reply.body}`));
                socket.close();
                return;
              }
              this.welcome = reply.welcome;
              this.dispatchEvent(new CustomEvent('welcome', {detail: reply.welcome}));
              this.dispatchEvent(new CustomEvent('state', {detail: {connected: true}}));
              resolve(reply.welcome);
            })
            .catch(reject);
      };
      socket.onmessage = (event) => {
        let message;
        try {
          message = this.types.ServerMessage.toObject(
              this.types.ServerMessage.decode(new Uint8Array(event.data)),
              TO_OBJECT,
          );
        } catch (e) {
          console.error('undecodable ServerMessage', e);
          return;
        }
        if (message.body === 'goodbye') goodbye = message.goodbye;
        const waiting = message.request_id !== 0 && this.pending.get(message.request_id);
        if (waiting) {
          this.pending.delete(message.request_id);
          waiting.resolve(message);
          return;
        }
        this.dispatchEvent(new CustomEvent(message.body, {detail: message[message.body]}));
      };
      socket.onclose = (event) => {
        const reason = goodbye ?
            `${goodbye.reason.code}: ${goodbye.reason.message}` :
            `connection closed (code ${event.code}${event.reason ? ', ' + event.reason : ''})`;
        for (const waiting of this.pending.values()) waiting.reject(new Error(reason));
        this.pending.clear();
        const wasWelcomed = this.welcome !== null;
        this.welcome = null;
        this.dispatchEvent(new CustomEvent('state', {detail: {connected: false, reason}}));
        if (!wasWelcomed) reject(new Error(reason));
      };
    });
  }

  // Sends one ClientMessage body ({submit_job: {...}} etc.); resolves with the ServerMessage
  // answering it (matched by request_id, as the API says: answers may come out of order).
  request(body) {
    if (!this.socket || this.socket.readyState !== WebSocket.OPEN)
      return Promise.reject(new Error('not connected to the gateway'));
    const request_id = this.nextRequestId++;
    const {ClientMessage} = this.types;
    const message = ClientMessage.fromObject({request_id, ...body});
    const bytes = ClientMessage.encode(message).finish();
    return new Promise((resolve, reject) => {
      this.pending.set(request_id, {resolve, reject});
      this.socket.send(bytes);
    });
  }
}
