// Validate one glTF/GLB file with the Khronos glTF validator; print its JSON report.
// Usage: node tests/gltf_validate.js FILE [MODULES_DIR]
// MODULES_DIR defaults to .cache/npm/node_modules (npm install --prefix .cache/npm ...).
const fs = require("fs");
const path = require("path");

const file = process.argv[2];
const modules = process.argv[3] || path.join(__dirname, "..", ".cache", "npm", "node_modules");
const validator = require(path.join(modules, "gltf-validator"));
const full = path.resolve(file);

validator
  .validateBytes(new Uint8Array(fs.readFileSync(full)), {
    uri: path.basename(full),
    maxIssues: 100,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        const p = path.resolve(path.dirname(full), decodeURIComponent(uri));
        fs.readFile(p, (err, data) => (err ? reject(err.toString()) : resolve(new Uint8Array(data))));
      }),
  })
  .then((report) => {
    process.stdout.write(JSON.stringify(report, null, 1) + "\n");
    process.exit(report.issues.numErrors > 0 ? 1 : 0);
  })
  .catch((err) => {
    process.stderr.write(String(err) + "\n");
    process.exit(2);
  });
