"""The networks' structure and the shared fit / predict_proba / save / load interface, on real small data."""

import numpy as np
import pytest
import torch

from diagnose import Diagnoser, ModelError
from diagnose import SVMClassifier, TorchClassifier, TrainConfig
from diagnose.models import CNN1D, LSTM, MLP, ArchConfig, ResNet1D, flops_per_window
from diagnose import fit_on_windows, load_windows
from replay import get_fault
from replay import simulate_folder
from replay import SimulationConfig


def test_resnet_has_eight_blocks_with_projection_shortcuts_and_per_block_outputs():
    cfg = ArchConfig(kind="resnet", in_channels=5, length=216)
    net = ResNet1D(cfg).eval()
    assert len(net.blocks) == 8
    widths = [cfg.stem_width, *cfg.widths]
    for i, block in enumerate(net.blocks):
        changes = widths[i] != widths[i + 1] or cfg.strides[i] != 1
        assert (block.downsample is not None) == changes
        assert block.conv1.kernel_size == (3,) and block.conv2.kernel_size == (3,)
    x = torch.randn(4, 5, 216)
    logits, feats = net.features(x)
    assert list(feats) == ["input", *[f"block{i}" for i in range(1, 9)], "output"]
    assert feats["block8"].shape == (4, 128, 14) and logits.shape == (4, 10)
    torch.testing.assert_close(net(x), logits)
    assert 2e6 < flops_per_window(net, cfg) < 2e7  # strided: ~10 MFLOP, not the unstrided ~100


def test_baselines():
    cfg = ArchConfig(kind="cnn", in_channels=3, length=100)
    cnn = CNN1D(cfg)
    assert len(cnn.blocks) == 8 and all(not b.residual and b.downsample is None for b in cnn.blocks)
    lstm = LSTM(ArchConfig(kind="lstm", in_channels=3, length=100))
    assert lstm.lstm.num_layers == 2
    mlp = MLP(ArchConfig(kind="mlp", in_channels=3, length=100))
    for net in (cnn, lstm, mlp):
        assert net(torch.randn(2, 3, 100)).shape == (2, 10)


@pytest.fixture(scope="module")
def small_windows(tmp_path_factory):
    out = tmp_path_factory.mktemp("small")
    faults = [get_fault(f) for f in ("F3", "F9", "F10", "F1")]
    simulate_folder(out, faults, 4, SimulationConfig(duration_s=8.0), seed=5, progress=False)
    return load_windows(out, "multi", window=100, stride=20, progress=False)


@pytest.mark.parametrize("kind", ["resnet", "cnn", "lstm", "mlp", "svm"])
def test_every_model_learns_and_round_trips_through_a_checkpoint(kind, small_windows, tmp_path):
    res = fit_on_windows(small_windows, kind, "multi", "run", TrainConfig(epochs=6, seed=1), progress=False)
    diag = res.diagnoser
    assert diag.metrics["val"]["accuracy"] > 0.7  # four easy classes: far above chance (0.25)
    path = tmp_path / f"{kind}.pt"
    diag.save(path)
    blob = torch.load(path, weights_only=True)  # no arbitrary unpickling
    assert blob["format"] == "jointdiag-checkpoint" and isinstance(blob["meta"], str)
    again = Diagnoser.load(path)
    x = res.windows.x[res.test_idx]
    np.testing.assert_array_equal(again.predict_proba(x), diag.predict_proba(x))
    assert again.window == 100 and again.stride == 20 and again.channels == small_windows.channels
    assert again.data["hashes"] and len(again.data["hashes"]) == len(again.data["files"])
    assert "torch" in again.versions and again.identity == diag.identity
    assert isinstance(again.classifier, SVMClassifier if kind == "svm" else TorchClassifier)


def test_training_is_repeatable_with_a_seed(small_windows):
    a = fit_on_windows(small_windows, "resnet", "multi", "run", TrainConfig(epochs=2, seed=7), progress=False)
    b = fit_on_windows(small_windows, "resnet", "multi", "run", TrainConfig(epochs=2, seed=7), progress=False)
    ha, hb = a.diagnoser.classifier.history, b.diagnoser.classifier.history
    assert [r["train_loss"] for r in ha] == [r["train_loss"] for r in hb]
    for (k, va), vb in zip(a.diagnoser.classifier.net.state_dict().items(), b.diagnoser.classifier.net.state_dict().values()):
        assert torch.equal(va, vb), k


def test_bad_checkpoints(tmp_path, small_windows):
    with pytest.raises(ModelError, match="no such model file"):
        Diagnoser.load(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ModelError, match="not a readable jointdiag checkpoint"):
        Diagnoser.load(junk)
    res = fit_on_windows(small_windows, "mlp", "multi", "run", TrainConfig(epochs=1), progress=False)
    good = tmp_path / "good.pt"
    res.diagnoser.save(good)
    blob = torch.load(good, weights_only=True)
    blob["format_version"] = 99
    old = tmp_path / "old.pt"
    torch.save(blob, old)
    with pytest.raises(ModelError, match="from another version"):
        Diagnoser.load(old)
    with pytest.raises(ModelError, match="trained on a window of 100 samples, not 128"):
        Diagnoser.load(good).check_windows(window=128)


@pytest.mark.parametrize("kind", ["resnet", "svm"])
def test_the_classifier_contract(kind, small_windows):
    """fit -> self with the history on an attribute, predict, score = accuracy, no global side effects."""
    import warnings

    from diagnose import ArchConfig, Classifier, make_classifier

    ws = small_windows.windows(lambda r: None)
    x, y = ws.x, ws.y
    x = (x - x.mean((0, 2), keepdims=True)) / (x.std((0, 2), keepdims=True) + 1e-6)
    arch = ArchConfig(kind=kind, in_channels=x.shape[1], length=x.shape[2])
    make_classifier(kind, arch, TrainConfig(epochs=1)).fit(x[::5], y[::5], progress=False)  # imports done
    torch.manual_seed(123)
    before = torch.get_rng_state()
    filters = list(warnings.filters)
    clf = make_classifier(kind, arch, TrainConfig(epochs=2, seed=3))
    assert torch.equal(torch.get_rng_state(), before) and warnings.filters == filters  # the constructor
    assert isinstance(clf, Classifier)
    assert clf.fit(x, y, x, y, progress=False) is clf
    assert torch.equal(torch.get_rng_state(), before) and warnings.filters == filters  # and fit
    assert len(clf.history) >= 1 and {"epoch", "val_acc", "seconds"} <= set(clf.history[0])
    pred = clf.predict(x)
    assert pred.shape == (len(y),) and np.array_equal(pred, clf.predict_proba(x).argmax(1))
    assert clf.score(x, y) == pytest.approx(float((pred == y).mean()))
