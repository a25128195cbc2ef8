"""warm_up compiles every numba kernel a capture can reach, whatever tracker is set."""

from __future__ import annotations

import json
import os
import subprocess
import sys

_SCRIPT = r"""
import importlib, json
import numpy as np
from numba.core.registry import CPUDispatcher
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.pipeline.runner import PipelineSettings, warm_up

MODULES = [
    "openmocap_studio.pipeline.tracking._kernels",
    "openmocap_studio.pipeline.detection._numba_kernels",
]
rig = SyntheticRig.around(WalkingScene(), 3, seed=1)
warm_up(rig.calibration, PipelineSettings(tracker="{tracker}"))
out = {{}}
for name in MODULES:
    module = importlib.import_module(name)
    for attr, value in vars(module).items():
        if isinstance(value, CPUDispatcher):
            out[name + "." + attr] = len(value.signatures)
print(json.dumps(out))
"""


def test_every_kernel_compiled_by_warm_up_without_a_cache(tmp_path) -> None:
    """A fresh interpreter and an empty numba cache (a machine that never ran the
    studio): after warm_up with the alpha-beta tracker, every dispatcher of the
    tracking and detection kernels has a compiled signature, the Kalman tracker's
    included (a live switch of tracker compiles nothing either)."""
    tracker = "alpha-beta"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    done = subprocess.run(
        [sys.executable, "-c", _SCRIPT.format(tracker=tracker)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    signatures = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(signatures) >= 20
    assert {k: n for k, n in signatures.items() if n == 0} == {}
    tracking = [k for k in signatures if ".tracking._kernels." in k]
    assert {"gate_and_cost", "_solve_components", "scatter", "kalman_predict", "unpack_hints"} <= {
        k.rsplit(".", 1)[1] for k in tracking
    }
