"""Python-side workarounds for two memory bugs of the prebuilt pythonfmu 0.7.0 binary.

Both were found by running the FMUs in subprocesses (``tests/test_instances.py``,
``tests/test_c_host.py``) and reading the binary's source (NTNU-IHB/PythonFMU,
``pythonfmu-export/src/pythonfmu/PySlaveInstance.cpp``); the binary cannot be changed here.

1. **A lost reference on the script module's dict.** On every ``fmi2Instantiate``,
   ``findClass()`` imports the FMU script, executes its code again with the module's dict as
   globals and a fresh dict as locals, and then releases the module dict (``Py_DECREF``), which
   it only borrowed. Each re-execution also leaks a new class object (an MRO list is never
   released), whose methods keep the dict alive: that hides the bug when the script's class
   defines a method. In a registration-only script (no function of its own, like the controller
   scripts) the dict is freed at the first instantiation: the second ``fmi2Instantiate`` fails
   and the process segfaults at exit. :func:`restore_script_globals` gives the reference back;
   ``GuardedSlave``'s ``__init_subclass__`` calls it whenever a class statement runs under that
   re-execution (module-level code whose locals are not its globals).

2. **The interpreter state is destroyed twice.** Each FMU library keeps a static
   ``std::shared_ptr<PyState>``. When the library is finalised (at exit, or at ``dlclose`` of a
   library that can be unloaded) its C++ static destructor releases it, freeing a 128-byte
   control block (after ``Py_Finalize`` when the library started the interpreter); then the
   library's ELF destructor ``onLibraryUnload()`` runs ``pyState = nullptr`` on the destroyed
   object, which decrements a counter inside the freed block. When that block sits in glibc's
   unsorted bin, or has been reused, the heap is corrupted: "free(): corrupted unsorted chunks"
   at exit of every C host process that imported numpy, "corrupted double-linked list" or a
   segfault now and then in fmpy, which calls ``dlclose`` on each library in ``freeInstance``.
   :func:`pin_interpreter_state` makes the library non-unloadable (``RTLD_NODELETE``: the first
   library loaded already is, by its unique C++ symbols, the next ones are not) and adds 2 to the
   shared pointer's use count, so that neither destructor frees the block: both only decrement
   a live counter, and the embedded interpreter is not finalised at exit (the operating system
   reclaims it, as for most embedding hosts). Pinning the count without keeping the library
   loaded would let ``dlclose`` unmap the code the interpreter's helper thread may still be
   returning through. Linux only; the symbol is read from the library's own symbol table.
"""
from __future__ import annotations

import ctypes
import os
import struct
import sys

#: the binary's static ``std::shared_ptr<pythonfmu::PyState>`` (anonymous namespace)
PYSTATE_SYMBOL = b"_ZN12_GLOBAL__N_17pyStateE"
#: (path, inode) -> RTLD_NODELETE handle, for each library pinned by this copy of the module:
#: the FMUs that share a copy (all of a host that does not isolate them, or the instances of one
#: FMU under orchestrator.master.isolation) pin their library once; a library belongs to one FMU folder,
#: so two copies never pin the same one.
_PINNED: dict = {}
#: binaries folder -> (path, (st_dev, st_ino)) of the library pinned from it: an instance of an
#: FMU whose library is pinned (every instance after the first, every fmi2Reset, which
#: instantiates the slave class again) checks that file with one stat, not the process's whole
#: memory map (/proc/self/maps: a millisecond in a process with numpy and scipy). The file's
#: own stat identity, not the map's inode, which an overlay file system may report otherwise.
_PINNED_FROM: dict = {}


def _file_id(path: str):
    status = os.stat(path)
    return status.st_dev, status.st_ino


def restore_script_globals(frame) -> bool:
    """Add back the reference ``findClass()`` takes from the script's globals, if the class
    statement that called ``__init_subclass__`` from ``frame`` (or from its caller, through
    metaclass ``__new__`` frames) is the binary's re-execution of a script: module code with
    separate locals. True if it was."""
    while frame is not None and frame.f_code.co_name == "__new__":  # ABCMeta.__new__
        frame = frame.f_back
    if frame is None or frame.f_code.co_name != "<module>" or frame.f_locals is frame.f_globals:
        return False
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(frame.f_globals))
    return True


def pin_interpreter_state(resources, instances_share_it: bool = False) -> str:
    """Keep the PyState of the library loaded from ``resources``/../binaries alive at exit.

    Returns ``""`` when pinned (now or before) or when there is nothing to do (not Linux, not
    loaded from a library, e.g. at build time), else the reason it was not done.

    The pythonfmu3 0.3.4 binary has the same static ``pyState`` and the same ELF destructor
    (``finalizePythonInterpreter``), and crashes the same way at the exit of a C host with two
    of its libraries (``tests/test_c_host_fmi3.py``); each of its instances also holds a copy of
    the shared pointer while it is constructed: ``instances_share_it=True`` accepts a use
    count above 1.
    """
    if not sys.platform.startswith("linux") or not resources:
        return ""
    binaries = os.path.realpath(os.path.join(resources, os.pardir, "binaries")) + os.sep
    pinned = _PINNED_FROM.get(binaries)
    if pinned is not None:
        try:
            if _file_id(pinned[0]) == pinned[1]:  # the same file: pinned, still mapped
                return ""
        except OSError:
            pass  # gone or replaced: look again
    library, inode, base = _mapped_library(binaries)
    if library is None:
        return ""
    if (library, inode) in _PINNED:
        _remember(binaries, library)
        return ""
    value, size = _symbol(library, PYSTATE_SYMBOL)
    if value is None or size != 16:
        return f"symbol {PYSTATE_SYMBOL.decode()} not found in {library}"
    stored, block = struct.unpack("<QQ", ctypes.string_at(base + value, 16))
    if block == 0:
        return "PyState not created yet"
    use = ctypes.c_int.from_address(block + 8)
    weak = ctypes.c_int.from_address(block + 12)
    # make_shared layout (vptr, use count, weak count, object): refuse to touch anything else
    uses_ok = use.value >= 1 if instances_share_it else use.value == 1
    if stored != block + 16 or not uses_ok or weak.value != 1:
        return f"unexpected shared_ptr layout (use {use.value}, weak {weak.value})"
    handle = ctypes.CDLL(library, mode=os.RTLD_NOW | os.RTLD_NODELETE)
    use.value += 2
    _PINNED[library, inode] = handle
    _remember(binaries, library)
    return ""


def _remember(binaries: str, library: str) -> None:
    """Note that the library of ``binaries`` is pinned (:data:`_PINNED_FROM`)."""
    try:
        _PINNED_FROM[binaries] = (library, _file_id(library))
    except OSError:  # gone since it was mapped: the next instance looks in the map again
        pass


def _mapped_library(prefix: str):
    """(path, inode, load address) of the library mapped in this process from under ``prefix``
    (a replaced file still mapped shows as "... (deleted)" and is not it)."""
    with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
        for line in maps:
            fields = line.split(maxsplit=5)
            if len(fields) == 6 and int(fields[2], 16) == 0:
                path = fields[5].strip()
                if path.startswith(prefix) and path.endswith(".so"):
                    return path, int(fields[4]), int(fields[0].split("-")[0], 16)
    return None, 0, 0


def _symbol(path: str, name: bytes):
    """(st_value, st_size) of ``name`` in the ``.symtab`` of the ELF64 little-endian ``path``."""
    with open(path, "rb") as file:
        data = file.read()
    if data[:6] != b"\x7fELF\x02\x01":
        return None, 0
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize)
                for i in range(shnum)]
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind != 2 or not entsize:  # SHT_SYMTAB
            continue
        strings, strings_size = sections[link][4], sections[link][5]
        at = data.find(b"\0" + name + b"\0", strings, strings + strings_size)
        if at < 0:
            return None, 0
        wanted = at + 1 - strings
        for k in range(size // entsize):
            st_name, _, _, _, st_value, st_size = struct.unpack_from(
                "<IBBHQQ", data, offset + k * entsize)
            if st_name == wanted:
                return st_value, st_size
    return None, 0
