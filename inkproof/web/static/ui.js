// The page's controls, notices and timing panel: DOM only, no state of the viewer.
//
// app.js owns the state and calls these; user actions come back through the handlers given to
// `bindControls`. Element ids are those of index.html.

export const $ = (id) => document.getElementById(id);

function el(tag, props = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(props)) {
    if (key === 'dataset') Object.assign(node.dataset, value);
    else if (key in node) node[key] = value;
    else node.setAttribute(key, value);
  }
  node.append(...children);
  return node;
}

// --- notices ------------------------------------------------------------------------------------

export function showNotice(text) {
  const node = $('notice');
  node.textContent = text ?? '';
  node.hidden = !text;
}

export function noticeText() {
  const node = $('notice');
  return node.hidden ? '' : node.textContent;
}

export function showError(text) {
  const node = $('error');
  node.textContent = text ?? '';
  node.hidden = !text;
}

/** The camera indicator: on while the camera stream runs. The preview of the camera image is
 *  opt-in ("Show the camera image"): compositing a live <video> costs a CPU renderer (SwiftShader)
 *  about a third of its frame rate (benchmarks/web_fps.py: 26 → 39 fps at 1024×768). */
export function showCameraOn(on) {
  $('camera-indicator').hidden = !on;
  $('preview-toggle').hidden = !on;
  $('camera-preview').hidden = !(on && $('show-preview').checked);
}

/** What the indicator shows right now ('' when hidden): the reports carry it. */
export function cameraIndicatorText() {
  const node = $('camera-indicator');
  return node.hidden ? '' : node.textContent;
}

// --- view controls ------------------------------------------------------------------------------

/**
 * Environment choices: 'webcam' (when the camera runs), 'frame' (the frozen --frame image),
 * 'preset:NAME' for each preset, 'file' (an --env FILE), 'upload' (pick an HDR file), and
 * 'uploaded' once one is loaded.
 */
export function setEnvironmentChoices({ webcam, frame, presets, file, uploaded, selected }) {
  const select = $('environment');
  select.replaceChildren(
    ...(webcam ? [el('option', { value: 'webcam', textContent: 'webcam (live)' })] : []),
    ...(frame ? [el('option', { value: 'frame', textContent: 'frozen frame (--frame)' })] : []),
    ...presets.map((name) => el('option', { value: `preset:${name}`, textContent: `preset: ${name}` })),
    ...(file ? [el('option', { value: 'file', textContent: 'file (--env)' })] : []),
    ...(uploaded ? [el('option', { value: 'uploaded', textContent: `file: ${uploaded}` })] : []),
    el('option', { value: 'upload', textContent: 'HDR file…' }),
  );
  select.value = selected;
}

export function setViewSettings({ viewModel, clamp, bloom, frozen, freezeEnabled }) {
  $('view-model').value = viewModel;
  $('clamp').value = clamp;
  $('bloom').value = String(bloom);
  $('bloom-value').value = bloom > 0 ? bloom.toFixed(2) : 'off';
  $('freeze').checked = frozen;
  $('freeze').disabled = !freezeEnabled;
}

export function showPath(id, text) {
  $(id).value = text;
}

// --- separations and inks -----------------------------------------------------------------------

/** One checkbox per separation (all on at start, as the job prints). */
export function buildSeparations(names, enabled, onChange) {
  $('separations').replaceChildren(...names.map((name) => {
    const box = el('input', { type: 'checkbox', checked: enabled[name] !== false, dataset: { separation: name } });
    box.addEventListener('change', () => onChange(name, box.checked));
    return el('label', { className: 'check' }, box, name);
  }));
}

function slider(label, { min, max, step, value }, onInput) {
  const out = el('span', { className: 'value', textContent: Number(value).toFixed(3) });
  const input = el('input', { type: 'range', min, max, step, value });
  input.addEventListener('input', () => {
    out.textContent = Number(input.value).toFixed(3);
    onInput(Number(input.value));
  });
  return el('label', {}, label, out, input);
}

function srgbEncode(linear) {
  const v = Math.max(0, Math.min(1, linear));
  return v <= 0.0031308 ? 12.92 * v : 1.055 * v ** (1 / 2.4) - 0.055;
}

// Slider ranges: perceptual roughness from a near-mirror foil (0.02; the renderer's floor) to
// fully rough; metal fraction and the normal-incidence reflectance f0 as fractions.
export const ROUGHNESS_RANGE = { min: 0.02, max: 1, step: 0.01 };
export const FRACTION_RANGE = { min: 0, max: 1, step: 0.01 };
export const F0_RANGE = { min: 0, max: 1, step: 0.005 };

/**
 * Sliders for every metallic ink: roughness, metal fraction, f0 (linear display RGB, with a
 * swatch of it encoded for sRGB). onChange(name, {roughness, f0, metal_fraction}) on each move.
 */
export function buildInks(inks, onChange) {
  const metallic = Object.entries(inks).filter(([, ink]) => ink.metallic);
  $('section-inks').hidden = metallic.length === 0;
  $('inks').replaceChildren(...metallic.map(([name, ink]) => {
    const value = { roughness: ink.roughness, f0: [...ink.f0], metal_fraction: ink.metal_fraction };
    const swatch = el('span', { className: 'swatch' });
    const paint = () => {
      const [r, g, b] = value.f0.map((c) => Math.round(255 * srgbEncode(c)));
      swatch.style.background = `rgb(${r} ${g} ${b})`;
    };
    paint();
    const changed = () => onChange(name, { roughness: value.roughness, f0: [...value.f0], metal_fraction: value.metal_fraction });
    return el('fieldset', { dataset: { ink: name } },
      el('legend', {}, name, ' ', swatch),
      slider('roughness', { ...ROUGHNESS_RANGE, value: value.roughness }, (v) => { value.roughness = v; changed(); }),
      slider('metal fraction', { ...FRACTION_RANGE, value: value.metal_fraction }, (v) => { value.metal_fraction = v; changed(); }),
      ...['R', 'G', 'B'].map((channel, i) => slider(`f0 ${channel} (linear)`, { ...F0_RANGE, value: value.f0[i] },
        (v) => { value.f0[i] = v; paint(); changed(); })),
    );
  }));
}

// --- screen size --------------------------------------------------------------------------------

export function showSize({ pageMm, cssPxPerMm, source, shownFraction, canvas }) {
  const from = { server: 'from --view-dpi', calibrated: 'calibrated', default: 'CSS default 96 px/in — calibrate below' }[source];
  const size = `${pageMm[0].toFixed(1)} × ${pageMm[1].toFixed(1)} mm`;
  const shown = shownFraction >= 0.9995 ? 'at physical size' : `at ${(100 * shownFraction).toFixed(0)} % (fitted)`;
  $('size-line').textContent = `${size} shown ${shown}; ${cssPxPerMm.toFixed(3)} CSS px/mm (${from}); canvas ${canvas[0]}×${canvas[1]} px`;
}

export function showCalibration(cssPxPerMm, widthMm) {
  $('px-per-mm').value = cssPxPerMm.toFixed(3);
  $('card-bar').style.width = `${(cssPxPerMm * widthMm).toFixed(2)}px`;
}

// --- timing -------------------------------------------------------------------------------------

const fmt = (v, digits = 1) => (v == null || !Number.isFinite(v) ? '–' : v.toFixed(digits));

export function showTiming({ renderMs, fps, eyeAgeMs, posted, answered, dropped, faceFound, eye }) {
  $('t-render').textContent = `${fmt(renderMs, 2)} ms`;
  $('t-fps').textContent = `${fmt(fps)} fps`;
  $('t-age').textContent = eyeAgeMs == null ? '– (no camera)' : `${fmt(eyeAgeMs, 0)} ms`;
  $('t-frames').textContent = posted == null ? '–' : `${posted} / ${answered} (${dropped} dropped)`;
  $('t-face').textContent = faceFound == null ? '–' : faceFound ? 'yes' : 'no';
  $('t-eye').textContent = eye.map((c) => c.toFixed(0)).join(', ');
}

// --- wiring -------------------------------------------------------------------------------------

/** Connect the static controls of index.html to `handlers` (see app.js). */
export function bindControls(handlers) {
  $('environment').addEventListener('change', (e) => {
    if (e.target.value === 'upload') {
      $('hdr-file').click();
      e.target.value = handlers.currentEnvironment();  // until a file is chosen and loaded
    } else {
      handlers.environment(e.target.value);
    }
  });
  $('hdr-file').addEventListener('change', (e) => {
    const file = e.target.files?.[0];
    if (file) handlers.upload(file);
    e.target.value = '';
  });
  $('freeze').addEventListener('change', (e) => handlers.freeze(e.target.checked));
  $('show-preview').addEventListener('change', (e) => {
    $('camera-preview').hidden = !(e.target.checked && !$('camera-indicator').hidden);
  });
  $('view-model').addEventListener('change', (e) => handlers.viewModel(e.target.value));
  $('clamp').addEventListener('change', (e) => handlers.clamp(e.target.value));
  $('bloom').addEventListener('input', (e) => {
    const v = Number(e.target.value);
    $('bloom-value').value = v > 0 ? v.toFixed(2) : 'off';
    handlers.bloom(v);
  });
  $('save-proof').addEventListener('click', () => handlers.saveProof());
  $('save-inks').addEventListener('click', () => handlers.saveInks());
  $('fit').addEventListener('change', (e) => handlers.fit(e.target.checked));
  $('px-per-mm').addEventListener('input', (e) => handlers.previewCalibration(Number(e.target.value)));
  $('calibration-save').addEventListener('click', () => handlers.saveCalibration(Number($('px-per-mm').value)));
  $('calibration-reset').addEventListener('click', () => handlers.resetCalibration());
}
