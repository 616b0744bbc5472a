// One job: live state and progress, the spec, per-stage timings with cache
// hits (as far as the job got, the running stage with its progress), the
// error with its field violations, cancel and delete, and (once it has
// SUCCEEDED) the gait viewer, the space viewer, the plots and the downloads as
// tabs (#/jobs/ID/summary|gait|space|plots|downloads), only those the job's
// kind has (tabsFor). Polls GET /v1/jobs/ID until the job ends; a failed poll
// says so and retries (backing off up to MAX_RETRY_MS), so the page follows
// the job across a server restart. The summary ends with the result's
// provenance (a collapsible section: how it was made, a reproduce job's
// verdict, the methods paragraph with a copy button, and a Reproduce button).
import { ApiError, get, jobsApi, send } from './api.js';
import { FINISHED, clear, h, isStudy, jobKind, num, pageParam, seconds, stateBadge, time } from './dom.js';
import { progressCell, updateProgress } from './jobs.js';
import { optimumRows } from './optimum.js';

const TABS = [
  ['summary', 'Summary'],
  ['gait', 'Gait viewer'],
  ['space', 'Space viewer'],
  ['plots', 'Plots'],
  ['downloads', 'Downloads'],
];
const MAX_RETRY_MS = 5000;

// The tabs of a job by its spec: a study has its table (plots) but no gait or
// space of its own; an explore-only job has a space but no gait or plots.
export function tabsFor(spec = {}) {
  const s = spec || {};
  if (isStudy(s)) return TABS.filter(([k]) => !['gait', 'space'].includes(k));
  if (s.explore_only) return TABS.filter(([k]) => !['gait', 'plots'].includes(k));
  return TABS;
}

export function errorBox(err, title = 'Error') {
  const violations = err.violations || err.field_violations || [];
  return h('div', { class: 'error-box', role: 'alert' },
    h('strong', {}, `${title}${err.status || err.code ? ` (${err.status || err.code})` : ''}: `), err.message || '',
    violations.length ? h('ul', { class: 'violations' },
      violations.map((v) => h('li', {}, h('code', {}, v.field), `: ${v.description}`))) : null);
}

// "running (job 45%)": the running stage's cell.
function runningText(job) {
  return `running (job ${Math.round(100 * Number((job.progress || {}).fraction || 0))}%)`;
}

export async function renderJob(id, initialTab) {
  const poll = Number(pageParam('poll', 1000));
  let job = null, result = null, timer = null, stopped = false, tab = initialTab, shownState = '', summarySig = '';
  let tabs = [], failures = 0;
  const mounted = new Map();  // tab -> {el, cleanup}

  const title = h('h1', {}, 'Job ', h('code', {}, id));
  const badge = h('span', { id: 'job-state' });
  const progress = h('div', { id: 'job-progress' });
  const actions = h('div', { class: 'buttons' });
  const message = h('div', { id: 'job-message', 'aria-live': 'polite' });
  const tablist = h('div', { role: 'tablist', 'aria-label': 'Job views' });
  const panels = h('div');
  const el = h('section', {}, h('p', {}, h('a', { href: '#/jobs' }, '\u2190 All jobs')), title,
    h('div', { class: 'row' }, badge, progress, actions), message, tablist, panels);

  let tabButtons = [];
  // The tab buttons, once the job (so its kind) is known.
  function renderTabs() {
    tabs = tabsFor(job.spec);
    tabButtons = tabs.map(([key, label]) => {
      const b = h('button', {
        role: 'tab', id: `tab-${key}`, 'aria-controls': `panel-${key}`, 'aria-selected': 'false', tabindex: '-1',
        onclick: () => { location.hash = `#/jobs/${id}/${key}`; },
        onkeydown: (e) => {
          const i = tabs.findIndex((t) => t[0] === key);
          const j = e.key === 'ArrowRight' ? i + 1 : e.key === 'ArrowLeft' ? i - 1 : e.key === 'Home' ? 0 : e.key === 'End' ? tabs.length - 1 : null;
          if (j === null) return;
          e.preventDefault();
          const k = tabs[(j + tabs.length) % tabs.length][0];
          location.hash = `#/jobs/${id}/${k}`;
          document.getElementById(`tab-${k}`).focus();
        },
      }, label);
      tablist.append(b);
      return b;
    });
  }

  function renderActions() {
    clear(actions);
    if (!job) return;
    if (!FINISHED.has(job.state)) {
      actions.append(h('button', { class: 'danger', id: 'cancel-job', onclick: cancel }, 'Cancel job'));
    } else {
      actions.append(h('button', { class: 'secondary', id: 'delete-job', onclick: remove }, 'Delete job'));
    }
    actions.append(h('a', { class: 'button secondary', id: 'clone-job', href: `#/submit?from=${encodeURIComponent(id)}` }, 'Clone into the form'));
    if (job.parent_id) actions.append(h('a', { id: 'parent-link', href: `#/jobs/${job.parent_id}/plots` }, 'Its study'));
  }

  async function cancel() {
    message.textContent = 'Cancelling\u2026';
    try {
      job = await jobsApi.cancel(id);
      message.textContent = 'Cancel requested.';
      update();
      load();
    } catch (e) {
      clear(message).append(errorBox(e, 'Cancel failed'));
    }
  }

  async function remove() {
    if (!confirm(`Delete job ${id}? Its result and exports go too.`)) return;
    try {
      await jobsApi.remove(id);
      location.hash = '#/jobs';
    } catch (e) {
      clear(message).append(errorBox(e, 'Delete failed'));
    }
  }

  function update() {
    clear(badge).append(stateBadge(job.state));
    if (!progress.firstChild) progress.append(progressCell(job, 'job-progress-bar'));
    updateProgress(progress, job);
    if (shownState !== job.state) { shownState = job.state; renderActions(); }  // keeps focus while it runs
    const running = panels.querySelector('#stages-table tr[data-status="running"] .stage-progress');
    if (running) running.textContent = runningText(job);
  }

  // A failed poll: the last state stays, the message says why and that it retries.
  let troubled = false;
  function pollFailed(e) {
    failures++;
    const wait = Math.min(MAX_RETRY_MS, poll * 2 ** Math.min(failures, 8));
    troubled = true;
    clear(message).append(h('p', { class: 'field-error', role: 'alert' },
      `Could not load the job: ${e.message}. Retrying in ${seconds(wait / 1000)}\u2026`));
    timer = setTimeout(load, wait);
  }

  // One poll. A newer load() (e.g. after a cancel) supersedes one in flight,
  // so there is one chain of polls.
  let generation = 0;
  async function load() {
    clearTimeout(timer);
    const mine = ++generation;
    const current = () => !stopped && mine === generation;
    let fresh;
    try {
      fresh = await jobsApi.get(id);
    } catch (e) {
      if (!current()) return;
      if (e.httpStatus === 404) {  // deleted (or never was): nothing more to poll
        clear(message);
        clear(panels).append(errorBox(e, 'No such job'));
        return;
      }
      pollFailed(e);
      return;
    }
    if (!current()) return;
    failures = 0;
    if (troubled) { troubled = false; clear(message); }
    job = fresh;
    if (!tabButtons.length) renderTabs();
    update();
    if (job.state === 'SUCCEEDED' && !result) {
      try {
        result = await jobsApi.result(id);
      } catch (e) {
        if (current()) pollFailed(e);
        return;
      }
      if (!current()) return;
      // The placeholders of the result tabs give way to the result.
      for (const [k, m] of mounted) {
        if (k === 'summary') continue;
        if (m.cleanup) m.cleanup();
        m.el.remove();
        mounted.delete(k);
      }
    }
    const p = job.progress || {};
    const sig = `${job.state}/${(job.stages || []).map((x) => x.stage).join(',')}/${p.stage || ''}/${result ? 1 : 0}`;
    if (sig !== summarySig && mounted.has('summary')) refreshSummary();
    summarySig = sig;
    showTab(tab);
    if (!FINISHED.has(job.state) && !stopped) timer = setTimeout(load, poll);
  }

  function mount(key) {
    const panel = h('div', { role: 'tabpanel', id: `panel-${key}`, 'aria-labelledby': `tab-${key}`, tabindex: '0' });
    const m = { el: panel, cleanup: null };
    fillTab(key, panel).then((c) => { m.cleanup = c || null; }).catch((e) => {
      console.error(e);
      clear(panel).append(errorBox(e, 'This view failed'));
    });
    return m;
  }

  // Rebuilds the summary in place (one summary, the current one).
  function refreshSummary() {
    const old = mounted.get('summary');
    if (old.cleanup) old.cleanup();
    const m = mount('summary');
    m.el.hidden = old.el.hidden;
    old.el.replaceWith(m.el);
    mounted.set('summary', m);
  }

  function showTab(key) {
    if (!job) { tab = key; return; }
    const wanted = tabs.some((t) => t[0] === key) ? key : 'summary';
    if (wanted !== key && location.hash.startsWith(`#/jobs/${id}/`)) history.replaceState(null, '', `#/jobs/${id}/${wanted}`);
    tab = wanted;
    tabButtons.forEach((b, i) => {
      const on = tabs[i][0] === tab;
      b.setAttribute('aria-selected', String(on));
      b.tabIndex = on ? 0 : -1;
    });
    for (const [k, m] of mounted) m.el.hidden = k !== tab;
    if (!mounted.has(tab)) {
      const m = mount(tab);
      mounted.set(tab, m);
      panels.append(m.el);
    }
  }

  // The tab's state in the page URL (#/jobs/ID/gait?frame=12&view=top):
  // read when a viewer opens, written (without a history entry) as it changes.
  function viewQuery() { return new URLSearchParams(location.hash.split('?')[1] || ''); }
  function writeQuery(key, params) {
    if (tab !== key) return;
    const hash = `#/jobs/${id}/${key}?${new URLSearchParams(params)}`;
    if (location.hash !== hash) history.replaceState(null, '', hash);
  }

  async function fillTab(key, panel) {
    if (key === 'summary') return summary(panel);
    if (!job || job.state !== 'SUCCEEDED' || !result) {
      panel.append(h('p', { class: 'muted' }, job && FINISHED.has(job.state)
        ? `This job ${job.state.toLowerCase()}: it has no result to show.`
        : 'The result appears here when the job has succeeded.'));
      return null;
    }
    if (key === 'gait') {
      panel.append(h('p', { class: 'muted', id: 'gait-loading' }, 'Loading the animation\u2026'));
      const [{ GaitViewer }, text] = await Promise.all([import('./gait_viewer.js'), fetch(jobsApi.exportUrl(id, 'animation.json')).then(async (r) => {
        if (!r.ok) throw new ApiError(r.status, await r.json().catch(() => null), 'no animation.json export');
        return r.text();
      })]);
      clear(panel);
      const q = viewQuery();
      const viewer = new GaitViewer(panel, JSON.parse(text), {
        strideCm: ((result.gait || {}).trackway || {}).stride_cm, frame: q.get('frame'), view: q.get('view') || 'side',
        onState: (st) => writeQuery('gait', { frame: String(st.frame), view: st.view }),
      });
      return () => viewer.dispose();
    }
    if (key === 'space') {
      const { SpaceViewer } = await import('./space_viewer.js');
      const q = viewQuery();
      const viewer = new SpaceViewer(panel, id, {
        view: q.get('view') || 'side', onState: (st) => writeQuery('space', { view: st.view }),
        foreSvgUrl: (result.exports || []).includes('space_fore.svg') ? jobsApi.exportUrl(id, 'space_fore.svg') : '',
      });
      return () => viewer.dispose();
    }
    if (key === 'plots') {
      const { renderPlots } = await import('./plots.js');
      return renderPlots(panel, result, job);
    }
    if (key === 'downloads') return downloads(panel);
    return null;
  }

  function summary(panel) {
    if (!job) return null;
    const spec = job.spec || {};
    panel.append(h('div', { class: 'card' },
      h('dl', { class: 'kv' },
        h('dt', {}, 'Model'), h('dd', {}, job.model || spec.model || ''),
        h('dt', {}, 'Kind'), h('dd', {}, jobKind(spec)),
        h('dt', {}, 'Priority'), h('dd', {}, String(job.priority || 0)),
        job.request_id ? [h('dt', {}, 'Request id'), h('dd', {}, job.request_id)] : null,
        h('dt', {}, 'Created'), h('dd', {}, time(job.create_time_ms)),
        h('dt', {}, 'Started'), h('dd', {}, time(job.start_time_ms) || '\u2014'),
        h('dt', {}, 'Ended'), h('dd', {}, time(job.end_time_ms) || '\u2014'))));
    if (job.error && (job.error.message || job.error.code)) {
      panel.append(h('h2', {}, 'Error'), h('div', { id: 'job-error' }, errorBox({
        status: job.error.code, message: job.error.message, violations: job.error.field_violations || [],
      }, 'The job failed')));
    }
    panel.append(h('h2', {}, 'Stages'), stagesTable());
    if (result && result.gait) {
      const g = result.gait, fore = (result.quad || {}).fore_gait;
      panel.append(h('h2', {}, 'Gait'), h('div', { class: 'card', id: 'gait-summary' }, h('dl', { class: 'kv' },
        h('dt', {}, fore ? 'Combined fitness' : 'Fitness'), h('dd', {}, num(g.fitness, 5),
          fore ? h('span', { class: 'muted' }, ` = 1 / (1 + ${num((g.error_terms || {}).total || 0)} hind + ${num((fore.error_terms || {}).total || 0)} fore error)`) : null),
        fore ? [h('dt', {}, 'Fore gait fitness'), h('dd', {}, num(fore.fitness, 5))] : null,
        h('dt', {}, 'Candidate bits'), h('dd', {}, String(g.candidate_bits || '')),
        h('dt', {}, 'Best at iteration'), h('dd', {}, String(g.best_iteration || 0)),
        optimumRows(g),
        h('dt', {}, 'Max stance slip'), h('dd', {}, `${num(g.max_stance_slip_cm)} cm`),
        h('dt', {}, 'Mid-swing IK shortfall'), h('dd', {}, `${num(g.mid_swing_ik_error_cm)} cm`))));
    }
    panel.append(h('h2', {}, 'Spec'), h('pre', { id: 'job-spec' }, JSON.stringify(spec, null, 2)));
    if (result && result.provenance) panel.append(provenanceSection(result.provenance));
    return null;
  }

  // How the result was made (server/run/provenance.h), collapsed by default.
  function provenanceSection(p) {
    const b = p.build || {}, m = p.model || {};
    const methodsOut = h('div', { id: 'methods', 'aria-live': 'polite' });
    const rows = [
      ['Ran', `${p.started_at || ''} \u2192 ${p.ended_at || ''}`],
      ['Executor', `${p.executor || ''}${p.executor_job_id ? ` (Slurm job ${p.executor_job_id})` : ''} on ${p.host || '?'}, ${p.threads || 0} threads`],
      ['Software', `GAGA ${b.project_version || ''}${b.git_commit ? ` git ${b.git_commit.slice(0, 12)}` : ''}${b.git_dirty ? ' (modified)' : ''}, ${b.compiler || ''} ${b.fp_flags || ''}`],
      ['Engine', p.engine_version || ''],
      ['Model', `${m.name || ''} (${m.source || ''}) sha256 ${m.sha256 || ''}`],
      ['Model operations', (m.operations || []).join('; ') || 'none'],
      ['Seeds', (p.seeds || []).join(', ')],
      ['Resolved spec sha256', p.resolved_spec_sha256 || ''],
    ];
    const rep = p.reproduction;
    const verdict = !rep ? null : h('p', { id: 'reproduction', class: rep.identical ? 'cached' : 'error-box' },
      rep.error ? `Not compared with job ${rep.original_job_id}: ${rep.error}`
        : rep.identical ? `Bit-identical to job ${rep.original_job_id} (after clearing ${(rep.cleared || []).length} run-varying fields).`
          : `Differs from job ${rep.original_job_id} first at ${rep.first_difference}: ${rep.original_value} \u2192 ${rep.new_value}`,
      (rep.provenance_differences || []).map((d) => [h('br'), `Made differently: ${d}`]));
    let spec = p.resolved_spec_json || '';
    try { spec = JSON.stringify(JSON.parse(spec), null, 2); } catch { /* keep the text */ }
    return h('details', { id: 'provenance', class: 'card' },
      h('summary', {}, h('strong', {}, 'Provenance')),
      verdict,
      h('dl', { class: 'kv' }, rows.map(([k, v]) => [h('dt', {}, k), h('dd', {}, v)])),
      h('div', { class: 'table-wrap' }, h('table', { id: 'provenance-stages' },
        h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Stage'), h('th', { scope: 'col' }, 'Cache key'),
          h('th', { scope: 'col' }, 'This run'))),
        h('tbody', {}, (p.stages || []).map((st) => h('tr', {}, h('td', {}, st.stage),
          h('td', {}, h('code', {}, st.cache_key)), h('td', {}, st.reused ? 'reused' : 'computed')))))),
      h('h3', {}, 'Resolved spec'), h('pre', { id: 'resolved-spec' }, spec),
      h('div', { class: 'buttons' },
        h('button', { id: 'show-methods', class: 'secondary', onclick: () => showMethods(methodsOut) }, 'Methods paragraph'),
        h('button', { id: 'reproduce-job', class: 'secondary', onclick: () => reproduce(false) }, 'Reproduce')),
      methodsOut);
  }

  async function showMethods(out) {
    clear(out).append(h('p', { class: 'muted' }, 'Writing the methods paragraph\u2026'));
    try {
      const m = await get(`/v1/jobs/${encodeURIComponent(id)}/methods`);
      const text = `${m.text}\n\n${m.bibtex}`;
      const copied = h('span', { class: 'muted', id: 'methods-copied' });
      clear(out).append(h('pre', { id: 'methods-text' }, m.text), h('pre', { id: 'methods-bibtex' }, m.bibtex),
        h('button', {
          id: 'copy-methods',
          onclick: async () => {
            try {
              await navigator.clipboard.writeText(text);
              copied.textContent = ' Copied.';
            } catch {
              copied.textContent = ' Copy failed: select the text above.';
            }
          },
        }, 'Copy'), copied);
    } catch (e) {
      clear(out).append(errorBox(e, 'No methods paragraph'));
    }
  }

  // A refusal (another engine version, a changed model) offers to go ahead.
  async function reproduce(force = false) {
    message.textContent = 'Submitting the reproduction\u2026';
    try {
      const again = await send('POST', `/v1/jobs/${encodeURIComponent(id)}:reproduce${force === true ? '?force=true' : ''}`);
      location.hash = `#/jobs/${again.id}`;
    } catch (e) {
      clear(message).append(errorBox(e, 'Reproduce refused'));
      if (e.httpStatus === 409 && force !== true) {
        message.append(h('button', { id: 'reproduce-force', class: 'danger', onclick: () => reproduce(true) }, 'Reproduce anyway'));
      }
    }
  }


  // The stages as far as the job got: the finished ones with their times and
  // cache hits, then (while it runs) the current one with the job's progress.
  function stagesTable() {
    const stages = (result && result.stages) || job.stages || [];
    const p = job.progress || {};
    const current = !FINISHED.has(job.state) && p.stage && !stages.some((x) => x.stage === p.stage) ? p.stage : '';
    if (!stages.length && !current) {
      return h('p', { class: 'muted' }, job.state === 'PENDING' ? 'The job is queued: no stage has started yet.' : 'No stage timings.');
    }
    const total = stages.reduce((a, x) => a + Number(x.seconds || 0), 0);
    const rows = stages.map((x) => h('tr', { dataset: { stage: x.stage, status: 'done' } },
      h('td', {}, x.stage), h('td', { class: 'num' }, seconds(x.seconds)),
      // Until the job succeeds the server reports each stage's time, not whether the stage cache served it.
      h('td', {}, x.cached ? h('span', { class: 'cached', 'aria-label': 'cache hit' }, '\u2713 cache hit')
        : h('span', { class: 'muted' }, job.state === 'SUCCEEDED' ? 'computed' : 'reported when the job succeeds'))));
    if (current) {
      rows.push(h('tr', { dataset: { stage: current, status: 'running' } },
        h('td', {}, current), h('td', { class: 'num stage-progress' }, runningText(job)), h('td', { class: 'muted' }, '\u2014')));
    }
    return h('div', { class: 'table-wrap' }, h('table', { id: 'stages-table' },
      h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Stage'), h('th', { scope: 'col', class: 'num' }, 'Time'),
        h('th', { scope: 'col' }, 'Stage cache'))),
      h('tbody', {}, rows),
      h('tfoot', {}, h('tr', {}, h('th', { scope: 'row' }, current ? 'so far' : 'total'), h('td', { class: 'num' }, seconds(total)), h('td')))),
    current && !stages.length ? h('p', { class: 'muted' }, 'The times of the finished stages show when the server reports them.') : null);
  }

  function downloads(panel) {
    const names = [...(result.exports || [])];
    const label = (n) => ({
      csv: 'CSV', bvh: 'BVH (Blender)', svg: 'SVG picture', json: 'JSON',
    })[n.split('.').pop()] || 'file';
    panel.append(h('h2', {}, 'Downloads'), h('ul', { id: 'downloads' },
      h('li', {}, h('a', { href: `/v1/jobs/${id}/result`, download: `${id}-result.json` }, 'result.json'), ' \u2014 the job result (JSON)'),
      names.map((n) => h('li', {}, h('a', { href: jobsApi.exportUrl(id, n), download: `${id}-${n}` }, n), ` \u2014 ${label(n)}`))));
    return null;
  }

  load();
  return {
    el,
    title: `Job ${id}`,
    onHash: (hash) => showTab(hash.split('?')[0].split('/')[3] || 'summary'),
    cleanup: () => {
      stopped = true;
      clearTimeout(timer);
      for (const m of mounted.values()) if (m.cleanup) m.cleanup();
    },
  };
}
