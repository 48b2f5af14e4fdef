"""``make bench``: training throughput of one process against two under torchrun.

A small depth-patch classifier with batch norm (three conv + BN + ReLU + pooling blocks
on 126x48 inputs, the size of paper 000's DONet patches) trains on random data through
:func:`perceptlab.train.fit` for a fixed number of steps at a global batch of 16: in one
process on one torch thread, in one process on two, and as two torchrun processes
(gloo, a DistributedSampler, synchronized batch norm) on one thread each, the same two
cores. On a two-core machine expect no gain from two processes (the gradient all-reduce
and the batch-norm synchronization only add work); they are for several GPUs or
machines. With a CUDA device, one process on the GPU is timed too. fp32; samples per
second over fit's epoch times after a warm-up epoch. On a loaded machine two threads of
one process can be much slower than one (they wait for each other): the load is recorded.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import torch

STEPS = 6
BATCH = 16


def _net() -> torch.nn.Module:
    from torch import nn

    def block(c_in, c_out, pool):
        return [nn.Conv2d(c_in, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out),
                nn.ReLU(inplace=True), nn.MaxPool2d(pool)]  # fmt: skip

    layers = block(1, 24, (3, 2)) + block(24, 48, (3, 2)) + block(48, 64, 2)
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(64 * 7 * 6, 2))


def _train(device: str, steps: int) -> dict:
    """Rank 0's view of one fit run: samples per second over the timed epochs."""
    from torch.utils.data import DataLoader, TensorDataset

    from perceptlab.train import fit

    g = torch.Generator().manual_seed(0)
    data = TensorDataset(torch.rand(256, 1, 126, 48, generator=g),
                         torch.randint(0, 2, (256,), generator=g))  # fmt: skip
    torch.manual_seed(0)
    model = _net()

    def loss_fn(m, b, dev):
        return torch.nn.functional.cross_entropy(m(b[0].to(dev)), b[1].to(dev))

    res = fit(model, DataLoader(data, batch_size=BATCH, shuffle=True), loss_fn=loss_fn,
              optimizer=torch.optim.Adam(model.parameters()), epochs=3, steps_per_epoch=steps,
              device=device, progress=False)  # fmt: skip
    seconds = sum(h["seconds"] for h in res.history[1:])  # the first epoch warms up
    return {"samples_per_s": round(2 * steps * BATCH / seconds, 1), "seconds": round(seconds, 2)}


def _worker(out: str, device: str, steps: int) -> None:
    from perceptlab import distributed as ddp
    from perceptlab.io import write_json

    ctx = ddp.init(device)
    result = _train(device, steps)
    if ctx.is_main:
        write_json(out, {**result, "processes": ctx.world_size, "threads": torch.get_num_threads()})
    ddp.shutdown()


def _launch(nproc: int, threads: int, device: str, steps: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp, socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        out = Path(tmp) / "bench.json"
        env = dict(os.environ, OMP_NUM_THREADS=str(threads), GLOO_SOCKET_IFNAME="lo")
        cmd = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={nproc}",
               "--master_addr=127.0.0.1", f"--master_port={port}", "-m",
               "perceptlab.distributed_bench", "--worker", str(out), device,
               str(steps)]  # fmt: skip
        subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=1200)
        return json.loads(out.read_text())


def run(quick: bool = False) -> dict:
    steps = 3 if quick else STEPS
    single = _launch(1, 1, "cpu", steps)
    one = _launch(1, 2, "cpu", steps)
    two = _launch(2, 1, "cpu", steps)
    out = {
        "cnn_train_samples_per_s_1proc_1thread": single["samples_per_s"],
        "cnn_train_samples_per_s_1proc_2threads": one["samples_per_s"],
        "cnn_train_samples_per_s_2proc_1thread": two["samples_per_s"],
        # against the faster single-process setting (on a loaded machine: one thread)
        "speedup_2proc": round(
            two["samples_per_s"] / max(one["samples_per_s"], single["samples_per_s"]), 2
        ),
        "global_batch": BATCH,
        "steps_timed": 2 * steps,
        "load_average": os.getloadavg(),
    }
    if torch.cuda.is_available():
        out["cnn_train_samples_per_s_1gpu"] = _launch(1, 2, "cuda", steps)["samples_per_s"]
    return out


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--worker":
        torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
        _worker(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
