"""Reports read runs; they never import training code, torch or Ray. Of wam.policies they read
only the registry's declarations (labels, roles, order: pydantic configs, no model code)."""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import wam.report

FORBIDDEN = ("torch", "ray", "wam.train", "wam.sweep", "wam.policies", "wam.nn", "wam.sim", "wam.data")
DECLARATIONS = ("wam.policies.registry", "wam.policies.family")  # what the report may import of wam.policies
REPORT = Path(wam.report.__file__).parent


def test_report_sources_import_no_training_code():
    for path in REPORT.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else ([node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            )
            for name in names:
                if name in DECLARATIONS:
                    continue
                assert not any(name == f or name.startswith(f + ".") for f in FORBIDDEN), (path, name)


# Loaded with the registry: wam.policies, its registry and family modules, each family's package
# and config module; never a model module (wam.policies.base, <family>.model, <family>.base).
FORBIDDEN_LOADED = (
    "m.split('.')[0] in ('torch', 'ray') or "
    "m.startswith(('wam.train', 'wam.sweep', 'wam.nn', 'wam.sim')) or "
    "(m.startswith('wam.policies.') and m.split('.')[-1] in ('base', 'model'))"
)


@functools.cache
def _loaded() -> tuple[list[str], list[str]]:
    """(forbidden modules loaded by `import wam`, those added by importing the report modules)."""
    code = (
        f"import sys; is_bad = lambda m: {FORBIDDEN_LOADED}; import wam; before = set(sys.modules); "
        "import wam.report.commands, wam.report.build, wam.report.index, wam.report.collect; "
        "from wam.report.commands import run_report; "
        "print(sorted(filter(is_bad, before))); print(sorted(filter(is_bad, set(sys.modules) - before)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    package, report = out.stdout.strip().splitlines()[-2:]
    return ast.literal_eval(package), ast.literal_eval(report)


def test_report_modules_load_no_training_code_beyond_the_package():
    """Whatever `import wam` itself pulls in, the report modules add no torch/Ray/training code."""
    assert _loaded()[1] == []


def test_report_command_imports_no_torch_at_all():
    assert _loaded()[0] == []


def test_report_package_alone_loads_no_torch_ray_or_training_code():
    """With `wam/__init__.py` not executed (a bare namespace), the report modules stay torch-free."""
    code = (
        f"import sys, types; is_bad = lambda m: {FORBIDDEN_LOADED}; "
        f"pkg = types.ModuleType('wam'); pkg.__path__ = [{str(REPORT.parent)!r}]; sys.modules['wam'] = pkg; "
        "import wam.report.commands, wam.report.build, wam.report.index, wam.report.collect; "
        "print(sorted(filter(is_bad, sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert ast.literal_eval(out.stdout.strip().splitlines()[-1]) == []
