"""``msdpn-bench train``: one model with one input method, resumable."""

from __future__ import annotations

from pathlib import Path

import click

from msdpn_bench.cli import options as opt


@click.command("train")
@opt.dataset_option
@click.option("--model", default=None, help="Registered model name (default: the preset's, msdpn).")
@click.option("--input-method", type=opt.INPUT_METHOD, default=None, help="rgb, proj-d or ref-d (default: ref-d).")
@opt.config_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run folder (default: runs/<dataset>/<model>-<input method>).")
@click.option("--init-from", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Start from this checkpoint's weights (same model and input method).")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last checkpoint.")
@click.option("--weights", metavar="imagenet|PATH", default=None,
              help="ImageNet weights for the ResNet encoder(s): 'imagenet' (torchvision's, through "
                   "torch's hub cache) or a local torchvision checkpoint (default: the preset's; "
                   "--set weights=null for none).")
@click.option("--seed", type=int, default=None, help="Seed (default: the preset's, 0).")
@click.option("--device", default=None, help="auto, cpu, cuda or cuda:N.")
@opt.progress_option
@opt.data_root_option
@click.pass_context
def command(ctx: click.Context, dataset: str, model: str | None, input_method: str | None, preset: str,
            config_file: Path | None, overrides: tuple[str, ...], out: Path | None,
            init_from: Path | None, resume: bool, weights: str | None, seed: int | None,
            device: str | None, progress: bool, data_root: Path | None) -> None:
    """Train one model with one input method; writes checkpoints and a JSONL log into --out."""
    from msdpn_data.cli.group import set_resume_command
    from msdpn_data.cli.resume import resume_command

    from msdpn_bench.config import ConfigError
    from msdpn_bench.train import LAST, train

    handle = opt.dataset(dataset, data_root)
    cfg = opt.run_config(preset, config_file, overrides, handle, model=model, input_method=input_method,
                     seed=seed, device=device, weights=weights)
    if out is None:
        out = Path("runs") / handle.label / f"{cfg.model}-{cfg.input_method}"
    if (out / LAST).is_file() and not resume:
        raise ConfigError(f"{out}: already holds a run; pass --resume to continue it or choose another --out")
    if resume and init_from is not None:
        raise ConfigError("--resume continues a run, --init-from starts a new one: pass only one")
    # after a full disk the run goes on from its last checkpoint
    set_resume_command(ctx, resume_command(ctx, out=out, resume=True, init_from=None))
    result = train(cfg, handle, out, resume=resume, init_from=init_from, progress=progress)
    click.echo(f"{result.epochs} epochs done, {result.samples_per_s:.1f} samples/s; checkpoint {result.checkpoint}")
