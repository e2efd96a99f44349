// A minimal Foxglove WebSocket protocol client (foxglove.websocket.v1, JSON encoding) for the
// page: subscribes to every advertised channel, decodes message data, calls services.

const OP_MESSAGE_DATA = 0x01;
const OP_SERVICE_CALL_RESPONSE = 0x03;
const OP_CLIENT_SERVICE_CALL = 0x02;

export class FoxgloveConnection {
  // topics: the channels subscribed on connection (all when null); subscribe() adds more.
  constructor(url, { onMessage, onOpen, onClose, onStatus, topics = null } = {}) {
    this.topics = topics;
    this.url = url;
    this.onMessage = onMessage ?? (() => {});
    this.onOpen = onOpen ?? (() => {});
    this.onClose = onClose ?? (() => {});
    this.onStatus = onStatus ?? (() => {});
    this.channels = new Map();      // channel id -> channel
    this.subscriptions = new Map(); // subscription id -> channel
    this.services = new Map();      // service name -> service
    this.pending = new Map();       // call id -> {resolve, reject}
    this.nextSub = 1;
    this.nextCall = 1;
    this.serverInfo = null;
    this.decoder = new TextDecoder();
    this.encoder = new TextEncoder();
    this.connect();
  }

  connect() {
    const ws = new WebSocket(this.url, ['foxglove.websocket.v1']);
    ws.binaryType = 'arraybuffer';
    ws.onmessage = (ev) => (typeof ev.data === 'string' ? this.text(ev.data) : this.binary(ev.data));
    ws.onclose = () => {
      for (const p of this.pending.values()) p.reject(new Error('connection closed'));
      this.pending.clear();
      this.channels.clear();
      this.subscriptions.clear();
      this.onClose();
      setTimeout(() => this.connect(), 1000);
    };
    this.ws = ws;
  }

  text(data) {
    const m = JSON.parse(data);
    if (m.op === 'serverInfo') {
      this.serverInfo = m;
    } else if (m.op === 'advertise') {
      for (const c of m.channels) this.channels.set(c.id, c);
      for (const c of m.channels) if (!this.topics || this.topics.includes(c.topic)) this.subscribe(c.topic);
    } else if (m.op === 'advertiseServices') {
      for (const s of m.services) this.services.set(s.name, s);
      this.onOpen();
    } else if (m.op === 'status') {
      this.onStatus(m);
    } else if (m.op === 'serviceCallFailure') {
      const p = this.pending.get(m.callId);
      if (p) {
        this.pending.delete(m.callId);
        p.reject(new Error(m.message));
      }
    }
  }

  subscribe(topic) {
    const c = [...this.channels.values()].find((x) => x.topic === topic);
    if (!c || [...this.subscriptions.values()].includes(c)) return false;
    const id = this.nextSub++;
    this.subscriptions.set(id, c);
    this.ws.send(JSON.stringify({ op: 'subscribe', subscriptions: [{ id, channelId: c.id }] }));
    return true;
  }

  binary(buf) {
    const v = new DataView(buf);
    const op = v.getUint8(0);
    if (op === OP_MESSAGE_DATA) {
      const sub = v.getUint32(1, true);
      const c = this.subscriptions.get(sub);
      if (!c) return;
      const payload = JSON.parse(this.decoder.decode(new Uint8Array(buf, 13)));
      this.onMessage(c.topic, payload, Number(v.getBigUint64(5, true)));
    } else if (op === OP_SERVICE_CALL_RESPONSE) {
      const call = v.getUint32(5, true);
      const n = v.getUint32(9, true);
      const p = this.pending.get(call);
      if (!p) return;
      this.pending.delete(call);
      p.resolve(JSON.parse(this.decoder.decode(new Uint8Array(buf, 13 + n))));
    }
  }

  // Sends a control-socket request {cmd, args}; resolves with {ok, result | error}.
  request(cmd, args = {}) {
    const svc = this.services.get('/comand/request');
    if (!svc || this.ws.readyState !== WebSocket.OPEN) return Promise.reject(new Error('not connected'));
    const callId = this.nextCall++;
    const enc = this.encoder.encode('json');
    const payload = this.encoder.encode(JSON.stringify({ cmd, args }));
    const buf = new ArrayBuffer(13 + enc.length + payload.length);
    const v = new DataView(buf);
    v.setUint8(0, OP_CLIENT_SERVICE_CALL);
    v.setUint32(1, svc.id, true);
    v.setUint32(5, callId, true);
    v.setUint32(9, enc.length, true);
    new Uint8Array(buf, 13, enc.length).set(enc);
    new Uint8Array(buf, 13 + enc.length).set(payload);
    return new Promise((resolve, reject) => {
      this.pending.set(callId, { resolve, reject });
      this.ws.send(buf);
    });
  }
}
