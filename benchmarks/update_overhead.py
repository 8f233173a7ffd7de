"""The minibatch gather of the MATD3 update against what it replaced, in one process with interleaved repeats
(medians), default MATD3 at 8 sub-envs, 2 x 128 networks, spec observations, torch on one thread (``stapp train``'s
default): a minibatch of 256 joint transitions gathered by ``JointReplayBuffer.sample`` (``np.take`` along the
flattened vector-step x sub-env axis) against indexing the buffer's two axes, as it did before 0.2.2.

    python benchmarks/update_overhead.py              # N = 5
    python benchmarks/update_overhead.py --n-uavs 3
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
import torch as th
from train_throughput import build, time_updates  # this folder is on sys.path when a script in it runs


def per_call_us(call, n_calls: int) -> float:
    return 1e6 / time_updates(call, n_calls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-uavs", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=11)
    args = parser.parse_args()
    th.set_num_threads(1)
    model = build("matd3", args.n_uavs)  # train_throughput.py's MATD3, its buffer filled
    print(f"torch {th.__version__}, 1 thread, N = {args.n_uavs}, {args.repeats} interleaved repeats, medians")
    buffer = model.replay_buffer
    samplers = {"two-axis indexing": lambda: two_axis_sample(buffer, 256), "sample": lambda: buffer.sample(256)}
    times: dict[str, list[float]] = {name: [] for name in samplers}
    for _ in range(args.repeats):
        for name, sample in samplers.items():
            times[name].append(per_call_us(sample, 500))
    slow, fast = (statistics.median(times[name]) for name in samplers)
    print("| what is timed | two-axis indexing (us) | JointReplayBuffer.sample (us) | ratio |")
    print("|---|---|---|---|")
    print(f"| a minibatch of 256 joint transitions | {slow:.0f} | {fast:.0f} | {slow / fast:.2f}x |")


def two_axis_sample(buffer, batch_size: int) -> list[th.Tensor]:
    """The sampler before 0.2.2: the same random draws, each array indexed by (step, sub-env)."""
    steps = np.random.randint(0, buffer.buffer_size if buffer.full else buffer.pos, size=batch_size)
    subs = np.random.randint(0, buffer.n_sub_envs, size=batch_size)
    dones = buffer.dones[steps, subs] * (1 - buffer.timeouts[steps, subs])
    arrays = (buffer.observations, buffer.actions, buffer.next_observations)
    picked = [array[steps, subs] for array in arrays] + [dones[:, None], buffer.rewards[steps, subs]]
    return [th.from_numpy(array) for array in picked]


if __name__ == "__main__":
    main()
