"""msdpn-models installed alone, as a plugin author or an inference user installs it: what it
imports it declares (deptry checks the names in CI; this checks they install and work)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

#: Run in the new environment: a torchvision-style ResNet-18 checkpoint written as
#: .safetensors, then read into a fresh encoder (no other msdpn package is installed there).
LOAD = """
import importlib.util, sys, torch
from safetensors.torch import save_file
from msdpn_models.blocks.resnet import ResNetEncoder, load_imagenet_weights

assert importlib.util.find_spec("msdpn_data") is None and importlib.util.find_spec("msdpn_bench") is None
state = {k: torch.randn_like(v.float()).to(v.dtype) for k, v in ResNetEncoder("resnet18", 3).state_dict().items()}
save_file(state | {"fc.weight": torch.zeros(1000, 512), "fc.bias": torch.zeros(1000)}, sys.argv[1])
encoder = ResNetEncoder("resnet18", 3)
load_imagenet_weights(encoder, sys.argv[1])
assert all(torch.equal(v, state[k]) for k, v in encoder.state_dict().items())
print("loaded", len(state), "tensors")
"""


@pytest.mark.slow
def test_msdpn_models_alone_loads_a_safetensors_encoder(tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    # msdpn-core is not on a registry: it is installed from its folder with msdpn-models; torch is
    # the lock's (its CPU build on local disk); --no-compile: the test imports a fraction of torch,
    # which Python compiles as it goes, where compiling all of it took 20 s
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-compile", "-c", str(ROOT / "constraints.txt"),
                    str(ROOT / "packages/msdpn-core"), str(ROOT / "packages/msdpn-models")], check=True)
    result = subprocess.run([str(python), "-c", LOAD, str(tmp_path / "resnet18.safetensors")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("loaded "), result.stdout
