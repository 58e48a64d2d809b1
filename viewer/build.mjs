// Bundles src/ into OUT (default ../build/viewer): OUT/index.html and OUT/assets/main-<hash>.js
// (and .css), content-hashed so that tetrapacsd may serve them as immutable. Run by make.
import * as esbuild from 'esbuild';
import { mkdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { basename, resolve } from 'node:path';

const out = resolve(process.argv[2] || '../build/viewer');
rmSync(`${out}/assets`, { recursive: true, force: true });
mkdirSync(`${out}/assets`, { recursive: true });
const r = await esbuild.build({
  entryPoints: ['src/main.js'],
  bundle: true,
  minify: true,
  sourcemap: false,
  format: 'esm',
  target: 'es2020',
  outdir: `${out}/assets`,
  entryNames: '[name]-[hash]',
  metafile: true,
  logLevel: 'warning',
});
const files = Object.keys(r.metafile.outputs).map((p) => basename(p));
const js = files.find((f) => f.endsWith('.js'));
const css = files.find((f) => f.endsWith('.css'));
let html = readFileSync('src/index.html', 'utf8');
html = html.replace('%JS%', `/assets/${js}`).replace('%CSS%', css ? `<link rel="stylesheet" href="/assets/${css}">` : '');
writeFileSync(`${out}/index.html.tmp`, html);
// index.html last and by rename: make's target, and never seen half written
import { renameSync } from 'node:fs';
renameSync(`${out}/index.html.tmp`, `${out}/index.html`);
console.log(`viewer: ${out}/index.html, assets ${files.join(' ')}`);
