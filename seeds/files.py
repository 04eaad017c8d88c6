"""Files: atomic writes, and safe reading of the files a user hands us (worlds, configs, runs, seeds).

`write_atomic`: a file is either its old content or its complete new content, never half. `LineLog`:
a file written a line at a time, each line whole or not there. Either raises `WriteFailed` (naming the
file) when the disk refuses a write.

Output files: every command refuses to write over a file that exists unless given `--force`, and then
replaces it atomically (README, *Output files*); `check_output` says so before any work starts, and
also refuses a place that cannot take the file (no such folder, one that refuses a new file, a name
too long for the file system), so no robot moves and no episode runs for a file that cannot be written.

Reading a user file never blocks and never runs away: `read_bounded` refuses anything but a regular
file (a directory, a FIFO, a device) without opening it for a blocking read, and refuses a file above
its size limit unread; `load_toml` and `load_json` then parse it and `check_plain` bounds the parsed
document's nesting depth and numbers, so no later code meets a RecursionError or an OverflowError.
Every refusal is a UserError "<path>: <problem>" (`FileRefused`, with the problem alone in `.problem`).
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from seeds.errors import UserError, WriteFailed

MAX_DEPTH = 32  # our choice: tables and arrays nested deeper than this in a user file are refused (a world needs 3)
INT_BOUND = 1 << 63  # TOML's integers are 64-bit signed (toml.io 1.0.0, "Integer"); JSON ones are held to the same
_SHOW_CHARS = 60  # a key or value quoted in a message is cut to this, so a hostile file cannot flood the output
TEMP_NAME_CHARS = 40  # our choice: a temporary file is named after at most this much of its file's name, so it
# fits wherever the file's own name does
FORCE_HELP = "Write over an existing output file (replaced atomically); without it one is refused."


def temp_prefix(path: Path) -> str:
    """The prefix of the temporary file that becomes path (hidden, in the same folder)."""
    return f".{path.name[:TEMP_NAME_CHARS]}."


def shown_path(path: str | os.PathLike) -> str:
    """A path for a one-line message: a long one cut in the middle."""
    text = str(path)
    return text if len(text) <= 2 * _SHOW_CHARS else f"{text[:_SHOW_CHARS]}...{text[-20:]}"


def check_output(path: str | os.PathLike, option: str, force: bool = False) -> None:
    """The output file `option` names, checked before any work starts (UserError, "<option> <path>: ..."):
    refused if it exists (unless force), is a folder, or its folder is missing, refuses a new file or
    takes no name that long."""
    path = Path(path)
    where = f"{option} {shown_path(path)}"
    try:
        _check_output(path, where, force)
    except OSError as err:  # a path the system refuses to look at (a folder name too long, ...)
        raise UserError(f"{where}: {reason(err)}") from None


def _check_output(path: Path, where: str, force: bool) -> None:
    folder = path.parent
    if not folder.is_dir():
        raise UserError(f"{where}: no folder {shown_path(folder)}")
    try:
        name_max = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    if len(os.fsencode(path.name)) > name_max:
        raise UserError(f"{where}: the name is {len(os.fsencode(path.name))} bytes long; this file system takes "
                        f"at most {name_max}")
    if path.is_dir():
        raise UserError(f"{where}: is a folder")
    if (path.exists() or path.is_symlink()) and not force:
        raise UserError(f"{where}: exists; give --force to replace it, or choose another name")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=temp_prefix(path), suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise UserError(f"{where}: cannot write in {shown_path(folder)} ({reason(err)})") from None


def write_atomic(path: str | os.PathLike, data: bytes | str) -> None:
    """Write data to path through a temporary file in the same folder, fsync'd and renamed; WriteFailed
    (an OSError) if the disk refuses, with path as it was."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=temp_prefix(path), suffix=".tmp")
    except OSError as err:
        raise WriteFailed.of(path, err) from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; a saved file is not
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and not isinstance(err, WriteFailed):
            raise WriteFailed.of(path, err) from None
        raise


class LineLog:
    """A text file written a line at a time, each line whole or not there at all: a write the disk
    refuses (full, a quota, a file-size limit) cuts the file back to its last whole line and raises
    WriteFailed. A line is in the file (the OS's page cache) when write() returns, so a killed process
    loses none. new: the file must not exist yet (else WriteFailed, errno EEXIST); else lines are appended."""

    def __init__(self, path: str | os.PathLike, *, new: bool = True) -> None:
        self.path = Path(path)
        flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | (os.O_EXCL if new else 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            self._fd: int | None = os.open(self.path, flags, 0o666)
        except OSError as err:
            raise WriteFailed.of(self.path, err) from None
        self._size = os.fstat(self._fd).st_size  # where the last whole line ends

    @property
    def size(self) -> int:
        """Bytes in the file: its whole lines."""
        return self._size

    def write(self, line: str) -> None:
        data = memoryview(line.encode())
        done = 0
        try:
            while done < len(data):
                done += os.write(self._fd, data[done:])
        except BaseException as err:  # a refused write, or Ctrl-C between two parts of one
            if done:
                try:
                    os.ftruncate(self._fd, self._size)  # shrinking needs no room
                except OSError:
                    pass
            if isinstance(err, OSError):
                raise WriteFailed.of(self.path, err) from None
            raise
        self._size += len(data)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> LineLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class FileRefused(UserError):
    """A user file that cannot be read or parsed safely: "<path>: <problem>"."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def reason(err: OSError) -> str:
    """An OSError as the few words a one-line message needs ("Permission denied")."""
    return err.strerror or str(err)


def read_bounded(path: str | os.PathLike, max_bytes: int) -> bytes:
    """The bytes of the regular file at path, refused (FileRefused) if it is anything else or above max_bytes."""
    try:
        st = os.stat(path)  # before opening: opening a FIFO blocks, opening a device may act on it
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused(path, f"not a regular file ({_kind(st.st_mode)})")
        # O_NONBLOCK: should a FIFO be swapped in after the stat, the open still returns at once
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
        with os.fdopen(fd, "rb") as f:
            st = os.fstat(f.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise FileRefused(path, f"not a regular file ({_kind(st.st_mode)})")
            if st.st_size > max_bytes:
                raise FileRefused(path, f"{st.st_size} bytes is above the limit of {max_bytes} bytes")
            data = f.read(max_bytes + 1)
    except OSError as err:
        raise FileRefused(path, f"cannot read: {reason(err)}") from None
    if len(data) > max_bytes:  # it grew after the stat
        raise FileRefused(path, f"above the limit of {max_bytes} bytes")
    return data


def show(value: Any, table: str = "a table", array: str = "an array") -> str:
    """A value for a one-line message: short scalars as they are, long ones cut, containers named."""
    if isinstance(value, str):
        return json.dumps(value[:_SHOW_CHARS], ensure_ascii=False)[:-1] + ('..."' if len(value) > _SHOW_CHARS else '"')
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, int):
        digits = len(str(abs(value))) if abs(value) < 10 ** 40 else None
        return repr(value) if digits is not None else f"an integer of about {int(value.bit_length() * 0.30103)} digits"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dict):
        return table
    if isinstance(value, list):
        return array
    return f"a {type(value).__name__} value"


def check_plain(doc: Any, source: str, max_depth: int = MAX_DEPTH, *, int64: bool = True, finite: bool = False) -> Any:
    """doc, after refusing (FileRefused) nesting deeper than max_depth, with int64 integers outside
    64 bits, with finite floats that are not finite.

    Walks without recursion, so a document of any shape is checked in bounded stack."""
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        if isinstance(value, dict | list):
            if depth >= max_depth:
                raise FileRefused(source, f"{where or 'top level'}: nested deeper than {max_depth} levels")
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for key, item in items:
                if isinstance(key, str):
                    name = key if len(key) <= _SHOW_CHARS else key[:_SHOW_CHARS] + "..."
                    here = f"{where}.{name}" if where else name
                else:
                    here = f"{where}[{key}]"
                stack.append((item, here, depth + 1))
        elif int64 and isinstance(value, int) and not isinstance(value, bool) and not -INT_BOUND <= value < INT_BOUND:
            raise FileRefused(source, f"{where or 'top level'}: {show(value)} is outside the 64-bit integers")
        elif finite and isinstance(value, float) and not math.isfinite(value):
            raise FileRefused(source, f"{where or 'top level'}: {value} is not a finite number")
    return doc


def _text(data: bytes, source: str) -> str:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise FileRefused(source, f"not UTF-8: byte 0x{data[err.start]:02x} at offset {err.start}") from None
    return text


def parse_toml(data: bytes, source: str, max_depth: int = MAX_DEPTH) -> dict:
    """A TOML document from bytes, checked by check_plain; source names it in messages."""
    text = _text(data, source)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise FileRefused(source, f"not valid TOML: {err}") from None
    except RecursionError:
        raise FileRefused(source, f"nested deeper than {max_depth} levels") from None
    except ValueError as err:  # e.g. an integer with more digits than Python converts
        raise FileRefused(source, f"not valid TOML: {str(err).split(':')[0][:_SHOW_CHARS]}") from None
    return check_plain(doc, source, max_depth)


def load_toml(path: str | os.PathLike, max_bytes: int, max_depth: int = MAX_DEPTH) -> dict:
    """The TOML document in a user file, read and checked safely (see the module docstring)."""
    return parse_toml(read_bounded(path, max_bytes), str(path), max_depth)


def _no_constant(text: str) -> Any:
    raise ValueError(f"{text} is not a JSON number")


def parse_json(data: bytes, source: str, max_depth: int = MAX_DEPTH) -> Any:
    """A strict JSON document (no NaN or Infinity) from bytes, checked by check_plain."""
    text = _text(data, source)
    try:
        doc = json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as err:
        raise FileRefused(source, f"not valid JSON: {err}") from None
    except RecursionError:
        raise FileRefused(source, f"nested deeper than {max_depth} levels") from None
    except ValueError as err:
        raise FileRefused(source, f"not valid JSON: {str(err).split(':')[0][:_SHOW_CHARS]}") from None
    # JSON integers have no width (a generator's state holds 128-bit ones; Python's own digit limit
    # bounds them); an overflowing literal such as 1e999 parses as inf
    return check_plain(doc, source, max_depth, int64=False, finite=True)


def load_json(path: str | os.PathLike, max_bytes: int, max_depth: int = MAX_DEPTH) -> Any:
    """The strict JSON document in a user file, read and checked safely."""
    return parse_json(read_bounded(path, max_bytes), str(path), max_depth)
