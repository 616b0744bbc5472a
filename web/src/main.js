// The dashboard shell: hash routes, the token prompt, the health indicator.
//   #/jobs                    the job list (filters, pagination, live progress)
//   #/jobs/ID[/TAB]           a job: summary | gait | space | plots | downloads
//   #/submit                  the submit form (biped, quad, study)
//   #/models[/NAME]           models: browse, validate and upload
//   #/study                   a study table from a file (M with SD plots, CSV)
import { get, onTokenRequired } from './api.js';
import { clear, h } from './dom.js';

const routes = [
  [/^#\/jobs\/([^/]+)(?:\/(\w+))?$/, async (m) => (await import('./job_detail.js')).renderJob(m[1], m[2] || 'summary')],
  [/^#\/submit$/, async () => (await import('./submit.js')).renderSubmit()],
  [/^#\/models(?:\/([^/]+))?$/, async (m) => (await import('./models.js')).renderModels(m[1] && decodeURIComponent(m[1]))],
  [/^#\/study$/, async () => (await import('./study_page.js')).renderStudyPage()],
  [/^#\/jobs$|^#?\/?$/, async () => (await import('./jobs.js')).renderJobs()],
];

let current = null;  // {path, view}: the mounted view
let seq = 0;         // the latest route() call; older ones drop their view

async function route() {
  const mine = ++seq;
  const hash = location.hash || '#/jobs';
  const main = document.getElementById('main');
  const section = hash.split('/')[1] || 'jobs';
  for (const a of document.querySelectorAll('nav a')) {
    if (a.dataset.nav === section) a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  }
  // A tab change inside the same job keeps the mounted view.
  const path = hash.replace(/^(#\/jobs\/[^/]+)\/\w+$/, '$1');
  if (current && current.path === path && current.view.onHash) { current.view.onHash(hash); return; }
  if (current && current.view.cleanup) {
    try { current.view.cleanup(); } catch (e) { console.error(e); }
  }
  current = null;
  clear(main);
  for (const [re, load] of routes) {
    const m = hash.match(re);
    if (!m) continue;
    try {
      const view = await load(m);
      if (mine !== seq) { if (view.cleanup) view.cleanup(); return; }  // another route() has taken over
      main.append(view.el);
      current = { path, view };
      if (view.title) document.title = `${view.title} - GAGA`;
    } catch (e) {
      console.error(e);
      main.append(h('div', { class: 'error-box', role: 'alert' }, `This view failed to load: ${e.message}`));
    }
    return;
  }
  main.append(h('h1', {}, 'Not found'), h('p', {}, h('a', { href: '#/jobs' }, 'Back to the jobs')));
}

// The token prompt (a modal dialog with a labelled password field).
function askToken(retry) {
  const dialog = document.getElementById('token-dialog');
  const input = document.getElementById('token-input');
  const error = document.getElementById('token-error');
  error.textContent = retry ? 'The server refused that token.' : '';
  input.value = '';
  return new Promise((resolve) => {
    const done = (value) => {
      dialog.removeEventListener('close', onClose);
      document.getElementById('token-cancel').onclick = null;
      if (dialog.open) dialog.close();
      resolve(value);
    };
    const onClose = () => done(dialog.returnValue === 'ok' && input.value ? input.value : null);
    dialog.addEventListener('close', onClose);
    document.getElementById('token-cancel').onclick = () => { dialog.returnValue = 'cancel'; done(null); };
    dialog.returnValue = '';
    dialog.showModal();
    input.focus();
  });
}
onTokenRequired(askToken);

async function health() {
  const el = document.getElementById('health');
  try {
    const r = await fetch('/healthz');
    const b = await r.json();
    el.textContent = `server ${b.status === 'SERVING' ? 'serving' : (b.status || 'unknown').toLowerCase()}`;
  } catch {
    el.textContent = 'server unreachable';
  }
}

window.addEventListener('hashchange', route);
route();
health();
setInterval(health, 15000);
export { get };
