"""Chapter 2 — the basic model: a transformer encoder trained by behavioural cloning (paper Sec. IV.B).

The basic model maps the 259-d state s to the initial policy ã = [v_f, d_f] (target speed m/s and
road-frame lateral target m, reached after T_c = 2 s). Once trained it is *frozen*: the chapter-3 SAC
wrapper calls :meth:`BasicModel.predict` every decision step.

Tokenisation (our choice; the paper only says "a 1-D sequence of token embeddings"): the state
X = [S_ego (M=9), S_navi (N=10), S_lidar (O=240)] becomes T = 28 tokens of width d_model

| token | count | features per token | embedding |
|---|---|---|---|
| readout ``[CLS]`` | 1 | – (a learned vector) | its output feeds the regression head |
| ego | 1 | the 9 ego features | Linear(9, d) |
| navigation | 2 | 5 features each (S_navi split in two halves) | shared Linear(5, d) |
| lidar sector | 24 | 10 consecutive lidar values (one 1/24 sector) | shared Linear(10, d) |

plus a learned type embedding (readout / ego / navi / lidar) and a learned position embedding per token
index (so sector k knows where it points). The encoder is exactly the paper's pre-LN form (Eq. MSA):

    z'_ℓ = MSA(LN(z_{ℓ−1})) + z_{ℓ−1},   z_ℓ = MLP(LN(z'_ℓ)) + z'_ℓ,   ℓ = 1..L,   y = LN(z_L)

with multi-head scaled dot-product attention Θ = softmax(QKᵀ/√d_k) V (Eq. QKA), written out here in
:func:`scaled_dot_product_attention` (checked against ``torch.nn.functional.scaled_dot_product_attention``
in the tests). The head reads y at the readout token and outputs the *normalised* label; the
normalisation statistics (label mean / std) are buffers of the model and are copied into the JSON.

:class:`MLPModel` is the plain fully connected baseline on the same data (chapter's comparison).

Files: ``data/models/basic_model.pt`` (``state_dict``) + ``basic_model.json`` (config, statistics,
training command, seed, data sha256, metrics, curves); same for ``mlp_model``. Load with
:func:`load_basic_model` (``torch.load(weights_only=True)`` after a sha256 check). Training by behavioural
cloning, the checkpoint writer and ``train-bc``: :mod:`selfevo_lite.bc.bc_training`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from selfevo_lite import manifest, paths
from selfevo_lite.bc import demos
from selfevo_lite.config import UserError, check, finite, from_dict
from selfevo_lite.sim.state import EGO_FEATURES

OBS_DIM = demos.OBS_DIM
EGO_DIM, NAVI_DIM, LIDAR_DIM = 9, 10, 240
DEFAULT_PATHS = {"transformer": paths.MODELS / "basic_model.pt", "mlp": paths.MODELS / "mlp_model.pt"}
#: The ego features that echo the driver's own commands: wheel angle, yaw rate, last acceleration and
#: last steering command (``train-bc --neutral-features action_history`` hides them). In closed loop the
#: last command is the RHO's, and a model that leans on it asks for the speed the car already has
#: (chapter 2, the copycat check).
ACTION_HISTORY: tuple[str, ...] = ("steering", "yaw_rate", "last_accel", "last_steer")


class CheckpointError(UserError):
    """A model checkpoint is missing, truncated, corrupted or does not match its JSON (names the file)."""


# ------------------------------------------------------------------------------------------- config
@dataclass
class BasicModelConfig:
    """Architecture of the basic model.

    | field | meaning |
    |---|---|
    | kind | ``"transformer"`` (the paper's) or ``"mlp"`` (baseline) |
    | d_model | token width d (transformer) |
    | n_heads | attention heads h; d_k = d / h |
    | n_layers | encoder blocks L |
    | mlp_ratio | hidden width of each block's MLP = mlp_ratio · d |
    | n_lidar_tokens | lidar sectors (240 must divide evenly) |
    | n_navi_tokens | navigation tokens (10 must divide evenly) |
    | mlp_hidden | hidden layer widths of the MLP baseline |
    | dropout | dropout probability inside the blocks / MLP (0 = none) |
    | neutral_features | names of ego features (``state.EGO_FEATURES``) the model never sees: set to 0.5
      (their "zero" value) at the input — e.g. the action history, against the copycat shortcut |
    """

    kind: str = "transformer"
    d_model: int = 64
    n_heads: int = 4
    n_layers: int = 2
    mlp_ratio: float = 2.0
    n_lidar_tokens: int = 24
    n_navi_tokens: int = 2
    mlp_hidden: tuple[int, ...] = (256, 256)
    dropout: float = 0.0
    neutral_features: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = type(self).__name__
        self.neutral_features = tuple(self.neutral_features)
        bad = [f for f in self.neutral_features if f not in EGO_FEATURES]
        check(not bad, n, "neutral_features", self.neutral_features, f"names from {EGO_FEATURES}")
        check(self.kind in ("transformer", "mlp"), n, "kind", self.kind, "'transformer' or 'mlp'")
        for f in ("d_model", "n_heads", "n_layers", "n_lidar_tokens", "n_navi_tokens"):
            v = getattr(self, f)
            check(isinstance(v, int) and not isinstance(v, bool) and v >= 1, n, f, v, "an integer >= 1")
        check(self.d_model % self.n_heads == 0, n, "d_model", self.d_model, f"a multiple of n_heads={self.n_heads}")
        check(LIDAR_DIM % self.n_lidar_tokens == 0, n, "n_lidar_tokens", self.n_lidar_tokens, "a divisor of 240")
        check(NAVI_DIM % self.n_navi_tokens == 0, n, "n_navi_tokens", self.n_navi_tokens, "a divisor of 10")
        check(finite(self.mlp_ratio) and self.mlp_ratio > 0, n, "mlp_ratio", self.mlp_ratio, "a positive number")
        check(finite(self.dropout) and 0 <= self.dropout < 1, n, "dropout", self.dropout, "a number in [0, 1)")
        self.mlp_hidden = tuple(self.mlp_hidden)
        check(len(self.mlp_hidden) >= 1 and all(isinstance(h, int) and h >= 1 for h in self.mlp_hidden),
              n, "mlp_hidden", self.mlp_hidden, "a non-empty list of positive integers")

    @property
    def n_tokens(self) -> int:
        """Sequence length T = 1 readout + 1 ego + navi + lidar tokens."""
        return 2 + self.n_navi_tokens + self.n_lidar_tokens


# ---------------------------------------------------------------------------------------- attention
def scaled_dot_product_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor
                                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Θ = softmax(Q Kᵀ / √d_k) V (paper Eq. QKA).

    Args: q (..., T_q, d_k), k (..., T_k, d_k), v (..., T_k, d_v).
    Returns: (Θ (..., T_q, d_v), attention weights (..., T_q, T_k), rows summing to 1).
    """
    d_k = q.shape[-1]
    scores = q @ k.transpose(-2, -1) / math.sqrt(d_k)
    weights = torch.softmax(scores, dim=-1)
    return weights @ v, weights


class MultiHeadSelfAttention(nn.Module):
    """MSA: h heads of :func:`scaled_dot_product_attention` on projections Q = zW_Q, K = zW_K, V = zW_V."""

    def __init__(self, d_model: int, n_heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.n_heads, self.d_k = n_heads, d_model // n_heads
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.out = nn.Linear(d_model, d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z (B, T, d) → (MSA(z) (B, T, d), weights (B, h, T, T))."""
        b, t, d = z.shape
        qkv = self.qkv(z).reshape(b, t, 3, self.n_heads, self.d_k).permute(2, 0, 3, 1, 4)
        theta, w = scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])  # (B, h, T, d_k)
        theta = theta.transpose(1, 2).reshape(b, t, d)                   # concat heads
        return self.drop(self.out(theta)), w


class EncoderBlock(nn.Module):
    """One pre-LN encoder block (paper Eq. MSA, ℓ-th layer)."""

    def __init__(self, d_model: int, n_heads: int, mlp_ratio: float, dropout: float = 0.0) -> None:
        super().__init__()
        hidden = int(round(mlp_ratio * d_model))
        self.ln1 = nn.LayerNorm(d_model)
        self.msa = MultiHeadSelfAttention(d_model, n_heads, dropout)
        self.ln2 = nn.LayerNorm(d_model)
        self.mlp = nn.Sequential(nn.Linear(d_model, hidden), nn.GELU(approximate="tanh"), nn.Dropout(dropout),
                                 nn.Linear(hidden, d_model), nn.Dropout(dropout))

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h, w = self.msa(self.ln1(z))
        z = h + z                        # z'_ℓ = MSA(LN(z_{ℓ−1})) + z_{ℓ−1}
        z = self.mlp(self.ln2(z)) + z    # z_ℓ  = MLP(LN(z'_ℓ)) + z'_ℓ
        return z, w


class Tokenizer(nn.Module):
    """The 259-d state → (B, T, d) tokens: [readout, ego, navi×2, lidar×24] + type + position embeddings."""

    TYPES = ("readout", "ego", "navi", "lidar")

    def __init__(self, cfg: BasicModelConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.n_navi, self.n_lidar = cfg.n_navi_tokens, cfg.n_lidar_tokens
        self.ego = nn.Linear(EGO_DIM, d)
        self.navi = nn.Linear(NAVI_DIM // self.n_navi, d)
        self.lidar = nn.Linear(LIDAR_DIM // self.n_lidar, d)
        self.readout = nn.Parameter(torch.zeros(1, 1, d))
        self.type_emb = nn.Embedding(len(self.TYPES), d)
        self.pos_emb = nn.Parameter(torch.zeros(1, cfg.n_tokens, d))
        nn.init.normal_(self.readout, std=0.02)
        nn.init.normal_(self.pos_emb, std=0.02)
        types = [0, 1] + [2] * self.n_navi + [3] * self.n_lidar
        self.register_buffer("types", torch.tensor(types, dtype=torch.long), persistent=False)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        b = s.shape[0]
        ego = self.ego(s[:, :EGO_DIM]).unsqueeze(1)
        navi = self.navi(s[:, EGO_DIM:EGO_DIM + NAVI_DIM].reshape(b, self.n_navi, -1))
        lidar = self.lidar(s[:, EGO_DIM + NAVI_DIM:].reshape(b, self.n_lidar, -1))
        z = torch.cat([self.readout.expand(b, -1, -1), ego, navi, lidar], dim=1)
        return z + self.type_emb(self.types) + self.pos_emb

    def token_names(self) -> list[str]:
        return (["readout", "ego"] + [f"navi{i}" for i in range(self.n_navi)]
                + [f"lidar{i}" for i in range(self.n_lidar)])


class Normalised(nn.Module):
    """Shared part: label normalisation buffers and the numpy ``predict`` in physical units."""

    cfg: BasicModelConfig

    def _init_stats(self) -> None:
        self.register_buffer("y_mean", torch.zeros(2))
        self.register_buffer("y_std", torch.ones(2))
        self._neutral_idx = [EGO_FEATURES.index(f) for f in self.cfg.neutral_features]

    def _neutralise(self, s: torch.Tensor) -> torch.Tensor:
        """Set the ``neutral_features`` columns of s to 0.5 (no-op when there are none)."""
        if not self._neutral_idx:
            return s
        s = s.clone()
        s[:, self._neutral_idx] = 0.5
        return s

    def set_label_stats(self, mean, std) -> None:
        """Store the label normalisation: ŷ = (ã − mean) / std, per component [v_f, d_f]."""
        std = np.maximum(np.asarray(std, dtype=np.float32), 1e-3)
        self.y_mean.copy_(torch.as_tensor(np.asarray(mean, dtype=np.float32)))
        self.y_std.copy_(torch.as_tensor(std))

    def forward_normalised(self, s: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        """s (B, 259) → ã (B, 2) in physical units [v_f m/s, d_f m]."""
        return self.forward_normalised(s) * self.y_std + self.y_mean

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """ã = [v_f (m/s), d_f (road-frame y, m)] for obs (259,) → (2,) or (B, 259) → (B, 2); float32.

        Runs without gradients; the model stays in whatever mode it is in (loaded models are in eval
        mode with ``requires_grad=False``).
        """
        a = np.asarray(obs, dtype=np.float32)
        single = a.ndim == 1
        if a.shape[-1] != OBS_DIM or a.ndim not in (1, 2):
            raise ValueError(f"predict: obs must have shape (259,) or (B, 259), got {a.shape}")
        with torch.inference_mode():
            out = self.forward(torch.from_numpy(a.reshape(-1, OBS_DIM))).numpy()
        return out[0] if single else out

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters())


class BasicModel(Normalised):
    """The paper's transformer-encoder basic model (see the module docstring)."""

    def __init__(self, cfg: BasicModelConfig | dict | None = None) -> None:
        super().__init__()
        self.cfg = cfg if isinstance(cfg, BasicModelConfig) else from_dict(BasicModelConfig, cfg or {})
        if self.cfg.kind != "transformer":
            raise ValueError(f"BasicModel.kind = {self.cfg.kind!r}: expected 'transformer' (use MLPModel)")
        c = self.cfg
        self.tokenizer = Tokenizer(c)
        self.blocks = nn.ModuleList(EncoderBlock(c.d_model, c.n_heads, c.mlp_ratio, c.dropout)
                                    for _ in range(c.n_layers))
        self.ln_f = nn.LayerNorm(c.d_model)
        self.head = nn.Linear(c.d_model, 2)
        self._init_stats()

    def encode(self, s: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """s (B, 259) → (y = LN(z_L) (B, T, d), per-layer attention weights [(B, h, T, T)] × L)."""
        z = self.tokenizer(self._neutralise(s))
        maps = []
        for blk in self.blocks:
            z, w = blk(z)
            maps.append(w)
        return self.ln_f(z), maps  # y = LN(z_L)

    def forward_normalised(self, s: torch.Tensor) -> torch.Tensor:
        y, _ = self.encode(s)
        return self.head(y[:, 0])

    def attention_maps(self, obs: np.ndarray) -> np.ndarray:
        """Attention weights for one state: (L, h, T, T) numpy; token order ``tokenizer.token_names()``."""
        s = torch.as_tensor(np.asarray(obs, np.float32).reshape(1, OBS_DIM))
        with torch.inference_mode():
            _, maps = self.encode(s)
        return torch.stack([m[0] for m in maps]).numpy()

    @classmethod
    def load(cls, path: str | Path | None = None) -> "BasicModel":
        """Load the shipped (or given) transformer checkpoint, frozen; see :func:`load_basic_model`."""
        m = load_basic_model(path or DEFAULT_PATHS["transformer"])
        if not isinstance(m, cls):
            raise CheckpointError(f"{path}: holds a {m.cfg.kind!r} model, not a transformer")
        return m


class MLPModel(Normalised):
    """Plain fully connected baseline: 259 → hidden … → 2 (ReLU), same normalised output."""

    def __init__(self, cfg: BasicModelConfig | dict | None = None) -> None:
        super().__init__()
        self.cfg = cfg if isinstance(cfg, BasicModelConfig) else from_dict(BasicModelConfig, cfg or {"kind": "mlp"})
        if self.cfg.kind != "mlp":
            raise ValueError(f"MLPModel.kind = {self.cfg.kind!r}: expected 'mlp'")
        layers, w = [], OBS_DIM
        for h in self.cfg.mlp_hidden:
            layers += [nn.Linear(w, h), nn.ReLU(), nn.Dropout(self.cfg.dropout)]
            w = h
        layers.append(nn.Linear(w, 2))
        self.net = nn.Sequential(*layers)
        self._init_stats()

    def forward_normalised(self, s: torch.Tensor) -> torch.Tensor:
        return self.net(self._neutralise(s))


def build_model(cfg: BasicModelConfig | dict) -> Normalised:
    """A fresh model of ``cfg.kind``."""
    cfg = cfg if isinstance(cfg, BasicModelConfig) else from_dict(BasicModelConfig, cfg)
    return BasicModel(cfg) if cfg.kind == "transformer" else MLPModel(cfg)


# ------------------------------------------------------------------------------------------- load
def read_model_json(path: str | Path | None = None) -> dict:
    """The JSON beside a checkpoint (``basic_model.pt`` → ``basic_model.json``)."""
    path = Path(path or DEFAULT_PATHS["transformer"])
    jpath = path.with_suffix(".json")
    if not jpath.exists():
        raise CheckpointError(f"{jpath}: model JSON not found (train with 'python -m selfevo_lite train-bc')")
    try:
        return json.loads(jpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{jpath}: corrupted model JSON ({exc})") from None


def load_basic_model(path: str | Path | None = None, freeze: bool = True) -> Normalised:
    """Load a checkpoint written by :func:`~selfevo_lite.bc.bc_training.save_model` (transformer or MLP, as its JSON says).

    Checks, in order, each failure raising :class:`CheckpointError` naming the file (a ``UserError``, so
    the command line prints it as one line): the ``.pt`` and ``.json`` exist; the ``.pt``'s sha256
    equals the JSON's ``weights_sha256`` and, when listed, ``data/MANIFEST``;
    ``torch.load(weights_only=True)`` succeeds; the state_dict matches the config. With ``freeze`` the
    model is returned in eval mode with ``requires_grad=False`` (how the SAC wrapper uses it).
    """
    path = Path(path or DEFAULT_PATHS["transformer"])
    if not path.exists():
        raise CheckpointError(f"{path}: model checkpoint not found (train it with 'python -m selfevo_lite train-bc')")
    meta = read_model_json(path)
    digest = manifest.sha256_of(path)
    if meta.get("weights_sha256") != digest:
        raise CheckpointError(f"{path}: sha256 {digest[:12]}… differs from {path.with_suffix('.json').name} "
                              f"({str(meta.get('weights_sha256'))[:12]}…): corrupted or truncated checkpoint")
    demos._check_manifest(path, CheckpointError, "model checkpoint")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds on a damaged zip
        raise CheckpointError(f"{path}: corrupted or truncated checkpoint ({type(exc).__name__}: {exc})") from None
    try:
        model = build_model(meta["model_config"])
        model.load_state_dict(state, strict=True)
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise CheckpointError(f"{path}: state_dict does not match its JSON config ({exc})") from None
    model.eval()
    if freeze:
        model.requires_grad_(False)
    model.weights_sha256 = digest  # which model drives: policies trained or evaluated with it record it
    return model


def model_with_sha256(sha256: str, where: Path | None = None) -> Path:
    """The shipped model checkpoint (``data/models/*.pt``) whose sha256 is ``sha256``.

    Raises:
        CheckpointError: none has it (the message lists what is there).
    """
    where = Path(where or paths.MODELS)
    found = sorted(where.glob("*.pt")) if where.is_dir() else []
    for pt in found:
        if manifest.sha256_of(pt) == sha256:
            return pt
    raise CheckpointError(f"{where}: no model checkpoint with sha256 {sha256[:12]}… (there: "
                          f"{', '.join(p.name for p in found) or 'none'}); pass its .pt with --basic-model")
