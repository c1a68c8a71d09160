"""torchvision's ImageNet ResNet weights through torch's hub cache, into every ResNet encoder.

::

    import msdpn_models
    from msdpn_models.pretrained import load_imagenet_encoders

    model = msdpn_models.create_model("msdpn", input_method="ref-d")
    load_imagenet_encoders(model)    # fetches resnet18-f37072fd.pth once; offline from then on

The checkpoints are torchvision's ``IMAGENET1K_V1`` files (:data:`IMAGENET_URLS`), fetched with
``torch.hub.load_state_dict_from_url``, so no torchvision is needed. They land in torch's hub
cache, ``$TORCH_HOME/hub/checkpoints/`` (``$TORCH_HOME`` defaults to ``~/.cache/torch``), under
torchvision's file names, which is also where torchvision looks for them. The eight hex digits of a
name are the start of the file's SHA-256: torch checks a download against them, and this module
checks a file already in the cache, so a file copied there by hand is checked too
(:func:`imagenet_cache_path` says where it goes).
"""

from __future__ import annotations

import contextlib
import hashlib
import http.client
import io
from collections.abc import Mapping
from pathlib import Path
from urllib.parse import urlparse

import torch
from msdpn_core.errors import MsdpnError, one_line
from torch import nn

from msdpn_models.blocks.resnet import ResNetEncoder, load_imagenet_weights

#: arch -> torchvision's ImageNet checkpoint URL (``ResNet*_Weights.IMAGENET1K_V1``)
IMAGENET_URLS: dict[str, str] = {
    "resnet18": "https://download.pytorch.org/models/resnet18-f37072fd.pth",
    "resnet34": "https://download.pytorch.org/models/resnet34-b627a593.pth",
    "resnet50": "https://download.pytorch.org/models/resnet50-0676ba61.pth",
}


class PretrainedWeightsError(MsdpnError, ValueError):
    """ImageNet weights that cannot be had or used: not cached and no download, a file that fails
    its hash or is no ResNet checkpoint, a model without a ResNet encoder."""


def _url(arch: str) -> str:
    if arch not in IMAGENET_URLS:
        raise PretrainedWeightsError(f"no ImageNet weights for {arch!r}; known: {', '.join(IMAGENET_URLS)}")
    return IMAGENET_URLS[arch]


def imagenet_cache_path(arch: str) -> Path:
    """Where torch's hub cache keeps ``arch``'s checkpoint, whether or not it is there:
    ``<torch.hub.get_dir()>/checkpoints/<torchvision's file name>``, e.g.
    ``~/.cache/torch/hub/checkpoints/resnet18-f37072fd.pth``."""
    return Path(torch.hub.get_dir()) / "checkpoints" / Path(urlparse(_url(arch)).path).name


def _check_hash(path: Path, url: str) -> None:
    """Refuse a cached file whose SHA-256 does not start with the hex digits of its name."""
    prefix = torch.hub.HASH_REGEX.search(path.name).group(1)
    try:
        with path.open("rb") as f:
            digest = hashlib.file_digest(f, "sha256").hexdigest()
    except OSError as exc:
        raise PretrainedWeightsError(f"{path}: cannot be read ({one_line(exc)})") from None
    if not digest.startswith(prefix):
        raise PretrainedWeightsError(
            f"{path}: SHA-256 starts {digest[:len(prefix)]}, not {prefix} as its name says (a truncated "
            f"or different file); delete it to download it again, or copy {url} there")


def imagenet_state_dict(arch: str, *, progress: bool = True) -> dict[str, torch.Tensor]:
    """torchvision's ImageNet state dict of ``arch`` (``"resnet18"``, ``"resnet34"``,
    ``"resnet50"``), classifier ``fc.*`` included, on the CPU.

    Read from torch's hub cache, or downloaded into it first (``progress``: a progress bar on
    stderr). Raises :class:`PretrainedWeightsError`, one line naming the file, when it is not cached
    and cannot be downloaded (with the URL and the path to copy it to by hand), when the cached
    or downloaded file fails its hash, or when torch cannot read it.
    """
    url, path = _url(arch), imagenet_cache_path(arch)
    if path.is_file():
        _check_hash(path, url)  # torch.hub checks only the files it downloads
    try:
        # torch.hub announces a download on stdout, which carries a command's result, and before
        # it knows whether the download works: silenced (the progress bar, on stderr, shows it)
        with contextlib.redirect_stdout(io.StringIO()):
            return torch.hub.load_state_dict_from_url(url, check_hash=True, map_location="cpu",
                                                      weights_only=True, progress=progress)
    except Exception as exc:  # torch.load raises anything at all (even KeyError) on a foreign file
        raise _fetch_error(exc, path, url) from None


def _fetch_error(exc: Exception, path: Path, url: str) -> PretrainedWeightsError:
    """What went wrong in ``load_state_dict_from_url``, as one line naming the file."""
    if path.is_file():  # torch.hub writes a download only once its hash is right
        return PretrainedWeightsError(f"{path}: not a readable checkpoint ({one_line(exc, with_type=True)})")
    if isinstance(exc, OSError | http.client.HTTPException):  # no network, refused, 404 (URLError is an OSError)
        return PretrainedWeightsError(
            f"{path.name}: not in torch's hub cache, and downloading {url} failed ({one_line(exc)}); "
            f"without internet, copy the file to {path}")
    # torch.hub's hash check, which discards the download
    return PretrainedWeightsError(f"{path.name}: the download from {url} was refused ({one_line(exc)}: "
                                  f"truncated or altered); nothing was written to {path}")


def imagenet_checkpoint(arch: str, *, progress: bool = True) -> Path:
    """The path of ``arch``'s ImageNet checkpoint in torch's hub cache, hash checked, downloaded
    first when it is not there (see :func:`imagenet_state_dict`)."""
    path = imagenet_cache_path(arch)
    if path.is_file():
        _check_hash(path, _url(arch))
    else:
        imagenet_state_dict(arch, progress=progress)
    return path


def load_imagenet_encoders(
    model: nn.Module,
    weights: str | Path | Mapping[str, str | Path] = "imagenet",
    *,
    progress: bool = True,
) -> list[ResNetEncoder]:
    """Fill every :class:`~msdpn_models.blocks.resnet.ResNetEncoder` of ``model`` with ImageNet
    weights, in place, with :func:`~msdpn_models.blocks.resnet.load_imagenet_weights` (its default
    ``stem="rgb"``: a 4-channel stem keeps the RGB filters and draws the depth channel's).

    Args:
        model: any module; its encoders are found with ``model.modules()``.
        weights: ``"imagenet"`` (torchvision's checkpoint of each encoder's depth, from torch's
            hub cache or downloaded into it), a local torchvision checkpoint file for every
            encoder, or ``{arch: "imagenet" | path}`` so one setting serves models of either depth.
        progress: a progress bar on stderr while downloading.

    Returns:
        The encoders filled, in ``model.modules()`` order.

    Raises:
        PretrainedWeightsError: one line naming the file (or the missing arch): no encoder in
            ``model``, no entry for an encoder's arch, no such file, a download that fails, or a
            file that is not a torchvision checkpoint of the encoder's depth.
    """
    encoders = [m for m in model.modules() if isinstance(m, ResNetEncoder)]
    if not encoders:
        raise PretrainedWeightsError("this model has no ResNet encoder to load ImageNet weights into")
    cached: dict[str, Path] = {}  # arch -> hub file, hashed once for all the stages' encoders
    for encoder in encoders:
        source = weights.get(encoder.arch) if isinstance(weights, Mapping) else weights
        if source is None:
            raise PretrainedWeightsError(f"no checkpoint for {encoder.arch} (given: {', '.join(weights)})")
        if source == "imagenet":
            if encoder.arch not in cached:
                cached[encoder.arch] = imagenet_checkpoint(encoder.arch, progress=progress)
            source = cached[encoder.arch]
        elif not Path(source).is_file():
            raise PretrainedWeightsError(f"{source}: no such ImageNet checkpoint file")
        try:
            load_imagenet_weights(encoder, source)
        except ValueError as exc:  # load_imagenet_weights' own refusals name the file
            raise PretrainedWeightsError(one_line(exc)) from None
        except Exception as exc:  # torch.load raises anything at all (even KeyError) on a foreign file
            raise PretrainedWeightsError(f"{source}: cannot be loaded into a {encoder.arch} encoder "
                                         f"({one_line(exc, with_type=True)})") from None
    return encoders
