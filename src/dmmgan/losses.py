"""DMMGAN training losses, one pure function each (tensors in, tensor out).

Notation: ``B`` batch, ``N`` samples, ``T`` future frames, ``J'`` joints of a pose, ``D``
flattened features per frame, ``d`` the Euclidean distance between two joints. Every loss
returns a scalar tensor; the distances the paper sums over time are summed over time here too,
so thresholds such as the similarity ``epsilon`` scale with ``T``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import Tensor

SIMILARITY_VARIANTS = ("paper", "hinge", "sequence")
# How the frames of a future weigh in the similarity loss (similarity_horizon) and in the pose
# data terms (pose_loss_horizon): all alike (the paper), or growing linearly with the horizon
# (frame k of T weighs 2k / (T + 1); the mean weight is 1).
HORIZONS = ("uniform", "linear", "quadratic")


def pose_distance_per_sample(pred: Tensor, target: Tensor) -> Tensor:
    """The paper's distance ``D`` of every sample to the target, summed over time.

    ``D[b, n] = sum_t sum_j || pred[b, n, t, j] - target[b, t, j] ||_2``.

    pred ``(B, N, T, J', 3)``, target ``(B, T, J', 3)`` -> ``(B, N)``.
    """
    return torch.linalg.vector_norm(pred - target[:, None], dim=-1).sum(dim=(2, 3))


def metric_distance(pred: Tensor, target: Tensor) -> Tensor:
    """The evaluation's distance between pose sequences: the L2 norm of each frame's whole pose
    vector, summed over time (``T`` times the ADE). ``(..., T, D)`` and ``(..., T, D)``,
    broadcast against each other -> ``(...)``; e.g. pred ``(B, N, T, D)`` against
    ``target[:, None]`` gives ``(B, N)``."""
    return torch.linalg.vector_norm(pred - target, dim=-1).sum(dim=-1)


def pairwise_metric_distance(pred: Tensor, target: Tensor) -> Tensor:
    """:func:`metric_distance` between every target and every sample of each window:
    ``pred (B, N, T, D)`` and ``target (B, K, T, D)`` -> ``(B, K, N)``, the same as
    ``metric_distance(pred[:, None], target[:, :, None])`` without its ``(B, K, N, T, D)``
    difference (six times faster at B = 32, K = 32, N = 10, one thread)."""
    per_frame = torch.cdist(target.transpose(1, 2), pred.transpose(1, 2),
                            compute_mode="donot_use_mm_for_euclid_dist")  # (B, T, K, N)
    return per_frame.sum(dim=1)


def best_sample_index(pred: Tensor, target: Tensor) -> Tensor:
    """``Gamma[b] = argmin_n D[b, n]`` (see :func:`pose_distance_per_sample`), no gradient.

    pred ``(B, N, T, J', 3)``, target ``(B, T, J', 3)`` -> ``(B,)`` long.
    """
    with torch.no_grad():
        return pose_distance_per_sample(pred, target).argmin(dim=1)


def final_sample_index(pred: Tensor, target: Tensor) -> Tensor:
    """The FDE's choice: each window's sample nearest the truth at the last frame (the L2 norm
    of the pose vector), no gradient. pred ``(B, N, T, D)``, target ``(B, T, D)`` -> ``(B,)``
    long."""
    with torch.no_grad():
        return torch.linalg.vector_norm(pred[:, :, -1] - target[:, None, -1], dim=-1).argmin(dim=1)


def weighted_mse(pred: Tensor, target: Tensor, weights: Tensor | None = None) -> Tensor:
    """``mean (w_k (pred - target)^2)`` over all elements, with per-feature weights
    ``weights (D,)`` on the last axis, or per frame and feature ``(T, D)`` on the last two
    (``None``: all 1, the plain MSE). pred and target ``(..., T, D)`` of the same shape ->
    scalar."""
    squared = (pred - target).pow(2)
    return (squared if weights is None else squared * weights).mean()


def best_of_n_loss(pred: Tensor, target: Tensor, index: Tensor,
                   weights: Tensor | None = None) -> Tensor:
    """Best Loss: ``mean_{b,t,k} w_k (pred[b, index[b], t, k] - target[b, t, k])^2``.

    The mean squared error of the selected sample ``Gamma`` only (the paper sums the per-frame
    MSE over time: the same up to the constant factor ``T``). ``weights (D,)`` as in
    :func:`weighted_mse`.

    pred ``(B, N, T, D)``, target ``(B, T, D)``, index ``(B,)`` long -> scalar.
    """
    rows = torch.arange(pred.shape[0], device=pred.device)
    return weighted_mse(pred[rows, index], target, weights)


def teacher_forcing_loss(teacher_forced: Tensor, target: Tensor,
                         weights: Tensor | None = None) -> Tensor:
    """Teacher Forcing Loss: ``mean w_k (teacher_forced - target)^2``.

    teacher_forced ``(B, T, D)`` (the teacher-forced roll-out of sample ``Gamma``),
    target ``(B, T, D)``, ``weights (D,)`` as in :func:`weighted_mse` -> scalar.
    """
    return weighted_mse(teacher_forced, target, weights)


def multimodal_loss(pred: Tensor, futures: Tensor, valid: Tensor, *, match: Tensor,
                    weights: Tensor | None = None, count: Tensor | None = None) -> Tensor:
    """Multimodal pseudo ground truth: each valid future ``k`` pulls its matched sample
    ``match[b, k]`` (:func:`nearest_matches` or :func:`distinct_matches`) with the (weighted)
    MSE to it; the mean over valid futures (0 if none).

    The sum is divided by ``count``, by default the number of valid futures (at least 1); a
    process of a distributed run passes the mean count over the processes, so that the
    average of the processes' losses is the whole batch's mean.

    pred ``(B, N, T, D)``, futures ``(B, K, T, D)``, valid ``(B, K)`` bool, match ``(B, K)``
    long, ``weights (D,)`` or ``(T, D)`` as in :func:`weighted_mse` -> scalar.
    """
    rows = torch.arange(pred.shape[0], device=pred.device)[:, None]
    squared = (pred[rows, match] - futures).pow(2)  # (B, K, T, D)
    if weights is not None:
        squared = squared * weights
    per_future = squared.mean(dim=(-2, -1))  # (B, K)
    if count is None:
        count = valid.sum().clamp_min(1)
    return (per_future * valid).sum() / count


def reach_distances(pred: Tensor, futures: Tensor, valid: Tensor) -> Tensor:
    """Each sample's distance to its nearest valid future: the mean over frames of the L2 norm
    of the pose vector's difference (:func:`metric_distance` / T, the ADE's distance), with the
    gradient of the chosen pair only. pred ``(B, N, T, D)``, futures ``(B, K, T, D)``, valid
    ``(B, K)`` bool -> ``(B, N)``; a window without a valid future gets an arbitrary finite
    distance (mask it out)."""
    distance = pairwise_metric_distance(pred, futures) / pred.shape[2]  # (B, K, N)
    nearest = nearest_futures(distance.detach(), valid)  # (B, N)
    return distance.gather(1, nearest[:, None]).squeeze(1)


def reach_loss(pred: Tensor, futures: Tensor, valid: Tensor, *, margin: float,
               count: Tensor | None = None) -> Tensor:
    """The reach prior: each sample whose window has a valid future, farther than ``margin``
    (metres) from its nearest one (:func:`reach_distances`), pays the squared excess; a sample
    within reach of some future that a similar history led to costs nothing. The sum is
    divided by ``count``, by default the number of such samples (at least 1; a distributed
    run passes the processes' mean, as :func:`multimodal_loss`).

    pred ``(B, N, T, D)`` and futures ``(B, K, T, D)`` metres, valid ``(B, K)`` bool -> scalar.
    """
    has = valid.any(dim=1, keepdim=True).expand(-1, pred.shape[1])  # (B, N)
    excess = torch.relu(reach_distances(pred, futures, valid) - margin).pow(2)
    if count is None:
        count = has.sum().clamp_min(1)
    return (excess * has).sum() / count


def nearest_matches(distance: Tensor, allowed: Tensor | None = None) -> Tensor:
    """Each future's nearest sample (DLow's and GSPS's rule; several futures may share one),
    among the samples where ``allowed (N,)`` bool (all when ``None``):
    ``distance (B, K, N)`` -> ``(B, K)`` long."""
    if allowed is not None:
        distance = distance.masked_fill(~allowed, float("inf"))
    return distance.argmin(dim=-1)


def nearest_futures(distance: Tensor, valid: Tensor) -> Tensor:
    """Each sample's nearest valid future (the reverse of :func:`nearest_matches`):
    ``distance (B, K, N)``, ``valid (B, K)`` bool -> ``(B, N)`` long, 0 in a window without a
    valid future (mask those out)."""
    return distance.masked_fill(~valid[..., None], float("inf")).argmin(dim=1)


def distinct_matches(distance: Tensor, valid: Tensor, exclude: Tensor | None = None) -> Tensor:
    """A sample of its own for each valid future: the one-to-one assignment of minimal total
    distance (the Hungarian method), leaving sample ``exclude[b]`` (the best one, which the
    best-of-N loss already trains) out. Invalid futures get their nearest sample (their loss
    is masked out).

    ``distance (B, K, N)``, ``valid (B, K)`` bool, ``exclude (B,)`` long -> ``(B, K)`` long.
    Needs ``K <= N - 1`` when ``exclude`` is given (``K <= N`` otherwise).
    """
    num_items, num_futures, num_samples = distance.shape
    free = num_samples - (exclude is not None)
    if num_futures > free:
        raise ValueError(f"{num_futures} futures cannot each get one of {free} samples")
    cost = distance.detach().double()
    if exclude is not None:
        cost = cost.scatter(-1, exclude.view(-1, 1, 1).expand(-1, num_futures, 1), float("inf"))
    match = cost.argmin(dim=-1).cpu()
    cost, valid = cost.cpu().numpy(), valid.cpu().numpy()
    for item in range(num_items):
        rows = np.flatnonzero(valid[item])
        if len(rows):
            picked, columns = linear_sum_assignment(cost[item, rows])
            match[item, rows[picked]] = torch.from_numpy(columns)
    return match.to(distance.device)


def horizon_weights(frames: int, horizon: str, *, device: torch.device | None = None) -> Tensor:
    """The weight of each future frame ``(T,)`` in the similarity loss (or in the pose data
    terms, ``pose_loss_horizon``), mean 1: ``"uniform"`` all 1; ``"linear"`` frame ``k``
    (1-based) weighs ``2k / (T + 1)``, so two futures need not part at once, as a person's
    cannot, and may part more the farther ahead they are; ``"quadratic"`` weighs
    ``6k^2 / ((T + 1)(2T + 1))``, steeper still toward the last frames."""
    if horizon not in HORIZONS:
        raise ValueError(f"unknown horizon {horizon!r}; valid: {', '.join(HORIZONS)}")
    if horizon == "uniform":
        return torch.ones(frames, device=device)
    k = torch.arange(1, frames + 1, device=device, dtype=torch.float32)
    if horizon == "linear":
        return k * (2.0 / (frames + 1))
    return k.square() * (6.0 / ((frames + 1) * (2 * frames + 1)))


def similarity_loss(pred_pose: Tensor, *, epsilon: float | Tensor, variant: str = "paper",
                    exclude: Tensor | None = None, frame_weights: Tensor | None = None) -> Tensor:
    """Similarity Loss: on the closest pair of samples (the paper's, ``"paper"`` and
    ``"hinge"``) or on every pair (``"sequence"``).

    ``Gamma1, Gamma2 = argmin_{g1 != g2} sum_t sum_j d(pred[g1, t, j], pred[g2, t, j])``,
    ``distJoints_j = sum_t d(pred[Gamma1, t, j], pred[Gamma2, t, j])``; then per item

    - ``"paper"``: ``L = -(1/J') sum_j distPenalize_j^2`` with ``distPenalize_j = 0`` if
      ``distJoints_j < epsilon`` else ``distJoints_j``, exactly the paper's formula. It
      rewards joints already farther apart than ``epsilon`` without bound and gives no
      gradient to the joints closer than ``epsilon``, so it need not add diversity;
    - ``"hinge"``: ``L = (1/J') sum_j relu(epsilon - distJoints_j)^2``: pushes apart the joints
      of the closest pair that are closer than ``epsilon``, and is zero once all are
      ``epsilon`` apart.

    - ``"sequence"``: every pair of samples, not only the closest, and each pair's distance
      is that of APD, the L2 norm of the two whole flattened sequences' difference:
      ``L = mean_{g1 < g2} relu(epsilon - ||pred[g1] - pred[g2]||_2)^2``. The samples must
      differ as sequences, wherever that is cheapest (the limbs, the far frames), not at every
      joint. ``epsilon`` is one value.

    The pair is chosen without gradient; the loss is the mean over the batch. ``epsilon`` is
    one threshold (the paper's) or one per joint, ``(J',)``. ``exclude``, when given, leaves
    samples out of the pair search: ``(B,)`` long, one sample of each item (the best one, so
    that the loss never pushes it away from the truth), or a ``(B, N)`` bool mask; at least
    two samples of each item must be left in. ``frame_weights (T,)`` (see
    :func:`horizon_weights`) weigh each frame's distances (for ``"sequence"``, its squared
    distances); ``None`` is all 1.

    pred_pose ``(B, N, T, J', 3)`` with ``N >= 2`` -> scalar.
    """
    if variant not in SIMILARITY_VARIANTS:
        raise ValueError(
            f"unknown similarity variant {variant!r}; valid: {', '.join(SIMILARITY_VARIANTS)}"
        )
    batch, samples = pred_pose.shape[:2]
    if samples < 2:
        raise ValueError(f"similarity_loss needs at least 2 samples, got {samples}")
    if exclude is not None:
        exclude = _sample_mask(exclude, batch, samples)
        if (samples - exclude.sum(dim=1)).min() < 2:
            raise ValueError("similarity_loss needs at least 2 samples of each item left in")
    if variant == "sequence":
        return _sequence_similarity(pred_pose, epsilon=epsilon, exclude=exclude,
                                    frame_weights=frame_weights)
    weights = (torch.ones(pred_pose.shape[2]) if frame_weights is None
               else frame_weights).to(device=pred_pose.device, dtype=pred_pose.dtype)
    with torch.no_grad():
        # One row of the (B, N, N) distance matrix at a time: memory O(B N T J'), not O(B N^2 T J').
        pair_distance = torch.stack(
            [torch.einsum("bntj,t->bn", torch.linalg.vector_norm(pred_pose - pred_pose[:, g, None], dim=-1),
                          weights) for g in range(samples)], dim=1
        )
        pair_distance.diagonal(dim1=1, dim2=2).fill_(float("inf"))  # exclude g1 == g2
        if exclude is not None:
            pair_distance.masked_fill_(exclude[:, :, None] | exclude[:, None, :], float("inf"))
        closest = pair_distance.flatten(1).argmin(dim=1)  # (B,) into the N * N grid
    rows = torch.arange(batch, device=pred_pose.device)
    first = pred_pose[rows, closest // samples]  # (B, T, J', 3)
    second = pred_pose[rows, closest % samples]
    dist_joints = torch.einsum("btj,t->bj", torch.linalg.vector_norm(first - second, dim=-1), weights)
    if variant == "paper":
        penalised = torch.where(dist_joints < epsilon, torch.zeros_like(dist_joints), dist_joints)
        per_item = -penalised.pow(2).mean(dim=1)
    else:
        per_item = F.relu(epsilon - dist_joints).pow(2).mean(dim=1)
    return per_item.mean()


def onset_accelerations(first: Tensor, last: Tensor, previous: Tensor) -> Tensor:
    """The change of velocity where the future begins, ``||x_1 - 2 x_0 + x_-1||_2``.

    first ``(..., D)`` the first predicted pose vector, last and previous ``(..., D)`` the last
    two observed ones (broadcast against ``first``), in metres -> ``(...)``."""
    return torch.linalg.vector_norm(first - 2 * last + previous, dim=-1)


def onset_loss(first: Tensor, last: Tensor, previous: Tensor, *, margin: float) -> Tensor:
    """Onset prior: every sample must continue its history's motion at the first frame.

    ``L = mean relu(||x_1 - 2 x_0 + x_-1|| - margin)^2`` over items and samples, with
    ``margin`` the 95th percentile of the same change for true futures: real onsets cost
    nothing, a leap away from the history is pulled back. first ``(B, N, D)``, last and
    previous ``(B, D)``, metres -> scalar."""
    change = onset_accelerations(first, last[:, None], previous[:, None])  # (B, N)
    return F.relu(change - margin).pow(2).mean()


def floor_loss(hip_height: Tensor, pose_height: Tensor, floor: Tensor, *, margin: float) -> Tensor:
    """Floor prior: every sample's lowest joint stays on its window's floor.

    ``L = mean relu(|min(0, min_j z_j) + z_hip - floor| - margin)^2`` over items, samples and
    frames, with ``margin`` the 95th percentile of the same distance for true futures
    (:func:`dmmgan.metrics.floor_offsets`' quantity, which the ``floor@Hs`` metric cuts): real
    contact costs nothing; a crouch held at standing height, whose feet leave the floor, pays.
    hip_height ``(B, N, T)`` and floor ``(B,)`` relative to the last observed hip, pose_height
    ``(B, N, T, J')`` the non-root joints' heights above the hip, metres -> scalar."""
    lowest = hip_height + pose_height.min(dim=-1).values.clamp_max(0.0)  # (B, N, T)
    return F.relu((lowest - floor[:, None, None]).abs() - margin).pow(2).mean()


def _sequence_similarity(pred_pose: Tensor, *, epsilon: float | Tensor, exclude: Tensor | None,
                         frame_weights: Tensor | None) -> Tensor:
    """:func:`similarity_loss`'s ``"sequence"`` variant. pred_pose ``(B, N, T, J', 3)`` -> scalar."""
    if isinstance(epsilon, Tensor) and epsilon.numel() != 1:
        raise ValueError("the sequence similarity takes one epsilon, not one per joint")
    batch, samples, frames = pred_pose.shape[:3]
    flat = pred_pose.reshape(batch, samples, frames, -1)
    if frame_weights is not None:
        flat = flat * frame_weights.to(device=flat.device, dtype=flat.dtype).sqrt()[:, None]
    distance = _pairwise_distances(flat.reshape(batch, samples, -1))  # (B, N, N)
    keep = torch.ones(batch, samples, samples, dtype=torch.bool, device=pred_pose.device).triu(1)
    if exclude is not None:
        keep &= ~(exclude[:, :, None] | exclude[:, None, :])
    hinge = F.relu(epsilon - distance).pow(2)
    return (hinge * keep).sum(dim=(1, 2)).div(keep.sum(dim=(1, 2))).mean()


def _sample_mask(exclude: Tensor, batch: int, samples: int) -> Tensor:
    """``exclude``: ``(B,)`` long sample indices or a ``(B, N)`` bool mask -> ``(B, N)`` bool."""
    if exclude.dtype == torch.bool:
        if exclude.shape != (batch, samples):
            raise ValueError(f"an exclude mask must have shape {(batch, samples)}, got {tuple(exclude.shape)}")
        return exclude
    if exclude.shape != (batch,):
        raise ValueError(f"exclude indices must have shape ({batch},), got {tuple(exclude.shape)}")
    return F.one_hot(exclude, samples).bool()


def _pairwise_distances(flat: Tensor) -> Tensor:
    """L2 distances between every two rows, ``(B, K, F)`` -> ``(B, K, K)``, differentiable.

    From the Gram matrix (memory O(B K^2), not O(B K^2 F)), centred on the mean row to keep
    the rounding small; clamped before the square root, whose gradient is infinite at 0
    (coinciding rows)."""
    flat = flat - flat.mean(dim=1, keepdim=True)
    squared_norm = flat.pow(2).sum(-1)  # (B, K)
    squared = squared_norm[:, :, None] + squared_norm[:, None, :] - 2 * flat @ flat.transpose(1, 2)
    return squared.clamp_min(1e-8).sqrt()


def bone_length_loss(
    pred_joints: Tensor, target_joints: Tensor, bones: Sequence[tuple[int, int]]
) -> Tensor:
    """Joint Loss: each sample's mean bone lengths against the ground truth's.

    With ``len_e(x)_t = || x[t, child_e] - x[t, parent_e] ||`` and ``mean_t`` over the future:
    ``L = mean_b sum_n sum_e (mean_t len_e(pred[b, n]) - mean_t len_e(target[b]))^2``.

    Joints are hip-relative and include the root (at zero), in metres: denormalise first.
    pred_joints ``(B, N, T, J, 3)``, target_joints ``(B, T, J, 3)``, bones ``(child, parent)``
    pairs (e.g. ``Skeleton.bones``) -> scalar.
    """
    if not bones:
        raise ValueError("bone_length_loss needs at least one (child, parent) bone")
    children, parents = (torch.as_tensor(side, device=pred_joints.device) for side in zip(*bones))

    def mean_lengths(joints: Tensor) -> Tensor:  # (..., T, J, 3) -> (..., E)
        bone_vectors = joints[..., children, :] - joints[..., parents, :]
        return torch.linalg.vector_norm(bone_vectors, dim=-1).mean(dim=-2)

    error = mean_lengths(pred_joints) - mean_lengths(target_joints)[:, None]  # (B, N, E)
    return error.pow(2).sum(dim=(1, 2)).mean()


def critic_loss(real_scores: Tensor, fake_scores: Tensor) -> Tensor:
    """WGAN critic loss ``E[f(fake)] - E[f(real)]``. real_scores, fake_scores ``(B,)`` -> scalar."""
    return fake_scores.mean() - real_scores.mean()


def gradient_penalty(
    critic: Callable[[Tensor], Tensor],
    real: Tensor,
    fake: Tensor,
    *,
    generator: torch.Generator | None = None,
    alpha: Tensor | None = None,
) -> Tensor:
    """WGAN-GP penalty ``E[(|| grad_x f(x) ||_2 - 1)^2]`` at ``x = a real + (1 - a) fake``.

    ``a ~ U(0, 1)`` once per item; the norm is over all of an item's features. ``real`` and
    ``fake`` are detached (the penalty trains the critic only) and the gradient is built with
    ``create_graph=True`` so the penalty can be backpropagated into the critic. For a
    conditional critic pass a closure binding the observed history, e.g.
    ``lambda future: critic(observed, future)``. ``generator`` draws ``a`` (on its device), unless ``alpha (B,)`` gives it.

    critic ``(B, ...) -> (B,)``, real and fake ``(B, ...)`` -> scalar.
    """
    if alpha is None:
        draw_device = real.device if generator is None else generator.device
        alpha = torch.rand(real.shape[0], generator=generator, device=draw_device, dtype=real.dtype)
    if alpha.shape != real.shape[:1]:
        raise ValueError(f"alpha must have shape ({real.shape[0]},), one per item, got {tuple(alpha.shape)}")
    alpha = alpha.to(real.device, real.dtype).view(-1, *([1] * (real.dim() - 1)))
    mixed = (alpha * real.detach() + (1 - alpha) * fake.detach()).requires_grad_(True)
    (gradient,) = torch.autograd.grad(critic(mixed).sum(), mixed, create_graph=True)
    return (torch.linalg.vector_norm(gradient.flatten(1), dim=1) - 1).pow(2).mean()


def generator_adversarial_loss(fake_scores: Tensor) -> Tensor:
    """Generator's WGAN loss ``-E[f(fake)]``. fake_scores ``(B,)`` -> scalar."""
    return -fake_scores.mean()


# Adapted DLow (Yuan & Kitani, 2020).


def gaussian_kl(mean: Tensor, log_variance: Tensor) -> Tensor:
    """``KL(N(mean, diag(exp(log_variance))) || N(0, I))`` summed over the last axis.

    ``KL = 0.5 sum_d (mu_d^2 + sigma_d^2 - 1 - log sigma_d^2)``: the CVAE's posterior against
    its prior, and each of DLow's K latent distributions against the prior.

    mean, log_variance ``(..., Z)`` -> ``(...)`` (not reduced over the batch).
    """
    return 0.5 * (mean.pow(2) + log_variance.exp() - 1.0 - log_variance).sum(dim=-1)


def sequence_sse(pred: Tensor, target: Tensor) -> Tensor:
    """Sum of squared errors of whole sequences: pred ``(B, ..., T, D)``, target ``(B, T, D)``
    broadcast over the middle axes -> ``(B, ...)``; the reconstruction term of the CVAE and DLow."""
    shape = (target.shape[0],) + (1,) * (pred.dim() - target.dim()) + target.shape[1:]
    return (pred - target.reshape(shape)).pow(2).sum(dim=(-2, -1))


def diversity_energy(samples: Tensor, *, scale: float) -> Tensor:
    """DLow's energy-based diversity prior: ``mean_{i < j} exp(-||y_i - y_j||_2 / scale)``.

    ``y_i`` is sample ``i``'s whole sequence, flattened. The energy is 1 when samples coincide
    and falls towards 0 as they spread out; minimising it pushes the closest pairs apart most.

    samples ``(B, K, T, D)`` with ``K >= 2`` -> scalar (mean over the batch).
    """
    batch, count = samples.shape[:2]
    if count < 2:
        raise ValueError(f"diversity_energy needs at least 2 samples, got {count}")
    if scale <= 0:
        raise ValueError(f"diversity_energy needs scale > 0, got {scale}")
    rows, cols = torch.triu_indices(count, count, offset=1, device=samples.device)
    distance = _pairwise_distances(samples.reshape(batch, count, -1))[:, rows, cols]  # (B, K (K-1)/2)
    return torch.exp(-distance / scale).mean()
