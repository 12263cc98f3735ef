"""Lines of Python code per folder: non-blank lines that are not only a comment (docstrings count).

    python bench/loc.py                      # the working tree
    python bench/loc.py --rev 2b537e0        # a commit (read with git, the working tree untouched)
    python bench/loc.py --depth 2 --json     # sub-packages too (controller/bus), machine-readable

Lines are told apart with the tokenizer, so a ``#`` inside a string is code.
"""
from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys
import tokenize
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOT_CODE = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
            tokenize.ENCODING, tokenize.ENDMARKER}


def code_lines(source: str) -> int:
    """Source lines on which some token other than a comment or a line break starts or continues."""
    lines = set()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type not in NOT_CODE:
            lines.update(range(token.start[0], token.end[0] + 1))
    return len(lines)


def python_files(rev: str | None) -> dict[str, str]:
    """path -> source of every tracked .py file, at ``rev`` or in the working tree."""
    listing = ["git", "ls-tree", "-r", "--name-only", rev] if rev else ["git", "ls-files"]
    names = subprocess.run(listing, cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    names = [n for n in names if n.endswith(".py")]
    if rev is None:
        return {n: (ROOT / n).read_text(encoding="utf-8") for n in names if (ROOT / n).is_file()}
    return {n: subprocess.run(["git", "show", f"{rev}:{n}"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout for n in names}


def count(files: dict[str, str], depth: int = 1) -> dict[str, int]:
    """Code lines per folder (the first ``depth`` path parts; files at the root under ".")."""
    totals: Counter = Counter()
    for name, source in files.items():
        parts = name.split("/")[:-1]
        totals["/".join(parts[:depth]) or "."] += code_lines(source)
    return dict(sorted(totals.items()))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python bench/loc.py", description=__doc__.split("\n")[0])
    parser.add_argument("--rev", help="a git revision to count instead of the working tree")
    parser.add_argument("--depth", type=int, default=1, help="folder depth (1: top-level folders)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    if args.depth < 1:
        parser.error("--depth must be >= 1")
    try:
        totals = count(python_files(args.rev), args.depth)
    except subprocess.CalledProcessError as exc:
        parser.error(f"--rev {args.rev}: git could not read it ({exc.stderr.strip().splitlines()[-1]})")
    totals["total"] = sum(totals.values())
    if args.json:
        print(json.dumps(totals, indent=1))
    else:
        width = max(map(len, totals))
        print("\n".join(f"{folder:<{width}}  {lines:>6}" for folder, lines in totals.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
