#!/usr/bin/python3
"""Compiles every C++ block (```cpp) of README.md and docs/**/*.md, so that no snippet rots.

A block is a whole translation unit, compiled as it stands, unless the line right before
its fence says otherwise:

    <!-- snippet: fragment NAME -->          part of a program: tests/snippets/NAME.cpp.in
    <!-- snippet: not compiled: REASON -->   not C++ to compile (pseudo-code); says why

A wrapper holds only what its page leaves out on purpose (a function around
statements, the names the prose implies), never a header the page should show, and
one `// @snippet` line per block: the blocks of one page that name it fill those lines
in page order and compile as one unit, with their #include lines first (an #include
cannot stand inside a function). Diagnostics name the page's own lines. Prints one line
per unit; exits 1 if any fails to compile.

    check.py SOURCE_DIR --cxx g++ [--includes DIR|DIR...] [--jobs N] [--out DIR]
"""

import argparse
import concurrent.futures
import glob
import os
import re
import subprocess
import sys
import tempfile
import time

MARKER = re.compile(r"^<!-- snippet: (?:fragment (?P<wrapper>[a-z0-9-]+)|not compiled: (?P<reason>\S.*?)) -->$")
SLOT = "// @snippet"
CPP_FENCES = ("```cpp", "```c++")


def blocks(path, rel):
    """The C++ blocks of one page: (first line number, lines, marker match or None)."""
    lines = open(path, encoding="utf-8").read().splitlines()
    found, i = [], 0
    while i < len(lines):
        line = lines[i].strip()
        if line.startswith("<!-- snippet:"):
            if not MARKER.match(line):
                sys.exit(f"{rel}:{i + 1}: unknown marker {line!r} (tests/snippets/check.py lists them)")
            if i + 1 == len(lines) or lines[i + 1].strip() not in CPP_FENCES:
                sys.exit(f"{rel}:{i + 1}: a snippet marker must stand on the line right before a ```cpp fence")
        if line in CPP_FENCES:
            indent = len(lines[i]) - len(lines[i].lstrip())
            end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
            if end is None:
                sys.exit(f"{rel}:{i + 1}: the block has no closing fence")
            marker = MARKER.match(lines[i - 1].strip()) if i else None
            found.append((i + 2, [text[indent:] for text in lines[i + 1:end]], marker))
            i = end
        i += 1
    return found


def at(line, rel):
    return f'#line {line} "{rel}"'


def units(root):
    """(name, source text) of every unit to compile, and the blocks not compiled."""
    pages = [os.path.join(root, "README.md")] + sorted(glob.glob(os.path.join(root, "docs", "**", "*.md"), recursive=True))
    made, skipped = [], []
    for path in pages:
        rel = os.path.relpath(path, root)
        fragments, page = {}, []
        for first, lines, marker in blocks(path, rel):
            if marker is None:
                page.append((first, f"{rel}:{first}", "\n".join([at(first, rel)] + lines) + "\n"))
            elif marker["reason"]:
                skipped.append(f"{rel}:{first} ({marker['reason']})")
            else:
                fragments.setdefault(marker["wrapper"], []).append((first, lines))
        for name, parts in fragments.items():
            wrapper_rel = f"tests/snippets/{name}.cpp.in"
            wrapper_path = os.path.join(root, wrapper_rel)
            if not os.path.exists(wrapper_path):
                sys.exit(f"{rel}:{parts[0][0]}: no wrapper {wrapper_rel}")
            wrapper = open(wrapper_path, encoding="utf-8").read().splitlines()
            slots = [k for k, line in enumerate(wrapper) if line.strip() == SLOT]
            if len(slots) != len(parts):
                sys.exit(f"{wrapper_rel}: {len(slots)} '{SLOT}' lines for the {len(parts)} blocks of {rel} that name it")
            head, body, done = [], [], 0
            for (first, lines), slot in zip(parts, slots):
                body += [at(done + 1, wrapper_rel)] + wrapper[done:slot]
                for n, text in enumerate(lines):
                    if text.lstrip().startswith("#include"):
                        head += [at(first + n, rel), text]
                body += [at(first, rel)] + ["" if t.lstrip().startswith("#include") else t for t in lines]
                done = slot + 1
            body += [at(done + 1, wrapper_rel)] + wrapper[done:]
            page.append((parts[0][0], f"{rel}:{parts[0][0]} ({len(parts)} in {wrapper_rel})", "\n".join(head + body) + "\n"))
        made += [unit[1:] for unit in sorted(page)]
    return made, skipped


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root")
    parser.add_argument("--cxx", default="g++")
    parser.add_argument("--includes", default="", help="include folders, separated by |")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--out", help="where the units are written (default: a temporary folder)")
    args = parser.parse_args()

    made, skipped = units(args.root)
    out = args.out or tempfile.mkdtemp(prefix="bmpc-snippets-")
    os.makedirs(out, exist_ok=True)
    flags = ["-std=c++20", "-fsyntax-only"] + [f"-I{d}" for d in args.includes.split("|") if d]

    def compile_unit(k, name, text):
        source = os.path.join(out, f"unit{k}.cpp")
        with open(source, "w", encoding="utf-8") as f:
            f.write(text)
        t0 = time.monotonic()
        done = subprocess.run([args.cxx, *flags, source], cwd=args.root, capture_output=True, text=True)
        return name, done.returncode, done.stderr, time.monotonic() - t0

    failed = 0
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for name, code, err, seconds in pool.map(lambda u: compile_unit(*u), ((k, *u) for k, u in enumerate(made))):
            print(f"{'ok' if code == 0 else 'FAILED'} {name} ({seconds:.1f} s)")
            if code != 0:
                failed += 1
                print(err)
    for name in skipped:
        print(f"not compiled: {name}")
    if failed:
        sys.exit(f"{failed} of {len(made)} units do not compile")
    print(f"all {len(made)} units compile ({len(skipped)} blocks marked as not compiled)")


if __name__ == "__main__":
    main()
