"""The training loop's GPU paths, each run on the CPU: bf16 autocast, channels-last, torch.compile,
the uint8 RGB normalised after the copy, the loader built once, no host sync in a step, the heap
kept for the next step.

Each path's losses of the first steps agree with the fp32 eager path's, from the same
initialisation on the same batches: within 3% for bf16 (8 bits of mantissa in the activations)
and within 1e-4 for channels-last and compile (fp32, the sums in another order). bf16 and
channels-last train the paper's network (one stage); compile, the example plugin's U-Net, which
compiles in seconds where MSDPN's frozen-convolution checks break its graph at every layer.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from msdpn_bench.config import build_config
from msdpn_bench.run_models import model_inputs
from msdpn_bench.train import PREFETCH_FACTOR, Trainer, amp_mode
from msdpn_core.errors import MsdpnError
from msdpn_data.catalog import open_dataset

#: The paper's network, one stage, at the tiny store's 48x64: small enough for the CPU.
NET = ("model=msdpn", "model_args.msdpn.stages=1")
BF16_RTOL, FP32_RTOL = 3e-2, 1e-4


def first_losses(tiny: list[str], store: Path, out: Path, *sets: str, steps: int = 2) -> list[float]:
    """The losses of the run's first ``steps`` steps (one epoch of the tiny store is 2)."""
    cfg = build_config("quick", overrides=[*tiny, *sets])
    trainer = Trainer(cfg, open_dataset(store), out, progress=False, echo=False)
    try:
        batches = iter(trainer.loader())
        losses = [trainer.train_step(next(batches)) for _ in range(steps)]
        assert all(loss.dim() == 0 and loss.device == trainer.ctx.device for loss in losses)  # not read yet
        return [float(loss) for loss in losses]
    finally:
        trainer.close()


@pytest.fixture(scope="module")
def eager(tiny: list[str], tiny_store: Path, tmp_path_factory: pytest.TempPathFactory) -> list[float]:
    return first_losses(tiny, tiny_store, tmp_path_factory.mktemp("eager"), *NET)


@pytest.fixture(scope="module")
def eager_unet(tiny: list[str], tiny_store: Path, tmp_path_factory: pytest.TempPathFactory) -> list[float]:
    return first_losses(tiny, tiny_store, tmp_path_factory.mktemp("eager-unet"))


def test_amp_modes() -> None:
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    assert amp_mode("auto", cpu) == (None, False) and amp_mode("off", cuda) == (None, False)
    assert amp_mode("bf16", cpu) == (torch.bfloat16, False)
    assert amp_mode("fp16", cuda) == (torch.float16, True)
    with pytest.raises(MsdpnError, match="amp='fp16' needs a CUDA device"):
        amp_mode("fp16", cpu)


@pytest.mark.parametrize("bf16", [True, False])
def test_auto_amp_is_bf16_where_the_gpu_has_it(monkeypatch: pytest.MonkeyPatch, bf16: bool) -> None:
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda including_emulation=True: bf16)
    assert amp_mode("auto", torch.device("cuda")) == ((torch.bfloat16, False) if bf16 else (torch.float16, True))


def test_bf16_autocast_on_cpu(tiny: list[str], tiny_store: Path, tmp_path: Path, eager: list[float]) -> None:
    assert first_losses(tiny, tiny_store, tmp_path, *NET, "amp=bf16") == pytest.approx(eager, rel=BF16_RTOL)


def test_channels_last_on_cpu(tiny: list[str], tiny_store: Path, tmp_path: Path, eager: list[float]) -> None:
    assert first_losses(tiny, tiny_store, tmp_path, *NET, "channels_last=true") == pytest.approx(eager, rel=FP32_RTOL)


def _cannot_compile() -> str:
    """Why torch cannot compile on this CPU, or ``""`` when it can."""
    try:
        torch.compile(lambda x: x * 2 + 1)(torch.ones(4))
    except Exception as exc:  # noqa: BLE001 - any failure of the toolchain is a reason to skip
        return f"torch.compile fails on this CPU: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
    return ""


def test_compile_on_cpu(tiny: list[str], tiny_store: Path, tmp_path: Path, eager_unet: list[float]) -> None:
    reason = _cannot_compile()
    if reason:
        pytest.skip(reason)
    assert first_losses(tiny, tiny_store, tmp_path, "compile=true") == pytest.approx(eager_unet, rel=FP32_RTOL)


def test_compile_is_part_of_the_cache_key() -> None:
    # a compiled network sums in another order: its run is another run
    ident = {"dataset": "synthetic"}
    cfg = build_config("quick").resolved()
    assert build_config("quick", overrides=["compile=true"]).resolved().key(ident) != cfg.key(ident)


def test_uint8_rgb_becomes_float_on_the_device() -> None:
    levels = torch.randint(0, 256, (2, 3, 8, 12), dtype=torch.uint8)
    batch = {"rgb": levels, "depth": torch.rand(2, 1, 8, 12), "proj_d": torch.rand(2, 1, 8, 12),
             "gt": torch.rand(2, 1, 8, 12), "mask": torch.ones(2, 1, 8, 12, dtype=torch.bool)}
    (rgb, _), _, _ = model_inputs(batch, "ref-d", torch.device("cpu"), channels_last=True)
    assert rgb.dtype == torch.float32 and rgb.is_contiguous(memory_format=torch.channels_last)
    assert torch.equal(rgb, levels.float() * (1 / 255)) and float(rgb.max()) <= 1.0
    floats = {**batch, "rgb": levels.float() / 255}  # float RGB in [0, 1] passes as it is
    assert torch.equal(model_inputs(floats, "ref-d", torch.device("cpu"))[0][0], floats["rgb"])


def test_the_loader_is_built_once_with_persistent_prefetching_workers(tiny: list[str], tiny_store: Path,
                                                                      tmp_path: Path) -> None:
    cfg = build_config("quick", overrides=[*tiny, "data.num_workers=1"])
    trainer = Trainer(cfg, open_dataset(tiny_store), tmp_path, progress=False, echo=False)
    try:
        loader = trainer.loader()
        assert trainer.loader() is loader and loader.num_workers == 1
        assert loader.persistent_workers and loader.prefetch_factor == PREFETCH_FACTOR
        assert not loader.pin_memory  # pinned memory only for copies to CUDA
        first = [b["meta"]["index"].tolist() for b in loader]
        second = [b["meta"]["index"].tolist() for b in loader]  # the same workers, a second epoch
        assert sorted(sum(first, [])) == sorted(sum(second, []))
    finally:
        trainer.close()


KEPT_HEAP = """
import json, sys, torch
from msdpn_bench.config import build_config
from msdpn_bench.train import Trainer
from msdpn_data.catalog import open_dataset
from msdpn_test_helpers.heap import heap_mib

tiny, store, out = json.loads(sys.argv[1])
Trainer(build_config("quick", overrides=[*tiny, "data.num_workers=1"]), open_dataset(store), out, progress=False,
        echo=False).close()
buffer = torch.ones(10 << 20)  # 40 MB, a training step's activation at batch 4
print(heap_mib()[0])
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc")
def test_the_training_process_keeps_freed_memory(tiny: list[str], tiny_store: Path, tmp_path: Path) -> None:
    # with workers loading the samples too: the step's own buffers are reused, not re-faulted
    args = json.dumps([tiny, str(tiny_store), str(tmp_path / "run")])
    out = subprocess.run([sys.executable, "-c", KEPT_HEAP, args], capture_output=True, text=True, check=True)
    assert int(out.stdout.split()[-1]) < 40  # MiB in mmap'd blocks: the 40 MB buffer is not one
