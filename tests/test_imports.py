"""``xv15gym.model`` imports nothing but jax, numpy and the standard library (house style).

Checked in a fresh interpreter, so that what other tests imported does not hide a dependency.
``import xv15gym`` itself registers the environments with Gymnasium (a core dependency), so
the model's own imports are measured against what the package's import already brought, and
its sources are checked not to import Gymnasium themselves.
"""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ["casadi", "control", "torch", "stable_baselines3", "pygame", "matplotlib", "flax"]

PROBE = """
import importlib, json, pkgutil, sys
import jax, jax.numpy, numpy
import xv15gym
before = {m.split(".")[0] for m in sys.modules}
import xv15gym.model
names = sorted(m.name for m in pkgutil.iter_modules(xv15gym.model.__path__, "xv15gym.model."))
for n in names:
    importlib.import_module(n)
top = sorted({m.split(".")[0] for m in sys.modules})
new = sorted(set(top) - before - set(sys.stdlib_module_names) - {"xv15gym"})
print(json.dumps({"submodules": names, "top": top, "new_third_party": new}))
"""


def test_model_package_imports_no_optional_dependency():
    out = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, check=True, timeout=120
    )
    found = json.loads(out.stdout.strip().splitlines()[-1])
    subs = set(found["submodules"])
    # The probe really imported the model (so an empty result cannot pass).
    for n in ("params", "rotor", "aircraft", "integrate", "tables", "frames", "atmosphere"):
        assert f"xv15gym.model.{n}" in subs
    assert "jax" in found["top"] and "numpy" in found["top"]
    leaked = sorted(set(HEAVY) & set(found["top"]))
    assert not leaked, f"xv15gym.model pulls in {leaked}"
    # Beyond what jax and numpy bring, only the standard library.
    assert found["new_third_party"] == [], found["new_third_party"]


def test_model_sources_import_no_gymnasium():
    from pathlib import Path

    import xv15gym.model

    for f in Path(xv15gym.model.__file__).parent.glob("*.py"):
        text = f.read_text(encoding="utf-8")
        assert "import gymnasium" not in text and "from gymnasium" not in text, f.name
