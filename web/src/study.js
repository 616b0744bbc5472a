// Study tables: one row per sweep point with the swept value(s) and
// M and SD over the repeats of each metric. This module is the boundary: it
// normalises the table, renders one panel per metric (M with SD error bars
// against the swept value) and writes the CSV. The shape it expects (see
// web/README.md):
//
//   {"sweep": [{"field": "ga.tournament_probability", "values": [0, 0.5]}], "repeats": 10,
//    "rows": [{"point": {"ga.tournament_probability": 0}, "n": 10,
//              "metrics": {"fitness": {"mean": 12.3, "sd": 1.1}, "observables.yaw_deg": {...}}}]}
//
// A "metrics" array of names (the server's StudyResult has one) orders the
// panels and CSV columns. Also accepted: the table under a "study" or "table" key; "values" for
// "point"; "m"/"M" for "mean" and "SD" for "sd"; and a columnar form
// {"columns": ["ga.x", "n", "fitness_mean", "fitness_sd", ...], "rows": [[...], ...]}.
import { download, h, s } from './dom.js';
import { optimumTable } from './optimum.js';
import { chart, extent } from './svg_chart.js';

const SERIES = ['#c0392b', '#2e6fd8', '#27ae60', '#8e44ad', '#d35400', '#16a2b8', '#7f8c8d'];

function fail(msg) { throw new Error(`study table: ${msg}`); }

export function normaliseStudy(input) {
  let t = input;
  if (t && typeof t === 'object' && !Array.isArray(t.rows)) t = t.study || t.table || t;
  if (!t || !Array.isArray(t.rows)) fail('no "rows" array');
  let axes = (t.sweep || t.axes || []).map((a) => (typeof a === 'string' ? a : a.field)).filter(Boolean);
  const rows = [];
  if (Array.isArray(t.columns)) {
    const cols = t.columns.map(String);
    const metricCols = new Map();
    cols.forEach((c, i) => {
      const m = c.match(/^(.*?)[_ ](mean|m|M|sd|SD)$/);
      if (!m) return;
      const e = metricCols.get(m[1]) || {};
      e[/^(sd|SD)$/.test(m[2]) ? 'sd' : 'mean'] = i;
      metricCols.set(m[1], e);
    });
    if (!axes.length) axes = cols.filter((c, i) => c !== 'n' && ![...metricCols.values()].some((e) => e.mean === i || e.sd === i));
    for (const r of t.rows) {
      if (!Array.isArray(r)) fail('with "columns", each row must be an array');
      const point = {};
      for (const a of axes) point[a] = r[cols.indexOf(a)];
      const metrics = {};
      for (const [name, e] of metricCols) metrics[name] = { mean: Number(r[e.mean]), sd: e.sd === undefined ? 0 : Number(r[e.sd]) };
      rows.push({ point, n: cols.includes('n') ? Number(r[cols.indexOf('n')]) : undefined, metrics });
    }
  } else {
    for (const r of t.rows) {
      const point = r.point || r.values || r.sweep_point || {};
      if (!axes.length) axes = Object.keys(point);
      const metrics = {};
      for (const [name, v] of Object.entries(r.metrics || {})) {
        if (v === null || typeof v !== 'object') fail(`metric "${name}" must be an object with mean and sd`);
        metrics[name] = { mean: Number(v.mean ?? v.m ?? v.M), sd: Number(v.sd ?? v.SD ?? 0) };
        // The spread, when the table has it (the server's MetricStats).
        for (const k of ['min', 'max', 'p05', 'p95']) if (v[k] !== undefined) metrics[name][k] = Number(v[k]);
      }
      rows.push({ point, n: r.n ?? r.count, metrics });
    }
  }
  if (!axes.length) fail('no swept field (sweep[].field)');
  // A server study result (gaga.v1.StudyResult) lists its metric names in
  // table order under "metrics"; its rows' metric maps have no set order.
  const metrics = Array.isArray(t.metrics) ? t.metrics.filter((m) => typeof m === 'string' && rows.some((r) => r.metrics[m])) : [];
  for (const r of rows) for (const m of Object.keys(r.metrics)) if (!metrics.includes(m)) metrics.push(m);
  if (!metrics.length) fail('no metrics');
  const childIds = rows.map((r, i) => {
    const src = t.rows[i];
    return Array.isArray(src && src.child_ids) ? src.child_ids.map(String) : [];
  });
  rows.forEach((r, i) => { r.childIds = childIds[i]; r.failed = (t.rows[i] && t.rows[i].failed) || 0; });
  return { axes, metrics, rows, repeats: t.repeats, units: t.units || {} };
}

function csvCell(v) {
  if (v === undefined || v === null) return '';
  const text = typeof v === 'object' ? JSON.stringify(v) : String(v);
  return /[",\n]/.test(text) ? `"${text.replace(/"/g, '""')}"` : text;
}

// Header: the swept fields, n, then <metric>_mean and <metric>_sd per metric.
export function studyCsv(table) {
  const head = [...table.axes, 'n', ...table.metrics.flatMap((m) => [`${m}_mean`, `${m}_sd`])];
  const lines = [head.map(csvCell).join(',')];
  for (const r of table.rows) {
    lines.push([...table.axes.map((a) => r.point[a]), r.n,
      ...table.metrics.flatMap((m) => (r.metrics[m] ? [r.metrics[m].mean, r.metrics[m].sd] : ['', '']))].map(csvCell).join(','));
  }
  return `${lines.join('\n')}\n`;
}

function unitOf(metric, units = {}) {
  if (units[metric] !== undefined) return units[metric];
  if (/_deg$/.test(metric)) return 'deg';
  if (/_cm$/.test(metric)) return 'cm';
  return '';
}

const OBSERVABLES = { pitch_deg: 'body pitch', yaw_deg: 'body yaw', roll_deg: 'body roll', lateral_cm: 'lateral displacement', vertical_cm: 'vertical displacement' };
const TRUNK = { dorsoventral_deg: 'trunk dorsoventral bending', mediolateral_deg: 'trunk mediolateral bending', roll_deg: 'trunk roll',
  length_change_cm: 'trunk length change', join_fore_rd: 'trunk join at fore RD (normalised)', join_fore_rlu: 'trunk join at fore RLU (normalised)' };

// A metric name of the server's study table (server/spec/study.h) in words,
// with its unit: "hind.observables.yaw_deg" -> "hind: body yaw excursion (deg)".
export function metricLabel(metric, units = {}) {
  const unit = unitOf(metric, units);
  const withUnit = (text) => (unit ? `${text} (${unit})` : text);
  let m = metric, pair = '';
  const p = m.match(/^(hind|fore)\.(.*)$/);
  if (p) { pair = `${p[1]}: `; m = p[2]; }
  let text;
  let q;
  if (m === 'fitness') text = 'fitness';
  else if ((q = m.match(/^best_at\.(\d+)$/))) text = `best fitness at iteration ${q[1]}`;
  else if ((q = m.match(/^error_terms\.(\w+)$/))) text = q[1] === 'total' ? 'total error' : `${q[1] === 'fdof' ? 'FDOF' : q[1]} error term`;
  else if ((q = m.match(/^observables\.(\w+)$/)) && OBSERVABLES[q[1]]) text = `${OBSERVABLES[q[1]]} excursion`;
  else if ((q = m.match(/^excursion\.(.+?)_(deg|cm)$/))) text = `${q[1]} excursion`;
  else if ((q = m.match(/^trunk\.(\w+)$/)) && TRUNK[q[1]]) text = TRUNK[q[1]];
  else if (m === 'quad.ipsilateral_phase') text = 'ipsilateral phase (stride fraction)';
  else if (m === 'optimum_fitness') return `${pair}optimum fitness (exact, or a proven bound)`;
  else if (m === 'optimality_gap') return `${pair}optimality gap (fitness below the optimum)`;
  else if (m === 'optimality_gap_relative') return `${pair}relative optimality gap (fraction of the optimum)`;
  else if ((q = m.match(/^refine\.(\w+)$/))) text = `refinement: ${q[1].replace(/_/g, ' ')}`;
  else return withUnit(metric);
  return withUnit(`${pair}${text}`);
}

// The sweep points with links to their child jobs (one per repeat) and to
// the comparison of a point's repeats.
function childrenTable(table) {
  return h('details', { class: 'card', id: 'study-children', open: true },
    h('summary', {}, h('strong', {}, 'Sweep points and their child jobs')),
    h('div', { class: 'table-wrap' }, h('table', {},
      h('thead', {}, h('tr', {}, table.axes.map((a) => h('th', { scope: 'col' }, a)),
        h('th', { scope: 'col', class: 'num' }, 'n'), h('th', { scope: 'col', class: 'num' }, 'failed'),
        h('th', { scope: 'col' }, 'child jobs (repeats)'), h('th', { scope: 'col' }, 'compare'))),
      h('tbody', {}, table.rows.map((r, i) => h('tr', { dataset: { point: i } },
        table.axes.map((a) => h('td', {}, typeof r.point[a] === 'object' ? JSON.stringify(r.point[a]) : String(r.point[a]))),
        h('td', { class: 'num' }, r.n ?? ''), h('td', { class: 'num' }, r.failed || 0),
        h('td', { class: 'children' }, (r.childIds || []).map((id, k) => [k ? ' ' : '',
          h('a', { href: `#/jobs/${id}`, class: 'child-link', 'aria-label': `Repeat ${k + 1} of point ${i + 1}: job ${id}` }, h('code', {}, id.includes('-') ? id.slice(id.lastIndexOf('-') + 1) : id.slice(0, 8)))])),
        h('td', {}, (r.childIds || []).length > 1
          ? h('a', { href: `#/compare?ids=${r.childIds.join(',')}`, class: 'compare-repeats' }, `compare ${r.childIds.length} repeats`) : '')))))));
}

// One panel per metric; returns the panel elements.
export function renderStudy(container, table, fileStem = 'study') {
  const [xField, ...groupFields] = table.axes;
  const xs = table.rows.map((r) => r.point[xField]);
  const numeric = xs.every((v) => typeof v === 'number' || (typeof v === 'string' && v.trim() !== '' && Number.isFinite(Number(v))));
  const cats = numeric ? [] : [...new Set(xs.map((v) => JSON.stringify(v)))];
  const xOf = (v) => (numeric ? Number(v) : cats.indexOf(JSON.stringify(v)));
  const groupKey = (r) => groupFields.map((f) => `${f}=${JSON.stringify(r.point[f])}`).join(', ');
  const groups = [...new Set(table.rows.map(groupKey))];

  const csvButton = h('button', { class: 'secondary', id: 'study-csv', type: 'button', onclick: () => download(`${fileStem}.csv`, studyCsv(table), 'text/csv') }, 'Download CSV');
  const summary = h('p', { class: 'muted', id: 'study-summary' },
    `${table.rows.length} sweep points over ${table.axes.join(' x ')}; ${table.metrics.length} metrics` +
    `${table.repeats ? `; ${table.repeats} repeats per point` : ''}. Points are M, bars +-1 SD.`);
  const panels = h('div', { class: 'panels', id: 'study-panels' });
  container.append(h('div', { class: 'row' }, summary, csvButton), panels);
  if (groups.length > 1) {
    container.insertBefore(h('div', { class: 'legend' }, groups.map((g, i) =>
      h('span', {}, h('span', { class: 'swatch', style: `background:${SERIES[i % SERIES.length]}` }), g))), panels);
  }
  if (table.rows.some((r) => r.childIds && r.childIds.length)) container.insertBefore(childrenTable(table), panels);
  const optimum = optimumTable(table);
  if (optimum) container.insertBefore(optimum, panels);
  const out = [];
  for (const metric of table.metrics) {
    const pts = table.rows.filter((r) => r.metrics[metric] && Number.isFinite(r.metrics[metric].mean));
    const ys = pts.flatMap((r) => [r.metrics[metric].mean - (r.metrics[metric].sd || 0), r.metrics[metric].mean + (r.metrics[metric].sd || 0)]);
    const xr = numeric ? extent(pts.map((r) => xOf(r.point[xField])), 0.06) : [-0.5, cats.length - 0.5];
    const label = metricLabel(metric, table.units);
    const c = chart({ width: 420, height: 260, xRange: xr, yRange: extent(ys, 0.08), xLabel: xField,
      xCategories: numeric ? undefined : cats,
      yLabel: label, label: `${label}: mean with SD error bars against ${xField}` });
    groups.forEach((g, gi) => {
      const colour = SERIES[gi % SERIES.length];
      const gp = pts.filter((r) => groupKey(r) === g).sort((a, b) => xOf(a.point[xField]) - xOf(b.point[xField]));
      if (gp.length > 1) {
        c.plot.append(s('polyline', { fill: 'none', stroke: colour, 'stroke-width': 1.5,
          points: gp.map((r) => `${c.x(xOf(r.point[xField]))},${c.y(r.metrics[metric].mean)}`).join(' ') }));
      }
      for (const r of gp) {
        const { mean, sd } = r.metrics[metric];
        const px = c.x(xOf(r.point[xField])), lo = c.y(mean - (sd || 0)), hi = c.y(mean + (sd || 0));
        c.plot.append(
          s('line', { class: 'errbar', x1: px, x2: px, y1: lo, y2: hi, stroke: colour }),
          s('line', { x1: px - 4, x2: px + 4, y1: lo, y2: lo, stroke: colour }),
          s('line', { x1: px - 4, x2: px + 4, y1: hi, y2: hi, stroke: colour }),
          s('circle', { class: 'mean', cx: px, cy: c.y(mean), r: 3.5, fill: colour },
            s('title', {}, `${xField} = ${JSON.stringify(r.point[xField])}${g ? ` (${g})` : ''}: M ${mean}, SD ${sd}${r.n ? `, n ${r.n}` : ''}`)));
      }
    });
    const panel = h('figure', { class: 'panel', dataset: { metric }, style: 'margin:0' },
      h('h3', { title: metric }, label), c.svg);
    panels.append(panel);
    out.push(panel);
  }
  return out;
}
