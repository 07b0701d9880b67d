"""Generation and loading of cbefore's MAVLink dialect (``cbefore/dialects/cbefore.xml``), and
of the small dialect of the daemon's live link.

The full dialect (ardupilotmega plus ESC_STATUS) is the pymavlink reference of the readers and
the simulator's writer; its generated module holds every message and costs ~95 MiB of memory
and ~0.5 s to load. The daemon decodes only what it reads and sends (:data:`LINK_MESSAGES`,
the same XML elements), so its link uses :func:`load_link_dialect`: ~0.1 MiB of generated
code, and a daemon of ~50 MiB instead of ~130 MiB (docs/performance.md).

The Python module is generated with pymavlink's own generator (``pymavlink.generator.mavgen``)
at first use, into a per-user cache directory keyed by the pymavlink version and a hash of every
XML file involved, and written atomically (temp file + ``os.replace``), so concurrent first uses
are safe and nothing is generated into the repository or the installed package.

Cache directory: ``$CBEFORE_CACHE_DIR``, else ``$XDG_CACHE_HOME/cbefore``, else
``~/.cache/cbefore``; a temp directory when none of these is writable.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import os
import shutil
import sys
import tempfile
import threading
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path
from types import ModuleType

from cbefore import _core
from cbefore.errors import CbeforeError

__all__ = [
    "DIALECT_NAME",
    "LINK_DIALECT_NAME",
    "LINK_MESSAGES",
    "cache_dir",
    "dialect_xml_path",
    "load_dialect",
    "load_link_dialect",
    "use_mavlink2",
]

#: Name the generated module is registered under (``pymavlink.dialects.v20.<name>``).
DIALECT_NAME = "cbefore"
#: Name of the daemon's link dialect.
LINK_DIALECT_NAME = "cbefore_link"
#: The messages the daemon reads (those the Rust tlog decoder decodes: HEARTBEAT, ATTITUDE,
#: the ESC messages, GLOBAL_POSITION_INT, NAV_CONTROLLER_OUTPUT; and COMMAND_ACK, VFR_HUD...)
#: or sends (HEARTBEAT, STATUSTEXT, NAMED_VALUE_FLOAT, COMMAND_LONG): its link's dialect, each
#: message once. Any other message arrives as pymavlink's ``UNKNOWN_<id>``, undecoded.
LINK_MESSAGES = tuple(
    dict.fromkeys(
        (
            *(str(m["name"]) for m in _core.tlog_messages()),
            "COMMAND_LONG",
            "COMMAND_ACK",
            "STATUSTEXT",
            "NAMED_VALUE_FLOAT",
            # --protect (cbefore.daemon.protect): parameters read, set and echoed
            "PARAM_VALUE",
            "PARAM_SET",
            "PARAM_REQUEST_READ",
            # the vertical state that tells a flyaway warning (cbefore.flyaway_kind)
            "GLOBAL_POSITION_INT",
            "NAV_CONTROLLER_OUTPUT",
            "VFR_HUD",
        )
    )
)

#: The enums of the link dialect: those pymavlink's ``mavutil`` reads from its dialect
#: (``mavutil.mavfile`` starts with MAV_TYPE_FIXED_WING) and those of the daemon's messages.
LINK_ENUMS = (
    "MAV_AUTOPILOT",
    "MAV_CMD",
    "MAV_COMPONENT",
    "MAV_MODE",
    "MAV_MODE_FLAG",
    "MAV_TYPE",
    "SERIAL_CONTROL_FLAG",
    "MAV_STATE",
    "MAV_RESULT",
    "MAV_SEVERITY",
    "MAV_PARAM_TYPE",
)

_LOCK = threading.Lock()
_MODULES: dict[str, ModuleType] = {}


def use_mavlink2() -> None:
    """Makes pymavlink speak MAVLink 2: sets ``MAVLINK20=1`` in this process's environment.

    pymavlink has no other switch: ``mavutil`` reads the variable when it is imported and in
    every ``set_dialect()`` (``mavlink_connection(dialect=...)`` calls it) to choose between
    ``pymavlink.dialects.v10`` and ``v20``; cbefore's dialect exists only as v20. It is process
    wide, so it is set here, where the dialect is loaded (:func:`load_dialect` calls it before
    importing pymavlink), and nowhere at import time.
    """
    os.environ["MAVLINK20"] = "1"


def dialect_xml_path() -> Path:
    """The shipped dialect XML."""
    return Path(__file__).resolve().parent.parent / "dialects" / "cbefore.xml"


def _pymavlink_xml_dir() -> Path:
    import pymavlink

    base = Path(pymavlink.__file__).resolve().parent
    for cand in (
        base / "dialects" / "v20",
        base / "message_definitions" / "v1.0",
        base.parent / "message_definitions" / "v1.0",
    ):
        if (cand / "common.xml").is_file():
            return cand
    raise CbeforeError(
        f"pymavlink at {base} ships no MAVLink XML (common.xml); cannot build the cbefore dialect"
    )


def cache_dir() -> Path:
    """The per-user cache directory of cbefore (created on demand)."""
    env = os.environ.get("CBEFORE_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "cbefore"


def _writable_dir(d: Path) -> Path:
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, delete=True):
            pass
        return d
    except OSError:
        fallback = Path(tempfile.gettempdir()) / f"cbefore-cache-{os.getuid()}"
        fallback.mkdir(parents=True, exist_ok=True)
        return fallback


def _includes_closure(xml_dir: Path, root_includes: list[str]) -> list[Path]:
    seen: list[Path] = []
    todo = list(root_includes)
    while todo:
        name = todo.pop()
        p = xml_dir / name
        if p in seen:
            continue
        seen.append(p)
        tree = ET.parse(p)
        todo.extend(inc.text.strip() for inc in tree.getroot().iter("include") if inc.text)
    return sorted(seen)


def _prepared_xml(xml_dir: Path) -> tuple[bytes, list[Path]]:
    """Our XML with messages the included files already define removed, and those files."""
    own = dialect_xml_path().read_bytes()
    root = ET.fromstring(own)
    incs = [i.text.strip() for i in root.iter("include") if i.text]
    files = _includes_closure(xml_dir, incs)
    defined: set[str] = set()
    for f in files:
        for msg in ET.parse(f).getroot().iter("message"):
            defined.add(msg.get("id", ""))
    msgs = root.find("messages")
    if msgs is not None:
        for msg in list(msgs):
            if msg.get("id") in defined:
                msgs.remove(msg)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True), files


def _link_xml(xml_text: bytes, files: list[Path]) -> bytes:
    """The link dialect: the :data:`LINK_MESSAGES` and :data:`LINK_ENUMS` elements of the full
    dialect's XML files, verbatim, in one file without includes."""
    found: dict[str, ET.Element] = {}
    enums: dict[str, ET.Element] = {}
    for root in [ET.fromstring(xml_text), *(ET.parse(f).getroot() for f in files)]:
        for msg in root.iter("message"):
            name = msg.get("name", "")
            if name in LINK_MESSAGES and name not in found:
                found[name] = msg
        for enum in root.iter("enum"):
            if enum.get("name", "") not in LINK_ENUMS:
                continue
            if enum.get("name", "") not in enums:
                enums[enum.get("name", "")] = enum
            else:  # an enum extended by another file (MAV_CMD by ardupilotmega.xml)
                enums[enum.get("name", "")].extend(enum.findall("entry"))
    missing = [m for m in LINK_MESSAGES if m not in found]
    if missing:
        raise CbeforeError(f"the MAVLink XML defines no {', '.join(missing)}")
    root = ET.Element("mavlink")
    ET.SubElement(root, "version").text = "3"
    ET.SubElement(root, "dialect").text = "0"
    ET.SubElement(root, "enums").extend(enums.values())
    msgs = ET.SubElement(root, "messages")
    for name in LINK_MESSAGES:
        msgs.append(found[name])
    text: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return text


def _generate(
    target: Path, xml_dir: Path, xml_text: bytes, files: list[Path], name: str = DIALECT_NAME
) -> None:
    from pymavlink.generator import mavgen

    with tempfile.TemporaryDirectory(prefix="cbefore-mavgen-") as tmp:
        tdir = Path(tmp)
        for f in files:
            shutil.copyfile(f, tdir / f.name)
        xml_path = tdir / f"{name}.xml"
        xml_path.write_bytes(xml_text)
        out_py = tdir / f"{name}.py"
        opts = mavgen.Opts(str(out_py), wire_protocol="2.0", language="Python3", validate=False)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            ok = mavgen.mavgen(opts, [str(xml_path)])
        if not ok or not out_py.is_file():
            raise CbeforeError(f"mavgen failed on {dialect_xml_path()}: {buf.getvalue()[-500:]}")
        fd, tmp_target = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(out_py.read_bytes())
        os.replace(tmp_target, target)


def load_dialect() -> ModuleType:
    """The generated pymavlink module of cbefore's dialect (MAVLink 2).

    Has everything of ``ardupilotmega`` plus ``ESC_STATUS`` (#291). It is also registered as
    ``pymavlink.dialects.v20.cbefore``, so ``mavutil.mavlink_connection(..., dialect="cbefore")``
    works after this call, which also makes pymavlink speak MAVLink 2 (:func:`use_mavlink2`).
    Writing a tlog with it::

        mav = load_dialect().MAVLink(file, srcSystem=1)
        msg = mav.esc_status_encode(0, time_usec, [r0, r1, r2, r3], [0.0] * 4, [0.0] * 4)
        file.write(struct.pack(">Q", t_us) + msg.pack(mav))
    """
    return _load(DIALECT_NAME)


def load_link_dialect() -> ModuleType:
    """The generated module of the daemon's link dialect (:data:`LINK_MESSAGES` only, the same
    definitions as :func:`load_dialect`'s), registered as
    ``pymavlink.dialects.v20.cbefore_link``; sets MAVLink 2 as :func:`load_dialect` does."""
    return _load(LINK_DIALECT_NAME)


def _load(name: str) -> ModuleType:
    use_mavlink2()  # on every call: a caller imports mavutil next and relies on it
    with _LOCK:
        if name in _MODULES:
            return _MODULES[name]
        import pymavlink

        xml_dir = _pymavlink_xml_dir()
        xml_text, files = _prepared_xml(xml_dir)
        h = hashlib.sha256()
        h.update(str(getattr(pymavlink, "__version__", "?")).encode())
        h.update(xml_text)
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
        if name == LINK_DIALECT_NAME:
            xml_text, files = _link_xml(xml_text, files), []
            h.update(xml_text)
        ver = str(getattr(pymavlink, "__version__", "unknown")).replace(os.sep, "_")
        key = f"mavlink_{name}_pymavlink{ver}_{h.hexdigest()[:16]}"
        target = _writable_dir(cache_dir()) / f"{key}.py"
        if not target.is_file():
            _generate(target, xml_dir, xml_text, files, name)
        modname = f"pymavlink.dialects.v20.{name}"
        spec = importlib.util.spec_from_file_location(modname, target)
        if spec is None or spec.loader is None:
            raise CbeforeError(f"cannot import the generated dialect {target}")
        mod = importlib.util.module_from_spec(spec)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            try:
                spec.loader.exec_module(mod)
            except SyntaxError:
                # a corrupt cache file (should not happen with atomic writes): regenerate once
                _generate(target, xml_dir, xml_text, files, name)
                spec.loader.exec_module(mod)
        sys.modules[modname] = mod
        import pymavlink.dialects.v20 as v20

        setattr(v20, name, mod)  # mavutil.set_dialect() uses getattr on the package
        _MODULES[name] = mod
        return mod
