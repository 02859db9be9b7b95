/* spacebed replay player: draws the scene in #spacebed-data with MeshCat's three.js and plays it.
 *
 * Data (written by studies/view/page.py): times t (K,) s; layers "robot" (the ground simulation),
 * "ghost" (the space simulation) and "rig" (the suspension arms), each with poses (K, B, 7: position m,
 * quaternion x y z w) of the joints that carry its solids, points (K, P, 3) of its skeleton, in frame W,
 * and its solids: the collision model's capsules [pose, start xyz, end xyz, radius, colour, body] and boxes
 * [pose, centre xyz, quaternion xyzw, half extents xyz, colour, body] in the pose's frame (m), and the
 * skeleton's lines [point, point]; the wires' ends (K, 2 nw, 3), radii (nw,) m and tensions (K, nw) N;
 * per collision family its pairs, their distances (K, pairs) m and the report's worst.  Arrays are int16
 * times a scale, base64.  Frame W is z up; MeshCat's scene root turns it into three.js's y up, and its
 * camera lives in three.js's world frame, where W (x, y, z) is (x, z, -y).
 * URL fragment: #t=SECONDS (pause there), &speed=FACTOR, &play.  window.spacebedView is the handle
 * that tests use: ready, error, openMs (ms from the navigation to the first frame; playerStartMs: to this
 * script's start, after three.js), duration, time(), seek(t), play(), pause(), screenBox(name).
 */
(function () {
  "use strict";
  const view = { ready: false, error: null, openMs: null, playerStartMs: performance.now() };
  window.spacebedView = view;
  const data = JSON.parse(document.getElementById("spacebed-data").textContent);
  const $ = (id) => document.getElementById(id);

  function decode(array) {
    const text = atob(array.data);
    const bytes = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    const ints = new DataView(bytes.buffer);
    const out = new Float32Array(bytes.length / 2);
    for (let i = 0; i < out.length; i++) out[i] = ints.getInt16(2 * i, true) * array.scale;
    return out;
  }

  function fail(message) {
    view.error = message;
    $("error").textContent = message;
    $("error").style.display = "block";
  }

  let viewer;
  try {
    viewer = new MeshCat.Viewer($("view-pane"));
  } catch (error) {
    fail("The 3-D view needs WebGL, which this browser does not provide: " + error);
    return;
  }
  const THREE = MeshCat.THREE;
  viewer.set_property(["Background"], "visible", false);

  const times = data.t;
  const frames = times.length;
  const duration = times[frames - 1] - times[0];
  const unitCylinder = new THREE.CylinderGeometry(1, 1, 1, 24, 1, true);   // open: a capsule's spheres close it
  const unitSphere = new THREE.SphereGeometry(1, 24, 16);
  const yAxis = new THREE.Vector3(0, 1, 0), along = new THREE.Vector3();

  function material(colour, opacity) {
    return new THREE.MeshLambertMaterial({
      color: new THREE.Color(colour), transparent: opacity < 1, opacity: opacity, depthWrite: opacity >= 1,
    });
  }
  // A capsule of `radius` (m): a cylinder and a sphere at each end, placed by placeCapsule in its parent's frame.
  function capsule(radius, paint) {
    const c = { group: new THREE.Group(), radius, body: new THREE.Mesh(unitCylinder, paint),
                start: new THREE.Mesh(unitSphere, paint), end: new THREE.Mesh(unitSphere, paint) };
    c.start.scale.setScalar(radius);
    c.end.scale.setScalar(radius);
    c.group.add(c.body, c.start, c.end);
    return c;
  }
  function placeCapsule(c, ax, ay, az, bx, by, bz) {
    along.set(bx - ax, by - ay, bz - az);
    const length = along.length();
    c.body.position.set((ax + bx) / 2, (ay + by) / 2, (az + bz) / 2);
    if (length > 1e-9) c.body.quaternion.setFromUnitVectors(yAxis, along.divideScalar(length));
    c.body.scale.set(c.radius, Math.max(length, 1e-6), c.radius);
    c.start.position.set(ax, ay, az);
    c.end.position.set(bx, by, bz);
  }
  // Skeleton lines between pairs of points, placed each frame by placeLines from the points p (P, 3).
  function skeleton(pairs, colour, opacity) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(new Float32Array(6 * pairs.length), 3));
    const lines = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({
      color: new THREE.Color(colour), transparent: opacity < 1, opacity: opacity }));
    lines.frustumCulled = false;
    return lines;
  }
  function placeLines(lines, pairs, p) {
    const at = lines.geometry.attributes.position;
    pairs.forEach(([a, b], i) => {
      at.setXYZ(2 * i, p[3 * a], p[3 * a + 1], p[3 * a + 2]);
      at.setXYZ(2 * i + 1, p[3 * b], p[3 * b + 1], p[3 * b + 2]);
    });
    at.needsUpdate = true;
    lines.geometry.computeBoundingBox();
  }

  // Sample blending: frame index i and fraction f with times[i] <= t <= times[i + 1].
  const blend = { i: 0, f: 0 };
  function locate(t) {
    let lo = 0, hi = frames - 1;
    if (t <= times[0]) { blend.i = 0; blend.f = 0; return; }
    if (t >= times[hi]) { blend.i = Math.max(hi - 1, 0); blend.f = hi > 0 ? 1 : 0; return; }
    while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (times[mid] <= t) lo = mid; else hi = mid; }
    blend.i = lo; blend.f = (t - times[lo]) / (times[lo + 1] - times[lo]);
  }
  function sample(values, width, out) {   // values (K, width) blended into out (width,)
    const a = blend.i * width, b = Math.min(blend.i + 1, frames - 1) * width, f = blend.f;
    for (let k = 0; k < width; k++) out[k] = values[a + k] + f * (values[b + k] - values[a + k]);
    return out;
  }

  const bodyMaterials = {};   // body name -> its materials in the robot and rig layers and the wires (highlighting)
  class LayerView {
    constructor(layer) {
      this.group = new THREE.Group();
      this.points = decode(layer.points);
      this.poses = decode(layer.poses);
      this.nPoints = layer.points.shape[1];
      this.nPoses = layer.poses.shape[1];
      this.p = new Float32Array(3 * this.nPoints);
      this.q = new Float32Array(7 * this.nPoses);
      const materials = {};
      const paint = (body, colour) => {
        if (!materials[body]) {
          materials[body] = material(colour, layer.opacity);
          if (layer.name !== "ghost") (bodyMaterials[body] = bodyMaterials[body] || []).push(materials[body]);
        }
        return materials[body];
      };
      this.frames = [];
      for (let b = 0; b < this.nPoses; b++) { const g = new THREE.Group(); this.frames.push(g); this.group.add(g); }
      for (const [pose, ax, ay, az, bx, by, bz, radius, colour, body] of layer.capsules) {
        const c = capsule(radius, paint(body, colour));
        placeCapsule(c, ax, ay, az, bx, by, bz);
        this.frames[pose].add(c.group);
      }
      for (const [pose, cx, cy, cz, qx, qy, qz, qw, hx, hy, hz, colour, body] of layer.boxes) {
        const mesh = new THREE.Mesh(new THREE.BoxGeometry(2 * hx, 2 * hy, 2 * hz), paint(body, colour));
        mesh.position.set(cx, cy, cz);
        mesh.quaternion.set(qx, qy, qz, qw);
        this.frames[pose].add(mesh);
      }
      this.pairs = layer.lines;
      this.lines = skeleton(this.pairs, layer.lineColour, layer.opacity);
      this.group.add(this.lines);
      viewer.set_object(["spacebed", layer.name], this.group);
    }
    update() {
      const p = sample(this.points, 3 * this.nPoints, this.p);
      const q = sample(this.poses, 7 * this.nPoses, this.q);
      placeLines(this.lines, this.pairs, p);
      this.frames.forEach((frame, b) => {
        frame.position.set(q[7 * b], q[7 * b + 1], q[7 * b + 2]);
        frame.quaternion.set(q[7 * b + 3], q[7 * b + 4], q[7 * b + 5], q[7 * b + 6]).normalize();
      });
    }
  }

  const layers = {};
  for (const layer of data.layers) layers[layer.name] = new LayerView(layer);

  // Wires: capsules of the wire radius from suspension point k to gimbal k, coloured by the ground tension
  // about the nominal, each with a line along its axis so that a wire thinner than a pixel still shows.
  const wires = data.wires;
  const nw = wires.names.length;
  const wireEnds = decode(wires.ends), tension = decode(wires.tension), planned = decode(wires.planned);
  const wireGroup = new THREE.Group();
  const wirePairs = wires.names.map((_, k) => [k, nw + k]);
  const wireAxes = skeleton(wirePairs, "#ffffff", 1);
  wireAxes.material.vertexColors = true;
  wireAxes.geometry.setAttribute("color", new THREE.BufferAttribute(new Float32Array(6 * nw), 3));
  wireGroup.add(wireAxes);
  const wireCapsules = wires.names.map((_, k) => {
    const paint = material("#2fa84f", 1);
    (bodyMaterials[wires.bodies[k]] = bodyMaterials[wires.bodies[k]] || []).push(paint);
    const c = capsule(wires.radii[k], paint);
    wireGroup.add(c.group);
    return c;
  });
  viewer.set_object(["spacebed", "wires"], wireGroup);
  const cold = new THREE.Color("#2c6fdb"), nominal = new THREE.Color("#2fa84f"), hot = new THREE.Color("#d7301f");
  function tensionColour(value, k, out) {
    const x = Math.max(-1, Math.min(1, (value - wires.nominal[k]) / wires.span));
    return out.copy(nominal).lerp(x < 0 ? cold : hot, Math.abs(x));
  }
  const ends = new Float32Array(6 * nw), now = new Float32Array(nw), plannedNow = new Float32Array(nw);
  const jointError = decode(data.jointError), errorNow = new Float32Array(1);

  function text(id, content, cls) { const e = $(id); e.textContent = content; e.className = cls || ""; }
  const fmt = (x) => (Math.abs(x) >= 1e4 || (Math.abs(x) < 1e-3 && x !== 0) ? x.toExponential(3) : x.toPrecision(4));
  function goButton(t) {
    const go = document.createElement("button");
    go.type = "button"; go.textContent = "go"; go.onclick = () => seek(t);
    return go;
  }

  // Static text: run, status, tightest limit, all limits, tension legend.
  text("title", "spacebed replay: " + data.title);
  text("status", "status " + data.status + (data.message ? ": " + data.message : ""),
       data.status === "ok" ? "good" : "bad");
  const worst = data.limits[0];
  if (worst) {
    const status = worst.ok ? "ok" : "VIOLATED";
    $("worst").textContent = "tightest limit: " + worst.name + ", worst " + fmt(worst.worst) + " " + worst.unit +
      " (bound " + fmt(worst.bound) + ", margin " + fmt(worst.margin) + ", " + status + ")" +
      (worst.where ? " at " + worst.where : "") + " ";
    $("worst").className = worst.ok ? "" : "bad";
    if (worst.t !== null) $("worst").appendChild(goButton(worst.t));
  } else {
    text("worst", "no limits in report.json");
  }
  for (const limit of data.limits) {
    const row = $("limits").insertRow();
    for (const cell of [limit.name, fmt(limit.worst), fmt(limit.bound), fmt(limit.margin), limit.unit,
                        limit.ok ? "ok" : "NO", limit.where]) row.insertCell().textContent = cell;
    if (!limit.ok) row.className = "bad";
  }
  const robotLayer = data.layers.find((layer) => layer.name === "robot");
  text("solids", "solids: the collision model the limits measure; lines: the kinematic chain" +
       (robotLayer.capsules.length + robotLayer.boxes.length ? "" : " (this robot's URDF has no collision shapes)"));
  text("legend-low", fmt(-wires.span) + " N");
  text("legend-high", "+" + fmt(wires.span) + " N about nominal");
  const wireRows = wires.names.map(() => {
    const row = document.createElement("div"), box = document.createElement("span"), label = document.createElement("span");
    box.className = "swatch";
    row.append(box, label);
    $("wires").appendChild(row);
    return { box, label };
  });

  // Collision families: the closest pair now (of the scene as drawn) and the report's worst, with a jump to it.
  function line(cls, content) { const e = document.createElement("div"); e.className = cls; e.textContent = content; return e; }
  const families = data.collisions.map((family) => {
    const w = family.worst, current = line("pair", "");
    $("clearance").append(line("family", family.family + (w ? " (clearance " + fmt(w.bound) + " m)" : "")), current);
    if (w) {
      const worstLine = line(w.ok ? "pair" : "pair bad", "worst " + fmt(w.worst) + " m: " + (w.where || "?") + " ");
      if (w.t !== null) worstLine.appendChild(goButton(w.t));
      $("clearance").append(worstLine);
    }
    const width = family.pairs.length;
    return { pairs: family.pairs, current, width, values: decode(family.distances), now: new Float32Array(width),
             bound: w ? w.bound : null };
  });
  if (!families.length) $("clearance").style.display = "none";
  function showCollisions() {
    for (const name in bodyMaterials) for (const m of bodyMaterials[name]) m.emissive.setRGB(0, 0, 0);
    for (const f of families) {
      if (!f.width) { f.current.textContent = "no pairs"; continue; }
      sample(f.values, f.width, f.now);
      let least = 0;
      for (let k = 1; k < f.width; k++) if (f.now[k] < f.now[least]) least = k;
      const [first, second] = f.pairs[least], close = f.bound !== null && f.now[least] < f.bound;
      f.current.textContent = "now " + fmt(f.now[least]) + " m: " + first + " vs " + second;
      f.current.className = close ? "pair bad" : "pair";
      if (close) for (const name of [first, second]) for (const m of bodyMaterials[name] || []) m.emissive.setRGB(0.6, 0, 0);
    }
  }

  // The clock and playback.
  const slider = $("slider");
  slider.min = times[0]; slider.max = times[frames - 1];
  let time = times[0], playing = false, speed = 1, last = null;
  function offsetGhost() {
    const o = $("overlay").checked ? [0, 0, 0] : data.ghostOffset;
    layers.ghost.group.position.set(o[0], o[1], o[2]);
  }
  function draw() {
    locate(time);
    for (const name in layers) layers[name].update();
    sample(wireEnds, 6 * nw, ends);
    sample(tension, nw, now);
    sample(planned, nw, plannedNow);
    const axisColours = wireAxes.geometry.attributes.color;
    for (let k = 0; k < nw; k++) {
      const a = 3 * k, b = 3 * (nw + k);
      placeCapsule(wireCapsules[k], ends[a], ends[a + 1], ends[a + 2], ends[b], ends[b + 1], ends[b + 2]);
      const colour = tensionColour(now[k], k, wireCapsules[k].body.material.color);
      axisColours.setXYZ(2 * k, colour.r, colour.g, colour.b);
      axisColours.setXYZ(2 * k + 1, colour.r, colour.g, colour.b);
      wireRows[k].box.style.background = "#" + colour.getHexString();
      wireRows[k].label.textContent = wires.names[k] + ": " + now[k].toFixed(2) + " N (plan " +
        plannedNow[k].toFixed(2) + ", nominal " + wires.nominal[k].toFixed(2) + ")";
    }
    axisColours.needsUpdate = true;
    placeLines(wireAxes, wirePairs, ends);
    showCollisions();
    sample(jointError, 1, errorNow);
    const run = data.fidelity.max_joint_error_space_vs_ground_rad;
    text("fidelity", "space vs ground now: " + fmt(errorNow[0]) + " rad (largest |q_space - q_ground| over the joints)" +
         (run !== undefined ? "; run max " + fmt(run) + " rad" : ""));
    text("clock", "t = " + time.toFixed(3) + " s / " + times[frames - 1].toFixed(3) + " s");
    slider.value = time;
    $("play").textContent = playing ? "pause" : "play";
    viewer.set_dirty();
  }
  function seek(t) { time = Math.max(times[0], Math.min(times[frames - 1], Number(t))); draw(); }
  function play() { if (time >= times[frames - 1]) time = times[0]; playing = true; last = null; draw(); }
  function pause() { playing = false; draw(); }
  function tick(stamp) {
    if (playing) {
      if (last !== null) time += ((stamp - last) / 1000) * speed;
      last = stamp;
      if (time >= times[frames - 1]) { time = times[frames - 1]; playing = false; }
      draw();
    }
    requestAnimationFrame(tick);
  }
  function fromFragment() {
    const fields = new URLSearchParams(location.hash.replace(/^#/, ""));
    if (fields.has("speed") && Number(fields.get("speed")) > 0) {
      speed = Number(fields.get("speed"));
      $("speed").value = String(speed);
    }
    if (fields.has("t") && Number.isFinite(Number(fields.get("t")))) { playing = false; seek(fields.get("t")); }
    if (fields.has("play")) play();
  }
  $("play").onclick = () => (playing ? pause() : play());
  slider.oninput = () => { playing = false; seek(slider.value); };
  $("speed").onchange = () => { speed = Number($("speed").value); };
  $("overlay").onchange = () => { offsetGhost(); viewer.set_dirty(); };
  document.addEventListener("keydown", (event) => {
    if (event.key === " ") { event.preventDefault(); if (playing) pause(); else play(); }
    const step = times[Math.min(1, frames - 1)] - times[0];
    if (event.key === "ArrowRight") { playing = false; seek(time + step); }
    if (event.key === "ArrowLeft") { playing = false; seek(time - step); }
  });
  window.addEventListener("hashchange", fromFragment);

  // Camera: looking at the centre of the scene's box along -direction, just far enough for every corner to lie
  // within both fields of view (times the margin); W (x, y, z) is three.js (x, z, -y).
  const c = data.camera, pane = $("view-pane");
  const tanHigh = Math.tan(THREE.MathUtils.degToRad(viewer.camera.fov) / 2);
  const tanWide = tanHigh * pane.clientWidth / Math.max(pane.clientHeight, 1);
  const w = (v) => new THREE.Vector3(v[0], v[2], -v[1]);
  const target = w(c.low).add(w(c.high)).multiplyScalar(0.5), back = w(c.direction);
  const right = new THREE.Vector3(0, 1, 0).cross(back).normalize(), up = back.clone().cross(right);
  let distance = 0;
  for (const x of [c.low[0], c.high[0]]) for (const y of [c.low[1], c.high[1]]) for (const z of [c.low[2], c.high[2]]) {
    const p = w([x, y, z]).sub(target);
    distance = Math.max(distance, p.dot(back) + Math.max(Math.abs(p.dot(right)) / tanWide, Math.abs(p.dot(up)) / tanHigh));
  }
  viewer.camera.position.copy(target).addScaledVector(back, c.margin * distance);
  viewer.controls.target.copy(target);
  viewer.controls.update();

  // Where a layer ("robot", "ghost", "rig") or the wires ("wires") lie on the page: [left, top, right, bottom], CSS px.
  function screenBox(name) {
    const group = name === "wires" ? wireGroup : layers[name].group;
    const box = new THREE.Box3().setFromObject(group);
    const rect = viewer.renderer.domElement.getBoundingClientRect();
    viewer.camera.updateMatrixWorld();
    const xs = [], ys = [];
    for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y]) for (const z of [box.min.z, box.max.z]) {
      const v = new THREE.Vector3(x, y, z).project(viewer.camera);
      xs.push(rect.left + ((v.x + 1) / 2) * rect.width);
      ys.push(rect.top + ((1 - v.y) / 2) * rect.height);
    }
    return [Math.min(...xs), Math.min(...ys), Math.max(...xs), Math.max(...ys)];
  }

  offsetGhost();
  draw();
  fromFragment();
  Object.assign(view, {
    duration, frames, time: () => time, seek, play, pause, playing: () => playing, screenBox,
  });
  requestAnimationFrame(() => {
    viewer.render();
    view.openMs = performance.now();   // since the navigation started
    view.ready = true;
  });
  requestAnimationFrame(tick);
})();
