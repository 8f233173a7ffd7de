"""Layers with a few output columns: ``th.baddbmm`` against ``NarrowBaddbmm``, and what it does to a whole update.

1. For each narrow layer of the MADDPG/MATD3 updates (the actors' 2 action outputs over batch * N rows, the
   critics' N or 2N Q outputs over the batch, twin or first critic only): microseconds of the forward alone
   without autograd (as the target passes run it: ``NarrowBaddbmm.product``) and of forward + backward (gradients
   for the inputs, the weight and the bias), plain ``th.baddbmm`` and ``NarrowBaddbmm``, interleaved repeats,
   medians.
2. ``train(1, 256)`` of MATD3 and MADDPG on their defaults with the narrow layers as shipped, over the same model
   with every layer on plain ``th.baddbmm`` (``StackedMLP.narrow`` off): the median (quartiles) of ``--pairs``
   ratios of updates/s, each of two blocks of 10 updates timed back to back.

    python benchmarks/narrow_layers.py               # one torch thread, as stapp train
    python benchmarks/narrow_layers.py --threads 2
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch as th

from stapp_sb3 import MADDPG, MATD3, make_vec_env
from stapp_sb3.maddpg.policies import NarrowBaddbmm, StackedMLP

BATCH, HIDDEN = 256, 128


def layer_shapes(n_uavs: int) -> list[tuple[str, int, int, int]]:
    """(what, members, rows, fan_out) of the narrow layers of one update at N UAVs."""
    return [
        ("shared actor, actions", 1, BATCH * n_uavs, 2),
        ("twin shared critics, Q_1..Q_N", 2, BATCH, n_uavs),
        ("twin shared critics with the UAV-UAV head", 2, BATCH, 2 * n_uavs),
        ("first shared critic (actor step)", 1, BATCH, n_uavs),
    ]


def microseconds(function, calls: int) -> float:
    started = time.perf_counter()
    for _ in range(calls):
        function()
    return (time.perf_counter() - started) / calls * 1e6


def time_layer(members: int, rows: int, fan_out: int, repeats: int) -> dict[str, float]:
    inputs = th.randn(members, rows, HIDDEN, requires_grad=True)
    weight = th.randn(members, HIDDEN, fan_out, requires_grad=True)
    bias = th.randn(members, 1, fan_out, requires_grad=True)
    upstream = th.randn(members, rows, fan_out)
    # (the forward without autograd, the one with it) of each
    layers = {"baddbmm": (th.baddbmm, th.baddbmm), "NarrowBaddbmm": (NarrowBaddbmm.product, NarrowBaddbmm.apply)}

    def forward(layer):
        with th.no_grad():
            layer(bias, inputs, weight)

    def forward_backward(layer):
        layer(bias, inputs, weight).backward(upstream)

    times: dict[str, list[float]] = {f"{name} {kind}": [] for name in layers for kind in ("fwd", "fwd+bwd")}
    for _ in range(repeats):
        for name, (product, layer) in layers.items():
            times[f"{name} fwd"].append(microseconds(lambda product=product: forward(product), 50))
            times[f"{name} fwd+bwd"].append(microseconds(lambda layer=layer: forward_backward(layer), 50))
    return {name: statistics.median(values) for name, values in times.items()}


def plain(model) -> None:
    """Every StackedMLP layer of ``model`` on plain ``th.baddbmm``."""
    for module in model.policy.modules():
        if isinstance(module, StackedMLP):
            module.narrow = tuple(False for _ in module.narrow)


def build(algorithm, n_uavs: int):
    env = make_vec_env(8, seed=0, n_uavs=n_uavs, n_threats=2 if n_uavs == 3 else 4)
    model = algorithm("MlpPolicy", env, learning_starts=0, batch_size=BATCH, seed=0, device="cpu")
    model.learn(8 * 300)  # fill the buffer
    return model


def updates_per_second(model, updates: int) -> float:
    started = time.perf_counter()
    for _ in range(updates):
        model.train(1, BATCH)
    return updates / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-uavs", type=int, nargs="+", default=[3, 5])
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (stapp train's default: 1)")
    parser.add_argument("--repeats", type=int, default=7, help="interleaved repeats of each layer timing")
    parser.add_argument("--pairs", type=int, default=20, help="paired blocks of each whole-update ratio")
    args = parser.parse_args()
    if min(args.n_uavs) < 2:
        parser.error(f"--n-uavs: expected numbers >= 2, got {args.n_uavs}")
    if args.repeats < 1 or args.pairs < 1:
        parser.error("--repeats and --pairs: expected integers >= 1")
    th.set_num_threads(args.threads)
    print(f"torch {th.__version__}, {th.get_num_threads()} threads; hidden width {HIDDEN}, batch {BATCH}")
    print()
    print(
        "| N | layer | members x rows x fan_out | baddbmm fwd (us) | NarrowBaddbmm fwd (us) | baddbmm fwd+bwd (us)"
        " | NarrowBaddbmm fwd+bwd (us) | fwd+bwd speed-up |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n_uavs in args.n_uavs:
        for what, members, rows, fan_out in layer_shapes(n_uavs):
            times = time_layer(members, rows, fan_out, args.repeats)
            print(
                f"| {n_uavs} | {what} | {members} x {rows} x {fan_out} | {times['baddbmm fwd']:.0f}"
                f" | {times['NarrowBaddbmm fwd']:.0f} | {times['baddbmm fwd+bwd']:.0f}"
                f" | {times['NarrowBaddbmm fwd+bwd']:.0f}"
                f" | {times['baddbmm fwd+bwd'] / times['NarrowBaddbmm fwd+bwd']:.2f}x |"
            )
    print()
    print("| N | algorithm | updates/s, narrow layers | updates/s, plain baddbmm | ratio, median (quartiles) |")
    print("|---|---|---|---|---|")
    for n_uavs in args.n_uavs:
        for algorithm in (MATD3, MADDPG):
            models = {"shipped": build(algorithm, n_uavs), "plain": build(algorithm, n_uavs)}
            plain(models["plain"])
            rates: dict[str, list[float]] = {name: [] for name in models}
            for pair in range(args.pairs):
                order = ("shipped", "plain") if pair % 2 == 0 else ("plain", "shipped")
                for name in order:
                    rates[name].append(updates_per_second(models[name], 10))
            ratios = np.array(rates["shipped"]) / np.array(rates["plain"])
            low, middle, high = np.percentile(ratios, [25, 50, 75])
            print(
                f"| {n_uavs} | {algorithm.__name__} | {statistics.median(rates['shipped']):.0f}"
                f" | {statistics.median(rates['plain']):.0f} | {middle:.2f}x ({low:.2f}-{high:.2f}) |"
            )


if __name__ == "__main__":
    main()
