"""One direction of dependency between the packages (README, "Layout and direction of dependency").

``formats`` (MCAP I/O) and ``model`` (the physics shared by everything) depend on no
package of ours; the simulator, the estimator, the calibration and the report sit on
them, the calibration and the report also on the estimator; only the CLI sees them all.
Imports are read from the source (``ast``), so one made inside a function counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = {
    "formats": set(),
    "model": set(),
    "sim": {"formats", "model"},
    "estimator": {"formats", "model"},
    "calibrate": {"formats", "model", "estimator"},
    "report": {"formats", "model", "estimator"},
    "shearer_cli": {"formats", "model", "sim", "estimator", "calibrate", "report"},
}


def _imports(package: str) -> dict[str, set[str]]:
    """Our packages each module of ``package`` imports (absolute imports only)."""
    out: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom)
                     and node.level == 0 and node.module else [])
            found |= {n.split(".")[0] for n in names} & set(ALLOWED)
        out[str(path.relative_to(ROOT))] = found - {package}
    return out


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_package_imports_only_what_sits_below_it(package: str) -> None:
    modules = _imports(package)
    assert modules, f"no modules found in {package}"
    bad = {m: sorted(deps - ALLOWED[package]) for m, deps in modules.items()
           if deps - ALLOWED[package]}
    assert not bad, f"{package} reaches outside {sorted(ALLOWED[package])}: {bad}"
