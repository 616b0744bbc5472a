// Models: the built-in and uploaded models (GET /v1/models), one model's joint
// tree and FDOF ranges (GET /v1/models/{name}), and a model file checked with
// POST /v1/models:validate (diagnostics with line, column and field) or
// uploaded with POST /v1/models.
import { modelsApi } from './api.js';
import { clear, h, num } from './dom.js';
import { errorBox } from './job_detail.js';

const vec = (v) => `[${(v || []).map((x) => num(x, 3)).join(', ') || '0, 0, 0'}]`;

function limbView(title, limb) {
  if (!limb) return null;
  // The chain root -> joints[0] -> ... -> end effector as a nested tree.
  let tree = null;
  for (const j of [...(limb.joints || [])].reverse()) {
    const fd = (j.fdofs || []).map((f) => f.name).join(', ');
    tree = h('li', {}, h('strong', {}, j.name), fd ? h('span', { class: 'muted' }, ` \u2014 ${fd}`) : h('span', { class: 'muted' }, ' (rigid)'),
      tree ? h('ul', {}, tree) : null);
  }
  const rows = [];
  for (const j of limb.joints || []) {
    for (const f of j.fdofs || []) {
      rows.push(h('tr', { dataset: { fdof: f.name } }, h('td', {}, j.name), h('th', { scope: 'row' }, f.name),
        h('td', {}, vec((f.min || {}).r_deg)), h('td', {}, vec((f.neutral || {}).r_deg)), h('td', {}, vec((f.max || {}).r_deg)),
        h('td', {}, `${vec((f.min || {}).t_cm)} \u2192 ${vec((f.max || {}).t_cm)}`)));
    }
  }
  return h('section', { class: 'card', dataset: { limb: title } },
    h('h2', {}, `${title} limb`),
    h('p', { class: 'muted' }, `Root element ${limb.root || '?'}; default step ${num(limb.default_step_length_hip_heights || 0)} hip heights; world_from_root ${vec(limb.world_from_root_r_deg)} deg.`),
    h('h3', {}, 'Joint tree'),
    h('ul', { class: 'tree' }, h('li', {}, h('strong', {}, limb.root || 'root'), h('span', { class: 'muted' }, ' (root element)'), tree ? h('ul', {}, tree) : null)),
    h('h3', {}, 'FDOF ranges'),
    h('div', { class: 'table-wrap' }, h('table', { class: 'fdof-table' },
      h('caption', { class: 'muted', style: 'text-align:left' }, 'Each FDOF interpolates its joint between the configurations at -1, 0 and +1 (rotations x, y, z in degrees; translations in cm).'),
      h('thead', {}, h('tr', {}, ['joint', 'FDOF', 'rotation at -1', 'neutral', 'rotation at +1', 'translation -1 \u2192 +1'].map((t) => h('th', { scope: 'col' }, t)))),
      h('tbody', {}, rows))));
}

function uploader() {
  const file = h('input', { type: 'file', id: 'model-file', accept: '.textproto,.txtpb,.txt,.json' });
  const format = h('select', { id: 'model-format' }, h('option', { value: 'textproto' }, 'protobuf text format'), h('option', { value: 'json' }, 'JSON'));
  const text = h('textarea', { id: 'model-text', rows: 12, spellcheck: 'false', 'aria-describedby': 'model-diagnostics' });
  const out = h('div', { id: 'model-diagnostics', 'aria-live': 'polite' });
  const listing = h('div', { class: 'listing', id: 'model-listing', hidden: true, 'aria-label': 'The file with the problem lines marked' });
  file.addEventListener('change', async () => {
    const f = file.files[0];
    if (!f) return;
    text.value = await f.text();
    format.value = /\.json$/i.test(f.name) ? 'json' : 'textproto';
  });
  function goToLine(line, column) {
    const lines = text.value.split('\n');
    let pos = 0;
    for (let i = 0; i < line - 1 && i < lines.length; i++) pos += lines[i].length + 1;
    pos += Math.max(0, (column || 1) - 1);
    text.focus();
    text.setSelectionRange(pos, pos);
  }
  function showDiagnostics(list) {
    clear(listing);
    const bad = new Set(list.map((d) => d.line).filter(Boolean));
    text.value.split('\n').forEach((l, i) => listing.append(h('div', { class: bad.has(i + 1) ? 'bad' : '' }, h('span', { class: 'ln' }, String(i + 1)), l)));
    listing.hidden = !bad.size;
    return h('ul', { class: 'diagnostics' }, list.map((d) => h('li', {},
      d.line ? h('button', { type: 'button', class: 'secondary', onclick: () => goToLine(d.line, d.column) },
        `line ${d.line}${d.column ? `, column ${d.column}` : ''}`) : h('span', {}, 'file'),
      ' ', d.field ? h('code', {}, d.field) : null, `: ${d.reason || ''}`)));
  }
  async function validate() {
    clear(out);
    try {
      const r = await modelsApi.validate(text.value, format.value);
      if (r.valid) {
        const s = r.summary || {};
        listing.hidden = true;
        out.append(h('p', { class: 'cached', role: 'status' }, `Valid: ${s.name || ''}${s.display_name ? ` (${s.display_name})` : ''}, ${s.quadruped ? 'quadruped' : 'biped'}.`));
      } else {
        const list = r.diagnostics || [];
        out.append(h('div', { class: 'error-box', role: 'alert' }, h('strong', {}, `${list.length} problem${list.length === 1 ? '' : 's'}:`), showDiagnostics(list)));
      }
    } catch (e) {
      out.append(errorBox(e, 'Validation failed'));
    }
  }
  async function upload() {
    clear(out);
    try {
      const r = await modelsApi.upload(text.value, format.value);
      out.append(h('p', { class: 'cached', role: 'status' }, `Uploaded ${r.name || (r.summary || {}).name || 'the model'}.`));
    } catch (e) {
      if (e.httpStatus === 404 || e.httpStatus === 501) {
        out.append(h('div', { class: 'error-box', role: 'alert' }, 'This server does not accept model uploads yet (POST /v1/models). Validate checks the file meanwhile.'));
        return;
      }
      out.append(errorBox(e, 'Upload refused'));
      // An upload refused for problems in the file: show them as validation does.
      if (e.status === 'INVALID_ARGUMENT') {
        try {
          const r = await modelsApi.validate(text.value, format.value);
          if (!r.valid) out.append(showDiagnostics(r.diagnostics || []));
        } catch { /* the error above stands */ }
      }
    }
  }
  return h('section', { class: 'card', id: 'model-upload' },
    h('h2', {}, 'Check or upload a model file'),
    h('div', { class: 'row' },
      h('div', {}, h('label', { for: 'model-file' }, 'Model file'), file),
      h('div', {}, h('label', { for: 'model-format' }, 'Format'), format)),
    h('label', { for: 'model-text', style: 'margin-top: 0.8em' }, 'File text'), text,
    h('div', { class: 'buttons' },
      h('button', { type: 'button', id: 'model-validate', onclick: validate }, 'Validate'),
      h('button', { type: 'button', class: 'secondary', id: 'model-upload-btn', onclick: upload }, 'Upload')),
    out, listing);
}

export async function renderModels(name) {
  const el = h('section', {});
  if (name) {
    el.append(h('p', {}, h('a', { href: '#/models' }, '\u2190 All models')));
    try {
      // GetModel returns a ModelResource: {summary, model}.
      const res = await modelsApi.get(name);
      const m = res.model || res;
      el.append(h('h1', {}, m.display_name || m.name), h('p', { class: 'muted' }, `${m.name}${m.source ? ` \u2014 ${m.source}` : ''}`),
        limbView('Hind', m.hind), limbView('Fore', m.fore),
        m.trunk ? h('section', { class: 'card' }, h('h2', {}, 'Trunk'), h('p', {},
          `${m.trunk.vertebra_count || 0} vertebrae over ${num(m.trunk.length_cm || 0)} cm; mediolateral \u00b1${num(m.trunk.mediolateral_deg || 0)} deg, dorsoventral \u00b1${num(m.trunk.dorsoventral_deg || 0)} deg per vertebra.`)) : null);
    } catch (e) {
      el.append(errorBox(e, e.httpStatus === 404 ? 'No such model' : 'Could not load the model'));
    }
    return { el, title: name };
  }
  el.append(h('h1', {}, 'Models'));
  const tbody = h('tbody', { id: 'models-body' });
  el.append(h('div', { class: 'table-wrap' }, h('table', { id: 'models-table' },
    h('thead', {}, h('tr', {}, ['model', 'name', 'kind', 'origin', 'FDOFs (hind, fore)'].map((t) => h('th', { scope: 'col' }, t)))), tbody)));
  try {
    for (const m of (await modelsApi.list()).models || []) {
      tbody.append(h('tr', { dataset: { model: m.name } },
        h('td', {}, h('a', { href: `#/models/${encodeURIComponent(m.name)}` }, m.name)), h('td', {}, m.display_name || ''),
        h('td', {}, m.quadruped ? 'quadruped' : 'biped'), h('td', {}, m.builtin ? 'built-in' : 'uploaded'),
        h('td', {}, (m.fdof_counts || []).join(', '))));
    }
  } catch (e) {
    el.append(errorBox(e, 'Could not load the models'));
  }
  el.append(uploader());
  return { el, title: 'Models' };
}
