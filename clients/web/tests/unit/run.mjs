// npm test: the unit tests of the web client's pure modules (tests/unit/*.test.ts). Node 18 and
// 20 cannot run TypeScript, so tsc (tsconfig.test.json) compiles the tests and the src modules
// they import to CommonJS in build-test/, and Node's own test runner runs them.
import { spawnSync } from 'node:child_process';
import { readdirSync, rmSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const web = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const out = join(web, 'build-test');

function run(args) {
  const r = spawnSync(process.execPath, args, { cwd: web, stdio: 'inherit' });
  if (r.error) throw r.error;
  if (r.status !== 0) process.exit(r.status ?? 1);
}

rmSync(out, { recursive: true, force: true });
run([join(web, 'node_modules', 'typescript', 'bin', 'tsc'), '-p', 'tsconfig.test.json']);
// package.json says "type": "module"; the compiled files are CommonJS.
writeFileSync(join(out, 'package.json'), '{ "type": "commonjs" }\n');
const dir = join(out, 'tests', 'unit');
const files = readdirSync(dir).filter((f) => f.endsWith('.test.js')).sort();
if (!files.length) {
  console.error(`no *.test.js in ${dir}`);
  process.exit(1);
}
// The spec reporter where there is one (Node 18.15 and newer; TAP before that).
const reporter = process.allowedNodeEnvironmentFlags.has('--test-reporter') ? ['--test-reporter=spec'] : [];
run(['--test', ...reporter, ...files.map((f) => join(dir, f))]);
