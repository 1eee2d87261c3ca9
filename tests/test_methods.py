"""The paper's baselines as methods: Adapted DLow and the STPOTR-style predictor.

Shapes, overfitting a batch through each method's own training step, checkpoint round trips,
resume across DLow's stage boundary, and the "not applicable" metrics of a deterministic model.
"""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import torch

from dmmgan.checkpoint import load_checkpoint
from dmmgan.config import ConfigError, RunConfig
from dmmgan.dlow import DLow, DLowConfig
from dmmgan.evaluate import evaluate, format_table
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.stpotr import STPOTR, STPOTRConfig
from dmmgan.train import STEPS, build_trainer, make_batch, train, vae_steps
from dmmgan.windows import make_windows


pytestmark = pytest.mark.usefixtures("single_thread")


TINY_DLOW = dict(encoder_hidden=16, decoder_hidden=16, latent_dim=4, mlp_hidden=16)
TINY_STPOTR = dict(d_model=16, joint_dim=4, num_heads=2, num_layers=1, feedforward_dim=16,
                   hip_d_model=8, dropout=0.0)
SIZES = dict(num_joints=5, observed_frames=3, predicted_frames=4)


def _observed(batch: int, joints: int = 5, frames: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(0)
    return (torch.randn(batch, frames, (joints - 1) * 3, generator=generator),
            torch.randn(batch, frames, 3, generator=generator))


@pytest.mark.parametrize("predict_hip", [True, False])
def test_dlow_shapes_and_pose_only_hip(predict_hip: bool) -> None:
    torch.manual_seed(0)
    model = DLow(DLowConfig(**TINY_DLOW, **SIZES, num_samples=6, predict_hip=predict_hip))
    obs_pose, obs_hip = _observed(2)
    pose, hip = model(obs_pose, obs_hip)
    assert pose.shape == (2, 6, 4, 12) and hip.shape == (2, 6, 4, 3)
    assert model.config.frame_dim == 12 + 3 * predict_hip
    if not predict_hip:  # the hip stays at the last observed position
        assert torch.equal(hip, obs_hip[:, None, -1:].expand(-1, 6, 4, -1))
    # One Gaussian per history, K different codes: the K futures differ, and the same noise
    # gives the same futures.
    noise = torch.randn(2, 4)
    first, _ = model(obs_pose, obs_hip, noise)
    second, _ = model(obs_pose, obs_hip, noise)
    assert torch.equal(first, second)
    assert (first[:, 0] - first[:, 1]).abs().max() > 0
    with pytest.raises(ValueError, match="observed_pose must have shape"):
        model(obs_pose[:, :2], obs_hip)


def test_stpotr_shapes_and_one_pass() -> None:
    torch.manual_seed(0)
    config = STPOTRConfig(**TINY_STPOTR, **SIZES)
    model = STPOTR(config).eval()
    obs_pose, obs_hip = _observed(3)
    pose, hip = model(obs_pose, obs_hip)
    assert config.num_samples == 1
    assert pose.shape == (3, 1, 4, 12) and hip.shape == (3, 1, 4, 3)
    # Each batch item is predicted independently, all future frames in one pass.
    single, single_hip = model(obs_pose[1:2], obs_hip[1:2])
    torch.testing.assert_close(single, pose[1:2])
    torch.testing.assert_close(single_hip, hip[1:2])
    with pytest.raises(ValueError, match="observed_hip must have shape"):
        model(obs_pose, obs_hip[:2])


@pytest.mark.parametrize("overrides, message", [
    ({"vae_fraction": 1.0}, "vae_fraction"),
    ({"latent_dim": 0}, "latent_dim"),
    ({"diversity_scale": 0.0}, "diversity_scale"),
])
def test_dlow_config_validation(overrides: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DLowConfig(**overrides)


def test_configs_pick_the_method_table(tmp_path) -> None:
    assert isinstance(RunConfig.load(None, method="dlow").model, DLowConfig)
    assert isinstance(RunConfig.load(None, method="stpotr").model, STPOTRConfig)
    path = tmp_path / "run.toml"
    path.write_text('[train]\nmethod = "stpotr"\n[model]\nhip_weight = 2.0\n')
    assert RunConfig.from_file(path).model.hip_weight == 2.0
    # A DMMGAN key is unknown to DLow; DMMGAN's ablations are not DLow's.
    path.write_text('[model]\ngru_hidden = 8\n')
    with pytest.raises(ConfigError, match="unknown key"):
        RunConfig.load(path, method="dlow")
    with pytest.raises(ConfigError, match="no variants"):
        RunConfig.load(None, method="dlow", variant="mmgan")
    with pytest.raises(ConfigError, match="unknown method"):
        RunConfig.load(None, method="vae")
    with pytest.raises(ConfigError, match="set by the protocol"):
        RunConfig.from_dict({"train": {"method": "dlow"}, "model": {"num_samples": 3}})


def _tiny_run_config(method: str, steps: int) -> RunConfig:
    model = TINY_DLOW if method == "dlow" else TINY_STPOTR
    return RunConfig.from_dict({"model": model, "train": {
        "method": method, "steps": steps, "batch_size": 8, "log_every": 1, "validate_every": 4,
        "checkpoint_every": 2, "num_threads": 1, "learning_rate": 3e-3}})


@pytest.mark.parametrize("method", ["dlow", "stpotr"])
def test_each_method_overfits_one_batch(method: str, synthetic_archive) -> None:
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    trainer = build_trainer(_tiny_run_config(method, steps=400), protocol, synthetic_archive, windows)
    batch = make_batch(trainer, windows)
    step = STEPS[method]
    boundary = vae_steps(trainer) if method == "dlow" else trainer.config.train.steps
    key = "reconstruction" if method == "dlow" else "pose"
    history = []
    for trainer.state.step in range(trainer.config.train.steps):
        if trainer.state.step == boundary:  # DLow's sampler stage starts
            history.append(None)
        history.append(step(trainer, batch)[key])
    if method == "dlow":
        cvae, sampler = history[:history.index(None)], history[history.index(None) + 1:]
        assert cvae[-1] < 0.1 * cvae[0], (cvae[0], cvae[-1])
        # The sampler only moves the codes of a frozen decoder, against the diversity term.
        assert sampler[-1] < 0.85 * sampler[0], (sampler[0], sampler[-1])
    else:
        assert history[-1] < 0.2 * history[0], (history[0], history[-1])


@pytest.mark.parametrize("method", ["dlow", "stpotr"])
def test_checkpoint_round_trip(method: str, tmp_path, synthetic_archive) -> None:
    best = train(_tiny_run_config(method, steps=6), archive=synthetic_archive,
                 protocol=get_protocol("dmmgan"), out=tmp_path / "run", progress=False)
    content = load_checkpoint(best)
    assert content["kind"] == method and content["config"]["train"]["method"] == method
    predictor, again = Predictor.from_checkpoint(best), Predictor.from_checkpoint(best)
    history = synthetic_archive.sequences["S9/Walking 1"][:25:5]
    samples = 10 if method == "dlow" else 1
    torch.manual_seed(3)  # DLow draws its Gaussian from torch's global generator
    first = predictor(history)
    torch.manual_seed(3)
    second = again(history)
    assert first.joints.shape == (samples, 20, 17, 3)
    np.testing.assert_array_equal(first.joints, second.joints)
    saved = RunConfig.from_file(tmp_path / "run" / "config.toml")
    assert saved.train.method == method and saved.model == RunConfig.from_resolved(content["config"]).model


def test_dlow_resume_across_the_stage_boundary(tmp_path, synthetic_archive, monkeypatch) -> None:
    protocol = get_protocol("dmmgan")
    reference = tmp_path / "reference"
    train(_tiny_run_config("dlow", steps=8), archive=synthetic_archive, protocol=protocol,
          out=reference, progress=False)
    # Interrupted during step 4, inside the CVAE stage (4 of 8 steps), after the checkpoint of
    # step 2; then resumed to the end.
    resumed = tmp_path / "resumed"
    dlow_step = STEPS["dlow"]

    def interrupted(trainer, batch):
        if trainer.state.step == 3:
            raise KeyboardInterrupt
        return dlow_step(trainer, batch)

    monkeypatch.setitem(STEPS, "dlow", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(_tiny_run_config("dlow", steps=8), archive=synthetic_archive, protocol=protocol,
              out=resumed, progress=False)
    monkeypatch.setitem(STEPS, "dlow", dlow_step)
    assert load_checkpoint(resumed / "last.pt")["state"]["step"] == 2
    with pytest.raises(FileExistsError, match="--resume"):
        train(_tiny_run_config("dlow", steps=8), archive=synthetic_archive, protocol=protocol,
              out=resumed, progress=False)
    train(None, archive=synthetic_archive, protocol=protocol, out=resumed, resume=True, steps=8,
          progress=False)
    expected, final = (load_checkpoint(path / "last.pt")["model"] for path in (reference, resumed))
    for name in expected:
        torch.testing.assert_close(final[name], expected[name], rtol=0, atol=0, msg=name)


def test_deterministic_method_marks_diverse_metrics_not_applicable(tmp_path, synthetic_archive) -> None:
    best = train(_tiny_run_config("stpotr", steps=2), archive=synthetic_archive,
                 protocol=get_protocol("dmmgan"), out=tmp_path / "run", progress=False)
    windows = make_windows(synthetic_archive, get_protocol("dmmgan"), "test")
    report = evaluate(Predictor.from_checkpoint(best).predict_numpy, windows, progress=False)
    assert report["num_samples"] == 1
    assert report["not_applicable"] == ["apd", "mmade", "mmfde", "mmade_hip", "mmfde_hip"]
    assert "apd" not in report["metrics"] and report["metrics"]["ade"] > 0
    row = format_table({"stpotr": report}).splitlines()[-1].split()
    assert row[1] == "n/a" and row[2] == f"{report['metrics']['ade']:.3f}"


def test_train_command_takes_the_method(tmp_path, capsys) -> None:
    from dmmgan.cli import main

    config = tmp_path / "tiny.toml"
    config.write_text("[model]\n" + "".join(f"{k} = {v}\n" for k, v in TINY_DLOW.items())
                      + "[train]\nsteps = 2\nbatch_size = 4\nvalidate_every = 2\nnum_threads = 1\n")
    main(["train", "--method", "dlow", "--config", str(config), "--out", str(tmp_path / "run")])
    assert load_checkpoint(tmp_path / "run" / "best.pt")["kind"] == "dlow"
    with pytest.raises(SystemExit):
        main(["train", "--method", "dlow", "--variant", "mmgan", "--out", str(tmp_path / "other")])
    assert "no variants" in capsys.readouterr().err


def test_demo_command_takes_a_config(tmp_path, capsys, monkeypatch) -> None:
    import dmmgan.train
    from dmmgan.cli import main

    chosen = []

    def stop(config, **kwargs):
        chosen.append(config)
        raise ValueError("stopped before training")

    monkeypatch.setattr(dmmgan.train, "train", stop)
    config = tmp_path / "row.toml"
    config.write_text('[train]\nvariant = "dmmgan"\nsimilarity_samples = 5\n')
    for argv, variant in ((["--config", str(config)], "dmmgan"), ([], "mmgan"),
                          (["--config", str(config), "--variant", "hip-only"], "hip-only"),
                          (["--variant", "dmmgan"], "dmmgan")):
        with pytest.raises(SystemExit):
            main(["demo", "--out", str(tmp_path / "demo"), *argv])
        train = chosen.pop().train
        assert train.variant == variant
        # Without a config the demo's own settings apply; a config's are its own.
        demo = {"pose_prior_weight": 32.0, "floor_weight": 100.0, "ema_decay": 0.99}
        default = {"pose_prior_weight": 8.0, "floor_weight": 0.0, "ema_decay": 0.0}
        expected = default if "--config" in argv else demo
        assert {key: getattr(train, key) for key in expected} == expected
    config.write_text("[train]\nsimilarity_sample = 5\n")  # a typo: an unknown key
    with pytest.raises(SystemExit):
        main(["demo", "--config", str(config), "--out", str(tmp_path / "demo")])
    assert "similarity_sample" in capsys.readouterr().err and not chosen


@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")
@pytest.mark.parametrize("method", ["dlow", "stpotr"])
def test_torchscript_export(method: str, tmp_path, synthetic_archive) -> None:
    from dmmgan.export import export

    best = train(_tiny_run_config(method, steps=2), archive=synthetic_archive,
                 protocol=get_protocol("dmmgan"), out=tmp_path / "run", progress=False)
    predictor = Predictor.from_checkpoint(best)
    extra = {"dmmgan.json": ""}
    loaded = torch.jit.load(str(export(predictor, tmp_path / "model.pt", "torchscript")),
                            _extra_files=extra)
    samples = predictor.num_samples
    assert samples == (10 if method == "dlow" else 1)
    assert json.loads(extra["dmmgan.json"])["output"]["shape"] == ["B", samples, 20, 17, 3]
    history = torch.from_numpy(synthetic_archive.sequences["S9/Walking 1"][None, :25:5].copy())
    with torch.inference_mode():
        first, second = loaded(history).numpy(), loaded(history).numpy()
    assert first.shape == (1, samples, 20, 17, 3)
    if method == "stpotr":
        np.testing.assert_allclose(first, predictor.predict_numpy(history.numpy()), atol=1e-4, rtol=0)
    else:  # a new Gaussian for every call
        assert np.abs(first - second).max() > 0


@pytest.mark.skipif(importlib.util.find_spec("onnxruntime") is None
                    or importlib.util.find_spec("onnx") is None,
                    reason="onnx and onnxruntime are not installed (pip install 'dmmgan[export]')")
def test_stpotr_onnx_export_takes_any_batch(tmp_path, synthetic_archive) -> None:
    import onnxruntime

    from dmmgan.export import export

    best = train(_tiny_run_config("stpotr", steps=2), archive=synthetic_archive,
                 protocol=get_protocol("dmmgan"), out=tmp_path / "run", progress=False)
    predictor = Predictor.from_checkpoint(best)
    session = onnxruntime.InferenceSession(str(export(predictor, tmp_path / "model.onnx", "onnx")),
                                           providers=["CPUExecutionProvider"])
    windows = make_windows(synthetic_archive, get_protocol("dmmgan"), "test")
    histories = windows.gather(np.array([0, 40, 80]))[:, :5]
    for batch in (histories[:1], histories):  # the trace used batch 2
        (joints,) = session.run(None, {"history": batch.astype(np.float32)})
        np.testing.assert_allclose(joints, predictor.predict_numpy(batch), atol=1e-4, rtol=0)


def test_the_learning_rate_follows_the_minutes_where_they_run_out_first(synthetic_archive) -> None:
    """A run stopped by its minutes ends its decay too: the budget spent is the larger share."""
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    config = _tiny_run_config("stpotr", steps=100)
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    trainer.state.step, trainer.state.elapsed = 10, 45.0
    assert trainer.budget_spent() == pytest.approx(0.1)  # no minutes: the steps
    trainer.config.train.minutes = 1.0
    assert trainer.budget_spent() == pytest.approx(0.75)  # 45 s of 60
    trainer.state.step = 90
    assert trainer.budget_spent() == pytest.approx(0.9)  # the steps run out first
    trainer.state.elapsed = 120.0
    assert trainer.budget_spent() == 1.0
    STEPS["stpotr"](trainer, make_batch(trainer, windows))
    rate = trainer.optimizers["model"].param_groups[0]["lr"]
    assert rate == pytest.approx(0.1 * config.train.learning_rate)  # the end of the decay
