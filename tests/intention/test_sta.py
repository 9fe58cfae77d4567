"""S-TA: shapes, masking and the attention weights of eq. (1)–(4)."""

from __future__ import annotations

import pytest
import torch

from socialrow.intention.features import FEATURE_DIM, N_REGIONS
from socialrow.intention.sta import STA, STAConfig, masked_softmax


def _inputs(b: int = 4, t: int = 12, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(b, t, N_REGIONS, FEATURE_DIM, generator=g)
    mask = torch.rand(b, t, N_REGIONS, generator=g) < 0.5
    mask[0, 3] = False  # one step with no region at all
    mask[1] = True
    return x, mask


def _model(t: int = 12) -> STA:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        return STA(STAConfig(lookback_steps=t, hidden=16, attention_dim=8)).eval()


def test_shapes_and_weights_sum_to_one() -> None:
    x, mask = _inputs()
    out = _model().attention(x, mask)
    assert out.logits.shape == (4, 3)
    assert out.spatial.shape == (4, 12, N_REGIONS) and out.temporal.shape == (4, 12)
    sums = out.spatial.sum(-1)
    present = mask.any(-1)
    torch.testing.assert_close(sums[present], torch.ones(int(present.sum())))
    assert (sums[~present] == 0).all()  # the all-absent step: no weight, no NaN
    torch.testing.assert_close(out.temporal.sum(-1), torch.ones(4))
    assert torch.isfinite(out.logits).all() and (out.temporal > 0).all()


def test_absent_regions_get_no_weight_and_do_not_matter() -> None:
    x, mask = _inputs()
    model = _model()
    out = model.attention(x, mask)
    assert (out.spatial[~mask] == 0).all()
    changed = x.clone()
    changed[~mask] = 1e3  # whatever an absent region holds is ignored
    torch.testing.assert_close(model(changed, mask), out.logits)
    changed[mask] += 1.0  # a present region does matter
    assert not torch.allclose(model(changed, mask), out.logits)


def test_mask_defaults_to_the_presence_channel() -> None:
    x, mask = _inputs()
    x[..., 0] = mask.float()
    model = _model()
    torch.testing.assert_close(model(x), model(x, mask))


def test_hidden_state_steers_the_spatial_attention() -> None:
    # identical region vectors at the last step, different histories → different α_T
    x, _ = _inputs(b=2)
    x[1, :-1] = x[0, :-1] + 2.0
    x[1, -1] = x[0, -1]
    mask = torch.ones(2, 12, N_REGIONS, dtype=torch.bool)
    alpha = _model().attention(x, mask).spatial[:, -1]
    assert not torch.allclose(alpha[0], alpha[1])


def test_gradients_are_finite_with_all_absent_steps() -> None:
    x, mask = _inputs()
    mask[2] = False  # a whole window without any region
    model = _model().train()
    model(x, mask).sum().backward()
    for p in model.parameters():
        assert p.grad is None or torch.isfinite(p.grad).all()


def test_partial_windows_and_bad_shapes() -> None:
    x, mask = _inputs(t=5)
    out = _model(t=12).attention(x, mask)  # shorter than T: the last 5 temporal queries
    assert out.temporal.shape == (4, 5)
    with pytest.raises(ValueError, match="window length"):
        _model(t=3)(x, mask)
    with pytest.raises(ValueError, match="x must be"):
        _model()(x[..., :5])
    with pytest.raises(ValueError, match="mask must be"):
        _model()(x, mask[:, :2])


def test_masked_softmax_rows() -> None:
    scores = torch.tensor([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    mask = torch.tensor([[True, False, True], [False, False, False]])
    out = masked_softmax(scores, mask)
    assert out[0, 1] == 0 and out[0].sum() == pytest.approx(1.0)
    assert (out[1] == 0).all()
