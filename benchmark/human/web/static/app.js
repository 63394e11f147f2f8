// acord-bench's browser study: the page draws what the session sends (a screen: a message,
// a form, the preset menu or the live session) and sends back the controls' state and the
// person's replies. The physics runs in the acord-bench process; see
// acord_bench/human/web/server.py for the messages.
"use strict";

const KEY = new URLSearchParams(location.search).get("key") || "";
const JOYSTICK_REST = 0.05;
let ws = null;
let screen = null;        // the screen shown now
let paper = null;         // the live session's paper: canvases, image data, pending paint
let controls = null;      // the live session's controls and their state
const held = new Set();   // arrow keys held down
let pollTimer = null;
let myClient = null;      // this page's number on the server (its "hello")

// ---- small helpers ---------------------------------------------------------------------
function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") node.className = v;
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : v);
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined || child === false) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}
function paragraphs(text) {
  return String(text || "").split(/\n\s*\n/).filter((t) => t.trim())
    .map((t) => el("p", {}, t.replace(/\s*\n\s*/g, " ")));
}
function send(obj) { if (ws && ws.readyState === 1) ws.send(JSON.stringify(obj)); }
function reply(action, data) {
  send({type: "reply", screen: screen ? screen.id : -1, action, data});
}
function main() { return document.getElementById("main"); }
function setText(id, text) {
  const node = document.getElementById(id);
  if (node) node.textContent = text || "";
}

// ---- the connection --------------------------------------------------------------------
function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  ws = new WebSocket(`${proto}//${location.host}/ws?key=${encodeURIComponent(KEY)}`);
  ws.onopen = () => setLink(true);
  ws.onclose = () => { setLink(false); setTimeout(recheck, 1000); };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "screen") render(msg.screen);
    else if (msg.type === "frame") { if (paper) loadPaper(msg.png); }
    else if (msg.type === "tick") tick(msg);
    else if (msg.type === "hello") hello(msg);
    else if (msg.type === "clock") {
      setText("rate", "\u00b7 " + msg.text.trim().replace(/\s{3,}/g, " \u00b7 ").replace(/\s+/g, " "));
    }
    else if (msg.type === "warn") setText("warn", msg.text);
    else if (msg.type === "ended") setText("banner", "Finished: saving the painting...");
  };
}
// A lost connection: try again, unless the server answers but refuses this page's key (the
// study was started again with a new link): then say so, rather than reconnecting forever.
async function recheck() {
  try {
    const got = await fetch(`/?key=${encodeURIComponent(KEY)}`, {cache: "no-store"});
    if (got.status === 403) { linkEnded(); return; }
  } catch (err) { /* the server is not answering (yet): try again */ }
  connect();
}
function linkEnded() {
  const link = document.getElementById("link");
  link.textContent = "this link has ended";
  link.classList.add("down");
  render({id: -1, kind: "message", title: "This link has ended",
          text: "The study on this computer was started again with a new link. Please ask " +
                "the researcher for the new link; nothing you gave so far is lost."});
}
function setLink(up) {
  const link = document.getElementById("link");
  link.textContent = up ? "connected" : "connection lost: reconnecting...";
  link.classList.toggle("down", !up);
}

// ---- screens -----------------------------------------------------------------------------
function render(s) {
  const same = screen && paper && s.kind === "session" && screen.kind === "session" &&
    s.session === screen.session;
  // The same form again, without new problems to mark (a reconnect, to this server or to a
  // resumed study's on the same link): what the person has typed stays.
  const sameForm = screen && s.kind === "form" && screen.kind === "form" &&
    s.form.id === screen.form.id && s.form.about === screen.form.about &&
    (s.id === screen.id || !Object.keys(s.errors || {}).length) &&
    document.getElementById(`form-${s.form.id}`);
  screen = s;
  if (sameForm) {
    const submit = document.getElementById("submit");
    if (submit) submit.disabled = false;  // a reply sent as the link broke may be lost
    return;
  }
  // what the page shows, for the experimenter's tools and the tests
  document.body.dataset.screenId = String(s.id);
  document.body.dataset.kind = s.kind;
  document.body.dataset.state = s.state || "";
  document.getElementById("heading").textContent = s.heading || "";
  if (same) { updateSession(s); return; }
  paper = null;
  controls = null;
  const root = main();
  root.replaceChildren();
  if (s.kind === "form") root.append(formScreen(s));
  else if (s.kind === "menu") root.append(menuScreen(s));
  else if (s.kind === "session") { root.append(sessionScreen(s)); updateSession(s); }
  else root.append(messageScreen(s));
  window.scrollTo(0, 0);
}

function messageScreen(s) {
  return el("section", {class: "card", "data-screen": s.kind},
    el("h1", {}, s.title || ""),
    paragraphs(s.text),
    s.lines ? el("ul", {}, s.lines.map((line) => el("li", {}, line))) : null,
    s.button ? el("div", {class: "actions"},
      el("button", {class: "primary", id: "continue",
                    onclick: (ev) => { ev.target.disabled = true; reply("continue", null); }},
         s.button)) : null);
}

// ---- forms (from the questionnaire file) ------------------------------------------------
function formScreen(s) {
  const form = s.form;
  const errors = s.errors || {};
  const old = s.data || {};
  const node = el("form", {class: "card", id: `form-${form.id}`, "data-screen": "form",
                           novalidate: true});
  node.append(el("h1", {}, form.title));
  if (form.about) node.append(el("p", {class: "about"}, `About ${form.about}`));
  if (form.intro) node.append(el("div", {class: "intro"}, paragraphs(form.intro)));
  const count = Object.keys(errors).length;
  if (count) {
    node.append(el("p", {class: "problems", role: "alert"},
      count === 1 ? "One answer needs your attention (marked below)."
                  : `${count} answers need your attention (marked below).`));
  }
  const readers = [];
  for (const item of form.items) {
    const box = el("div", {class: "item" + (errors[item.id] ? " bad" : ""),
                           id: `item-${item.id}`, "data-kind": item.kind});
    box.append(el("div", {class: "q"}, item.text,
      item.required ? null : el("span", {class: "opt"}, " (optional)")));
    readers.push([item.id, field(item, box, old[item.id])]);
    if (errors[item.id]) box.append(el("div", {class: "err"}, errors[item.id]));
    node.append(box);
  }
  const submit = el("button", {class: "primary", type: "submit", id: "submit"},
                    s.button || "Continue");
  node.append(el("div", {class: "actions"}, submit));
  node.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const answers = {};
    for (const [id, read] of readers) answers[id] = read();
    submit.disabled = true;
    reply("submit", answers);
  });
  return node;
}

function field(item, box, old) {
  const name = `f-${item.id}`;
  if (item.kind === "likert") {
    const n = item.labels.length;
    const row = el("div", {class: "likert",
                           style: `grid-template-columns: repeat(${n}, minmax(0, 1fr))`});
    item.labels.forEach((label, i) => {
      const input = el("input", {type: "radio", name, value: String(i + 1),
                                 checked: String(old) === String(i + 1)});
      row.append(el("label", {}, input, label));
    });
    box.append(row);
    return () => { const c = box.querySelector(`input[name="${name}"]:checked`);
                   return c ? Number(c.value) : null; };
  }
  if (item.kind === "tlx") {
    const set = old !== undefined && old !== null && old !== "";
    const range = el("input", {type: "range", name, min: item.min, max: item.max,
                               step: item.step, value: set ? old : (item.min + item.max) / 2,
                               "aria-label": item.text});
    const value = el("span", {class: "value"}, set ? String(old) : "not set");
    const row = el("div", {class: "tlx" + (set ? "" : " unset")},
      el("span", {class: "anchor"}, item.labels[0]), range,
      el("span", {class: "anchor"}, item.labels[1]), value);
    let touched = set;
    const mark = () => { touched = true; row.classList.remove("unset");
                         value.textContent = range.value; };
    range.addEventListener("input", mark);
    range.addEventListener("change", mark);
    box.append(row);
    return () => (touched ? Number(range.value) : null);
  }
  if (item.kind === "number") {
    const input = el("input", {type: "number", name, min: item.min, max: item.max,
                               step: item.integer ? 1 : "any",
                               value: old === undefined || old === null ? null : old});
    box.append(input);
    return () => (input.value.trim() === "" ? null : input.value.trim());
  }
  if (item.kind === "choice") {
    const list = el("div", {class: "choices"});
    for (const option of item.options) {
      list.append(el("label", {}, el("input", {type: "radio", name, value: option,
                                               checked: old === option}), option));
    }
    box.append(list);
    return () => { const c = box.querySelector(`input[name="${name}"]:checked`);
                   return c ? c.value : null; };
  }
  if (item.kind === "text") {
    const area = el("textarea", {name, maxlength: item.max_length || 2000});
    area.value = typeof old === "string" ? old : "";
    box.append(area);
    return () => area.value;
  }
  if (item.kind === "ranking") {
    const ranked = item.ranked;  // [{value, label}]
    const n = ranked.length;
    const head = el("tr", {}, el("th", {}, ""),
      Array.from({length: n}, (_, r) => el("th", {}, r === 0 ? "1 (best)" : String(r + 1))));
    const rows = ranked.map((opt) => el("tr", {"data-option": opt.value},
      el("td", {}, opt.label),
      Array.from({length: n}, (_, r) => el("td", {},
        el("input", {type: "radio", name: `${name}-${opt.value}`, value: String(r + 1),
                     "aria-label": `${opt.label}: rank ${r + 1}`,
                     checked: old && String(old[opt.value]) === String(r + 1)})))));
    box.append(el("table", {class: "ranking"}, el("thead", {}, head), el("tbody", {}, rows)));
    return () => {
      const out = {};
      for (const opt of ranked) {
        const c = box.querySelector(`input[name="${name}-${opt.value}"]:checked`);
        if (c) out[opt.value] = Number(c.value);
      }
      return out;
    };
  }
  box.append(el("div", {class: "err"}, `unknown item kind ${item.kind}`));
  return () => null;
}

// ---- the preset menu ----------------------------------------------------------------------
function menuScreen(s) {
  const grid = el("div", {class: "presets"});
  s.options.forEach((opt, i) => {
    grid.append(el("button", {class: "preset", type: "button", id: `preset-${i + 1}`,
                              onclick: () => {
                                for (const b of grid.querySelectorAll("button")) b.disabled = true;
                                reply("choose", i);
                              }},
      el("img", {src: opt.picture, alt: `${opt.name}: example painting`}),
      el("span", {class: "name"}, `${i + 1}. ${opt.name.replace(/-/g, " ")}`),
      el("span", {class: "style"}, `press ${opt.press_mm.toFixed(1)} mm, ` +
                                   `pitch ${Math.round(opt.pitch_deg)}\u00b0`)));
  });
  return el("section", {class: "card", "data-screen": "menu"},
    el("h1", {}, "Choose a painting style"),
    el("p", {class: "instructions"}, s.instructions),
    (s.errors && s.errors.choice) ? el("p", {class: "problems"}, s.errors.choice) : null,
    grid);
}

// ---- the live session ---------------------------------------------------------------------
function sessionScreen(s) {
  const spec = s.canvas;
  const paint = el("canvas", {width: spec.cols, height: spec.rows, id: "paint"});
  const over = el("canvas", {width: spec.cols * 2, height: spec.rows * 2, id: "brush"});
  paper = {spec, paint, over, ctx: paint.getContext("2d", {willReadFrequently: true}), octx: over.getContext("2d"),
           data: null, loading: false, pending: [], brush: null, synced: false};
  loadPaper(spec.png);

  const side = el("div", {class: "side"});
  side.append(el("h1", {}, s.title || "Paint with the robot"));
  side.append(el("p", {class: "instructions"}, s.instructions));
  controls = {kind: s.input_kind, values: [0, 0], device: ""};
  if (s.input_kind === "sliders") side.append(sliders(s));
  if (s.input_kind === "joystick") side.append(stick());
  if (s.chosen) side.append(el("p", {class: "chosen"}, `Your style: ${s.chosen}`));
  const status = el("div", {class: "status", id: "status"}, "The brush is ready.");
  const bar = el("div", {class: "progress"}, el("div", {id: "progress-fill"}));
  const clock = el("div", {class: "clock"}, el("span", {id: "clock"}, ""), " ",
                   el("span", {id: "rate"}, ""));
  const warn = el("div", {class: "warn", id: "warn", role: "status"}, "");
  const elsewhere = el("div", {class: "warn", id: "elsewhere", role: "status"}, "");
  const banner = el("div", {class: "banner", id: "banner"}, "");
  const start = el("button", {class: "primary", id: "start",
                              onclick: (ev) => { ev.target.disabled = true; reply("start", null); }},
                   "Start painting");
  const next = el("button", {class: "primary", id: "continue",
                             onclick: (ev) => { ev.target.disabled = true; reply("continue", null); }},
                  "Continue");
  side.append(banner, el("div", {class: "actions", id: "start-box"}, start),
              el("div", {class: "actions", id: "next-box"}, next), status, bar, clock,
              warn, elsewhere);
  const node = el("section", {class: "card session", "data-screen": "session"},
    el("div", {class: "paper"}, paint, over), side);
  startPolling();
  if (s.status) queueMicrotask(() => showStatus(s.status));  // once the node is on the page
  return node;
}

// The status lines: the style asked for (where an intent asks one) and the style painted.
function showStatus(text) {
  const status = document.getElementById("status");
  if (!status) return;
  status.replaceChildren();
  const parts = String(text || "").split("   |   ");
  parts.forEach((part, i) => {
    status.append(el("div", {class: parts.length > 1 && i === 0 ? "asked" : ""}, part));
  });
}

function updateSession(s) {
  const ready = s.state === "ready";
  const finished = s.state === "finished";
  const box = document.getElementById("start-box");
  if (box) box.style.display = ready ? "" : "none";
  const next = document.getElementById("next-box");
  if (next) next.style.display = finished ? "" : "none";
  const banner = document.getElementById("banner");
  if (banner) {
    banner.textContent = ready ? "Set the controls as you like, then press Start."
      : s.state === "running" ? "Painting: the session runs now."
      : finished ? (s.ended ? `The robot stopped before the end: ${s.ended}. ` +
                                "This painting is recorded as it is."
                              : "Finished: this painting is recorded.") : "";
  }
  for (const id of ["k1", "k2"]) {
    const range = document.getElementById(id);
    if (range) range.disabled = finished;
  }
}

function sliders(s) {
  const box = el("div", {});
  const start = Number(s.slider_start);
  controls.values = [start, start];
  const specs = [["k1", "k1: press", "light", "heavy"], ["k2", "k2: pitch", "upright", "tilted"]];
  specs.forEach(([id, label, lo, hi], j) => {
    const readout = el("span", {id: `${id}-value`}, start.toFixed(2));
    // steps of 0.01: the arrow keys move a slider a visible amount (0.001 took 20 presses
    // for 0.02); a drag with the mouse still sets any of 101 positions
    const range = el("input", {type: "range", id, min: 0, max: 1, step: 0.01,
                               value: start, "aria-label": label});
    range.addEventListener("input", () => {
      controls.values[j] = Number(range.value);
      controls.touched = true;
      readout.textContent = Number(range.value).toFixed(2);
      sendInput(true);
    });
    box.append(el("div", {class: "slider"}, el("label", {for: id}, label, readout), range,
                  el("div", {class: "ends"}, el("span", {}, lo), el("span", {}, hi))));
  });
  controls.device = "sliders";
  return box;
}

function stick() {
  const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  svg.setAttribute("width", "170");
  svg.setAttribute("height", "150");
  svg.setAttribute("viewBox", "-85 -75 170 150");
  svg.innerHTML = '<circle r="52" fill="#f3f1ea" stroke="#9aa6c4" stroke-width="2"/>' +
    '<line x1="-52" y1="0" x2="52" y2="0" stroke="#d9d6cc"/>' +
    '<line x1="0" y1="-52" x2="0" y2="52" stroke="#d9d6cc"/>' +
    '<g font-size="11" fill="#5b5e66" text-anchor="middle">' +
    '<text x="0" y="-60">press in</text><text x="0" y="70">lift</text>' +
    '<text x="-68" y="4">\u2212 tilt</text><text x="68" y="4">tilt +</text></g>' +
    '<circle id="knob" r="11" fill="#1f2d50"/>';
  const device = el("div", {class: "device", id: "device"},
    "Arrow keys: ", el("kbd", {}, "\u2191"), " ", el("kbd", {}, "\u2193"),
    " press in / lift, ", el("kbd", {}, "\u2192"), " ", el("kbd", {}, "\u2190"),
    " tilt more / less. A gamepad's left stick works too: move it once to connect it.");
  return el("div", {class: "stick"}, svg, device);
}

function readStick() {
  let pad = null;
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  for (const p of pads || []) { if (p && p.connected !== false && p.axes.length >= 2) { pad = p; break; } }
  const keys = [(held.has("ArrowUp") ? 1 : 0) - (held.has("ArrowDown") ? 1 : 0),
                (held.has("ArrowRight") ? 1 : 0) - (held.has("ArrowLeft") ? 1 : 0)];
  if (pad) {
    const a = [-pad.axes[1], pad.axes[0]].map((v) => Math.max(-1, Math.min(1, Number(v) || 0)));
    if (Math.abs(a[0]) > JOYSTICK_REST || Math.abs(a[1]) > JOYSTICK_REST ||
        (keys[0] === 0 && keys[1] === 0)) {
      if (Math.abs(a[0]) > JOYSTICK_REST || Math.abs(a[1]) > JOYSTICK_REST) {
        controls.touched = true;
      }
      return {values: a, device: `gamepad: ${pad.id}`};
    }
  }
  return {values: keys, device: "keys"};
}

// ``moved``: the person moved this page's controls (a slider dragged, a stick or key off
// rest): the page that moved them last holds the controls; the others' state is not taken.
function sendInput(moved) {
  if (!controls || !screen || screen.kind !== "session") return;
  send({type: "input", values: controls.values, device: controls.device, moved: !!moved});
  document.body.dataset.input = JSON.stringify(controls.values);
}

// the sliders where the session has them (a page opened or reloaded, or another page's)
function syncSliders(values) {
  if (!controls || controls.kind !== "sliders" || !Array.isArray(values)) return;
  ["k1", "k2"].forEach((id, j) => {
    const range = document.getElementById(id);
    if (range) { range.value = values[j]; controls.values[j] = Number(values[j]); }
    const out = document.getElementById(`${id}-value`);
    if (out) out.textContent = Number(values[j]).toFixed(2);
  });
}

// the server's word on connecting: this page's number, and the controls' state it holds
// (a page reloaded before the start shows the sliders where they were set, not at 0.50)
function hello(msg) {
  myClient = msg.client;
  if (msg.input && controls && !controls.touched) syncSliders(msg.input);
}

function startPolling() {
  if (pollTimer) clearInterval(pollTimer);
  pollTimer = setInterval(() => {
    if (!controls || !screen || screen.kind !== "session") {
      clearInterval(pollTimer); pollTimer = null; return;
    }
    if (controls.kind === "joystick") {
      const got = readStick();
      controls.values = got.values;
      controls.device = got.device;
      const knob = document.getElementById("knob");
      if (knob) {
        knob.setAttribute("cx", String(40 * got.values[1]));
        knob.setAttribute("cy", String(-40 * got.values[0]));
      }
      const device = document.getElementById("device");
      if (device && got.device !== "keys") device.textContent = `Using the ${got.device}.`;
    }
    // Only a page whose controls a person has used sends them: a second page open on the
    // link (an experimenter watching) used to send its idle controls every 50 ms, over the
    // participant's. A page reloaded mid-session sends nothing until it is used: the
    // sliders stay where the session has them, a joystick falls back to rest.
    if ((controls.kind === "joystick" || controls.kind === "sliders") && controls.touched) {
      const off = controls.kind === "joystick" &&
        controls.values.some((v) => Math.abs(v) > JOYSTICK_REST);
      sendInput(off);
    }
  }, 50);
}

// the paper: the whole painting as a PNG, then only the new paint (pixel indices)
function loadPaper(png) {
  const p = paper;
  p.loading = true;
  const img = new Image();
  img.onload = () => {
    if (paper !== p) return;
    p.ctx.drawImage(img, 0, 0);
    p.data = p.ctx.getImageData(0, 0, p.spec.cols, p.spec.rows);
    p.loading = false;
    const pending = p.pending;
    p.pending = [];
    for (const b64 of pending) applyPaint(b64);
  };
  img.src = png;
}

function applyPaint(b64) {
  const p = paper;
  if (!p) return;
  if (p.loading || !p.data) { p.pending.push(b64); return; }
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const view = new DataView(bytes.buffer);
  const px = p.data.data;
  const ink = p.spec.colors.ink;
  const a = p.spec.colors.ink_alpha;
  for (let i = 0; i + 4 <= bytes.length; i += 4) {
    const at = view.getUint32(i, true) * 4;
    for (let c = 0; c < 3; c++) px[at + c] = (1 - a) * px[at + c] + a * ink[c];
  }
  p.ctx.putImageData(p.data, 0, 0);
}

function drawBrush(msg) {
  const p = paper;
  const g = p.octx;
  const s = 2;  // the overlay's pixels per canvas pixel
  g.clearRect(0, 0, p.over.width, p.over.height);
  const x = msg.brush[1] * s;
  const y = msg.brush[0] * s;
  // the handle leans toward the robot (down the page) with positive pitch
  const rad = (msg.pitch_deg * Math.PI) / 180;
  const lean = 70 * Math.sin(rad) * s;
  g.lineCap = "round";
  g.strokeStyle = "rgba(120, 72, 30, 0.85)";
  g.lineWidth = 5 * s;
  g.beginPath(); g.moveTo(x, y); g.lineTo(x, y + lean); g.stroke();
  g.beginPath();
  g.arc(x, y, 8 * s, 0, 2 * Math.PI);
  g.fillStyle = msg.touching ? "rgba(31, 45, 80, 0.35)" : "rgba(255, 255, 255, 0.5)";
  g.fill();
  g.lineWidth = 1.5 * s;
  g.strokeStyle = msg.touching ? "#1f2d50" : "#6b7280";
  g.stroke();
  g.beginPath();
  g.arc(x, y, 1.5 * s, 0, 2 * Math.PI);
  g.fillStyle = "#1f2d50";
  g.fill();
}

function tick(msg) {
  if (!paper) return;
  if (msg.paint) applyPaint(msg.paint);
  drawBrush(msg);
  // another page holds the controls (the last one moved): this one shows their state and
  // sends nothing until the person here moves them
  const other = msg.holder !== undefined && msg.holder !== null && myClient !== null &&
    msg.holder !== myClient;
  if (other && controls) controls.touched = false;
  setText("elsewhere", other ? "The controls are in use in another window: move them " +
          "here to take them over." : "");
  if ((other || !paper.synced) && msg.input && controls && !controls.touched) {
    // a page opened mid-session takes the sliders where the session has them
    syncSliders(msg.input);
  }
  paper.synced = true;
  showStatus(msg.status);
  const fill = document.getElementById("progress-fill");
  if (fill) fill.style.width = `${Math.round(100 * msg.progress)}%`;
  setText("clock", `${Math.round(100 * msg.progress)} % of the shape`);
}

// ---- the arrow keys ------------------------------------------------------------------------
const ARROWS = new Set(["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"]);
window.addEventListener("keydown", (ev) => {
  if (!ARROWS.has(ev.key) || !controls || controls.kind !== "joystick") return;
  held.add(ev.key);
  if (controls) controls.touched = true;
  ev.preventDefault();
});
window.addEventListener("keyup", (ev) => { if (ARROWS.has(ev.key)) held.delete(ev.key); });
window.addEventListener("blur", () => held.clear());

connect();
