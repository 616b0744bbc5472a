// #/study: open a study table (JSON, e.g. a study job's result or its table
// export) from a file or pasted text and see its M +- SD panels and CSV.
import { clear, h } from './dom.js';
import { normaliseStudy, renderStudy } from './study.js';

export async function renderStudyPage() {
  const out = h('div', { id: 'study-out' });
  const error = h('p', { class: 'field-error', id: 'study-error', role: 'alert' });
  const file = h('input', { type: 'file', id: 'study-file', accept: '.json,application/json' });
  const text = h('textarea', { id: 'study-text', rows: 6, spellcheck: 'false', 'aria-describedby': 'study-error' });
  let stem = 'study';
  function show(json) {
    clear(out);
    error.textContent = '';
    try {
      renderStudy(out, normaliseStudy(JSON.parse(json)), stem);
    } catch (e) {
      error.textContent = e instanceof SyntaxError ? `Not JSON: ${e.message}` : e.message;
    }
  }
  file.addEventListener('change', async () => {
    const f = file.files[0];
    if (!f) return;
    stem = f.name.replace(/\.json$/i, '') || 'study';
    const t = await f.text();
    text.value = t;
    show(t);
  });
  const el = h('section', {},
    h('h1', {}, 'Study table'),
    h('p', { class: 'muted' }, 'A study sweeps one parameter and repeats the GA at each value. Open its table to plot M with SD error bars against the swept value, one panel per metric, and download it as CSV. Study jobs show the same panels under their Plots tab.'),
    h('div', { class: 'card' },
      h('label', { for: 'study-file' }, 'Study table file (JSON)'), file,
      h('label', { for: 'study-text', style: 'margin-top: 0.8em' }, 'or paste the JSON'), text,
      h('div', { class: 'buttons' }, h('button', { type: 'button', id: 'study-show', onclick: () => show(text.value) }, 'Show')),
      error),
    out);
  return { el, title: 'Study table' };
}
