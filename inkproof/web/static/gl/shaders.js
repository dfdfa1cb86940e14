// Shader loading for the live viewer's renderer: fetches shaders/*.glsl from the server
// (GET /shaders/<file>, docs/viewer.md) and compiles them. GLSL ES 3.00 has no #include, so every
// fragment shader is compiled as
//     #version 300 es  +  common.glsl  +  #line 1  +  <file>.frag
// (shaders/README.md); vertex shaders get only the #version line. A compile error names the
// file and its own line numbers.

const VERSION = '#version 300 es\n';

export async function loadSources(fetchText, names, vertices = ['fullscreen']) {
  const files = ['common.glsl', ...vertices.map((v) => `${v}.vert`), ...names.map((n) => `${n}.frag`)];
  const texts = await Promise.all(files.map((f) => fetchText(`shaders/${f}`)));
  const out = {};
  files.forEach((f, i) => { out[f] = texts[i]; });
  return out;
}

function compile(gl, type, source, name) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
    const log = gl.getShaderInfoLog(shader);
    gl.deleteShader(shader);
    throw new Error(`inkproof renderer: shader ${name} does not compile:\n${log}`);
  }
  return shader;
}

// A program from <vertex>.vert + <name>.frag, with its active uniforms' locations looked up once.
export function buildProgram(gl, sources, name, vertex = 'fullscreen') {
  const vs = compile(gl, gl.VERTEX_SHADER, VERSION + sources[`${vertex}.vert`], `${vertex}.vert`);
  const fsSource = `${VERSION}${sources['common.glsl']}\n#line 1\n${sources[`${name}.frag`]}`;
  const fs = compile(gl, gl.FRAGMENT_SHADER, fsSource, `${name}.frag`);
  const program = gl.createProgram();
  gl.attachShader(program, vs);
  gl.attachShader(program, fs);
  gl.linkProgram(program);
  gl.deleteShader(vs);
  gl.deleteShader(fs);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
    throw new Error(`inkproof renderer: program ${name} does not link:\n${gl.getProgramInfoLog(program)}`);
  }
  const attributes = {};
  const nAttributes = gl.getProgramParameter(program, gl.ACTIVE_ATTRIBUTES);
  for (let i = 0; i < nAttributes; i++) {
    const info = gl.getActiveAttrib(program, i);
    attributes[info.name] = gl.getAttribLocation(program, info.name);
  }
  const uniforms = {};
  const count = gl.getProgramParameter(program, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < count; i++) {
    const info = gl.getActiveUniform(program, i);
    const base = info.name.replace(/\[0\]$/, '');
    uniforms[base] = gl.getUniformLocation(program, info.name);
  }
  return { program, uniforms, attributes, name };
}
