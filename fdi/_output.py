"""How every file the toolkit writes reaches the disk: confined, whole or not at all.

Four rules, one function or context manager each:

- **Names stay inside the folder.** A name that becomes a path (a scenario,
  run, campaign or dataset name) is one plain file name: :func:`check_name`
  refuses an empty name, ``.`` and ``..``, a path separator, an absolute path,
  a NUL or other control character, and a name longer than 200 bytes, with an
  :class:`~fdi.errors.ConfigError` naming the name and the reason;
  :func:`confined` joins a checked name to its folder.
- **A reader finds the old file or the new one, never a part.** Every file is
  written to a temporary name in its target folder (so on the same file
  system), flushed to the disk (``fsync``) and renamed over the target with
  ``os.replace``; on any failure the temporary file is removed and the old
  file, if any, is untouched. :func:`replacing` yields the temporary path to
  writers that need a path (the MCAP writer, matplotlib's ``savefig``,
  pandas' ``to_csv``); :func:`write_bytes` and :func:`write_text` write data.
- **A multi-file output is committed by one marker file.** The marker (a
  report's ``index.html``, a bag's ``metadata.yaml``) is removed first by
  :func:`retract` and written last, so an interrupted rewrite never shows two
  generations under a marker; a folder made whole in :func:`scratch_beside` is
  renamed into place by :func:`move_into_place`.
- **Every failure is one line.** An ``OSError`` on an output path becomes an
  :class:`~fdi.errors.OutputError` naming the path and the cause (read-only,
  no space left, file too large, permission denied, exists, not a folder);
  :func:`check_folder`, :func:`check_file` and :func:`check_free` check what can be checked before
  the work starts.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from fdi.errors import ConfigError, OutputError

__all__ = [
    "MAX_NAME_BYTES",
    "check_file",
    "check_folder",
    "check_free",
    "check_name",
    "confined",
    "output_error",
    "relocated",
    "replacing",
    "move_into_place",
    "scratch_beside",
    "retract",
    "sync_folder",
    "write_bytes",
    "write_text",
]

#: Longest name :func:`check_name` accepts, in UTF-8 bytes: the 255 of most file
#: systems, less room for a suffix (``.mcap``, ``-seed12``) and the temporary name.
MAX_NAME_BYTES = 200
#: A control character (code point below 32, or DEL).
_CONTROL = re.compile("[\x00-\x1f\x7f]")
#: The suffix of temporary files and folders (readers of ``*.mcap`` never see them).
PARTIAL = ".partial"

#: errno -> the cause as one line says it.
_CAUSES: dict[int, str] = {
    errno.EROFS: "the file system is read-only",
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EFBIG: "file too large (the file-size limit, `ulimit -f`, or the file system's)",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EEXIST: "exists already",
    errno.ENOTEMPTY: "exists already (a folder that is not empty)",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "is a folder, not a file",
    errno.ENAMETOOLONG: "the name is too long",
    errno.ENOENT: "a folder of the path does not exist",
    errno.EXDEV: "the temporary file is on another file system",
    errno.EIO: "input/output error on the device",
}


def output_error(exc: OSError, path: str | os.PathLike[str], action: str = "write") -> OutputError:
    """The one-line error of an ``OSError`` met writing ``path``.

    Args:
        exc: The error.
        path: The output path the toolkit was writing (not the temporary name).
        action: What failed, e.g. ``"write"``, ``"create the folder"``.

    Returns:
        An :class:`~fdi.errors.OutputError` reading ``<path>: cannot <action>: <cause>``.
    """
    if isinstance(exc, OutputError):
        return exc
    code = exc.errno if exc.errno is not None else 0
    cause = _CAUSES.get(code) or exc.strerror or str(exc) or type(exc).__name__
    where = os.fspath(path)
    return OutputError(f"{where}: cannot {action}: {cause}", errno=code, path=where, cause=cause)


def relocated(exc: OutputError, scratch: Path, folder: Path) -> OutputError:
    """``exc`` naming ``folder / <name>`` where it names a file in the scratch folder.

    A multi-file output made in a scratch folder (:func:`scratch_beside`) reports a
    failure by the name the user knows.
    """
    if not exc.path or Path(exc.path).parent != scratch:
        return exc
    where = os.fspath(folder / Path(exc.path).name)
    return OutputError(
        f"{where}: cannot write: {exc.cause}", errno=exc.errno or 0, path=where, cause=exc.cause
    )


def check_name(name: str, *, what: str = "name", key: str = "name", source: str = "") -> str:
    """Check that ``name`` is one plain file name; return it.

    Args:
        name: The name (a scenario, run, campaign or dataset name).
        what: What the name names, for the message (``"scenario name"``).
        key: The configuration key it came from.
        source: The file it came from.

    Raises:
        ConfigError: The name is empty, ``.`` or ``..``, absolute, holds a path
            separator, a NUL or another control character, or is longer than
            :data:`MAX_NAME_BYTES` bytes.
    """
    reason = _name_fault(name)
    if reason:
        raise ConfigError(
            f"{what} {name!r} cannot be a file name: {reason}; give a plain name such as "
            "'arm-test_1' (letters, digits, '-', '_', '.')",
            key=key,
            source=source,
        )
    return name


def _name_fault(name: object) -> str:
    if not isinstance(name, str):
        return f"expected a string, got {type(name).__name__}"
    if not name.strip():
        return "it is empty"
    if name in (".", ".."):
        return "it names a folder, not a file"
    if os.path.isabs(name) or name.startswith(("/", "\\")):
        return "it is an absolute path (it would write outside the output folder)"
    if "\x00" in name:
        return "it holds a NUL character"
    if "/" in name or "\\" in name or (os.altsep and os.altsep in name):
        if ".." in name.replace("\\", "/").split("/"):
            return "it holds '..' (it would write above the output folder)"
        return "it holds a path separator (it would write outside the output folder)"
    if _CONTROL.search(name):
        return "it holds a control character"
    if len(name.encode("utf-8", "surrogateescape")) > MAX_NAME_BYTES:
        return f"it is longer than {MAX_NAME_BYTES} bytes"
    return ""


def confined(folder: str | os.PathLike[str], name: str, suffix: str = "", **kwargs: str) -> Path:
    """``folder / (name + suffix)``, with ``name`` checked by :func:`check_name`.

    Args:
        folder: The folder the user gave.
        name: The name.
        suffix: Appended to the name (``".mcap"``).
        **kwargs: ``what``, ``key`` and ``source`` of :func:`check_name`.

    Raises:
        ConfigError: See :func:`check_name`.
    """
    check_name(name, **kwargs)
    return Path(folder) / f"{name}{suffix}"


def check_folder(folder: str | os.PathLike[str], *, create: bool = True) -> Path:
    """Check, before the work, that files can be created in ``folder``; return it.

    A probe file is created and removed in the folder, which finds a read-only
    file system, a folder without write permission or a full disk's missing
    inodes. When ``create``, the folder is made first (with its parents);
    otherwise a missing folder's nearest existing parent is probed, and nothing
    is made.

    Raises:
        OutputError: The folder (or a parent) is a file, cannot be created, or
            takes no new file.
    """
    p = Path(folder)
    probe_in = p
    if create:
        if p.exists() and not p.is_dir():
            raise OutputError(f"{p}: cannot write into it: it is a file, not a folder")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise output_error(e, p, "create the folder") from e
    else:
        while not probe_in.is_dir():
            if probe_in.exists() or probe_in.is_symlink():
                raise OutputError(f"{probe_in}: cannot write into it: it is a file, not a folder")
            if probe_in.parent == probe_in:
                break
            probe_in = probe_in.parent
    probe = probe_in / f".fdi-probe-{os.getpid()}{PARTIAL}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
    except OSError as e:
        raise output_error(e, probe_in, "write into the folder") from e
    finally:
        _unlink(probe)
    return p


def check_file(path: str | os.PathLike[str]) -> Path:
    """Check, before the work, that ``path`` can be written as a file; return it.

    Nothing is made: the file's folder (or its nearest existing parent) is
    probed (:func:`check_folder`), and a folder at ``path`` is refused.

    Raises:
        OutputError: ``path`` is a folder, or its folder takes no files.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{p}: cannot write: is a folder, not a file", errno=errno.EISDIR)
    check_folder(p.parent, create=False)
    return p


def check_free(path: str | os.PathLike[str], *, hint: str = "") -> Path:
    """Check that nothing is at ``path`` and its folder takes files; return it.

    Args:
        path: A file or folder to create.
        hint: Appended to the message, e.g. ``"give a new folder name"``.

    Raises:
        OutputError: Something (a file, a folder, a link) is at ``path``, or the
            folder above it cannot take files (see :func:`check_folder`).
    """
    p = Path(path)
    if p.exists() or p.is_symlink():
        kind = "a folder" if p.is_dir() else "a file"
        tail = f"; {hint}" if hint else ""
        raise OutputError(f"{p}: exists already ({kind}){tail}", errno=errno.EEXIST)
    check_folder(p.parent)
    return p


def _partial(target: Path) -> Path:
    return target.with_name(f".{target.name}.{os.getpid()}{PARTIAL}")


def _unlink(p: Path) -> None:
    try:
        p.unlink(missing_ok=True)
    except OSError:
        pass


def _fsync(path: Path, *, folder: bool = False) -> None:
    """Flush ``path`` (a file, or a folder's entries) to the disk."""
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if folder else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if folder:  # some file systems refuse to open folders; the rename stands
            return
        raise
    try:
        os.fsync(fd)
    except OSError as e:
        if not folder or e.errno not in (errno.EINVAL, errno.EBADF):
            raise
    finally:
        os.close(fd)


def sync_folder(folder: str | os.PathLike[str]) -> None:
    """Flush a folder's entries (a rename into it) to the disk."""
    _fsync(Path(folder), folder=True)


@contextmanager
def replacing(path: str | os.PathLike[str], *, mkdir: bool = True) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s folder; on success rename it over ``path``.

    The writer writes the whole file to the yielded path; when the block ends
    without error the file is flushed to the disk and renamed over ``path``
    (``os.replace``: a reader finds the old file or the new one). On any error,
    or ``KeyboardInterrupt``, the temporary file is removed and ``path`` is left
    as it was.

    Args:
        path: The file to write.
        mkdir: Create the folder (and its parents) first.

    Yields:
        The temporary file's path (``.<name>.<pid>.partial`` beside ``path``).

    Raises:
        OutputError: For any ``OSError`` while writing, flushing or renaming.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputError(f"{target}: cannot write: is a folder, not a file", errno=errno.EISDIR)
    if mkdir:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise output_error(e, target.parent, "create the folder") from e
    tmp = _partial(target)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, target)
        _fsync(target.parent, folder=True)
    except OSError as e:
        _unlink(tmp)
        raise output_error(e, target) from e
    except BaseException:
        _unlink(tmp)
        raise


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` whole or not at all (see :func:`replacing`); return it."""
    target = Path(path)
    with replacing(target) as tmp, open(tmp, "wb") as f:
        f.write(data)
    return target


def write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` whole or not at all (see :func:`replacing`); return it."""
    return write_bytes(path, text.encode(encoding))


def retract(marker: str | os.PathLike[str]) -> None:
    """Remove a multi-file output's marker before its files are rewritten.

    Raises:
        OutputError: The marker exists and cannot be removed.
    """
    p = Path(marker)
    try:
        p.unlink(missing_ok=True)
    except OSError as e:
        raise output_error(e, p, "remove the old file") from e


@contextmanager
def scratch_beside(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a new hidden folder beside ``path`` (on its file system); remove it on exit.

    For writers that make files of their own names (a bag writer): they write
    into the folder, and :func:`move_into_place` then renames the result to ``path``.

    Raises:
        OutputError: The folder cannot be made.
    """
    target = Path(path)
    work = target.with_name(f".{target.name}.{os.getpid()}{PARTIAL}")
    try:
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=False)
    except OSError as e:
        raise output_error(e, target, "create a temporary folder beside it") from e
    try:
        yield work
    finally:
        shutil.rmtree(work, ignore_errors=True)


def move_into_place(src: str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """Flush ``src`` (a file, or a folder and its files) to the disk and rename it to ``path``.

    ``src`` must be on ``path``'s file system (:func:`scratch_beside`). A file
    replaces an old file at ``path``; a folder is renamed only if nothing is at
    ``path``.

    Raises:
        OutputError: For any ``OSError`` (``path`` exists as a folder, a full disk...).
    """
    source, target = Path(src), Path(path)
    try:
        if source.is_dir():
            for f in sorted(source.rglob("*")):
                if f.is_file():
                    _fsync(f)
            _fsync(source, folder=True)
            if target.exists() or target.is_symlink():
                raise FileExistsError(errno.EEXIST, "exists", str(target))
            os.rename(source, target)
        else:
            _fsync(source)
            os.replace(source, target)
        _fsync(target.parent, folder=True)
    except OSError as e:
        raise output_error(e, target) from e
    return target
