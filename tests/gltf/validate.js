// Validates glTF files with the Khronos glTF-Validator; prints one JSON report per line.
// usage: node validate.js FILE...   (a .glb or .gltf; external resources are read beside it)
"use strict";
const fs = require("fs");
const path = require("path");
const validator = require("gltf-validator");

async function validate(file) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  const dir = path.dirname(file);
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 50,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.join(dir, decodeURIComponent(uri)), (err, data) =>
          err ? reject(err.toString()) : resolve(new Uint8Array(data)));
      }),
  });
  const issues = report.issues;
  return {
    file,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    messages: issues.messages.filter((m) => m.severity <= 1)
      .map((m) => `${m.severity === 0 ? "error" : "warning"} ${m.code} at ${m.pointer || "-"}: ${m.message}`),
  };
}

(async () => {
  for (const file of process.argv.slice(2)) {
    let line;
    try {
      line = await validate(file);
    } catch (err) {
      line = { file, errors: 1, warnings: 0, messages: [`error VALIDATOR_FAILED: ${err}`] };
    }
    process.stdout.write(JSON.stringify(line) + "\n");
  }
})();
