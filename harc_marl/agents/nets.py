"""Encoders, normalized MLPs, vectorized critic ensembles and the two actors (DESIGN §3.1).

Ensembles are vectorized: the members of all critic heads are one `EnsembleMLP` whose weights carry
a leading member axis, so a critic forward is one batched matmul per layer, whatever E and the
number of heads.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn


class _SigmoidTanh(torch.autograd.Function):
    """tanh(x) computed as 2 sigmoid(2x) - 1; its gradient from the output, 1 - tanh(x)^2 (torch's own)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = torch.sigmoid(x * 2).mul_(2).sub_(1)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """The hidden layers' tanh. On CPU as 2 sigmoid(2x) - 1, the same function to within float rounding
    (|difference| <= 2.4e-7, absolute: tiny inputs lose their relative precision, as a next layer does
    not see), because torch's CPU tanh kernel is 4-7x slower than its sigmoid here (0.7-0.9 vs 0.1-0.16 ms
    for 262k floats, AVX-512) and was ~13 % of a learner iteration (benchmarks/learner_throughput.py)."""
    return _SigmoidTanh.apply(x) if x.device.type == "cpu" else torch.tanh(x)


class Tanh(nn.Module):
    """`tanh` above as a module, for `nn.Sequential` (no parameters: checkpoints are unchanged)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tanh(x)


def make_norm(kind: str, dim: int) -> nn.Module:
    if kind == "rms":
        return nn.RMSNorm(dim, eps=1e-6)
    if kind == "layer":
        return nn.LayerNorm(dim)
    if kind == "none":
        return nn.Identity()
    raise ValueError(f"norm must be 'rms', 'layer' or 'none', got {kind!r}")


def mlp(in_dim: int, hidden: int, out_dim: int, norm: str, layers: int = 2) -> nn.Sequential:
    """(Linear -> Norm -> tanh) x layers -> Linear."""
    mods: list[nn.Module] = []
    d = in_dim
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), make_norm(norm, hidden), Tanh()]
        d = hidden
    mods.append(nn.Linear(d, out_dim))
    return nn.Sequential(*mods)


# ----------------------------------------------------------------------------- encoders
class VectorEncoder(nn.Module):
    """Linear(64) -> Norm -> tanh for proprio and privileged-state vectors."""

    def __init__(self, in_dim: int, out_dim: int, norm: str):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(in_dim, out_dim), make_norm(norm, out_dim), Tanh())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class SpatialEmbedding(nn.Module):
    """Learned spatial pooling: each channel is summed against K learned H x W maps (keeps 'where')."""

    def __init__(self, channels: int, height: int, width: int, num_maps: int = 8):
        super().__init__()
        self.maps = nn.Parameter(torch.randn(channels, height * width, num_maps) / math.sqrt(height * width))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        out = torch.einsum("bcp,cpk->bck", x.reshape(b, c, h * w), self.maps)
        return out.reshape(b, -1)


class SmallCNN(nn.Module):
    """Four 3x3 conv layers (strides 2, 2, 2, 1), 32 channels: 64 px -> 8 x 8, 128 px -> 16 x 16."""

    def __init__(self, channels: int = 32, in_channels: int = 3):
        super().__init__()
        self.out_channels = channels
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=1, padding=1),
            nn.ReLU(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class _BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False)
        self.n1 = nn.GroupNorm(8, c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1, bias=False)
        self.n2 = nn.GroupNorm(8, c_out)
        self.skip = (
            nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride=stride, bias=False), nn.GroupNorm(8, c_out))
            if stride != 1 or c_in != c_out
            else nn.Identity()
        )

    def forward(self, x):
        y = F.relu(self.n1(self.conv1(x)))
        return F.relu(self.n2(self.conv2(y)) + self.skip(x))


class ResNet10(nn.Module):
    """ResNet-10 (one basic block per stage, GroupNorm), trained from scratch: stride 32 overall."""

    def __init__(self, widths: tuple[int, ...] = (64, 128, 256, 512)):
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(3, widths[0], 7, stride=2, padding=3, bias=False),
            nn.GroupNorm(8, widths[0]),
            nn.ReLU(),
            nn.MaxPool2d(3, 2, 1),
        )
        blocks, c = [], widths[0]
        for i, w in enumerate(widths):
            blocks.append(_BasicBlock(c, w, 1 if i == 0 else 2))
            c = w
        self.blocks = nn.Sequential(*blocks)
        self.out_channels = c

    def forward(self, x):
        return self.blocks(self.stem(x))


class ImageEncoder(nn.Module):
    """CNN -> spatial pooling -> Linear(256) -> Norm -> tanh; input uint8 (B, H, W, 3)."""

    def __init__(self, image_size: int, kind: str, out_dim: int, norm: str, bf16: bool = False):
        super().__init__()
        self.cnn = SmallCNN() if kind == "small_cnn" else ResNet10()
        with torch.no_grad():
            h = self.cnn(torch.zeros(1, 3, image_size, image_size)).shape[-1]
        self.pool = SpatialEmbedding(self.cnn.out_channels, h, h)
        self.head = nn.Sequential(nn.Linear(self.cnn.out_channels * 8, out_dim), make_norm(norm, out_dim), Tanh())
        self.bf16 = bf16  # bfloat16 autocast + channels-last for the convolutions only (DESIGN §7)
        if bf16:
            self.cnn.to(memory_format=torch.channels_last)

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        x = img.permute(0, 3, 1, 2).float().div_(255.0)
        if self.bf16:
            x = x.contiguous(memory_format=torch.channels_last)
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            pooled = self.pool(self.cnn(x))
        return self.head(pooled.float())


class ObservationEncoder(nn.Module):
    """One encoder per observation key of the two agents (shared keys encoded once), DESIGN §3.1."""

    def __init__(
        self,
        obs_shapes: dict[str, tuple[int, ...]],
        image_kind: str,
        image_features: int,
        vector_features: int,
        norm: str,
        bf16: bool = False,
    ):
        super().__init__()
        self.keys = sorted(obs_shapes)
        self.encoders = nn.ModuleDict()
        self.dims: dict[str, int] = {}
        for k in self.keys:
            shape = tuple(obs_shapes[k])
            if len(shape) == 3:
                if shape[0] != shape[1] or shape[2] != 3:
                    raise ValueError(f"image key {k!r} must be square HxWx3, got {shape}")
                self.encoders[k] = ImageEncoder(shape[0], image_kind, image_features, norm, bf16)
                self.dims[k] = image_features
            elif len(shape) == 1:
                self.encoders[k] = VectorEncoder(shape[0], vector_features, norm)
                self.dims[k] = vector_features
            else:
                raise ValueError(f"observation key {k!r} has unsupported shape {shape}")

    def forward(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: self.encoders[k](obs[k]) for k in self.keys}

    def dim(self, keys) -> int:
        return sum(self.dims[k] for k in keys)

    @staticmethod
    def concat(features: dict[str, torch.Tensor], keys) -> torch.Tensor:
        return torch.cat([features[k] for k in sorted(keys)], dim=-1)


# ----------------------------------------------------------------------------- ensembles
Members = int | torch.Tensor | None  # all members, the first n, or these indices


def pick(t: torch.Tensor | None, members: Members) -> torch.Tensor | None:
    """The rows of a per-member tensor (M, ...) that `members` names."""
    if t is None or members is None:
        return t
    return t[:members] if isinstance(members, int) else t.index_select(0, members)


class EnsembleLinear(nn.Module):
    """M independent Linear layers applied at once: x (M, B, in) or (B, in) -> (M, B, out)."""

    def __init__(self, members: int, in_dim: int, out_dim: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)
        self.weight = nn.Parameter(torch.empty(members, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members, 1, out_dim).uniform_(-bound, bound))
        self.matmul_dtype: torch.dtype | None = None  # None: the parameters' dtype (`set_matmul_dtype`)

    def forward(self, x: torch.Tensor, members: Members = None) -> torch.Tensor:
        """`members`: only those members (their outputs are the same as in a full call)."""
        w, b = pick(self.weight, members), pick(self.bias, members)
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(w.shape[0], -1, -1)
        if self.matmul_dtype is not None and self.matmul_dtype != x.dtype:
            return _LowPrecisionBmm.apply(x, w, b, self.matmul_dtype)
        return torch.baddbmm(b, x, w)


def _native_bf16_cpu() -> bool:
    """Whether this CPU has a bfloat16 matmul kernel (AVX-512 BF16 or AMX); without one torch's bf16 bmm
    is ~87x slower than float32 (an AVX2 EPYC, docs/design.md §7)."""
    cpu = torch.cpu
    return any(getattr(cpu, f, lambda: True)() for f in ("_is_avx512_bf16_supported", "_is_amx_tile_supported"))


NATIVE_BF16_CPU = _native_bf16_cpu()


def has_bf16_kernel(device: torch.device | str) -> bool:
    """Whether bfloat16 math runs at its own rate on `device`: any GPU, a CPU only with `NATIVE_BF16_CPU`."""
    return torch.device(device).type != "cpu" or NATIVE_BF16_CPU


def low_bmm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a @ b for a, b already rounded to a low dtype, the result in it: the native kernel where there is
    one; on a CPU without (`NATIVE_BF16_CPU`), float32 products of the same rounded inputs, rounded to the
    low dtype: the kernel's outputs but for the order of the sums (docs/design.md §7), at float32's cost."""
    if has_bf16_kernel(a.device):
        return torch.bmm(a, b)
    return torch.bmm(a.float(), b.float()).to(a.dtype)


class _LowPrecisionBmm(torch.autograd.Function):
    """x @ w + b with x, w (and, in the backward, the output's gradient) rounded to a lower dtype and
    each product returned in x's dtype: the forward and both backward matmuls at the low dtype's rate.
    The backward multiplies by a contiguous transposed copy of w (a transposed operand runs at half the
    rate here)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, low: torch.dtype) -> torch.Tensor:
        xl, wl = x.to(low), w.to(low)
        ctx.save_for_backward(xl, wl)
        ctx.out_dtype = x.dtype
        return low_bmm(xl, wl).to(x.dtype).add_(b)

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        xl, wl = ctx.saved_tensors
        gl, dt = g.to(xl.dtype), ctx.out_dtype
        dx = low_bmm(gl, wl.transpose(1, 2).contiguous()).to(dt) if ctx.needs_input_grad[0] else None
        dw = low_bmm(xl.transpose(1, 2), gl).to(dt) if ctx.needs_input_grad[1] else None
        db = g.sum(1, keepdim=True) if ctx.needs_input_grad[2] else None
        return dx, dw, db, None


class _EnsembleRMSNorm(torch.autograd.Function):
    """y = x r w with r = rsqrt(mean(x^2) + eps) per row and a weight (M, 1, D) per member, with its
    backward written out: dx = r (g w - x_hat mean(g w x_hat)), dw = sum over rows of g x_hat. The same
    gradients as autograd's through `F.rms_norm(x) * w` (to float rounding), in half the passes over
    (M, B, D) on CPU (benchmarks/learner_throughput.py)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, w: torch.Tensor, eps: float) -> torch.Tensor:
        r = torch.rsqrt(torch.linalg.vecdot(x, x).div_(x.shape[-1]).add_(eps)).unsqueeze(-1)
        x_hat = x * r
        ctx.save_for_backward(x_hat, r, w)
        return x_hat * w

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        x_hat, r, w = ctx.saved_tensors
        gw = g * w
        s = torch.linalg.vecdot(gw, x_hat).div_(x_hat.shape[-1]).unsqueeze(-1)
        dx = torch.addcmul(gw, x_hat, s, value=-1).mul_(r) if ctx.needs_input_grad[0] else None
        dw = None
        if ctx.needs_input_grad[1]:
            dw = torch.linalg.vecdot(g.transpose(1, 2), x_hat.transpose(1, 2)).unsqueeze(1)
        return dx, dw, None


class EnsembleNorm(nn.Module):
    """RMSNorm / LayerNorm over the last axis with a separate affine scale (and shift) per member."""

    def __init__(self, members: int, dim: int, kind: str):
        super().__init__()
        if kind not in ("rms", "layer", "none"):
            raise ValueError(f"norm must be 'rms', 'layer' or 'none', got {kind!r}")
        self.kind = kind
        self.weight = nn.Parameter(torch.ones(members, 1, dim)) if kind != "none" else None
        self.bias = nn.Parameter(torch.zeros(members, 1, dim)) if kind == "layer" else None

    def forward(self, x: torch.Tensor, members: Members = None) -> torch.Tensor:
        if self.kind == "none":
            return x
        if self.kind == "rms":  # x * rsqrt(mean(x^2) + eps) * weight
            w = pick(self.weight, members)
            if x.device.type == "cpu" and x.dtype == w.dtype and torch.is_grad_enabled():
                return _EnsembleRMSNorm.apply(x, w, 1e-6)
            return F.rms_norm(x, x.shape[-1:], eps=1e-6) * w  # the normalization in one fused kernel
        return F.layer_norm(x, x.shape[-1:], eps=1e-5) * pick(self.weight, members) + pick(self.bias, members)


class EnsembleMLP(nn.Module):
    """M MLPs (Linear -> Norm -> tanh) x 2 -> Linear, with an optional per-member input mask."""

    def __init__(
        self, members: int, in_dim: int, hidden: int, out_dim: int, norm: str, input_mask: torch.Tensor | None = None
    ):
        super().__init__()
        self.l1 = EnsembleLinear(members, in_dim, hidden)
        self.n1 = EnsembleNorm(members, hidden, norm)
        self.l2 = EnsembleLinear(members, hidden, hidden)
        self.n2 = EnsembleNorm(members, hidden, norm)
        self.out = EnsembleLinear(members, hidden, out_dim)
        self.register_buffer("input_mask", input_mask if input_mask is not None else torch.ones(members, 1, in_dim))
        self.masked = input_mask is not None  # an all-ones mask is skipped (x * 1 == x)

    def forward(self, x: torch.Tensor, members: Members = None) -> torch.Tensor:
        """(M, B, out), or (m, B, out) for the m members `members` names (the first m, or those indices)."""
        if self.masked:  # (M, B, in); else l1 broadcasts x (B, in) to every member
            x = x.unsqueeze(0) * pick(self.input_mask, members)
        x = tanh(self.n1(self.l1(x, members), members))
        x = tanh(self.n2(self.l2(x, members), members))
        return self.out(x, members)


MATMUL_DTYPES = {"float32": None, "bfloat16": torch.bfloat16}


def set_matmul_dtype(module: nn.Module, name: str) -> None:
    """The hidden layers' matmuls of every `EnsembleMLP` in `module` in `name` (docs/design.md §7):
    "bfloat16" rounds their inputs (activations, weights; gradients in the backward) to bfloat16 and
    returns the products in float32, ~5x the float32 matmul rate on an AVX-512 BF16 CPU (and tensor
    cores on a GPU; on a CPU without a bf16 kernel, `low_bmm`'s float32 fallback). Parameters, the
    optimizer, normalization, activations and each MLP's output layer (the values themselves) stay
    float32. "float32": torch's float32 matmuls."""
    if name not in MATMUL_DTYPES:
        raise ValueError(f"critic matmul dtype must be one of {sorted(MATMUL_DTYPES)}, got {name!r}")
    for m in module.modules():
        if isinstance(m, EnsembleMLP):
            m.l1.matmul_dtype = m.l2.matmul_dtype = MATMUL_DTYPES[name]


class Critic(nn.Module):
    """Heads x ensemble members on [z, a_c], each with `num_outputs` values (DESIGN §3.1, §4).

    forward(z, a_c) -> (heads, E, B, num_outputs). HARC: heads (task, grasp), 3 outputs (one per
    gripper action); HIL-SERL's arm critic: one head, 1 output. `shared_trunk`: each member is one MLP
    whose last layer gives every head's outputs ("one value head for each reward component while
    sharing a common feature extraction trunk", the paper), instead of one MLP per head and member.
    """

    def __init__(
        self,
        feature_dim: int,
        action_dim: int,
        heads: tuple[str, ...],
        ensemble: int,
        hidden: int,
        num_outputs: int,
        norm: str,
        head_feature_masks: dict[str, torch.Tensor] | None = None,
        shared_trunk: bool = False,
    ):
        super().__init__()
        self.heads, self.ensemble, self.num_outputs = tuple(heads), ensemble, num_outputs
        self.shared_trunk = shared_trunk
        in_dim = feature_dim + action_dim
        if shared_trunk:
            if head_feature_masks:
                raise ValueError("heads on a shared trunk see the same features: no per-head feature masks")
            self.net = EnsembleMLP(ensemble, in_dim, hidden, len(self.heads) * num_outputs, norm)
            return
        mask = None  # every head sees every feature
        if head_feature_masks:
            mask = torch.ones(len(heads) * ensemble, 1, in_dim)
            for h, name in enumerate(heads):
                if name in head_feature_masks:
                    mask[h * ensemble : (h + 1) * ensemble, 0, :feature_dim] = head_feature_masks[name]
        self.net = EnsembleMLP(len(heads) * ensemble, in_dim, hidden, num_outputs, norm, mask)

    def forward(
        self, z: torch.Tensor, a_c: torch.Tensor, num_heads: int | None = None, members: torch.Tensor | None = None
    ) -> torch.Tensor:
        """`num_heads`: evaluate only the first that many heads (e.g. the task head alone, when the others
        carry a weight of 0 in an objective: the same values, without their cost). `members`: only these
        ensemble members of each head, (H, len(members), B, n): the same values as a full call's at those
        members (the critic target's random subset, DESIGN §3.6)."""
        heads = len(self.heads) if num_heads is None else num_heads
        x = torch.cat([z, a_c], dim=-1)
        e = self.ensemble if members is None else members.numel()
        if self.shared_trunk:  # (E, B, H * n) -> (H, E, B, n); the trunk is computed for every head anyway
            q = self.net(x, members).reshape(e, z.shape[0], len(self.heads), self.num_outputs)
            return q.permute(2, 0, 1, 3)[:heads]
        if members is not None:  # row h * E + i of the MLP stack is head h's member i
            rows = (torch.arange(heads, device=members.device)[:, None] * self.ensemble + members).reshape(-1)
            q = self.net(x, rows)
        else:
            q = self.net(x, None if num_heads is None else heads * self.ensemble)
        return q.reshape(heads, e, z.shape[0], self.num_outputs)


# ----------------------------------------------------------------------------- actors
class ArmActor(nn.Module):
    """MLP(256, 256) -> tanh-squashed Gaussian over the 6-D arm action (DESIGN §3.1)."""

    def __init__(self, in_dim: int, action_dim: int, hidden: int, norm: str, log_std_min: float, log_std_max: float):
        super().__init__()
        self.net = mlp(in_dim, hidden, 2 * action_dim, norm)
        self.log_std_min, self.log_std_max = log_std_min, log_std_max

    def distribution(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net(x).chunk(2, dim=-1)
        return mean, log_std.clamp(self.log_std_min, self.log_std_max)

    def sample(
        self, x: torch.Tensor, deterministic: bool = False, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised action in (-1, 1) and its log-probability (with the tanh correction)."""
        mean, log_std = self.distribution(x)
        if deterministic:
            return torch.tanh(mean), torch.zeros(mean.shape[:-1], device=mean.device)
        std = log_std.exp()
        noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        u = mean + std * noise
        log_prob = (-0.5 * ((u - mean) / std).pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), log_prob


class GripperActor(nn.Module):
    """MLP(256, 256) -> 3 logits; pi_d = softmax (DESIGN §3.1)."""

    def __init__(self, in_dim: int, hidden: int, norm: str, num_actions: int = 3):
        super().__init__()
        self.net = mlp(in_dim, hidden, num_actions, norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Temperature(nn.Module):
    """alpha = softplus(p), initialised to `init` (DESIGN §3.1)."""

    def __init__(self, init: float):
        super().__init__()
        self.raw = nn.Parameter(torch.tensor(math.log(math.expm1(init))))

    def forward(self) -> torch.Tensor:
        return F.softplus(self.raw)
