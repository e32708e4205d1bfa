// natmo clip page: plays the skeleton (three.js), colours each joint by its ensemble
// member's windowed normalized score, and links a score timeline (Chart.js) and the
// members x time heat map to the playback. All data comes from #natmo-data.
'use strict';
(async function () {
  const errors = [];
  window.addEventListener('error', (e) => errors.push(String(e.message)));
  const consoleError = console.error.bind(console);
  console.error = (...args) => { errors.push(args.map(String).join(' ')); consoleError(...args); };

  const D = JSON.parse(document.getElementById('natmo-data').textContent);
  const R = D.result;
  const T = D.frames, P = D.points;
  const NM = R.members.length;
  const threshold = R.threshold;

  // base64 of zlib-deflated int16 (clip_report.cc), inflated by the browser itself.
  async function inflate(b64) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream('deflate'));
    return new Int16Array(await new Response(stream).arrayBuffer());
  }
  const pos = await inflate(D.positions);
  for (let i = P * 3; i < pos.length; i++) pos[i] += pos[i - P * 3];  // frame deltas; Int16Array wraps back
  const memberFrames = await inflate(D.member_frames);

  // Member m's score at frame f (windowed), or null when it has none (inactive member).
  function memberScore(f, m) {
    if (m < 0) return null;
    const q = memberFrames[f * NM + m];
    return q === D.no_score ? null : q * D.member_quantum;
  }
  // The paper's Figure 1 scale: black (natural) -> red (at the threshold) -> yellow (far below).
  function heat(z) {
    if (z === null) return [0.62, 0.64, 0.66];
    const u = Math.min(1, Math.max(0, (threshold + 3 - z) / 9));
    return u < 0.5 ? [u * 2, 0, 0] : [1, (u - 0.5) * 2, 0];
  }
  document.getElementById('legend-lo').textContent = 'z \u2265 ' + (threshold + 3).toFixed(1);
  document.getElementById('legend-hi').textContent = 'z \u2264 ' + (threshold - 6).toFixed(1);

  // ---- header, lists, provenance --------------------------------------------------
  document.title = D.title + ' - natmo';
  document.getElementById('title').textContent = D.title;
  const verdict = document.getElementById('verdict');
  verdict.textContent = R.natural ? 'natural' : 'UNNATURAL';
  verdict.className = 'verdict ' + (R.natural ? 'natural' : 'unnatural');
  const fmt = (x) => (x === null || x === undefined ? 'n/a' : Number(x).toFixed(2));
  document.getElementById('summary').textContent =
    'score ' + fmt(R.score) + ' (threshold ' + fmt(threshold) + ')' +
    (R.decided_by ? ', decided by the ' + R.decided_by + ' test' + (R.place ? ' (' + R.place +
                    (R.place_frame >= 0 ? ' at ' + fmt(R.place_frame / 30) + ' s' : '') + ')' : '') : '') +
    '; sequence ' + fmt(R.sequence_score) +
    ', windowed minimum ' + fmt(R.window_score) + ' (z ' + fmt(R.window_z) + '), tempo z ' + fmt(R.tempo_z) +
    ', smoothness z ' + fmt(R.smoothness_z) +
    (R.dip_member ? ', dip z ' + fmt(R.dip_z) + ' (' + R.dip_member + ' at ' + fmt(R.dip_frame / 30) + ' s)' : '') +
    (R.burst_joint ? ', splice z ' + fmt(R.splice_z) + ' (burst z ' + fmt(R.burst_z) + ', ' + R.burst_joint + ' at ' +
                     fmt(R.burst_frame / 30) + ' s)' : '') +
    (R.pop_joint ? ', pop z ' + fmt(R.pop_z) + ' (' + fmt(R.pop) + ' deg, ' + R.pop_joint + ' at ' +
                   fmt(R.pop_frame / 30) + ' s)' : '') +
    (R.dynamics_member ? ', dynamics z ' + fmt(R.dynamics_z) + ' (' + R.dynamics_member + ' at ' +
                         fmt(R.dynamics_frame / 30) + ' s)' : '') +
    ', coordination z ' + fmt(R.coordination_z) +
    (R.coordination_joint ? ' (' + R.coordination_joint + ' from ' + fmt(R.coordination_frame / 30) + ' s)' : '') +
    '; worst member ' + R.worst_member + '; ' + T + ' frames at ' + D.fps + ' Hz';
  if (D.index_href) {
    const a = document.getElementById('index-link');
    a.href = D.index_href;
    a.hidden = false;
  }
  const flaggedList = document.getElementById('flagged');
  if (R.flagged.length === 0) flaggedList.innerHTML = '<li>none</li>';
  for (const f of R.flagged) {
    const li = document.createElement('li');
    li.className = 'flagged-member';
    li.dataset.member = f.name;
    li.textContent = f.name + ': ' + fmt(f.score);
    flaggedList.appendChild(li);
  }
  for (const w of R.warnings) {
    const p = document.createElement('p');
    p.textContent = 'warning: ' + w;
    document.getElementById('warnings').appendChild(p);
  }
  const tbody = document.querySelector('#members tbody');
  const order = R.members.map((m, i) => i).sort((a, b) => (R.members[a].score ?? 1e9) - (R.members[b].score ?? 1e9));
  for (const i of order) {
    const m = R.members[i];
    const tr = document.createElement('tr');
    if (m.flagged) tr.className = 'flagged';
    tr.innerHTML = '<td></td><td></td><td class="num"></td>';
    tr.children[0].textContent = m.name;
    tr.children[1].textContent = m.kind;
    tr.children[2].textContent = m.active ? fmt(m.score) : 'inactive';
    tbody.appendChild(tr);
  }
  const md = D.model;
  document.getElementById('provenance').textContent =
    md.name + ' v' + md.version + ' - ' + md.method + (md.ensemble ? ' ensemble' : ' single model') + ', profile ' +
    md.profile + ', ' + md.parameters + ' parameters, threshold ' + fmt(md.threshold) + ' (' + md.threshold_source +
    '); trained on ' + md.training_files + ' files / ' + md.training_frames + ' frames (data ' + md.data_digest.slice(0, 16) +
    ', seed ' + md.seed + ', code ' + md.code_version + '); source ' + md.source +
    (md.command_line ? '; command: ' + md.command_line : '');

  // ---- 3-D playback ----------------------------------------------------------------
  const canvas = document.getElementById('view');
  const renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(canvas.clientWidth, canvas.clientHeight, false);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xeceff1);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x777777, 0.9));
  const sun = new THREE.DirectionalLight(0xffffff, 0.5);
  sun.position.set(3, 10, 6);
  scene.add(sun);

  const point = (f, p, out) => {
    const k = (f * P + p) * 3;
    out.set(D.pos_offset[0] + pos[k] * D.pos_scale, D.pos_offset[1] + pos[k + 1] * D.pos_scale,
            D.pos_offset[2] + pos[k + 2] * D.pos_scale);
    return out;
  };
  // Figure size and floor from the first frame.
  const tmp = new THREE.Vector3();
  const box = new THREE.Box3();
  const visible = (p) => p >= D.joints.length || !D.joints[p].hidden;
  for (let p = 0; p < P; p++) if (visible(p)) box.expandByPoint(point(0, p, tmp));
  const size = Math.max(0.5, box.max.y - box.min.y);
  let floorY = Infinity;
  for (let f = 0; f < T; f += Math.max(1, Math.floor(T / 200)))
    for (let p = 0; p < P; p++) if (visible(p)) floorY = Math.min(floorY, point(f, p, tmp).y);
  const grid = new THREE.GridHelper(40 * size, 40, 0x999999, 0xcccccc);
  grid.position.y = floorY;
  scene.add(grid);

  const radius = size * 0.018;
  const boneGeometry = new THREE.CylinderBufferGeometry(1, 1, 1, 10);
  boneGeometry.translate(0, 0.5, 0);
  const jointGeometry = new THREE.SphereBufferGeometry(1, 14, 10);
  const bones = D.segments.map(([a, b, m]) => {
    const mesh = new THREE.Mesh(boneGeometry, new THREE.MeshLambertMaterial());
    scene.add(mesh);
    return { a, b, m, mesh };
  });
  const joints = D.joints.map((j, i) => ({ i, m: j.member, hidden: j.hidden })).filter((j) => !j.hidden).map((j) => {
    j.mesh = new THREE.Mesh(jointGeometry, new THREE.MeshLambertMaterial());
    j.mesh.scale.setScalar(radius * (j.m >= 0 ? 1.7 : 1.1));
    scene.add(j.mesh);
    return j;
  });

  const camera = new THREE.PerspectiveCamera(40, canvas.clientWidth / canvas.clientHeight, 0.01, 1000);
  const centre = box.getCenter(new THREE.Vector3());
  camera.position.set(centre.x + 1.5 * size, centre.y + 0.5 * size, centre.z + 1.5 * size);
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.target.copy(centre);
  controls.update();

  const up = new THREE.Vector3(0, 1, 0);
  const va = new THREE.Vector3(), vb = new THREE.Vector3(), dir = new THREE.Vector3();
  let frame = 0;
  let lastRoot = point(0, D.root_point, new THREE.Vector3());
  function pose(f) {
    for (const bone of bones) {
      point(f, bone.a, va);
      point(f, bone.b, vb);
      dir.subVectors(vb, va);
      const len = dir.length();
      bone.mesh.visible = len > 1e-6;
      if (!bone.mesh.visible) continue;
      bone.mesh.position.copy(va);
      bone.mesh.quaternion.setFromUnitVectors(up, dir.divideScalar(len));
      bone.mesh.scale.set(radius, len, radius);
      bone.mesh.material.color.setRGB(...heat(memberScore(f, bone.m)));
    }
    for (const j of joints) {
      point(f, j.i, j.mesh.position);
      j.mesh.material.color.setRGB(...heat(memberScore(f, j.m)));
    }
    const root = point(f, D.root_point, va);
    if (document.getElementById('follow').checked) {
      dir.subVectors(root, lastRoot);
      camera.position.add(dir);
      controls.target.add(dir);
      controls.update();
    }
    lastRoot.copy(root);
  }
  function render() { renderer.render(scene, camera); }

  // ---- timeline (Chart.js) -----------------------------------------------------------
  const clip = (y) => (y === null ? null : Math.max(y, threshold - 40));
  const series = (arr) => arr.map((y, i) => ({ x: i / D.fps, y: clip(y) }));
  const cursorPlugin = {
    id: 'natmoCursor',
    afterDraw(chart) {
      const x = chart.scales.x.getPixelForValue(frame / D.fps);
      const ctx = chart.ctx;
      ctx.save();
      ctx.strokeStyle = '#06f';
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.moveTo(x, chart.chartArea.top);
      ctx.lineTo(x, chart.chartArea.bottom);
      ctx.stroke();
      ctx.restore();
    },
  };
  const timelineCanvas = document.getElementById('timeline');
  const duration = Math.max(1, T - 1) / D.fps;
  const chart = new Chart(timelineCanvas, {
    type: 'line',
    data: {
      datasets: [
        { label: 'windowed score (min over members)', data: series(D.frame_score), borderColor: '#c62828', borderWidth: 1.2, pointRadius: 0 },
        { label: 'running sequence score', data: series(D.running_score), borderColor: '#555', borderWidth: 1, pointRadius: 0 },
        { label: 'threshold', data: [{ x: 0, y: threshold }, { x: duration, y: threshold }], borderColor: '#1565c0', borderDash: [6, 4], borderWidth: 1, pointRadius: 0 },
      ],
    },
    options: {
      animation: false, parsing: false, normalized: true, maintainAspectRatio: false, spanGaps: true,
      interaction: { mode: 'nearest', axis: 'x', intersect: false },
      scales: { x: { type: 'linear', min: 0, max: duration, title: { display: true, text: 'seconds' } },
                y: { title: { display: true, text: 'normalized score' } } },
      plugins: { decimation: { enabled: true, algorithm: 'min-max' }, legend: { labels: { boxHeight: 2 } } },
      onClick: (e, elements, c) => seek(Math.round(c.scales.x.getValueForPixel(e.x) * D.fps)),
    },
    plugins: [cursorPlugin],
  });

  // ---- members x time heat map (one pixel per column, min over the frames it covers) --
  const heatCanvas = document.getElementById('heat');
  const columns = Math.min(T, 1400);
  heatCanvas.width = columns;
  heatCanvas.height = NM;
  heatCanvas.style.height = NM * 10 + 'px';
  const img = heatCanvas.getContext('2d').createImageData(columns, NM);
  for (let c = 0; c < columns; c++) {
    const f0 = Math.floor((c * T) / columns), f1 = Math.max(f0 + 1, Math.floor(((c + 1) * T) / columns));
    for (let m = 0; m < NM; m++) {
      let z = null;
      for (let f = f0; f < f1; f++) {
        const s = memberScore(f, m);
        if (s !== null && (z === null || s < z)) z = s;
      }
      const rgb = heat(z), k = (m * columns + c) * 4;
      img.data[k] = rgb[0] * 255; img.data[k + 1] = rgb[1] * 255; img.data[k + 2] = rgb[2] * 255; img.data[k + 3] = 255;
    }
  }
  heatCanvas.getContext('2d').putImageData(img, 0, 0);
  const heatLabels = document.getElementById('heat-labels');
  for (const m of R.members) {  // textContent: names come from the model file, never markup
    const div = document.createElement('div');
    div.textContent = m.name;
    heatLabels.appendChild(div);
  }
  heatCanvas.addEventListener('click', (e) => {
    const r = heatCanvas.getBoundingClientRect();
    seek(Math.round(((e.clientX - r.left) / r.width) * (T - 1)));
  });
  const heatCursor = document.getElementById('heat-cursor');

  // ---- controls ------------------------------------------------------------------------
  const scrub = document.getElementById('scrub');
  scrub.max = String(T - 1);
  const label = document.getElementById('frame-label');
  function seek(f) {
    frame = Math.min(T - 1, Math.max(0, f | 0));
    scrub.value = String(frame);
    pose(frame);
    render();
    chart.draw();
    heatCursor.style.left = (100 * frame) / Math.max(1, T - 1) + '%';
    const s = D.frame_score[frame];
    label.textContent = 'frame ' + frame + ' / ' + (T - 1) + '  ' + (frame / D.fps).toFixed(2) + ' s  score ' + fmt(s) +
      (D.frame_worst[frame] >= 0 ? ' (' + R.members[D.frame_worst[frame]].name + ')' : '');
  }
  scrub.addEventListener('input', () => { playing = false; playButton.textContent = 'play'; seek(Number(scrub.value)); });
  const playButton = document.getElementById('play');
  let playing = false, clock = 0, last = 0;
  playButton.addEventListener('click', () => {
    playing = !playing;
    playButton.textContent = playing ? 'pause' : 'play';
    if (playing) { if (frame >= T - 1) frame = 0; clock = frame; last = performance.now(); requestAnimationFrame(tick); }
  });
  function tick(now) {
    if (!playing) return;
    clock += ((now - last) / 1000) * D.fps * Number(document.getElementById('speed').value);
    last = now;
    if (clock >= T - 1) { clock = T - 1; playing = false; playButton.textContent = 'play'; }
    if ((clock | 0) !== frame) seek(clock | 0);
    if (playing) requestAnimationFrame(tick);
  }
  controls.addEventListener('change', render);
  seek(0);

  // ---- self-test (#selftest): seeks through the timeline as a user would and reports --
  const readyMs = performance.now();
  if (location.hash === '#selftest') {
    const out = document.getElementById('natmo-selftest');
    const snapshot = () => joints.map((j) => j.mesh.position.toArray());
    const before = snapshot(), pixelsBefore = canvas.toDataURL(), frameBefore = frame;
    const area = chart.chartArea, rect = timelineCanvas.getBoundingClientRect();
    const clickX = rect.left + area.left + 0.6 * (area.right - area.left), clickY = rect.top + (area.top + area.bottom) / 2;
    const gl = renderer.getContext();
    timelineCanvas.dispatchEvent(new MouseEvent('click', { clientX: clickX, clientY: clickY, bubbles: true }));
    let tries = 0;
    const finish = () => {
      if (frame === frameBefore && tries++ < 40) { setTimeout(finish, 50); return; }
      const after = snapshot();
      let moved = 0;
      for (let i = 0; i < after.length; i++)
        moved = Math.max(moved, Math.hypot(after[i][0] - before[i][0], after[i][1] - before[i][1], after[i][2] - before[i][2]));
      const r = canvas.getBoundingClientRect();
      out.textContent = JSON.stringify({
        errors, webgl: !!gl && !gl.isContextLost(), frames: T, ready_ms: Math.round(readyMs), frame_before: frameBefore, frame_after: frame,
        skeleton_moved_m: moved, pixels_changed: canvas.toDataURL() !== pixelsBefore,
        flagged: R.flagged.map((f) => f.name), natural: R.natural,
        canvas: [r.left, r.top, r.width, r.height],
      });
      document.body.dataset.selftest = 'done';
    };
    setTimeout(finish, 50);
  }
})().catch((e) => { console.error('natmo page: ' + e); });
