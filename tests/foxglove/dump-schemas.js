// Writes Foxglove's published JSON Schemas (the `@foxglove/schemas/jsonschema` exports of the
// pinned npm package in ./node_modules) as one file per schema, named by its title:
// OUT/foxglove.SceneUpdate.json, OUT/foxglove.Log.json, ... and OUT/VERSION (the package's
// version). Run by scripts/setup.sh; tests/check_mcap.py --foxglove-schemas OUT reads them.
//
//     node tests/foxglove/dump-schemas.js OUT
"use strict";
const fs = require("fs");
const path = require("path");

const out = process.argv[2];
if (!out) {
  console.error("usage: node dump-schemas.js OUT");
  process.exit(2);
}
const version = require("@foxglove/schemas/package.json").version;
const schemas = require("@foxglove/schemas/jsonschema");
// Written into a fresh folder first and renamed into place, so that an interrupted run never
// leaves a partial set that looks complete.
const tmp = `${out}.tmp`;
fs.rmSync(tmp, { recursive: true, force: true });
fs.mkdirSync(tmp, { recursive: true });
const written = new Set();
for (const schema of Object.values(schemas)) {
  const title = schema && schema.title;
  if (typeof title !== "string" || !title.startsWith("foxglove.")) {
    throw new Error(`an export without a foxglove.* title: ${JSON.stringify(schema).slice(0, 80)}`);
  }
  // `Time` and `Timestamp` are the same schema under two export names.
  if (written.has(title)) continue;
  fs.writeFileSync(path.join(tmp, `${title}.json`), JSON.stringify(schema, null, 2) + "\n");
  written.add(title);
}
fs.writeFileSync(path.join(tmp, "VERSION"), `${version}\n`);
fs.rmSync(out, { recursive: true, force: true });
fs.renameSync(tmp, out);
console.log(`foxglove schemas: ${written.size} JSON Schemas of @foxglove/schemas ${version} in ${out}`);
