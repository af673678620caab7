"""The DeepLSD network (paper section VI-5) in torch, and safe checkpoint I/O.

DeepLSD (Pautrat et al., "DeepLSD: Line Segment Detection and Refinement with
Deep Image Gradients", CVPR 2023) regresses two dense fields from a grayscale
image: a *line distance field* (distance of every pixel to its nearest line,
px) and a *line angle field* (direction of that line).  Line segments are
then extracted from the fields by LSD-style region growing
(:func:`lane_following.detectors.deeplsd.segments_from_fields`).

Architecture (written here from the paper and the parameter names of the
authors' released checkpoints, cvg/DeepLSD, MIT licence; no code copied):

- ``backbone``: a VGG-style UNet.  Encoder ``block1..block4``, each
  ``Conv3x3-ReLU-BN-Conv3x3-ReLU-BN`` (module indices 0, 2, 3, 5 hold
  parameters), 2x2 average pooling between blocks; decoder ``deblock4`` (on the
  deepest features) then ``deblock3..deblock1``, each on the bilinearly
  upsampled previous output concatenated with the encoder features of that
  scale.  Channel widths ``sizes = (c1, c2, c3, c4)``: ``(64, 128, 256, 512)``
  for the released models.
- ``df_head``: ``Conv3x3-ReLU-BN-Conv3x3-ReLU-BN-Conv1x1-ReLU`` -> the
  *normalised* distance ``df_norm >= 0``; the distance in px is
  ``df = exp(-df_norm) * line_neighborhood`` (``line_neighborhood = 5`` px),
  so ``df`` lies in ``(0, 5]`` and saturates at 5 px away from lines.
- ``angle_head``: same layout ending in a sigmoid; ``line_level = pi *
  sigmoid`` in ``[0, pi]`` is the direction of the nearest line, measured as
  ``atan2(dy, dx) mod pi`` in image coordinates (x right, y down).  The
  convention was inferred from the released inference code's outlier filter;
  the gradient angle of the paper is ``line_level - pi / 2`` in
  ``[-pi/2, pi/2]``.

Assumptions about the released checkpoint files (``deeplsd_md.tar``,
``deeplsd_wireframe.tar``): a ``torch.save`` dict whose ``"model"`` entry is the
``state_dict`` of the module above with exactly these key names; other entries
(optimizer, config, losses) are ignored.  They could not be downloaded here
(no network), so loading one is untested against a real file; a file whose
keys differ is rejected with the missing/unexpected keys named.

Checkpoints are always read with ``torch.load(..., weights_only=True)``: a
weights file cannot run code.  Plain numpy scalars/dtypes (which training
scripts often leave in their loss logs) are additionally allow-listed when the
installed torch supports ``torch.serialization.safe_globals``.

The bundled CPU model (``models/deeplsd_lane_small.pt``) uses the same module
names with ``sizes = SMALL_SIZES`` and narrower heads, plus an ``"arch"`` entry
recording them (the released files have none; their widths are read from the
tensor shapes).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

LINE_NEIGHBORHOOD = 5.0  # px: the released models' df saturation distance
OFFICIAL_SIZES = (64, 128, 256, 512)
OFFICIAL_HEAD = 64
#: The bundled model's widths.  It was (8, 16, 32, 64) with 8-wide heads until this narrower one, trained by the
#: same recipe, scored within 0.01 of it on ``lanefollow bench-deeplsd`` in 0.6x the network time (README).
SMALL_SIZES = (4, 8, 16, 32)
SMALL_HEAD = 4


class CheckpointError(ValueError):
    """A weights file that cannot be used: unreadable, unsafe, or of the wrong layout."""


@dataclass(frozen=True)
class NetArch:
    """Widths of a DeepLSD network.

    Attributes:
        sizes: encoder channel widths of block1..block4.
        head_channels: hidden width of both heads.
        line_neighborhood: df saturation distance (px) used to (de)normalise df.
    """

    sizes: Tuple[int, int, int, int] = SMALL_SIZES
    head_channels: int = SMALL_HEAD
    line_neighborhood: float = LINE_NEIGHBORHOOD

    def __post_init__(self) -> None:
        if len(self.sizes) != 4 or any(int(s) < 1 for s in self.sizes):
            raise CheckpointError("NetArch.sizes must be 4 positive widths, got %r" % (self.sizes,))
        if int(self.head_channels) < 1:
            raise CheckpointError("NetArch.head_channels must be positive, got %r" % self.head_channels)
        if not (math.isfinite(self.line_neighborhood) and self.line_neighborhood > 0):
            raise CheckpointError("NetArch.line_neighborhood must be > 0, got %r" % self.line_neighborhood)

    def as_dict(self) -> Dict[str, Any]:
        return {"sizes": [int(s) for s in self.sizes], "head_channels": int(self.head_channels),
                "line_neighborhood": float(self.line_neighborhood)}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "NetArch":
        try:
            return NetArch(tuple(int(s) for s in d["sizes"]), int(d["head_channels"]),  # type: ignore[arg-type]
                           float(d.get("line_neighborhood", LINE_NEIGHBORHOOD)))
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError("checkpoint 'arch' entry is malformed: %r (%s)" % (dict(d), exc)) from None


OFFICIAL_ARCH = NetArch(OFFICIAL_SIZES, OFFICIAL_HEAD, LINE_NEIGHBORHOOD)
SMALL_ARCH = NetArch(SMALL_SIZES, SMALL_HEAD, LINE_NEIGHBORHOOD)


def _double_conv(cin: int, cmid: int, cout: int) -> nn.Sequential:
    # BN after ReLU, as in the released models (indices 0 and 3 are convs, 2 and 5 batch norms).
    return nn.Sequential(
        nn.Conv2d(cin, cmid, kernel_size=3, stride=1, padding=1), nn.ReLU(), nn.BatchNorm2d(cmid),
        nn.Conv2d(cmid, cout, kernel_size=3, stride=1, padding=1), nn.ReLU(), nn.BatchNorm2d(cout))


class VGGUNet(nn.Module):
    """VGG-style UNet backbone; output has ``sizes[0]`` channels at the input resolution."""

    def __init__(self, sizes: Tuple[int, int, int, int] = OFFICIAL_SIZES) -> None:
        super().__init__()
        c1, c2, c3, c4 = (int(s) for s in sizes)
        self.pool = nn.AvgPool2d(kernel_size=2, stride=2)
        self.block1 = _double_conv(1, c1, c1)
        self.block2 = _double_conv(c1, c2, c2)
        self.block3 = _double_conv(c2, c3, c3)
        self.block4 = _double_conv(c3, c4, c4)
        self.deblock4 = _double_conv(c4, c3, c3)
        self.deblock3 = _double_conv(c3 + c3, c3, c2)
        self.deblock2 = _double_conv(c2 + c2, c2, c1)
        self.deblock1 = _double_conv(c1 + c1, c1, c1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f1 = self.block1(x)
        f2 = self.block2(self.pool(f1))
        f3 = self.block3(self.pool(f2))
        f4 = self.block4(self.pool(f3))
        out = self.deblock4(f4)
        for deblock, feat in ((self.deblock3, f3), (self.deblock2, f2), (self.deblock1, f1)):
            up = F.interpolate(out, size=feat.shape[2:4], mode="bilinear", align_corners=False)
            out = deblock(torch.cat([up, feat], dim=1))
        return out


def _head(cin: int, hidden: int, final: nn.Module) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, hidden, kernel_size=3, padding=1), nn.ReLU(), nn.BatchNorm2d(hidden),
        nn.Conv2d(hidden, hidden, kernel_size=3, padding=1), nn.ReLU(), nn.BatchNorm2d(hidden),
        nn.Conv2d(hidden, 1, kernel_size=1), final)


class DeepLSDNet(nn.Module):
    """Backbone + distance-field head + angle-field head (no dropout anywhere: eval is deterministic).

    ``forward`` takes ``(N, 1, H, W) float32`` in ``[0, 1]`` (gray / 255) and returns
    ``(df_norm, df, line_level)``, each ``(N, H, W) float32``: normalised distance (>= 0),
    distance to the nearest line (px, in ``(0, line_neighborhood]``), line direction (rad, ``[0, pi]``).
    """

    def __init__(self, arch: NetArch = SMALL_ARCH) -> None:
        super().__init__()
        self.arch = arch
        self.backbone = VGGUNet(arch.sizes)
        c1 = int(arch.sizes[0])
        self.df_head = _head(c1, int(arch.head_channels), nn.ReLU())
        self.angle_head = _head(c1, int(arch.head_channels), nn.Sigmoid())

    def denormalize_df(self, df_norm: torch.Tensor) -> torch.Tensor:
        return torch.exp(-df_norm) * self.arch.line_neighborhood

    def normalize_df(self, df: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`denormalize_df` (the training target), ``df`` in px."""
        return -torch.log(df / self.arch.line_neighborhood + 1e-6)

    def forward(self, image: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        base = self.backbone(image)
        df_norm = self.df_head(base).squeeze(1)
        line_level = self.angle_head(base).squeeze(1) * math.pi
        return df_norm, self.denormalize_df(df_norm), line_level


class FusedDeepLSDNet(nn.Module):
    """Inference-only form of a :class:`DeepLSDNet`: the same function, laid out for a CPU.

    Made by :func:`fuse_for_inference`; nothing is retrained or approximated (the outputs equal the source
    network's to float rounding, ~1e-5: test ``test_fused_net_equals_the_net``):

    - every tensor after the first convolution is ``channels_last`` (NHWC): oneDNN's kernels for these
      few channels and the average pooling are faster on it (the first convolution, one input channel,
      is ten times slower on it, so it runs NCHW and its output is converted);
    - each head's last batch norm is folded into the 1x1 convolution after it (no padding there, so the
      fold is exact: ``w' = w * gamma / sqrt(var + eps)``, ``b' = b + w . (beta - mean * gamma / sqrt(var
      + eps))``).  The other batch norms follow a ReLU and precede a padded 3x3 convolution, whose zero
      padding a folded shift would change at the border, so they stay.

    Measured on the 2-core machine, one thread, 160x120 net input: 16.1 -> 12.8 ms (load 9.9).  Merging the
    two heads into one convolution of twice the width was slower there (oneDNN split the grouped
    convolutions back into one call per group, and batch norm and ReLU on 16 NHWC channels were slow).

    ``forward`` is that of :class:`DeepLSDNet` (the same input and the same three outputs).
    """

    def __init__(self, net: "DeepLSDNet") -> None:
        super().__init__()
        import copy

        self.arch = net.arch
        self.backbone = copy.deepcopy(net.backbone)
        self.df_head = _fold_last_bn(copy.deepcopy(net.df_head))
        self.angle_head = _fold_last_bn(copy.deepcopy(net.angle_head))
        self.eval()
        first = self.backbone.block1[0]
        self.to(memory_format=torch.channels_last)
        self.first = copy.deepcopy(first).to(memory_format=torch.contiguous_format)
        if hasattr(torch, "mkldnn_convolution"):
            for seq in [self.df_head, self.angle_head] + [m for m in self.backbone.modules()
                                                          if isinstance(m, nn.Sequential)]:
                for i, m in enumerate(seq):
                    if isinstance(m, nn.Conv2d) and m.kernel_size == (3, 3) and m.in_channels > 1:
                        seq[i] = _OneDnnConv3x3(m)
        for p in self.parameters():
            p.requires_grad_(False)

    def _backbone(self, image: torch.Tensor) -> torch.Tensor:
        b = self.backbone
        f1 = b.block1[1:](self.first(image.contiguous()).contiguous(memory_format=torch.channels_last))
        f2 = b.block2(b.pool(f1))
        f3 = b.block3(b.pool(f2))
        out = b.deblock4(b.block4(b.pool(f3)))
        for deblock, feat in ((b.deblock3, f3), (b.deblock2, f2), (b.deblock1, f1)):
            up = F.interpolate(out, size=feat.shape[2:4], mode="bilinear", align_corners=False)
            out = deblock(torch.cat([up, feat], dim=1))
        return out

    def forward(self, image: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        base = self._backbone(image)
        df_norm = self.df_head(base).squeeze(1).contiguous()
        line_level = self.angle_head(base).squeeze(1).contiguous() * math.pi
        return df_norm, torch.exp(-df_norm) * self.arch.line_neighborhood, line_level


class _OneDnnConv3x3(nn.Module):
    """A 3x3, stride 1, padding 1 convolution always run by oneDNN.

    For a batch of one, torch hands a 3x3 convolution whose input has at most 20480 elements to its own
    im2col kernel ("for some case, native is faster"): with the network input 160x66 that is every layer
    from 33x80 down, 15-35 % slower than oneDNN's on this CPU.
    """

    def __init__(self, conv: nn.Conv2d) -> None:
        super().__init__()
        if conv.kernel_size != (3, 3) or conv.stride != (1, 1) or conv.padding != (1, 1) or conv.groups != 1 \
                or conv.dilation != (1, 1) or conv.bias is None:
            raise CheckpointError("unexpected convolution layout: %r" % conv)
        self.weight = conv.weight
        self.bias = conv.bias

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.mkldnn_convolution(x, self.weight, self.bias, [1, 1], [1, 1], [1, 1], 1)


def _fold_last_bn(head: nn.Sequential) -> nn.Sequential:
    """``head`` (:func:`_head`'s layout) with its BatchNorm at index 5 folded into the 1x1 conv at 6."""
    bn, conv = head[5], head[6]
    if not (isinstance(bn, nn.BatchNorm2d) and isinstance(conv, nn.Conv2d) and conv.kernel_size == (1, 1)):
        raise CheckpointError("unexpected DeepLSD head layout; cannot fold its batch norm")
    with torch.no_grad():
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        shift = bn.bias - bn.running_mean * scale
        w = conv.weight.clone()  # (out, in, 1, 1)
        conv.bias.copy_(conv.bias + (w[:, :, 0, 0] * shift[None, :]).sum(dim=1))
        conv.weight.copy_(w * scale[None, :, None, None])
    return nn.Sequential(*list(head[:5]), conv, *list(head[7:]))


def fuse_for_inference(net: "DeepLSDNet") -> FusedDeepLSDNet:
    """The :class:`FusedDeepLSDNet` of ``net`` (eval mode, no gradients; ``net`` itself is left as it is)."""
    return FusedDeepLSDNet(net)


def freeze_for_inference(fused: nn.Module, check_tol: float = 1e-4) -> Any:
    """``fused`` traced and frozen by TorchScript (``torch.jit.trace`` + ``torch.jit.freeze``), or ``fused``.

    The frozen graph has the weights as constants and no Python module calls: 14-21 % less time than the
    eager fused network on this CPU (one thread, load 15: 15.3 -> 13.2 ms at 160x120, 10.4 -> 8.2 ms at
    160x66).  The trace holds no input size (the upsampling sizes are traced as size lookups), so it runs
    on any input; it is checked against ``fused`` on a probe input, and ``fused`` itself is returned where
    tracing fails, the results differ by more than ``check_tol``, or this torch has no TorchScript (it is
    deprecated from torch 2.10 on: its warnings are silenced here).
    """
    import warnings

    probe = torch.rand((1, 1, 24, 40), generator=torch.Generator().manual_seed(0))
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            frozen = torch.jit.freeze(torch.jit.trace(fused, probe, check_trace=False))
            want, got = fused(probe), frozen(probe)
        if all(float((w - g).abs().max()) <= check_tol for w, g in zip(want, got)):
            return frozen
    except Exception:  # noqa: BLE001 - any failure to trace or freeze: run the eager network
        pass
    return fused


class FastestPerShape:
    """Runs whichever of several equivalent networks is fastest for each input shape.

    Which memory layout oneDNN runs fastest depends on the widths and the input size (on the 2-core machine,
    with the bundled model: NHWC 7.1 against NCHW 8.7 ms at 160x120, but NCHW 4.5 against NHWC 4.8 ms at
    160x66).  The first call with a new input shape times every candidate on that input, in turn (this
    thread's CPU time, the median of ``trials`` calls after ``warm`` uncounted ones, which TorchScript
    spends optimising): about ``len(candidates) * (warm + trials)`` forward passes once per shape (the
    detector's :meth:`~lane_following.detectors.deeplsd.DeepLsdDetector.warmup` does it before the first
    frame).  Every call, the first included, returns the chosen candidate's result, so the same input gives
    the same output.  The candidates must compute the same function (here: to float rounding, tested).
    """

    def __init__(self, candidates: List[Any], trials: int = 5, warm: int = 2) -> None:
        if not candidates:
            raise ValueError("FastestPerShape needs at least one candidate")
        self.candidates = list(candidates)
        self.trials, self.warm = max(1, int(trials)), max(0, int(warm))
        self.choice = {}  # type: Dict[Tuple[int, ...], int]  # input shape -> index of the candidate it runs

    def __call__(self, image: torch.Tensor) -> Any:
        key = tuple(int(v) for v in image.shape)
        k = self.choice.get(key)
        if k is None:
            k = 0
            if len(self.candidates) > 1:
                times = [[] for _ in self.candidates]  # type: List[List[float]]
                for _ in range(self.warm + self.trials):
                    for i, cand in enumerate(self.candidates):
                        t0 = time.thread_time()
                        cand(image)
                        times[i].append(time.thread_time() - t0)
                k = min(range(len(times)), key=lambda j: float(np.median(times[j][self.warm:])))
            self.choice[key] = k
        return self.candidates[k](image)


def build_net(arch: NetArch = SMALL_ARCH, seed: Optional[int] = None) -> DeepLSDNet:
    """A freshly initialised network; ``seed`` makes the initial weights reproducible."""
    if seed is not None:
        torch.manual_seed(int(seed))
    return DeepLSDNet(arch)


def expected_keys(arch: NetArch) -> List[str]:
    """The ``state_dict`` keys a checkpoint for ``arch`` must hold."""
    return list(DeepLSDNet(arch).state_dict().keys())


# --------------------------------------------------------------------------
# Checkpoint I/O
# --------------------------------------------------------------------------

def _torch_load_safe(path: str) -> Any:
    """``torch.load`` with ``weights_only=True`` (numpy scalars allow-listed where supported)."""
    allow = []  # type: List[Any]
    try:  # numpy >= 2 moved multiarray; either spelling reconstructs data only, never calls code
        from numpy._core.multiarray import scalar as _np_scalar  # type: ignore[import-not-found]
    except ImportError:  # pragma: no cover - numpy 1.x (the Noetic runtime)
        from numpy.core.multiarray import scalar as _np_scalar  # type: ignore[no-redef]
    allow.append(_np_scalar)
    allow.append(np.dtype)
    allow.extend(type(np.dtype(t)) for t in ("float32", "float64", "int64", "int32", "bool"))
    safe_globals = getattr(torch.serialization, "safe_globals", None)
    try:
        if safe_globals is not None:
            with safe_globals(allow):
                return torch.load(path, map_location="cpu", weights_only=True)
        return torch.load(path, map_location="cpu", weights_only=True)
    except TypeError as exc:  # pragma: no cover - torch < 1.13 has no weights_only
        if "weights_only" in str(exc):
            raise CheckpointError("torch %s cannot load weights safely (weights_only needs torch >= 1.13)"
                                  % torch.__version__) from None
        raise CheckpointError("%s: not a loadable weights file (%s)" % (path, exc)) from exc
    except Exception as exc:  # noqa: BLE001 - UnpicklingError, RuntimeError (zip), EOFError...: all mean "bad file"
        raise CheckpointError("%s: refused or unreadable as a weights-only torch checkpoint (%s: %s)"
                              % (path, type(exc).__name__, str(exc).splitlines()[0] if str(exc) else "")) from exc


def infer_arch(state: Mapping[str, Any]) -> NetArch:
    """Network widths from the tensor shapes of a ``state_dict`` (released files record none)."""
    needed = ["backbone.block%d.0.weight" % i for i in range(1, 5)] + ["df_head.0.weight"]
    missing = [k for k in needed if k not in state]
    if missing:
        raise CheckpointError("not a DeepLSD state_dict: missing keys %s" % ", ".join(missing))
    try:
        sizes = tuple(int(state[k].shape[0]) for k in needed[:4])
        head = int(state["df_head.0.weight"].shape[0])
    except (AttributeError, IndexError) as exc:
        raise CheckpointError("DeepLSD state_dict entries are not tensors (%s)" % exc) from None
    return NetArch(sizes, head, LINE_NEIGHBORHOOD)  # type: ignore[arg-type]


def net_from_state_dict(state: Mapping[str, Any], arch: Optional[NetArch] = None, source: str = "") -> DeepLSDNet:
    """Build a network and load ``state`` strictly; raise :class:`CheckpointError` naming bad keys."""
    if not isinstance(state, Mapping) or not all(isinstance(k, str) for k in state):
        raise CheckpointError("%s: 'model' must be a state_dict (a mapping of names to tensors)" % source)
    if arch is None:
        arch = infer_arch(state)
    net = DeepLSDNet(arch)
    want = net.state_dict()
    missing = [k for k in want if k not in state]
    unexpected = [k for k in state if k not in want]
    if missing or unexpected:
        raise CheckpointError("%s: state_dict does not match DeepLSD%s%s" % (
            source,
            "; missing keys: " + ", ".join(missing[:20]) + (" ..." if len(missing) > 20 else "") if missing else "",
            "; unexpected keys: " + ", ".join(unexpected[:20]) + (" ..." if len(unexpected) > 20 else "")
            if unexpected else ""))
    for k, v in want.items():
        got = state[k]
        if not isinstance(got, torch.Tensor):
            raise CheckpointError("%s: %s is %s, not a tensor" % (source, k, type(got).__name__))
        if tuple(got.shape) != tuple(v.shape):
            raise CheckpointError("%s: %s has shape %s, expected %s" % (source, k, tuple(got.shape), tuple(v.shape)))
        if got.is_floating_point() and not bool(torch.isfinite(got).all()):
            raise CheckpointError("%s: %s holds NaN or inf" % (source, k))
    net.load_state_dict(dict(state), strict=True)
    net.eval()
    return net


def load_checkpoint(path: str) -> Tuple[DeepLSDNet, Dict[str, Any]]:
    """Load a DeepLSD checkpoint safely.

    Accepts the released format (a dict with a ``"model"`` state_dict, other
    entries ignored) and this package's format (the same plus ``"arch"`` and
    ``"meta"``).  A bare state_dict is accepted too.

    Args:
        path: file path.

    Returns:
        the network in eval mode on the CPU, and the checkpoint's ``"meta"`` dict (empty when absent).

    Raises:
        CheckpointError: missing file, unsafe pickle (refused by ``weights_only``), wrong layout
            (missing/unexpected keys named), wrong shapes, non-finite weights.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise CheckpointError("DeepLSD weights file not found: %s" % path)
    obj = _torch_load_safe(path)
    if not isinstance(obj, Mapping):
        raise CheckpointError("%s: expected a dict with a 'model' state_dict, got %s" % (path, type(obj).__name__))
    if "model" in obj:
        state = obj["model"]
    elif any(str(k).startswith("backbone.") for k in obj):
        state = obj
    else:
        raise CheckpointError("%s: no 'model' entry (keys: %s)" % (path, ", ".join(sorted(map(str, obj))[:10])))
    arch = NetArch.from_dict(obj["arch"]) if isinstance(obj.get("arch"), Mapping) else None
    net = net_from_state_dict(state, arch, source=path)
    meta = obj.get("meta")
    return net, dict(meta) if isinstance(meta, Mapping) else {}


def save_checkpoint(path: str, net: DeepLSDNet, meta: Optional[Mapping[str, Any]] = None) -> None:
    """Write ``{"model": state_dict, "arch": {...}, "meta": {...}}`` (the released layout plus two entries).

    Args:
        path: destination; written to a temporary file first, then renamed.
        net: the network.
        meta: plain data only (str, int, float, bool, lists/dicts of those): the training recipe.
    """
    state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    obj = {"model": state, "arch": net.arch.as_dict(), "meta": dict(meta or {})}
    tmp = "%s.tmp%d" % (path, os.getpid())
    torch.save(obj, tmp)
    os.replace(tmp, path)

