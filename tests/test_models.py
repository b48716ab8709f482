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


@pytest.mark.parametrize("kind", ["resnet", "cnn"])
def test_the_inference_copy_gives_the_trained_networks_outputs(kind):
    """BN folded into the convolutions, Conv2d 1 x k in channels-last: the same logits and views."""
    from diagnose.models import FoldedConvNet, build_network, inference_network

    cfg = ArchConfig(kind=kind, in_channels=5, length=100)
    torch.manual_seed(0)
    net = build_network(cfg)
    net.train()
    with torch.no_grad():  # BN statistics and weights away from their initial 0 / 1
        for _ in range(3):
            net(torch.randn(32, 5, 100) * 2 + 1)
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    fast = inference_network(net)
    assert isinstance(fast, FoldedConvNet) and not net.training
    x = torch.randn(7, 5, 100)
    with torch.no_grad():
        logits, feats = net.features(x)
        fast_logits, fast_feats = fast.features(x)
    assert list(fast_feats) == list(feats)
    torch.testing.assert_close(fast_logits, logits, atol=1e-4, rtol=1e-4)
    for k in feats:
        assert fast_feats[k].shape == feats[k].shape, k
        torch.testing.assert_close(fast_feats[k], feats[k], atol=1e-4, rtol=1e-4)


def test_precision_is_kept_in_the_checkpoint_and_chosen_at_load(small_windows, tmp_path):
    from replay import ConfigError

    res = fit_on_windows(small_windows, "resnet", "multi", "run", TrainConfig(epochs=4, seed=2), progress=False)
    diag = res.diagnoser
    assert diag.classifier.precision == "fp32"
    x = res.windows.x[res.test_idx]
    fp32 = diag.predict_proba(x)
    path = tmp_path / "m.pt"
    diag.save(path)
    bf16 = Diagnoser.load(path, precision="bf16")
    assert bf16.classifier.precision == "bf16" and Diagnoser.load(path).classifier.precision == "fp32"
    p = bf16.predict_proba(x)
    assert p.dtype == np.float32 and not np.array_equal(p, fp32)  # it did run in bfloat16
    assert np.abs(p - fp32).max() < 0.05 and (p.argmax(1) == fp32.argmax(1)).mean() >= 0.99
    proba, feats = bf16.classifier.features(bf16.preprocess(x))
    assert {"block1", "block8", "output"} <= set(feats) and np.abs(proba - p).max() < 1e-5
    bf16.save(path)
    assert Diagnoser.load(path).classifier.precision == "bf16"  # recorded in the checkpoint
    with pytest.raises(ConfigError, match="unknown precision 'fp16'"):
        Diagnoser.load(path, precision="fp16")
