"""bench/loc.py counts code lines: not blank ones, not comments, strings and docstrings included."""
import importlib.util
from pathlib import Path

SPEC = importlib.util.spec_from_file_location("loc", Path(__file__).resolve().parents[1] / "bench" / "loc.py")
loc = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(loc)


def test_code_lines_skip_blank_and_comment_lines_only():
    source = '"""A docstring\n\non three lines."""\n\n# a comment\nx = "# not a comment"  # trailing\n    \ny = (1,\n     2)\n'
    assert loc.code_lines(source) == 3 + 1 + 2


def test_count_groups_by_folder_depth():
    files = {"a/b/c.py": "x = 1\n", "a/d.py": "y = 2\nz = 3\n", "top.py": "# only a comment\n"}
    assert loc.count(files) == {".": 0, "a": 3}
    assert loc.count(files, depth=2) == {".": 0, "a": 2, "a/b": 1}
