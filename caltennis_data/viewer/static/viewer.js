/* CalTennis session viewer: every view on the session clock, overlays, court diagram, timeline,
 * calibration clicks. Plain browser JavaScript (classic script, so it runs from file://); data files
 * are scripts calling CTV.put(key, payload) (caltennis_data/viewer/export.py documents them). */
"use strict";

var CTV = (function () {
  var store = {}, waiting = {};

  /* ---- data files ------------------------------------------------------------------------- */
  function put(key, payload) {
    store[key] = payload;
    var w = waiting[key];
    delete waiting[key];
    if (w) w.forEach(function (p) { p.resolve(payload); });
    if (key === "session") start(payload);
  }

  function load(key) {
    if (store[key]) return Promise.resolve(store[key]);
    return new Promise(function (resolve, reject) {
      if (!waiting[key]) {
        waiting[key] = [];
        var s = document.createElement("script");
        s.src = "data/" + key + ".js";
        s.onerror = function () {
          var w = waiting[key] || [];
          delete waiting[key];
          w.forEach(function (p) { p.reject(new Error("cannot load data/" + key + ".js")); });
        };
        document.head.appendChild(s);
      }
      waiting[key].push({resolve: resolve, reject: reject});
    });
  }

  /* "f64:<base64>" -> typed array */
  function unpack(text) {
    var kind = text.slice(0, 3), raw = atob(text.slice(4)), n = raw.length;
    var bytes = new Uint8Array(n);
    for (var i = 0; i < n; i++) bytes[i] = raw.charCodeAt(i);
    var T = {f64: Float64Array, f32: Float32Array, i16: Int16Array, i32: Int32Array}[kind];
    return new T(bytes.buffer);
  }

  /* PTS: exact integer ticks / rate (the same float64 division as NumPy's), or plain float64 */
  function decodePts(p) {
    if (p.f64) return unpack(p.f64);
    var ticks = unpack(p.ticks), out = new Float64Array(ticks.length);
    for (var i = 0; i < ticks.length; i++) out[i] = ticks[i] / p.rate;
    return out;
  }

  /* ---- time: which frame a view shows at session time q (caltennis_data.dataset.sampling) --- */
  function sessionTimes(pts, offset, drift) {
    var out = new Float64Array(pts.length), k = drift * 1e-6;
    for (var i = 0; i < pts.length; i++) out[i] = (pts[i] + offset) + (k * pts[i]);
    return out;
  }

  /* The clip plan's rule (caltennis_data/dataset/clip_plan.py): frame i is shown for the query
     times nearer to it than to its neighbours (a tie goes to the later frame) and within h of it,
     t_i - h <= q < t_i + h, compared at q + 1 ns; -1 (padding) otherwise. */
  function frameAt(view, q) {
    var t = view.times;
    if (!t || t.length === 0) return -1;
    var n = t.length, x = q + 1e-9, lo = 0, hi = n - 1;
    /* searchsorted(midpoints, x, side="right"): the first i whose upper midpoint exceeds x */
    while (lo < hi) { var mid = (lo + hi) >> 1; if (0.5 * (t[mid] + t[mid + 1]) <= x) lo = mid + 1; else hi = mid; }
    var d = x - t[lo], h = view.meta.tolerance_s;
    return d >= -h && d < h ? lo : -1;
  }

  /* a media time inside frame i's display interval (its middle): the element then shows frame i */
  function mediaTime(view, i) {
    var p = view.pts, n = p.length;
    if (n === 1) return p[0];
    var half = i < n - 1 ? 0.5 * (p[i + 1] - p[i]) : 0.5 * (p[i] - p[i - 1]);
    return p[i] + half;
  }

  /* ---- geometry: court frame -> pixel (caltennis_data.geometry.Camera.project) --------------- */
  function project(cam, X, Y, Z) {
    var R = cam.R_w2c, t = cam.t_w2c, K = cam.K;
    var xc = R[0][0] * X + R[0][1] * Y + R[0][2] * Z + t[0];
    var yc = R[1][0] * X + R[1][1] * Y + R[1][2] * Z + t[1];
    var zc = R[2][0] * X + R[2][1] * Y + R[2][2] * Z + t[2];
    if (!(zc > 0)) return null;
    var x = xc / zc, y = yc / zc, d = cam.dist;
    if (d && d.length) {
      var c = d.concat([0, 0, 0, 0, 0, 0, 0, 0]);
      var k1 = c[0], k2 = c[1], p1 = c[2], p2 = c[3], k3 = c[4], k4 = c[5], k5 = c[6], k6 = c[7];
      var r2 = x * x + y * y;
      var radial = (1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2) / (1 + k4 * r2 + k5 * r2 * r2 + k6 * r2 * r2 * r2);
      var xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
      var yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
      x = xd; y = yd;
    }
    return [K[0][0] * x + K[0][1] * y + K[0][2], K[1][1] * y + K[1][2]];
  }

  /* ---- state -------------------------------------------------------------------------------- */
  var S = null;                 /* the session payload */
  var views = [];               /* {meta, pts, times, el, video, canvas, label, frame} */
  var state = {t: 0, playing: false, speed: 1, layers: {}, calib: false, clicks: {}};
  var readyResolve, ready = new Promise(function (r) { readyResolve = r; });
  var plot = null, timelineData = null;

  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    for (var k in (attrs || {})) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function start(session) {
    performance.mark("ctv:session-parsed");
    S = session;
    document.getElementById("title").textContent = "CalTennis session " + S.session_id + " (" + S.kind + ")";
    var notes = document.getElementById("notes");
    S.notes.forEach(function (n) { notes.appendChild(el("div", {}, n)); });
    var box = document.getElementById("views");
    var waits = [];
    S.views.forEach(function (m) {
      var v = {meta: m, pts: decodePts(m.pts), frame: -2};
      v.times = m.synchronized ? sessionTimes(v.pts, m.offset_s, m.drift_ppm) : null;
      v.el = el("div", {"class": "view", "data-camera": m.id});
      v.el.style.aspectRatio = m.width + " / " + m.height;
      v.el.style.borderColor = m.colour;
      v.video = el("video", {preload: "auto", muted: "", playsinline: "", src: m.video});
      v.video.muted = true;
      v.canvas = el("canvas", {width: m.width, height: m.height});
      v.label = el("div", {"class": "label"}, m.id);
      v.noframe = el("div", {"class": "noframe"}, m.synchronized ? "no frame at this time" : "not synchronized");
      v.el.appendChild(v.video); v.el.appendChild(v.canvas); v.el.appendChild(v.noframe); v.el.appendChild(v.label);
      box.appendChild(v.el);
      v.canvas.addEventListener("pointerdown", function (e) { onCalibClick(v, e); });
      waits.push(new Promise(function (res) {
        if (v.video.readyState >= 1) return res();   /* metadata is enough to seek; the seek decodes */
        v.video.addEventListener("loadedmetadata", function () { res(); }, {once: true});
        v.video.addEventListener("error", function () {
          v.noframe.textContent = "video not available: " + m.video;
          v.failed = true; res();
        }, {once: true});
      }));
      views.push(v);
    });
    buildLayers();
    buildControls();
    buildLegend();
    buildCalib();
    var extra = [];
    if (S.evaluation && S.evaluation.default) extra.push(buildTimeline());
    else {
      document.getElementById("metric").hidden = true;
      document.getElementById("timeline").textContent = S.evaluation ? "The evaluation scored no frame." :
        "No evaluation given (caltennis view ... --eval EVAL_DIR).";
    }
    state.t = S.span[0];
    performance.mark("ctv:page-built");
    Promise.all(waits).then(function () { performance.mark("ctv:videos-loaded"); });
    Promise.all(extra).then(function () { performance.mark("ctv:timeline-loaded"); });
    Promise.all(waits.concat(extra)).then(function () { return seek(state.t); }).then(function () {
      performance.mark("ctv:ready");
      window.viewerReadyMs = performance.now();
      readyResolve(true);
      /* the court diagram's tracks come after the views and the timeline are up */
      return load("tracks").catch(function () { return null; });
    }).then(function () {
      drawCourt();
      performance.mark("ctv:tracks-loaded");
      window.viewerTracksMs = performance.now();
    });
    drawCourt();
  }

  /* ---- layers --------------------------------------------------------------------------------- */
  function buildLayers() {
    var box = document.getElementById("layers");
    function add(key, label, on) {
      var l = el("label"), c = el("input", {type: "checkbox", "data-layer": key});
      c.checked = on; state.layers[key] = on;
      c.addEventListener("change", function () { state.layers[key] = c.checked; redraw(); });
      l.appendChild(c); l.appendChild(document.createTextNode(" " + label)); box.appendChild(l);
    }
    add("court", "court lines", true);
    S.models.forEach(function (m, k) {
      add("pose:" + m.key, m.name + ": pose in its view", true);
      add("cross:" + m.key, m.name + ": other views' poses projected here", k === 0);
    });
    add("tracks", "court: lifted tracks", true);
    add("consensus", "court: evaluation consensus (camera pairs)", true);
    add("nview", "court: N-view consensus (all cameras)", true);
  }

  /* ---- transport ------------------------------------------------------------------------------ */
  function buildControls() {
    var scrub = document.getElementById("scrub");
    scrub.min = S.span[0]; scrub.max = S.span[1]; scrub.step = S.step_s / 4;
    scrub.addEventListener("input", function () { pause(); seek(parseFloat(scrub.value)); });
    document.getElementById("play").addEventListener("click", function () { state.playing ? pause() : play(); });
    document.getElementById("back").addEventListener("click", function () { step(-1); });
    document.getElementById("fwd").addEventListener("click", function () { step(1); });
    document.getElementById("speed").addEventListener("change", function (e) {
      state.speed = parseFloat(e.target.value);
      if (state.playing) { pause(); play(); }
    });
    document.addEventListener("keydown", function (e) {
      if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT" || e.target.tagName === "TEXTAREA") return;
      if (e.key === " ") { e.preventDefault(); state.playing ? pause() : play(); }
      if (e.key === "ArrowLeft") step(-1);
      if (e.key === "ArrowRight") step(1);
    });
  }

  function step(n) { pause(); return seek(state.t + n * S.step_s); }

  function clampT(q) { return Math.min(Math.max(q, S.span[0]), S.span[1]); }

  /* Seek every view to session time q; resolves when every element shows its frame. */
  var lastSeek = Promise.resolve(0);
  function seek(q) {
    state.t = clampT(q);
    var jobs = views.map(function (v) { return showFrame(v, frameAt(v, state.t)); });
    redraw();
    lastSeek = Promise.all(jobs).then(function () { redraw(); return state.t; });
    return lastSeek;
  }

  function showFrame(v, i) {
    v.frame = i;
    v.el.classList.toggle("empty", i < 0 || !!v.failed);
    v.label.textContent = v.meta.id + (i >= 0 ? " \u00b7 frame " + i : " \u00b7 no frame");
    if (i < 0 || v.failed) { v.target = null; if (!v.video.paused) v.video.pause(); return Promise.resolve(); }
    var target = mediaTime(v, i), video = v.video;
    v.target = target;
    if (Math.abs(video.currentTime - target) < 1e-5 && !video.seeking) return Promise.resolve();
    video.currentTime = target;
    return new Promise(function (resolve) {
      var done = false;
      function finish() { if (!done) { done = true; video.removeEventListener("seeked", onSeeked); resolve(); } }
      function onSeeked() {
        if (v.target !== target) return finish();          /* a later seek took over */
        if (video.seeking || Math.abs(video.currentTime - target) > 1e-5) return;  /* an earlier seek ended */
        if (video.requestVideoFrameCallback) video.requestVideoFrameCallback(function () { finish(); });
        setTimeout(finish, 250);  /* no frame callback comes when the frame did not change */
      }
      video.addEventListener("seeked", onSeeked);
      setTimeout(finish, 5000);
    });
  }

  var clock = null;
  function play() {
    if (state.playing) return;
    if (state.t >= S.span[1]) state.t = S.span[0];
    state.playing = true;
    document.getElementById("play").innerHTML = "&#10074;&#10074; pause";
    clock = {wall: performance.now(), t: state.t};
    views.forEach(function (v) { v.video.playbackRate = state.speed; });
    requestAnimationFrame(function () { tick(); });
  }

  function pause() {
    if (!state.playing) return Promise.resolve(state.t);
    state.playing = false;
    document.getElementById("play").innerHTML = "&#9654; play";
    views.forEach(function (v) { v.video.pause(); });
    return seek(state.t);   /* snap every view to the loader's frame for this time */
  }

  var lastTimelineDraw = 0;
  function tick() {
    if (!state.playing) return;
    var now = performance.now();
    var q = clock.t + state.speed * (now - clock.wall) / 1000;
    if (q >= S.span[1]) { state.t = S.span[1]; pause(); return; }
    state.t = q;
    views.forEach(function (v) {
      var i = frameAt(v, q);
      v.frame = i;
      v.el.classList.toggle("empty", i < 0 || !!v.failed);
      v.label.textContent = v.meta.id + (i >= 0 ? " \u00b7 frame " + i : " \u00b7 no frame");
      if (i < 0 || v.failed) { if (!v.video.paused) v.video.pause(); return; }
      var m = v.meta, want = (q - m.offset_s) / (1 + m.drift_ppm * 1e-6);   /* camera clock */
      if (v.video.seeking) return;
      if (v.video.paused) { v.video.currentTime = mediaTime(v, i); v.video.play().catch(function () {}); }
      else if (Math.abs(v.video.currentTime - want) > 6 * S.step_s) v.video.currentTime = want;
    });
    redraw(now - lastTimelineDraw > 250);
    if (now - lastTimelineDraw > 250) lastTimelineDraw = now;
    requestAnimationFrame(function () { tick(); });
  }

  /* ---- poses ------------------------------------------------------------------------------------ */
  var chunkCache = {};
  function poseRows(model, cam, frame) {
    var mv = model.views[cam];
    if (!mv || frame < 0) return null;
    var c = Math.floor(frame / model.chunk_frames);
    if (mv.chunks.indexOf(c) < 0) return null;
    var key = "poses/" + model.key + "/" + cam + "/" + c;
    var ch = chunkCache[key];
    if (!ch) {
      if (store[key]) ch = chunkCache[key] = decodeChunk(store[key]);
      else { load(key).then(function () { redraw(); }).catch(function () {}); return null; }
    }
    var r = ch.index[frame];
    if (!r) return [];
    var out = [];
    for (var k = r[0]; k < r[1]; k++) out.push({track: ch.tracks[k], joints: ch.joints.subarray(k * ch.J * 3, (k + 1) * ch.J * 3)});
    return out;
  }

  function decodeChunk(p) {
    var frames = unpack(p.frames), tracks = unpack(p.tracks), joints = unpack(p.joints_mm), index = {};
    for (var k = 0; k < frames.length; k++) {
      var f = frames[k];
      if (!index[f]) index[f] = [k, k + 1]; else index[f][1] = k + 1;
    }
    return {frames: frames, tracks: tracks, joints: joints, index: index, J: p.n_joints};
  }

  function drawSkeleton(ctx, cam, joints, parents, colour, width, dash) {
    var uv = [];
    for (var j = 0; j < parents.length; j++) {
      uv.push(project(cam, joints[3 * j] / 1000, joints[3 * j + 1] / 1000, joints[3 * j + 2] / 1000));
    }
    ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.setLineDash(dash);
    ctx.beginPath();
    for (j = 0; j < parents.length; j++) {
      var p = parents[j];
      if (p < 0 || !uv[j] || !uv[p]) continue;
      ctx.moveTo(uv[j][0] + 0.5, uv[j][1] + 0.5); ctx.lineTo(uv[p][0] + 0.5, uv[p][1] + 0.5);
    }
    ctx.stroke(); ctx.setLineDash([]);
  }

  /* ---- drawing the views -------------------------------------------------------------------------- */
  function redraw(withTimeline) {
    document.getElementById("clock").textContent = "t = " + state.t.toFixed(3) + " s";
    var scrub = document.getElementById("scrub");
    if (document.activeElement !== scrub) scrub.value = state.t;
    views.forEach(drawView);
    drawCourt();
    if (plot && withTimeline !== false) plot.redraw(false, false);
  }

  function drawView(v) {
    var ctx = v.canvas.getContext("2d"), m = v.meta, cam = m.camera;
    ctx.clearRect(0, 0, m.width, m.height);
    var scale = Math.max(1, m.width / 640);
    if (cam && state.layers.court) {
      ctx.strokeStyle = "rgba(255, 230, 0, 0.95)"; ctx.lineWidth = scale;
      ctx.beginPath();
      S.court.lines.forEach(function (ln) {
        var prev = null;
        ln.points.forEach(function (P) {
          var uv = project(cam, P[0], P[1], P[2]);
          if (uv && prev) { ctx.moveTo(prev[0] + 0.5, prev[1] + 0.5); ctx.lineTo(uv[0] + 0.5, uv[1] + 0.5); }
          prev = uv;
        });
      });
      ctx.stroke();
    }
    if (cam && v.frame >= 0) {
      S.models.forEach(function (model, k) {
        var dash = k === 0 ? [] : [4 * scale, 3 * scale];
        if (state.layers["cross:" + model.key]) {
          views.forEach(function (u) {
            if (u === v || u.frame < 0) return;
            (poseRows(model, u.meta.id, u.frame) || []).forEach(function (r) {
              drawSkeleton(ctx, cam, r.joints, model.parents, u.meta.colour, 1.5 * scale, dash);
            });
          });
        }
        if (state.layers["pose:" + model.key]) {
          (poseRows(model, m.id, v.frame) || []).forEach(function (r) {
            drawSkeleton(ctx, cam, r.joints, model.parents, "#ffffff", 3 * scale, dash);
            drawSkeleton(ctx, cam, r.joints, model.parents, m.colour, 1.5 * scale, dash);
          });
        }
      });
    }
    if (state.calib) drawClicks(v, ctx, scale);
  }

  /* ---- the court from above ---------------------------------------------------------------------- */
  var courtView = null;
  function courtTransform(canvas) {
    if (courtView) return courtView;
    var xs = [-S.court.half_width_m - 2, S.court.half_width_m + 2], ys = [-S.court.half_length_m - 3, S.court.half_length_m + 3];
    S.views.forEach(function (m) {
      if (!m.camera) return;
      xs.push(m.camera.centre[0] - 1.5, m.camera.centre[0] + 1.5); ys.push(m.camera.centre[1] - 1.5, m.camera.centre[1] + 1.5);
    });
    var x0 = Math.min.apply(null, xs), x1 = Math.max.apply(null, xs), y0 = Math.min.apply(null, ys), y1 = Math.max.apply(null, ys);
    var s = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0));
    var cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    courtView = function (X, Y) { return [canvas.width / 2 + (X - cx) * s, canvas.height / 2 - (Y - cy) * s]; };
    courtView.scale = s;
    return courtView;
  }

  function upTo(tr, t) {      /* number of samples with time <= t */
    var lo = 0, hi = tr.t.length;
    while (lo < hi) { var mid = (lo + hi) >> 1; if (tr.t[mid] <= t) lo = mid + 1; else hi = mid; }
    return lo;
  }

  function polyline(ctx, T, tr, n) {
    ctx.beginPath();
    for (var i = 0; i < n; i++) { var p = T(tr.x[i], tr.y[i]); if (i) ctx.lineTo(p[0], p[1]); else ctx.moveTo(p[0], p[1]); }
    ctx.stroke();
  }

  function drawCourt() {
    var canvas = document.getElementById("court");
    if (!S || !canvas) return;
    var ctx = canvas.getContext("2d"), T = courtTransform(canvas);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.fillStyle = "#5b8c5a"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5;
    S.court.lines.forEach(function (ln) {
      var a = T(ln.points[0][0], ln.points[0][1]), b = T(ln.points[ln.points.length - 1][0], ln.points[ln.points.length - 1][1]);
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    });
    S.views.forEach(function (m) {
      if (!m.camera) return;
      var c = m.camera, fp = c.footprint;
      ctx.fillStyle = m.colour + "22"; ctx.strokeStyle = m.colour + "88"; ctx.lineWidth = 1;
      ctx.beginPath();
      fp.forEach(function (p, i) { var q = T(p[0], p[1]); if (i) ctx.lineTo(q[0], q[1]); else ctx.moveTo(q[0], q[1]); });
      ctx.closePath(); ctx.fill(); ctx.stroke();
      var o = T(c.centre[0], c.centre[1]), h = Math.hypot(c.heading[0], c.heading[1]) || 1;
      var e = T(c.centre[0] + 2.5 * c.heading[0] / h, c.centre[1] + 2.5 * c.heading[1] / h);
      ctx.strokeStyle = m.colour; ctx.lineWidth = 3;
      ctx.beginPath(); ctx.moveTo(o[0], o[1]); ctx.lineTo(e[0], e[1]); ctx.stroke();
      ctx.fillStyle = m.colour; ctx.beginPath(); ctx.arc(o[0], o[1], 6, 0, 2 * Math.PI); ctx.fill();
      ctx.fillStyle = "#fff"; ctx.font = "12px sans-serif";
      var right = o[0] + 8 + ctx.measureText(m.id).width < canvas.width;   /* keep the label inside */
      ctx.textAlign = right ? "left" : "right"; ctx.fillText(m.id, o[0] + (right ? 8 : -8), o[1] - 8);
      ctx.textAlign = "left";
    });
    var tracks = decodedTracks();
    if (!tracks) return;
    var colourOf = {};
    S.views.forEach(function (m) { colourOf[m.id] = m.colour; });
    if (state.layers.tracks) {
      S.models.forEach(function (model, k) {
        var mt = tracks.models[model.key] || {};
        Object.keys(mt).forEach(function (cam) {
          Object.keys(mt[cam]).forEach(function (tid) {
            var tr = mt[cam][tid], n = upTo(tr, state.t);
            if (n === 0) return;
            ctx.strokeStyle = colourOf[cam]; ctx.lineWidth = 1.5; ctx.setLineDash(k === 0 ? [] : [5, 3]);
            polyline(ctx, T, tr, n); ctx.setLineDash([]);
            var p = T(tr.x[n - 1], tr.y[n - 1]);
            ctx.fillStyle = colourOf[cam]; ctx.beginPath(); ctx.arc(p[0], p[1], 4, 0, 2 * Math.PI); ctx.fill();
          });
        });
      });
    }
    if (state.layers.consensus && tracks.consensus) {
      Object.keys(tracks.consensus).forEach(function (model) {
        var persons = tracks.consensus[model];
        Object.keys(persons).forEach(function (person) {
          var tr = persons[person], n = upTo(tr, state.t);
          if (n === 0) return;
          ctx.strokeStyle = "rgba(0,0,0,0.6)"; ctx.lineWidth = 1; polyline(ctx, T, tr, n);
          var p = T(tr.x[n - 1], tr.y[n - 1]);
          ctx.fillStyle = "#fff"; ctx.strokeStyle = "#000"; ctx.beginPath(); ctx.arc(p[0], p[1], 3.5, 0, 2 * Math.PI);
          ctx.fill(); ctx.stroke();
        });
      });
    }
    drawNviewConsensus(ctx, T, tracks);
  }

  /* the evaluation's session-wide N-view consensus (consensus.parquet): a thick dark line, a diamond now */
  function drawNviewConsensus(ctx, T, tracks) {
    if (!state.layers.nview || !tracks.nview) return;
    Object.keys(tracks.nview).forEach(function (model) {
      var persons = tracks.nview[model];
      Object.keys(persons).forEach(function (person) {
        var tr = persons[person], n = upTo(tr, state.t);
        if (n === 0) return;
        ctx.strokeStyle = "rgba(20,20,20,0.85)"; ctx.lineWidth = 2.5; polyline(ctx, T, tr, n); ctx.lineWidth = 1;
        var p = T(tr.x[n - 1], tr.y[n - 1]), r = 5;
        ctx.fillStyle = "#ffd400"; ctx.strokeStyle = "#000"; ctx.beginPath();
        ctx.moveTo(p[0], p[1] - r); ctx.lineTo(p[0] + r, p[1]); ctx.lineTo(p[0], p[1] + r); ctx.lineTo(p[0] - r, p[1]);
        ctx.closePath(); ctx.fill(); ctx.stroke();
      });
    });
  }

  var tracksCache = null;
  function decodedTracks() {   /* tracks.js, its arrays unpacked once */
    if (tracksCache || !store.tracks) return tracksCache;
    function dec(group) {
      Object.keys(group).forEach(function (k) {
        var tr = group[k];
        if (typeof tr.t === "string") group[k] = {t: unpack(tr.t), x: unpack(tr.x), y: unpack(tr.y)};
        else dec(tr);
      });
    }
    dec(store.tracks.models); dec(store.tracks.consensus); if (store.tracks.nview) dec(store.tracks.nview);
    tracksCache = store.tracks;
    return tracksCache;
  }

  function buildLegend() {
    var lg = document.getElementById("legend");
    S.views.forEach(function (m) {
      var s = el("span", {}, "\u25cf " + m.id + (m.camera ? "" : " (no calibration)"));
      s.style.color = m.colour; lg.appendChild(s);
    });
    S.models.forEach(function (model, k) { lg.appendChild(el("span", {}, (k === 0 ? "solid" : "dashed") + ": " + model.name)); });
    if (S.evaluation) lg.appendChild(el("span", {}, "\u25cb consensus pelvis of each camera pair (evaluation)"));
    if (S.evaluation) lg.appendChild(el("span", {}, "\u25c6 N-view consensus pelvis, every linked camera fused (evaluation)"));
  }

  /* ---- timeline ---------------------------------------------------------------------------------- */
  function buildTimeline() {
    var sel = document.getElementById("metric");
    S.evaluation.metrics.forEach(function (m) {
      var o = el("option", {value: m.metric}, m.label + (m.unit ? " (" + m.unit + ")" : ""));
      sel.appendChild(o);
    });
    sel.value = S.evaluation.default;
    sel.addEventListener("change", function () { showMetric(sel.value); });
    return showMetric(S.evaluation.default);
  }

  var MODEL_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#17becf"];
  function showMetric(metric) {
    return load("timeline/" + metric).then(function (p) {
      var names = Object.keys(p.models);
      var tables = names.map(function (n) { return [Array.from(unpack(p.models[n].t)), Array.from(unpack(p.models[n].v))]; });
      var data = tables.length === 1 ? tables[0] : uPlot.join(tables);
      timelineData = {metric: metric, payload: p, data: data};
      var box = document.getElementById("timeline");
      if (plot) { plot.destroy(); plot = null; }
      box.innerHTML = "";
      var series = [{label: "session time (s)"}].concat(names.map(function (n, k) {
        return {label: n, stroke: MODEL_COLOURS[k % MODEL_COLOURS.length], width: 1, points: {show: false}};
      }));
      plot = new uPlot({
        width: Math.max(600, box.clientWidth || 1000), height: 220, series: series,
        scales: {x: {time: false, range: [S.span[0], S.span[1]]}},
        axes: [{label: "session time (s)"}, {label: p.label + (p.unit ? " (" + p.unit + ")" : "")}],
        hooks: {draw: [function (u) {
          var x = u.valToPos(state.t, "x", true), c = u.ctx;
          c.save(); c.strokeStyle = "#000"; c.lineWidth = 1.5; c.beginPath();
          c.moveTo(x, u.bbox.top); c.lineTo(x, u.bbox.top + u.bbox.height); c.stroke(); c.restore();
        }]}
      }, data, box);
      plot.over.addEventListener("click", function () {
        var idx = plot.cursor.idx;
        if (idx === null || idx === undefined) return;
        pause(); seek(plot.data[0][idx]);
      });
      var list = document.getElementById("worst");
      list.innerHTML = "";
      p.worst.forEach(function (w) {
        var li = el("li", {"data-time": w.time_s}, w.model + "  t=" + w.time_s.toFixed(3) + " s  " + w.pair + "  " +
          w.value.toFixed(p.unit === "mm" ? 0 : 2) + (p.unit ? " " + p.unit : ""));
        li.title = "person " + w.person;
        li.addEventListener("click", function () { pause(); seek(w.time_s); });
        list.appendChild(li);
      });
    });
  }

  /* ---- calibration clicks ------------------------------------------------------------------------- */
  function buildCalib() {
    var camSel = document.getElementById("calib-camera"), kpSel = document.getElementById("calib-keypoint");
    S.views.forEach(function (m) { camSel.appendChild(el("option", {value: m.id}, m.id)); });
    Object.keys(S.court.keypoints).forEach(function (n) { kpSel.appendChild(el("option", {value: n}, n)); });
    camSel.addEventListener("change", function () { setCalib(state.calib); });
    document.getElementById("calib-toggle").addEventListener("click", function () { setCalib(!state.calib); });
    document.getElementById("calib-save").addEventListener("click", saveClicks);
    document.getElementById("calib-f35").addEventListener("change", updateClicks);
  }

  function setCalib(on) {
    state.calib = on;
    document.getElementById("calib-toggle").textContent = "Calibration clicks: " + (on ? "on" : "off");
    document.getElementById("calib-panel").hidden = !on;
    var cam = document.getElementById("calib-camera").value;
    views.forEach(function (v) { v.el.classList.toggle("clicking", on && v.meta.id === cam); });
    if (on) pause();
    redraw();
  }

  /* pixel of a pointer event in the video's full-resolution pixels (OpenCV: 0 = centre of the first pixel) */
  function eventPixel(v, e) {
    var r = v.canvas.getBoundingClientRect();
    return [(e.clientX - r.left) * v.meta.width / r.width - 0.5, (e.clientY - r.top) * v.meta.height / r.height - 0.5];
  }

  function onCalibClick(v, e) {
    if (!state.calib || v.meta.id !== document.getElementById("calib-camera").value) return;
    var kpSel = document.getElementById("calib-keypoint"), name = kpSel.value, px = eventPixel(v, e);
    var pts = state.clicks[v.meta.id] = state.clicks[v.meta.id] || {};
    pts[name] = [Math.round(px[0] * 100) / 100, Math.round(px[1] * 100) / 100];
    var opts = Array.prototype.slice.call(kpSel.options);
    var next = opts.filter(function (o) { return !(o.value in pts); })[0];
    if (next) kpSel.value = next.value;
    updateClicks(); redraw();
  }

  function clicksJson() {
    var cams = {}, f35 = parseFloat(document.getElementById("calib-f35").value);
    Object.keys(state.clicks).forEach(function (cam) {
      if (!Object.keys(state.clicks[cam]).length) return;
      cams[cam] = {points: state.clicks[cam]};
      if (isFinite(f35)) cams[cam].focal_length_35mm = f35;
    });
    return {type: "caltennis.manual_points", schema_version: 1, session_id: S.session_id, cameras: cams};
  }

  function updateClicks() {
    var list = document.getElementById("calib-points");
    list.innerHTML = "";
    Object.keys(state.clicks).forEach(function (cam) {
      Object.keys(state.clicks[cam]).forEach(function (n) {
        var p = state.clicks[cam][n], li = el("li", {}, cam + " " + n + " [" + p[0].toFixed(1) + ", " + p[1].toFixed(1) + "] \u2715");
        li.title = "click to remove";
        li.addEventListener("click", function () { delete state.clicks[cam][n]; updateClicks(); redraw(); });
        list.appendChild(li);
      });
    });
    document.getElementById("calib-json").value = JSON.stringify(clicksJson(), null, 1);
  }

  function saveClicks() {
    var text = JSON.stringify(clicksJson(), null, 2) + "\n";
    var a = el("a", {download: "manual_points.json", href: URL.createObjectURL(new Blob([text], {type: "application/json"}))});
    document.body.appendChild(a); a.click(); a.remove();
    return text;
  }

  function drawClicks(v, ctx, scale) {
    var pts = state.clicks[v.meta.id] || {}, cam = v.meta.camera;
    ctx.font = (10 * scale) + "px sans-serif";
    if (cam) {   /* where the current calibration puts each keypoint, faint */
      ctx.fillStyle = "rgba(0, 255, 255, 0.6)";
      Object.keys(S.court.keypoints).forEach(function (n) {
        var P = S.court.keypoints[n], uv = project(cam, P[0], P[1], P[2]);
        if (uv) { ctx.fillRect(uv[0] + 0.5 - scale, uv[1] + 0.5 - scale, 2 * scale, 2 * scale); }
      });
    }
    ctx.strokeStyle = "#ff00ff"; ctx.fillStyle = "#ff00ff"; ctx.lineWidth = scale;
    Object.keys(pts).forEach(function (n) {
      var x = pts[n][0] + 0.5, y = pts[n][1] + 0.5, r = 5 * scale;
      ctx.beginPath(); ctx.moveTo(x - r, y); ctx.lineTo(x + r, y); ctx.moveTo(x, y - r); ctx.lineTo(x, y + r); ctx.stroke();
      ctx.fillText(n, x + r, y - r);
    });
  }

  /* ---- for tests and scripts ------------------------------------------------------------------------ */
  function grabCorner(cam, w, h) {   /* RGBA of the top-left w x h pixels of the frame a view shows */
    var v = views.filter(function (x) { return x.meta.id === cam; })[0];
    var c = document.createElement("canvas");
    c.width = v.meta.width; c.height = v.meta.height;
    var ctx = c.getContext("2d");
    ctx.drawImage(v.video, 0, 0, v.meta.width, v.meta.height);
    var d = ctx.getImageData(0, 0, w, h).data, s = "";
    for (var i = 0; i < d.length; i += 4096) s += String.fromCharCode.apply(null, d.subarray(i, i + 4096));
    return btoa(s);
  }

  window.viewer = {
    ready: ready, seek: seek, settled: function () { return lastSeek; }, play: play, pause: pause, step: step, state: state, project: project,
    frames: function () { var o = {}; views.forEach(function (v) { o[v.meta.id] = v.frame; }); return o; },
    setLayer: function (k, on) {
      state.layers[k] = on;
      var c = document.querySelector('input[data-layer="' + k + '"]'); if (c) c.checked = on;
      redraw();
    },
    setCalib: setCalib, clicksJson: clicksJson, saveClicks: saveClicks, grabCorner: grabCorner,
    timeline: function () { return plot; }, showMetric: showMetric,
    session: function () { return S; }
  };
  return {put: put, load: load, unpack: unpack};
})();
