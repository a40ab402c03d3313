#!/usr/bin/env python3
"""The manual's generated command-line reference, and the checks that keep the manual true.

    scripts/docs.py cli BIN_DIR              print docs/reference/cli.md from the binaries' --help
    scripts/docs.py python                   print docs/reference/python.md from the vfx package
    scripts/docs.py commands BIN_DIR FILE... check every command shown in FILE's code blocks
    scripts/docs.py links FILE...            check every relative link and its #anchor

`cli` runs each binary's `--help` and `help <command>` (clap's own text) and prints them as one
Markdown page. `commands` finds, in the fenced code blocks of each Markdown FILE, every line that
runs one of the project's binaries (`./target/release/NAME`, `target/release/NAME`, optionally
after `sudo`) and checks that its subcommand exists and that every `--flag` it uses is one that
the subcommand's help lists. `links` resolves every relative link `[..](path#anchor)` against the
files and their headings (GitHub's slugs). Each check prints one line per finding naming the file
and line, and exits 1 if there is any. bench/tests/docs.rs runs all three.
"""

import os
import re
import shlex
import subprocess
import sys

BINARIES = ["executive", "bench", "plant", "observer", "controller", "vfx-link"]


def run_help(bin_dir, name, *sub):
    exe = os.path.join(bin_dir, name)
    args = [exe, "help", *sub] if sub else [exe, "--help"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=30,
                       env={**os.environ, "COLUMNS": "100"})
    if r.returncode != 0:
        sys.exit(f"{' '.join(args)} failed with {r.returncode}: {r.stderr.strip()}")
    return r.stdout.rstrip() + "\n"


def subcommands(help_text):
    """The names listed under clap's `Commands:` heading, without `help`."""
    out, inside = [], False
    for line in help_text.splitlines():
        if line.strip() == "Commands:":
            inside = True
            continue
        if inside:
            m = re.match(r"^  (\S+)", line)
            if m:
                if m.group(1) != "help":
                    out.append(m.group(1))
            elif line.strip() and not line.startswith("   "):
                break
    return out


def cli(bin_dir):
    page = [
        "# Command-line reference",
        "",
        "Generated from the binaries' own help (`scripts/docs.py cli target/release >",
        "docs/reference/cli.md`); a test fails when this page differs from what the binaries print.",
        "",
    ]
    for name in BINARIES:
        top = run_help(bin_dir, name)
        page += [f"## {name}", "", "```text", top.rstrip(), "```", ""]
        for sub in subcommands(top):
            page += [f"### {name} {sub}", "", "```text", run_help(bin_dir, name, sub).rstrip(),
                     "```", ""]
    sys.stdout.write("\n".join(page))


def python_reference():
    """The installed `vfx` package's public API, from its signatures and docstrings."""
    import inspect
    import vfx

    def doc(obj):
        return inspect.cleandoc(obj.__doc__) if obj.__doc__ else ""

    def signature(obj):
        try:
            text = str(inspect.signature(obj))
        except (TypeError, ValueError):
            return ""
        # Annotations are strings in the sources (`from __future__` style): show them bare.
        text = re.sub(r'"([^"]*)"', lambda m: m.group(1).replace("'", ""), text)
        return re.sub(r"(: |-> )'([^']*)'", r"\1\2", text)

    page = [
        "# Python reference: the `vfx` package",
        "",
        "Generated from the package's signatures and docstrings (`scripts/docs.py python >",
        "docs/reference/python.md`, with the package installed); a test fails when this page",
        "differs. How to use it: [../python.md](../python.md).",
        "",
        "## `vfx`",
        "",
        doc(vfx),
        "",
    ]
    modules = [("vfx", vfx), ("vfx.naming", vfx.naming)]
    for modname, module in modules:
        names = module.__all__ if hasattr(module, "__all__") else [
            n for n, v in vars(module).items()
            if not n.startswith("_") and getattr(v, "__module__", None) == module.__name__
            and (inspect.isfunction(v) or inspect.isclass(v))]
        if modname != "vfx":
            page += [f"## `{modname}`", "", doc(module), ""]
        for name in names:
            obj = getattr(module, name)
            if inspect.ismodule(obj):
                continue
            if inspect.isclass(obj):
                # The contract's samples and codes are generated: their fields are in the contract.
                if obj.__module__ == "vfx.contract":
                    page += [f"### `{modname}.{name}`", "",
                             (doc(obj).split("\n")[0] if doc(obj) else "")
                             or "Built from the contract (docs/contract.md lists its fields or codes).", ""]
                    continue
                page += [f"### class `{modname}.{name}`", "", doc(obj), ""]
                for mname, member in inspect.getmembers(obj):
                    if mname.startswith("_") and mname != "__init__":
                        continue
                    raw = inspect.getattr_static(obj, mname)
                    if isinstance(raw, staticmethod):
                        fn = raw.__func__
                    elif isinstance(raw, classmethod):
                        fn = member  # bound to the class: its signature has no `cls`
                    elif isinstance(raw, property):
                        page += [f"- `{name}.{mname}` (property): {doc(raw)}".rstrip(), ""]
                        continue
                    else:
                        fn = member
                    if not callable(fn) or getattr(fn, "__module__", "").split(".")[0] != "vfx":
                        continue
                    if mname == "__init__" and not fn.__doc__:
                        continue
                    page += [f"#### `{name}.{mname}{signature(fn)}`", "", doc(fn), ""]
            elif callable(obj):
                page += [f"### `{modname}.{name}{signature(obj)}`", "", doc(obj), ""]
            else:
                page += [f"### `{modname}.{name}` = `{obj!r}`", ""]
    text = "\n".join(page)
    while "\n\n\n" in text:
        text = text.replace("\n\n\n", "\n\n")
    sys.stdout.write(text.rstrip() + "\n")


def flags_of(help_text):
    """Every long and short flag a help text lists."""
    flags = set(re.findall(r"(?<![\w-])(--[a-z0-9][a-z0-9-]*)", help_text))
    flags |= set(re.findall(r"(?<![\w-])(-[a-zA-Z])(?=[ ,])", help_text))
    return flags


def code_blocks(path):
    """(line number, text) of every line inside a fenced code block, continuation lines joined."""
    lines, inside, pending, start = [], False, "", 0
    with open(path, encoding="utf-8") as f:
        for no, line in enumerate(f, 1):
            if line.lstrip().startswith("```"):
                inside = not inside
                continue
            if not inside:
                continue
            text = line.rstrip("\n")
            if pending:
                pending += " " + text.strip()
            else:
                pending, start = text.strip(), no
            if pending.endswith("\\"):
                pending = pending[:-1]
                continue
            lines.append((start, pending))
            pending = ""
    return lines


def commands(bin_dir, files):
    helps = {}

    def help_of(name, sub):
        key = (name, sub)
        if key not in helps:
            helps[key] = run_help(bin_dir, name, *([sub] if sub else []))
        return helps[key]

    findings, checked = [], 0
    exe = re.compile(r"^(?:\S*/)?target/release/(" + "|".join(map(re.escape, BINARIES)) + r")$")
    for path in files:
        for no, line in code_blocks(path):
            code = line.split(" #", 1)[0].strip()
            for part in re.split(r"\s*(?:&&|\|\||;|\|)\s*", code):
                try:
                    words = shlex.split(part)
                except ValueError:
                    continue
                while words and (words[0] == "sudo" or "=" in words[0] and not words[0].startswith("-")):
                    words = words[1:]
                if not words or not exe.match(words[0]):
                    continue
                name = exe.match(words[0]).group(1)
                top = help_of(name, None)
                subs = subcommands(top)
                sub = None
                if subs:
                    if len(words) < 2 or words[1] not in subs:
                        findings.append(f"{path}:{no}: `{name}` has no command "
                                        f"`{words[1] if len(words) > 1 else ''}` (it has {', '.join(subs)})")
                        continue
                    sub = words[1]
                known = flags_of(help_of(name, sub))
                for w in words[1:]:
                    flag = w.split("=", 1)[0]
                    if re.match(r"^--?[a-zA-Z]", flag) and flag not in known:
                        findings.append(f"{path}:{no}: `{name}{' ' + sub if sub else ''}` has no flag `{flag}`")
                checked += 1
    return findings, checked


def slug(heading):
    """GitHub's anchor for a heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def anchors(path):
    out, inside = set(), False
    counts = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.lstrip().startswith("```"):
                inside = not inside
            if inside:
                continue
            m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
            if m:
                base = slug(re.sub(r"`", "", m.group(1)))
                n = counts.get(base, 0)
                counts[base] = n + 1
                out.add(base if n == 0 else f"{base}-{n}")
    return out


def links(files):
    findings, checked = [], 0
    link = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
    for path in files:
        inside = False
        with open(path, encoding="utf-8") as f:
            for no, line in enumerate(f, 1):
                if line.lstrip().startswith("```"):
                    inside = not inside
                if inside:
                    continue
                for target in link.findall(line):
                    if re.match(r"^[a-z]+:", target):
                        continue
                    file_part, _, anchor = target.partition("#")
                    dest = os.path.normpath(os.path.join(os.path.dirname(path), file_part)) if file_part else path
                    checked += 1
                    if not os.path.exists(dest):
                        findings.append(f"{path}:{no}: link to `{target}`: {dest} does not exist")
                        continue
                    if anchor and dest.endswith(".md") and anchor not in anchors(dest):
                        findings.append(f"{path}:{no}: link to `{target}`: {dest} has no heading #{anchor}")
    return findings, checked


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    what = sys.argv[1]
    if what == "cli" and len(sys.argv) == 3:
        cli(sys.argv[2])
        return
    if what == "python" and len(sys.argv) == 2:
        python_reference()
        return
    if what == "commands" and len(sys.argv) >= 4:
        findings, checked = commands(sys.argv[2], sys.argv[3:])
    elif what == "links" and len(sys.argv) >= 3:
        findings, checked = links(sys.argv[2:])
    else:
        sys.exit(__doc__)
    for f in findings:
        print(f)
    print(f"{what}: {checked} checked, {len(findings)} wrong", file=sys.stderr)
    sys.exit(1 if findings else 0)


if __name__ == "__main__":
    main()
