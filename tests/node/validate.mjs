// The Khronos glTF-Validator on files: node validate.mjs A.glb [B.gltf ...]
// Prints one JSON object: {path: the validator's report (issues counts and messages)}.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const out = {};
for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 100,
    externalResourceFunction: (uri) =>
      readFile(path.join(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
  });
  out[file] = report;
}
process.stdout.write(JSON.stringify(out));
