// The submit form's field paths (web/src/params.js) against the job spec
// messages of proto/gaga/v1/job.proto: every path must name a field of
// JobSpec, with a matching type, and the range and default shown to the user
// must be the ones the proto documents. Every scalar field of a message the
// form offers as a section must be on the form, so a new proto field cannot
// be forgotten either. No browser, no server: node only.
//
//   node tests/web/params_test.mjs [--proto proto/gaga/v1/job.proto] [--web-dir web]
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { describe, it } from 'node:test';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const arg = (name, fallback) => {
  const i = process.argv.indexOf(`--${name}`);
  return i > 0 ? process.argv[i + 1] : fallback;
};
const protoPath = path.resolve(arg('proto', path.join(here, '../../proto/gaga/v1/job.proto')));
const webDir = path.resolve(arg('web-dir', path.join(here, '../../web')));
const { BIPED_SECTIONS, QUAD_SECTION, SWEEP_FIELDS } = await import(pathToFileURL(path.join(webDir, 'src/params.js')));

// message name -> Map(field name -> {type, label, comment}) from the .proto
// text: top-level messages with one field per line, as job.proto is written.
export function parseProto(text) {
  const messages = new Map();
  let current = null, depth = 0, comment = [];
  for (const raw of text.split('\n')) {
    const line = raw.trim();
    const m = line.match(/^message (\w+) \{/);
    if (m && depth === 0) { current = new Map(); messages.set(m[1], current); depth = 1; comment = []; continue; }
    if (!current) continue;
    if (line.startsWith('//')) { comment.push(line.replace(/^\/\/\s?/, '')); continue; }
    const f = line.match(/^(optional |repeated )?(map<[^>]+>|[\w.]+)\s+(\w+)\s*=\s*\d+\s*;\s*(?:\/\/\s?(.*))?$/);
    if (f) {
      current.set(f[3], { label: (f[1] || '').trim(), type: f[2], comment: [...comment, f[4] || ''].join(' ') });
      comment = [];
      continue;
    }
    if (line === '') comment = [];
    depth += (line.match(/\{/g) || []).length - (line.match(/\}/g) || []).length;
    if (depth === 0) current = null;
  }
  return messages;
}

const proto = parseProto(fs.readFileSync(protoPath, 'utf8'));
const SCALARS = new Set(['double', 'float', 'int32', 'int64', 'uint32', 'uint64', 'sint32', 'sint64', 'bool', 'string']);
const FORM_TYPES = {
  number: ['double', 'float'], int: ['int32', 'int64', 'uint32', 'uint64'], select: ['string'], bool: ['bool'],
};

// The field a dotted path of the job spec JSON names, or an error text.
function resolve(pathText) {
  let message = 'JobSpec', field = null;
  for (const key of pathText.split('.')) {
    if (field) {
      if (!proto.has(field.type)) return `${pathText}: ${key} under the scalar ${field.type}`;
      message = field.type;
    }
    field = proto.get(message).get(key);
    if (!field) return `${pathText}: ${message} has no field ${key}`;
  }
  return field;
}

// [path, form field] for every parameter of the form.
function formFields() {
  const out = [];
  for (const s of [...BIPED_SECTIONS, QUAD_SECTION]) for (const f of s.fields) out.push([`${s.key}.${f.name}`, f]);
  return out;
}

describe('submit form parameters against job.proto', () => {
  it('parses the job spec messages', () => {
    for (const m of ['JobSpec', 'ExploreParams', 'OrganizeParams', 'GaParams', 'FitnessWeights', 'AnimateParams', 'QuadParams']) {
      assert.ok(proto.has(m) && proto.get(m).size > 0, `no message ${m} in ${protoPath}`);
    }
    assert.equal(proto.get('QuadParams').get('hind').type, 'OrganizeParams');
  });

  it('names only job spec fields, with the form type matching the proto type', () => {
    const wrong = [];
    for (const [p, f] of formFields()) {
      const field = resolve(p);
      if (typeof field === 'string') { wrong.push(field); continue; }
      if (!(FORM_TYPES[f.type] || []).includes(field.type) || field.label === 'repeated') {
        wrong.push(`${p}: the form says ${f.type}, the proto ${field.label} ${field.type}`);
      }
    }
    assert.deepEqual(wrong, []);
  });

  it('shows the range and the numeric default the proto documents', () => {
    const wrong = [];
    for (const [p, f] of formFields()) {
      const field = resolve(p);
      if (typeof field === 'string') continue;  // reported above
      const range = field.comment.match(/Range ([[(][^\])]*[\])])/);
      if (range && f.range !== range[1]) wrong.push(`${p}: range ${f.range}, the proto says ${range[1]}`);
      const def = field.comment.match(/Default (-?\d+(?:\.\d+)?)\b/);
      if (def && f.def !== def[1]) wrong.push(`${p}: default ${f.def}, the proto says ${def[1]}`);
    }
    assert.deepEqual(wrong, []);
  });

  it('offers every scalar field of the messages it has a section for', () => {
    const offered = new Set(formFields().map(([p]) => p));
    const missing = [];
    for (const s of [...BIPED_SECTIONS, QUAD_SECTION]) {
      const field = resolve(s.key);
      assert.equal(typeof field, 'object', `section ${s.key}: ${field}`);
      for (const [name, f] of proto.get(field.type)) {
        if (SCALARS.has(f.type) && f.label !== 'repeated' && !offered.has(`${s.key}.${name}`)) missing.push(`${s.key}.${name}`);
      }
    }
    assert.deepEqual(missing, []);
  });

  it('sweeps only scalar job spec fields', () => {
    const wrong = [];
    for (const p of SWEEP_FIELDS) {
      const field = resolve(p);
      if (typeof field === 'string') wrong.push(field);
      else if (!SCALARS.has(field.type)) wrong.push(`${p}: a ${field.type}, not a scalar`);
    }
    assert.deepEqual(wrong, []);
  });
});
