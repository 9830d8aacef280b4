// wakeup edit: correct keypoints, mask, body labels and pose over the photo (vanilla JS).
// All coordinates sent to the server are full-resolution photo pixels.
"use strict";

const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");
const editor = { state: null, scale: 1, images: {}, selected: null, drag: null, stroke: null,
  busy: false, poseVersion: 0 };
window.wakeupEditor = editor;

function status(text, error = false) {
  $("status").textContent = text;
  $("status").className = error ? "error" : "";
}

async function api(path, body) {
  const res = await fetch(path, body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  const doc = await res.json();
  if (!res.ok) throw new Error(doc.error || res.statusText);
  if (doc.state) setState(doc.state);
  return doc;
}

function loadImage(name) {
  return new Promise((resolve) => {
    const img = new Image();
    img.onload = () => { editor.images[name] = img; resolve(img); };
    img.onerror = () => { delete editor.images[name]; resolve(null); };
    img.src = `/api/${name}?t=${Date.now()}`;
  });
}

const tool = () => document.querySelector("input[name=tool]:checked").value;
const mode = () => document.querySelector("input[name=mode]:checked").value;

function setState(s) {
  editor.state = s;
  $("command").value = s.command;
  $("build").disabled = s.build.status === "running";
}

function layout() {
  const s = editor.state;
  const box = $("stage").getBoundingClientRect();
  editor.scale = Math.min((box.width - 10) / s.width, (box.height - 10) / s.height);
  canvas.width = Math.round(s.width * editor.scale);
  canvas.height = Math.round(s.height * editor.scale);
}

function draw() {
  const s = editor.state;
  if (!s) return;
  const k = editor.scale;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const t = tool();
  const side = t === "pose" && $("side").checked;
  if (side) { ctx.fillStyle = "#333"; ctx.fillRect(0, 0, canvas.width, canvas.height); }
  else if (editor.images["photo.jpg"]) ctx.drawImage(editor.images["photo.jpg"], 0, 0, canvas.width, canvas.height);
  const overlay = t === "labels" ? "labels.png" : t === "pose" ? (side ? "side.png" : "posed.png") : "mask.png";
  if (editor.images[overlay]) ctx.drawImage(editor.images[overlay], 0, 0, canvas.width, canvas.height);
  if (t === "pose") drawRig(s, k); else drawKeypoints(s, k);
  if (editor.stroke) {
    ctx.fillStyle = editor.stroke.mode === "erase" ? "rgba(255,60,60,0.5)" : "rgba(60,255,120,0.5)";
    for (const [x, y] of editor.stroke.points) {
      ctx.beginPath(); ctx.arc(x * k, y * k, editor.stroke.radius * k, 0, 2 * Math.PI); ctx.fill();
    }
  }
}

function drawKeypoints(s, k) {
  const kp = s.keypoints;
  ctx.lineWidth = 2; ctx.strokeStyle = "rgba(255,255,255,0.8)";
  for (const [a, b] of s.edges) {
    if (kp[a][2] <= 0 || kp[b][2] <= 0) continue;
    ctx.beginPath(); ctx.moveTo(kp[a][0] * k, kp[a][1] * k); ctx.lineTo(kp[b][0] * k, kp[b][1] * k); ctx.stroke();
  }
  kp.forEach(([x, y, c], i) => {
    if (c <= 0) return;
    const name = s.keypoint_names[i];
    ctx.fillStyle = name.startsWith("left") ? "#3f3" : name.startsWith("right") ? "#f63" : "#39f";
    ctx.beginPath(); ctx.arc(x * k, y * k, i === editor.selected ? 7 : 5, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = "#000"; ctx.lineWidth = 1; ctx.stroke();
  });
}

const rigXY = (sk) => ($("side").checked ? sk.side_xy : sk.xy);

function drawRig(s, k) {
  const sk = s.skeleton;
  if (!sk) return;
  const xy = rigXY(sk);
  ctx.lineWidth = 3; ctx.strokeStyle = "rgba(255,255,0,0.9)";
  xy.forEach(([x, y], i) => {
    const p = sk.index.indexOf(sk.parents[i]);
    if (p < 0) return;
    ctx.beginPath(); ctx.moveTo(xy[p][0] * k, xy[p][1] * k); ctx.lineTo(x * k, y * k); ctx.stroke();
  });
  xy.forEach(([x, y], i) => {
    ctx.fillStyle = sk.edited.includes(sk.names[sk.parents[i] >= 0 ? sk.index.indexOf(sk.parents[i]) : i]) ? "#f0f" : "#ff0";
    ctx.beginPath(); ctx.arc(x * k, y * k, 5, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = "#000"; ctx.lineWidth = 1; ctx.stroke();
  });
}

function kpList() {
  const s = editor.state;
  const list = $("kplist");
  list.textContent = "";
  s.keypoint_names.forEach((name, i) => {
    const row = document.createElement("div");
    const box = document.createElement("input");
    box.type = "checkbox"; box.checked = s.keypoints[i][2] > 0; box.dataset.name = name;
    box.onclick = (e) => { e.stopPropagation(); toggleKeypoint(i, box.checked); };
    row.append(box, " " + name);
    row.className = i === editor.selected ? "sel" : "";
    row.onclick = () => { editor.selected = i; kpList(); draw(); };
    list.append(row);
  });
}

async function toggleKeypoint(i, present) {
  const s = editor.state;
  const [x, y] = s.keypoints[i];
  const name = s.keypoint_names[i];
  if (present && s.keypoints[i][2] <= 0) {
    editor.selected = i;
    status(`click the photo to place ${name}`);
    kpList();
    return;
  }
  await run(() => api("/api/keypoints", { keypoints: { [name]: present ? [x, y, 1] : [0, 0, 0] } }));
  kpList();
}

function toImage(e) {
  const r = canvas.getBoundingClientRect();
  return [(e.clientX - r.left) / editor.scale, (e.clientY - r.top) / editor.scale];
}

function nearest(points, [x, y], ok = () => true) {
  let best = -1, dist = 12 / editor.scale;
  points.forEach((p, i) => {
    const d = Math.hypot(p[0] - x, p[1] - y);
    if (ok(p, i) && d < dist) { best = i; dist = d; }
  });
  return best;
}

async function run(job, message) {
  try {
    const out = await job();
    if (message) status(message);
    return out;
  } catch (err) {
    status(err.message, true);
  } finally { draw(); }
}

canvas.addEventListener("mousedown", (e) => {
  const s = editor.state;
  const xy = toImage(e);
  const t = tool();
  if (t === "keypoints") {
    const i = nearest(s.keypoints, xy, (p) => p[2] > 0);
    if (i >= 0) { editor.drag = { kind: "keypoint", i }; editor.selected = i; kpList(); return; }
    if (editor.selected !== null && s.keypoints[editor.selected][2] <= 0) {
      const name = s.keypoint_names[editor.selected];
      run(() => api("/api/keypoints", { keypoints: { [name]: [xy[0], xy[1], 1] } }), `placed ${name}`)
        .then(kpList);
    }
  } else if (t === "mask" || t === "labels") {
    // the brush size is in photo pixels
    editor.stroke = { target: t, mode: mode(), radius: +$("radius").value, points: [xy] };
    draw();
  } else if (t === "pose" && s.skeleton) {
    const sk = s.skeleton;
    const i = nearest(rigXY(sk), xy, (p, j) => sk.parents[j] >= 0 && sk.names[j] !== "pelvis");
    const view = $("side").checked ? "side" : "photo";
    if (i >= 0) editor.drag = { kind: "joint", name: sk.names[i], begin: true, view };
  }
});

canvas.addEventListener("mousemove", (e) => {
  const xy = toImage(e);
  if (editor.stroke) { editor.stroke.points.push(xy); draw(); return; }
  const d = editor.drag;
  if (!d) return;
  if (d.kind === "keypoint") {
    editor.state.keypoints[d.i][0] = xy[0]; editor.state.keypoints[d.i][1] = xy[1]; draw();
  } else if (d.kind === "joint") {
    d.target = xy;
    sendDrag();
  }
});

async function sendDrag() {
  const d = editor.drag;
  if (!d || editor.busy) return;
  editor.busy = true;
  const body = { joint: d.name, target: d.target, begin: d.begin, view: d.view };
  d.begin = false;
  await run(() => api("/api/drag", body));
  editor.busy = false;
}

window.addEventListener("mouseup", async () => {
  const s = editor.state;
  if (editor.stroke) {
    const st = editor.stroke;
    editor.stroke = null;
    const body = { target: st.target, mode: st.mode, radius: st.radius, points: st.points };
    if (st.target === "labels" && st.mode === "paint") body.label = $("part").value;
    await run(async () => { await api("/api/paint", body); await loadImage(st.target + ".png"); });
    return;
  }
  const d = editor.drag;
  editor.drag = null;
  if (!d) return;
  if (d.kind === "keypoint") {
    const [x, y, c] = s.keypoints[d.i];
    await run(() => api("/api/keypoints", { keypoints: { [s.keypoint_names[d.i]]: [x, y, c] } }),
      `moved ${s.keypoint_names[d.i]}`);
  } else if (d.kind === "joint") {
    while (editor.busy) await new Promise((r) => setTimeout(r, 20));
    if (d.target) { editor.drag = d; await sendDrag(); editor.drag = null; }
    await Promise.all([loadImage("posed.png"), loadImage("side.png")]);
    editor.poseVersion += 1;
    status(`turned the bone to ${d.name}`);
  }
  draw();
});

function options() {
  const checked = (box) => [...box.querySelectorAll("input:checked")].map((i) => i.value);
  return { fix_joints: checked($("fixbox")), clips: checked($("clipbox")), back: $("back").value };
}

function controls() {
  const s = editor.state;
  s.parts.forEach((p, i) => {
    const o = document.createElement("option");
    o.value = p; o.textContent = p;
    o.style.background = `rgb(${s.palette[i].join(",")})`;
    $("part").append(o);
    const l = document.createElement("label");
    l.innerHTML = `<input type="checkbox" value="${p}"> ${p}`;
    $("fixbox").append(l);
  });
  for (const c of ["run", "walk", "jump", "idle"]) {
    const l = document.createElement("label");
    l.innerHTML = `<input type="checkbox" value="${c}" ${s.options.clips.includes(c) ? "checked" : ""}> ${c}`;
    $("clipbox").append(l);
  }
  for (const box of [$("fixbox"), $("clipbox"), $("back")]) {
    box.addEventListener("change", () => run(() => api("/api/options", options())));
  }
  $("radius").oninput = () => { $("radiusv").textContent = $("radius").value; };
  document.querySelectorAll("input[name=tool]").forEach((r) => { r.onchange = draw; });
  $("undo").onclick = () => {
    const t = tool() === "labels" ? "labels" : "mask";
    run(async () => { await api("/api/undo", { target: t }); await loadImage(t + ".png"); }, `undid a ${t} stroke`);
  };
  const posed = () => Promise.all([loadImage("posed.png"), loadImage("side.png")]);
  $("poseundo").onclick = () => run(async () => { await api("/api/undo", { target: "pose" }); await posed(); });
  $("posereset").onclick = () => run(async () => { await api("/api/pose/reset", {}); await posed(); });
  $("side").onchange = draw;
  $("fit").onclick = () => {
    status("fitting the template…");
    $("fit").disabled = true;
    run(async () => {
      await api("/api/fit", {});
      await Promise.all([loadImage("labels.png"), loadImage("posed.png"), loadImage("side.png")]);
    }, "fitted: the Labels tool shows the body label map, the Pose tool the skeleton")
      .finally(() => { $("fit").disabled = false; });
  };
  $("save").onclick = () => run(async () => {
    const out = await api("/api/save", {});
    status("saved:\n" + out.written.join("\n") + "\nnext: run the command below");
  });
  $("build").onclick = () => run(async () => { await api("/api/build", {}); pollBuild(); }, "building…");
}

async function pollBuild() {
  const doc = await fetch("/api/state").then((r) => r.json());
  setState(doc);
  const b = doc.build;
  const last = b.events.filter((e) => e.stage).map((e) => `${e.stage} ${e.event}`).slice(-1)[0] || "";
  if (b.status === "running") { status(`building… ${last}`); setTimeout(pollBuild, 1000); return; }
  if (b.status === "failed") { status(`build failed: ${b.error}`, true); return; }
  status(`built ${doc.out}/build: ${b.assets.join(", ")}`);
  $("preview").src = `/api/preview.png?t=${Date.now()}`;
  $("preview").style.display = "block";
}

async function start() {
  try {
    const s = await api("/api/state");
    setState(s);
    layout();
    controls();
    kpList();
    await Promise.all([loadImage("photo.jpg"), loadImage("mask.png")]);
    draw();
    status(`${s.photo}: ${s.width}x${s.height}; ${s.source}` + (s.warnings.length ? `\n${s.warnings.join("\n")}` : ""));
    document.body.dataset.status = "ready";
  } catch (err) {
    status(err.message, true);
    document.body.dataset.status = "error";
  }
}
window.addEventListener("resize", () => { if (editor.state) { layout(); draw(); } });
start();
