// The text2pos page: a canvas map of one district (points coloured by class), pan and
// zoom, the answers of POST /localize drawn as ranked markers with the top-3 cells framed.
// The description as read is shown hint by hint; a person can change a hint's class,
// colour or direction or drop it, and the answers follow (POST /localize with the hints).
"use strict";
const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");
const state = {
  maps: [], map: null, points: null, view: null, answers: [], drag: null,
  labels: null, reading: null,
};

async function getJSON(url, options) {
  const response = await fetch(url, options);
  const body = await response.json().catch(() => ({ error: `HTTP ${response.status}` }));
  if (!response.ok) throw new Error(body.error || `HTTP ${response.status}`);
  return body;
}

function fit() {
  const [x0, y0, x1, y1] = state.map.extent;
  const scale = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0)) * 0.95;
  state.view = { scale, cx: (x0 + x1) / 2, cy: (y0 + y1) / 2 };
}

function toScreen(x, y) {
  const v = state.view;
  return [canvas.width / 2 + (x - v.cx) * v.scale, canvas.height / 2 - (y - v.cy) * v.scale];
}

function draw() {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!state.points || !state.view) return;
  const p = state.points;
  const size = Math.max(1, Math.min(3, state.view.scale * 0.4));
  for (let i = 0; i < p.x_dm.length; i++) {
    const [sx, sy] = toScreen(p.x_dm[i] / 10, p.y_dm[i] / 10);
    if (sx < 0 || sy < 0 || sx > canvas.width || sy > canvas.height) continue;
    ctx.fillStyle = p.colors[p.class_index[i]];
    ctx.fillRect(sx, sy, size, size);
  }
  const here = state.answers.filter((a) => a.scene === state.map.scene);
  here.filter((a) => a.rank <= 3).forEach((a) => {
    const [x0, y0] = toScreen(a.box[0], a.box[3]);
    const [x1, y1] = toScreen(a.box[2], a.box[1]);
    ctx.strokeStyle = a.rank === 1 ? "#d50000" : "#ff6d00";
    ctx.lineWidth = a.rank === 1 ? 3 : 2;
    ctx.setLineDash(a.rank === 1 ? [] : [6, 4]);
    ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
  });
  ctx.setLineDash([]);
  const best = state.answers.length ? state.answers[0].score : 1;
  [...here].reverse().forEach((a) => {
    const [sx, sy] = toScreen(a.x, a.y);
    const radius = a.rank === 1 ? 13 : 9;
    ctx.globalAlpha = Math.max(0.35, 1 - (best - a.score) * 4);
    ctx.beginPath();
    ctx.arc(sx, sy, radius, 0, 2 * Math.PI);
    ctx.fillStyle = a.rank === 1 ? "#d50000" : "#1565c0";
    ctx.fill();
    ctx.strokeStyle = "white";
    ctx.lineWidth = 2;
    ctx.stroke();
    ctx.globalAlpha = 1;
    ctx.fillStyle = "white";
    ctx.font = `bold ${a.rank === 1 ? 13 : 11}px sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText(String(a.rank), sx, sy + 0.5);
  });
}

async function showMap(scene) {
  state.map = state.maps.find((m) => m.scene === scene);
  $("map").value = scene;
  state.points = await getJSON(`/maps/${encodeURIComponent(scene)}/points`);
  fit();
  legend();
  draw();
}

function legend() {
  const box = $("legend");
  box.innerHTML = "";
  Object.entries(state.points.classes).forEach(([index, name]) => {
    const item = document.createElement("span");
    item.style.setProperty("--c", state.points.colors[index]);
    item.textContent = name;
    box.appendChild(item);
  });
}

function status(text, error = false) {
  $("status").textContent = text;
  $("status").className = error ? "error" : "";
}

// hints: null reads the text anew; a list localizes the reading as corrected
async function submit(hints = null) {
  const text = hints ? state.reading.text : $("text").value;
  status("localizing…");
  try {
    const request = { text, k: Number($("k").value), heading: $("heading").value || null };
    if (hints) request.hints = hints;
    const result = await getJSON("/localize", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(request),
    });
    state.reading = { text, hints: result.hints, corrected: Boolean(hints) };
    showReading(text, result);
    // the map of the best answer loads first so that the list, the status and the drawing
    // change together: a page (or a test) never sees answers without their map
    const top = result.answers[0];
    if (top.scene !== state.map.scene) await showMap(top.scene);
    state.answers = result.answers;
    listAnswers();
    state.view = { ...state.view, cx: top.x, cy: top.y, scale: Math.max(state.view.scale, 4) };
    const second = result.answers[1];
    const margin = second ? ` (next best ${second.score.toFixed(3)})` : "";
    const sure = top.p_within ? `${sureness(top)}, ` : "";
    const read = hints ? "as corrected" : "read";
    status(
      `Best guess: x ${top.x.toFixed(1)} m, y ${top.y.toFixed(1)} m in ${top.scene}, ` +
        `${sure}score ${top.score.toFixed(3)}${margin}; ${result.hints.length} hints ${read}.`
    );
    draw();
  } catch (error) {
    state.answers = [];
    listAnswers();
    if (!hints) $("understood").innerHTML = "";
    status(error.message, true);
    draw();
  }
}

// The description as read: the text with each object mention marked (and what it was read
// as in its tooltip) and the skipped words struck through, then one line per hint.
function showReading(text, result) {
  const box = $("understood");
  box.innerHTML = "";
  const marks = [
    ...result.hints.map((h) => ({ start: h.span[0], end: h.span[1], hint: h })),
    ...result.skipped.map((w) => ({ start: w.span[0], end: w.span[1], hint: null })),
  ].sort((a, b) => a.start - b.start);
  const line = document.createElement("p");
  line.className = "read-text";
  let at = 0;
  marks.forEach((m) => {
    if (m.start < at) return;
    line.appendChild(document.createTextNode(text.slice(at, m.start)));
    const span = document.createElement(m.hint ? "mark" : "s");
    span.textContent = text.slice(m.start, m.end);
    span.title = m.hint ? describeHint(m.hint) : "skipped: not understood";
    line.appendChild(span);
    at = m.end;
  });
  line.appendChild(document.createTextNode(text.slice(at)));
  box.appendChild(line);
  const list = document.createElement("ul");
  list.className = "hints";
  result.hints.forEach((h, i) => {
    const item = document.createElement("li");
    item.className = "hint";
    const said = document.createElement("span");
    said.className = "said";
    said.textContent = `"${h.text}": ${describeHint(h)}`;
    item.appendChild(said);
    if (h.warning) {
      const note = document.createElement("em");
      note.textContent = ` (${h.warning})`;
      item.appendChild(note);
    }
    if (state.labels) item.appendChild(hintEditor(h, i));
    list.appendChild(item);
  });
  result.warnings.forEach((w) => {
    const item = document.createElement("li");
    item.className = "warning";
    item.textContent = w;
    list.appendChild(item);
  });
  box.appendChild(list);
}

// A hint's class, colour and direction as selects, and a button to drop it: any change
// localizes the corrected hints at once.
function hintEditor(h, i) {
  const box = document.createElement("span");
  box.className = "edit";
  const choose = (name, options, value) => {
    const select = document.createElement("select");
    select.name = name;
    select.title = `change the ${name}`;
    options.forEach(([v, label]) => select.add(new Option(label, v)));
    select.value = value;
    select.onchange = () => correct(i, { [name]: select.value || null });
    box.appendChild(select);
  };
  const L = state.labels;
  choose("class", L.classes.map((c) => [c, c]), h.class);
  choose("color", [["", "no colour"], ...L.colors.map((c) => [c, c])], h.color || "");
  choose("relation", [["", "near it"], ...L.relations.map((r) =>
    [r, r === "on-top" ? "on it" : `${r} of it`])], h.relation || "");
  const drop = document.createElement("button");
  drop.type = "button";
  drop.className = "drop";
  drop.title = "drop this hint";
  drop.textContent = "×";
  drop.onclick = () => correct(i, null);
  box.appendChild(drop);
  return box;
}

function correct(i, change) {
  const hints = state.reading.hints
    .map((h, j) => (j !== i ? h : change === null ? null : { ...h, ...change }))
    .filter((h) => h !== null)
    .map((h) => ({ span: h.span, text: h.text, class: h.class, color: h.color,
      relation: h.relation, distance_m: h.distance_m }));
  submit(hints);
}

function describeHint(h) {
  const thing = `${h.color ? h.color + " " : ""}${h.class}`;
  const where = h.relation === "on-top" ? "standing on it"
    : h.relation ? `${h.relation} of it` : "near it (no direction)";
  const distance = h.distance_m === null ? "" : `, ${h.distance_m} m`;
  return `${thing}; you are ${where}${distance}`;
}

// "73 % within 10 m": the answer's probability at the calibration's largest distance
function sureness(a) {
  const distances = Object.keys(a.p_within).sort((x, y) => Number(x) - Number(y));
  const d = distances[distances.length - 1];
  return `${Math.round(100 * a.p_within[d])} % within ${d} m`;
}

function listAnswers() {
  const list = $("answers");
  list.innerHTML = "";
  const best = state.answers.length ? state.answers[0].score : 1;
  state.answers.forEach((a) => {
    const item = document.createElement("li");
    item.className = a.rank === 1 ? "top answer" : "answer";
    const sure = a.p_within ? ` · ${sureness(a)}` : "";
    item.textContent = `${a.x.toFixed(1)}, ${a.y.toFixed(1)} m${sure} · cell ${a.cell_id} · score ${a.score.toFixed(3)}`;
    const bar = document.createElement("span");
    bar.className = "bar";
    bar.style.width = `${Math.max(4, 60 * (1 - (best - a.score) * 4))}px`;
    item.appendChild(bar);
    item.onclick = async () => {
      if (a.scene !== state.map.scene) await showMap(a.scene);
      state.view = { ...state.view, cx: a.x, cy: a.y };
      draw();
    };
    list.appendChild(item);
  });
}

canvas.addEventListener("mousedown", (e) => {
  state.drag = { x: e.clientX, y: e.clientY };
  canvas.style.cursor = "grabbing";
});
window.addEventListener("mouseup", () => {
  state.drag = null;
  canvas.style.cursor = "grab";
});
window.addEventListener("mousemove", (e) => {
  if (!state.drag || !state.view) return;
  const ratio = canvas.width / canvas.getBoundingClientRect().width;
  state.view.cx -= ((e.clientX - state.drag.x) * ratio) / state.view.scale;
  state.view.cy += ((e.clientY - state.drag.y) * ratio) / state.view.scale;
  state.drag = { x: e.clientX, y: e.clientY };
  draw();
});
canvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  if (!state.view) return;
  state.view.scale *= e.deltaY < 0 ? 1.2 : 1 / 1.2;
  draw();
}, { passive: false });

$("submit").onclick = () => submit();
$("reset").onclick = () => { fit(); draw(); };
$("map").onchange = (e) => showMap(e.target.value);
$("example").onchange = (e) => { if (e.target.value) $("text").value = e.target.value; };

(async function start() {
  try {
    state.labels = await getJSON("/labels");
    state.maps = (await getJSON("/maps")).maps;
    state.maps.forEach((m) => $("map").add(new Option(`${m.scene} (${m.num_cells} cells)`, m.scene)));
    (await getJSON("/examples")).examples.forEach((text) => $("example").add(new Option(text.slice(0, 70) + "…", text)));
    await showMap(state.maps[0].scene);
    status("Ready: pick an example or type a description.");
  } catch (error) {
    status(`could not load the map: ${error.message}`, true);
  }
})();
