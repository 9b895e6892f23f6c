// The vismap web viewer (docs/web.md): the site's arrays drawn by WebGL2 with the ES text of the
// same shaders/*.glsl the desktop viewer compiles (shaders.json), the uniforms set as
// viewer/renderer.py and viewer/shadows.py set them.  Two passes, as on the desktop: the scene into
// an RGBA32F frame (linear radiance, alpha 1 on the mesh), then post.frag.glsl to the screen.
// URL query (tests, links): mode, rotation (deg), exposure (EV or auto), tonemap, albedo, size=WxH,
// eye/target/up=x,y,z, fov, mipmaps=0, anisotropy (16), background=0, auto=1, help=0; test=1 draws one frame and
// writes its pixels into the DOM (#frames: JSON, per case of cases=MODE@DEG,... float32 RGBA linear
// and RGBA8 display, base64, rows bottom up);
// compile=all compiles every program first; beacon=1 requests first-frame-drawn after the first frame.  Errors go to #errors (and the overlay).
"use strict";

const query = new URLSearchParams(location.search);
const errorsNode = () => document.getElementById("errors");
const state = { errors: [] };

function report(message) {
  state.errors.push(String(message));
  const node = errorsNode();
  if (node) node.textContent = state.errors.join("\n");
  const banner = document.getElementById("banner");
  if (banner) { banner.textContent = String(message); banner.style.display = "block"; }
}
window.addEventListener("error", (e) => report("script error: " + e.message));
window.addEventListener("unhandledrejection", (e) => report("error: " + (e.reason && e.reason.message || e.reason)));

// -- small maths: 4x4 matrices row-major (m[4 * r + c]), column vectors, as viewer/camera.py --------
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => Math.hypot(a[0], a[1], a[2]);
const unit = (a) => scale(a, 1 / norm(a));
function matmul(a, b) {
  const m = new Array(16).fill(0);
  for (let r = 0; r < 4; ++r) for (let c = 0; c < 4; ++c)
    for (let k = 0; k < 4; ++k) m[4 * r + c] += a[4 * r + k] * b[4 * k + c];
  return m;
}
function columnMajor(m, n = 4) {   // what uniformMatrix*fv takes with transpose false
  const out = new Float32Array(n * n);
  for (let r = 0; r < n; ++r) for (let c = 0; c < n; ++c) out[c * n + r] = m[4 * r + c];
  return out;
}
function lookAt(eye, target, up) {   // viewer.camera.look_at
  const f = unit(sub(target, eye)), s = unit(cross(f, up)), u = cross(s, f);
  const m = [s[0], s[1], s[2], 0, u[0], u[1], u[2], 0, -f[0], -f[1], -f[2], 0, 0, 0, 0, 1];
  for (let r = 0; r < 3; ++r) m[4 * r + 3] = -(m[4 * r] * eye[0] + m[4 * r + 1] * eye[1] + m[4 * r + 2] * eye[2]);
  return m;
}
function perspective(fovY, aspect, near, far) {   // viewer.camera.perspective
  const f = 1 / Math.tan(fovY * Math.PI / 360);
  return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), 2 * far * near / (near - far), 0, 0, -1, 0];
}
function clipPlanes(eye, center, radius) {   // viewer.camera.clip_planes
  const dist = norm(sub(eye, center)), far = dist + 1.05 * radius;
  return [Math.max(dist - 1.05 * radius, far * 1e-3), far];
}
function orbit(cam, dAz, dEl, zoom = 1) {   // viewer.camera.orbit
  const offset = scale(sub(cam.eye, cam.target), zoom), r = norm(offset);
  const az = Math.atan2(offset[0], offset[2]) + dAz;
  let el = Math.asin(Math.min(Math.max(offset[1] / r, -1), 1)) + dEl;
  el = Math.min(Math.max(el, -89 * Math.PI / 180), 89 * Math.PI / 180);
  const eye = add(cam.target, scale([Math.cos(el) * Math.sin(az), Math.sin(el), Math.cos(el) * Math.cos(az)], r));
  return { ...cam, eye };
}
const rotationY = (a, d) => [Math.cos(a) * d[0] + Math.sin(a) * d[2], d[1], -Math.sin(a) * d[0] + Math.cos(a) * d[2]];

// -- loading ----------------------------------------------------------------------------------
const DTYPES = { float32: Float32Array, float16: Uint16Array, uint32: Uint32Array };
async function fetchOk(name) {
  const response = await fetch(name);
  if (!response.ok) throw new Error(`${name}: HTTP ${response.status}`);
  return response;
}
async function loadSite() {   // site.json, then every other file's fetch started (not awaited)
  if (location.protocol === "file:")
    throw new Error("this page reads its files with fetch(), which file:// forbids: serve the folder, e.g. python -m http.server -d SITE");
  const programs = fetchOk("shaders.json").then((r) => r.json());
  const site = await (await fetchOk("site.json")).json();
  if (site.format !== "vismap-web" || site.version !== 1)
    throw new Error(`site.json: format ${site.format} version ${site.version}, this page reads vismap-web 1`);
  const arrays = {};
  const blobs = Promise.all(Object.entries(site.arrays).map(async ([key, entry]) => {
    const buffer = await (await fetchOk(entry.file)).arrayBuffer();
    const data = new DTYPES[entry.dtype](buffer);
    if (data.length !== entry.shape.reduce((a, b) => a * b, 1)) throw new Error(`${entry.file}: wrong size`);
    arrays[key] = { data, shape: entry.shape, dtype: entry.dtype };
  }));
  return { site, rest: Promise.all([programs, blobs]).then(([p]) => ({ site, programs: p, arrays })) };
}

// -- GL resources -----------------------------------------------------------------------------
class Viewer {
  constructor(canvas, gl, loaded) {
    this.canvas = canvas;
    Object.assign(this, loaded);
    this.gl = gl;
    for (const name of ["EXT_color_buffer_float", "OES_texture_float_linear"])
      if (!gl.getExtension(name)) throw new Error(`WebGL2 without ${name}: the page needs float frames and filtering`);
    this.aniso = gl.getExtension("EXT_texture_filter_anisotropic");
    this.compiled = {};
    this.buildGeometry();
    this.buildTextures();
    this.shadowState = null;
    this.frameSize = null;
  }

  check(where) {
    const gl = this.gl, code = gl.getError();
    if (code !== gl.NO_ERROR) report(`WebGL error 0x${code.toString(16)} at ${where}`);
  }

  program(key) {   // compiled once; a compile or link error is reported with its log
    if (this.compiled[key]) return this.compiled[key];
    const gl = this.gl, src = this.programs[key];
    if (!src) throw new Error(`no program ${key} in shaders.json`);
    const stage = (type, text, label) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, text);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) {   // "ERROR: 0:L:" (line L of the text) -> shaders/FILE:LINE
        const origins = src[`${label}_origins`] || [];
        const log = gl.getShaderInfoLog(s).replace(/\b0:(\d+):/g, (m, line) =>
          origins[Number(line) - 1] ? `shaders/${origins[Number(line) - 1]}:` : m);
        throw new Error(`shader ${key} (${label}): ${log}`);
      }
      return s;
    };
    const p = gl.createProgram();
    gl.attachShader(p, stage(gl.VERTEX_SHADER, src.vertex, "vertex"));
    gl.attachShader(p, stage(gl.FRAGMENT_SHADER, src.fragment, "fragment"));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`program ${key}: link: ${gl.getProgramInfoLog(p)}`);
    const uniforms = {};
    const count = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
    for (let i = 0; i < count; ++i) {
      const info = gl.getActiveUniform(p, i), name = info.name.replace(/\[0\]$/, "");
      uniforms[name] = { location: gl.getUniformLocation(p, info.name), type: info.type, size: info.size };
    }
    return (this.compiled[key] = { program: p, uniforms });
  }

  buildGeometry() {
    // unindexed triangles in draw order (GLSL ES 3.00 has no gl_PrimitiveID: viewer/shaders.py's ES
    // target reads gl_VertexID / 3 instead, the face number in draw order)
    const gl = this.gl, a = this.arrays, faces = a.faces.data, corners = faces.length;
    this.cornerCount = corners;
    const attributes = { in_position: ["position", 3], in_normal: ["normal", 3], in_uv: ["uv", 2],
                         in_colour_uv: ["colour_uv", 2], in_colour: ["vertex_colour", 4],
                         in_tangent: ["tangent", 4], in_normal_uv: ["normal_uv", 2] };
    this.buffers = {};
    for (const [name, [key, n]] of Object.entries(attributes)) {
      if (!a[key]) continue;
      const src = a[key].data, out = new Float32Array(corners * n);
      for (let i = 0; i < corners; ++i) for (let k = 0; k < n; ++k) out[i * n + k] = src[faces[i] * n + k];
      const buffer = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
      gl.bufferData(gl.ARRAY_BUFFER, out, gl.STATIC_DRAW);
      this.buffers[name] = { buffer, n };
    }
    this.vaos = new Map();
    this.emptyVao = gl.createVertexArray();
  }

  vao(key) {   // one vertex array per program
    if (this.vaos.has(key)) return this.vaos.get(key);
    const gl = this.gl, { program } = this.program(key), vao = gl.createVertexArray();
    gl.bindVertexArray(vao);
    for (const [name, { buffer, n }] of Object.entries(this.buffers)) {
      const loc = gl.getAttribLocation(program, name);
      if (loc < 0) continue;
      gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, n, gl.FLOAT, false, 0, 0);
    }
    gl.bindVertexArray(null);
    this.vaos.set(key, vao);
    return vao;
  }

  texture2d(entry, { internal, format, type, wrapS, wrapT, mipmaps = false, mag, min }) {
    const gl = this.gl, t = gl.createTexture(), [h, w] = entry.shape;
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, internal, w, h, 0, format, type, entry.data);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, wrapS);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, wrapT);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, mag);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, min);
    if (mipmaps) gl.generateMipmap(gl.TEXTURE_2D);
    this.check("texture upload");
    return t;
  }

  buildTextures() {
    const gl = this.gl, a = this.arrays, site = this.site;
    const equirect = (entry) => this.texture2d(entry, { internal: gl.RGB32F, format: gl.RGB, type: gl.FLOAT,
      wrapS: gl.REPEAT, wrapT: gl.CLAMP_TO_EDGE, mag: gl.LINEAR, min: gl.LINEAR });
    // the VM: RGBA, rows flipped to GL's v-up by the exporter, never wrapped (renderer._map_texture)
    this.vm = this.texture2d(a.vm, { internal: gl.RGBA16F, format: gl.RGBA, type: gl.HALF_FLOAT,
      wrapS: gl.CLAMP_TO_EDGE, wrapT: gl.CLAMP_TO_EDGE, mipmaps: true, mag: gl.LINEAR, min: gl.LINEAR_MIPMAP_LINEAR });
    this.irradiance = equirect(a.irradiance);
    this.environment = equirect(a.environment);
    this.residual = a.residual ? equirect(a.residual) : this.irradiance;
    if (a.cone) {   // renderer._cone_texture: (K, h, w) layers, trilinear
      const [k, h, w] = a.cone.shape;
      this.cone = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_3D, this.cone);
      gl.texImage3D(gl.TEXTURE_3D, 0, gl.RGB32F, w, h, k, 0, gl.RGB, gl.FLOAT, a.cone.data);
      gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_WRAP_S, gl.REPEAT);
      gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_WRAP_R, gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
      gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    }
    const white = { data: new Uint16Array([0x3c00, 0x3c00, 0x3c00, 0x3c00]), shape: [1, 1, 4] };
    this.baseTextures = site.materials.map((m) => {   // renderer._base_texture: RGBA16F, mipmaps, the glTF sampler
      const s = m.sampler || { mag_filter: 9729, wrap_s: 10497, wrap_t: 10497 };
      return this.texture2d(m.texture ? a[m.texture] : white, { internal: gl.RGBA16F, format: gl.RGBA,
        type: gl.HALF_FLOAT, wrapS: s.wrap_s === 33071 ? gl.CLAMP_TO_EDGE : gl.REPEAT,
        wrapT: s.wrap_t === 33071 ? gl.CLAMP_TO_EDGE : gl.REPEAT, mipmaps: true,
        mag: s.mag_filter === 9728 ? gl.NEAREST : gl.LINEAR, min: gl.LINEAR_MIPMAP_LINEAR });
    });
    this.normalTextures = (site.normal_maps || []).map((m) => m && (() => {   // renderer._setup_normal_maps
      const s = m.sampler || { mag_filter: 9729, wrap_s: 10497, wrap_t: 10497 };
      return this.texture2d(a[m.texture], { internal: gl.RGBA16F, format: gl.RGBA, type: gl.HALF_FLOAT,
        wrapS: s.wrap_s === 33071 ? gl.CLAMP_TO_EDGE : gl.REPEAT, wrapT: s.wrap_t === 33071 ? gl.CLAMP_TO_EDGE : gl.REPEAT,
        mipmaps: true, mag: s.mag_filter === 9728 ? gl.NEAREST : gl.LINEAR, min: gl.LINEAR_MIPMAP_LINEAR });
    })());
    const data = (entry) => this.texture2d(entry, { internal: gl.RGBA32UI, format: gl.RGBA_INTEGER,
      type: gl.UNSIGNED_INT, wrapS: gl.CLAMP_TO_EDGE, wrapT: gl.CLAMP_TO_EDGE, mag: gl.NEAREST, min: gl.NEAREST });
    this.shadowFaces = data(a.shadow_faces);
    this.shadowVertices = data(a.shadow_vertices);
    this.filtering = null;
  }

  setFiltering(mipmaps, anisotropy) {   // renderer._set_filtering
    const key = `${mipmaps}:${anisotropy}`;
    if (this.filtering === key) return;
    const gl = this.gl;
    const top = this.aniso ? gl.getParameter(this.aniso.MAX_TEXTURE_MAX_ANISOTROPY_EXT) : 1;
    const ratio = mipmaps ? Math.min(Math.max(anisotropy, 1), top) : 1;
    const nearest = (m) => Boolean(m && m.sampler && m.sampler.mag_filter === 9728);
    const asset = [...this.site.materials.map((m, k) => [this.baseTextures[k], nearest(m)]),
                   ...(this.site.normal_maps || []).map((m, k) => [this.normalTextures[k], nearest(m)]).filter(([t]) => t)];
    [[this.vm, false], ...asset].forEach(([t, near], i) => {
      gl.bindTexture(gl.TEXTURE_2D, t);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, mipmaps ? gl.LINEAR_MIPMAP_LINEAR : gl.LINEAR);
      if (i > 0) gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, near ? gl.NEAREST : gl.LINEAR);
      if (this.aniso) gl.texParameterf(gl.TEXTURE_2D, this.aniso.TEXTURE_MAX_ANISOTROPY_EXT, ratio);
    });
    this.filtering = key;
  }

  frame(w, h) {   // the float scene frame and an RGBA8 display frame (framebuffers.FrameTarget)
    if (this.frameSize && this.frameSize[0] === w && this.frameSize[1] === h) return;
    const gl = this.gl;
    const target = (internal, format, type) => {
      const t = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_2D, t);
      gl.texImage2D(gl.TEXTURE_2D, 0, internal, w, h, 0, format, type, null);
      for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
      return t;
    };
    for (const t of [this.color, this.depth, this.displayTexture]) if (t) gl.deleteTexture(t);
    for (const f of [this.sceneFbo, this.displayFbo]) if (f) gl.deleteFramebuffer(f);
    this.color = target(gl.RGBA32F, gl.RGBA, gl.FLOAT);
    this.depth = target(gl.DEPTH_COMPONENT24, gl.DEPTH_COMPONENT, gl.UNSIGNED_INT);
    this.sceneFbo = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.sceneFbo);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.color, 0);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.TEXTURE_2D, this.depth, 0);
    if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) throw new Error("the float frame is incomplete");
    this.displayTexture = target(gl.RGBA8, gl.RGBA, gl.UNSIGNED_BYTE);
    this.displayFbo = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.displayFbo);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.displayTexture, 0);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    this.frameSize = [w, h];
  }

  set(prog, name, kind, value) {   // a uniform the variant kept (the compiler drops unused ones)
    const u = prog.uniforms[name];
    if (!u) return;
    const gl = this.gl;
    if (kind === "i") gl.uniform1i(u.location, value);
    else if (kind === "f") gl.uniform1f(u.location, value);
    else if (kind === "2f") gl.uniform2fv(u.location, value);
    else if (kind === "3f") gl.uniform3fv(u.location, value);
    else if (kind === "4f") gl.uniform4fv(u.location, value);
    else if (kind === "m3") gl.uniformMatrix3fv(u.location, false, value);
    else if (kind === "m4") gl.uniformMatrix4fv(u.location, false, value);
  }

  render(camera, s, size = null) {   // size: [w, h] of the frame (default: the canvas's)
    const gl = this.gl, [w, h] = size || [this.canvas.width, this.canvas.height];
    this.frame(w, h);
    const [near, far] = clipPlanes(camera.eye, this.site.camera.center, this.site.camera.radius);
    const view = lookAt(camera.eye, camera.target, camera.up), proj = perspective(camera.fov_y, w / h, near, far);
    const alpha = s.rotation * Math.PI / 180;
    const lights = s.mode === "vm-lights";
    this.setFiltering(s.mipmaps, s.anisotropy);   // before the shadow maps' cut-outs, as the renderer
    if (lights && this.site.lights.length) this.updateShadows(alpha);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.sceneFbo);
    gl.viewport(0, 0, w, h);
    gl.clearColor(0, 0, 0, 0);
    gl.clearDepth(1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.disable(gl.BLEND);
    gl.disable(gl.CULL_FACE);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LESS);
    this.drawMesh(matmul(proj, view), s, alpha, lights);
    if (s.background) {   // after the mesh at depth 1 with <=: the pixels the mesh left
      gl.depthFunc(gl.LEQUAL);
      const prog = this.program("background");
      gl.useProgram(prog.program);
      this.bindTexture(0, gl.TEXTURE_2D, this.environment);
      this.set(prog, "environment_map", "i", 0);
      const rot = [view[0], view[4], view[8], 0, view[1], view[5], view[9], 0, view[2], view[6], view[10], 0];
      this.set(prog, "view_to_world", "m3", columnMajor3(rot));
      this.set(prog, "inv_focal", "2f", [1 / proj[0], 1 / proj[5]]);
      this.set(prog, "env_angle", "f", alpha);
      gl.bindVertexArray(this.emptyVao);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      gl.depthFunc(gl.LESS);
    }
    this.check("scene pass");
    for (const fbo of [this.displayFbo, null]) this.display(s, fbo, w, h);
    this.check("display pass");
  }

  bindTexture(unit, target, texture, sampler = null) {
    const gl = this.gl;
    gl.activeTexture(gl.TEXTURE0 + unit);
    gl.bindTexture(target, texture);
    gl.bindSampler(unit, sampler);
  }

  drawMesh(viewProjection, s, alpha, lights) {   // renderer._draw_mesh
    const gl = this.gl, site = this.site;
    this.setFiltering(s.mipmaps, s.anisotropy);
    const grey = site.grey;
    const baseColour = s.albedo === null && grey === null && !site.colour_modes.includes(s.mode);
    const key = `mesh:${s.mode}:${baseColour ? 1 : 0}`, prog = this.program(key);
    gl.useProgram(prog.program);
    this.bindTexture(0, gl.TEXTURE_2D, this.vm);
    this.bindTexture(1, gl.TEXTURE_2D, lights ? this.residual : this.irradiance);
    this.bindTexture(2, gl.TEXTURE_2D, this.vm);   // shaded_map: no stored maps on the web
    if (this.cone) this.bindTexture(5, gl.TEXTURE_3D, this.cone);
    this.bindTexture(7, gl.TEXTURE_2D, this.shadowFaces);
    this.bindTexture(8, gl.TEXTURE_2D, this.shadowVertices);
    if (this.shadowState) {
      this.bindTexture(3, gl.TEXTURE_2D, this.shadowState.depth, this.shadowState.compare);
      this.bindTexture(4, gl.TEXTURE_2D, this.shadowState.depth, this.shadowState.raw);
    }
    const albedo = s.albedo !== null ? s.albedo : (grey === null ? 0 : grey);
    for (const [name, unit] of [["vm_map", 0], ["irradiance_map", 1], ["shaded_map", 2], ["shadow_compare", 3],
      ["shadow_depth", 4], ["cone_map", 5], ["base_map", 6], ["shadow_faces", 7], ["shadow_vertices", 8]])
      this.set(prog, name, "i", unit);
    this.set(prog, "albedo", "f", albedo);
    this.set(prog, "env_angle", "f", alpha);
    this.set(prog, "shadow_face_offset", "i", 0);   // es_primitive_id counts from the first face
    this.set(prog, "view_projection", "m4", columnMajor(viewProjection));
    if (lights) this.setShadowUniforms(prog);
    gl.bindVertexArray(this.vao(key));
    this.set(prog, "normal_map", "i", 9);
    if (grey !== null && !site.cutouts) {   // the seed's single draw, both sides
      this.bindNormalMap(prog, 0);
      gl.drawArrays(gl.TRIANGLES, 0, this.cornerCount);
    } else {
      gl.frontFace(gl.CCW);
      gl.cullFace(gl.BACK);
      for (const [k, first, count] of site.draws) {
        const m = site.materials[k];
        if (m.double_sided) gl.disable(gl.CULL_FACE); else gl.enable(gl.CULL_FACE);
        if (baseColour || site.cutouts) {   // CUTOUTS: the alpha test needs them in every mode
          this.bindTexture(6, gl.TEXTURE_2D, this.baseTextures[k]);
          this.set(prog, "base_factor", "4f", m.base_colour);
          this.set(prog, "alpha_cutoff", "f", m.alpha_cutoff || 0);
        }
        this.bindNormalMap(prog, k);
        this.set(prog, "two_sided", "i", m.double_sided ? 1 : 0);
        gl.drawArrays(gl.TRIANGLES, 3 * first, 3 * count);
      }
      gl.disable(gl.CULL_FACE);
      this.set(prog, "two_sided", "i", 0);
    }
    for (const unit of [3, 4]) gl.bindSampler(unit, null);
  }

  bindNormalMap(prog, k) {   // renderer._bind_normal_map: material k's map on unit 9
    const entry = (this.site.normal_maps || [])[k];
    this.set(prog, "normal_mapped", "i", entry ? 1 : 0);
    if (!entry) return;
    this.bindTexture(9, this.gl.TEXTURE_2D, this.normalTextures[k]);
    this.set(prog, "normal_scale", "f", entry.scale);
  }

  display(s, fbo, w, h) {   // renderer.display: exposure, tone map, sRGB
    const gl = this.gl, prog = this.program("post");
    gl.bindFramebuffer(gl.FRAMEBUFFER, fbo);
    gl.viewport(0, 0, w, h);
    gl.disable(gl.DEPTH_TEST);
    gl.disable(gl.BLEND);
    gl.useProgram(prog.program);
    this.bindTexture(0, gl.TEXTURE_2D, this.color);
    this.set(prog, "radiance", "i", 0);
    this.set(prog, "exposure_scale", "f", Math.pow(2, s.exposure));
    this.set(prog, "tonemap_op", "i", this.site.tonemaps[s.tonemap]);
    this.set(prog, "raw_mesh", "i", this.site.colour_modes.includes(s.mode) ? 1 : 0);
    gl.bindVertexArray(this.emptyVao);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }

  // -- shadows: viewer/shadows.py's LightFrame.fit and ShadowMaps, in the same numbers ------------
  updateShadows(alpha) {
    const gl = this.gl, site = this.site, sh = site.shadow, lights = site.lights;
    const key = Math.round(alpha * 1e9);
    if (this.shadowState && this.shadowState.key === key) return;
    if (!this.shadowState) {
      const cols = lights.length <= 1 ? 1 : 2, rows = lights.length <= 2 ? 1 : 2;
      const tile = Math.min(sh.tile, Math.floor(gl.getParameter(gl.MAX_TEXTURE_SIZE) / cols));
      const size = [cols * tile, rows * tile];
      const depth = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_2D, depth);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.DEPTH_COMPONENT24, size[0], size[1], 0, gl.DEPTH_COMPONENT, gl.UNSIGNED_INT, null);
      for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
      const fbo = gl.createFramebuffer();
      gl.bindFramebuffer(gl.FRAMEBUFFER, fbo);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.TEXTURE_2D, depth, 0);
      const sampler = (filter, compare) => {
        const smp = gl.createSampler();
        gl.samplerParameteri(smp, gl.TEXTURE_MIN_FILTER, filter);
        gl.samplerParameteri(smp, gl.TEXTURE_MAG_FILTER, filter);
        gl.samplerParameteri(smp, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
        gl.samplerParameteri(smp, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
        gl.samplerParameteri(smp, gl.TEXTURE_COMPARE_MODE, compare ? gl.COMPARE_REF_TO_TEXTURE : gl.NONE);
        gl.samplerParameteri(smp, gl.TEXTURE_COMPARE_FUNC, gl.LEQUAL);
        return smp;
      };
      const origins = lights.map((_, k) => [(k % cols) * tile, Math.floor(k / cols) * tile]);
      const hull = this.arrays.hull.data, points = [];
      for (let i = 0; i < hull.length; i += 3) points.push([hull[i], hull[i + 1], hull[i + 2]]);
      this.shadowState = { depth, fbo, tile, size, origins, points, compare: sampler(gl.LINEAR, true),
                           raw: sampler(gl.NEAREST, false) };
    }
    const st = this.shadowState;
    st.frames = lights.map((light, k) => fitLight(rotationY(alpha, light.direction), st.points,
      Math.tan(Math.min(light.angular_radius, sh.max_angular_radius)), st.tile, st.size, st.origins[k], sh.margin));
    gl.bindFramebuffer(gl.FRAMEBUFFER, st.fbo);
    gl.viewport(0, 0, st.size[0], st.size[1]);
    gl.clearDepth(1);
    gl.clear(gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.disable(gl.CULL_FACE);
    gl.disable(gl.BLEND);
    gl.depthFunc(gl.LESS);
    gl.enable(gl.POLYGON_OFFSET_FILL);
    gl.polygonOffset(sh.polygon_offset[0], sh.polygon_offset[1]);
    const prog = this.program("shadow");
    gl.useProgram(prog.program);
    gl.bindVertexArray(this.vao("shadow"));
    st.frames.forEach((frame, k) => {
      gl.viewport(st.origins[k][0], st.origins[k][1], st.tile, st.tile);
      this.set(prog, "light_ndc", "m4", columnMajor(frame.ndc));
      if (!site.cutouts) {
        gl.drawArrays(gl.TRIANGLES, 0, this.cornerCount);
        return;
      }
      const cut = this.program("shadow:cutouts");   // ShadowMaps.update: the cut-out materials' alpha test
      for (const [j, first, count] of site.draws) {
        const m = site.materials[j];
        if (!m.alpha_cutoff) {
          gl.useProgram(prog.program);
          gl.bindVertexArray(this.vao("shadow"));
          gl.drawArrays(gl.TRIANGLES, 3 * first, 3 * count);
          continue;
        }
        gl.useProgram(cut.program);
        gl.bindVertexArray(this.vao("shadow:cutouts"));
        this.set(cut, "light_ndc", "m4", columnMajor(frame.ndc));
        this.bindTexture(6, gl.TEXTURE_2D, this.baseTextures[j]);
        this.set(cut, "base_map", "i", 6);
        this.set(cut, "base_alpha", "f", m.base_colour[3]);
        this.set(cut, "alpha_cutoff", "f", m.alpha_cutoff);
        gl.drawArrays(gl.TRIANGLES, 3 * first, 3 * count);
      }
      gl.useProgram(prog.program);
      gl.bindVertexArray(this.vao("shadow"));
    });
    gl.disable(gl.POLYGON_OFFSET_FILL);
    st.key = key;
    this.check("shadow maps");
  }

  setShadowUniforms(prog) {   // ShadowMaps.bind
    const site = this.site, sh = site.shadow, st = this.shadowState, n = site.lights.length;
    this.set(prog, "light_count", "i", n);
    this.set(prog, "shadow_terminator", "i", 1);
    this.set(prog, "shadow_data_shift", "i", Math.log2(this.arrays.shadow_faces.shape[1]));
    this.set(prog, "shadow_normal_offset", "f", sh.normal_offset);
    this.set(prog, "shadow_bias", "2f", [sh.constant_bias, sh.slope_bias]);
    if (!st) return;
    this.set(prog, "shadow_texel", "2f", [1 / st.size[0], 1 / st.size[1]]);
    const dirs = [], powers = [], sines = [], rects = [], params = [], mats = [];
    st.frames.forEach((f, k) => {
      dirs.push(...f.direction);
      powers.push(...site.lights[k].power);
      sines.push(Math.sin(site.lights[k].angular_radius));
      rects.push(...f.rect);
      params.push(f.penumbra, sh.max_kernel, sh.min_kernel, 0);
      mats.push(...columnMajor(f.lookup));
    });
    const gl = this.gl, u = prog.uniforms;
    if (u.light_dir) gl.uniform3fv(u.light_dir.location, dirs.slice(0, 3 * u.light_dir.size));
    if (u.light_power) gl.uniform3fv(u.light_power.location, powers.slice(0, 3 * u.light_power.size));
    if (u.light_sin_radius) gl.uniform1fv(u.light_sin_radius.location, sines.slice(0, u.light_sin_radius.size));
    if (u.shadow_rect) gl.uniform4fv(u.shadow_rect.location, rects.slice(0, 4 * u.shadow_rect.size));
    if (u.shadow_params) gl.uniform4fv(u.shadow_params.location, params.slice(0, 4 * u.shadow_params.size));
    if (u.shadow_matrix) gl.uniformMatrix4fv(u.shadow_matrix.location, false, mats.slice(0, 16 * u.shadow_matrix.size));
  }

  readback(w, h) {   // the scene's linear RGBA32F and the display RGBA8, rows bottom up
    const gl = this.gl, linear = new Float32Array(w * h * 4), shown = new Uint8Array(w * h * 4);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.sceneFbo);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.FLOAT, linear);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.displayFbo);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, shown);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    this.check("readPixels");
    return { linear, shown };
  }
}

function columnMajor3(m) {   // a 3x3 in the first three columns of rows of 4
  return new Float32Array([m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10]]);
}

function fitLight(direction, points, tanRadius, tile, atlas, origin, margin) {   // shadows.LightFrame.fit
  const l = unit(direction);
  const ref = Math.abs(l[1]) < 0.99 ? [0, 1, 0] : [1, 0, 0];
  const e1 = unit(cross(ref, l)), e2 = cross(l, e1);
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity, z0 = Infinity, z1 = -Infinity;
  for (const p of points) {
    const x = dot(p, e1), y = dot(p, e2), z = dot(p, l);
    x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    z0 = Math.min(z0, z); z1 = Math.max(z1, z);
  }
  const cx = 0.5 * (x1 + x0), cy = 0.5 * (y1 + y0);
  let half = 0.5 * Math.max(x1 - x0, y1 - y0, 1e-9);
  half *= tile / (tile - 2 * margin);
  const pad = 0.01 * (z1 - z0) + 1e-6 * half;
  const zNear = z1 + pad, zFar = z0 - pad, depthWorld = zNear - zFar;
  const ndc = [e1[0] / half, e1[1] / half, e1[2] / half, -cx / half,
               e2[0] / half, e2[1] / half, e2[2] / half, -cy / half,
               -2 * l[0] / depthWorld, -2 * l[1] / depthWorld, -2 * l[2] / depthWorld, 2 * zNear / depthWorld - 1,
               0, 0, 0, 1];
  const [aw, ah] = atlas, s0 = origin[0] / aw, t0 = origin[1] / ah, sw = tile / aw, th = tile / ah;
  const toAtlas = [0.5 * sw, 0, 0, s0 + 0.5 * sw, 0, 0.5 * th, 0, t0 + 0.5 * th, 0, 0, 0.5, 0.5, 0, 0, 0, 1];
  const texelWorld = 2 * half / tile;
  return { direction: l, ndc, lookup: matmul(toAtlas, ndc),
           rect: [s0 + 0.5 / aw, t0 + 0.5 / ah, s0 + sw - 0.5 / aw, t0 + th - 0.5 / ah],
           penumbra: tanRadius * depthWorld / texelWorld };
}

// -- the page: settings, input, the test hook -------------------------------------------------

function vec3Param(name, fallback) {
  const v = query.get(name);
  if (v === null) return fallback;
  const parts = v.split(",").map(Number);
  if (parts.length !== 3 || parts.some((x) => !Number.isFinite(x))) throw new Error(`?${name}=${v}: expected x,y,z`);
  return parts;
}
function numberParam(name, fallback) {
  const v = query.get(name);
  if (v === null) return fallback;
  const x = Number(v);
  if (!Number.isFinite(x)) throw new Error(`?${name}=${v}: expected a number`);
  return x;
}

function shownSettings(s, site) {   // viewer.scene.shown_settings: the ao mode's own look
  if (s.mode !== "ao") return s;
  return { ...s, albedo: s.albedo === null ? site.ao.albedo : s.albedo,
           exposure: s.exposureBase === null ? s.exposure : site.ao.exposure + s.exposure - s.exposureBase,
           tonemap: s.tonemapGiven ? s.tonemap : site.ao.tonemap };
}

function median(values) {   // numpy's: the mean of the two middle values of an even count
  const v = Float64Array.from(values).sort(), n = v.length;
  return n === 0 ? 0 : n % 2 ? v[(n - 1) / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

const AUTO_EXPOSURE_SIDE = 320;

function autoExposure(viewer, camera, s, site) {   // viewer.headless.auto_exposure: the window's rule
  // on frames of at most AUTO_EXPOSURE_SIDE pixels a side (the median barely moves; four
  // full-size frames would double a first frame on a software GL)
  const a = site.auto_exposure, [wr, wg, wb] = a.luminance, { width: W, height: H } = viewer.canvas;
  const k = Math.min(1, AUTO_EXPOSURE_SIDE / Math.max(W, H)), size = [Math.max(1, Math.round(W * k)), Math.max(1, Math.round(H * k))];
  let top = 0;
  for (const angle of a.angles) {
    viewer.render(camera, { ...s, rotation: s.rotation + angle }, size);
    const { linear } = viewer.readback(size[0], size[1]), lum = [];
    for (let i = 0; i < linear.length; i += 4)
      if (linear[i + 3] > 0.5) lum.push(wr * linear[i] + wg * linear[i + 1] + wb * linear[i + 2]);
    if (lum.length) top = Math.max(top, median(lum));
  }
  const ev = top > 0 ? Math.log2(a.key / top) : 0;
  return Math.min(Math.max(ev, -a.limit), a.limit);
}

const mark = (name) => { if (query.get("beacon") === "1") fetch(name).catch(() => {}); };   // the benchmark's clock

async function start() {
  mark("mark-start");
  // the fetches first: they run while the browser starts its GL (seconds on a software renderer)
  const loading = (await loadSite()).rest;
  const canvas = document.getElementById("view");
  const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true, alpha: false });
  if (!gl) throw new Error("this browser gives no WebGL2 context");
  canvas.addEventListener("webglcontextlost", () => report("the WebGL context was lost (reload the page)"));
  mark("mark-context");
  const loaded = await loading;
  mark("mark-loaded");
  const site = loaded.site, start = site.settings, cam = site.camera;
  const size = (query.get("size") || "").split("x").map(Number);
  const fixed = size.length === 2 && size.every((x) => Number.isInteger(x) && x > 0);
  const viewer = new Viewer(canvas, gl, loaded);
  mark("mark-uploaded");
  const settings = {
    mode: query.get("mode") || start.mode, rotation: numberParam("rotation", start.rotation),
    exposure: query.get("exposure") === "auto" ? "auto" : numberParam("exposure", start.exposure === "auto" ? 0 : start.exposure),
    tonemap: query.get("tonemap") || start.tonemap,
    albedo: query.has("albedo") ? numberParam("albedo", null) : start.albedo,
    exposureBase: null, tonemapGiven: query.has("tonemap"),
    mipmaps: query.get("mipmaps") !== "0", anisotropy: numberParam("anisotropy", 16), background: query.get("background") !== "0",
    auto: query.get("auto") === "1", help: query.get("help") !== "0",
  };
  if (!site.modes.includes(settings.mode)) throw new Error(`mode ${settings.mode}: the page shows ${site.modes.join(", ")}`);
  if (!(settings.tonemap in site.tonemaps)) throw new Error(`tonemap ${settings.tonemap}: choose ${Object.keys(site.tonemaps).join(", ")}`);
  const home = { eye: vec3Param("eye", cam.eye), target: vec3Param("target", cam.target), up: vec3Param("up", cam.up),
                 fov_y: numberParam("fov", cam.fov_y) };
  let camera = { ...home };
  if (query.get("compile") === "all") for (const key of Object.keys(loaded.programs)) viewer.program(key);
  const resize = () => {
    const dpr = fixed ? 1 : (window.devicePixelRatio || 1);   // device pixels, sharp on high-DPI screens
    const [w, h] = fixed ? size : [window.innerWidth, window.innerHeight];
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    canvas.style.width = `${w}px`; canvas.style.height = `${h}px`;
  };
  resize();
  if (settings.exposure === "auto" || (!query.has("exposure") && start.exposure === "auto")) {
    // picked here, from vm when the first mode is ao; ao then shows its own EV plus what the user adds
    const picked = autoExposure(viewer, camera, { ...settings, exposure: 0, mode: settings.mode === "ao" ? "vm" : settings.mode }, site);
    settings.exposure = picked;
    settings.exposureBase = picked;
    document.getElementById("exposure-picked").textContent = String(picked);
  }
  const t0 = performance.now();
  viewer.render(camera, shownSettings(settings, site));
  viewer.gl.finish();
  document.getElementById("first-frame").textContent = String(performance.now() - t0);
  mark("first-frame-drawn");   // viewer/bench/web.py
  if (query.get("test") === "1") {   // cases=MODE@DEG,...: one frame each, read back into #frames
    const b64 = (bytes) => { let t = ""; for (let i = 0; i < bytes.length; i += 32768) t += String.fromCharCode.apply(null, bytes.subarray(i, i + 32768)); return btoa(t); };
    const cases = (query.get("cases") || `${settings.mode}@${settings.rotation}`).split(",");
    const frames = cases.map((c) => {
      const [mode, deg] = c.split("@");
      if (!site.modes.includes(mode)) throw new Error(`mode ${mode}: the page shows ${site.modes.join(", ")}`);
      viewer.render(camera, shownSettings({ ...settings, mode, rotation: Number(deg) }, site));
      const { linear, shown } = viewer.readback(canvas.width, canvas.height);
      return { mode, rotation: Number(deg), linear: b64(new Uint8Array(linear.buffer)), display: b64(shown) };
    });
    document.getElementById("frames").textContent = JSON.stringify(frames);
    document.getElementById("status").textContent = state.errors.length ? "failed" : "done";
    return;
  }
  // interaction, as viewer/app.py's window
  const overlay = document.getElementById("overlay"), helpNode = document.getElementById("help");
  const slider = document.getElementById("rotation"), exposure = document.getElementById("exposure");
  let drag = null, last = performance.now(), dirty = true;
  const redraw = () => { dirty = true; };
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerdown", (e) => { drag = { env: e.button === 2 || e.shiftKey, x: e.clientX, y: e.clientY }; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.env) settings.rotation = (((settings.rotation + dx * 0.5) % 360) + 360) % 360;
    else camera = orbit(camera, -dx * 0.01, dy * 0.01);
    redraw();
  });
  canvas.addEventListener("wheel", (e) => { e.preventDefault(); camera = orbit(camera, 0, 0, Math.pow(0.9, -Math.sign(e.deltaY))); redraw(); }, { passive: false });
  slider.addEventListener("input", () => { settings.rotation = Number(slider.value); redraw(); });
  exposure.addEventListener("input", () => { settings.exposure = Number(exposure.value); redraw(); });
  window.addEventListener("resize", () => { if (!fixed) { resize(); redraw(); } });
  window.addEventListener("keydown", (e) => {
    const k = e.key.toLowerCase();
    if (/^[1-8]$/.test(k)) {
      const mode = site.ui.key_modes[Number(k) - 1];
      if (site.modes.includes(mode)) settings.mode = mode;
      else report(`mode ${mode} shows a map stored per rotation: not in the web export`);
    } else if (k === "a") settings.auto = !settings.auto;
    else if (k === "e") settings.exposure += e.shiftKey ? -0.5 : 0.5;
    else if (k === "t") { const cycle = site.ui.tonemap_cycle, i = cycle.indexOf(shownSettings(settings, site).tonemap); settings.tonemap = cycle[(i + 1) % cycle.length]; settings.tonemapGiven = true; }
    else if (k === "b") settings.background = !settings.background;
    else if (k === "m") settings.mipmaps = !settings.mipmaps;
    else if (k === "c") settings.albedo = settings.albedo === null ? (site.grey === null ? 0.8 : site.grey) : null;
    else if (k === "h") settings.help = !settings.help;
    else if (k === "r") camera = { ...home };
    else return;
    redraw();
  });
  const tick = (now) => {
    const dt = (now - last) / 1000;
    last = now;
    if (settings.auto) { settings.rotation = (settings.rotation + site.ui.auto_rotate_deg_per_s * dt) % 360; dirty = true; }
    if (dirty) {
      const shown = shownSettings(settings, site);
      viewer.render(camera, shown);
      slider.value = String(settings.rotation);
      exposure.value = String(settings.exposure);
      overlay.textContent = `mode ${settings.mode}   env ${settings.rotation.toFixed(1)} deg${settings.auto ? " (auto)" : ""}   ` +
        `exposure ${shown.exposure.toFixed(1)} EV   ${shown.tonemap}   ${shown.albedo !== null ? "grey " + shown.albedo : site.grey === null ? "base colour" : "grey " + site.grey}`;
      helpNode.style.display = settings.help ? "block" : "none";
      dirty = false;
    }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}

start().catch((e) => {
  report(e && e.message ? e.message : e);
  const status = document.getElementById("status");
  if (status) status.textContent = "failed";
});
