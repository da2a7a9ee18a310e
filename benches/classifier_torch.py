"""The classifier network in PyTorch, timed in the same run as pinch's burn-flex network, for the
issue's inference and training comparison (paper §III-E.3; `crates/classify/src/model.rs`).

    cargo build --release -p pinch
    python3 benches/classifier_torch.py [--pinch target/release/pinch] [--threads 1 2] [--input-px 300]

The network is the one pinch trains: ResNet18 (torchvision's BasicBlock trunk) with a 5-channel
7x7/2 stem, global average pooling and a 512 -> 256 -> 22 head, logits out. For each thread count
it first runs `pinch bench classifier --threads N --json` (burn-flex on a rayon pool of N), then
times PyTorch with `torch.set_num_threads(N)` on the same shapes: inference at batch 1 and 8
(eval mode, no autograd) and one Adam step with cross-entropy at batch 8, and prints both with
the ratio torch / pinch (above 1: pinch is faster). `--json` prints everything as one object.
PyTorch is not a dependency of pinch or of its tests; install it (CPU is enough) to run this.
"""

import argparse
import json
import statistics
import subprocess
import sys
import time

import torch
from torch import nn


class BasicBlock(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        identity = x if self.downsample is None else self.downsample(x)
        y = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(y)) + identity)


class ClassifierNet(nn.Module):
    def __init__(self, in_channels=5, num_classes=22):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        widths = [(64, 64, 1), (64, 128, 2), (128, 256, 2), (256, 512, 2)]
        self.layers = nn.Sequential(
            *[nn.Sequential(BasicBlock(cin, cout, s), BasicBlock(cout, cout, 1)) for cin, cout, s in widths]
        )
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc1 = nn.Linear(512, 256)
        self.fc2 = nn.Linear(256, num_classes)

    def forward(self, x):
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = torch.flatten(self.avgpool(self.layers(x)), 1)
        return self.fc2(self.relu(self.fc1(x)))


def timing(samples_s):
    ordered = sorted(s * 1e6 for s in samples_s)
    at = lambda q: ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]  # noqa: E731
    return {"median_us": at(0.5), "p95_us": at(0.95), "mean_us": statistics.fmean(ordered)}


def timed(n, f):
    f()
    samples = []
    for _ in range(n):
        start = time.perf_counter()
        f()
        samples.append(time.perf_counter() - start)
    return timing(samples)


def time_torch(threads, side, iterations, train_steps):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    net = ClassifierNet().eval()
    result = {}
    with torch.inference_mode():
        for batch in (1, 8):
            x = torch.randn(batch, 5, side, side)
            result[f"inference_batch_{batch}"] = timed(iterations, lambda: net(x))
    net = ClassifierNet().train()
    adam = torch.optim.Adam(net.parameters(), lr=2e-5, weight_decay=1e-4)
    loss_fn = nn.CrossEntropyLoss()
    x, targets = torch.randn(8, 5, side, side), torch.arange(8)

    def step():
        adam.zero_grad(set_to_none=True)
        loss_fn(net(x), targets).backward()
        adam.step()

    result["adam_step_batch_8"] = timed(train_steps, step)
    return result


def time_pinch(pinch, threads, side, iterations, train_steps):
    command = [
        pinch, "bench", "classifier", "--json", "--threads", str(threads), "--input-px", str(side),
        "--iterations", str(iterations), "--train-steps", str(train_steps),
    ]  # fmt: skip
    out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pinch", default="target/release/pinch", help="the pinch binary")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--input-px", type=int, default=300)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--train-steps", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    for threads in args.threads:
        pinch = time_pinch(args.pinch, threads, args.input_px, args.iterations, args.train_steps)
        torch_t = time_torch(threads, args.input_px, args.iterations, args.train_steps)
        rows.append({"threads": threads, "pinch_burn_flex": pinch, "pytorch": torch_t})
    if args.json:
        print(json.dumps({"torch_version": torch.__version__, "input_px": args.input_px, "rows": rows}, indent=2))
        return
    print(f"classifier network 5x{args.input_px}x{args.input_px}, medians in ms (PyTorch {torch.__version__})")
    print(f"{'threads':>7}  {'measure':<18} {'pinch':>9} {'pytorch':>9} {'torch/pinch':>11}")
    for row in rows:
        for name in ("inference_batch_1", "inference_batch_8", "adam_step_batch_8"):
            ours, theirs = row["pinch_burn_flex"][name]["median_us"] / 1e3, row["pytorch"][name]["median_us"] / 1e3
            print(f"{row['threads']:>7}  {name:<18} {ours:>9.1f} {theirs:>9.1f} {theirs / ours:>11.2f}")


if __name__ == "__main__":
    sys.exit(main())
