"""Issue #6's small Pendulum setting and its fixed-start evaluation, shared by bench/compare and
bench/small_returns so that the two always run the same thing.

Hidden (64, 64), batch 100, 100 random start steps, lr 1e-3, 10,000 steps, one update per step.
The issue leaves tau open: 0.01 (not the tutorial's 0.005), chosen on seeds 0-39 and checked on
40-79 (bench/small_returns, docs/benchmarks.md).
"""
import re
import subprocess

# `sac train` options of the setting (seed, output folder and threads are the caller's).
SAC_TRAIN = ["--env", "pendulum", "--hidden", "64", "--batch-size", "100", "--start-steps", "100", "--actor-lr", "1e-3",
             "--critic-lr", "1e-3", "--alpha-lr", "1e-3", "--tau", "0.01", "--steps", "10000", "-q", "--no-plot"]
# The same setting for the PyTorch reference's `train` command (seed 0).
REFERENCE_TRAIN = ["train", "--steps", "10000", "--start-steps", "100", "--hidden", "64", "--batch", "100", "--lr", "1e-3",
                   "--tau", "0.01", "--seed", "0"]


# Episodes and seed of the fixed-start evaluation (the reference's script draws the same starts:
# sac_reference.py's sac_eval_starts).
FIXED_STARTS, FIXED_SEED = 100, 777


def fixed_start_return(sac, checkpoint):
    """Mean deterministic return of a checkpoint's policy on one fixed set of FIXED_STARTS starts
    (the same for every run): `sac eval --episodes 100 --seed 777`."""
    text = subprocess.run([sac, "eval", "--checkpoint", checkpoint, "--episodes", str(FIXED_STARTS), "--seed", str(FIXED_SEED)],
                          check=True, capture_output=True, text=True).stdout
    # "pendulum: mean return R +- S over 100 episodes ..." (tests/cli/eval_options.cmake checks
    # that this reads what `sac eval` prints)
    found = re.search(r"mean return (-?[0-9.]+) \+- ", text)
    if found is None:
        raise RuntimeError(f"sac eval printed no mean return: {text!r}")
    return float(found.group(1))
