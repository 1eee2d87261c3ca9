"""The ``dmmgan`` command line: a thin layer over the library."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dmmgan import __version__
from dmmgan.baselines import BASELINES
from dmmgan.checkpoint import CheckpointError
from dmmgan.config import VARIANTS
from dmmgan.data import DataError, MotionArchive, load_archive, save_npz
from dmmgan.datasets import dataset_for
from dmmgan.devices import resolve_device
from dmmgan.methods import METHODS
from dmmgan.protocols import PROTOCOLS, Protocol, get_protocol
from dmmgan.rates import RateAdapter
from dmmgan.readers.bvh import UNITS, UP_AXES
from dmmgan.readers.zed import COORDINATE_SYSTEMS as ZED_COORDINATE_SYSTEMS
from dmmgan.readers.zed import UNITS as ZED_UNITS
from dmmgan.windows import SPLITS, SplitConfig, make_windows, split_of


def _positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _reader_options(args: argparse.Namespace) -> dict:
    """The reader options that `data info` and `data convert` pass to load_archive."""
    options = {"joint_map": args.joint_map, "units": args.units, "scale": args.scale,
               "up": None if args.up == "auto" else args.up, "subject": args.subject,
               "coordinate_system": args.coordinate_system,
               "confidence_threshold": args.confidence_threshold}
    return {name: value for name, value in options.items() if value is not None}


def _data_info(args: argparse.Namespace) -> None:
    archive = load_archive(args.path, fps=args.fps, **_reader_options(args))
    print(f"archive:   {archive.source}")
    for note in archive.notes:
        print(f"read:      {note}")
    print(f"skeleton:  {archive.skeleton.name} ({archive.skeleton.num_joints} joints)")
    seconds = archive.num_frames / archive.fps
    length = f"{seconds:.1f} s" if seconds < 60 else f"{seconds / 60:.1f} minutes"
    print(f"frames:    {archive.num_frames:,} at {archive.fps:g} Hz ({length}) "
          f"in {len(archive.sequences)} sequences")
    print(f"subjects:  {', '.join(archive.subjects)}")
    print(f"actions:   {', '.join(archive.actions)}")
    dataset, config = dataset_for(archive.skeleton), SplitConfig().resolved(archive.skeleton)
    print(f"split:     {dataset.name}'s: train {', '.join(config.train_subjects)}; "
          f"test {', '.join(config.test_subjects)}")
    unknown = [subject for subject in archive.subjects
               if subject not in (*config.train_subjects, *config.test_subjects)]
    if unknown and set(unknown) == set(archive.subjects):
        # A recording of one's own (a BVH file's subject is its name): for prediction, not the splits.
        print(f"windows:   none: the subjects {', '.join(unknown)} are in neither the train "
              f"subjects ({', '.join(config.train_subjects)}) nor the test subjects "
              f"({', '.join(config.test_subjects)}); `dmmgan data convert --subject S9` makes "
              "them test data")
        return
    for key in archive.sequences:  # an unknown subject beside known ones is an error, not "0 windows"
        split_of(key, config)
    for protocol in PROTOCOLS.values():
        described = (f"{protocol.name} ({protocol.fps:g} FPS, {protocol.observed_frames}->"
                     f"{protocol.predicted_frames}, N={protocol.num_samples})")
        counts = []
        for split in SPLITS:
            try:
                windows = make_windows(archive, protocol, split)
                notes = [f"{len(windows.skipped)} sequences too short"] if windows.skipped else []
                notes += [f"{len(windows.excluded)} takes excluded"] if windows.excluded else []
                counts.append(f"{split} {len(windows):,}" + (f" ({', '.join(notes)})" if notes else ""))
            except DataError:
                counts.append(f"{split} 0")
        print(f"windows:   {described}: {'; '.join(counts)}")


def _data_convert(args: argparse.Namespace) -> None:
    from dmmgan.resample import resample_sequence

    out = Path(args.out)
    if out.suffix != ".npz":
        raise SystemExit(f"dmmgan data convert: --out must be an .npz file, got {str(out)!r}")
    if out.exists() and not args.force:
        raise SystemExit(f"dmmgan data convert: {str(out)!r} exists; pass --force to replace it")
    sequences = {}
    for source in args.inputs:
        archive = load_archive(source, **_reader_options(args))
        print(f"{source}: {len(archive.sequences)} sequences, {archive.num_frames:,} frames at "
              f"{archive.fps:g} Hz, {archive.skeleton.num_joints} joints ({archive.skeleton.name})")
        for note in archive.notes:
            print(f"  {note}")
        for key, joints in archive.sequences.items():
            if key in sequences:
                raise DataError(f"sequence {key!r} comes from two inputs; give the files "
                                "different names (or --subject)")
            sequences[key] = resample_sequence(joints, archive.fps, args.fps)
    converted = MotionArchive(sequences=sequences, fps=args.fps, skeleton=archive.skeleton,
                              source=str(out))  # validates the resampled sequences
    save_npz(out, converted.sequences)
    print(f"wrote {out}: {len(converted.sequences)} sequences, {converted.num_frames:,} frames at "
          f"{converted.fps:g} Hz ({converted.num_frames / converted.fps:.1f} s), metres, z up")


def _checkpoint_split(path: str, archive: MotionArchive) -> SplitConfig:
    """The ``[split]`` that the checkpoint at ``path`` trained with (its held-out validation
    subjects included), where every sequence of ``archive`` falls in it; otherwise, as for a
    model trained on other data, the default split of the archive's dataset."""
    from dmmgan.checkpoint import load_checkpoint
    from dmmgan.config import RunConfig

    split = RunConfig.from_resolved(load_checkpoint(path)["config"]).split
    try:
        resolved = split.resolved(archive.skeleton)
        for key in archive.sequences:
            split_of(key, resolved)
    except (DataError, ValueError):
        print(f"note: {archive.source!r} does not fit the checkpoint's split; using its dataset's")
        return SplitConfig()
    if split.val_subjects:
        print(f"validation: subject(s) {', '.join(split.val_subjects)} held out, as the "
              "checkpoint trained")
    return split


def _realism_reference(archive: MotionArchive, protocol: Protocol, args: argparse.Namespace,
                       split: SplitConfig) -> np.ndarray | None:
    """Canonical poses ``(R, D)`` of the archive's training split under ``split``, or
    ``None`` with ``--no-realism``."""
    from dmmgan.evaluate import realism_reference

    if args.no_realism:
        return None
    try:
        return realism_reference(make_windows(archive, protocol, "train", split))
    except DataError as error:
        raise DataError(f"{error}. The realism metrics compare with training poses; pass "
                        "--no-realism to skip them") from error


def _evaluate(args: argparse.Namespace) -> None:
    from dmmgan.baselines import make_baseline
    from dmmgan.evaluate import evaluate, format_table

    trained = args.method in METHODS  # as in `train --method`: needs its --checkpoint
    if args.checkpoint is None and (args.method is None or trained):
        raise SystemExit("dmmgan evaluate: give a trained model's --checkpoint, or a baseline "
                         f"--method ({', '.join(BASELINES)})")
    if args.checkpoint is not None and args.method is not None and not trained:
        raise SystemExit("dmmgan evaluate: give a baseline --method or a --checkpoint, not both")
    resolve_device(args.device)  # a GPU asked for but missing is an error before any work
    archive = load_archive(args.data)
    if args.checkpoint is not None:
        import torch

        torch.manual_seed(args.seed)  # a stochastic method (DLow) draws from the global generator
        predictor = _predictor(args, device=args.device)
        if trained and not isinstance(predictor.model.config, METHODS[args.method]):
            raise SystemExit(f"dmmgan evaluate: {args.checkpoint!r} is not a {args.method} model")
        protocol = predictor.protocol
        predict = _with_precision(predictor.predict_numpy, predictor.device, args.precision)
        if args.protocol is not None and args.protocol != protocol.name:
            # A model trained at a lower rate (dlow-10fps) runs under its target (dlow).
            try:
                adapter = RateAdapter(model=protocol, target=get_protocol(args.protocol))
            except ValueError as error:
                raise SystemExit(f"dmmgan evaluate: {error}") from None
            protocol, predict = adapter.target, adapter.wrap(predict)
        checkpoint = Path(args.checkpoint)
        # runs/NAME/best.pt is named NAME; any other file by its own name.
        name = checkpoint.parent.name if checkpoint.stem in ("best", "last") else checkpoint.stem
    else:
        protocol = get_protocol(args.protocol or dataset_for(archive.skeleton).protocol)
        predict = make_baseline(args.method, predicted_frames=protocol.predicted_frames,
                                num_samples=protocol.num_samples)
        name = args.method
    split = SplitConfig() if args.checkpoint is None else _checkpoint_split(args.checkpoint, archive)
    windows = make_windows(archive, protocol, args.split, split)
    report = evaluate(predict, windows, save_predictions=args.save_predictions,
                      batch_size=args.batch_size,
                      realism_reference=_realism_reference(archive, protocol, args, split))
    report = {"method": name, "data": archive.source, "split": args.split, **report}
    print(format_table({name: report}))
    extras = {key: value for key, value in report["metrics"].items() if "@" in key}
    if extras:
        print("horizons: " + ", ".join(f"{key} {value:.3f}" for key, value in extras.items()))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(report, indent=2))
        print(f"wrote {args.json}")
    if args.save_predictions:
        print(f"wrote {args.save_predictions}")


def _with_precision(predict, device, precision: str):
    """``predict`` run under :func:`dmmgan.devices.autocast`."""
    from dmmgan.devices import autocast

    def run(observed: np.ndarray) -> np.ndarray:
        with autocast(device, precision):
            return predict(observed)

    return run


def _train(args: argparse.Namespace) -> None:
    from dmmgan.config import RunConfig
    from dmmgan.distributed import Processes, launch
    from dmmgan.train import train

    resolve_device(args.device)
    if args.nproc > 1:
        if Processes.from_environment().distributed:
            raise SystemExit("dmmgan train: --nproc starts torchrun; under torchrun, leave it out")
        raise SystemExit(launch(args.nproc, _without_option(args.argv, "--nproc")))
    if args.resume and (args.config or args.method or args.variant or args.seed is not None
                        or args.protocol is not None):
        raise SystemExit("dmmgan train: a resumed run keeps its saved config and protocol; only "
                         "--steps, --minutes and --hip-minutes may change")
    config = None
    if not args.resume:
        config = RunConfig.load(args.config, method=args.method, variant=args.variant,
                                seed=args.seed, num_threads=args.threads)
    archive = load_archive(args.data)
    protocol = get_protocol(args.protocol or dataset_for(archive.skeleton).protocol)
    best = train(config, archive=archive, protocol=protocol, out=args.out,
                 resume=args.resume, steps=args.steps, minutes=args.minutes,
                 hip_minutes=args.hip_minutes, overwrite=args.overwrite, device=args.device, precision=args.precision)
    if Processes.from_environment().is_main:
        print(f"best checkpoint: {best}")


def _without_option(arguments: list[str], option: str) -> list[str]:
    """``arguments`` less ``option VALUE`` and ``option=VALUE``."""
    kept, skip = [], False
    for argument in arguments:
        if skip:
            skip = False
        elif argument == option:
            skip = True
        elif not argument.startswith(option + "="):
            kept.append(argument)
    return kept


# The demo's training without --config: MMGAN (no similarity loss), with the row's pose and
# floor priors at the row's weights and a moving average of its weights. In the demo's four
# minutes on the synthetic data these made 3.4 to 5.1% of the poses at 2 s implausible against
# 12.2 to 13.7% without them, and 34 to 37% of the bodies off the floor against 52 to 53%, for
# 0.02 to 0.04 m of ADE and 0.4 to 1.0 of APD (three runs and two; docs/RESULTS.md, session 22).
DEMO_TRAIN = {"variant": "mmgan", "pose_prior_weight": 32.0, "floor_weight": 100.0,
              "ema_decay": 0.99}


def _demo(args: argparse.Namespace) -> None:
    """Train a small DMMGAN (by default its MMGAN variant with :data:`DEMO_TRAIN`), then
    evaluate it beside the baselines on the test split."""
    from dmmgan.baselines import make_baseline
    from dmmgan.config import RunConfig
    from dmmgan.evaluate import evaluate, format_table
    from dmmgan.predict import Predictor
    from dmmgan.train import train

    settings = {} if args.config else DEMO_TRAIN
    config = RunConfig.load(args.config, **{**settings, "variant": args.variant or settings.get("variant")})
    archive = load_archive(args.data)
    protocol = get_protocol(dataset_for(archive.skeleton).protocol)
    out = Path(args.out)
    resume = (out / "last.pt").exists()
    print(f"1/2 training DMMGAN (variant {config.train.variant}) on {archive.source} for at most "
          f"{args.minutes:g} minutes ({args.steps} steps){' (resuming)' if resume else ''} -> {out}")
    best = train(None if resume else config, archive=archive,
                 protocol=protocol, out=out,
                 resume=resume, steps=args.steps, minutes=args.minutes)
    print(f"2/2 evaluating on the test split ({protocol.name} protocol)")
    split = _checkpoint_split(str(best), archive)
    windows = make_windows(archive, protocol, "test", split)
    methods = {name: make_baseline(name, predicted_frames=protocol.predicted_frames,
                                   num_samples=protocol.num_samples)
               for name in ("zero-velocity", "constant-velocity")}
    predictor = Predictor.from_checkpoint(best)
    methods["dmmgan"] = predictor.predict_numpy
    reference = _realism_reference(archive, protocol, args, split)
    results = {name: evaluate(predict, windows, progress=False, realism_reference=reference)
               for name, predict in methods.items()}
    print(format_table(results))
    (out / "results.json").write_text(json.dumps(results, indent=2))

    from dmmgan.viz import plot_metrics, predict_scene, save_motion

    # A test window a few seconds into a walk, where the futures fan out the most visibly.
    walks = [i for i, key in enumerate(windows.keys)
             if "Walking" in key and windows.starts[i] >= 5 * archive.fps]
    index = walks[0] if walks else 0
    scene = predict_scene(predictor, *_window_motion(windows, index, "test"))
    pictures = [save_motion(scene, out / "futures.gif"), save_motion(scene, out / "futures.png"),
                plot_metrics(results, out / "metrics.png")]
    print(f"checkpoint: {best}\nresults:    {out / 'results.json'}")
    print("pictures:   " + ", ".join(str(path) for path in pictures))


def _export(args: argparse.Namespace) -> None:
    from dmmgan.export import export

    predictor = _predictor(args)
    path = export(predictor, args.out, args.format, overwrite=args.force, batch=args.batch)
    protocol, joints = predictor.protocol, predictor.skeleton.num_joints
    size = "B" if args.batch is None else args.batch
    print(f"wrote {path} ({args.format}): history ({size}, {protocol.observed_frames}, {joints}, 3) -> "
          f"joints ({size}, {predictor.num_samples}, {protocol.predicted_frames}, {joints}, 3), "
          f"metres, at {protocol.fps:g} FPS")


def _window_motion(windows, index: int, split: str) -> tuple:
    """Window ``index`` as ``(motion (T_obs + T_pred, J, 3), title)``."""
    title = f"{windows.keys[index]} from frame {windows.starts[index]} ({split} window {index})"
    return windows.gather(slice(index, index + 1))[0], title


def _visualize(args: argparse.Namespace) -> None:
    from dmmgan.viz import predict_scene, save_motion

    predictor = _predictor(args)
    protocol = predictor.protocol
    archive = load_archive(args.data)
    if args.key is not None:
        if args.key not in archive.sequences:
            raise ValueError(f"no sequence {args.key!r} in {archive.source!r}")
        from dmmgan.resample import resample_sequence

        sequence = resample_sequence(archive.sequences[args.key], archive.fps, protocol.source_fps)
        stop = args.start + (protocol.window_frames - 1) * protocol.frame_step + 1
        if args.start < 0 or stop > len(sequence):
            raise ValueError(f"sequence {args.key!r} has {len(sequence)} frames; a window from "
                             f"frame {args.start} needs frames {args.start} to {stop - 1}")
        motion = sequence[args.start:stop:protocol.frame_step]
        title = f"{args.key} from frame {args.start}"
    else:
        windows = make_windows(archive, protocol, args.split,
                               _checkpoint_split(args.checkpoint, archive))
        if not 0 <= args.window < len(windows):
            raise ValueError(f"--window must be in [0, {len(windows) - 1}] for the {args.split} split")
        motion, title = _window_motion(windows, args.window, args.split)
    path = save_motion(predict_scene(predictor, motion, title), args.out)
    print(f"wrote {path}")


def _predict(args: argparse.Namespace) -> None:
    from dmmgan.futures import ground_truth, predict_archive, save_futures

    predictor = _predictor(args)
    archive = load_archive(args.input)
    futures = predict_archive(predictor, archive, every=args.every, at=args.at,
                              keys=None if args.key is None else [args.key],
                              smoothing=args.smoothing)
    path = save_futures(futures, args.out)
    protocol = futures.protocol
    print(f"wrote {path}: {len(futures)} windows of {len(set(futures.keys))} sequences "
          f"({archive.fps:g} Hz -> {protocol.fps:g} FPS), predicted "
          f"{tuple(futures.predicted.shape)} = (W, N, T_pred, J, 3), world coordinates, metres")
    if args.gif:
        from dmmgan.viz import Scene, save_motion

        key, time = futures.keys[0], float(futures.times[0])
        future = ground_truth(archive, key, time, protocol)
        scene = Scene(observed=futures.observed[0], future=future, predicted=futures.predicted[0],
                      skeleton=predictor.skeleton, fps=protocol.fps,
                      title=f"{key}, predicted at {time:.2f} s"
                            + ("" if future is not None else " (no ground truth after it)"))
        print(f"wrote {save_motion(scene, args.gif)} (window 0)")


def _plot_metrics(args: argparse.Namespace) -> None:
    from dmmgan.viz import load_reports, plot_metrics

    print(f"wrote {plot_metrics(load_reports(args.reports), args.out)}")


class _DefaultsFormatter(argparse.HelpFormatter):
    """Shows a flag's default in ``--help`` when it has a meaningful one (not None or False)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default not in (None, False, argparse.SUPPRESS) and "default" not in text:
            text += " (default: %(default)s)"
        return text


def _add_device_options(parser: argparse.ArgumentParser) -> None:
    from dmmgan.devices import DEVICES, PRECISIONS

    parser.add_argument("--device", default="cpu",
                        help=f"{', '.join(DEVICES)} or cuda:N; auto is cuda when torch sees a GPU")
    parser.add_argument("--precision", choices=PRECISIONS, default="fp32",
                        help="bf16: bfloat16 autocast of the forward passes (for GPUs; on most "
                             "CPUs it is slower)")


def _add_hip_mirror_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--hip-mirror", choices=["on", "off"],
                        help="a DMMGAN of heading 'facing': average each hip trajectory with its "
                             "mirror image's, or not (default: as the checkpoint says)")


def _predictor(args: argparse.Namespace, **options: Any):
    """The ``Predictor`` of ``args.checkpoint``, with its ``--hip-mirror`` where given."""
    from dmmgan.predict import Predictor

    hip_mirror = None if args.hip_mirror is None else args.hip_mirror == "on"
    return Predictor.from_checkpoint(args.checkpoint, hip_mirror=hip_mirror, **options)


def build_parser() -> argparse.ArgumentParser:
    formatter = _DefaultsFormatter
    parser = argparse.ArgumentParser(prog="dmmgan", description=__doc__, formatter_class=formatter)
    parser.add_argument("--version", action="version", version=f"dmmgan {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    threads = argparse.ArgumentParser(add_help=False)
    threads.add_argument("--threads", type=_positive_int,
                         help="CPU threads for torch (default: torch's, or the run config's)")
    _add_parser = commands.add_parser
    commands.add_parser = lambda *args, **kwargs: _add_parser(
        *args, formatter_class=formatter, parents=[threads] if kwargs.pop("computes", True) else [],
        **kwargs)

    data = commands.add_parser("data", help="inspect and convert motion data", computes=False)
    data_commands = data.add_subparsers(dest="data_command", required=True)
    reading = argparse.ArgumentParser(add_help=False)  # how a recorded file is read
    reading.add_argument("--subject", help="the sequences' subject (default: a BVH file's name; "
                                           "S9, a test subject, for .csv and .json)")
    reading.add_argument("--units", choices=[*UNITS, *ZED_UNITS],
                         help="BVH: the file's length unit (cmu: 1/0.45 inch; default: guessed "
                              "from the body's height, with a warning); ZED .json: the SDK's "
                              "coordinate_units (default MILLIMETER)")
    bvh = reading.add_argument_group("BVH motion capture (.bvh, or a folder of them)")
    bvh.add_argument("--joint-map",
                     help="a TOML joint map ([joints] Hip = \"...\"), or a built-in map's name "
                          "(default: picked from the joint names)")
    bvh.add_argument("--scale", type=float, help="metres per unit of the file, instead of --units")
    bvh.add_argument("--up", choices=["auto", *UP_AXES], default="auto",
                     help="the file's up axis (auto: from the body)")
    zed = reading.add_argument_group("ZED body tracking (.json): as the SDK's InitParameters were set")
    zed.add_argument("--coordinate-system", choices=list(ZED_COORDINATE_SYSTEMS),
                     help="coordinate_system (default IMAGE)")
    zed.add_argument("--confidence-threshold", type=float,
                     help="keypoints of lower confidence (0-100) are missing, and filled (default 0)")
    info = data_commands.add_parser("info", parents=[reading],
                                    help="subjects, actions, frames and windows of an archive")
    info.add_argument("path", help="an .npz motion archive, a .bvh file or folder, a .csv, a ZED "
                                   "body-tracking .json, or 'synthetic'")
    info.add_argument("--fps", type=float,
                      help="the rate of an .npz or a .csv without a time column; the rate to "
                           "resample a timestamped .csv or .json to (default: its own)")
    info.set_defaults(run=_data_info)
    convert = data_commands.add_parser("convert", parents=[reading],
                                       help="motion files (.bvh, .csv, .json, .npz) to one flat .npz archive")
    convert.add_argument("inputs", nargs="+", metavar="IN",
                         help="files or folders in a supported format (.bvh, .csv, .json, .npz)")
    convert.add_argument("--out", required=True, help="the flat archive to write (.npz)")
    convert.add_argument("--fps", type=float, default=50.0,
                         help="the archive's rate: the motion is resampled to it (the commands "
                              "read a flat archive at 50 Hz; another rate needs load_archive(path, fps=F))")
    convert.add_argument("--force", action="store_true", help="replace --out if it exists")
    convert.set_defaults(run=_data_convert)

    evaluate = commands.add_parser("evaluate", help="evaluate a baseline or a checkpoint")
    evaluate.add_argument("--method", choices=[*BASELINES, *METHODS],
                          help="a baseline, or the method of --checkpoint (checked)")
    evaluate.add_argument("--checkpoint", help="a trained model's checkpoint")
    evaluate.add_argument("--data", default="synthetic", help="an .npz archive, or 'synthetic'")
    evaluate.add_argument("--protocol", choices=list(PROTOCOLS),
                          help="default: the checkpoint's, or the data's (dmmgan; humaneva for "
                               "HumanEva-I); a dlow-10fps checkpoint runs under dlow, its futures "
                               "interpolated to 50 Hz")
    evaluate.add_argument("--split", choices=["test", "val"], default="test")
    evaluate.add_argument("--json", help="write the report to this JSON file")
    evaluate.add_argument("--save-predictions", help="write all predictions to this .npz")
    evaluate.add_argument("--batch-size", type=_positive_int, default=64,
                          help="windows per call of the method")
    evaluate.add_argument("--seed", type=int, default=0,
                          help="seeds the random draws of a stochastic method (DLow)")
    evaluate.add_argument("--no-realism", action="store_true",
                          help="skip the pose realism metrics (which need the training split)")
    _add_hip_mirror_option(evaluate)
    _add_device_options(evaluate)
    evaluate.set_defaults(run=_evaluate)

    train = commands.add_parser("train", help="train DMMGAN (or an ablation), or a baseline")
    train.add_argument("--data", default="synthetic", help="an .npz archive, or 'synthetic'")
    train.add_argument("--protocol", choices=list(PROTOCOLS),
                       help="the protocol to train for (default: the data's, dmmgan or, for HumanEva-I, "
                            "humaneva; dlow-10fps: for dlow at 5x fewer roll-out steps); a resumed "
                            "run keeps its own")
    train.add_argument("--out", required=True, help="the run folder, e.g. runs/NAME")
    train.add_argument("--method", choices=list(METHODS),
                       help="dmmgan (default), dlow (Adapted DLow) or stpotr (deterministic)")
    train.add_argument("--variant", choices=list(VARIANTS), help="a DMMGAN ablation")
    train.add_argument("--config", help="a TOML file with [model], [train] and [split] tables")
    train.add_argument("--steps", type=int, help="training steps (default: the config's)")
    train.add_argument("--minutes", type=float, help="stop after this many minutes of training")
    train.add_argument("--hip-minutes", type=float,
                       help="then train the hip module alone for this many minutes more (default: "
                            "the config's train.hip_minutes)")
    train.add_argument("--seed", type=int, help="the run's random seed (default: the config's, 0)")
    train.add_argument("--resume", action="store_true", help="continue the run in --out")
    train.add_argument("--overwrite", action="store_true",
                       help="start afresh in an --out that holds an earlier run, deleting it")
    _add_device_options(train)
    train.add_argument("--nproc", type=_positive_int, default=1,
                       help="train data-parallel in this many processes on this machine (through "
                            "torchrun; each takes batch_size / NPROC windows of every step; on "
                            "CUDA, one GPU each); a resumed run needs the number it started with")
    train.set_defaults(run=_train)

    demo = commands.add_parser("demo", help="train a small DMMGAN and compare it with the baselines")
    demo.add_argument("--data", default="synthetic", help="an .npz archive, or 'synthetic'")
    demo.add_argument("--out", default="runs/demo", help="the run folder (resumed if it holds a run)")
    demo.add_argument("--minutes", type=float, default=4.0, help="training time limit")
    demo.add_argument("--steps", type=int, default=1500, help="training steps limit")
    demo.add_argument("--config", help="a TOML config (docs/MODEL.md), e.g. a benchmarks/configs row; "
                                       "its budget gives way to --minutes and --steps")
    demo.add_argument("--variant", choices=list(VARIANTS), default=None,
                      help="mmgan (no similarity loss, the default without --config, with the pose "
                           "and floor priors and averaged weights): in the demo's few minutes its "
                           "futures are plausible bodies, DMMGAN's mostly not (docs/RESULTS.md); or "
                           "dmmgan, hip-only; with --config, the config's unless given")
    demo.add_argument("--no-realism", action="store_true",
                      help="skip the pose realism metrics (which need the training split)")
    demo.set_defaults(run=_demo)

    export = commands.add_parser("export", help="export a checkpoint's generator for deployment")
    export.add_argument("--checkpoint", required=True, help="a trained model's checkpoint")
    export.add_argument("--format", choices=["torchscript", "onnx"], required=True)
    export.add_argument("--out", required=True, help="the file to write, e.g. model.pt or model.onnx")
    export.add_argument("--force", action="store_true", help="replace --out if it exists")
    export.add_argument("--batch", type=int,
                        help="ONNX only: fix the batch size (1 for one person at a time: faster "
                             "in ONNX Runtime); default: any batch")
    _add_hip_mirror_option(export)
    export.set_defaults(run=_export)

    visualize = commands.add_parser("visualize", help="draw a checkpoint's predictions for one window")
    visualize.add_argument("--checkpoint", required=True, help="a trained model's checkpoint")
    visualize.add_argument("--data", default="synthetic", help="an .npz archive, or 'synthetic'")
    visualize.add_argument("--split", choices=list(SPLITS), default="test")
    visualize.add_argument("--window", type=int, default=0, help="the window's index in --split")
    visualize.add_argument("--key", help="a sequence, e.g. 'S9/Walking 1' (instead of --window)")
    visualize.add_argument("--start", type=int, default=0,
                           help="with --key: the window's first frame in the source sequence (at its rate)")
    visualize.add_argument("--out", required=True,
                           help=".gif or .mp4 (animation; .mp4 needs ffmpeg) or .png (final poses)")
    _add_hip_mirror_option(visualize)
    visualize.set_defaults(run=_visualize)

    predict = commands.add_parser(
        "predict", help="predict the futures of every window of a recording (or at one time)")
    predict.add_argument("input", help="motion in a supported format (.npz, .bvh, .csv, .json, "
                         "or a folder of .bvh files), or 'synthetic'")
    predict.add_argument("--checkpoint", required=True, help="a trained model's checkpoint")
    predict.add_argument("--out", required=True, help="the .npz to write (atomically)")
    when = predict.add_mutually_exclusive_group()
    when.add_argument("--every", type=float,
                      help="seconds between windows (default: the model's observed length, 0.5 s "
                           "for the dmmgan protocol)")
    when.add_argument("--at", type=float,
                      help="one window per sequence, predicting from this many seconds in")
    predict.add_argument("--key", help="only this sequence, e.g. 'S9/Walking 1'")
    predict.add_argument("--gif", help="also draw the first window to this .gif (or .mp4)")
    predict.add_argument("--smoothing", type=float,
                         help="seconds: take each history as a local quadratic fit of the "
                              "recording's frames within half this of each model frame, which "
                              "filters a body tracker's jitter (0.4 at 50 Hz; off by default)")
    _add_hip_mirror_option(predict)
    predict.set_defaults(run=_predict)

    plot = commands.add_parser("plot-metrics", computes=False, help="plot evaluation reports against each other")
    plot.add_argument("reports", nargs="+",
                      help="JSON files of 'dmmgan evaluate --json' or results.json of 'dmmgan demo'")
    plot.add_argument("--out", required=True, help="the .png to write")
    plot.set_defaults(run=_plot_metrics)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)  # what --nproc hands to torchrun
    if getattr(args, "threads", None):
        import torch

        torch.set_num_threads(args.threads)
    try:
        args.run(args)
    except (CheckpointError, DataError, OSError, FloatingPointError, ValueError) as error:
        print(f"dmmgan: error: {error}", file=sys.stderr)
        raise SystemExit(1) from error  # 2 is argparse's, for usage errors


if __name__ == "__main__":
    main()
