#!/usr/bin/env python3
"""Run by CTest: every flag that README.md and docs/*.md give to a command must be one of that
command's flags (its --help), so that a renamed or removed flag cannot leave a command in the
docs that no longer runs. A command's flags are read from where its name appears up to the end of
the code span, table cell, shell command or line.
Usage: documented_flags.py SOURCE_DIR SAC COMPARE_ALGORITHMS PYTHON"""
import glob
import os
import re
import subprocess
import sys

source, sac, compare_algorithms, python = sys.argv[1:5]


def help_text(cmd):
    done = subprocess.run(cmd + ["--help"], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"documented_flags.py: {' '.join(cmd)} --help failed ({done.returncode}): {done.stderr}")
    return done.stdout


# The commands the docs run, by the pattern that names them there.
commands = {rf"sac {sub}\b": help_text([sac, sub]) for sub in ("train", "eval", "plot", "ablate")}
commands[r"scripts/run\b"] = commands[r"sac train\b"]  # scripts/run passes its arguments to sac train
commands[r"compare_algorithms\b"] = help_text([compare_algorithms])
for script in ("compare", "small_returns"):
    commands[rf"bench/{script}\b"] = help_text([python, "-B", os.path.join(source, "bench", script)])

unknown = []
documents = [os.path.join(source, "README.md")] + sorted(glob.glob(os.path.join(source, "docs", "*.md")))
for path in documents:
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            for pattern, text in commands.items():
                for found in re.finditer(pattern + r"([^`|\n;&]*)", line):
                    for flag in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", found.group(1)):
                        if not re.search(r"(?<![\w-])" + re.escape(flag) + r"(?![\w-])", text):
                            unknown.append(f"{os.path.relpath(path, source)}:{number}: {found.group(0).strip()[:60]}...: {flag}")
if unknown:
    sys.exit("documented_flags.py: flags the docs give that the command does not take:\n" + "\n".join(unknown))
print(f"documented_flags.py: every flag in {len(documents)} documents is its command's")
