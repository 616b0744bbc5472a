// How good the search's gait is: the optimum Find Path is measured against
// (gait.optimum_fitness: the exact optimum, or a proven upper bound when
// gait.optimum_is_bound), the GA's gap to it, the time the optimum took, and
// why the search stopped. For a job's summary (optimumRows) and for a study
// table, whose children report the same fields as the metrics
// optimum_fitness, optimality_gap and optimality_gap_relative
// (optimumTable). Fitness is dimensionless (1 / (1 + error)); relative gaps
// are shown in per cent of the optimum.
import { h, num } from './dom.js';

export const OPTIMUM_METRICS = ['optimum_fitness', 'optimality_gap', 'optimality_gap_relative'];

const pct = (x, digits = 2) => `${(100 * Number(x || 0)).toFixed(digits)} %`;

// "why the search stopped" in words, from gait.stop_reason and iterations_run.
export function searchText(g) {
  const iters = Number(g.iterations_run || 0);
  if (g.stop_reason === 'exact') return 'exact optimum (branch and bound), no GA';
  if (g.stop_reason === 'stale') return `GA, stopped after ${num(iters)} iterations (best unchanged for ga.stop_after_stale_iterations)`;
  if (g.stop_reason === 'iterations') return `GA, all ${num(iters)} iterations`;
  return '';
}

// <dt>/<dd> pairs for the gait summary: the search, the optimum (when it was
// computed) with its kind and time, and the gap.
export function optimumRows(g = {}) {
  const rows = [];
  const search = searchText(g);
  if (search) rows.push(h('dt', {}, 'Search'), h('dd', { id: 'gait-search' }, search));
  const opt = Number(g.optimum_fitness || 0);
  if (!(opt > 0)) return rows;
  const bound = Boolean(g.optimum_is_bound);
  const secs = Number(g.optimum_seconds || 0);
  rows.push(
    h('dt', {}, bound ? 'Optimum (upper bound)' : 'Optimum'),
    h('dd', { id: 'gait-optimum' }, num(opt, 5),
      h('span', { class: 'muted' }, bound
        ? ' fitness: a proven upper bound on every candidate (the exact search stopped at its limit)'
        : ' fitness: the best over every candidate'),
      secs > 0 ? h('span', { class: 'muted', id: 'gait-optimum-seconds' }, `; found in ${num(secs)} s`) : null),
    h('dt', {}, 'Optimality gap'),
    h('dd', { id: 'gait-gap' }, Number(g.optimality_gap || 0) === 0 && !bound
      ? '0 (the gait is the optimum)'
      : `${num(g.optimality_gap, 5)} fitness = ${pct(g.optimality_gap_relative)} ${bound ? 'below the bound' : 'below the optimum'}`));
  return rows;
}

// "M ± SD" of a metric's stats, with [min, max] when the table has them;
// `scale` and `unit` for per cent.
function stat(m, digits, scale = 1, unit = '') {
  if (!m || !Number.isFinite(m.mean)) return '';
  const f = (x) => `${num(scale * x, digits)}${unit}`;
  let text = `${f(m.mean)} \u00b1 ${f(m.sd || 0)}`;
  if (Number.isFinite(m.min) && Number.isFinite(m.max)) text += ` [${f(m.min)}, ${f(m.max)}]`;
  return text;
}

// A study's fitness and optimum columns per sweep point (null when the
// table has no optimum metrics): the spread of the repeats' best fitness
// (M ± SD [min, max]), the optimum, and the gap, absolute and in per cent.
export function optimumTable(table) {
  if (!table.metrics.some((m) => OPTIMUM_METRICS.includes(m))) return null;
  const has = (m) => table.metrics.includes(m);
  const cols = [
    has('fitness') && ['fitness', 'best fitness', (r) => stat(r.metrics.fitness, 5)],
    has('optimum_fitness') && ['optimum_fitness', 'optimum fitness', (r) => stat(r.metrics.optimum_fitness, 5)],
    has('optimality_gap') && ['optimality_gap', 'gap (fitness)', (r) => stat(r.metrics.optimality_gap, 5)],
    has('optimality_gap_relative') && ['optimality_gap_relative', 'gap (% of the optimum)',
      (r) => stat(r.metrics.optimality_gap_relative, 3, 100, ' %')],
  ].filter(Boolean);
  return h('div', { class: 'card', id: 'study-optimum' },
    h('p', {}, h('strong', {}, 'The search against the optimum. '),
      h('span', { class: 'muted' }, 'Per sweep point over its repeats: M \u00b1 SD [min, max]. Fitness is 1 / (1 + error), '
        + 'dimensionless; the optimum is exact (a proven upper bound for a quadruped whose exact search stopped at its limit).')),
    h('div', { class: 'table-wrap' }, h('table', {},
      h('thead', {}, h('tr', {}, table.axes.map((a) => h('th', { scope: 'col' }, a)), h('th', { scope: 'col', class: 'num' }, 'n'),
        cols.map(([key, label]) => h('th', { scope: 'col', class: 'num', dataset: { metric: key } }, label)))),
      h('tbody', {}, table.rows.map((r) => h('tr', {},
        table.axes.map((a) => h('td', {}, typeof r.point[a] === 'object' ? JSON.stringify(r.point[a]) : String(r.point[a]))),
        h('td', { class: 'num' }, r.n ?? ''),
        cols.map(([key, , cell]) => h('td', { class: 'num', dataset: { metric: key } }, cell(r)))))))));
}
