"""What the log checks share to show that they can fail: copies of a run directory with one
fault each, and the requirement that the check refuses every copy."""

import pathlib
import shutil
import sys
import tempfile


def edit_line(path, pick, change):
    """Rewrites the first line of `path` that `pick` selects, as `change` returns it (a list
    of lines: empty to remove it)."""
    lines = path.read_text().splitlines(keepends=True)
    index = next(i for i, line in enumerate(lines) if pick(line))
    lines[index:index + 1] = change(lines[index])
    path.write_text("".join(lines))


def flip_last_hex_digit(text):
    """`text` with its last hexadecimal digit before the line end changed."""
    body = text.rstrip("\n")
    return [body[:-1] + ("0" if body[-1] != "0" else "1") + "\n"]


def require_refusals(check, out, faults):
    """Runs `check` on a copy of `out` for each fault of `faults` (name: (file, pick, change),
    as `edit_line` takes them) and exits non-zero if one copy is not refused (AssertionError);
    prints each refusal."""
    with tempfile.TemporaryDirectory() as work:
        for name, (file, pick, change) in faults.items():
            copy = pathlib.Path(work) / name.replace(" ", "-")
            shutil.copytree(out, copy)
            edit_line(copy / file, pick, change)
            try:
                check(copy)
            except AssertionError as refused:
                print(f"refused, {name}: {refused}")
            else:
                sys.exit(f"the check did not refuse the copy of {out} with {name}")
