"""The Khronos glTF-Validator (npm `gltf-validator`, run with node) for the tests: every glTF
vismap writes must pass it with zero errors and zero warnings.

`tests/gltf/` holds the pinned package; `make test` installs it there with npm.  Without node
or the package, `assert_valid_gltf` skips the calling test and the session check says so.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).parent / "gltf"
SCRIPT = HERE / "validate.js"


def validator_missing() -> str | None:
    """Why the validator cannot run here, or None when it can."""
    if shutil.which("node") is None:
        return "node is not installed"
    if not (HERE / "node_modules" / "gltf-validator").is_dir():
        return "the gltf-validator package is not installed (npm install --prefix tests/gltf)"
    return None


def validate(paths) -> list[dict]:
    """One report per file: {"file", "errors", "warnings", "messages"} (one node process)."""
    paths = [str(p) for p in paths]
    if not paths:
        return []
    done = subprocess.run(["node", str(SCRIPT), *paths], capture_output=True, text=True,
                          timeout=60 + 5 * len(paths))
    if done.returncode != 0:
        raise RuntimeError(f"glTF-Validator failed: {done.stderr.strip()[:500]}")
    return [json.loads(line) for line in done.stdout.splitlines() if line.strip()]


def problems(report: dict) -> str | None:
    """None for a file with no error and no warning, else the validator's messages."""
    if report["errors"] == 0 and report["warnings"] == 0:
        return None
    return (f"{report['file']}: {report['errors']} errors, {report['warnings']} warnings\n  "
            + "\n  ".join(report["messages"]))


def assert_valid_gltf(path) -> None:
    """Fail unless `path` passes the glTF-Validator with zero errors and warnings; skip without it."""
    missing = validator_missing()
    if missing:
        pytest.skip(f"glTF-Validator unavailable: {missing}")
    (report,) = validate([path])
    found = problems(report)
    assert found is None, found
