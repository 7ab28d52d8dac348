"""The input contract of every command: one error type, one YAML reader, one output-location check.

:class:`InputError` is what every user-facing input problem becomes (job, robot file, sweep and
tuning specs, damaged run directories, command-line options, output locations); ``str()`` is
``FILE[:LINE]: FIELD: REASON`` and the commands print ``error: <that>`` and exit 2 (docs/faults.md,
"The error contract"). ``JobError`` and ``ParameterError`` are its subclasses.

:func:`load` reads a YAML file the same way for every command:

- bytes decoded as UTF-8; anything else is refused naming the file and the line of the first bad byte;
- YAML 1.1 safe types, plus numbers in exponent form without a dot (``1e6``, ``1e-9``, ``2E+3``),
  which YAML 1.1 reads as strings; they are floats here;
- duplicate keys, aliases that contain themselves, documents whose aliases expand to more than
  :data:`MAX_NODES` nodes, integers too large for a float and NUL characters are refused with the
  line and the field;
- the result keeps the line of every key path (:class:`Document`).

:func:`dump` writes YAML that :func:`load` reads back as the same data (strings that would read as
numbers are quoted). :func:`check_output_dir` / :func:`make_output_dir` decide before anything runs
whether an output directory can be created and written.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import re
import shutil
import stat
from pathlib import Path
from typing import Any, NoReturn

import yaml

__all__ = ["InputError", "ArgumentParser", "exit_status_help", "Document", "MAX_NODES", "read_text", "parse",
           "load", "dump", "field_name", "check_output_dir", "make_output_dir", "remove_created"]

MAX_NODES = 200_000
# YAML 1.2 floats in exponent form that YAML 1.1 leaves as strings (no dot, or an unsigned exponent)
_EXP_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")
_BASE = getattr(yaml, "CSafeLoader", yaml.SafeLoader)   # libyaml's parser when PyYAML has it


class InputError(ValueError):
    """An input problem of a command. ``str()`` is ``FILE[:LINE]: FIELD: REASON``; a problem of a
    command-line option without a file (``path`` empty) is ``OPTION: REASON``."""

    def __init__(self, path: str | Path, line: int | None, field: str, reason: str) -> None:
        self.path = str(path)
        self.line = line
        self.field = field
        self.reason = reason
        path_, field_, reason_ = (_printable(x) for x in (self.path, field, reason))
        where = f"{path_}:{line}" if line is not None else path_
        super().__init__(f"{where}: {field_}: {reason_}" if self.path else f"{field_}: {reason_}")


def _printable(s: str) -> str:
    """``s`` on one line: control characters (newlines, NUL, ...) as escapes."""
    return s if s.isprintable() else "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)


def exit_status_help(*others: str) -> str:
    """The ``--help`` epilog of every command: its exit statuses, the error line's form."""
    codes = ", ".join(("0 done", *others, "2 bad input"))
    return (f"exit status: {codes}. Bad input (a file, a value, an option, an output location, a damaged "
            "run) prints one line 'error: FILE[:LINE]: FIELD: REASON' (or 'error: --OPTION: REASON') on "
            "stderr before anything is started or written (docs/faults.md).")


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors follow the contract: one line
    ``error: --OPTION: REASON`` (or ``error: REASON``), exit 2; negative numbers in exponent form
    (``-1e3``, ``-inf``) are values, not options."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self._negative_number_matcher = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$|^-(?:inf|nan)$")

    def error(self, message: str) -> NoReturn:
        m = re.match(r"argument ([^:]+): (.*)", message, re.S)
        text = f"{m.group(1).split('/')[0]}: {m.group(2)}" if m else message
        self.exit(2, f"error: {_printable(text)} (see --help)\n")


class _Loader(_BASE):  # type: ignore[misc,valid-type]
    pass


class _Dumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):  # type: ignore[misc]  # libyaml's emitter
    pass


for _cls in (_Loader, _Dumper):
    _cls.add_implicit_resolver("tag:yaml.org,2002:float", _EXP_FLOAT, list("-+0123456789."))


_PLAIN_KEY = re.compile(r"[^\s:'\"\\]+")


def field_name(where: tuple) -> str:
    """``("motions", 2, "speed")`` -> ``motions[2].speed``; ``()`` -> ``<top>``. A key with a space,
    colon or quote in it is quoted (``motions[0]["to:p1"]``, JSON string), so the error line stays
    unambiguous."""
    out = ""
    for k in where:
        if isinstance(k, int) and not isinstance(k, bool):
            out += f"[{k}]"
        elif isinstance(k, str) and _PLAIN_KEY.fullmatch(k):
            out += f".{k}" if out else k
        else:
            out += f"[{json.dumps(str(k), ensure_ascii=False)}]"
    return out or "<top>"


def read_text(path: str | Path) -> str:
    """The file as text; :class:`InputError` if it cannot be read or is not UTF-8."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise InputError(path, None, "<file>", "is a directory, not a file") from None
    except OSError as exc:
        raise InputError(path, None, "<file>", f"cannot read: {exc.strerror or exc}") from None
    except ValueError as exc:   # an embedded NUL in the path
        raise InputError(repr(str(path)), None, "<file>", f"not a usable path: {exc}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputError(path, line, "<file>",
                         f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None


class Document:
    """Plain data of a YAML text (dicts, lists, scalars) and the line (1-based) of every key path."""

    def __init__(self, path: str | Path, text: str) -> None:
        self.path = Path(path)
        self.lines: dict[tuple, int] = {}
        self._budget = MAX_NODES
        try:
            node = yaml.compose(text, Loader=_Loader)
        except yaml.reader.ReaderError as exc:   # a character YAML does not allow (NUL, other controls)
            line = text.count("\n", 0, exc.position) + 1 if isinstance(exc.position, int) else None
            what = f"#x{exc.character:04x}" if isinstance(exc.character, int) else repr(exc.character)
            raise InputError(self.path, line, "<yaml>",
                             f"not valid YAML: character {what} is not allowed ({exc.reason})") from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            line = mark.line + 1 if mark is not None else None
            raise InputError(self.path, line, "<yaml>",
                             f"not valid YAML: {getattr(exc, 'problem', None) or exc}") from None
        except (ValueError, RecursionError) as exc:   # e.g. libyaml on deep nesting
            raise InputError(self.path, None, "<yaml>", f"not valid YAML: {exc}") from None
        self.empty = node is None
        self._constructor = yaml.SafeLoader("")
        self._active: set[int] = set()
        try:
            self.data = None if node is None else self._build(node, ())
        except RecursionError:
            raise InputError(self.path, None, "<yaml>", "nested too deeply") from None

    # ------------------------------------------------------------------ building
    def _build(self, node: yaml.Node, where: tuple) -> Any:
        self._budget -= 1
        if self._budget < 0:
            raise self._at(node, where, f"more than {MAX_NODES} values (aliases expanding too far?)")
        self.lines.setdefault(where, node.start_mark.line + 1)
        if isinstance(node, yaml.ScalarNode):
            return self._scalar(node, where)
        if id(node) in self._active:
            raise self._at(node, where, "an alias that contains itself")
        self._active.add(id(node))
        try:
            if isinstance(node, yaml.MappingNode):
                out: dict[Any, Any] = {}
                for knode, vnode in self._pairs(node, where):
                    if not isinstance(knode, yaml.ScalarNode):
                        raise self._at(knode, where, "keys must be plain scalars")
                    key = self._scalar(knode, where)
                    if key in out:
                        raise self._at(knode, where + (key,), "duplicate key")
                    self.lines[where + (key,)] = knode.start_mark.line + 1
                    out[key] = self._build(vnode, where + (key,))
                return out
            return [self._build(v, where + (i,)) for i, v in enumerate(node.value)]
        finally:
            self._active.discard(id(node))

    def _pairs(self, node: yaml.MappingNode, where: tuple) -> list[tuple[yaml.Node, yaml.Node]]:
        """Key/value nodes, merge keys (``<<: *base``) expanded the YAML 1.1 way: own keys win."""
        own, merged = [], []
        for knode, vnode in node.value:
            if knode.tag == "tag:yaml.org,2002:merge":
                if id(vnode) in self._active:
                    raise self._at(vnode, where, "an alias that contains itself")
                sources = vnode.value if isinstance(vnode, yaml.SequenceNode) else [vnode]
                for src in sources:
                    if not isinstance(src, yaml.MappingNode):
                        raise self._at(src, where, "a merge key (<<) needs a mapping or a list of mappings")
                    if id(src) in self._active:
                        raise self._at(src, where, "an alias that contains itself")
                    self._active.add(id(src))
                    try:
                        merged.extend(self._pairs(src, where))
                    finally:
                        self._active.discard(id(src))
            else:
                own.append((knode, vnode))
        if not merged:
            return own
        keys = {self._scalar(k, where) for k, _ in own if isinstance(k, yaml.ScalarNode)}
        seen: set[Any] = set()
        out = []
        for k, v in merged:   # the first merged mapping wins over later ones
            key = self._scalar(k, where) if isinstance(k, yaml.ScalarNode) else id(k)
            if key not in keys and key not in seen:
                seen.add(key)
                out.append((k, v))
        return out + own

    def _scalar(self, node: yaml.Node, where: tuple) -> Any:
        try:
            value = self._constructor.construct_object(node, deep=True)
        except (yaml.YAMLError, ValueError, OverflowError) as exc:
            raise self._at(node, where, f"bad value: {exc}") from None
        if isinstance(value, int) and not isinstance(value, bool):
            try:
                float(value)
            except OverflowError:
                raise self._at(node, where, f"integer too large ({len(str(abs(value)))} digits)") from None
        elif isinstance(value, str) and "\x00" in value:
            raise self._at(node, where, "a NUL character in a string")
        return value

    def _at(self, node: yaml.Node, where: tuple, reason: str) -> InputError:
        return InputError(self.path, node.start_mark.line + 1, field_name(where), reason)

    # ------------------------------------------------------------------ errors at a path
    def line(self, where: tuple) -> int | None:
        """Line of ``where`` or of its nearest ancestor with one."""
        while where and where not in self.lines:
            where = where[:-1]
        return self.lines.get(where)

    def err(self, where: tuple, reason: str) -> InputError:
        return InputError(self.path, self.line(where), field_name(where), reason)


def parse(path: str | Path, text: str) -> Document:
    """The :class:`Document` of ``text`` (errors name ``path``)."""
    return Document(path, text)


def load(path: str | Path) -> Document:
    """Read and parse a YAML file (:func:`read_text`, :class:`Document`)."""
    return Document(path, read_text(path))


def dump(data: Any, **kw: Any) -> str:
    """YAML text of ``data`` that :func:`load` reads back as ``data`` (``yaml.dump`` options)."""
    kw.setdefault("sort_keys", False)
    kw.setdefault("allow_unicode", True)
    return yaml.dump(data, Dumper=_Dumper, **kw)


# --------------------------------------------------------------------------- output locations

_PSEUDO_FS = {"proc", "sysfs", "devtmpfs", "devpts", "cgroup", "cgroup2", "debugfs", "tracefs", "securityfs",
              "pstore", "bpf", "configfs", "fusectl", "mqueue", "hugetlbfs"}


def _fs_type(path: Path) -> str | None:
    """File system type of the mount holding ``path`` (from /proc/self/mounts), None if unknown."""
    try:
        mounts = Path("/proc/self/mounts").read_text().splitlines()
    except OSError:
        return None
    best, kind = "", None
    p = str(path.resolve())
    for ln in mounts:
        parts = ln.split()
        if len(parts) < 3:
            continue
        mnt = parts[1].replace("\\040", " ")
        if (p == mnt or p.startswith(mnt.rstrip("/") + "/")) and len(mnt) >= len(best):
            best, kind = mnt, parts[2]
    return kind


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Check that directory ``path`` exists or can be created and written; nothing is created.

    Raises :class:`InputError` ``(path, None, option, reason)``: empty, a file, below a file, on a
    pseudo file system (/proc, /sys), an existing parent that is not writable, a read-only mount.
    """
    if str(path) == "":
        raise InputError("''", None, option, "must not be empty")
    p = Path(path)
    if "\x00" in str(p):
        raise InputError(repr(str(p)), None, option, "a NUL character in the path")
    probe = p
    while True:
        try:
            st = probe.stat()
        except FileNotFoundError:
            if probe.parent == probe:
                raise InputError(p, None, option, "no existing parent directory") from None
            probe = probe.parent
            continue
        except NotADirectoryError:
            raise InputError(p, None, option, "is below a file, not a directory") from None
        except OSError as exc:
            raise InputError(p, None, option, f"cannot be used: {exc.strerror or exc}") from None
        break
    if not stat.S_ISDIR(st.st_mode):
        what = "is a file, not a directory" if probe == p else f"is below {probe}, which is not a directory"
        raise InputError(p, None, option, what)
    kind = _fs_type(probe)
    if kind in _PSEUDO_FS:
        raise InputError(p, None, option, f"is on the {kind} pseudo file system ({probe}); choose a real directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(p, None, option, f"cannot be created: {probe} is not writable")
    try:
        if os.statvfs(probe).f_flag & os.ST_RDONLY:
            raise InputError(p, None, option, f"cannot be created: {probe} is on a read-only file system")
    except OSError:
        pass
    return p


def make_output_dir(path: str | Path, option: str = "--out") -> list[Path]:
    """:func:`check_output_dir`, then create ``path`` (and its missing parents) and try writing in it.

    Returns the directories created (outermost first) for :func:`remove_created` if the command
    refuses later; on failure removes what it created and raises :class:`InputError`.
    """
    p = check_output_dir(path, option)
    missing = []
    q = p
    while not q.exists():
        missing.append(q)
        if q.parent == q:
            break
        q = q.parent
    missing.reverse()
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        remove_created(missing)
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            reason = f"cannot be created or written: {reason}"
        raise InputError(p, None, option, reason) from None
    return missing


def remove_created(dirs: list[Path]) -> None:
    """Remove the directories :func:`make_output_dir` created (the outermost one and all below it:
    only what this command wrote is there)."""
    if dirs:
        shutil.rmtree(dirs[0], ignore_errors=True)
