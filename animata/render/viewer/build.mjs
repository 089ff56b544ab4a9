// Bundle the viewer into one IIFE script: dist/viewer.js (inlined into each viewer.html by html.py).
import { build } from 'esbuild';

await build({
  entryPoints: ['src/main.js'],
  bundle: true,
  format: 'iife',
  minify: true,
  target: ['es2020'],
  outfile: 'dist/viewer.js',
  legalComments: 'eof',
  logLevel: 'info',
});
