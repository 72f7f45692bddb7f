// A small WebGL 1 renderer for the viewer page (written for evograsp; no library): EvograspViewer.
//
// It draws the object and hands with flat shading from screen-space derivatives (no normals needed),
// a headlight and an orbit camera (drag: rotate, shift-drag or right-drag: pan, wheel: zoom,
// double-click: reset). Drawing happens on demand, and `frames` counts the frames drawn, so a test can
// wait for the first one.
//
// evograsp.view.page inlines this file into every viewer page: it must fetch nothing and must not
// contain a closing script tag.
(function (global) {
  "use strict";
  function decode(b64, Type) {
    const bin = atob(b64), bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }
  // 4x4 matrices, column-major Float32Array(16)
  function mul(a, b) {
    const o = new Float32Array(16);
    for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      o[c * 4 + r] = s;
    }
    return o;
  }
  function perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2), o = new Float32Array(16);
    o[0] = f / aspect; o[5] = f; o[10] = (far + near) / (near - far); o[11] = -1;
    o[14] = 2 * far * near / (near - far);
    return o;
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function lookAt(eye, target, up) {
    const z = norm(sub(eye, target)), x = norm(cross(up, z)), y = cross(z, x), o = new Float32Array(16);
    o[0] = x[0]; o[4] = x[1]; o[8] = x[2]; o[12] = -dot(x, eye);
    o[1] = y[0]; o[5] = y[1]; o[9] = y[2]; o[13] = -dot(y, eye);
    o[2] = z[0]; o[6] = z[1]; o[10] = z[2]; o[14] = -dot(z, eye);
    o[15] = 1;
    return o;
  }
  const IDENTITY = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
  const TABLE_COLOR = [0.42, 0.47, 0.55], TABLE_ALPHA = 0.45;
  const VS = "attribute vec3 position; uniform mat4 model, view, proj; varying vec3 eyePos;" +
    "void main() { vec4 p = view * model * vec4(position, 1.0); eyePos = p.xyz; gl_Position = proj * p; }";
  const FS = "#extension GL_OES_standard_derivatives : enable\nprecision mediump float;" +
    "uniform vec3 color; uniform float alpha; varying vec3 eyePos;" +
    "void main() { vec3 n = normalize(cross(dFdx(eyePos), dFdy(eyePos))); vec3 l = normalize(-eyePos);" +
    " float d = abs(dot(n, l)); float s = pow(d, 24.0) * 0.25;" +
    " gl_FragColor = vec4(color * (0.28 + 0.72 * d) + vec3(s), alpha); }";

  function Viewer(canvas) {
    const gl = canvas.getContext("webgl", { antialias: true, preserveDrawingBuffer: true });
    if (!gl) throw new Error("this browser has no WebGL");
    if (!gl.getExtension("OES_standard_derivatives")) throw new Error("WebGL lacks OES_standard_derivatives");
    this.uint32 = !!gl.getExtension("OES_element_index_uint");
    this.gl = gl; this.canvas = canvas; this.frames = 0; this.parts = []; this.object = null; this.table = null;
    this.grasps = [];
    this.selected = 0; this.showAll = false; this.colors = []; this.pending = false;
    const prog = gl.createProgram();
    for (const [type, src] of [[gl.VERTEX_SHADER, VS], [gl.FRAGMENT_SHADER, FS]]) {
      const sh = gl.createShader(type);
      gl.shaderSource(sh, src); gl.compileShader(sh);
      if (!gl.getShaderParameter(sh, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(sh));
      gl.attachShader(prog, sh);
    }
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
    this.prog = prog;
    this.loc = { position: gl.getAttribLocation(prog, "position") };
    for (const u of ["model", "view", "proj", "color", "alpha"]) this.loc[u] = gl.getUniformLocation(prog, u);
    this.camera = { yaw: 0.8, pitch: 0.45, dist: 0.5, target: [0, 0, 0] };
    this.home = null;
    this._bindInput();
    const self = this;
    if (global.ResizeObserver) new ResizeObserver(function () { self.draw(); }).observe(canvas);
  }
  Viewer.prototype._mesh = function (positions, indices) {
    const gl = this.gl, pos = decode(positions, Float32Array);
    let idx = decode(indices, Uint32Array), type = gl.UNSIGNED_INT;
    if (!this.uint32) {
      if (pos.length / 3 > 65535) throw new Error("mesh too large for this WebGL (no 32-bit indices)");
      idx = Uint16Array.from(idx); type = gl.UNSIGNED_SHORT;
    }
    const vbo = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, vbo); gl.bufferData(gl.ARRAY_BUFFER, pos, gl.STATIC_DRAW);
    const ibo = gl.createBuffer(); gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ibo);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, idx, gl.STATIC_DRAW);
    let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    for (let i = 0; i < pos.length; i += 3) for (let a = 0; a < 3; a++) {
      lo[a] = Math.min(lo[a], pos[i + a]); hi[a] = Math.max(hi[a], pos[i + a]);
    }
    return { vbo: vbo, ibo: ibo, count: idx.length, type: type, lo: lo, hi: hi };
  };
  Viewer.prototype.setHand = function (parts) {
    this.parts = parts.map((p) => Object.assign(this._mesh(p.positions, p.indices), { body: p.body }));
  };
  Viewer.prototype.setScene = function (scene) {
    this.object = this._mesh(scene.object.positions, scene.object.indices);
    // a table under the object (a thin box, its top face at the table's height): drawn translucent, last
    this.table = scene.table ? this._mesh(scene.table.positions, scene.table.indices) : null;
    this.grasps = scene.grasps.map((g) => decode(g.frames, Float32Array));
    this.selected = Math.min(this.selected, Math.max(this.grasps.length - 1, 0));
    // frame the object and the hand bodies near it (not the forearm, body 0, which reaches far out;
    // not hands sampled far away, which would shrink the object to a dot)
    const o = this.object, oc = [0, 1, 2].map((a) => (o.lo[a] + o.hi[a]) / 2);
    const or = Math.hypot(o.hi[0] - o.lo[0], o.hi[1] - o.lo[1], o.hi[2] - o.lo[2]) / 2;
    const lo = o.lo.slice(), hi = o.hi.slice();
    for (const f of this.grasps) for (let b = 1; b < f.length / 16; b++) {
      const p = [f[b * 16 + 12], f[b * 16 + 13], f[b * 16 + 14]];
      if (Math.hypot(p[0] - oc[0], p[1] - oc[1], p[2] - oc[2]) > or + 0.3) continue;
      for (let a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], p[a]); hi[a] = Math.max(hi[a], p[a]); }
    }
    const c = [0, 1, 2].map((a) => (lo[a] + hi[a]) / 2);
    const r = Math.max(Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2, or + 0.06, 0.05);
    this.home = { yaw: 0.8, pitch: 0.45, dist: 3.8 * r, target: c };
    this.camera = Object.assign({}, this.home, { target: c.slice() });
    this.draw();
  };
  Viewer.prototype.setColors = function (colors) { this.colors = colors; this.draw(); };
  Viewer.prototype.select = function (i) { this.selected = i; this.draw(); };
  Viewer.prototype.setShowAll = function (on) { this.showAll = on; this.draw(); };
  Viewer.prototype.reset = function () {
    if (this.home) this.camera = Object.assign({}, this.home, { target: this.home.target.slice() });
    this.draw();
  };
  Viewer.prototype.draw = function () {
    if (this.pending) return;
    this.pending = true;
    const self = this;
    global.requestAnimationFrame(function () { self.pending = false; self._render(); });
  };
  Viewer.prototype._eye = function () {
    const c = this.camera, cp = Math.cos(c.pitch);
    return [c.target[0] + c.dist * cp * Math.cos(c.yaw), c.target[1] + c.dist * cp * Math.sin(c.yaw),
            c.target[2] + c.dist * Math.sin(c.pitch)];
  };
  Viewer.prototype._render = function () {
    const gl = this.gl, canvas = this.canvas, dpr = global.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    gl.viewport(0, 0, w, h);
    gl.clearColor(0.965, 0.97, 0.98, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    if (!this.object) { this.frames++; return; }
    gl.useProgram(this.prog);
    const c = this.camera;
    gl.uniformMatrix4fv(this.loc.proj, false, perspective(0.7, w / h, c.dist * 0.02, c.dist * 20));
    gl.uniformMatrix4fv(this.loc.view, false, lookAt(this._eye(), c.target, [0, 0, 1]));
    gl.enableVertexAttribArray(this.loc.position);
    this._drawMesh(this.object, IDENTITY, [0.86, 0.78, 0.62], 1);
    const shown = this.showAll ? this.grasps.map((_, i) => i) : (this.grasps.length ? [this.selected] : []);
    for (const g of shown) {
      const frames = this.grasps[g], base = this.colors[g] || [0.55, 0.63, 0.74];
      const dim = this.showAll && g !== this.selected;
      const color = dim ? base.map((v) => 0.55 * v + 0.4) : base;
      for (const p of this.parts) this._drawMesh(p, frames.subarray(p.body * 16, p.body * 16 + 16), color, 1);
    }
    if (this.table) {  // after everything opaque, without writing depth: what lies under it shows through
      gl.enable(gl.BLEND); gl.depthMask(false);
      // the canvas keeps alpha 1: a translucent canvas would let the page behind it show through instead
      gl.blendFuncSeparate(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA, gl.ZERO, gl.ONE);
      this._drawMesh(this.table, IDENTITY, TABLE_COLOR, TABLE_ALPHA);
      gl.depthMask(true); gl.disable(gl.BLEND);
    }
    this.frames++;
  };
  Viewer.prototype._drawMesh = function (m, model, color, alpha) {
    const gl = this.gl;
    gl.bindBuffer(gl.ARRAY_BUFFER, m.vbo);
    gl.vertexAttribPointer(this.loc.position, 3, gl.FLOAT, false, 0, 0);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.ibo);
    gl.uniformMatrix4fv(this.loc.model, false, model);
    gl.uniform3fv(this.loc.color, color); gl.uniform1f(this.loc.alpha, alpha);
    gl.drawElements(gl.TRIANGLES, m.count, m.type, 0);
  };
  Viewer.prototype._bindInput = function () {
    const self = this, canvas = this.canvas;
    let drag = null;
    canvas.addEventListener("contextmenu", function (e) { e.preventDefault(); });
    canvas.addEventListener("pointerdown", function (e) {
      drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 };
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener("pointerup", function () { drag = null; });
    canvas.addEventListener("pointermove", function (e) {
      if (!drag) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y, c = self.camera;
      drag.x = e.clientX; drag.y = e.clientY;
      if (drag.pan) {
        const eye = self._eye(), z = norm(sub(eye, c.target)), x = norm(cross([0, 0, 1], z)), y = cross(z, x);
        const s = c.dist / Math.max(canvas.clientHeight, 1);
        for (let a = 0; a < 3; a++) c.target[a] += (-dx * x[a] + dy * y[a]) * s;
      } else {
        c.yaw -= dx * 0.008;
        c.pitch = Math.max(-1.55, Math.min(1.55, c.pitch + dy * 0.008));
      }
      self.draw();
    });
    canvas.addEventListener("wheel", function (e) {
      e.preventDefault();
      self.camera.dist *= Math.exp(e.deltaY * 0.001);
      self.draw();
    }, { passive: false });
    canvas.addEventListener("dblclick", function () { self.reset(); });
  };
  global.EvograspViewer = Viewer;
})(window);
